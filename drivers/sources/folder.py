"""``source.image_folder``: images (or left/right pairs) from files matched by glob patterns.

Files are read in natural order (``img_2`` before ``img_10``; left and right pairs by position, their
names' numbers checked to agree) and decoded from their bytes with ``cv2.imdecode`` (BGR). A sidecar YAML of camera parameters
(``K``, ``dist``, ``width``, ``height``, any extra keys such as ``baseline_m``) may be given; its
size is checked against the images. Stamps are ``index / rate_hz`` in ns (deterministic).

A poses file (``poses``: CSV with a header row naming at least ``x``, ``y`` and ``theta``, one row
per image in file order; an optional ``file`` column is checked against each image's name) gives
the robot's pose at each image (odometry frame, metres and radians, REP-103). The source then also
emits ``odom``: that pose, the distance travelled so far and the velocities between images, which
is what the monocular rig (stereo from motion, Eq. 8) needs from a folder of photos.
"""

from __future__ import annotations

import glob
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import Field

from nav_core.plugin import EndOfStream, Output, Plugin, PluginParams, path_param, report_file
from schemas.messages import Header, Image, Odometry, StereoPair


#: inside a JPEG scan an FF data byte is stuffed (FF 00) and restart markers (FF D0-D7) are part of it:
#: the scan ends at the first FF followed by anything else
_SCAN_END = re.compile(rb"\xff[^\x00\xd0-\xd7]")


def _jpeg_has_end(raw: bytes) -> bool:
    """Whether the JPEG image that starts ``raw`` (SOI) reaches its end-of-image marker (FF D9).

    Walks the marker segments and, after each start of scan (FF DA), its entropy-coded data, so a
    trailer after the image (a phone's motion-photo video, a second MPO image) is never read: any
    bytes there, FF D9 or FF DA included, are fine. A structure that is not a marker segment is left
    to the decoder (True).
    """
    n, pos = len(raw), 2
    while pos + 1 < n:
        if raw[pos] != 0xFF:
            return True  # not the marker layout this walk knows: cv2 decides
        m = raw[pos + 1]
        if m == 0xFF:  # fill byte before a marker
            pos += 1
        elif m == 0xD9:  # EOI
            return True
        elif 0xD0 <= m <= 0xD7 or m == 0x01:  # standalone markers
            pos += 2
        else:
            if pos + 4 > n:
                return False
            pos += 2 + int.from_bytes(raw[pos + 2:pos + 4], "big")
            if m == 0xDA:  # start of scan: skip its entropy-coded data
                end = _SCAN_END.search(raw, pos)
                if end is None:
                    return False
                pos = end.start()
    return False


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_problem(raw: bytes) -> str | None:
    """Why the PNG file ``raw`` cannot be whole (cut off, a chunk failing its CRC-32), or None.

    Walks the chunks up to IEND checking each CRC, as libpng will; bytes after IEND are ignored.
    libpng would print its own ``libpng error: ...`` line on stderr above ours; with this walk
    first it is not called on such a file.
    """
    import zlib

    n, pos = len(raw), len(_PNG_SIGNATURE)
    while True:
        if pos + 8 > n:
            return f"is truncated (its PNG data ends at byte {n} without an IEND chunk)"
        length = int.from_bytes(raw[pos:pos + 4], "big")
        kind = raw[pos + 4:pos + 8]
        end = pos + 12 + length
        name = kind.decode("latin-1") if kind.isalpha() else repr(kind)
        if length > 0x7FFFFFFF or not kind.isalpha():
            return f"is corrupt (no PNG chunk at byte {pos})"
        if end > n:
            return f"is truncated (its PNG chunk {name} at byte {pos} is cut off at byte {n})"
        if zlib.crc32(raw[pos + 4:end - 4]) != int.from_bytes(raw[end - 4:end], "big"):
            return f"is corrupt (its PNG chunk {name} at byte {pos} fails its CRC)"
        if kind == b"IEND":
            return None
        pos = end


