"""``sim.mujoco``: the MuJoCo simulator as a navflow source node.

Each ``process()`` call advances sim time by one control period ``dt`` with the latest command,
then emits the sensors that are due (cameras at ``camera_rate_hz``, sonar at ``sonar_rate_hz``,
odometry, potentiometers, goal and ground truth every tick). Stamps are sim time in ns
(``tick * dt``): the same seed gives identical frames and trajectories; the wall clock is never read.

Spec: atrv.md, robotank.md, patrolbot.md "Robot and sensors"; robotank.md "Kinematics";
README "Safety" (command timeout -> zero velocity; zero velocity on teardown).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from pydantic import Field

from nav_core.plugin import Context, Input, Output, Plugin, PluginParams, StopPipeline, path_param
from schemas.messages import (Collision, DepthImage, Goal, Header, Image, Mask, Odometry, Pose2D,
                              PotentiometerReading, SonarScan, StereoPair, TrackCommand, Twist)


def _lines(e: Exception) -> list:
    """A model file's problems one each, as :class:`nav_core.errors.Problem` at their own line in that
    file (:class:`schemas.robot.ModelFileError`; the graph reports them there, naming the param), else
    the error's text."""
    from schemas.robot import ModelFileError

    return list(e.problems) if isinstance(e, ModelFileError) else [str(e)]


