"""Executors: lockstep determinism and feedback, queue policies, sync groups, failure stops the robot."""

import json

import numpy as np
import pytest

import nav_helpers
from nav_core.executors.base import InputQueue, NodeRuntime
from nav_core.executors.lockstep import LockstepExecutor
from nav_core.executors.realtime import RealtimeExecutor
from nav_core.graph import build_graph
from nav_core.loader import load_document
from nav_core.plugin import Input
from nav_core.run import run_graph
from nav_helpers import registry
from schemas.messages import Header, Twist


def graph(path, overrides=None):
    return build_graph(load_document(path, overrides), registry())


FRAMES = """
    name: frames
    nodes:
      cam: {plugin: core.counter, params: {count: 12, width: 16, height: 8}}
      log: {plugin: core.recorder, inputs: {msg: cam/frame}}
    """


def _frames(path, seed):
    ex = LockstepExecutor(graph(path), seed=seed)
    res = ex.run()
    assert res.exit_code == 0 and res.reason == "end of stream"
    return [m.data.tobytes() for m in ex.rts["log"].plugin.received]


def test_lockstep_is_deterministic_under_a_seed(write_yaml):
    p = write_yaml("f.yaml", FRAMES)
    a, b, c = _frames(p, 7), _frames(p, 7), _frames(p, 8)
    assert len(a) == 12 and a == b
    assert a != c


def test_seeds_do_not_alias_every_2_to_the_31(write_yaml, tmp_path):
    """An audit: --seed 2147483648 gave output identical to --seed 0 (the node seed was taken
    modulo 2**31). Seeds below 2**31 keep their streams (the documented results were made with
    them), larger ones get their own, and summary.json records the seed given."""
    from nav_core.executors.base import node_seed
    from nav_core.run import run_graph

    p = write_yaml("f.yaml", FRAMES)
    zero, big, bigger = _frames(p, 0), _frames(p, 2**31), _frames(p, 2**32)
    assert zero != big and big != bigger and zero != bigger
    assert _frames(p, 2**31) == big  # still reproducible
    # below 2**31 the derivation is the one every earlier run used
    assert node_seed(7, "cam") == (7 * 1_000_003 + sum((i + 1) * ord(c) for i, c in enumerate("cam"))) % 2**31
    assert len({node_seed(s, "cam") for s in (0, 1, 2**31 - 1, 2**31, 2**31 + 1, 2**32, 2**62)}) == 7
    res = run_graph(graph(p), seed=2**31, report_dir=tmp_path / "rep", progress=False)
    assert json.loads((tmp_path / "rep" / "summary.json").read_text())["seed"] == 2**31 == res.summary["seed"]


def test_lockstep_closes_a_feedback_loop_through_a_latest_edge(write_yaml):
    p = write_yaml("loop.yaml", """
        name: loop
        clock: {rate_hz: 10}
        nodes:
          plant: {plugin: t.plant, params: {ticks: 40, dt: 0.1}, inputs: {cmd: ctl/cmd}}
          ctl: {plugin: t.controller, params: {target: 1.0, gain: 2.0}, inputs: {state: plant/state}}
        """)
    ex = LockstepExecutor(graph(p))
    res = ex.run()
    assert res.ticks == 40
    # closed form of x[k+1] = x[k] + dt*gain*(1 - x[k]) with a one-tick delay on the command
    x, cmd = 0.0, None
    for _ in range(40):
        if cmd is not None:
            x += cmd * 0.1
        cmd = 2.0 * (1.0 - x)
    assert ex.rts["plant"].plugin.x == x


def test_frames_and_duration_limits(write_yaml):
    p = write_yaml("c.yaml", """
        name: c
        clock: {rate_hz: 20}
        nodes:
          a: {plugin: core.counter}
          log: {plugin: core.recorder, inputs: {msg: a/twist}}
        """)
    r = LockstepExecutor(graph(p)).run(frames=5)
    assert r.ticks == 5 and "frames limit" in r.reason
    ex = LockstepExecutor(graph(p))
    r = ex.run(duration_s=1.5)
    assert r.ticks == 30 and ex.rts["log"].plugin.received[-1].header.stamp_ns == 29 * 50_000_000


