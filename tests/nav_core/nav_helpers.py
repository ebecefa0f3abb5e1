"""Small plugins used only by the runtime tests (registered through Registry(extra=...))."""

from __future__ import annotations

from nav_core.plugin import EndOfStream, Input, Output, Plugin, PluginParams, StopPipeline
from nav_core.registry import Registry
from plugins.core.basic import Counter, Recorder, Relay
from schemas.messages import Header, Twist

TEARDOWNS: list[str] = []


class Plant(Plugin):
    """A source integrating a velocity command (latest feedback input): x += v * dt each tick."""

    source = True

    class Params(PluginParams):
        ticks: int = 10
        dt: float = 0.1
        rate_hz: float = 10.0

    cmd = Input(Twist, policy="latest", required=False)
    state = Output(Twist)

    def setup(self):
        self.x, self.n = 0.0, 0

    def process(self, cmd):
        if self.n >= self.params.ticks:
            raise EndOfStream("done")
        if cmd is not None:
            self.x += cmd.v * self.params.dt
        self.n += 1
        return {"state": Twist(header=Header(seq=self.n), v=self.x)}


class Controller(Plugin):
    """v = gain * (target - x)."""

    class Params(PluginParams):
        target: float = 1.0
        gain: float = 2.0

    state = Input(Twist)
    cmd = Output(Twist)

    def process(self, state):
        return {"cmd": Twist(header=state.header, v=self.params.gain * (self.params.target - state.v))}


class Boom(Plugin):
    """Raises on its n-th message."""

    class Params(PluginParams):
        at: int = 3

    twist_in = Input(Twist)
    twist_out = Output(Twist)

    def setup(self):
        self.n = 0

    def process(self, twist_in):
        self.n += 1
        if self.n >= self.params.at:
            raise RuntimeError("sensor exploded")
        return {"twist_out": twist_in}

    def teardown(self):
        TEARDOWNS.append("boom")


class MotionSink(Plugin):
    """Stands for a motor driver: records the last command; teardown commands zero."""

    cmd = Input(Twist)

    def setup(self):
        self.last = None

    def process(self, cmd):
        self.last = cmd.v
        return None

    def teardown(self):
        self.last = 0.0
        TEARDOWNS.append("sink-stopped")


class Hold(Plugin):
    """A pass-through that, on its ``at``-th message, sets ``HOLD["entered"]`` and blocks until
    ``HOLD["release"]`` is set (a stage that hangs)."""

    class Params(PluginParams):
        at: int = 3

    twist_in = Input(Twist)
    twist_out = Output(Twist)

    def setup(self):
        self.n = 0

    def process(self, twist_in):
        self.n += 1
        if self.n == self.params.at:
            HOLD["entered"].set()
            HOLD["release"].wait(30.0)
        return {"twist_out": twist_in}


HOLD: dict = {}


class Pair(Plugin):
    """Two inputs in one sync group; emits left.v + right.v for matched seqs."""

    left = Input(Twist, sync="pair", depth=8)
    right = Input(Twist, sync="pair", depth=8)
    out = Output(Twist)

    def process(self, left, right):
        assert left.header.seq == right.header.seq
        return {"out": Twist(header=left.header, v=left.v + right.v)}


class Stopper(Plugin):
    class Params(PluginParams):
        at: int = 5

    twist_in = Input(Twist)

    def process(self, twist_in):
        if twist_in.v >= self.params.at:
            raise StopPipeline("goal reached")


def registry() -> Registry:
    return Registry(extra={
        "core.counter": Counter, "core.relay": Relay, "core.recorder": Recorder,
        "t.plant": Plant, "t.controller": Controller, "t.boom": Boom, "t.sink": MotionSink, "t.pair": Pair,
        "t.stopper": Stopper, "t.hold": Hold,
    }, use_entry_points=False)
