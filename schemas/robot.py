"""Robot profiles and simulation worlds as pydantic models.

A robot profile (``pipelines/robots/*.yaml``) reaches plugins as ``ctx.robot``, the
``RobotProfile.model_dump()`` dict, with the keys ``name``, ``footprint``, ``drive``, ``camera`` and
``sonar`` (None when the robot has none). A world (``pipelines/worlds/*.yaml``) describes what the
MuJoCo simulator builds (``drivers.sim.world.build_mjcf``).

Lengths and angles are SI (m, rad) internally. YAML may give them as strings with a unit —
``"45 cm"``, ``"60 mm"``, ``"12 deg"``, ``"0.2 rad"`` — which are converted here, at the edge
(spec README "Conventions for all three"). Frames are REP-103: x forward, y left, z up, yaw CCW.

Examples
--------
>>> Camera(baseline_m="45 cm", hfov_rad="48.8 deg").baseline_m
0.45
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Annotated, Any, Callable, ClassVar, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, ValidationInfo, field_validator, \
    model_validator
from pydantic_core import InitErrorDetails

from schemas.numbers import non_finite_number

_LENGTH_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "km": 1000.0}
_ANGLE_UNITS = {"rad": 1.0, "deg": math.pi / 180.0, "°": math.pi / 180.0}
_QTY = re.compile(r"^\s*([-+]?\d*\.?\d+(?:[eE][-+]?\d+)?)\s*([a-zA-Z°]+)\s*$")


def _parse(value: Any, units: dict[str, float], kind: str) -> Any:
    if isinstance(value, str):
        m = _QTY.match(value)
        if not m or m.group(2) not in units:  # (the value itself: the error's "(got ...)")
            raise ValueError(f"expected {kind} (units: {', '.join(units)})")
        return float(m.group(1)) * units[m.group(2)]
    return value


def parse_length(value: Any) -> Any:
    """``"45 cm"`` -> 0.45 (m); numbers pass through (already metres)."""
    return _parse(value, _LENGTH_UNITS, "a length such as 0.45 (m), '45 cm' or '450 mm'")


def parse_angle(value: Any) -> Any:
    """``"12 deg"`` -> 0.2094 (rad); numbers pass through (already radians)."""
    return _parse(value, _ANGLE_UNITS, "an angle such as 0.21 (rad), '12 deg' or '0.21 rad'")


Length = Annotated[float, BeforeValidator(parse_length)]
Angle = Annotated[float, BeforeValidator(parse_angle)]
#: a length that must be positive (a size, a radius): MuJoCo refuses a geom of size 0 or less
PositiveLength = Annotated[float, BeforeValidator(parse_length), Field(gt=0)]

#: largest camera image side (px). MuJoCo renders each camera into an offscreen framebuffer of the
#: image's size: GL drivers cap its side (Mesa llvmpipe and most GPUs at 16384, older ones at 8192,
#: and beyond it MuJoCo fails with "framebuffer is not complete"), and every pixel is processed by
#: the per-pixel vision kernels each frame (a 4096 x 4096 BGR frame is 48 MB, per camera and tick).
#: 4096 covers real cameras (DCI 4K is 4096 x 2160) with room under every driver's cap; the papers'
#: cameras are 320 x 240 (atrv.md, robotank.md) and 640 x 480 (patrolbot.md).
MAX_IMAGE_PX = 4096


def located_error(title: str, problems: list[tuple[tuple[str | int, ...], str, Any]]) -> ValidationError:
    """A pydantic ``ValidationError`` of ``(loc, message, value)`` problems, each at its own ``loc``.

    Raised inside a model validator, pydantic prefixes the locs with the model's own place
    (pydantic-core "support for raising ValidationError directly"), so a check that needs several
    fields (a duplicate name, a pose outside the room) names the one item at fault, and reaches
    ``file:line:col`` through the same path as a field's own error."""
    return ValidationError.from_exception_data(title, [
        InitErrorDetails(type="value_error", loc=loc, input=value, ctx={"error": ValueError(msg)})
        for loc, msg, value in problems])