def test_stop_pipeline_is_a_normal_end(write_yaml):
    p = write_yaml("s.yaml", """
        name: s
        nodes:
          a: {plugin: core.counter}
          stop: {plugin: t.stopper, params: {at: 4}, inputs: {twist_in: a/twist}}
        """)
    ex = LockstepExecutor(graph(p))
    r = ex.run(frames=100)
    # the counter emitted v = 0..4: five ticks ran, the fifth ending the run (it said 4: the tick that
    # stopped the run was not counted, and a simulator's time limit gave ticks one short of its steps)
    assert r.exit_code == 0 and r.reason == "stopped: goal reached" and r.ticks == 5
    assert r.ticks == r.metrics["a"]["msgs_out"] == r.metrics["stop"]["msgs_in"]
    r = RealtimeExecutor(graph(p)).run(frames=100)
    assert r.exit_code == 0 and r.reason == "stopped: goal reached" and r.ticks == 5


def test_fifo_queue_drops_oldest_and_counts():
    q = InputQueue(Input(Twist, policy="fifo", depth=3))
    for i in range(5):
        q.push(Twist(header=Header(seq=i)))
    assert q.dropped == 2 and [q.take().seq for _ in range(3)] == [2, 3, 4] and q.take() is None


def test_latest_queue_keeps_newest_and_is_not_consumed():
    q = InputQueue(Input(Twist, policy="latest"))
    q.push(Twist(header=Header(seq=1)))
    q.push(Twist(header=Header(seq=2)))
    assert q.dropped == 1
    assert q.take().seq == 2 and q.take().seq == 2  # read twice: still there
    q.push(Twist(header=Header(seq=3)))
    assert q.dropped == 1  # the previous value was read, so nothing was lost


def test_sync_group_matches_by_seq_and_drops_unmatched(write_yaml):
    p = write_yaml("pair.yaml", """
        name: pair
        nodes:
          a: {plugin: core.counter}
          b: {plugin: core.counter}
          pair: {plugin: t.pair, inputs: {left: a/twist, right: b/twist}}
        """)
    g = graph(p)
    rt = NodeRuntime(g.nodes["pair"], nav_helpers.Pair())
    for s in (1, 2, 3):
        rt.push("left", Twist(header=Header(seq=s), v=s))
    for s in (2, 3):
        rt.push("right", Twist(header=Header(seq=s), v=10 * s))
    assert rt.ready()
    out = rt.call(rt.take_inputs())
    assert out["out"].v == 22 and rt.queues["left"].dropped == 1
    assert rt.ready() and rt.call(rt.take_inputs())["out"].v == 33
    assert not rt.ready()



def test_sync_group_matches_by_stamp_within_the_tolerance(write_yaml):
    """Two cameras without a shared frame counter: pairs are matched by stamp (within 5 ms here), and
    a message with no partner that close is dropped and counted."""
    from nav_core.graph import build_graph
    from nav_core.loader import load_document
    from nav_core.registry import Registry
    from nav_core.plugin import Input, Output, Plugin

    class StampPair(Plugin):
        sync_by = "stamp"
        sync_tolerance_ns = 5_000_000
        left = Input(Twist, sync="pair", depth=8)
        right = Input(Twist, sync="pair", depth=8)
        out = Output(Twist)

        def process(self, left, right):
            return {"out": Twist(header=left.header, v=left.v + right.v)}

    p = write_yaml("stamps.yaml", """
        name: stamps
        nodes:
          a: {plugin: core.counter}
          b: {plugin: core.counter}
          pair: {plugin: t.stamp_pair, inputs: {left: a/twist, right: b/twist}}
        """)
    reg = Registry(extra={"core.counter": nav_helpers.Counter, "t.stamp_pair": StampPair}, use_entry_points=False)
    g = build_graph(load_document(p), reg)
    rt = NodeRuntime(g.nodes["pair"], StampPair())
    ms = 1_000_000
    # left at 0, 100, 200 ms (seq 0, 1, 2); right at 103 and 196 ms with its own seqs (7, 8)
    for s, t in ((0, 0), (1, 100), (2, 200)):
        rt.push("left", Twist(header=Header(seq=s, stamp_ns=t * ms), v=s))
    for s, t in ((7, 103), (8, 196)):
        rt.push("right", Twist(header=Header(seq=s, stamp_ns=t * ms), v=10 * s))
    assert rt.ready()
    out = rt.call(rt.take_inputs())
    assert out["out"].v == 1 + 70 and rt.queues["left"].dropped == 1  # left 0 ms had no partner
    assert rt.ready()
    assert rt.call(rt.take_inputs())["out"].v == 2 + 80  # 4 ms apart: within the tolerance
    assert not rt.ready()
    rt.push("left", Twist(header=Header(seq=3, stamp_ns=300 * ms), v=3))
    rt.push("right", Twist(header=Header(seq=9, stamp_ns=306 * ms), v=90))  # 6 ms: too far, not a pair
    assert not rt.ready() and rt.queues["left"].dropped == 2