class MujocoSim(Plugin):
    """Simulated robot (kinematic base, cameras, sonar ring, odometry) in a MuJoCo world."""

    source = True

    class Params(PluginParams):
        robot: str | None = path_param(None, description="robot profile YAML (None: the pipeline's robot profile)")
        world: str = path_param(description="world YAML, relative to the YAML file that sets it")
        dt: float = Field(0.05, gt=0, le=1.0, description="control period: sim time advanced per tick (s)")
        camera_rate_hz: float | None = Field(
            None, gt=0, description="camera rate (Hz); None = the profile's fps. The sim's tick rate 1 / dt divided "
            "by a whole number (a frame every n ticks): 20, 10, 6.66667, 5, ... on a 20 Hz clock")
        sonar_rate_hz: float = Field(10.0, gt=0, description="sonar scan rate (Hz), 1 / dt over a whole number")
        seed: int | None = Field(None, ge=0, description="seed of world variation and sensor noise (None: the run's seed)")
        goal: tuple[float, float] | None = Field(None, description="goal (x, y) in m overriding the world's")
        goal_tolerance_m: float | None = Field(None, gt=0, description="arrival tolerance (m); None = the world's")
        max_time_s: float = Field(120.0, gt=0, description="sim time limit (s)")
        distortion: bool = Field(True, description="apply the profile's radial distortion k1, k2")
        msaa_samples: int = Field(
            0, ge=0, le=16,
            description="anti-aliasing: multisamples per pixel of the colour images (MuJoCo offsamples; llvmpipe "
                        "caps at 4). 0 = off, exact pixel-centre edges; gt_mask / gt_depth are never anti-aliased")
        stop_on_collision: bool = Field(False, description="end the run at the first collision")
        ground_truth: bool | None = Field(
            None, description="render gt_mask and gt_depth with each camera frame; None = when something reads "
            "either (a wired input, or an executor tapping every output: studies, tests): the renders cost more "
            "than the colour pair")
        command_timeout_s: float = Field(0.5, gt=0, le=5.0, description="no fresh command for this long -> zero velocity (s; at most 5: the robot would drive on a stopped controller's last command that long)")
        report_title: str | None = Field(None, description="a label for trajectory.png's title, e.g. the run's "
                                         "variant ('vision+sonar'); None: the world and the robot only")
        sonar_schedule: list[list[int]] | None = Field(
            None, description="firing slots of sonar indices overriding the profile's (None: the profile's)")

    cmd_vel = Input(Twist, policy="latest", required=False, description="body velocity command")
    track_cmd = Input(TrackCommand, policy="latest", required=False, description="track voltages (Robotank)")

    stereo = Output(StereoPair, description="left/right images (stereo rigs)")
    image = Output(Image, description="left or mono camera image, BGR")
    sonar = Output(SonarScan, description="sonar ring scan")
    odom = Output(Odometry, description="wheel-encoder odometry (noisy)")
    pot = Output(PotentiometerReading, description="track potentiometer volts (tracked robots)")
    goal = Output(Goal, description="goal point in the world frame")
    gt_pose = Output(Pose2D, description="ground-truth pose")
    gt_mask = Output(Mask, description="per-object segmentation of the left camera")
    gt_depth = Output(DepthImage, description="depth along the left camera's optical axis (m)")
    collision = Output(Collision, description="contact between the robot and the world")

    @classmethod
    def output_encoding(cls, port: str, params: PluginParams) -> str | None:
        return "bgr8" if port in ("image", "stereo") else None

    @classmethod
    def check_params(cls, params: PluginParams, ctx: Context) -> list[tuple[str, str]]:
        """Besides the files existing: the world file and a node-level robot profile validate (as
        the run would load them, so `navflow check` finds a broken world at its line, one line per
        problem), the robot fits where the world starts it, and dt and the sensor rates run on the
        clock (:meth:`_rate_problem`)."""
        found = super().check_params(params, ctx)
        from drivers.sim.world import start_problems
        from schemas.robot import RobotProfile, World, load_model_file, load_robot_profile, schedule_problem, unfired_front

        missing = {name for name, _ in found}
        robot: RobotProfile | None = None
        if params.robot is not None:
            if "robot" not in missing:
                try:
                    robot = load_robot_profile(ctx.resolve(params.robot))
                except (OSError, ValueError) as e:
                    found.extend(("robot", line) for line in _lines(e))
        elif ctx.robot:
            try:
                robot = RobotProfile.model_validate(ctx.robot)
            except ValueError:  # the pipeline's profile is validated (and reported) by the graph
                robot = None
        else:
            found.append(("robot", "no robot profile: set params.robot or the pipeline's robot"))
        if "world" not in missing:
            def check(w: World) -> list:
                found_w = start_problems(w, robot) if robot is not None else []
                if w.goal is None and params.goal is None and ctx.consumes("goal"):
                    # the motion node waits for a goal before it moves: the run went to its time limit, exit 0
                    found_w.append((("goal",), f"field required: this pipeline reads the simulator's goal output "
                                    f"({ctx.node_id or 'sim'}/goal), and with no goal in the world nor in the "
                                    f"node's params.goal the robot has nowhere to go and never moves; give "
                                    f"goal: {{x: ..., y: ...}} (m)", {}))
                return found_w
            try:
                world = load_model_file(ctx.resolve(params.world), World, "world", check=check)
            except (OSError, ValueError) as e:
                found.extend(("world", line) for line in _lines(e))
            else:  # a goal given in the params replaces the world's: the same check, at the param
                if params.goal is not None and (why := world.arena.outside(*params.goal)) is not None:
                    found.append(("goal", f"the goal {why}: it cannot be reached"))
        if (why := cls._clock_mismatch(params, ctx)) is not None:
            found.append(("dt", why.removeprefix("params.dt = ")))
        if robot is not None:
            fps = params.camera_rate_hz is None
            hz = robot.camera.fps if fps else params.camera_rate_hz
            what = (f"the robot profile's camera.fps = {hz:g} Hz (params.camera_rate_hz is not set)" if fps
                    else f"params.camera_rate_hz = {hz:g} Hz")
            # the profile's rate matters only to a pipeline that reads a camera (a sonar-only one need
            # not set camera_rate_hz); a rate set in the params is always checked
            cameras = any(ctx.consumes(port) for port in ("stereo", "image", "gt_mask", "gt_depth"))
            if (cameras or not fps) and (why := cls._rate_problem(what, hz, params.dt, ctx, "frame")) is not None:
                found.append(("camera_rate_hz", why + ("; set params.camera_rate_hz" if fps else "")))
            if robot.sonar is not None:
                why = cls._rate_problem(f"params.sonar_rate_hz = {params.sonar_rate_hz:g} Hz", params.sonar_rate_hz,
                                        params.dt, ctx, "scan")
                if why is not None:
                    found.append(("sonar_rate_hz", why))
                if (why := schedule_problem(params.sonar_schedule, robot.sonar.count)) is not None:
                    found.append(("sonar_schedule", why))
                elif (why := unfired_front(params.sonar_schedule, robot.sonar)) is not None:
                    found.append(("sonar_schedule", why))
        return found

    @staticmethod
    def _rate_problem(what: str, hz: float, dt: float, ctx: Context, each: str) -> str | None:
        """Why a sensor rate ``hz`` is not the sim's tick rate ``1 / dt`` over a whole number, or None.

        The simulator emits a sensor every ``n`` ticks (lockstep: sim time is the clock, ``dt`` its
        period), so only ``(1 / dt) / n`` Hz can be given; any other rate was rounded to the nearest
        such one without a word (7 Hz on a 20 Hz clock ran at 6.67 Hz, 40 Hz at 20 Hz)."""
        tick_hz = 1.0 / dt
        ticks = tick_hz / hz
        n = round(ticks)
        if n >= 1 and abs(ticks - n) <= 1e-6 * ticks:
            return None
        on_clock = ctx.tick_s is not None and abs(ctx.tick_s - dt) <= 1e-9 * max(ctx.tick_s, dt)
        clock = " = clock.rate_hz" if on_clock else ""  # (lockstep; a dt off the clock is its own error)
        options = ", ".join(f"{tick_hz / k:.6g}" for k in range(1, 6))
        if n < 1:
            got = f"is faster than the simulator's {tick_hz:g} Hz tick (1 / params.dt{clock}), which gives at most one"
            near = f"{tick_hz:.6g} (n = 1)"
            return f"{what} {got} {each} a tick; use {tick_hz:g} Hz / n: {options}, ... (nearest: {near})"
        lo, hi = int(ticks), int(ticks) + 1
        near = f"{tick_hz / hi:.6g} (n = {hi})" + (f" or {tick_hz / lo:.6g} (n = {lo})" if lo >= 1 else "")
        return (f"{what} is not the simulator's {tick_hz:g} Hz tick (1 / params.dt{clock}) over a whole number: "
                f"a {each} every {ticks:.4g} ticks, which the run would round to {n} ({tick_hz / n:.6g} Hz); use "
                f"{tick_hz:g} Hz / n: {options}, ... (nearest: {near})")

    @staticmethod
    def _clock_mismatch(params: PluginParams, ctx: Context) -> str | None:
        """Why ``params.dt`` cannot run on the lockstep clock (``ctx.tick_s``), or None."""
        tick, dt = ctx.tick_s, params.dt
        if tick is None or abs(tick - dt) <= 1e-9 * max(tick, dt):
            return None
        return (f"params.dt = {dt:g} s but the pipeline's clock ticks every {tick:g} s (clock.rate_hz = "
                f"{1 / tick:g}); sim time and the run clock would drift apart and the motion node would see "
                f"stale data: set clock.rate_hz = {1 / dt:g} or params.dt = {tick:g}")

    def setup(self) -> None:
        from drivers.sim.core import Simulator

        p = self.params
        self._ground_truth = (p.ground_truth if p.ground_truth is not None
                              else self.ctx.consumes("gt_mask") or self.ctx.consumes("gt_depth"))
        if p.robot is not None:
            robot: Any = self.ctx.resolve(p.robot)
        elif self.ctx.robot:
            robot = self.ctx.robot
        else:
            raise ValueError(f"node {self.ctx.node_id or 'sim'}: no robot profile: set params.robot or the "
                             f"pipeline's robot")
        seed = self.ctx.seed if p.seed is None else p.seed
        self.sim = Simulator(robot, self.ctx.resolve(p.world), seed=seed, distortion=p.distortion,
                             sonar_schedule=p.sonar_schedule, msaa_samples=p.msaa_samples)
        if self.sim.cameras:
            self.sim.prepare_rendering()  # the GL context's cost in setup, not in a tick
        w = self.sim.world
        if p.goal is not None:
            self._goal = (p.goal[0], p.goal[1], p.goal_tolerance_m or (w.goal.tolerance_m if w.goal else 0.2))
        elif w.goal is not None:
            self._goal = (w.goal.x, w.goal.y, p.goal_tolerance_m or w.goal.tolerance_m)
        else:
            self._goal = None
        if (why := self._clock_mismatch(p, self.ctx)) is not None:
            raise ValueError(f"node {self.ctx.node_id or 'sim'}: {why}")
        self.dt_ns = int(round(p.dt * 1e9))
        cam_hz = p.camera_rate_hz or self.sim.robot.camera.fps
        self.cam_every = max(1, int(round(1.0 / (cam_hz * p.dt))))
        self.sonar_every = max(1, int(round(1.0 / (p.sonar_rate_hz * p.dt))))
        self.tick = 0
        self.seq: dict[str, int] = {}
        self._last_cmd: tuple[int, int, int] | None = None
        self._last_cmd_tick = -(10 ** 9)
        self.goal_reached = False

    def rate_hz(self) -> float:
        return 1.0 / self.params.dt

    def _header(self, port: str, stamp: int, frame: str) -> Header:
        n = self.seq.get(port, 0)
        self.seq[port] = n + 1
        return Header(seq=n, stamp_ns=stamp, frame_id=frame)

    def _command(self, cmd_vel: Twist | None, track_cmd: TrackCommand | None) -> tuple[str, float, float]:
        # both wired: the newer command drives (a stale one of either kind never overrides a fresh one)
        if track_cmd is not None and cmd_vel is not None:
            msg = track_cmd if track_cmd.header.stamp_ns >= cmd_vel.header.stamp_ns else cmd_vel
        else:
            msg = track_cmd if track_cmd is not None else cmd_vel
        if msg is None:
            return "twist", 0.0, 0.0
        key = (id(msg), msg.header.seq, msg.header.stamp_ns)
        if key != self._last_cmd:
            self._last_cmd = key
            self._last_cmd_tick = self.tick
        if (self.tick - self._last_cmd_tick) * self.params.dt > self.params.command_timeout_s:
            return "twist", 0.0, 0.0
        if isinstance(msg, TrackCommand):
            scale = self.sim.robot.drive.volt_max if msg.unit == "normalised" else 1.0
            return "tracks", msg.left * scale, msg.right * scale
        return "twist", msg.v, msg.omega

    def process(self, cmd_vel: Twist | None = None, track_cmd: TrackCommand | None = None) -> dict:
        sim, p = self.sim, self.params
        kind, a, b = self._command(cmd_vel, track_cmd)
        before = sim.collisions
        if kind == "tracks":
            sim.step_tracks(a, b, p.dt)
        else:
            sim.step(a, b, p.dt)
        self.tick += 1
        # lockstep: sim time is the clock; real time: stamp with the run clock, so a simulator that
        # falls behind wall-clock rate still gives data the motion node does not see as stale
        t = self.tick * self.dt_ns if self.ctx.executor == "lockstep" else int(self.ctx.clock_ns())
        x, y, th = sim.pose()
        out: dict[str, Any] = {"gt_pose": Pose2D(header=self._header("gt_pose", t, "map"), x=x, y=y, theta=th)}
        o = sim.odom
        out["odom"] = Odometry(header=self._header("odom", t, "odom"), x=o.x, y=o.y, theta=o.theta, v=o.v,
                               omega=o.omega, distance_m=o.distance_m, left_m=o.left_m, right_m=o.right_m)
        if sim.robot.drive.kind == "tracks":
            lv, rv = sim.potentiometers()
            out["pot"] = PotentiometerReading(header=self._header("pot", t, "base_link"), left_v=lv, right_v=rv)
        if self._goal is not None:
            out["goal"] = Goal(header=self._header("goal", t, "map"), x=self._goal[0], y=self._goal[1],
                               tolerance_m=self._goal[2])
        if sim.colliding:
            out["collision"] = Collision(header=self._header("collision", t, "base_link"), colliding=True,
                                         other=sim.last_contact, count=sim.collisions)
        if self.tick % self.cam_every == 0:
            if "right" in sim.cameras:
                left, right = sim.render_stereo()
                li = Image(header=self._header("image", t, "left"), data=left)
                out["stereo"] = StereoPair(header=self._header("stereo", t, "stereo"), left=li,
                                           right=Image(header=Header(seq=li.seq, stamp_ns=t, frame_id="right"),
                                                       data=right))
                out["image"] = li
            else:
                out["image"] = Image(header=self._header("image", t, "left"), data=sim.render_mono())
            if self._ground_truth:
                mask, labels = sim.gt_mask()
                out["gt_mask"] = Mask(header=self._header("gt_mask", t, "left"), data=mask, labels=labels)
                out["gt_depth"] = DepthImage(header=self._header("gt_depth", t, "left"), data=sim.depth())
        if sim.robot.sonar is not None and self.tick % self.sonar_every == 0:
            s = sim.sonar(t)
            out["sonar"] = SonarScan(header=self._header("sonar", t, "base_link"), **s)
        if p.stop_on_collision and sim.collisions > before:
            raise StopPipeline(f"collision with {sim.last_contact}")
        if self._goal is not None and math.hypot(x - self._goal[0], y - self._goal[1]) <= self._goal[2]:
            self.goal_reached = True
            raise StopPipeline("goal reached")
        if sim.t >= p.max_time_s - 1e-9:
            raise StopPipeline("time limit")
        return out

    def teardown(self) -> None:
        sim = getattr(self, "sim", None)
        if sim is not None:
            try:
                sim.halt()  # the robot is told to stop whatever ended the run (a motion sink's teardown)
            finally:
                sim.close()

    def outcome(self) -> dict[str, Any]:
        """Goal reached, collisions, path length, minimum clearance, sim time (no files written)."""
        from drivers.sim.report import outcome

        return outcome(self.sim, self.goal_reached, self._goal)

    def report(self, report_dir: Path) -> dict[str, Any]:
        from drivers.sim.report import write_report

        return write_report(self.sim, report_dir, self._goal, self.goal_reached, title=self.params.report_title)
