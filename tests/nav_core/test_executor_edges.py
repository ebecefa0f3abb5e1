"""Edge cases of the executors found in review: remote deliveries before setup, sources fed from
another host, normal stops raised inline, EndOfStream from a stage, cycles behind other nodes."""

import threading

import pytest

from nav_core.errors import PipelineError
from nav_core.executors.lockstep import LockstepExecutor
from nav_core.executors.realtime import RealtimeExecutor
from nav_core.graph import build_graph
from nav_core.loader import load_document
from nav_core.plugin import EndOfStream, Input, Output, Plugin
from nav_core.registry import Registry
from nav_helpers import Controller, Plant, Stopper
from plugins.core.basic import Counter, Recorder, Relay
from schemas.messages import Header, Twist


class Ender(Plugin):
    """A stage that (wrongly) raises EndOfStream."""

    twist_in = Input(Twist)
    twist_out = Output(Twist)

    def process(self, twist_in):
        raise EndOfStream("a stage cannot end a stream")


def registry():
    return Registry(extra={"core.counter": Counter, "core.relay": Relay, "core.recorder": Recorder,
                           "t.plant": Plant, "t.controller": Controller, "t.stopper": Stopper, "t.ender": Ender},
                    use_entry_points=False)


def graph(path):
    return build_graph(load_document(path), registry())


class FakeTransport:
    """In-process stand-in for a remote host: delivers the first message of every subscribed port at
    once, inside ``subscribe`` (before the executor has set its nodes up), the other ``n - 1`` from
    its own thread, then announces that the remote producers ended."""

    def __init__(self, n=5):
        self.n = n
        self.threads = []
        self.end_watchers = {}

    def open(self, pipeline, host):
        return self

    def publisher(self, node, port, congestion=None):
        self.congestion = getattr(self, "congestion", {})
        self.congestion[(node, port)] = congestion
        return lambda msg: None

    def subscribe(self, node, port, deliver, after=None, expect=None):
        def run(first, last):
            for i in range(first, last):
                deliver(Twist(header=Header(seq=i), v=1.0))
                if after is not None:
                    after()

        run(0, 1)
        th = threading.Thread(target=run, args=(1, self.n), daemon=True)
        self.threads.append(th)
        th.start()

    def announce(self, node):
        pass

    def watch(self, node, on_lost, on_alive=None):
        pass

    def watch_end(self, node, on_end):
        for th in self.threads:
            th.join()
        on_end(node, "end of stream")

    def wait_for_peers(self, nodes, timeout_s):
        return []

    def finish(self, node, reason):
        pass

    def close(self):
        pass


TWO_HOSTS = """
    name: two
    hosts: {a: {}, b: {}}
    nodes:
      src: {plugin: core.counter, host: a}
      log: {plugin: core.recorder, host: b, inputs: {msg: src/twist}}
    """


def test_remote_messages_that_arrive_before_setup_wait_for_it(write_yaml):
    ex = RealtimeExecutor(graph(write_yaml("two.yaml", TWO_HOSTS)), host="b", transport=FakeTransport(5))
    res = ex.run(duration_s=10)
    assert res.exit_code == 0, res.reason
    assert "remote producers ended" in res.reason
    assert len(ex.rts["log"].plugin.received) == 5


def test_a_source_fed_from_another_host_is_not_run_by_the_receive_thread(write_yaml):
    p = write_yaml("loop.yaml", """
        name: loop
        hosts: {robot: {}, laptop: {}}
        nodes:
          plant: {plugin: t.plant, host: robot, params: {ticks: 1000000}, inputs: {cmd: ctl/cmd}}
          ctl: {plugin: t.controller, host: laptop, inputs: {state: plant/state}}
        """)
    ex = RealtimeExecutor(graph(p), host="robot", transport=FakeTransport(200))
    ex.rts["plant"].plugin.rate_hz = lambda: 20.0
    res = ex.run(duration_s=0.5)
    assert res.exit_code == 0, res.reason
    assert res.metrics["plant"]["calls"] <= 15  # its own rate: ~10 calls, not thousands


