"""Message models: the typed contracts that travel along the edges of a navflow graph.

Every message has a :class:`Header`; numpy fields are validated for dtype and shape. Units are SI
(metres, radians, seconds) and frames REP-103 (x forward, y left, z up) unless a field says
otherwise; pixel coordinates have their origin top-left, u right, v down.

A message type is registered by name in :data:`MESSAGE_TYPES` (the wire codec looks it up there);
``schema_version`` is bumped whenever a field changes meaning or layout.
"""

from __future__ import annotations

from typing import Callable, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from schemas.ndarray import NDArray

MESSAGE_TYPES: dict[str, type["Message"]] = {}


class Header(BaseModel):
    """Sequence number, time stamp and frame of a message."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    seq: int = Field(0, ge=0, description="monotonic sequence number per producing port")
    stamp_ns: int = Field(0, description="time of the data (sim or wall clock), nanoseconds")
    frame_id: str = Field("", description="coordinate frame or sensor name")


class Message(BaseModel):
    """Base of every message type. Subclasses register themselves by class name."""

    model_config = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True, defer_build=True)
    schema_version: ClassVar[int] = 1
    header: Header = Field(default_factory=Header)

    def __init_subclass__(cls, **kw):
        super().__init_subclass__(**kw)
        MESSAGE_TYPES[cls.__name__] = cls

    @classmethod
    def shape_problem(cls, shape: Callable[[str], tuple[int, ...]]) -> str | None:
        """What is wrong with the shapes of this type's arrays taken together, or None.

        Each array's own dtype and shape are its field's to check; this is for what relates them
        (a stereo pair's two images of one size, one score per point). ``shape(path)`` gives the
        shape of the array at a dotted field path (``"left.data"``). The wire codec calls it once
        per header it learns (the shapes are in the header), so a remote producer's malformed
        message is a ``DecodeError``, counted and dropped; the types that override it also run it
        as a model validator (``Message._check_shapes``, the one model validator the codec's format
        2 builds without), so a local producer's is a ``ValueError`` where it is built. A type made
        of such messages (StereoInterestPoints) is checked through its parts' validators locally.
        """
        return None

    def _check_shapes(self):
        problem = type(self).shape_problem(lambda path: _shape_at(self, path))
        if problem:
            raise ValueError(problem)
        return self

    @property
    def seq(self) -> int:
        return self.header.seq

    @property
    def stamp_ns(self) -> int:
        return self.header.stamp_ns


def _shape_at(msg: BaseModel, path: str) -> tuple[int, ...]:
    obj = msg
    for name in path.split("."):
        obj = getattr(obj, name)
    return tuple(obj.shape)


def _wh(shape: tuple[int, ...], encoding: bool = False) -> str:
    """``W x H`` of an image's shape, with ``encoding`` its mono8 / bgr8 (an (H, W, 3) image)."""
    return f"{shape[1]}x{shape[0]}" + ((" mono8" if len(shape) == 2 else " bgr8") if encoding else "")


def _lengths_problem(shape: Callable[[str], tuple[int, ...]], what: str, paths: tuple[str, ...],
                     optional: tuple[str, ...] = ()) -> str | None:
    """The first array of ``paths`` (and of ``optional``, which may also be empty) whose length is
    not that of ``paths[0]``, as a sentence, or None."""
    n = shape(paths[0])[0]
    for p in paths[1:] + optional:
        k = shape(p)[0]
        if k != n and not (p in optional and k == 0):
            return f"{what}: {p} has {k} entries but {paths[0]} has {n}: they must be of one length"
    return None


# --- images ---------------------------------------------------------------------------------
class Image(Message):
    """A camera image: H x W x 3 BGR or H x W mono, uint8."""

    data: NDArray["uint8", ((None, None, 3), (None, None))]

    @property
    def encoding(self) -> str:
        return "bgr8" if self.data.ndim == 3 else "mono8"

    @property
    def width(self) -> int:
        return int(self.data.shape[1])

    @property
    def height(self) -> int:
        return int(self.data.shape[0])


class StereoPair(Message):
    """A synchronised left/right pair (left is the reference camera)."""

    left: Image
    right: Image

    @classmethod
    def shape_problem(cls, shape):
        left, right = shape("left.data"), shape("right.data")
        if left != right:
            return (f"StereoPair: the right image is {_wh(right, True)} but the left image is {_wh(left, True)}: the "
                    f"two cameras of a pair must give images of one size and encoding")
        return None

    _shapes = model_validator(mode="after")(Message._check_shapes)


class DepthImage(Message):
    """Per-pixel depth along the optical axis, metres, float32 (NaN = no return)."""

    data: NDArray["float32", (None, None)]


class Mask(Message):
    """A label image: 0 = background, other values map to colour or class names."""

    data: NDArray["uint8", (None, None)]
    labels: dict[int, str] = Field(default_factory=dict, description="label value -> name")


class StereoMasks(Message):
    """Left and right label images of one stereo pair."""

    left: Mask
    right: Mask

    @classmethod
    def shape_problem(cls, shape):
        left, right = shape("left.data"), shape("right.data")
        if left != right:
            return f"StereoMasks: the right mask is {_wh(right)} but the left mask is {_wh(left)}: they must be of one size"
        return None

    _shapes = model_validator(mode="after")(Message._check_shapes)


# --- features -------------------------------------------------------------------------------
class InterestPoints(Message):
    """Interest points in pixel coordinates (u, v), with their interest values."""

    schema_version: ClassVar[int] = 2  # 2: split_u
    points: NDArray["float32", (None, 2)]
    scores: NDArray["float32", (None,)]
    region: NDArray["int32", (None,)] = Field(
        default_factory=lambda: np.zeros(0, np.int32), description="region index per point (-1 none)"
    )
    split_u: float | None = Field(
        None, description="regions mode: the column (px) between two objects side by side that got their own "
        "regions (region = 4 * (2 * label rank + side) + quadrant); None: one box per label")

    @classmethod
    def shape_problem(cls, shape):
        return _lengths_problem(shape, "InterestPoints", ("points", "scores"), ("region",))

    _shapes = model_validator(mode="after")(Message._check_shapes)


class StereoInterestPoints(Message):
    """Interest points of the left and right image of one pair."""

    schema_version: ClassVar[int] = 2  # 2: InterestPoints.split_u
    left: InterestPoints
    right: InterestPoints

    @classmethod
    def shape_problem(cls, shape):
        return (_lengths_problem(shape, "StereoInterestPoints", ("left.points", "left.scores"), ("left.region",))
                or _lengths_problem(shape, "StereoInterestPoints", ("right.points", "right.scores"), ("right.region",)))


class Correspondences(Message):
    """Matched pixel pairs: ``left[i]`` in the left image corresponds to ``right[i]``."""

    schema_version: ClassVar[int] = 2  # 2: split_u
    left: NDArray["float32", (None, 2)]
    right: NDArray["float32", (None, 2)]
    score: NDArray["float32", (None,)]
    method: str = ""
    image_width: int = 0
    image_height: int = 0
    split_u: float | None = Field(
        None, description="the right-image column (px) between two objects side by side at which the interest "
        "points were split (the right InterestPoints' split_u): the pairs left of it belong to one object, right "
        "of it to the other; None: no split upstream")

    @classmethod
    def shape_problem(cls, shape):
        return _lengths_problem(shape, "Correspondences", ("left", "right", "score"))

    _shapes = model_validator(mode="after")(Message._check_shapes)


class Disparity(Message):
    """A disparity map in pixels, float32, NaN where invalid (left image reference, x_R = x_L - d)."""

    data: NDArray["float32", (None, None)]
    num_disparities: int = Field(32, ge=1)
    min_disparity: int = 0


# --- perception results ---------------------------------------------------------------------
class RangeEstimate(Message):
    """One or more ranges to obstacles with their bearings.

    ``ranges`` are depths Z along the robot's x axis (m), ``bearings`` angles about z (rad, left
    positive), ``lateral`` the y offsets (m). ``valid`` is False with a ``reason`` when nothing
    could be measured.
    """

    ranges: NDArray["float64", (None,)] = Field(default_factory=lambda: np.zeros(0))
    bearings: NDArray["float64", (None,)] = Field(default_factory=lambda: np.zeros(0))
    lateral: NDArray["float64", (None,)] = Field(default_factory=lambda: np.zeros(0))
    free_left_m: float = Field(float("nan"), description="free lateral space left of the obstacle")
    free_right_m: float = Field(float("nan"), description="free lateral space right of the obstacle")
    depths: NDArray["float64", (None,)] = Field(
        default_factory=lambda: np.zeros(0),
        description="per-measurement depth Z_i (m) that ``ranges`` combine, in the order of the input points "
        "(NaN where invalid); empty when the stage has no per-point measurements")
    method: str = ""
    valid: bool = True
    reason: str = ""


class Obstacle(Message):
    """The closest obstacle found in a disparity map."""

    present: bool = False
    centroid_px: tuple[float, float] = (float("nan"), float("nan"))
    area_px: int = 0
    bbox: tuple[int, int, int, int] = Field((0, 0, 0, 0), description="u0, v0, width, height (px)")
    disparity_px: float = float("nan")
    depth_m: float = float("nan")
    lateral_m: float = float("nan")
    reason: str = ""


class Track(Message):
    """A tracked target in the image (CAMShift-style oriented box)."""

    centroid: tuple[float, float] = (float("nan"), float("nan"))
    box_center: tuple[float, float] = (float("nan"), float("nan"))
    box_size: tuple[float, float] = (0.0, 0.0)
    box_angle_rad: float = 0.0
    area_px: float = 0.0
    lost: bool = True
    recovered: bool = False
    image_width: int = 0
    image_height: int = 0


class SonarScan(Message):
    """A ring of sonar readings in the robot base frame.

    ``poses[i] = (x, y, yaw)`` of sensor i (m, m, rad); ``ranges`` in m (``max_range_m`` when no
    echo); ``valid`` False where a sensor gave nothing usable; ``fire_time_ns`` per sensor.
    """

    ranges: NDArray["float64", (None,)]
    poses: NDArray["float64", (None, 3)]
    valid: NDArray["bool", (None,)]
    fire_time_ns: NDArray["int64", (None,)]
    max_range_m: float = 5.0
    min_range_m: float = 0.0
    beam_width_rad: float = float(np.deg2rad(30.0))

    @classmethod
    def shape_problem(cls, shape):
        return _lengths_problem(shape, "SonarScan", ("ranges", "poses", "valid", "fire_time_ns"))

    _shapes = model_validator(mode="after")(Message._check_shapes)


# --- motion ---------------------------------------------------------------------------------
class Twist(Message):
    """Body velocity command or estimate: v (m/s, forward), omega (rad/s, CCW positive)."""

    v: float = 0.0
    omega: float = 0.0


class TrackCommand(Message):
    """Per-track command of a skid-steer vehicle, volts (±10 V) or normalised (±1)."""

    left: float = 0.0
    right: float = 0.0
    unit: Literal["volt", "normalised"] = "volt"


class Pose2D(Message):
    """Planar pose in the world (odom) frame: x, y (m), theta (rad)."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0


class Odometry(Message):
    """Dead-reckoned pose and velocity, with the distance travelled."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    v: float = 0.0
    omega: float = 0.0
    distance_m: float = 0.0
    left_m: float = 0.0
    right_m: float = 0.0


class Goal(Message):
    """A goal point in the world frame (m) with its arrival tolerance."""

    x: float = 0.0
    y: float = 0.0
    tolerance_m: float = Field(0.2, gt=0)


class BehaviorState(Message):
    """Which behaviour is in control and why (for logs, reports and UIs)."""

    active: str = ""
    reason: str = ""
    goal_reached: bool = False


# --- raw sensors and ground truth -----------------------------------------------------------
class PotentiometerReading(Message):
    """Raw voltages of the two track potentiometers (V)."""

    left_v: float = 0.0
    right_v: float = 0.0


class Collision(Message):
    """A contact between the robot and something in the world."""

    colliding: bool = False
    other: str = ""
    count: int = 0


def message_type(name: str) -> type[Message]:
    """Look up a message class by name (KeyError with the known names if absent)."""
    try:
        return MESSAGE_TYPES[name]
    except KeyError:
        raise KeyError(f"unknown message type {name!r}; known: {', '.join(sorted(MESSAGE_TYPES))}") from None
