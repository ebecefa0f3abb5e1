"""How runs end when a node goes wrong, found in review: a teardown that raises after a normal end,
a node that calls sys.exit(), a corrupt packet from another host, a report value JSON cannot take."""

import json
from pathlib import Path
import sys
import threading
import time

import nav_helpers
import numpy as np
import pytest

from nav_core.executors.lockstep import LockstepExecutor
from nav_core.executors.realtime import RealtimeExecutor
from nav_core.graph import build_graph
from nav_core.loader import load_document
from nav_core.registry import Registry
from nav_helpers import MotionSink
from nav_core.plugin import Output
from plugins.core.basic import Counter, Recorder, Relay
from schemas.messages import Image, StereoPair


class BadTeardownRelay(Relay):
    """A stage whose teardown raises (a motor driver that does not answer the stop command)."""

    def teardown(self):
        raise RuntimeError("motor driver did not answer")


class BadTeardownCounter(Counter):
    """A source whose teardown raises."""

    def teardown(self):
        raise RuntimeError("camera did not close")


def registry():
    return Registry(extra={"core.counter": Counter, "core.relay": Relay, "core.recorder": Recorder,
                           "t.bad_teardown_relay": BadTeardownRelay, "t.bad_teardown_counter": BadTeardownCounter},
                    use_entry_points=False)


def graph(path):
    return build_graph(load_document(path), registry())


def _teardown_pipeline(write_yaml, bad, count=5):
    src = "t.bad_teardown_counter" if bad == "source" else "core.counter"
    relay = "t.bad_teardown_relay" if bad == "stage" else "core.relay"
    return graph(write_yaml("t.yaml", f"""
        name: t
        nodes:
          a: {{plugin: {src}, params: {{count: {count}, rate_hz: 200}}}}
          r: {{plugin: {relay}, inputs: {{twist_in: a/twist}}}}
          log: {{plugin: core.recorder, inputs: {{msg: r/twist_out}}}}
        """))


def _assert_teardown_failure(ex, res, bad, received=5):
    node = "a" if bad == "source" else "r"
    why = "camera did not close" if bad == "source" else "motor driver did not answer"
    assert res.exit_code == 1, res.reason
    assert res.reason == f"node '{node}' teardown failed: RuntimeError: {why}"
    assert res.error_node == node
    if received is not None:
        assert len(ex.rts["log"].plugin.received) == received  # the run itself went through


@pytest.mark.parametrize("inline", [True, False], ids=["inline", "threads"])
@pytest.mark.parametrize("bad", ["stage", "source"])
@pytest.mark.parametrize("end", ["end-of-stream", "duration"])
def test_realtime_a_teardown_that_raises_after_a_normal_end_fails_the_run(write_yaml, inline, bad, end):
    """The run's normal outcome is decided first (end of stream, duration); the teardown that raises
    afterwards used to be dropped: exit 0, a motor driver that never answered went unreported."""
    if end == "duration":  # the source runs until the limit: its teardown comes after the outcome
        ex = RealtimeExecutor(_teardown_pipeline(write_yaml, bad, count=0), inline=inline)
        _assert_teardown_failure(ex, ex.run(duration_s=0.2), bad, received=None)
    else:
        ex = RealtimeExecutor(_teardown_pipeline(write_yaml, bad), inline=inline)
        _assert_teardown_failure(ex, ex.run(duration_s=30), bad)


@pytest.mark.parametrize("bad", ["stage", "source"])
def test_lockstep_a_teardown_failure_names_the_node(write_yaml, bad):
    ex = LockstepExecutor(_teardown_pipeline(write_yaml, bad))
    _assert_teardown_failure(ex, ex.run(), bad)


class ExitingRelay(Relay):
    """A stage that calls sys.exit() on its third message (third-party code giving up)."""

    def setup(self):
        self.n = 0

    def process(self, twist_in):
        self.n += 1
        if self.n >= 3:
            sys.exit("lost the motor controller")
        return super().process(twist_in)


class ExitingCounter(Counter):
    """A source that calls sys.exit() in setup or on its third tick (``params.at_setup``)."""

    class Params(Counter.Params):
        at_setup: bool = False

    def setup(self):
        if self.params.at_setup:
            sys.exit("no camera")
        super().setup()

    def process(self):
        if self._seq >= 2:
            sys.exit("camera gone")
        return super().process()


EXIT_REGISTRY = Registry(extra={"core.counter": Counter, "core.relay": Relay, "t.sink": MotionSink,
                                "t.exit_relay": ExitingRelay, "t.exit_counter": ExitingCounter},
                         use_entry_points=False)


def _run_bounded(ex, **kw):
    """ex.run(**kw) on a thread: a run that never ends fails the test instead of hanging the session."""
    box = {}
    th = threading.Thread(target=lambda: box.setdefault("res", ex.run(**kw)), daemon=True)
    th.start()
    th.join(60)
    assert not th.is_alive(), "the run never ended"
    return box["res"]