def test_a_port_only_newest_only_consumers_read_across_hosts_drops_and_a_queued_one_blocks(write_yaml):
    """zenoh congestion per output: a peer that stops reading may cost a port whose remote readers
    keep only the newest message (latest, or fifo depth 1) samples, never block its producer; a
    port some remote reader queues (a recorder's fifo 1024) keeps zenoh's block."""
    p = write_yaml("cc.yaml", """
        name: cc
        hosts: {robot: {}, laptop: {}}
        nodes:
          plant: {plugin: t.plant, host: robot, params: {ticks: 3}, inputs: {cmd: ctl/cmd}}
          ctl: {plugin: t.controller, host: laptop, inputs: {state: plant/state}}
          rec: {plugin: core.recorder, host: laptop, inputs: {msg: plant/state}}
          src: {plugin: core.counter, host: robot, params: {count: 3}}
          follower: {plugin: t.plant, host: laptop, inputs: {cmd: src/twist}}
        """)
    t = FakeTransport(1)
    RealtimeExecutor(graph(p), host="robot", transport=t).run(duration_s=1.0)
    assert t.congestion == {("plant", "state"): None, ("src", "twist"): "drop"}, t.congestion


class SlowCounter(Counter):
    """A source whose every emit takes 30 ms (a camera driver on a loaded machine)."""

    def process(self):
        import time

        time.sleep(0.03)
        return super().process()


def test_a_realtime_source_that_falls_behind_its_rate_counts_the_ticks_it_skipped(write_yaml):
    # it reset its schedule silently: 391 of ~411 ticks in 20 s, every counter 0
    reg = Registry(extra={"t.slow": SlowCounter, "core.recorder": Recorder}, use_entry_points=False)
    p = write_yaml("slow.yaml", """
        name: slow
        nodes:
          src: {plugin: t.slow, params: {rate_hz: 200, count: 1000000}}
          rec: {plugin: core.recorder, inputs: {msg: src/twist}}
        """)
    res = RealtimeExecutor(build_graph(load_document(p), reg)).run(duration_s=0.6)
    src = res.metrics["src"]
    # each call sleeps >= 30 ms, so at most 0.6 / 0.03 + 1 calls fit, however fast the machine; a
    # loaded one makes fewer, never more (no lower bound beyond one: no wall-clock assumption)
    assert res.exit_code == 0 and 1 <= src["calls"] <= 21, src
    # 6 ticks of 200 Hz pass during every 30 ms call: at least 5 of them are skipped per call
    assert src["ticks_skipped"] >= 4 * src["calls"], src
    assert "ticks_skipped" not in res.metrics["rec"]
    lock = LockstepExecutor(build_graph(load_document(p), reg)).run(frames=3)
    assert lock.metrics["src"]["ticks_skipped"] == 0


def test_a_stop_raised_by_an_inline_consumer_is_a_normal_end(write_yaml):
    p = write_yaml("s.yaml", """
        name: s
        nodes:
          a: {plugin: core.counter, params: {rate_hz: 200}}
          stop: {plugin: t.stopper, params: {at: 4}, inputs: {twist_in: a/twist}}
        """)
    res = RealtimeExecutor(graph(p)).run(duration_s=10)
    assert res.exit_code == 0 and res.reason == "stopped: goal reached"


def test_end_of_stream_from_a_stage_is_a_clear_failure(write_yaml):
    p = write_yaml("e.yaml", """
        name: e
        nodes:
          a: {plugin: core.counter}
          bad: {plugin: t.ender, inputs: {twist_in: a/twist}}
        """)
    res = LockstepExecutor(graph(p)).run(frames=5)
    assert res.exit_code == 1 and res.error_node == "bad" and "non-source" in res.reason


def test_a_cycle_listed_after_its_consumer_is_reported_with_its_place(write_yaml):
    p = write_yaml("c.yaml", """
        name: c
        nodes:
          log: {plugin: core.recorder, inputs: {msg: a/twist_out}}
          a: {plugin: core.relay, inputs: {twist_in: b/twist_out}}
          b: {plugin: core.relay, inputs: {twist_in: a/twist_out}}
        """)
    with pytest.raises(PipelineError) as ei:
        graph(p)
    (prob,) = ei.value.problems
    assert str(prob).startswith(f"{p}:4:46: node 'a' inputs.twist_in:") and "a -> b -> a" in str(prob)
