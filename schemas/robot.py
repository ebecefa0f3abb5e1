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
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator

_LENGTH_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "km": 1000.0}
_ANGLE_UNITS = {"rad": 1.0, "deg": math.pi / 180.0, "°": math.pi / 180.0}
_QTY = re.compile(r"^\s*([-+]?\d*\.?\d+(?:[eE][-+]?\d+)?)\s*([a-zA-Z°]+)\s*$")


def _parse(value: Any, units: dict[str, float], kind: str) -> Any:
    if isinstance(value, str):
        m = _QTY.match(value)
        if not m or m.group(2) not in units:
            raise ValueError(f"expected a {kind} such as '0.45', '45 cm' or '12 deg'; got {value!r} "
                             f"(units: {', '.join(units)})")
        return float(m.group(1)) * units[m.group(2)]
    return value


def parse_length(value: Any) -> Any:
    """``"45 cm"`` -> 0.45 (m); numbers pass through (already metres)."""
    return _parse(value, _LENGTH_UNITS, "length")


def parse_angle(value: Any) -> Any:
    """``"12 deg"`` -> 0.2094 (rad); numbers pass through (already radians)."""
    return _parse(value, _ANGLE_UNITS, "angle")


Length = Annotated[float, BeforeValidator(parse_length)]
Angle = Annotated[float, BeforeValidator(parse_angle)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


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
    volt_saturation: float = Field(10.0, gt=0, description="|V| above this gives no more speed (V)")
    speed_per_volt: float = Field(0.05, gt=0, description="track speed gain beyond the deadband (m/s per V)")
    pulley_radius_m: Length = Field(0.05, gt=0, description="radius of the potentiometer pulley (m)")
    pot_v_max: float = Field(5.0, gt=0, description="potentiometer voltage at the end of a ramp (V)")
    pot_noise_v: float = Field(0.02, ge=0, description="std of potentiometer noise (V)")


class Camera(_Model):
    """Camera rig on the robot: pinhole, square pixels, principal point at the image centre."""

    rig: Literal["mono", "parallel", "toed_in"] = "mono"
    baseline_m: Length = Field(0.0, ge=0, description="B, distance between the optical centres (m)")
    toe_in_rad: Angle = Field(0.0, ge=0, description="alpha, inward rotation of each camera (rad)")
    hfov_rad: Angle = Field(math.radians(48.8), gt=0, lt=math.pi, description="horizontal field of view")
    width: int = Field(320, ge=8, description="image width (px)")
    height: int = Field(240, ge=8, description="image height (px)")
    x_m: Length = Field(0.0, description="rig centre, x in the base frame (m)")
    y_m: Length = Field(0.0, description="rig centre, y in the base frame (m)")
    z_m: Length = Field(0.5, description="rig centre, z above the floor (m)")
    tilt_rad: Angle = Field(0.0, description="downward pitch of the optical axes (rad, positive down)")
    k1: float = Field(0.0, description="radial distortion coefficient k1 (OpenCV model)")
    k2: float = Field(0.0, description="radial distortion coefficient k2 (OpenCV model)")
    fps: float = Field(14.0, gt=0, description="frame rate (Hz)")


class Sonar(_Model):
    """A ring of ultrasonic range finders in a horizontal plane at ``z_m``.

    ``poses`` may be left empty with ``ring_radius_m`` set: sensor i then sits at yaw
    ``(i + 0.5) * 2 pi / count`` (CCW from the front), so that indices 0..3 are left of the front
    and count-4..count-1 right of it (atrv.md Eq. 13-14).
    """

    count: int = Field(ge=1)
    max_range_m: Length = Field(5.0, gt=0)
    min_range_m: Length = Field(0.0, ge=0)
    beam_width_rad: Angle = Field(math.radians(30.0), gt=0, description="full cone angle (rad)")
    poses: list[tuple[float, float, float]] = Field(default_factory=list, description="[x, y, yaw] (m, m, rad)")
    front_left: list[int] = Field(default_factory=list)
    front_right: list[int] = Field(default_factory=list)
    z_m: Length = Field(0.25, description="height of the sonar plane above the floor (m)")
    ring_radius_m: Length | None = Field(None, description="generate a ring of poses of this radius")
    noise_std_m: float = Field(0.01, ge=0, description="Gaussian range noise std (m)")
    max_incidence_rad: Angle = Field(math.radians(60.0), gt=0, description="no echo beyond this incidence")
    rays: int = Field(7, ge=1, description="rays sampling the beam cone")
    slot_s: float = Field(0.04, gt=0, description="duration of one firing slot (s)")
    schedule: list[list[int]] | None = Field(None, description="firing slots of indices; None = all at once")
    crosstalk: float = Field(1.0, ge=0, le=1, description="probability that a sensor hears the earlier echo "
                             "of a ring neighbour fired in the same slot (patrolbot.md 'Sonar obstacle avoidance')")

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
        return self


class RobotProfile(_Model):
    """A robot: footprint, drive, camera rig, optional sonar ring."""

    name: str
    footprint: Footprint = Field(default_factory=Footprint)
    drive: Drive = Field(default_factory=Drive)
    camera: Camera = Field(default_factory=Camera)
    sonar: Sonar | None = None


# --- world ------------------------------------------------------------------------------------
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


class Box(_Model):
    """A box obstacle. ``pose`` = [x, y, yaw] of its centre; it stands on the floor (+ ``z_m``)."""

    name: str
    preset: Literal["type_i", "type_ii", "four_colour"] | None = None
    size: tuple[Length, Length, Length] = Field((0.4, 0.4, 0.4), description="full extents x, y, z (m)")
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


class Ball(_Model):
    """A sphere (the PatrolBot's pink target), optionally moving along waypoints (loops)."""

    name: str = "ball"
    radius_m: Length = 0.1
    position: tuple[Length, Length] = (2.0, 0.0)
    z_m: Length | None = Field(None, description="centre height; None = resting on the floor")
    rgba: RGBA = (1.0, 0.4, 0.7, 1.0)
    waypoints: list[tuple[Length, Length]] = Field(default_factory=list, description="path after 'position'")
    speed_mps: float = Field(0.0, ge=0, description="speed along the waypoints (m/s)")
    loop: bool = True


class Chessboard(_Model):
    """A flat calibration chessboard standing vertically; ``pose`` = [x, y, z, yaw] of its centre.

    The board's normal is its local +x axis: yaw = pi faces a camera looking along +x.
    """

    name: str = "chessboard"
    squares: tuple[int, int] = Field((10, 7), description="squares along width and height")
    square_m: Length = 0.06
    pose: tuple[Length, Length, Length, Angle] = (1.0, 0.0, 0.5, math.pi)
    border_squares: float = Field(1.0, ge=0, description="white margin, in squares")


class Arena(_Model):
    """Rectangular room centred at ``centre``, with textured floor and walls."""

    length_m: Length = 10.0
    width_m: Length = 6.0
    centre: tuple[Length, Length] = (0.0, 0.0)
    wall_height_m: Length = 1.0
    wall_thickness_m: Length = 0.1
    walls: bool = True
    floor_texture: Literal["checker", "noise", "plain"] = "noise"
    wall_texture: Literal["checker", "noise", "plain"] = "noise"
    floor_rgb: tuple[float, float, float] = (0.45, 0.45, 0.42)
    wall_rgb: tuple[float, float, float] = (0.75, 0.75, 0.7)


class Lighting(_Model):
    """Lighting preset and scale: ``lab`` (even overhead), ``dim``, ``bright``, ``window`` (one side), ``diffuse`` (area lighting, faces within a few percent)."""

    preset: Literal["lab", "dim", "bright", "window", "diffuse"] = "lab"
    intensity: float = Field(1.0, ge=0, description="scale of every light's diffuse colour")


class Variation(_Model):
    """Seeded random variation within stated bounds (uniform, +-value)."""

    light_scale: float = Field(0.0, ge=0, le=1, description="+- relative light intensity")
    colour: float = Field(0.0, ge=0, le=0.5, description="+- added to each rgb component")
    position_m: float = Field(0.0, ge=0, description="+- on obstacle x and y (m)")
    yaw_rad: Angle = Field(0.0, ge=0, description="+- on obstacle yaw (rad)")


class GoalSpec(_Model):
    x: Length = 0.0
    y: Length = 0.0
    tolerance_m: Length = Field(0.2, gt=0)


class World(_Model):
    """A simulated world: arena, obstacles, target ball, chessboards, lighting, start and goal."""

    name: str = "world"
    arena: Arena = Field(default_factory=Arena)
    boxes: list[Box] = Field(default_factory=list)
    balls: list[Ball] = Field(default_factory=list)
    chessboards: list[Chessboard] = Field(default_factory=list)
    lighting: Lighting = Field(default_factory=Lighting)
    variation: Variation = Field(default_factory=Variation)
    start: tuple[Length, Length, Angle] = (0.0, 0.0, 0.0)
    goal: GoalSpec | None = None
    texture_seed: int = Field(7, description="seed of the procedural floor/wall textures")

    @model_validator(mode="after")
    def _unique(self) -> "World":
        names = [b.name for b in self.boxes] + [b.name for b in self.balls] + [c.name for c in self.chessboards]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"world {self.name!r}: duplicate object names {dup}")
        return self


