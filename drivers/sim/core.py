"""The MuJoCo simulator: a kinematic robot base in a generated world, cameras, sonar, odometry.

``Simulator`` is the reusable core behind the ``sim.mujoco`` plugin (``drivers/sim/plugin.py``) and
the experiment scripts (the ATRV range experiment moves a box with ``set_object_pose``).

Rendering: one ``mujoco.Renderer`` per resolution renders the left and right cameras from one
model/data; ``MUJOCO_GL`` defaults to ``egl`` (set before mujoco is imported). Pinhole cameras with
square pixels and the principal point at the image centre: ``f = (W/2) / tan(HFOV/2)``,
``c = ((W-1)/2, (H-1)/2)`` in pixel-index coordinates; optional radial distortion (k1, k2, OpenCV
model) is applied by ``cv2.remap`` with a map precomputed at start-up.

Spec: atrv.md / robotank.md / patrolbot.md "Robot and sensors"; robotank.md "Kinematics".
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from drivers.sim import gl  # noqa: E402
from drivers.sim.gl import GL_HELP  # noqa: E402,F401  (the install commands, as before)

if (_why := gl.backend_problem(os.environ["MUJOCO_GL"]) or gl.platform_problem(gl.backend())) is not None:
    # before mujoco tries it (an empty value tried glfw, with GLFW warnings over several lines)
    raise ImportError(_why)
try:
    import mujoco  # noqa: E402  (with MUJOCO_GL set, this loads the GL backend's library)
except (ImportError, OSError, AttributeError, RuntimeError) as _e:  # PyOpenGL reports a missing lib as AttributeError
    raise ImportError(gl.import_failure(_e)) from None

from drivers.sim import odometry as odo  # noqa: E402
from drivers.sim import sonar as sonar_model  # noqa: E402
from drivers.sim.world import (ROBOT_GROUP, ball_position, build_mjcf, camera_frames, load_world,  # noqa: E402
                               polygon_distance, rect_corners)
from schemas.robot import RobotProfile, World, load_robot_profile  # noqa: E402



def _as_robot(robot: RobotProfile | dict | str | Path) -> RobotProfile:
    if isinstance(robot, RobotProfile):
        return robot
    if isinstance(robot, dict):
        return RobotProfile.model_validate(robot)
    return load_robot_profile(robot)


def _as_world(world: World | str | Path, seed: int) -> World:
    return world if isinstance(world, World) else load_world(world, seed)


def _gl_max_px() -> int | None:
    """The GL driver's largest renderbuffer side (px), asked of a small context; None if it cannot be."""
    try:
        from OpenGL import GL

        ctx = mujoco.GLContext(64, 64)
        try:
            ctx.make_current()
            return int(GL.glGetIntegerv(GL.GL_MAX_RENDERBUFFER_SIZE))
        finally:
            ctx.free()
    except Exception:  # only to word an error: no answer is no number in the message
        return None


