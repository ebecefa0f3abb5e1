"""``source.video``: frames of a video file through ``cv2.VideoCapture``.

Stamps are ``frame_index / fps`` in ns (the file's fps unless ``rate_hz`` is set), so a replay is
deterministic.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field

from nav_core.plugin import EndOfStream, Output, Plugin, PluginParams, path_param
from schemas.messages import Header, Image


class CaptureSource(Plugin):
    """Base of the sources that read a ``cv2.VideoCapture`` (video files, cameras)."""

    source = True

    @classmethod
    def output_encoding(cls, port: str, params: PluginParams) -> str | None:
        return ("mono8" if params.grayscale else "bgr8") if port == "image" else None

    def teardown(self) -> None:
        cap = getattr(self, "cap", None)
        if cap is not None:
            cap.release()
            self.cap = None


class VideoSource(CaptureSource):
    """Frames of a video file; loops or ends with EndOfStream."""

    source = True

    class Params(PluginParams):
        path: str = path_param(description="video file, relative to the YAML file that sets it")
        loop: bool = Field(False, description="rewind at the end instead of ending")
        rate_hz: float | None = Field(None, gt=0, description="frame rate (None: the file's fps)")
        grayscale: bool = Field(False, description="emit mono8")

    image = Output(Image, description="the frame, BGR (or mono8)")

    def setup(self) -> None:
        import cv2

        path = Path(self.ctx.resolve(self.params.path))
        if not path.is_file():
            raise FileNotFoundError(f"source.video: video file not found: {path}")
        self.cap = cv2.VideoCapture(str(path))
        if not self.cap.isOpened():
            raise ValueError(f"source.video: cannot open {path} (unsupported codec or corrupt file)")
        fps = self.cap.get(cv2.CAP_PROP_FPS)
        self.fps = self.params.rate_hz or (fps if fps and fps > 0 else 25.0)
        n = self.cap.get(cv2.CAP_PROP_FRAME_COUNT)  # 0 or -1 when the container does not say
        self.declared = int(n) if n and n > 0 else None
        self.path = path
        self.seq = 0
        self._checked_end = False
        if cv2.haveImageReader(str(path)) and (self.declared or 0) <= 1:  # a photo opens as a one-frame "video" (an
            # animated GIF has an image reader too, and its frames): the run ended after it, silently
            self.ctx.warn(f"{path} is a still image: it plays as one frame{' repeated' if self.params.loop else ''} "
                          f"(source.image_folder reads a folder of photos)")

    def rate_hz(self) -> float:
        return float(self.fps)

    def _check_end(self) -> None:
        """At the first end of the file: one warning if it ended well before the frame count its
        container declares (a cut-off or corrupt recording plays what it has, then ends as a
        normal end of stream). Decoders count a frame or two differently at the end, and a container
        without a count gets one estimated from its duration: 5 % slack."""
        if self._checked_end:
            return
        self._checked_end = True
        n = self.declared  # self.seq: the frames of the first pass (this is its end)
        if n and self.seq < n - max(2, int(0.05 * n)):
            self.ctx.warn(f"{self.path} ended after {self.seq} of the {n} frames its container declares "
                          f"(cut off or corrupt?)")

    def process(self) -> dict:
        import cv2

        ok, frame = self.cap.read()
        if not ok:
            if self.seq == 0:  # opened but not one frame decodes: an error, not an empty recording
                raise ValueError(f"source.video: {self.path} decoded no frame (cut off before its first "
                                 f"frame, or a codec this OpenCV cannot decode)")
            self._check_end()
            if not self.params.loop:
                raise EndOfStream(f"{self.seq} frames from {self.path}")
            self.cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
            ok, frame = self.cap.read()
            if not ok:
                raise ValueError(f"source.video: cannot rewind {self.path}")
        if self.params.grayscale:
            frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        msg = Image(header=Header(seq=self.seq, stamp_ns=int(round(self.seq * 1e9 / self.fps)), frame_id="camera"),
                    data=frame)
        self.seq += 1
        return {"image": msg}
