"""Small general-purpose nodes: a counting source, a twist scaler and a recorder sink.

They are what runtime tests, benchmarks and the examples in the README wire together; none is
specific to a robot.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field

from nav_core.plugin import EndOfStream, Input, Output, Plugin, PluginParams, report_file
from schemas.messages import Header, Image, Message, Twist


class Counter(Plugin):
    """A source that emits a Twist per tick (v = tick index) and an optional test frame.

    The frame is seeded noise of ``width`` x ``height`` (``0`` disables it), so transport tests
    carry realistic payloads.
    """

    source = True

    class Params(PluginParams):
        count: int = Field(0, ge=0, description="ticks before end of stream (0 = unlimited)")
        rate_hz: float = Field(10.0, gt=0, description="rate under the real-time executor (Hz)")
        width: int = Field(0, ge=0, description="test frame width (px); 0 = no frame")
        height: int = Field(0, ge=0, description="test frame height (px)")

    twist = Output(Twist, description="v = tick index, omega = 0")
    frame = Output(Image, description="seeded test frame")

    def setup(self) -> None:
        self._seq = 0
        self._rng = np.random.default_rng(self.ctx.seed)

    def process(self) -> dict[str, Message]:
        if self.params.count and self._seq >= self.params.count:
            raise EndOfStream(f"counted {self.params.count} ticks")
        h = Header(seq=self._seq, stamp_ns=self.ctx.clock_ns(), frame_id=self.ctx.node_id)
        out: dict[str, Message] = {"twist": Twist(header=h, v=float(self._seq))}
        if self.params.width:
            shape = (self.params.height or self.params.width, self.params.width, 3)
            out["frame"] = Image(header=h, data=self._rng.integers(0, 256, shape, dtype=np.uint8))
        self._seq += 1
        return out


class Relay(Plugin):
    """Scales and clamps a Twist (a speed limiter)."""

    class Params(PluginParams):
        gain: float = Field(1.0, description="factor applied to v and omega")
        max_v: float = Field(math.inf, gt=0, description="|v| limit (m/s)")
        max_omega: float = Field(math.inf, gt=0, description="|omega| limit (rad/s)")

    twist_in = Input(Twist, policy="fifo", depth=16)
    twist_out = Output(Twist)

    def process(self, twist_in: Twist) -> dict[str, Message]:
        p = self.params
        v = max(-p.max_v, min(p.max_v, twist_in.v * p.gain))
        w = max(-p.max_omega, min(p.max_omega, twist_in.omega * p.gain))
        return {"twist_out": Twist(header=twist_in.header, v=v, omega=w)}


def _finite(x: Any) -> Any:
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, list):
        return [_finite(v) for v in x]
    return x


def scalar_fields(msg: Message) -> dict[str, Any]:
    """The JSON-representable non-array fields of a message, flattened one level."""
    out: dict[str, Any] = {"seq": msg.header.seq, "stamp_ns": msg.header.stamp_ns}
    for name in type(msg).model_fields:
        if name == "header":
            continue
        val = getattr(msg, name)
        if isinstance(val, np.ndarray):
            out[name] = _finite(val.tolist()) if val.size <= 64 else f"<{val.dtype} {val.shape}>"
        elif isinstance(val, Message):
            continue
        else:
            out[name] = _finite(list(val)) if isinstance(val, tuple) else _finite(val)
    return out


class Recorder(Plugin):
    """A sink that keeps the first ``keep`` messages it receives and writes them as JSON lines to
    the report.

    The file is ``<report>/<node id>.jsonl``: one object per message with its header and scalar
    fields (arrays of more than 64 elements are summarised by dtype and shape). It is written
    whole after the run (:func:`report_file`), never half. Messages past ``keep`` are not
    recorded: the first one is a warning on stderr, and summary.json counts them all in the
    node's ``dropped`` (``dropped_by_node``).
    """

    class Params(PluginParams):
        keep: int = Field(100_000, ge=1, description="messages kept in memory (later ones are counted "
                                                      "as dropped, with a warning)")

    msg = Input(Message, policy="fifo", depth=1024, description="any message type")

    def setup(self) -> None:
        self.received: list[Message] = []
        self.dropped_by_node = 0

    def process(self, msg: Message) -> None:
        if len(self.received) < self.params.keep:
            self.received.append(msg)
            return None
        if not self.dropped_by_node:
            self.ctx.warn(f"keep is {self.params.keep} messages: later ones are not recorded (counted as "
                          f"dropped in summary.json); raise params.keep to record them all")
        self.dropped_by_node += 1
        return None

    def report(self, report_dir: Path) -> dict[str, Any]:
        with report_file(report_dir / f"{self.ctx.node_id}.jsonl") as f:
            for m in self.received:
                f.write(json.dumps({"type": type(m).__name__, **scalar_fields(m)}, allow_nan=False) + "\n")
        return {}