class Simulator:
    """A robot profile in a world, stepped kinematically and rendered with MuJoCo.

    Parameters
    ----------
    robot : RobotProfile, its ``model_dump()`` dict, or a profile YAML path.
    world : World or a world YAML path (loaded with ``seed``).
    seed : seeds the world's variation, the textures' noise and every sensor noise.
    distortion : apply the profile's k1, k2 to rendered images.
    sonar_schedule : firing slots overriding the profile's (``None``: the profile's schedule).
    msaa_samples : anti-aliasing of the colour images (``build_mjcf``'s ``offsamples``; 0 = off,
        exact pixel-centre edges). Ground-truth masks and depth are unaffected.

    Examples
    --------
    >>> sim = Simulator("pipelines/robots/atrv_mini.yaml", "pipelines/worlds/atrv_two_obstacles.yaml")  # doctest: +SKIP
    >>> sim.step(0.3, 0.0, 0.05); left, right = sim.render_stereo(); sim.close()  # doctest: +SKIP
    """

    def __init__(self, robot: RobotProfile | dict | str | Path, world: World | str | Path, seed: int = 0,
                 distortion: bool = True, sonar_schedule: list[list[int]] | None = None,
                 max_width: int | None = None, max_height: int | None = None, msaa_samples: int = 0):
        self.robot = _as_robot(robot)
        self.world = _as_world(world, seed)
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        if msaa_samples < 0:
            raise ValueError(f"msaa_samples must be >= 0, got {msaa_samples}")
        self.msaa_samples = int(msaa_samples)
        self.xml = build_mjcf(self.world, self.robot, max_width, max_height, self.msaa_samples)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        self._fill_textures(self.world.texture_seed + seed)
        m = self.model
        self.robot_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "robot")
        self.robot_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "robot_body")
        self.qadr = m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "robot_free")]
        self.cameras = [name for name, _, _ in camera_frames(self.robot)]
        # object bookkeeping ------------------------------------------------------------------
        self.labels: dict[int, str] = {}
        self.geom_label = np.zeros(m.ngeom + 1, np.uint8)  # index ngeom = "no geom"
        names: list[str] = [b.name for b in self.world.boxes] + [b.name for b in self.world.balls] + \
                           [c.name for c in self.world.chessboards]
        for k, name in enumerate(names, start=1):
            self.labels[k] = name
        if self.world.arena.walls:
            self.labels[len(names) + 1] = "wall"
        by_name = {v: k for k, v in self.labels.items()}
        for g in range(m.ngeom):
            gname = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
            base = gname.split(":")[0]
            if base in by_name:
                self.geom_label[g] = by_name[base]
            elif gname.startswith("wall_"):
                self.geom_label[g] = by_name["wall"]
        self.box_pose = {b.name: tuple(b.pose) for b in self.world.boxes}
        # state ---------------------------------------------------------------------------------
        self.t = 0.0  # sim time (s): whole ns (``_t_ns``), so 1800 ticks of 0.05 s are 90.0 s, not 89.99999999999703
        self._t_ns = 0
        self.v = self.omega = 0.0
        self.collisions = 0
        self.collision_xy: list[tuple[float, float]] = []  # where each collision began (world frame, m)
        self.colliding = False
        self.last_contact = ""
        self.collided_with: list[str] = []  # what each collision touched, in order (a name per collision)
        self.travel_left = self.travel_right = 0.0
        x0, y0, th0 = self.world.start
        self.odom = odo.EncoderOdometry(self.robot.drive.track_width_m, self.robot.drive.encoder_noise,
                                        self.rng, (x0, y0, th0))
        self.sonar_schedule = sonar_schedule if sonar_schedule is not None else (
            self.robot.sonar.schedule if self.robot.sonar else None)
        self.trajectory: list[tuple[float, float, float, float, float, float]] = []
        self.min_clearance = math.inf
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._maps: dict[tuple[int, int], tuple[np.ndarray, np.ndarray] | None] = {}
        self._fixed_maps: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        self.distortion = distortion and (self.robot.camera.k1 != 0 or self.robot.camera.k2 != 0)
        self.scene_option = mujoco.MjvOption()
        self.scene_option.geomgroup[ROBOT_GROUP] = 0
        self.set_robot_pose(x0, y0, th0)
        self._log()

    # world state -----------------------------------------------------------------------------
    def _fill_textures(self, seed: int) -> None:
        """Replace the builtin 'noise' textures by seeded multi-scale noise (SSD stereo can match it)."""
        m = self.model
        rng = np.random.default_rng(seed)
        for name, kind, rgb in (("floor_tex", self.world.arena.floor_texture, self.world.arena.floor_rgb),
                                ("wall_tex", self.world.arena.wall_texture, self.world.arena.wall_rgb)):
            if kind != "noise":
                continue
            t = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TEXTURE, name)
            h, w, adr, nc = m.tex_height[t], m.tex_width[t], m.tex_adr[t], m.tex_nchannel[t]
            acc = np.zeros((h, w), np.float32)
            for cell, amp in ((4, 0.5), (16, 0.3), (64, 0.2)):
                small = rng.random((max(1, h // cell), max(1, w // cell))).astype(np.float32)
                acc += amp * cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC if cell > 4 else cv2.INTER_NEAREST)
            acc = (acc - acc.min()) / max(float(np.ptp(acc)), 1e-6)
            img = np.clip((0.55 + 0.9 * acc[..., None]) * np.asarray(rgb, np.float32) * 255, 0, 255)
            data = np.zeros((h, w, nc), np.uint8)
            data[..., :3] = img.astype(np.uint8)
            if nc == 4:
                data[..., 3] = 255
            m.tex_data[adr: adr + h * w * nc] = data.reshape(-1)

    def set_robot_pose(self, x: float, y: float, theta: float) -> None:
        """Place the robot (world frame, m, rad) without a collision check; odometry is not reset."""
        q = self.data.qpos
        a = self.qadr
        q[a: a + 3] = (x, y, 0.0)
        q[a + 3: a + 7] = (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))
        self._pose = (float(x), float(y), math.atan2(math.sin(theta), math.cos(theta)))
        mujoco.mj_forward(self.model, self.data)

    def set_object_pose(self, name: str, x: float, y: float, yaw: float = 0.0) -> None:
        """Move a box or ball ``name`` to ``(x, y)`` with ``yaw`` (its height is kept)."""
        b = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"obj:{name}")
        mid = self.model.body_mocapid[b] if b >= 0 else -1
        if mid < 0:
            known = [n for n in self.labels.values() if n != "wall"]
            raise KeyError(f"no movable object {name!r}; known: {', '.join(known)}")
        self.data.mocap_pos[mid, :2] = (x, y)
        self.data.mocap_quat[mid] = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
        if name in self.box_pose:
            self.box_pose[name] = (float(x), float(y), float(yaw))
        mujoco.mj_forward(self.model, self.data)

    def pose(self) -> tuple[float, float, float]:
        """Ground-truth robot pose ``(x, y, theta)`` in the world frame (m, rad)."""
        return self._pose

    def _contacts(self) -> str:
        d = self.data
        for k in range(d.ncon):
            c = d.contact[k]
            g1, g2 = int(c.geom[0]), int(c.geom[1])
            if self.robot_geom in (g1, g2) and c.dist <= 0:
                other = g2 if g1 == self.robot_geom else g1
                return mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, other) or f"geom{other}"
        return ""

    # motion ----------------------------------------------------------------------------------
    def _limit(self, v: float, omega: float, dt: float, clamp: bool) -> tuple[float, float]:
        dr = self.robot.drive
        if clamp:
            v = float(np.clip(v, -dr.max_v, dr.max_v))
            omega = float(np.clip(omega, -dr.max_omega, dr.max_omega))
        v = self.v + float(np.clip(v - self.v, -dr.max_accel * dt, dr.max_accel * dt))
        omega = self.omega + float(np.clip(omega - self.omega, -dr.max_alpha * dt, dr.max_alpha * dt))
        return v, omega

    def step(self, v: float, omega: float, dt: float = 0.05) -> bool:
        """Advance ``dt`` seconds commanding body velocity ``(v, omega)`` (m/s, rad/s).

        Speeds are clamped to the profile's ``max_v``/``max_omega`` and rate-limited by
        ``max_accel``/``max_alpha``; the pose follows the exact unicycle arc. A move that would
        make the robot touch a wall or obstacle is not made: the robot stops, and the first
        blocked tick of a contact counts as one collision. Returns True when blocked.
        """
        return self._advance(*self._limit(v, omega, dt, clamp=True), dt)

    def step_tracks(self, left_v: float, right_v: float, dt: float = 0.05) -> bool:
        """Advance ``dt`` seconds with track servo voltages (V): deadband, saturation, gain, then
        ``v = (V_L + V_R)/2``, ``omega = (V_R - V_L)/L`` (robotank.md Eq. 5.1-5.10)."""
        dr = self.robot.drive
        lim = dr.volt_max
        vl = odo.track_speed(float(np.clip(left_v, -lim, lim)), dr.volt_deadband, dr.volt_saturation, dr.speed_per_volt)
        vr = odo.track_speed(float(np.clip(right_v, -lim, lim)), dr.volt_deadband, dr.volt_saturation, dr.speed_per_volt)
        v, omega = odo.tracks_to_twist(vl, vr, dr.track_width_m)
        return self._advance(*self._limit(v, omega, dt, clamp=False), dt)

    def _advance(self, v: float, omega: float, dt: float) -> bool:
        x, y, th = self._pose
        nx, ny, nth = odo.integrate_arc(x, y, th, v, omega, dt)
        self._t_ns += int(round(dt * 1e9))
        self.t = self._t_ns / 1e9
        self._move_balls()
        self.set_robot_pose(nx, ny, nth)
        other = self._contacts()
        blocked = bool(other)
        if blocked:
            if not self.colliding:
                self.collisions += 1
                self.collision_xy.append((float(x), float(y)))
                self.collided_with.append(other)
            self.last_contact = other
            self.min_clearance = 0.0  # in contact: the pose logged below is the one before it, still clear
            self.set_robot_pose(x, y, th)
            v = omega = 0.0
        self.colliding = blocked
        self.v, self.omega = v, omega
        L = self.robot.drive.track_width_m
        dl, dr_ = (v - omega * L / 2) * dt, (v + omega * L / 2) * dt
        self.travel_left += dl
        self.travel_right += dr_
        self.odom.update(dl, dr_, dt)
        self._log()
        return blocked

    def _move_balls(self) -> None:
        for ball in self.world.balls:
            if ball.speed_mps > 0 and ball.waypoints:
                bx, by, _ = ball_position(ball, self.t)
                b = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, f"obj:{ball.name}")
                self.data.mocap_pos[self.model.body_mocapid[b], :2] = (bx, by)

    def clearance(self) -> float:
        """Distance (m) from the robot footprint to the nearest box obstacle (2-D, from geometry).
        ``min_clearance``, its minimum over the run, is 0 once the robot touched a box or a wall."""
        fp = self.robot.footprint
        robot = rect_corners(*self._pose, fp.length_m, fp.width_m)
        d = math.inf
        for b in self.world.boxes:
            if b.z_m >= fp.height_m:
                continue
            bx, by, byaw = self.box_pose[b.name]
            d = min(d, polygon_distance(robot, rect_corners(bx, by, byaw, b.size[0], b.size[1])))
        return d

    def halt(self) -> None:
        """Command zero velocity now (the motors stop; no time passes) and log it: the run's last
        trajectory row then shows what the robot was told when the run ended (idempotent)."""
        if self.v == 0.0 and self.omega == 0.0 and self.trajectory and self.trajectory[-1][4:] == (0.0, 0.0):
            return
        self.v = self.omega = 0.0
        self._log()

    def _log(self) -> None:
        x, y, th = self._pose
        self.trajectory.append((self.t, x, y, th, self.v, self.omega))
        self.min_clearance = min(self.min_clearance, self.clearance())

    # sensors ---------------------------------------------------------------------------------
    def potentiometers(self) -> tuple[float, float]:
        """Left and right potentiometer voltages (V) for the tracks' travel so far (robotank.md)."""
        dr = self.robot.drive
        return (odo.potentiometer_volts(self.travel_left, dr.pulley_radius_m, dr.pot_v_max, dr.pot_noise_v, self.rng),
                odo.potentiometer_volts(self.travel_right, dr.pulley_radius_m, dr.pot_v_max, dr.pot_noise_v, self.rng))

    def sonar_world_poses(self) -> np.ndarray:
        """(N, 3) sonar x, y, yaw in the world frame."""
        x, y, th = self._pose
        p = np.asarray(self.robot.sonar.poses, float)
        c, s = math.cos(th), math.sin(th)
        return np.column_stack([x + c * p[:, 0] - s * p[:, 1], y + s * p[:, 0] + c * p[:, 1], th + p[:, 2]])

    def sonar(self, t_ns: int = 0) -> dict[str, Any]:
        """One scan of the ring: ``ranges``, ``valid``, ``poses`` (base frame), ``fire_time_ns``.

        Model in :mod:`drivers.sim.sonar`. Raises ``RuntimeError`` when the robot has no sonar.
        """
        s = self.robot.sonar
        if s is None:
            raise RuntimeError(f"robot {self.robot.name!r} has no sonar")
        world = self.sonar_world_poses()
        slot = sonar_model.slots_of(s.count, self.sonar_schedule)
        own = sonar_model.own_echoes(self.model, self.data, world, s.z_m, s.beam_width_rad, s.rays,
                                     s.max_range_m, s.max_incidence_rad, self.robot_body)
        ranges, valid = sonar_model.apply_sonar_model(own, world, slot, s.max_range_m, s.min_range_m,
                                                      s.noise_std_m, s.crosstalk, self.rng)
        fire = t_ns + np.maximum(slot, 0) * int(round(s.slot_s * 1e9))
        return {"ranges": ranges, "valid": valid, "poses": np.asarray(s.poses, float),
                "fire_time_ns": fire.astype(np.int64), "max_range_m": s.max_range_m,
                "min_range_m": s.min_range_m, "beam_width_rad": s.beam_width_rad}

    # cameras ---------------------------------------------------------------------------------
    def camera_intrinsics(self) -> dict[str, Any]:
        """Pinhole model of the rig: ``K`` (3x3), ``dist`` (k1, k2, 0, 0, 0), ``width``, ``height``,
        ``fx``, ``cx``, ``cy``, ``hfov_rad``, ``baseline_m``, ``toe_in_rad``, and per camera its
        base-frame ``position`` and ``rotation`` (columns: right, up, backward)."""
        cam = self.robot.camera
        f = (cam.width / 2) / math.tan(cam.hfov_rad / 2)
        cx, cy = (cam.width - 1) / 2, (cam.height - 1) / 2
        return {"K": np.array([[f, 0, cx], [0, f, cy], [0, 0, 1.0]]), "dist": np.array([cam.k1, cam.k2, 0, 0, 0.0]),
                "width": cam.width, "height": cam.height, "fx": f, "fy": f, "cx": cx, "cy": cy,
                "hfov_rad": cam.hfov_rad, "baseline_m": cam.baseline_m,
                "toe_in_rad": cam.toe_in_rad if cam.rig == "toed_in" else 0.0, "rig": cam.rig,
                "cameras": {n: {"position": p, "rotation": r} for n, p, r in camera_frames(self.robot)}}

    def _renderer(self, width: int, height: int) -> mujoco.Renderer:
        key = (height, width)
        r = self._renderers.get(key)
        if r is None:
            if (why := gl.display_problem(gl.backend())) is not None:
                raise RuntimeError(why)
            try:
                r = mujoco.Renderer(self.model, height, width)
            except Exception as e:  # any backend failure becomes one line naming its cause
                from schemas.robot import MAX_IMAGE_PX

                g = self.model.vis.global_
                raise RuntimeError(gl.renderer_failure(e, width, height, (int(g.offwidth), int(g.offheight)),
                                                       self.msaa_samples, _gl_max_px(), MAX_IMAGE_PX)) from None
            self._renderers[key] = r
        return r

    def _distortion_map(self, width: int, height: int) -> tuple[np.ndarray, np.ndarray] | None:
        key = (height, width)
        if key not in self._maps:
            if not self.distortion:
                self._maps[key] = None
            else:
                cam = self.robot.camera
                f = (width / 2) / math.tan(cam.hfov_rad / 2)
                K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1.0]])
                uu, vv = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
                # for each distorted output pixel, the undistorted (pinhole) pixel it shows:
                # invert x_d = x_u (1 + k1 r_u^2 + k2 r_u^4) by fixed-point iteration
                xd, yd = (uu - K[0, 2]) / f, (vv - K[1, 2]) / f
                xu, yu = xd.copy(), yd.copy()
                for _ in range(30):
                    r2 = xu * xu + yu * yu
                    g = 1.0 + cam.k1 * r2 + cam.k2 * r2 * r2
                    xu, yu = xd / g, yd / g
                und = np.stack([xu * f + K[0, 2], yu * f + K[1, 2]], axis=-1).astype(np.float32)
                self._maps[key] = (und[..., 0].copy(), und[..., 1].copy())
        return self._maps[key]

    def _render(self, camera: str, width: int | None, height: int | None, mode: str = "rgb") -> np.ndarray:
        cam = self.robot.camera
        w, h = width or cam.width, height or cam.height
        r = self._renderer(w, h)
        if mode == "depth":
            r.enable_depth_rendering()
        elif mode == "seg":
            r.enable_segmentation_rendering()
        try:
            r.update_scene(self.data, camera=camera, scene_option=self.scene_option)
            img = r.render()
        finally:
            if mode == "depth":
                r.disable_depth_rendering()
            elif mode == "seg":
                r.disable_segmentation_rendering()
        mp = self._distortion_map(w, h)
        if mp is not None:
            fixed = self._fixed_maps.get((h, w))
            if fixed is None:  # fixed-point maps: remap is ~2x faster than with float maps
                fixed = self._fixed_maps[(h, w)] = cv2.convertMaps(mp[0], mp[1], cv2.CV_16SC2)
            mp = fixed
        if mode == "rgb":
            img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
            if mp is not None:
                img = cv2.remap(img, mp[0], mp[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        elif mp is not None:
            img = cv2.remap(img.astype(np.float32) if mode == "seg" else img, mp[0], mp[1], cv2.INTER_NEAREST,
                            borderMode=cv2.BORDER_REPLICATE)
        return img

    def prepare_rendering(self, width: int | None = None, height: int | None = None) -> None:
        """Open the camera-size renderer and draw one frame, discarded: the GL context and Mesa's
        first draw (~0.1-0.2 s on llvmpipe) then happen here, at set-up, not in the first frame of
        the run (where a real-time executor's ``--stall-timeout`` would see a slow call)."""
        cam = self.robot.camera
        r = self._renderer(width or cam.width, height or cam.height)
        r.update_scene(self.data, camera=self.cameras[0], scene_option=self.scene_option)
        r.render()

    def render_mono(self, width: int | None = None, height: int | None = None) -> np.ndarray:
        """The left (or only) camera's image, (H, W, 3) uint8 BGR."""
        return self._render("left", width, height)

    def render_stereo(self, width: int | None = None, height: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Left and right images, each (H, W, 3) uint8 BGR, from one model state."""
        if "right" not in self.cameras:
            raise RuntimeError(f"robot {self.robot.name!r} has a mono camera: use render_mono()")
        return self._render("left", width, height), self._render("right", width, height)

    def depth(self, camera: str = "left") -> np.ndarray:
        """Depth along the optical axis (m), (H, W) float32, NaN where nothing was hit."""
        d = self._render(camera, None, None, "depth").astype(np.float32)
        far = 0.99 * self.model.vis.map.zfar * self.model.stat.extent
        d[d >= far] = np.nan
        return d

    def gt_mask(self, camera: str = "left") -> tuple[np.ndarray, dict[int, str]]:
        """Per-object segmentation of a camera: (H, W) uint8 labels and label -> object name."""
        seg = self._render(camera, None, None, "seg")
        ids = np.asarray(seg[..., 0]).astype(np.int64)
        types = np.asarray(seg[..., 1]).astype(np.int64)
        ids = np.where((ids >= 0) & (types == int(mujoco.mjtObj.mjOBJ_GEOM)), ids, self.model.ngeom)
        return self.geom_label[ids], dict(self.labels)

    def close(self) -> None:
        """Release the renderers (idempotent)."""
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()

    def __enter__(self) -> "Simulator":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