def test_lockstep_node_failure_exits_nonzero_and_tears_everything_down(write_yaml):
    nav_helpers.TEARDOWNS.clear()
    p = write_yaml("boom.yaml", """
        name: boom
        nodes:
          a: {plugin: core.counter}
          boom: {plugin: t.boom, params: {at: 3}, inputs: {twist_in: a/twist}}
          motor: {plugin: t.sink, inputs: {cmd: boom/twist_out}}
        """)
    ex = LockstepExecutor(graph(p))
    r = ex.run(frames=50)
    assert r.exit_code == 1 and r.error_node == "boom"
    assert r.reason == "node 'boom' failed: RuntimeError: sensor exploded"
    assert set(nav_helpers.TEARDOWNS) == {"boom", "sink-stopped"}
    assert ex.rts["motor"].plugin.last == 0.0


def test_realtime_delivers_everything_in_order(write_yaml):
    p = write_yaml("rt.yaml", """
        name: rt
        nodes:
          a: {plugin: core.counter, params: {rate_hz: 500}}
          r: {plugin: core.relay, params: {gain: 2}, inputs: {twist_in: a/twist}}
          log: {plugin: core.recorder, inputs: {msg: r/twist_out}}
        """)
    ex = RealtimeExecutor(graph(p))
    res = ex.run(frames=60)
    assert res.exit_code == 0, res.reason
    got = [m.v for m in ex.rts["log"].plugin.received]
    assert got == [2.0 * i for i in range(60)]
    assert res.metrics["r"]["msgs_in"] == 60 and res.metrics["r"]["dropped"] == 0


def test_realtime_failure_stops_the_robot(write_yaml):
    nav_helpers.TEARDOWNS.clear()
    p = write_yaml("boom.yaml", """
        name: boom
        nodes:
          a: {plugin: core.counter, params: {rate_hz: 200}}
          boom: {plugin: t.boom, params: {at: 5}, inputs: {twist_in: a/twist}}
          motor: {plugin: t.sink, inputs: {cmd: boom/twist_out}}
        """)
    ex = RealtimeExecutor(graph(p))
    r = ex.run(duration_s=10)
    assert r.exit_code == 1 and "node 'boom' failed" in r.reason
    assert ex.rts["motor"].plugin.last == 0.0 and "sink-stopped" in nav_helpers.TEARDOWNS


def test_report_summary_json(write_yaml, tmp_path):
    p = write_yaml("f.yaml", FRAMES)
    res = run_graph(graph(p), report_dir=tmp_path / "rep", progress=False)
    s = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert s["exit_reason"] == "end of stream" and s["exit_code"] == 0 and s["ticks"] == 12
    assert s["nodes"]["log"]["msgs_in"] == 12 and s["nodes"]["cam"]["msgs_out"] == 24
    assert {"proc_ms_mean", "proc_ms_p99", "dropped"} <= set(s["nodes"]["log"])
    lines = (tmp_path / "rep" / "log.jsonl").read_text().splitlines()
    assert len(lines) == 12 and json.loads(lines[0])["type"] == "Image"
    assert res.summary == s