def _deg(rad: float) -> str:
    return f"{math.degrees(rad):.1f} deg"


class _Model(BaseModel):
    """A part of a robot profile or a world: no number in it may be NaN or infinite (a NaN speed
    limit or an infinite one was taken, and every bound compared false or passed), in the params
    check's words (:class:`nav_core.plugin.PluginParams`), at the number itself."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    _kind: ClassVar[str] = "robot profile"

    @field_validator("*", mode="before")
    @classmethod
    def _finite(cls, v: Any, info: ValidationInfo) -> Any:
        field = cls.model_fields.get(info.field_name or "")
        into = field is not None and getattr(field.annotation, "__origin__", None) is dict
        takes_text = field is None or "str" in str(field.annotation)  # a name may be 'nan'
        bad = _non_finite(v, (), into, text=not takes_text)
        if bad:
            raise located_error(cls.__name__, [
                (loc, f"{'NaN' if x != x else 'inf' if x > 0 else '-inf'} is not a number a {cls._kind} can take", x)
                for loc, x in bad])
        return v


def _non_finite(v: Any, loc: tuple[int | str, ...], into_dicts: bool,
                text: bool = True) -> list[tuple[tuple[int | str, ...], float]]:
    """``(loc, value)`` of every NaN or infinity in a raw value (a number, a ``nan`` / ``inf`` text
    pydantic would read as one unless the field takes ``text``, or lists of them; the values of a
    mapping with ``into_dicts``: a model's own mapping is checked by the model)."""
    if isinstance(v, (float, str)):
        x = non_finite_number(v, text)
        return [] if x is None else [(loc, x)]
    if isinstance(v, (list, tuple)):
        return [hit for i, x in enumerate(v) for hit in _non_finite(x, (*loc, i), False, text)]
    if isinstance(v, dict) and into_dicts:
        return [hit for k, x in v.items() for hit in _non_finite(x, (*loc, k), False, text)]
    return []


# --- robot profile --------------------------------------------------------------------------
class Footprint(_Model):
    """Bounding box of the robot body (m), centred on the base frame origin in x and y."""

    length_m: Length = Field(0.6, gt=0, description="extent along x (m)")
    width_m: Length = Field(0.5, gt=0, description="extent along y (m)")
    height_m: Length = Field(0.4, gt=0, description="extent along z (m)")


class Drive(_Model):
    """Drive train limits and the command interface (robotank.md "Kinematics")."""

    kind: Literal["diff", "skid", "tracks"] = "diff"
    max_v: float = Field(0.6, gt=0, description="max forward speed (m/s)")
    max_omega: float = Field(1.5, gt=0, description="max yaw rate (rad/s)")
    max_accel: float = Field(1.0, gt=0, description="max linear acceleration (m/s^2)")
    max_alpha: float = Field(3.0, gt=0, description="max angular acceleration (rad/s^2)")
    track_width_m: Length = Field(0.4, gt=0, description="L, distance between wheel/track centres (m)")
    command: Literal["twist", "track_voltage"] = "twist"
    wheel_radius_m: Length = Field(0.1, gt=0, description="wheel radius for encoder odometry (m)")
    encoder_noise: float = Field(0.01, ge=0, description="relative std of each wheel's distance increment")
    volt_max: float = Field(10.0, gt=0, description="servo amplifier input range +-volt_max (V)")
    volt_deadband: float = Field(0.0, ge=0, description="|V| below this gives no motion (V)")
    volt_saturation: float = Field(10.0, gt=0, validate_default=True,  # (checked against a deadband set alone)
                                   description="|V| above this gives no more speed (V)")
    speed_per_volt: float = Field(0.05, gt=0, description="track speed gain beyond the deadband (m/s per V)")
    pulley_radius_m: Length = Field(0.05, gt=0, description="radius of the potentiometer pulley (m)")
    pot_v_max: float = Field(5.0, gt=0, description="potentiometer voltage at the end of a ramp (V)")
    pot_noise_v: float = Field(0.02, ge=0, description="std of potentiometer noise (V)")

    @field_validator("volt_saturation")
    @classmethod
    def _saturation(cls, v: float, info: ValidationInfo) -> float:
        dead = info.data.get("volt_deadband")
        if dead is not None and v <= dead:
            raise ValueError(f"volt_saturation must be above volt_deadband = {dead:g} V: a track's speed grows "
                             f"from the deadband to the saturation (robotank.md 'Kinematics'), so below it the "
                             f"track would run backwards")
        return v


class Camera(_Model):
    """Camera rig on the robot: pinhole, square pixels, principal point at the image centre."""

    rig: Literal["mono", "parallel", "toed_in"] = "mono"
    baseline_m: Length = Field(0.0, ge=0, validate_default=True,
                               description="B, distance between the optical centres (m); > 0 for a stereo rig")
    toe_in_rad: Angle = Field(0.0, description="alpha, inward rotation of each camera (rad), in [0, pi/2)")
    hfov_rad: Angle = Field(math.radians(48.8), gt=0, lt=math.pi, description="horizontal field of view")
    width: int = Field(320, ge=8, description=f"image width (px), at most {MAX_IMAGE_PX}")
    height: int = Field(240, ge=8, description=f"image height (px), at most {MAX_IMAGE_PX}")
    x_m: Length = Field(0.0, description="rig centre, x in the base frame (m)")
    y_m: Length = Field(0.0, description="rig centre, y in the base frame (m)")
    z_m: Length = Field(0.5, description="rig centre, z above the floor (m), > 0")
    tilt_rad: Angle = Field(0.0, description="downward pitch of the optical axes (rad, positive down), in (-pi/2, pi/2)")
    k1: float = Field(0.0, description="radial distortion coefficient k1 (OpenCV model)")
    k2: float = Field(0.0, description="radial distortion coefficient k2 (OpenCV model)")
    fps: float = Field(14.0, gt=0, description="frame rate (Hz)")

    @field_validator("baseline_m")
    @classmethod
    def _baseline(cls, v: float, info: ValidationInfo) -> float:
        rig = info.data.get("rig")
        if rig in ("parallel", "toed_in") and v <= 0:
            raise ValueError(f"a {rig} stereo rig needs baseline_m > 0, the distance between its two optical "
                             f"centres (the ATRV-mini's is '45 cm'): at 0 both cameras see the same image and "
                             f"no range can be measured; for one camera use rig: mono")
        return v

    @field_validator("toe_in_rad")
    @classmethod
    def _toe_in(cls, v: float) -> float:
        if not 0 <= v < math.pi / 2:
            raise ValueError(f"toe_in_rad must be in [0, 90) deg, i.e. [0, pi/2) rad: each camera turns inward "
                             f"by it (the ATRV-mini's '12 deg'), and at 90 deg it looks along the baseline; "
                             f"this is {_deg(v)}")
        return v

    @field_validator("tilt_rad")
    @classmethod
    def _tilt(cls, v: float) -> float:
        if not -math.pi / 2 < v < math.pi / 2:
            raise ValueError(f"tilt_rad must be in (-90, 90) deg, i.e. (-pi/2, pi/2) rad, positive looking down: "
                             f"at +-90 deg the optical axes are vertical and beyond they look backwards; "
                             f"this is {_deg(v)}")
        return v

    @field_validator("z_m")
    @classmethod
    def _above_floor(cls, v: float) -> float:
        if v <= 0:
            raise ValueError("the rig must be above the floor: z_m > 0 (m, e.g. '60 cm')")
        return v

    @field_validator("width", "height")
    @classmethod
    def _image_size(cls, v: int, info: ValidationInfo) -> int:
        if v > MAX_IMAGE_PX:
            raise ValueError(f"{info.field_name} may be at most {MAX_IMAGE_PX} px: the simulator renders each "
                             f"camera into a GL framebuffer of the image's size, which GL drivers cap, and the "
                             f"vision stages process every pixel of every frame")
        return v


class Sonar(_Model):
    """A ring of ultrasonic range finders in a horizontal plane at ``z_m``.

    ``poses`` may be left empty with ``ring_radius_m`` set: sensor i then sits at yaw
    ``(i + 0.5) * 2 pi / count`` (CCW from the front), so that indices 0..3 are left of the front
    and count-4..count-1 right of it (atrv.md Eq. 13-14).
    """

    count: int = Field(ge=1)
    max_range_m: Length = Field(5.0, gt=0)
    min_range_m: Length = Field(0.0, ge=0, description="ranges below this are invalid (m); < max_range_m")
    beam_width_rad: Angle = Field(math.radians(30.0), gt=0, lt=math.pi, description="full cone angle (rad)")
    poses: list[tuple[float, float, float]] = Field(default_factory=list, description="[x, y, yaw] (m, m, rad)")
    front_left: list[int] = Field(default_factory=list)
    front_right: list[int] = Field(default_factory=list)
    z_m: Length = Field(0.25, gt=0, description="height of the sonar plane above the floor (m)")
    ring_radius_m: Length | None = Field(None, description="generate a ring of poses of this radius")
    noise_std_m: float = Field(0.01, ge=0, description="Gaussian range noise std (m)")
    max_incidence_rad: Angle = Field(math.radians(60.0), gt=0, le=math.pi / 2,
                                     description="no echo beyond this incidence (rad, at most pi/2)")
    rays: int = Field(7, ge=1, description="rays sampling the beam cone")
    slot_s: float = Field(0.04, gt=0, description="duration of one firing slot (s)")
    schedule: list[list[int]] | None = Field(None, description="firing slots of indices; None = all at once")
    crosstalk: float = Field(1.0, ge=0, le=1, description="probability that a sensor hears the earlier echo "
                             "of a ring neighbour fired in the same slot (patrolbot.md 'Sonar obstacle avoidance')")

    @field_validator("min_range_m")
    @classmethod
    def _min_below_max(cls, v: float, info: ValidationInfo) -> float:
        top = info.data.get("max_range_m")
        if top is not None and v >= top:
            raise ValueError(f"min_range_m must be less than max_range_m = {top:g} m: every echo would be "
                             f"invalid (below the minimum or beyond the maximum)")
        return v

    @field_validator("schedule")
    @classmethod
    def _schedule(cls, v: list[list[int]] | None, info: ValidationInfo) -> list[list[int]] | None:
        count = info.data.get("count")
        why = schedule_problem(v, count) if count is not None else None
        if why:
            raise ValueError(why)
        return v

    @model_validator(mode="after")
    def _ring(self) -> "Sonar":
        if not self.poses:
            if self.ring_radius_m is None:
                raise ValueError("sonar: give 'poses' or 'ring_radius_m'")
            step = 2 * math.pi / self.count
            poses = [(self.ring_radius_m * math.cos((i + 0.5) * step),
                      self.ring_radius_m * math.sin((i + 0.5) * step),
                      math.atan2(math.sin((i + 0.5) * step), math.cos((i + 0.5) * step)))
                     for i in range(self.count)]
            object.__setattr__(self, "poses", poses)
        if len(self.poses) != self.count:
            raise ValueError(f"sonar: {len(self.poses)} poses for count={self.count}")
        for name in ("front_left", "front_right"):
            bad = [i for i in getattr(self, name) if not 0 <= i < self.count]
            if bad:
                raise ValueError(f"sonar.{name}: indices {bad} outside 0..{self.count - 1}")
        if (why := unfired_front(self.schedule, self)) is not None:
            raise ValueError(f"sonar.schedule {why}")
        return self


def schedule_problem(schedule: list[list[int]] | None, count: int) -> str | None:
    """Why a sonar firing ``schedule`` (slots of indices) cannot fire a ring of ``count``, or None
    (as :func:`drivers.sim.sonar.slots_of` would refuse it, but before the run)."""
    seen: dict[int, int] = {}
    for k, group in enumerate(schedule or ()):
        for i in group:
            if not 0 <= i < count:
                return f"slot {k} fires sensor {i}, outside 0..{count - 1} (count = {count})"
            if i in seen:
                return f"sensor {i} is in slots {seen[i]} and {k}: each sensor fires once a scan"
            seen[i] = k
    return None


def unfired_front(schedule: list[list[int]] | None, sonar: Any) -> str | None:
    """Why a firing ``schedule`` leaves a front sonar of ``sonar`` (its ``front_left`` /
    ``front_right``) unfired, or None. An unfired sensor's reading is invalid every scan, and the
    motion algorithm reads an invalid front sonar as free space: the robot would drive into what
    only that sensor could see. None (every sensor at once) fires them all."""
    if schedule is None:
        return None
    fired = {i for group in schedule for i in group}
    missing = sorted(i for i in {*sonar.front_left, *sonar.front_right} if i not in fired)
    if not missing:
        return None
    return (f"never fires front sonar{'s' if len(missing) > 1 else ''} {missing} (sonar.front_left/front_right): "
            f"an unfired sensor is invalid every scan, and the motion algorithm reads it as free space; "
            f"put {'them' if len(missing) > 1 else 'it'} in a slot")


class RobotProfile(_Model):
    """A robot: footprint, drive, camera rig, optional sonar ring."""

    name: str
    footprint: Footprint = Field(default_factory=Footprint)
    drive: Drive = Field(default_factory=Drive)
    camera: Camera = Field(default_factory=Camera)
    sonar: Sonar | None = None

    #: how far beyond the footprint a sensor may sit (m): a ring or a camera on the body's edge
    ON_BODY_M: ClassVar[float] = 0.1

    @staticmethod
    def _body(info: ValidationInfo) -> tuple[float, float, str] | None:
        """(half length, half width, the wording) of the footprint grown by ON_BODY_M, or None."""
        fp, m = info.data.get("footprint"), RobotProfile.ON_BODY_M
        if fp is None:
            return None
        return (fp.length_m / 2 + m, fp.width_m / 2 + m,
                f"the robot's footprint ({fp.length_m:g} x {fp.width_m:g} m, centred on the base frame) by more "
                f"than {m:g} m: a sensor sits on the body")

    @field_validator("camera")
    @classmethod
    def _camera_on_the_body(cls, cam: "Camera", info: ValidationInfo) -> "Camera":
        """A camera 100 m ahead, or a 50 m baseline, passed: the simulator rendered from there."""
        body = cls._body(info)
        half_b = cam.baseline_m / 2 if cam.rig != "mono" else 0.0
        if body is not None and (abs(cam.x_m) > body[0] or abs(cam.y_m) + half_b > body[1]):
            where = f"{cam.y_m:g} +- {half_b:g}" if cam.y_m else f"+-{half_b:g}"
            raise ValueError(f"the cameras at x = {cam.x_m:g} m, y = {where} m lie outside {body[2]} (check "
                             f"camera.x_m / camera.y_m / camera.baseline_m)")
        return cam

    @field_validator("sonar")
    @classmethod
    def _sonar_on_the_body(cls, sonar: "Sonar | None", info: ValidationInfo) -> "Sonar | None":
        """A sonar ring of radius 3 m passed: the simulator cast its rays from 3 m out, and a
        sonar-only run drove into boxes nearer than that."""
        body = cls._body(info)
        for i, (x, y, _) in enumerate(sonar.poses if sonar is not None and body is not None else ()):
            if abs(x) > body[0] or abs(y) > body[1]:
                raise ValueError(f"sonar {i} at ({x:.3g}, {y:.3g}) m lies outside {body[2]} (check sonar.poses / "
                                 f"sonar.ring_radius_m)")
        return sonar


# --- world ------------------------------------------------------------------------------------
class _WorldModel(_Model):
    """A part of a world. Every comparison with a NaN is false, so a NaN pose passed as "overlaps the
    robot's footprint" and a NaN goal as "not inside the arena": refused at the number itself
    (:meth:`_Model._finite`), the geometric checks never see it."""

    _kind: ClassVar[str] = "world"


RGBA = tuple[float, float, float, float]
FACE_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")

# ATRV obstacles (atrv.md "Robot and sensors"): size (m) and default colour.
BOX_PRESETS: dict[str, dict[str, Any]] = {
    "type_i": {"size": (0.5, 0.6, 0.3), "rgba": (0.55, 0.35, 0.2, 1.0)},
    "type_ii": {"size": (0.4, 0.3, 0.2), "rgba": (0.95, 0.85, 0.05, 1.0)},
    "four_colour": {"size": (0.4, 0.4, 0.4), "rgba": (0.5, 0.5, 0.5, 1.0),
                    "faces": {"+x": (0.9, 0.1, 0.1, 1), "-y": (0.1, 0.7, 0.1, 1),
                              "-x": (0.1, 0.2, 0.9, 1), "+y": (0.95, 0.85, 0.05, 1)}},
}


class Box(_WorldModel):
    """A box obstacle. ``pose`` = [x, y, yaw] of its centre; it stands on the floor (+ ``z_m``)."""

    name: str
    preset: Literal["type_i", "type_ii", "four_colour"] | None = None
    size: tuple[PositiveLength, PositiveLength, PositiveLength] = Field(
        (0.4, 0.4, 0.4), description="full extents x, y, z (m), each > 0")
    pose: tuple[Length, Length, Angle] = (0.0, 0.0, 0.0)
    z_m: Length = Field(0.0, description="height of the bottom face above the floor (m)")
    rgba: RGBA = (0.6, 0.6, 0.6, 1.0)
    faces: dict[Literal["+x", "-x", "+y", "-y", "+z", "-z"], RGBA] = Field(
        default_factory=dict, description="per-face colours (face normal in the box frame)")
    vary: bool = Field(True, description="take part in the world's seeded variation")

    @model_validator(mode="before")
    @classmethod
    def _preset(cls, data: Any) -> Any:
        if isinstance(data, dict) and data.get("preset"):
            base = BOX_PRESETS.get(data["preset"])
            if base is not None:
                data = {**base, **data}
        return data


class Ball(_WorldModel):
    """A sphere (the PatrolBot's pink target), optionally moving along waypoints (loops)."""

    name: str = "ball"
    radius_m: Length = Field(0.1, gt=0, description="radius (m)")
    position: tuple[Length, Length] = (2.0, 0.0)
    z_m: Length | None = Field(None, description="centre height; None = resting on the floor")
    rgba: RGBA = (1.0, 0.4, 0.7, 1.0)
    waypoints: list[tuple[Length, Length]] = Field(default_factory=list, description="path after 'position'")
    speed_mps: float = Field(0.0, ge=0, description="speed along the waypoints (m/s)")
    loop: bool = True


class Chessboard(_WorldModel):
    """A flat calibration chessboard standing vertically; ``pose`` = [x, y, z, yaw] of its centre.

    The board's normal is its local +x axis: yaw = pi faces a camera looking along +x.
    """

    name: str = "chessboard"
    squares: tuple[Annotated[int, Field(ge=1)], Annotated[int, Field(ge=1)]] = Field(
        (10, 7), description="squares along width and height")
    square_m: Length = Field(0.06, gt=0, description="side of one square (m)")
    pose: tuple[Length, Length, Length, Angle] = (1.0, 0.0, 0.5, math.pi)
    border_squares: float = Field(1.0, ge=0, description="white margin, in squares")


class Arena(_WorldModel):
    """Rectangular room centred at ``centre``, with textured floor and walls."""

    length_m: Length = Field(10.0, gt=0, description="inner extent along x (m)")
    width_m: Length = Field(6.0, gt=0, description="inner extent along y (m)")
    centre: tuple[Length, Length] = (0.0, 0.0)
    wall_height_m: Length = Field(1.0, gt=0, description="(m)")
    wall_thickness_m: Length = Field(0.1, gt=0, description="(m)")
    walls: bool = True
    floor_texture: Literal["checker", "noise", "plain"] = "noise"
    wall_texture: Literal["checker", "noise", "plain"] = "noise"
    floor_rgb: tuple[float, float, float] = (0.45, 0.45, 0.42)
    wall_rgb: tuple[float, float, float] = (0.75, 0.75, 0.7)

    def bounds(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the room (m): the inner faces of its walls."""
        (cx, cy), hx, hy = self.centre, self.length_m / 2, self.width_m / 2
        return cx - hx, cx + hx, cy - hy, cy + hy

    def outside(self, x: float, y: float) -> str | None:
        """Why the point ``(x, y)`` is not strictly inside the room (walls are at its edges), or None."""
        x0, x1, y0, y1 = self.bounds()
        if x0 < x < x1 and y0 < y < y1:
            return None
        cx, cy = self.centre
        return (f"({x:g}, {y:g}) is not inside the arena, x in ({x0:g}, {x1:g}) and y in "
                f"({y0:g}, {y1:g}) m (arena centre ({cx:g}, {cy:g}), length_m {self.length_m:g}, "
                f"width_m {self.width_m:g})")


class Lighting(_WorldModel):
    """Lighting preset and scale: ``lab`` (even overhead), ``dim``, ``bright``, ``window`` (one side), ``diffuse`` (area lighting, faces within a few percent)."""

    preset: Literal["lab", "dim", "bright", "window", "diffuse"] = "lab"
    intensity: float = Field(1.0, ge=0, description="scale of every light's diffuse colour")


class Variation(_WorldModel):
    """Seeded random variation within stated bounds (uniform, +-value)."""

    light_scale: float = Field(0.0, ge=0, le=1, description="+- relative light intensity")
    colour: float = Field(0.0, ge=0, le=0.5, description="+- added to each rgb component")
    position_m: float = Field(0.0, ge=0, description="+- on obstacle x and y (m)")
    yaw_rad: Angle = Field(0.0, ge=0, description="+- on obstacle yaw (rad)")


class GoalSpec(_WorldModel):
    x: Length = 0.0
    y: Length = 0.0
    tolerance_m: Length = Field(0.2, gt=0)


class World(_WorldModel):
    """A simulated world: arena, obstacles, target ball, chessboards, lighting, start and goal."""

    name: str = "world"
    #: required: a world without one got a default 10 x 6 m room nobody chose (an empty world file
    #: passed check and ran to exit 0 with the robot never moving)
    arena: Arena = Field(description="the room: length_m, width_m, centre, walls")
    boxes: list[Box] = Field(default_factory=list)
    balls: list[Ball] = Field(default_factory=list)
    chessboards: list[Chessboard] = Field(default_factory=list)
    lighting: Lighting = Field(default_factory=Lighting)
    variation: Variation = Field(default_factory=Variation)
    start: tuple[Length, Length, Angle] = (0.0, 0.0, 0.0)
    goal: GoalSpec | None = None
    texture_seed: int = Field(7, description="seed of the procedural floor/wall textures")

    @model_validator(mode="after")
    def _placed(self) -> "World":
        """Every problem at the item at fault: start and goal inside the room, no two objects of one
        name (a name labels gt_mask and set_object_pose): the later of two at its ``name``."""
        found: list[tuple[tuple[str | int, ...], str, Any]] = []
        why = self.arena.outside(self.start[0], self.start[1])
        if why:
            found.append((("start",), f"the robot's start {why}", list(self.start)))
        if self.goal is not None and (why := self.arena.outside(self.goal.x, self.goal.y)):
            found.append((("goal",), f"the goal {why}: it cannot be reached", {"x": self.goal.x, "y": self.goal.y}))
        first: dict[str, str] = {}
        for kind in ("boxes", "balls", "chessboards"):
            for i, obj in enumerate(getattr(self, kind)):
                if obj.name in first:
                    found.append(((kind, i, "name"), f"{first[obj.name]} has this name too: a name labels its object "
                                  f"in gt_mask and Simulator.set_object_pose, so each must be unique", obj.name))
                else:
                    first[obj.name] = f"{kind}.{i}"
        if found:
            raise located_error("World", found)
        return self


class ModelFileError(ValueError):
    """The problems of one YAML file validated against a model, each a
    :class:`nav_core.errors.Problem` at its ``file:line:col``, in line order; as text,
    ``what FILE:LINE:COL: field: message``, several joined by ``; `` (an exception is one line)."""

    def __init__(self, what: str, problems: list[Any]):
        self.what = what
        self.problems = list(problems)
        super().__init__(f"{what} " + "; ".join(str(p) for p in self.problems))

    def lines(self) -> list[str]:
        """One ``what FILE:LINE:COL: field: message`` per problem (a check reports each on its own line)."""
        return [f"{self.what} {p}" for p in self.problems]


def load_model_file(path: str | Path, model: type[BaseModel], what: str,
                    check: Callable[[Any], list[tuple[tuple[str | int, ...], str, Any]]] | None = None) -> Any:
    """Read a YAML file and validate it as ``model``; raises :class:`ModelFileError` (a ValueError)
    with every problem at its line (``what FILE:LINE:COL: field: message``). ``what`` names the kind
    of file in messages ("world", "robot profile"). The YAML is read as pipelines are
    (:func:`nav_core.loader.parse_yaml`: marks kept, a duplicate key is an error), and pydantic's
    errors become problems as the pipeline's robot profile's do (:func:`nav_core.graph.pydantic_problems`).

    ``check``: a further check of the validated model that needs what the file does not hold (the
    simulator's robot footprint against the world's start), returning ``(loc, message, value)``
    problems; they are reported at their ``loc`` in this file, with the model's own."""
    import yaml

    from nav_core.errors import PipelineError, Problem
    from nav_core.graph import pydantic_problems
    from nav_core.loader import Document, parse_yaml

    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise FileNotFoundError(f"{what} {path}: {e.strerror}") from None
    except UnicodeDecodeError as e:
        raise ValueError(f"{what} {path}: not UTF-8 text (byte {e.start}: {e.reason})") from None
    try:
        data, marks = parse_yaml(text, str(path))
    except PipelineError as e:
        raise ModelFileError(what, e.problems) from None
    if data == {} and yaml.compose(text, Loader=yaml.SafeLoader) is None:  # nothing (or comments only): said
        # once, not as one "field required" per required field
        need = [f.alias or n for n, f in model.model_fields.items() if f.is_required()]
        raise ModelFileError(what, [Problem(marks.get(()), f"the file is empty: a {what} needs at least "
                                             f"{', '.join(f'{n}:' for n in need) or 'one key'}")])
    try:
        obj = model.model_validate(data)
        extra = check(obj) if check is not None else []
        if extra:
            raise located_error(model.__name__, extra)
        return obj
    except ValidationError as e:  # pydantic's text is a multi-line block with a URL and no line numbers
        doc = Document(data if isinstance(data, dict) else {}, marks, path)
        problems = pydantic_problems(e, doc, (), None, model=model)

        def order(p: Any) -> tuple:  # values in line order; then fields the file lacks (their mark is a parent's)
            at_value = p.mark is not None and tuple((p.field or "").split(".")) in marks
            return (0, p.mark.line, p.mark.col) if at_value else (1, 0, 0)

        problems.sort(key=order)  # (stable: pydantic's order among the missing ones)
        raise ModelFileError(what, problems) from None


def load_robot_profile(path: str | Path) -> RobotProfile:
    """Read and validate a robot profile YAML file (errors name the file)."""
    return load_model_file(path, RobotProfile, "robot profile")
