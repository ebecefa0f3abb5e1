"""How runs end when a node goes wrong, found in review: a teardown that raises after a normal end."""

import pytest

from nav_core.executors.lockstep import LockstepExecutor
from nav_core.executors.realtime import RealtimeExecutor
from nav_core.graph import build_graph
from nav_core.loader import load_document
from nav_core.registry import Registry
from plugins.core.basic import Counter, Recorder, Relay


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
    assert res.reason == f"node '{node}' teardown failed: {why}"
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