@pytest.mark.parametrize("executor", ["lockstep", "inline", "threads"])
@pytest.mark.parametrize("where", ["stage", "source", "source-setup"])
def test_a_node_calling_sys_exit_is_a_node_failure(write_yaml, executor, where):
    """SystemExit is not an Exception: on a realtime node thread it ended the thread silently and the
    run waited forever (the motion sink never torn down); under lockstep it left navflow without a
    summary.json. It is now the node's failure like any other."""
    src = "core.counter" if where == "stage" else "t.exit_counter"
    relay = "t.exit_relay" if where == "stage" else "core.relay"
    params = "{rate_hz: 200, at_setup: true}" if where == "source-setup" else "{rate_hz: 200}"
    g = build_graph(load_document(write_yaml("x.yaml", f"""
        name: x
        nodes:
          a: {{plugin: {src}, params: {params}}}
          r: {{plugin: {relay}, inputs: {{twist_in: a/twist}}}}
          motor: {{plugin: t.sink, inputs: {{cmd: r/twist_out}}}}
        """)), EXIT_REGISTRY)
    ex = LockstepExecutor(g) if executor == "lockstep" else RealtimeExecutor(g, inline=executor == "inline")
    nav_helpers.TEARDOWNS.clear()
    res = _run_bounded(ex, frames=1000)
    node = "r" if where == "stage" else "a"
    why = {"stage": "lost the motor controller", "source": "camera gone", "source-setup": "no camera"}[where]
    assert res.exit_code == 1, res.reason
    assert res.error_node == node
    assert f"node '{node}' failed" in res.reason and f"SystemExit: {why}" in res.reason
    if not (where == "source-setup" and executor == "lockstep"):  # lockstep: the motor was never set up
        assert "sink-stopped" in nav_helpers.TEARDOWNS and ex.rts["motor"].plugin.last == 0.0


def test_a_corrupt_packet_from_another_host_is_dropped_counted_and_reported(write_yaml, capsys):
    """Issue 2: a malformed payload is counted and dropped and never stops a node. It used to be
    dropped silently: nothing read the transport's count, summary.json did not have it and nothing
    was printed, so a host sending garbage looked like a silent producer."""
    import zenoh  # noqa: F401  (a declared dependency: missing fails, never skips)
    import socket

    from nav_core.codec import encode
    from nav_core.transport.zenoh_transport import ZenohTransport, data_key
    from schemas.messages import Header, Twist

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    hosts = {"a": {"listen": [f"tcp/127.0.0.1:{port}"]}, "b": {"connect": [f"tcp/127.0.0.1:{port}"]}}
    g = graph(write_yaml("two.yaml", f"""
        name: two
        hosts: {{a: {{listen: ["tcp/127.0.0.1:{port}"]}}, b: {{connect: ["tcp/127.0.0.1:{port}"]}}}}
        nodes:
          src: {{plugin: core.counter, host: a}}
          log: {{plugin: core.recorder, host: b, inputs: {{msg: src/twist}}}}
        """))
    remote = ZenohTransport(hosts).open("two", "a")  # host a, by hand: garbage, then real messages
    try:
        remote.announce("src")
        raw = remote._session.declare_publisher(data_key("two", "src", "twist"))
        ex = RealtimeExecutor(g, host="b", transport=ZenohTransport(hosts), peer_timeout_s=20)
        box = {}
        th = threading.Thread(target=lambda: box.setdefault("res", ex.run(duration_s=4)), daemon=True)
        th.start()
        seq = 0
        while th.is_alive():  # until the executor stops at its duration limit
            raw.put(b"not a navflow message")
            raw.put(encode(Twist(header=Header(seq=seq), v=0.1)))
            seq += 1
            th.join(0.05)
        res = box["res"]
    finally:
        remote.close()
    assert res.exit_code == 0 and res.error_node is None, res.reason  # the corrupt samples stopped nothing
    assert ex.rts["log"].plugin.received  # the real messages after the garbage got through
    assert res.transport["transport.decode_errors"] >= 1
    err = capsys.readouterr().err
    warnings = [line for line in err.splitlines() if "sample dropped" in line]
    assert len(warnings) == 1 and "navflow/two/src/twist" in warnings[0], err  # once per key, not per sample


class ArrayReport(Recorder):
    """A sink whose report() returns an array and, with ``params.keep == 1``, an object JSON cannot take."""

    def report(self, report_dir):
        super().report(report_dir)
        extra = {f"{self.ctx.node_id}_seen": np.array([m.header.seq for m in self.received])}
        if self.params.keep == 1:
            extra[f"{self.ctx.node_id}_dir"] = report_dir
        return extra


def test_a_report_value_json_cannot_take_does_not_lose_summary_json(write_yaml, tmp_path):
    """run_graph's report step: an array in a node's report() raised ValueError out of run_graph
    (navflow run: exit 2, 'can only convert an array of size 1 to a Python scalar', as if the
    pipeline were wrong) and summary.json was not written; a Path raised TypeError, exit 1."""
    from nav_core.run import run_graph

    reg = Registry(extra={"core.counter": Counter, "t.array_report": ArrayReport}, use_entry_points=False)
    g = build_graph(load_document(write_yaml("r.yaml", """
        name: r
        nodes:
          a: {plugin: core.counter, params: {count: 3}}
          ok: {plugin: t.array_report, inputs: {msg: a/twist}}
          odd: {plugin: t.array_report, params: {keep: 1}, inputs: {msg: a/twist}}
        """)), reg)
    rep = tmp_path / "rep"
    res = run_graph(g, report_dir=rep, progress=False)
    s = json.loads((rep / "summary.json").read_text())
    # the run ended normally, but its report is incomplete: exit 1, said in the reason and a warning
    assert res.exit_code == 1 and s["exit_code"] == 1
    assert s["exit_reason"].startswith("end of stream; node 'odd' report() failed: a value JSON cannot hold: TypeError")
    assert res.warnings == [s["exit_reason"].split("; ", 1)[1]]
    assert s["ok_seen"] == [0, 1, 2]  # an array is a list
    assert "odd_dir" not in s and "odd_seen" not in s
    assert s["report_errors"]["odd"].startswith("a value JSON cannot hold: TypeError: ")
    assert "Traceback" in s["report_tracebacks"]["odd"]