def read_image(path: str | Path, grayscale: bool = False) -> np.ndarray:
    """Read one image file as (H, W, 3) uint8 BGR, or (H, W) with ``grayscale``.

    Raises ``FileNotFoundError`` / ``ValueError`` naming the file when it is missing or cannot be
    decoded.
    """
    import cv2

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"image file not found: {p}")
    raw = p.read_bytes()
    if not raw:  # OpenCV says "(-215:Assertion failed) !buf.empty() in function 'imdecode_'"
        raise ValueError(f"image file {p} is empty (0 bytes)")
    # libjpeg decodes a cut-off JPEG (grey from the cut down) and only prints "Premature end of JPEG file"
    if raw[:2] == b"\xff\xd8" and not _jpeg_has_end(raw):
        raise ValueError(f"image file {p} is truncated (its JPEG data has no end marker)")
    if raw[:8] == _PNG_SIGNATURE and (why := _png_problem(raw)):
        raise ValueError(f"image file {p} {why}")
    # from the bytes already read: cv2.imread of a path that is not UTF-8 (a name with bytes 0xff 0xfe)
    # crashed the process (SIGSEGV, no message)
    try:
        img = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_GRAYSCALE if grayscale else cv2.IMREAD_COLOR)
    except cv2.error as e:  # e.g. a header declaring more pixels than OpenCV's limit (2^30)
        why = str(e).strip().splitlines()[-1] if str(e).strip() else type(e).__name__
        raise ValueError(f"cannot decode image file {p}: {why}") from None
    if img is None:
        raise ValueError(f"cannot decode image file {p} (corrupt or not an image)")
    return img


def natural_key(path: Path) -> list:
    """Sort key that orders the numbers in a name by value: ``img_2`` before ``img_10``."""
    return [(0, int(t), t) if t.isdigit() else (1, 0, t) for t in re.split(r"(\d+)", path.name)] + [str(path)]


def list_images(pattern: str, base: Path) -> list[Path]:
    """The files matching ``pattern`` (relative patterns are taken from ``base``), in natural order
    (``img_2`` before ``img_10``; plain sorting played frame 10 second). Entries that are not files
    (a directory, a broken link) are left out: :func:`non_files` names them for the check."""
    return sorted((p for p in _matches(pattern, base) if p.is_file()), key=natural_key)


def non_files(pattern: str, base: Path) -> list[Path]:
    """Entries matching ``pattern`` that are not readable files (directories, broken links)."""
    return sorted((p for p in _matches(pattern, base) if not p.is_file()), key=natural_key)


def _matches(pattern: str, base: Path) -> list[Path]:
    pat = pattern if Path(pattern).is_absolute() else str(base / pattern)
    return [Path(p) for p in glob.glob(pat)]


def pair_mismatch(left: list[Path], right: list[Path]) -> str | None:
    """The first pair whose names carry different numbers (``left02.png`` with ``right03.png``: a
    frame missing on one side shifts every later pair), or None."""
    for i, (a, b) in enumerate(zip(left, right)):
        na, nb = re.findall(r"\d+", a.stem), re.findall(r"\d+", b.stem)
        if na and nb and [int(x) for x in na] != [int(x) for x in nb]:
            return (f"pair {i + 1} is {a.name} with {b.name}: their numbers differ (is a frame missing on one "
                    f"side?); pairs are taken in name order")
    return None


