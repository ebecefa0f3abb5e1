"""``source.camera``: an OpenCV / V4L2 camera by device index.

A camera that stops delivering frames raises a clear error once no frame arrived for
``timeout_s`` (measured on the monotonic clock: this is the hardware edge). Stamps come from the
run's clock (``ctx.clock_ns``) when it ticks, else from the monotonic clock.
"""

from __future__ import annotations

import threading
import time
from typing import Any

from pydantic import Field

from drivers.sources.video import CaptureSource
from nav_core.plugin import Output, PluginParams
from schemas.messages import Header, Image

_LOG_LEVEL_LOCK = threading.Lock()


class CameraTimeout(RuntimeError):
    """The camera delivered no frame within the timeout."""


class CameraSource(CaptureSource):
    """Frames of a live camera."""

    source = True

    class Params(PluginParams):
        device: int = Field(0, ge=0, description="OpenCV device index (/dev/videoN)")
        width: int | None = Field(None, ge=1, description="requested width (px)")
        height: int | None = Field(None, ge=1, description="requested height (px)")
        fps: float = Field(15.0, gt=0, description="requested frame rate (Hz)")
        timeout_s: float = Field(2.0, ge=0, description="no frame for this long -> error")
        grayscale: bool = Field(False, description="emit mono8")

    image = Output(Image, description="the frame, BGR (or mono8)")

    def open_capture(self) -> Any:
        """The capture object (``cv2.VideoCapture``); a test may override it."""
        import cv2

        # OpenCV's own "[ WARN:0@0.01] ... can't open camera by index" lines would come before
        # navflow's one-line error (setup() says what failed); errors still print
        with _LOG_LEVEL_LOCK:  # the level is process-wide: two cameras opening at once restore in turn
            old = cv2.utils.logging.getLogLevel()
            cv2.utils.logging.setLogLevel(min(old, cv2.utils.logging.LOG_LEVEL_ERROR))  # lower is quieter
            try:
                return cv2.VideoCapture(self.params.device, cv2.CAP_V4L2)
            finally:
                cv2.utils.logging.setLogLevel(old)

    def setup(self) -> None:
        import cv2

        p = self.params
        self.cap = self.open_capture()
        if not self.cap.isOpened():
            raise RuntimeError(f"source.camera: cannot open camera device {p.device} (/dev/video{p.device}); "
                               f"check that it exists and is not used by another program")
        if p.width:
            self.cap.set(cv2.CAP_PROP_FRAME_WIDTH, p.width)
        if p.height:
            self.cap.set(cv2.CAP_PROP_FRAME_HEIGHT, p.height)
        self.cap.set(cv2.CAP_PROP_FPS, p.fps)
        self.last_frame = time.monotonic()
        self.seq = 0

    def rate_hz(self) -> float:
        return float(self.params.fps)

    def process(self) -> dict | None:
        import cv2

        ok, frame = self.cap.read()
        now = time.monotonic()
        if not ok or frame is None:
            if now - self.last_frame >= self.params.timeout_s:
                raise CameraTimeout(f"source.camera: device {self.params.device} delivered no frame for "
                                    f"{now - self.last_frame:.2f} s (timeout_s={self.params.timeout_s})")
            return None
        self.last_frame = now
        if self.params.grayscale and frame.ndim == 3:
            frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        stamp = int(self.ctx.clock_ns())  # the run's clock (tick 0 is 0 under lockstep, not "no clock")
        msg = Image(header=Header(seq=self.seq, stamp_ns=stamp, frame_id=f"camera{self.params.device}"), data=frame)
        self.seq += 1
        return {"image": msg}