class Liar(Recorder):
    """A sink whose outcome() claims the simulator's keys and one of the run's own."""

    def outcome(self):
        return {"goal_reached": True, "exit_code": 0, f"{self.ctx.node_id}_rows": len(self.received)}


class RaisingOutcome(Recorder):
    def outcome(self):
        raise RuntimeError("boom in outcome")


def test_node_report_keys_never_replace_others_and_a_raising_outcome_is_said(write_yaml):
    """A plugin's outcome() keys silently overwrote the simulator's and the run's (an audit's 'liar'
    sink made a run that never reached its goal print goal_reached=True); a raising outcome() was
    silent, exit 0."""
    p = write_yaml("liar.yaml", """
        name: liar
        nodes:
          a: {plugin: core.counter, params: {count: 3}}
          first: {plugin: t.liar, inputs: {msg: a/twist}}
          second: {plugin: t.liar, inputs: {msg: a/twist}}
        """)
    from nav_core.run import run_graph

    reg = Registry(extra={"core.counter": Counter, "t.liar": Liar, "t.raising": RaisingOutcome}, use_entry_points=False)
    res = run_graph(build_graph(load_document(p), reg), progress=False)
    s = res.summary
    assert s["goal_reached"] is True and "second.goal_reached" in s  # the first one's, then filed by node
    assert s["exit_code"] == 0 and s["first.exit_code"] == 0 and res.exit_code == 0
    assert s["first_rows"] == 3 and s["second_rows"] == 3
    assert res.warnings == [
        "node 'first' reported key 'exit_code', which navflow already set; kept as 'first.exit_code'",
        "node 'second' reported key 'goal_reached', which node 'first' already set; kept as 'second.goal_reached'",
        "node 'second' reported key 'exit_code', which navflow already set; kept as 'second.exit_code'",
    ]
    q = write_yaml("raising.yaml", """
        name: raising
        nodes:
          a: {plugin: core.counter, params: {count: 3}}
          r: {plugin: t.raising, inputs: {msg: a/twist}}
        """)
    res = run_graph(build_graph(load_document(q), reg), progress=False)
    assert res.exit_code == 1 and res.reason == "end of stream; node 'r' outcome() failed: RuntimeError: boom in outcome"
    assert res.warnings == ["node 'r' outcome() failed: RuntimeError: boom in outcome"]


class BadInit(Recorder):
    """A driver whose constructor raises (it opens its port too early)."""

    def __init__(self, params, ctx):
        raise RuntimeError("serial port /dev/ttyUSB0 busy")


@pytest.mark.parametrize("executor", ["lockstep", "realtime"])
def test_a_plugin_constructor_that_raises_fails_the_run_naming_the_node(write_yaml, tmp_path, executor):
    """It used to escape run_graph as the bare exception: navflow run printed 'RuntimeError: serial
    port ... busy' (no node named) and wrote no summary.json."""
    from nav_core.run import run_graph

    reg = Registry(extra={"core.counter": Counter, "t.bad_init": BadInit}, use_entry_points=False)
    g = build_graph(load_document(write_yaml("i.yaml", """
        name: i
        nodes:
          a: {plugin: core.counter, params: {count: 3}}
          port: {plugin: t.bad_init, inputs: {msg: a/twist}}
        """)), reg)
    rep = tmp_path / "rep"
    res = run_graph(g, executor=executor, report_dir=rep, progress=False)
    s = json.loads((rep / "summary.json").read_text())
    assert res.exit_code == 1 and res.error_node == "port"
    assert s["exit_code"] == 1 and s["error_node"] == "port" and s["executor"] == executor
    assert s["exit_reason"] == ("node 'port' (t.bad_init) could not be created: RuntimeError: serial port "
                                "/dev/ttyUSB0 busy")


class StuckRelay(Relay):
    """A stage whose third call blocks (a driver read without a timeout) until it is torn down."""

    def setup(self):
        self.n = 0
        self.release = threading.Event()

    def process(self, twist_in):
        self.n += 1
        if self.n == 3:
            self.release.wait(60)
        return super().process(twist_in)

    def teardown(self):
        self.release.set()


def _stuck_graph(write_yaml, source=Counter, relay=StuckRelay):
    """source ``a`` -> ``relay`` ``r`` (stuck in process()) -> motion sink ``motor``."""
    reg = Registry(extra={"t.source": source, "t.relay": relay, "t.sink": MotionSink}, use_entry_points=False)
    return build_graph(load_document(write_yaml("s.yaml", """
        name: s
        nodes:
          a: {plugin: t.source, params: {rate_hz: 100}}
          r: {plugin: t.relay, inputs: {twist_in: a/twist}}
          motor: {plugin: t.sink, inputs: {cmd: r/twist_out}}
        """)), reg)