def test_a_recorder_past_its_keep_counts_and_warns_what_it_did_not_record(write_yaml, tmp_path, capsys):
    """User audit: a recorder with keep=5 of 12 messages wrote 5 lines, exit 0, no warning, and its
    node's summary said dropped 0. The 7 past keep are dropped in its summary, with one warning."""
    p = write_yaml("f.yaml", FRAMES)
    res = run_graph(graph(p, ["log.params.keep=5"]), report_dir=tmp_path / "rep", progress=False)
    assert res.exit_code == 0, res.reason
    s = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert len((tmp_path / "rep" / "log.jsonl").read_text().splitlines()) == 5
    assert s["nodes"]["log"]["msgs_in"] == 12
    assert s["nodes"]["log"]["dropped"] == 7 and s["nodes"]["log"]["dropped_by_node"] == 7
    assert s["nodes"]["cam"]["dropped_by_node"] == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(warnings) == 1 and "node 'log'" in warnings[0] and "keep is 5" in warnings[0]


def test_node_stats_memory_is_bounded_and_mean_max_exact():
    """A long run keeps at most TIMES_KEPT processing times; mean and max still cover every call."""
    from nav_core.executors.base import TIMES_KEPT, NodeStats

    st = NodeStats()
    times = np.linspace(0.001, 0.003, TIMES_KEPT + 5000)
    times[10] = 0.5  # an early outlier, long gone from the kept window
    for t in times:
        st.add_time(float(t))
        st.calls += 1
    s = st.summary({})
    assert len(st.times) == TIMES_KEPT
    assert s["proc_ms_max"] == pytest.approx(500.0)
    assert s["proc_ms_mean"] == pytest.approx(times.mean() * 1e3)
    assert s["proc_ms_p99"] == pytest.approx(np.percentile(times[-TIMES_KEPT:], 99) * 1e3)
    assert s["proc_ms_first"] == pytest.approx(1.0)  # the first call alone (kernel loads land there)
    assert NodeStats().summary({})["proc_ms_mean"] == 0.0 and NodeStats().summary({})["proc_ms_first"] == 0.0


def test_a_hung_stage_does_not_hold_the_actuator_source(write_yaml):
    """An actuator source (a source with a wired input: the simulator, a motor driver) never runs its
    consumers on its own thread: with ``hold`` stuck in process() the plant still runs all its ticks
    (its command watchdog would keep working), where inline dispatch would have held it at tick 3."""
    import threading

    nav_helpers.HOLD.update(entered=threading.Event(), release=threading.Event())
    p = write_yaml("hold.yaml", """
        name: hold
        nodes:
          plant: {plugin: t.plant, params: {ticks: 30, rate_hz: 200}, inputs: {cmd: ctl/cmd}}
          hold: {plugin: t.hold, params: {at: 3}, inputs: {twist_in: plant/state}}
          ctl: {plugin: t.controller, inputs: {state: hold/twist_out}}
        """)
    ex = RealtimeExecutor(graph(p))
    result = {}
    th = threading.Thread(target=lambda: result.update(res=ex.run()), daemon=True)
    th.start()
    try:
        assert nav_helpers.HOLD["entered"].wait(20.0), "hold never got its third message"
        plant = ex.rts["plant"].plugin
        for _ in range(2000):  # up to 20 s for 27 ticks at 200 Hz, with hold stuck all along
            if plant.n >= 30:
                break
            nav_helpers.HOLD["release"].wait(0.01)  # a 10 ms sleep (nothing sets it meanwhile)
        assert plant.n == 30 and not nav_helpers.HOLD["release"].is_set()
    finally:
        nav_helpers.HOLD["release"].set()
        th.join(30.0)
    assert result["res"].exit_code == 0, result["res"].reason