def load_model_file(path: str | Path, model: type[BaseModel], what: str) -> Any:
    """Read a YAML file and validate it as ``model``; every error is one line naming the file and the
    line (``what FILE:LINE:COL: field: message``, several joined by ``; ``). ``what`` names the kind of
    file in messages ("world", "robot profile"). The YAML is read as pipelines are
    (:func:`nav_core.loader.parse_yaml`: marks kept, a duplicate key is an error)."""
    from pydantic import ValidationError

    from nav_core.errors import PipelineError, validation_message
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
        raise ValueError(f"{what} " + "; ".join(str(p) for p in e.problems)) from None
    try:
        return model.model_validate(data)
    except ValidationError as e:  # pydantic's text is a multi-line block with a URL and no line numbers
        doc = Document(data if isinstance(data, dict) else {}, marks, path)
        parts = []
        for err in e.errors():
            m = doc.mark(*(str(x) for x in err["loc"]))
            fld = ".".join(str(x) for x in err["loc"])
            parts.append(f"{m if m is not None else path}: {fld + ': ' if fld else ''}{validation_message(err, model)}")
        raise ValueError(f"{what} " + "; ".join(parts)) from None


def load_robot_profile(path: str | Path) -> RobotProfile:
    """Read and validate a robot profile YAML file (errors name the file)."""
    return load_model_file(path, RobotProfile, "robot profile")