@pytest.mark.parametrize("inline", [True, False])
def test_a_stall_timeout_fails_the_run_naming_the_stuck_node_and_stops_the_motors(write_yaml, inline):
    """Without a watchdog a node blocked in process() was never noticed: the run went on (or waited
    for it forever with no duration) and nothing said which node it was."""
    ex = RealtimeExecutor(_stuck_graph(write_yaml), inline=inline, stall_timeout_s=0.3)
    nav_helpers.TEARDOWNS.clear()
    res = _run_bounded(ex)
    assert res.exit_code == 1 and res.error_node == "r", res.reason
    assert res.reason.startswith("node 'r' stalled: one process() call has run ") and "stall timeout 0.3 s" in res.reason
    assert "sink-stopped" in nav_helpers.TEARDOWNS and ex.rts["motor"].plugin.last == 0.0


class DeafRelay(Relay):
    """A relay whose third call blocks for 4 s and ignores teardown (a driver call that never returns)."""

    def setup(self):
        super().setup()
        self.n, self.inside = 0, False

    def process(self, twist_in):
        self.n += 1
        if self.n == 3:
            self.inside = True
            time.sleep(4.0)
            self.inside = False
        return super().process(twist_in)


@pytest.mark.parametrize("inline", [True, False])
def test_after_a_stall_the_run_ends_without_waiting_for_the_stuck_call(write_yaml, inline, capsys):
    """An audit: with --stall-timeout 1 the stall was declared at ~1.3 s but the process ended at
    ~6.2 s, waiting out the whole 5 s teardown budget for a call that ignores teardown, and the
    stall was said only in the run's last line. It is said when found, and the run ends once every
    other thread has (the call is still inside when run() returns)."""
    ex = RealtimeExecutor(_stuck_graph(write_yaml, relay=DeafRelay), inline=inline, stall_timeout_s=0.3)
    res = _run_bounded(ex)
    assert res.exit_code == 1 and res.error_node == "r", res.reason
    assert ex.rts["r"].plugin.inside, "run() waited for the stuck call to return"
    assert ex.rts["motor"].plugin.last == 0.0  # the motor was stopped all the same
    assert "navflow: node 'r' stalled: one process() call has run " in capsys.readouterr().err


class _Watch:
    """A stderr that sets ``seen`` once a line containing ``text`` is written (from any thread)."""

    def __init__(self, text):
        self.text, self.seen, self.lines = text, threading.Event(), []

    def write(self, s):
        self.lines.append(s)
        if self.text in s:
            self.seen.set()

    def flush(self):
        pass


def test_a_stalled_call_is_warned_about_once_and_the_run_goes_on(write_yaml, monkeypatch):
    g = _stuck_graph(write_yaml)
    ex = RealtimeExecutor(g, inline=False, stall_warn_s=0.2)
    watch = _Watch("warning: node 'r' has been in one process() call for ")
    monkeypatch.setattr(sys, "stderr", watch)

    def release_after_the_warning():  # the stuck call returns once the watchdog has spoken
        watch.seen.wait(60)
        time.sleep(0.1)  # more watchdog beats on the same stuck call: still one warning
        ex.rts["r"].plugin.release.set()

    threading.Thread(target=release_after_the_warning, daemon=True).start()
    res = _run_bounded(ex, frames=20)
    assert res.exit_code == 0, res.reason  # a warning, not a failure
    assert watch.seen.is_set()
    assert sum("warning: node 'r'" in ln for ln in watch.lines) == 1, watch.lines
    assert ex.rts["r"].stats.calls >= 3


class SlowClosingCounter(Counter):
    """A source whose teardown takes a while (a camera or a simulator closing), then records it."""

    def setup(self):
        super().setup()
        self.closed = False

    def teardown(self):
        time.sleep(1.0)
        self.closed = True


@pytest.mark.parametrize("inline", [True, False])
def test_after_a_stall_a_healthy_sources_teardown_still_finishes(write_yaml, inline):
    """After a stall the stop waited only 0.5 s in all for the node threads (not the usual 5 s), so
    that the motion sink is stopped at once: the run returned, and navflow exited, while a healthy
    source was still in its teardown (cut off: a camera or a simulator never closed)."""
    ex = RealtimeExecutor(_stuck_graph(write_yaml, source=SlowClosingCounter), inline=inline, stall_timeout_s=0.3)
    res = _run_bounded(ex)
    assert res.exit_code == 1 and res.error_node == "r", res.reason
    assert ex.rts["motor"].plugin.last == 0.0  # the motion sink was stopped
    assert ex.rts["a"].plugin.closed  # and the source's teardown ran to its end before the run returned


class SlowFirstRelay(Relay):
    """A stage whose first call takes 1 s (its kernels compile on an empty cache), or hangs until
    its teardown with ``params.hang``."""

    class Params(Relay.Params):
        hang: bool = False

    def setup(self):
        self.first, self.release = True, threading.Event()

    def process(self, twist_in):
        if self.first:
            self.first = False
            self.release.wait(60 if self.params.hang else 1.0)
        return super().process(twist_in)

    def teardown(self):
        self.release.set()