def load_poses(path: str | Path) -> tuple[np.ndarray, list[str] | None]:
    """The poses CSV: (N, 3) float64 ``x, y, theta`` per row, and the ``file`` column (or None).

    Raises ``FileNotFoundError`` / ``ValueError`` naming the file, and the line and column of a bad
    value.
    """
    import csv

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")  # a spreadsheet's "CSV UTF-8" starts with a BOM
    except OSError as e:
        raise FileNotFoundError(f"poses file {p}: {e.strerror}") from None
    except UnicodeDecodeError as e:
        raise ValueError(f"poses file {p} is not UTF-8 text ({e.reason} at byte {e.start})") from None
    rows = [(n, row) for n, row in enumerate(csv.reader(text.splitlines()), 1) if any(c.strip() for c in row)]
    if not rows:
        raise ValueError(f"poses file {p} is empty (expected a header row: x,y,theta)")
    head_line, head = rows[0]
    names = [c.strip().lower() for c in head]
    missing = [c for c in ("x", "y", "theta") if c not in names]
    if missing:
        raise ValueError(f"{p}:{head_line}: the header row names no column {', '.join(missing)} "
                         f"(expected x,y,theta, optionally file; got {','.join(names)})")
    twice = sorted({c for c in names if c and names.count(c) > 1})
    if twice:
        raise ValueError(f"{p}:{head_line}: the header row names {', '.join(twice)} more than once")
    cols = {c: names.index(c) for c in ("x", "y", "theta")}
    fcol = names.index("file") if "file" in names else None
    poses, files = [], []
    for line, row in rows[1:]:
        if len(row) != len(names):
            raise ValueError(f"{p}:{line}: {len(row)} values, the header has {len(names)}")
        vals = []
        for c in ("x", "y", "theta"):
            cell = row[cols[c]].strip()
            try:
                v = float(cell)
            except ValueError:
                v = math.nan
            if not math.isfinite(v):
                raise ValueError(f"{p}:{line}: {c} {cell!r} is not a finite number")
            vals.append(v)
        poses.append(vals)
        if fcol is not None:
            files.append(row[fcol].strip())
    if not poses:
        raise ValueError(f"poses file {p} has a header row but no poses")
    return np.array(poses, np.float64), (files if fcol is not None else None)


def _is_grey(img: np.ndarray) -> bool:
    """Whether a BGR image's three channels are equal (a grey photo read as colour)."""
    return img.ndim == 3 and bool(np.array_equal(img[..., 0], img[..., 1]) and np.array_equal(img[..., 1], img[..., 2]))


