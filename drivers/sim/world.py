"""World YAML -> :class:`schemas.robot.World` -> MJCF text for the MuJoCo simulator.

The generated model is kinematic: the robot is a free body whose pose the simulator writes each
tick (no dynamics are integrated), obstacles and the target ball are mocap bodies (so that
``Simulator.set_object_pose`` can move them), walls are static geoms. Collision bits: robot and
obstacles/walls ``contype=conaffinity=1``; the floor, face skins, the chessboard and the ball do not
collide with the robot (reaching the ball is the PatrolBot's goal, not a crash).

Spec: shared/spec/atrv.md "Robot and sensors" (Type I / Type II obstacles, multi-colour obstacle),
patrolbot.md "Reported behaviour" (moving pink ball), robotank.md "Robot and sensors" (stereo rig).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from schemas.robot import FACE_NAMES, Ball, Box, RobotProfile, World, load_model_file

#: geom group of the robot's own body (hidden from its cameras)
ROBOT_GROUP = 3
#: thickness of the per-face colour skins (m)
SKIN_M = 0.001

# name -> list of (direction xyz, diffuse scale, is_directional)
_LIGHT_PRESETS: dict[str, tuple[float, float, list[tuple[tuple[float, float, float], float]]]] = {
    # ambient, headlight diffuse, directional lights (direction, diffuse)
    "lab": (0.3, 0.35, [((0.0, 0.0, -1.0), 0.35), ((0.6, 0.4, -0.7), 0.2), ((-0.6, -0.4, -0.7), 0.2)]),
    "dim": (0.15, 0.2, [((0.0, 0.0, -1.0), 0.2)]),
    "bright": (0.4, 0.45, [((0.0, 0.0, -1.0), 0.45), ((0.5, -0.3, -0.8), 0.3)]),
    "window": (0.2, 0.2, [((0.2, -1.0, -0.5), 0.7)]),
    # area lighting (overcast, large ceiling panels): mostly ambient, so the faces of a box differ in
    # brightness by a few percent only (top and front within Eq. 2's +-10 % band on Cb)
    "diffuse": (0.7, 0.15, [((0.0, 0.0, -1.0), 0.1)]),
}


def rect_corners(x: float, y: float, yaw: float, lx: float, ly: float) -> np.ndarray:
    """(4, 2) corners of a rectangle of extents ``lx, ly`` centred at ``(x, y)``, rotated by ``yaw``."""
    c, s = math.cos(yaw), math.sin(yaw)
    local = np.array([[lx, ly], [-lx, ly], [-lx, -ly], [lx, -ly]]) / 2
    return local @ np.array([[c, s], [-s, c]]) + np.array([x, y])


def _seg_dist(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-18), 0.0, 1.0))
    return float(np.hypot(*(p - (a + t * ab))))


def polygon_distance(p: np.ndarray, q: np.ndarray) -> float:
    """Distance between two convex polygons (0 when they overlap; separating-axis test)."""
    for poly in (p, q):
        for i in range(len(poly)):
            e = poly[(i + 1) % len(poly)] - poly[i]
            n = np.array([-e[1], e[0]])
            a, b = p @ n, q @ n
            if a.max() < b.min() or b.max() < a.min():
                break
        else:
            continue
        break
    else:
        return 0.0
    d = math.inf
    for P, Q in ((p, q), (q, p)):
        for pt in P:
            for i in range(len(Q)):
                d = min(d, _seg_dist(pt, Q[i], Q[(i + 1) % len(Q)]))
    return d


def start_problems(world: World, robot: RobotProfile) -> list[tuple[tuple[str | int, ...], str, Any]]:
    """Why the robot cannot start where ``world.start`` puts it, as ``(loc, message, value)`` in the
    world (:func:`schemas.robot.load_model_file`'s ``check``): its footprint at the start pose
    reaching into a wall or overlapping a box that stands in its height. Either is a contact from
    the first tick, and the simulator refuses every move that ends in contact, so the run would
    last to its time limit without moving (one collision, path length 0). A box that takes part
    in the world's variation is checked at the farthest the variation can move it: up to
    ``sqrt(2) * position_m`` (x and y each drawn within +-position_m) plus ``r * yaw_rad`` at a
    corner (r its half-diagonal), so that no seed puts it on the robot.
    """
    fp = robot.footprint
    x, y, yaw = world.start
    foot = rect_corners(x, y, yaw, fp.length_m, fp.width_m)
    where = (f"the robot's footprint at the start ({fp.length_m:g} x {fp.width_m:g} m centred on "
             f"({x:g}, {y:g}), yaw {math.degrees(yaw):g} deg)")
    stuck = "the robot would touch it from the first tick and could not move"
    found: list[tuple[tuple[str | int, ...], str, Any]] = []
    a = world.arena
    if a.walls:
        x0, x1, y0, y1 = a.bounds()
        depth = {f"x = {x1:g}": foot[:, 0].max() - x1, f"x = {x0:g}": x0 - foot[:, 0].min(),
                 f"y = {y1:g}": foot[:, 1].max() - y1, f"y = {y0:g}": y0 - foot[:, 1].min()}
        wall, d = max(depth.items(), key=lambda kv: kv[1])
        if d >= 0:
            found.append((("start",), f"{where} reaches {d:.3g} m into the wall at {wall}: {stuck}; move the start "
                                      f"inside the arena by at least that", list(world.start)))
    var = world.variation
    for i, b in enumerate(world.boxes):
        if b.z_m >= fp.height_m:  # above the robot (as Simulator.clearance)
            continue
        d = polygon_distance(foot, rect_corners(b.pose[0], b.pose[1], b.pose[2], b.size[0], b.size[1]))
        reach = (math.sqrt(2.0) * var.position_m + 0.5 * math.hypot(b.size[0], b.size[1]) * var.yaw_rad) if b.vary else 0.0
        if d <= 0.0:
            found.append((("boxes", i, "pose"), f"box {b.name!r} overlaps {where}: {stuck}; move the box or the "
                                                f"world's start", list(b.pose)))
        elif d <= reach:
            found.append((("boxes", i, "pose"), f"box {b.name!r} is {d:.3g} m from {where}, and the world's "
                                                f"variation (position_m {var.position_m:g} m, yaw_rad "
                                                f"{math.degrees(var.yaw_rad):g} deg) can move it {reach:.3g} m: some "
                                                f"seeds would put it on the robot from the first tick; move the box or "
                                                f"the world's start, reduce the variation, or give the box vary: false",
                          list(b.pose)))
    return found


def load_world(path: str | Path, seed: int = 0) -> World:
    """Read a world YAML file and apply its seeded variation.

    Parameters
    ----------
    path : world YAML (``pipelines/worlds/*.yaml``).
    seed : seed of the variation (lighting scale, colours, obstacle poses within the bounds of
        the world's ``variation`` section). The same seed gives the same world.

    Returns
    -------
    World
        The validated world with the variation applied.

    Examples
    --------
    >>> w = load_world("pipelines/worlds/atrv_two_obstacles.yaml", seed=1)  # doctest: +SKIP
    """
    return vary_world(load_model_file(path, World, "world"), seed)


def vary_world(world: World, seed: int) -> World:
    """The world with its ``variation`` applied, drawn from ``numpy.random.default_rng(seed)``."""
    var = world.variation
    if not (var.light_scale or var.colour or var.position_m or var.yaw_rad):
        return world
    rng = np.random.default_rng(seed)
    light = world.lighting.model_copy(
        update={"intensity": world.lighting.intensity * (1.0 + rng.uniform(-var.light_scale, var.light_scale))})

    def jitter(rgba):
        rgb = np.clip(np.asarray(rgba[:3]) + rng.uniform(-var.colour, var.colour, 3), 0.0, 1.0)
        return (float(rgb[0]), float(rgb[1]), float(rgb[2]), float(rgba[3]))

    boxes = []
    for b in world.boxes:
        if not b.vary:
            boxes.append(b)
            continue
        x, y, yaw = b.pose
        dx, dy = rng.uniform(-var.position_m, var.position_m, 2)
        dyaw = rng.uniform(-var.yaw_rad, var.yaw_rad)
        boxes.append(b.model_copy(update={
            "pose": (x + dx, y + dy, yaw + dyaw), "rgba": jitter(b.rgba),
            "faces": {k: jitter(v) for k, v in b.faces.items()}}))
    return world.model_copy(update={"lighting": light, "boxes": boxes})


def camera_frames(robot: RobotProfile) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Cameras of the rig in the robot base frame: ``(name, position (3,), rotation (3, 3))``.

    The rotation's columns are the camera's right, up and backward axes (MuJoCo/OpenGL camera
    convention: it looks along -z). ``left`` sits at ``y + B/2``, ``right`` at ``y - B/2``; a toed-in
    rig turns each camera inward by alpha (left yaw -alpha, right yaw +alpha; atrv.md Eq. 10-12).
    """
    cam = robot.camera
    if cam.rig == "mono":
        cams = [("left", 0.0, 0.0)]
    else:
        alpha = cam.toe_in_rad if cam.rig == "toed_in" else 0.0
        cams = [("left", cam.baseline_m / 2, -alpha), ("right", -cam.baseline_m / 2, alpha)]
    out = []
    for name, dy, yaw in cams:
        t = cam.tilt_rad
        fwd = np.array([math.cos(t) * math.cos(yaw), math.cos(t) * math.sin(yaw), -math.sin(t)])
        right = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
        up = np.cross(right, fwd)
        out.append((name, np.array([cam.x_m, cam.y_m + dy, cam.z_m]), np.column_stack([right, up, -fwd])))
    return out


def fovy_deg(robot: RobotProfile) -> float:
    """MuJoCo's vertical field of view (degrees) for the profile's HFOV and aspect (square pixels)."""
    cam = robot.camera
    fx = (cam.width / 2) / math.tan(cam.hfov_rad / 2)
    return math.degrees(2 * math.atan((cam.height / 2) / fx))


def ball_position(ball: Ball, t: float) -> tuple[float, float, float]:
    """Centre of a ball at sim time ``t`` (s): piecewise linear along ``position, *waypoints``."""
    z = ball.radius_m if ball.z_m is None else ball.z_m
    pts = [ball.position, *ball.waypoints]
    if len(pts) < 2 or ball.speed_mps <= 0:
        return (ball.position[0], ball.position[1], z)
    if ball.loop:
        pts = pts + [pts[0]]
    p = np.asarray(pts, float)
    seg = np.hypot(*np.diff(p, axis=0).T)
    total = float(seg.sum())
    s = ball.speed_mps * t
    s = s % total if ball.loop else min(s, total)
    for i, L in enumerate(seg):
        if s <= L or i == len(seg) - 1:
            f = 0.0 if L == 0 else min(s / L, 1.0)
            q = p[i] + f * (p[i + 1] - p[i])
            return (float(q[0]), float(q[1]), z)
        s -= L
    return (float(p[-1, 0]), float(p[-1, 1]), z)


def _f(*v: float) -> str:
    return " ".join(f"{x:.6g}" for x in v)


def _quat_z(yaw: float) -> str:
    return _f(math.cos(yaw / 2), 0, 0, math.sin(yaw / 2))


def _box_body(b: Box) -> str:
    lx, ly, lz = b.size
    x, y, yaw = b.pose
    z = b.z_m + lz / 2
    parts = [f'<body name="obj:{b.name}" mocap="true" pos="{_f(x, y, z)}" quat="{_quat_z(yaw)}">',
             f'  <geom name="{b.name}" type="box" size="{_f(lx / 2, ly / 2, lz / 2)}" rgba="{_f(*b.rgba)}" '
             f'contype="1" conaffinity="1" material="matte"/>']
    half = np.array([lx, ly, lz]) / 2
    for face, rgba in b.faces.items():
        axis = FACE_NAMES.index(face) // 2
        sign = 1.0 if face[0] == "+" else -1.0
        pos = np.zeros(3)
        pos[axis] = sign * (half[axis] + SKIN_M / 2)
        size = half.copy()
        size[axis] = SKIN_M / 2
        parts.append(f'  <geom name="{b.name}:{face}" type="box" pos="{_f(*pos)}" size="{_f(*size)}" '
                     f'rgba="{_f(*rgba)}" contype="0" conaffinity="0" material="matte"/>')
    parts.append("</body>")
    return "\n".join(parts)


def _chessboard(c: Any) -> str:
    cols, rows = c.squares
    s = c.square_m
    m = c.border_squares * s
    w, h = cols * s + 2 * m, rows * s + 2 * m
    x, y, z, yaw = c.pose
    t = 0.004
    parts = [f'<body name="obj:{c.name}" pos="{_f(x, y, z)}" quat="{_quat_z(yaw)}">',
             f'  <geom name="{c.name}" type="box" size="{_f(t / 2, w / 2, h / 2)}" rgba="1 1 1 1" '
             f'contype="0" conaffinity="0" material="flat"/>']
    for i in range(cols):
        for j in range(rows):
            if (i + j) % 2:
                continue
            # board local frame: +x normal (front face), y across, z up; square (0,0) top-left seen from front
            cy = w / 2 - m - (i + 0.5) * s
            cz = h / 2 - m - (j + 0.5) * s
            parts.append(f'  <geom name="{c.name}:sq{i}_{j}" type="box" pos="{_f(t / 2 + 0.0005, cy, cz)}" '
                         f'size="{_f(0.0005, s / 2, s / 2)}" rgba="0 0 0 1" contype="0" conaffinity="0" '
                         f'material="flat"/>')
    parts.append("</body>")
    return "\n".join(parts)


def build_mjcf(world: World, robot: RobotProfile, max_width: int | None = None,
               max_height: int | None = None, msaa_samples: int = 0) -> str:
    """MJCF text of ``world`` with ``robot`` in it (robot body ``robot``, cameras ``left``/``right``).

    Parameters
    ----------
    world, robot : validated models.
    max_width, max_height : size of the offscreen framebuffer (px); defaults to the camera's.
    msaa_samples : MuJoCo ``<quality offsamples>``: multisamples of the offscreen colour buffer.
        0 (default) = no anti-aliasing. With N > 0 an edge pixel's colour is the average over N
        coverage samples (Mesa llvmpipe gives at most 4: coverage in steps of 1/4, i.e. edge
        positions to ~1/4 px), as a real sensor integrates light over the pixel. Only RGB renders
        are affected: MuJoCo draws segmentation without multisampling and the depth read-back takes
        one sample, so ``gt_mask`` / ``gt_depth`` stay exact pixel-centre values either way.

    Returns
    -------
    str
        A complete ``<mujoco>`` document. Shadows are off (``shadowsize=0``: on Mesa llvmpipe they
        cost ~30x the frame time); multisampling is off by default (``offsamples=0``): edges are
        then exact pixel-centre rasterisations (the pinhole tests rely on it).
    """
    a = world.arena
    cam = robot.camera
    fp = robot.footprint
    extent = max(a.length_m, a.width_m, 2.0)
    offw = max(max_width or 0, cam.width, 64)
    offh = max(max_height or 0, cam.height, 64)
    ambient, head, lights = _LIGHT_PRESETS[world.lighting.preset]
    k = world.lighting.intensity
    cx, cy = a.centre

    def tex(name: str, kind: str, rgb) -> str:
        lo = _f(*rgb)
        hi = _f(*[min(1.0, c * 1.5 + 0.1) for c in rgb])
        if kind == "checker":
            return f'<texture name="{name}" type="2d" builtin="checker" rgb1="{lo}" rgb2="{hi}" width="256" height="256"/>'
        if kind == "noise":
            return (f'<texture name="{name}" type="2d" builtin="flat" mark="random" random="0.5" rgb1="{lo}" '
                    f'markrgb="{hi}" width="512" height="512"/>')
        return f'<texture name="{name}" type="2d" builtin="flat" rgb1="{lo}" width="16" height="16"/>'

    x = [f'<mujoco model="{world.name}">',
         '<compiler angle="radian" autolimits="true"/>',
         '<option timestep="0.01" gravity="0 0 0"/>',
         f'<statistic extent="{extent:.6g}" center="{_f(cx, cy, 0.5)}"/>',
         '<visual>',
         f'  <global offwidth="{offw}" offheight="{offh}"/>',
         f'  <quality shadowsize="0" offsamples="{int(msaa_samples)}"/>',
         f'  <headlight ambient="{_f(*[ambient * k] * 3)}" diffuse="{_f(*[head * k] * 3)}" specular="0 0 0"/>',
         f'  <map znear="{0.01 / extent:.6g}" zfar="{60.0 / extent:.6g}"/>',
         '</visual>',
         '<asset>',
         '  ' + tex("floor_tex", a.floor_texture, a.floor_rgb),
         '  ' + tex("wall_tex", a.wall_texture, a.wall_rgb),
         f'  <material name="floor" texture="floor_tex" texrepeat="{_f(a.length_m / 2, a.width_m / 2)}" specular="0" shininess="0"/>',
         '  <material name="wall" texture="wall_tex" texrepeat="4 1" texuniform="true" specular="0" shininess="0"/>',
         '  <material name="matte" specular="0.05" shininess="0.1"/>',
         '  <material name="flat" specular="0" shininess="0" emission="0.6"/>',
         '</asset>',
         '<worldbody>']
    for i, (d, s) in enumerate(lights):
        x.append(f'<light name="light{i}" directional="true" castshadow="false" pos="{_f(cx, cy, 5)}" '
                 f'dir="{_f(*d)}" diffuse="{_f(*[s * k] * 3)}" specular="0 0 0"/>')
    x.append(f'<geom name="floor" type="plane" pos="{_f(cx, cy, 0)}" size="{_f(a.length_m / 2 + 1, a.width_m / 2 + 1, 0.1)}" '
             f'material="floor" contype="0" conaffinity="0"/>')
    if a.walls:
        hx, hy, t, hz = a.length_m / 2, a.width_m / 2, a.wall_thickness_m, a.wall_height_m
        for name, px, py, sx, sy in (("wall_px", cx + hx + t / 2, cy, t / 2, hy + t),
                                     ("wall_nx", cx - hx - t / 2, cy, t / 2, hy + t),
                                     ("wall_py", cx, cy + hy + t / 2, hx + t, t / 2),
                                     ("wall_ny", cx, cy - hy - t / 2, hx + t, t / 2)):
            x.append(f'<geom name="{name}" type="box" pos="{_f(px, py, hz / 2)}" size="{_f(sx, sy, hz / 2)}" '
                     f'material="wall" contype="1" conaffinity="1"/>')
    for b in world.boxes:
        x.append(_box_body(b))
    for ball in world.balls:
        bx, by, bz = ball_position(ball, 0.0)
        x.append(f'<body name="obj:{ball.name}" mocap="true" pos="{_f(bx, by, bz)}">'
                 f'<geom name="{ball.name}" type="sphere" size="{ball.radius_m:.6g}" rgba="{_f(*ball.rgba)}" '
                 f'contype="2" conaffinity="2" material="matte"/></body>')
    for c in world.chessboards:
        x.append(_chessboard(c))
    sx, sy, syaw = world.start
    x.append(f'<body name="robot" pos="{_f(sx, sy, 0)}" quat="{_quat_z(syaw)}">')
    x.append('  <freejoint name="robot_free"/>')
    x.append(f'  <geom name="robot_body" type="box" group="{ROBOT_GROUP}" pos="{_f(0, 0, fp.height_m / 2 + 0.005)}" '
             f'size="{_f(fp.length_m / 2, fp.width_m / 2, fp.height_m / 2)}" rgba="0.2 0.2 0.25 1" '
             f'contype="1" conaffinity="1" mass="10"/>')
    fovy = fovy_deg(robot)
    for name, pos, rot in camera_frames(robot):
        xy = _f(*rot[:, 0], *rot[:, 1])
        x.append(f'  <camera name="{name}" pos="{_f(*pos)}" xyaxes="{xy}" fovy="{fovy:.9g}"/>')
    x.append('</body>')
    x.append('</worldbody>')
    x.append('</mujoco>')
    return "\n".join(x)