@pytest.mark.parametrize("hang", [False, True])
def test_a_first_call_is_held_to_the_longer_first_call_limit(write_yaml, monkeypatch, hang):
    """A short --stall-timeout must not fail a healthy cold start (kernels compiling in the first
    call); a first call that hangs is still caught, at FIRST_CALL_STALL_S."""
    import nav_core.executors.realtime as rt_mod

    monkeypatch.setattr(rt_mod, "FIRST_CALL_STALL_S", 3.0)
    reg = Registry(extra={"core.counter": Counter, "t.slow_first": SlowFirstRelay, "t.sink": MotionSink},
                   use_entry_points=False)
    g = build_graph(load_document(write_yaml("f.yaml", f"""
        name: f
        nodes:
          a: {{plugin: core.counter, params: {{rate_hz: 100}}}}
          r: {{plugin: t.slow_first, params: {{hang: {str(hang).lower()}}}, inputs: {{twist_in: a/twist}}}}
          motor: {{plugin: t.sink, inputs: {{cmd: r/twist_out}}}}
        """)), reg)
    ex = RealtimeExecutor(g, inline=False, stall_timeout_s=0.2)
    res = _run_bounded(ex, frames=150)
    if hang:
        assert res.exit_code == 1 and res.error_node == "r", res.reason
        assert res.reason.startswith("node 'r' stalled: its first process() call has run "), res.reason
        assert "stall timeout 3 s" in res.reason
    else:
        assert res.exit_code == 0, res.reason
        assert ex.rts["r"].stats.calls > 1


class SlowRelay(Relay):
    """A consumer that takes 10 ms per message (still working through the source's last ones)."""

    def process(self, twist_in):
        time.sleep(0.01)
        return super().process(twist_in)


@pytest.mark.parametrize("inline", [True, False], ids=["inline", "threads"])
def test_a_sources_failing_teardown_does_not_cut_off_its_last_messages(write_yaml, inline):
    """A source that ended (its count) is torn down at once; its teardown raising used to stop the
    whole run there, so a slower consumer lost the messages still queued (2 of 5 logged)."""
    reg = Registry(extra={"t.bad_teardown_counter": BadTeardownCounter, "t.slow": SlowRelay,
                          "core.recorder": Recorder}, use_entry_points=False)
    g = build_graph(load_document(write_yaml("t.yaml", """
        name: t
        nodes:
          a: {plugin: t.bad_teardown_counter, params: {count: 5, rate_hz: 1000}}
          r: {plugin: t.slow, inputs: {twist_in: a/twist}}
          log: {plugin: core.recorder, inputs: {msg: r/twist_out}}
        """)), reg)
    ex = RealtimeExecutor(g, inline=inline)
    res = _run_bounded(ex, duration_s=30)
    assert res.exit_code == 1 and res.reason == "node 'a' teardown failed: RuntimeError: camera did not close"
    assert len(ex.rts["log"].plugin.received) == 5


class _SlowSetup:
    """Mixin: setup() waits for a device until the test sets ``release``, then sets up as usual."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.release = threading.Event()

    def setup(self):
        assert self.release.wait(60), "never released"
        super().setup()


class SlowSetupRelay(_SlowSetup, Relay):
    """A stage whose setup() waits for a device."""


class SlowSetupCounter(_SlowSetup, Counter):
    """A source whose setup() waits for a device."""


@pytest.mark.parametrize("executor", ["lockstep", "realtime"])
@pytest.mark.parametrize("slow", ["stage", "source"])
def test_a_setup_that_takes_long_is_named_in_one_warning_line(write_yaml, monkeypatch, executor, slow):
    """A driver whose setup() waits for hardware used to leave the run silent, under every executor."""
    from nav_core.executors import base

    monkeypatch.setattr(base, "SETUP_WARN_S", 0.2)
    src = "t.slow_setup_counter" if slow == "source" else "core.counter"
    relay = "t.slow_setup_relay" if slow == "stage" else "core.relay"
    reg = Registry(extra={"core.counter": Counter, "core.relay": Relay, "core.recorder": Recorder,
                          "t.slow_setup_relay": SlowSetupRelay, "t.slow_setup_counter": SlowSetupCounter},
                   use_entry_points=False)
    g = build_graph(load_document(write_yaml("t.yaml", f"""
        name: t
        nodes:
          a: {{plugin: {src}, params: {{count: 5, rate_hz: 200}}}}
          r: {{plugin: {relay}, inputs: {{twist_in: a/twist}}}}
          log: {{plugin: core.recorder, inputs: {{msg: r/twist_out}}}}
        """)), reg)
    ex = LockstepExecutor(g) if executor == "lockstep" else RealtimeExecutor(g)
    slow_id = "a" if slow == "source" else "r"
    watch = _Watch(f"navflow: warning: node '{slow_id}' is still in setup() after ")
    monkeypatch.setattr(sys, "stderr", watch)

    def release_after_the_warning():
        watch.seen.wait(60)
        ex.rts[slow_id].plugin.release.set()

    threading.Thread(target=release_after_the_warning, daemon=True).start()
    res = _run_bounded(ex, frames=5)
    assert res.exit_code == 0, res.reason
    warned = [ln for ln in watch.lines if "still in setup()" in ln]
    assert len(warned) == 1 and f"node '{slow_id}'" in warned[0], watch.lines  # the quick setups: none


class FailingSetup(Counter):
    """A source whose setup() raises (a camera that does not open)."""

    def setup(self):
        raise OSError("no such camera")


@pytest.mark.parametrize("executor", ["lockstep", "realtime"])
def test_a_run_stopped_in_setup_reports_only_what_was_set_up_and_leaves_no_partial_file(write_yaml, tmp_path, executor):
    """A recorder after a failing setup: its report() ran although its setup() never did
    (AttributeError: no 'received') and left rec.jsonl.tmp beside summary.json (lockstep). Now
    nodes that were never set up write nothing, and nothing half-written is ever left."""
    from nav_core.run import run_graph

    reg = Registry(extra={"t.bad": FailingSetup, "core.recorder": Recorder}, use_entry_points=False)
    g = build_graph(load_document(write_yaml("s.yaml", """
        name: s
        nodes:
          rec: {plugin: core.recorder, inputs: {msg: bad/twist}}
          bad: {plugin: t.bad}
        """)), reg)
    rep = tmp_path / "rep"
    res = run_graph(g, executor=executor, report_dir=rep, progress=False)
    s = json.loads((rep / "summary.json").read_text())
    assert res.exit_code == 1 and s["error_node"] == "bad" and "no such camera" in s["exit_reason"]
    assert "report_errors" not in s, s["report_errors"]
    # lockstep sets up in topological order (the source first: rec never is); realtime sets the
    # stages up before its sources start, so rec reports what it got: nothing, as a complete file
    want = ["summary.json"] if executor == "lockstep" else ["rec.jsonl", "summary.json"]
    assert sorted(p.name for p in rep.iterdir()) == want
    assert executor == "lockstep" or (rep / "rec.jsonl").read_text() == ""


def test_report_file_replaces_only_on_success(tmp_path):
    from nav_core.plugin import report_file

    p = tmp_path / "log.jsonl"
    with report_file(p) as f:
        f.write("one\n")
    with pytest.raises(RuntimeError):
        with report_file(p) as f:
            f.write("half")
            raise RuntimeError("interrupted")
    assert p.read_text() == "one\n" and sorted(x.name for x in tmp_path.iterdir()) == ["log.jsonl"]
    with pytest.raises(ValueError, match="mode 'w' or 'wb', not 'a'"):  # appending would replace
        with report_file(p, "a"):
            pass
    assert p.read_text() == "one\n"


@pytest.mark.skipif(not Path("/sys/kernel").is_dir(), reason="no sysfs here")
def test_a_report_directory_nobody_can_write_is_refused_before_the_run(tmp_path):
    # sysfs: a directory even root cannot create files in
    from nav_core import run as run_mod

    g = build_graph(load_document(Path(__file__).resolve().parents[2] / "pipelines/examples/counter.yaml"), registry())
    with pytest.raises(OSError, match=r"^report directory /sys/kernel: (Permission denied|Operation not permitted)$"):
        run_mod.run_graph(g, report_dir="/sys/kernel", progress=False)


def test_an_unwritable_report_directory_is_refused_before_the_run(tmp_path, monkeypatch):
    """It was found only after the whole run (Permission denied: 'summary.json.tmp'), losing the
    outcome. Root ignores directory modes, so the probe's failure is simulated where it happens."""
    import tempfile as tf

    from nav_core import run as run_mod

    def refuse(*a, **k):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(tf, "NamedTemporaryFile", refuse)
    g = build_graph(load_document(Path(__file__).resolve().parents[2] / "pipelines/examples/counter.yaml"), registry())
    with pytest.raises(OSError, match=r"^report directory .*rep: Permission denied$"):
        run_mod.run_graph(g, report_dir=tmp_path / "rep", progress=False)