def test_node_seeds_do_not_depend_on_the_interpreters_hash_seed(write_yaml, tmp_path):
    """A node's seed is a pure function of the run seed and its id, so the same seeded run gives
    bit-identical outputs in two processes. Every other determinism test compares two runs in one
    process, where a seed taken from ``hash(node_id)`` (salted per process by PYTHONHASHSEED)
    would look deterministic too: here two ``navflow run`` processes get different hash seeds."""
    import os
    import subprocess
    import sys

    p = write_yaml("seeds.yaml", """
        name: seeds
        nodes:
          cam: {plugin: core.counter, params: {count: 4, width: 4, height: 4}}
          cam_b: {plugin: core.counter, params: {count: 4, width: 4, height: 4}}
          log: {plugin: core.recorder, inputs: {msg: cam/frame}}
          log_b: {plugin: core.recorder, inputs: {msg: cam_b/frame}}
        """)
    procs = {}
    for hs in ("1", "2"):
        env = {**os.environ, "PYTHONHASHSEED": hs}
        procs[hs] = subprocess.Popen([sys.executable, "-m", "nav_core.cli", "run", str(p), "--seed", "7",
                                      "--report", str(tmp_path / f"rep{hs}")], env=env, cwd=tmp_path,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    for hs, proc in procs.items():
        out, err = proc.communicate(timeout=60)
        assert proc.returncode == 0, err
    runs = {hs: {n: (tmp_path / f"rep{hs}" / f"{n}.jsonl").read_text() for n in ("log", "log_b")} for hs in procs}
    frames = [json.loads(line)["data"] for line in runs["1"]["log"].splitlines()]
    assert len(frames) == 4 and np.asarray(frames).shape == (4, 4, 4, 3)  # the pixels themselves are recorded
    assert runs["1"] == runs["2"]  # bit-identical across processes with other hash seeds
    assert runs["1"]["log"] != runs["1"]["log_b"]  # and the two nodes' seeds do differ


def test_summary_counts_the_messages_each_input_dropped(write_yaml):
    """A node held back by a required input that has no data yet: its bounded fifo input overruns
    (oldest dropped) and its ``latest`` input is replaced unread, tick after tick. Under lockstep
    the counts are exact, and the node's summary (what summary.json carries) reports them per input
    and in total."""
    from nav_core.plugin import Output, Plugin, PluginParams
    from nav_core.registry import Registry

    class From(Plugin):
        """Passes on the messages with v >= at (a stage that starts emitting late)."""

        class Params(PluginParams):
            at: float = 5.0

        twist_in = Input(Twist)
        twist_out = Output(Twist)

        def process(self, twist_in):
            return {"twist_out": twist_in} if twist_in.v >= self.params.at else None

    class Held(Plugin):
        q = Input(Twist, policy="fifo", depth=2)
        val = Input(Twist, policy="latest")
        gate = Input(Twist, policy="latest")  # required: nothing runs before it has data

        def setup(self):
            self.got = []

        def process(self, q, val, gate):
            self.got.append((q.v, val.v, gate.v))

    p = write_yaml("held.yaml", """
        name: held
        nodes:
          a: {plugin: core.counter, params: {count: 9}}
          b: {plugin: core.counter, params: {count: 9}}
          late: {plugin: t.from, params: {at: 5}, inputs: {twist_in: a/twist}}
          held: {plugin: t.held, inputs: {q: a/twist, val: b/twist, gate: late/twist_out}}
        """)
    reg = Registry(extra={"core.counter": nav_helpers.Counter, "t.from": From, "t.held": Held}, use_entry_points=False)
    ex = LockstepExecutor(build_graph(load_document(p), reg))
    res = ex.run()
    assert res.exit_code == 0 and res.ticks == 9, res.reason
    # gate has data from tick 5 on. q (depth 2) overruns at ticks 2..5: 0, 1, 2, 3 dropped, [4, 5]
    # kept; val's 0..4 are each replaced unread (5 drops), 5..8 read. held runs twice at tick 5 (two
    # queued), then once per tick.
    assert ex.rts["held"].plugin.got == [(4.0, 5.0, 5.0), (5.0, 5.0, 5.0), (6.0, 6.0, 6.0), (7.0, 7.0, 7.0),
                                         (8.0, 8.0, 8.0)]
    m = res.metrics["held"]
    assert m["dropped_per_input"] == {"q": 4, "val": 5, "gate": 0}
    assert m["dropped"] == 9
    assert m["calls"] == 5 and m["msgs_in"] == 15
    assert res.metrics["late"]["dropped"] == 0 and res.metrics["late"]["dropped_per_input"] == {"twist_in": 0}