def load_camera_sidecar(path: str | Path) -> dict[str, Any]:
    """Camera parameters from a YAML sidecar: ``K`` (3x3), ``dist`` (k1 k2 p1 p2 [k3]), ``width``,
    ``height`` and any extra keys; errors name the file and the key."""
    import yaml

    from nav_core.loader import load_value

    p = Path(path)
    try:
        data = load_value(p.read_text()) or {}  # read as navflow reads every YAML file (1e-3 a number)
    except OSError as e:
        raise FileNotFoundError(f"camera sidecar {p}: {e.strerror}") from None
    except UnicodeDecodeError as e:
        raise ValueError(f"camera sidecar {p}: not UTF-8 text ({e.reason} at byte {e.start})") from None
    except yaml.YAMLError as e:
        m = getattr(e, "problem_mark", None)
        at = f":{m.line + 1}:{m.column + 1}" if m is not None else ""
        raise ValueError(f"camera sidecar {p}{at}: invalid YAML: {getattr(e, 'problem', None) or e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"camera sidecar {p}: expected a mapping, got {type(data).__name__}")
    out = dict(data)
    if "K" in data:
        K = np.asarray(data["K"], float)
        if K.shape != (3, 3):
            raise ValueError(f"camera sidecar {p}: K must be 3x3, got shape {K.shape}")
        out["K"] = K
    if "dist" in data:
        out["dist"] = np.asarray(data["dist"], float).ravel()
    return out


_LOOP_WITH_POSES = ("loop with poses would jump the robot back to the first pose on every lap (the monocular rig "
                    "would see a negative baseline and stop ranging): record a longer drive instead")


def _check_poses(path: Path, images: list[Path]) -> np.ndarray:
    """The poses of ``path`` for ``images``: one row per image, and each ``file`` (if given) naming it."""
    poses, files = load_poses(path)
    if len(poses) != len(images):
        raise ValueError(f"poses file {path} has {len(poses)} poses but {len(images)} images match: one per image")
    if files is not None:
        for k, (name, img) in enumerate(zip(files, images)):
            if name and Path(name).name != img.name:
                raise ValueError(f"poses file {path}: pose {k + 1} is for {name!r} but image {k + 1} (in name order) is "
                                 f"{img.name!r}")
    return poses


class ImageFolder(Plugin):
    """Images or stereo pairs from files; loops or ends with EndOfStream."""

    source = True

    class Params(PluginParams):
        pattern: str = path_param(kind="glob", description="glob of the images (the left images for pairs), relative to the YAML file that sets it")
        right_pattern: str | None = path_param(None, kind="glob", description="glob of the right images; set for stereo pairs")
        camera: str | None = path_param(None, description="sidecar YAML of camera parameters")
        loop: bool = Field(False, description="start again after the last file instead of ending")
        rate_hz: float = Field(10.0, gt=0, description="frame rate for stamps and the real-time executor")
        grayscale: bool = Field(False, description="read as mono8")
        poses: str | None = path_param(None, description="CSV of the robot's pose at each image (header x,y,theta "
                                       "[,file]; m, m, rad, odometry frame); set to emit odom")

    image = Output(Image, description="the image (left image of a pair)")
    stereo = Output(StereoPair, description="left/right pair when right_pattern is set")
    odom = Output(Odometry, description="the robot's pose at the image, from the poses file (when poses is set)")

    @classmethod
    def output_encoding(cls, port: str, params: PluginParams) -> str | None:
        return ("mono8" if params.grayscale else "bgr8") if port in ("image", "stereo") else None

    @classmethod
    def check_params(cls, params: PluginParams, ctx) -> list[tuple[str, str]]:
        """Besides the files existing: as many right files as left ones, and a poses file that
        parses and has one row per image (what setup would otherwise fail on)."""
        found = super().check_params(params, ctx)
        bad = {name for name, _ in found}
        if "pattern" in bad:
            return found
        left = list_images(params.pattern, ctx.base_for(params.pattern))
        for name, pat in (("pattern", params.pattern), ("right_pattern", params.right_pattern)):
            odd = non_files(pat, ctx.base_for(pat)) if pat and name not in bad else []
            if odd:
                first = odd[0]
                kind = ("a directory" if first.is_dir() else "a broken link" if first.is_symlink() and not first.exists()
                        else "not a regular file")
                many = f"{len(odd)} of the entries matching {pat!r} are not image files" if len(odd) > 1 else \
                    f"an entry matching {pat!r} is not an image file"
                found.append((name, f"{many}: {first} is {kind}"))
        if params.right_pattern and "right_pattern" not in bad:
            right = list_images(params.right_pattern, ctx.base_for(params.right_pattern))
            if len(right) != len(left):
                def files(n: int) -> str:
                    return f"{n} file{'' if n == 1 else 's'} match{'es' if n == 1 else ''}"

                found.append(("right_pattern", f"{files(len(right))} {params.right_pattern!r} but {files(len(left))} "
                                               f"pattern {params.pattern!r}: a pair needs one of each"))
            elif why := pair_mismatch(left, right):
                found.append(("right_pattern", why))
        if params.poses and params.loop:
            found.append(("loop", _LOOP_WITH_POSES))
        if params.poses and "poses" not in bad:
            try:
                _check_poses(ctx.resolve(params.poses), left)
            except (OSError, ValueError) as e:
                found.append(("poses", str(e)))
        return found

    def setup(self) -> None:
        p = self.params
        self.left = list_images(p.pattern, self.ctx.base_for(p.pattern))
        if not self.left:
            where = "" if Path(p.pattern).is_absolute() else f" (relative to {self.ctx.base_for(p.pattern)})"
            raise FileNotFoundError(f"source.image_folder: no file matches {p.pattern!r}{where}")
        self.right = list_images(p.right_pattern, self.ctx.base_for(p.right_pattern)) if p.right_pattern else []
        if p.right_pattern and len(self.right) != len(self.left):
            raise ValueError(f"source.image_folder: {len(self.left)} left files ({p.pattern!r}) but "
                             f"{len(self.right)} right files ({p.right_pattern!r})")
        self.camera = load_camera_sidecar(self.ctx.resolve(p.camera)) if p.camera else {}
        if p.poses and p.loop:
            raise ValueError(f"source.image_folder: {_LOOP_WITH_POSES}")
        self.poses = _check_poses(self.ctx.resolve(p.poses), self.left) if p.poses else None
        self.index = 0
        self.seq = 0
        self.first: tuple[tuple[int, int], Path] | None = None
        self.emitted: list[tuple[int, int, int]] = []  # (seq, stamp_ns, file index) per frame sent

    def _check_size(self, img: np.ndarray, path: Path, like: tuple[np.ndarray, Path] | None = None) -> None:
        """``img`` against the sidecar's size, against the first frame's (a camera does not change size
        mid-stream, and stages that compare frames assume it), and against ``like`` (a pair's left image)."""
        size = (img.shape[1], img.shape[0])
        if like is not None and (like[0].shape[1], like[0].shape[0]) != size:
            raise ValueError(f"{path}: right image is {size[0]}x{size[1]} but its left image {like[1]} is "
                             f"{like[0].shape[1]}x{like[0].shape[0]}")
        if self.first is None:
            self.first = (size, path)
        elif size != self.first[0]:
            raise ValueError(f"{path}: image is {size[0]}x{size[1]} but the first image {self.first[1]} was "
                             f"{self.first[0][0]}x{self.first[0][1]}; every image of a source must have one size")
        w, h = self.camera.get("width"), self.camera.get("height")
        if w is not None and h is not None and (img.shape[1], img.shape[0]) != (int(w), int(h)):
            raise ValueError(f"{path}: image is {img.shape[1]}x{img.shape[0]} but the camera sidecar "
                             f"{self.params.camera} says {w}x{h}")

    def process(self) -> dict:
        p = self.params
        if self.index >= len(self.left):
            if not p.loop:
                raise EndOfStream(f"{len(self.left)} images from {p.pattern!r}")
            self.index = 0
        i = self.index
        self.index += 1
        stamp = int(round(self.seq * 1e9 / p.rate_hz))
        left = read_image(self.left[i], p.grayscale)
        self._check_size(left, self.left[i])
        if self.seq == 0 and not p.grayscale and _is_grey(left):
            # read as BGR, a grey photo is three equal channels: every colour stage finds nothing in it,
            # frame after frame, and the run ends "fine" with no range
            self.ctx.warn(f"{self.left[i]} is a grey image (its three channels are equal): a colour threshold "
                          f"finds no object in it; for grey photos set grayscale: true and use a pipeline without "
                          f"colour stages")
        li = Image(header=Header(seq=self.seq, stamp_ns=stamp, frame_id="left"), data=left)
        out: dict[str, Any] = {"image": li}
        if self.right:
            right = read_image(self.right[i], p.grayscale)
            self._check_size(right, self.right[i], like=(left, self.left[i]))
            out["stereo"] = StereoPair(header=Header(seq=self.seq, stamp_ns=stamp, frame_id="stereo"), left=li,
                                       right=Image(header=Header(seq=self.seq, stamp_ns=stamp, frame_id="right"),
                                                   data=right))
        if self.poses is not None:
            out["odom"] = self._odom(i, stamp)
        self.emitted.append((self.seq, stamp, i))
        self.seq += 1
        return out

    def report(self, report_dir: Path) -> dict[str, Any]:
        """``<node id>.frames.jsonl``: which files each frame was, one line per frame sent
        (``seq``, ``stamp_ns``, ``left``, and ``right`` for a pair). Every message downstream keeps
        the frame's ``seq`` (``ranges.jsonl`` too), so a range is joined to its photo by it."""
        with report_file(report_dir / f"{self.ctx.node_id or 'camera'}.frames.jsonl") as f:
            for seq, stamp, i in self.emitted:
                rec = {"seq": seq, "stamp_ns": stamp, "left": str(self.left[i])}
                if self.right:
                    rec["right"] = str(self.right[i])
                f.write(json.dumps(rec) + "\n")
        return {}

    def _odom(self, i: int, stamp: int) -> Odometry:
        """Odometry at image ``i``: its pose, the path length from the first image (along the poses,
        in file order) and the velocities from image ``i - 1`` (0 at the first)."""
        x, y, theta = (float(v) for v in self.poses[i])
        steps = np.hypot(*np.diff(self.poses[:i + 1, :2], axis=0).T) if i else np.zeros(0)
        v = omega = 0.0
        if i:
            dt = 1.0 / self.params.rate_hz
            px, py, pth = self.poses[i - 1]
            heading = math.cos(pth) * (x - px) + math.sin(pth) * (y - py)  # signed: reversing is negative
            v = heading / dt
            omega = math.atan2(math.sin(theta - pth), math.cos(theta - pth)) / dt
        return Odometry(header=Header(seq=self.seq, stamp_ns=stamp, frame_id="odom"), x=x, y=y, theta=theta,
                        v=v, omega=omega, distance_m=float(steps.sum()))