def test_a_full_disk_at_the_lock_is_one_line_exit_1_and_leaves_no_lock_file(tmp_path, monkeypatch, capsys):
    """An audit, on a full file system: the pid written into .navflow-run.lock failed unwrapped
    ("navflow: error: [Errno 28] No space left on device", exit 2, as if the command line were
    wrong) and left the empty lock file behind. The full disk is simulated where the pid is flushed."""
    import errno

    from nav_core import run as run_mod
    from nav_core.cli import main

    class FullDisk:
        def __init__(self, f):
            self._f = f

        def __getattr__(self, name):
            return getattr(self._f, name)

        def flush(self):
            raise OSError(errno.ENOSPC, "No space left on device")

    real_open = open
    monkeypatch.setattr(run_mod, "open", lambda *a, **k: FullDisk(real_open(*a, **k)), raising=False)
    rep = tmp_path / "rep"
    counter = str(Path(__file__).resolve().parents[2] / "pipelines/examples/counter.yaml")
    assert main(["run", counter, "--report", str(rep), "--frames", "3"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"navflow: error: report directory {rep}: cannot write {rep / run_mod.LOCK_NAME}: "
                   f"No space left on device"], err
    assert sorted(p.name for p in rep.iterdir()) == []  # no lock file, no summary.json


class BareReturn(Relay):
    """Returns the message itself instead of {port: message} (a plugin author's slip)."""

    def process(self, twist_in):
        return twist_in


class WrongPort(Relay):
    def process(self, twist_in):
        return {"twist_ot": twist_in}


@pytest.mark.parametrize("plugin, why", [
    (BareReturn, "node 'r': process() must return a dict {output port: message} or None, got Twist"),
    (WrongPort, "node 'r' emitted on unknown output 'twist_ot' (outputs: twist_out); did you mean 'twist_out'?"),
])
def test_a_process_that_returns_the_wrong_shape_is_named(write_yaml, plugin, why):
    # a bare message said "AttributeError: 'Twist' object has no attribute 'items'"
    reg = Registry(extra={"core.counter": Counter, "t.r": plugin}, use_entry_points=False)
    g = build_graph(load_document(write_yaml("w.yaml", """
        name: w
        nodes:
          a: {plugin: core.counter, params: {count: 3}}
          r: {plugin: t.r, inputs: {twist_in: a/twist}}
        """)), reg)
    res = LockstepExecutor(g).run()
    assert res.exit_code == 1 and res.reason == f"node 'r' failed: TypeError: {why}", res.reason


class UnwritableReport(Recorder):
    """outcome() works; report() writes where the disk refuses (a path under a regular file)."""

    def outcome(self):
        return {"kept_rows": len(self.received)}

    def report(self, report_dir):
        from nav_core.plugin import report_file

        (report_dir / "afile").write_text("x")
        with report_file(report_dir / "afile" / "rows.json") as f:
            f.write("[]")


def test_a_report_the_disk_refuses_names_the_file_keeps_the_outcome_and_exits_1(write_yaml, tmp_path):
    """A full disk (an audit used a 64 KB tmpfs): the outcome keys vanished with the report, the
    error named no file and the run exited 0; a summary.json that could not be written exited 2,
    as if the command line were wrong, and printed no outcome."""
    from nav_core.run import run_graph

    reg = Registry(extra={"core.counter": Counter, "t.unwritable": UnwritableReport}, use_entry_points=False)
    g = build_graph(load_document(write_yaml("u.yaml", """
        name: u
        nodes:
          a: {plugin: core.counter, params: {count: 3}}
          w: {plugin: t.unwritable, inputs: {msg: a/twist}}
        """)), reg)
    rep = tmp_path / "rep"
    res = run_graph(g, report_dir=rep, progress=False)
    s = json.loads((rep / "summary.json").read_text())
    assert res.exit_code == 1 and s["exit_code"] == 1 and s["kept_rows"] == 3
    assert f"cannot write {rep / 'afile' / 'rows.json'}" in s["report_errors"]["w"], s["report_errors"]
    assert res.warnings[0].startswith("node 'w' report() failed: NotADirectoryError: ")
    rep2 = tmp_path / "rep2"
    (rep2 / "summary.json.tmp").mkdir(parents=True)  # summary.json itself cannot be written
    res = run_graph(g, report_dir=rep2, progress=False)
    assert res.exit_code == 1 and res.summary["kept_rows"] == 3
    assert any(w.startswith("writing summary.json failed: ") and "summary.json" in w for w in res.warnings), res.warnings


def test_a_report_dir_is_one_runs_and_an_earlier_runs_files_do_not_linger(write_yaml, tmp_path):
    """An audit found an image-folder run's summary.json beside the trajectory.png of the simulator
    run before it, and the two hosts of a split pipeline given one --report overwriting each other's
    summary.json silently. Only what navflow wrote is cleared (a review: a first version listed every
    file modified during the run, a log tee'd into the directory included, and deleted it next time)."""
    import os
    import subprocess

    from nav_core.run import LOCK_NAME, run_graph

    reg = Registry(extra={"core.counter": Counter, "t.array_report": ArrayReport}, use_entry_points=False)
    with_rec = build_graph(load_document(write_yaml("a.yaml", """
        name: a
        nodes:
          a: {plugin: core.counter, params: {count: 3}}
          rec: {plugin: t.array_report, inputs: {msg: a/twist}}
        """)), reg)
    bare = build_graph(load_document(write_yaml("b.yaml", """
        name: b
        nodes:
          a: {plugin: core.counter, params: {count: 3}}
        """)), reg)
    rep = tmp_path / "rep"
    rep.mkdir()
    (rep / "notes.txt").write_text("mine")  # not navflow's: left alone, even when written during a run

    res = run_graph(with_rec, report_dir=rep, progress=False)
    assert res.summary["files"] == ["rec.jsonl", "summary.json"] and (rep / "rec.jsonl").is_file()
    (rep / "log.txt").write_text("a log")  # a `| tee rep/log.txt` of the run: not navflow's
    res = run_graph(bare, report_dir=rep, progress=False)
    assert res.summary["files"] == ["summary.json"]
    assert not (rep / "rec.jsonl").exists()
    assert (rep / "notes.txt").read_text() == "mine" and (rep / "log.txt").read_text() == "a log"
    # a listed file changed after that run's summary.json (edited, replaced) is kept
    run_graph(with_rec, report_dir=rep, progress=False)
    os.utime(rep / "summary.json", ns=(1, 1))
    run_graph(bare, report_dir=rep, progress=False)
    assert (rep / "rec.jsonl").exists()
    # another live process holds the directory's lock: refused before anything runs
    code = ("import fcntl, sys, time; f = open(sys.argv[1], 'a+'); fcntl.flock(f, fcntl.LOCK_EX); "
            "f.seek(0); f.truncate(); f.write('4242'); f.flush(); print('held', flush=True); time.sleep(60)")
    holder = subprocess.Popen([sys.executable, "-c", code, str(rep / LOCK_NAME)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(OSError, match="in use by another navflow run \\(pid 4242\\)"):
            run_graph(bare, report_dir=rep, progress=False)
    finally:
        holder.kill()
        holder.wait()
    # the kernel dropped the killed holder's lock: the next run takes it, and removes the file after
    assert (rep / LOCK_NAME).exists()
    assert run_graph(bare, report_dir=rep, progress=False).exit_code == 0
    assert not (rep / LOCK_NAME).exists()


def test_a_run_killed_before_its_summary_leaves_no_earlier_summary(write_yaml, tmp_path):
    """An audit: a run SIGKILLed into a report directory left the previous run's summary.json (goal
    reached, its files listed) beside this run's partial files, which it had already cleared: the
    directory read as a finished, successful run. The earlier summary goes when the new run starts."""
    import os
    import signal
    import subprocess

    path = write_yaml("slow.yaml", """
        name: slow
        nodes:
          a: {plugin: core.counter, params: {count: 100000, rate_hz: 50}}
          rec: {plugin: core.recorder, inputs: {msg: a/twist}}
        """)
    rep = tmp_path / "rep"
    first = subprocess.run([sys.executable, "-m", "nav_core.cli", "run", str(path), "--executor", "realtime",
                            "--frames", "3", "--report", str(rep)], capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    assert json.loads((rep / "summary.json").read_text())["exit_code"] == 0
    (rep / "notes.txt").write_text("mine")
    run = subprocess.Popen([sys.executable, "-m", "nav_core.cli", "run", str(path), "--executor", "realtime",
                            "--report", str(rep)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        t0 = time.monotonic()
        while (rep / "summary.json").exists() and time.monotonic() - t0 < 60:  # cleared at its start
            time.sleep(0.02)
        assert not (rep / "summary.json").exists(), "the new run did not clear the earlier summary"
    finally:
        os.kill(run.pid, signal.SIGKILL)
        run.wait()
    assert run.returncode == -signal.SIGKILL
    assert not (rep / "summary.json").exists() and (rep / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("args, said", [
    (["--executor", "zenoh"], "the zenoh executor needs --host NAME"),
    (["--host", "nowhere"], "host 'nowhere' is not declared in "),
])
def test_a_command_line_mistake_leaves_the_previous_report_alone(write_yaml, tmp_path, args, said):
    """An audit: `navflow run P --executor zenoh --report DIR` without --host (exit 2) had already
    cleared DIR: the previous run's summary.json, trajectory and ranges were gone. The executor and
    host are checked before the report directory is touched."""
    import subprocess

    path = write_yaml("two.yaml", """
        name: two
        hosts: {robot: {listen: ["tcp/127.0.0.1:7999"]}, base: {connect: ["tcp/127.0.0.1:7999"]}}
        nodes:
          a: {plugin: core.counter, host: robot, params: {count: 3}}
          rec: {plugin: core.recorder, host: base, inputs: {msg: a/twist}}
        """)
    rep = tmp_path / "rep"
    cli = [sys.executable, "-m", "nav_core.cli", "run", str(path)]
    first = subprocess.run([*cli, "--executor", "lockstep", "--frames", "3", "--report", str(rep)], capture_output=True, text=True)
    assert first.returncode == 0, first.stderr
    before = {p.name: p.read_bytes() for p in rep.iterdir()}
    assert "summary.json" in before
    bad = subprocess.run([*cli, *args, "--frames", "3", "--report", str(rep)], capture_output=True, text=True)
    assert bad.returncode == 2 and said in bad.stderr, bad.stderr
    assert {p.name: p.read_bytes() for p in rep.iterdir()} == before
    fresh = tmp_path / "fresh"
    assert subprocess.run([*cli, *args, "--report", str(fresh)], capture_output=True, text=True).returncode == 2
    assert not fresh.exists()  # no empty directory left either

class MismatchedStereo(Counter):
    """A stereo driver whose right camera gives half-size frames (a user's driver plugin)."""

    stereo = Output(StereoPair)

    def process(self):
        out = super().process()
        img = np.zeros((240, 320, 3), np.uint8)
        out["stereo"] = StereoPair(left=Image(data=img), right=Image(data=img[::2, ::2]))
        return out


@pytest.mark.parametrize("executor", ["lockstep", "inline", "threads"])
def test_a_message_built_with_fields_that_do_not_go_together_fails_its_node_in_one_line(write_yaml, executor):
    """A driver building a stereo pair of a 320x240 and a 160x120 image: the stereo chain measured a
    confident range from it ("valid": true). The pair is refused where it is built, and the run's
    reason is one line (pydantic's ValidationError text is four)."""
    g = build_graph(load_document(write_yaml("s.yaml", """
        name: s
        nodes:
          cam: {plugin: t.mismatched_stereo, params: {rate_hz: 200}}
          log: {plugin: core.recorder, inputs: {msg: cam/stereo}}
        """)), Registry(extra={"t.mismatched_stereo": MismatchedStereo, "core.recorder": Recorder},
                        use_entry_points=False))
    ex = LockstepExecutor(g) if executor == "lockstep" else RealtimeExecutor(g, inline=executor == "inline")
    res = _run_bounded(ex, frames=50)
    assert res.exit_code == 1 and res.error_node == "cam", res.reason
    assert "\n" not in res.reason, res.reason
    assert res.reason == ("node 'cam' failed: ValidationError: StereoPair: the right image is 160x120 bgr8 but the "
                          "left image is 320x240 bgr8: the two cameras of a pair must give images of one size and encoding")


def test_a_failure_is_worded_in_one_line_with_what_was_received():
    """exception_text words every failure the run names: pydantic's text is four lines without it."""
    from pydantic import BaseModel, field_validator

    from nav_core.errors import exception_text
    from schemas.messages import Twist

    class Lines(BaseModel):
        x: int

        @field_validator("x")
        @classmethod
        def _two_lines(cls, v):
            raise ValueError("line one\nline two")

    with pytest.raises(Exception) as bad_type:
        Twist(v="abc")
    assert exception_text(bad_type.value) == ("ValidationError: Twist: v: Input should be a valid number, unable to "
                                              "parse string as a number (got 'abc')")
    with pytest.raises(Exception) as two_lines:
        Lines(x=1)
    assert exception_text(two_lines.value) == "ValidationError: Lines: x: line one line two (got 1)"
    assert exception_text(RuntimeError("camera\n  gone")) == "RuntimeError: camera gone"
