"""The ATRV-mini motion algorithm: sonar + vision obstacle avoidance, then fuzzy goal seeking.

Tsalatsanis, Valavanis, Tsourveloudis (2007), Sec. 4 and Fig. 10; spec ``atrv.md`` §Motion
algorithm. A small state machine, one step per odometry message (it never blocks):

``go_to_goal``
    the fuzzy goal controller (:mod:`plugins.navigation.goal_controller`) steers toward the goal.
``avoid_left`` / ``avoid_right``
    entered when a sensor sees an obstacle closer than its detection distance. The side is chosen
    once, on entry, toward the larger free space: vision (Eq. 15-17, ``RangeEstimate.free_left_m``
    vs ``free_right_m``) when vision sees it, since vision is the cardinal sensor; otherwise sonar
    (Eq. 13-14). The robot turns at the raised rotational speed ``avoid_omega`` with half its
    translational speed (``avoid_v_factor``) until no sensor sees an obstacle.
``forward``
    straight ahead for ``Z`` (the last measured obstacle range, plus ``forward_extra_m``), measured
    by the odometry pose; a new sighting pre-empts it back into avoidance.
``goal_reached``
    within ``Goal.tolerance_m``: zero Twist and ``BehaviorState(goal_reached=True)``, latched until
    the goal moves.
``stopped``
    zero Twist: odometry stale, no goal, or (``stop_when_blind``) *any* enabled sensor missing or
    stale. An enabled sensor is one switched on (``use_vision`` / ``use_sonar``) whose input is
    wired. Any, not all: sonar alone misses the low yellow boxes that only vision sees (the paper's
    sonar-only runs), so a vision stage that hangs or whose host is cut off must stop the robot,
    not leave it driving on sonar. A *missing* odometry means this node is not triggered at all: the
    motion sink's command timeout then stops the robot (README, "Safety").

Sonar side reading (Eq. 13-14): the paper's prose says "if the summation of the left sensor data
is greater than the summation of the right one, the robot moves to the obstacle's left", and
Eq. 14 turns left when ``sum U_0..3 > sum U_20..23``: so **sensors 0-3 are the front-left ones**
and 20-23 the front-right ones (the profile's ``sonar.front_left`` / ``front_right``). Turning left
is ``omega > 0`` (REP-103). Invalid sonar readings count as ``max_range_m`` (free). On a tie the
robot turns toward the goal.

**Interpretations** (the paper gives no numbers): detection distances (sonar 1.0 m, within its
reliable 2 m; vision 1.5 m), ``avoid_omega`` = the profile's ``max_omega``, ``Z`` = the range at the
last sighting before the obstacle left every sensor.

Examples
--------
>>> sonar_side(np.array([2.0, 2.0, 2.0, 2.0] + [5.0] * 16 + [0.5, 0.5, 0.5, 0.5]),
...            np.ones(24, bool), 5.0, (0, 1, 2, 3), (20, 21, 22, 23))
(1, 8.0, 2.0)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydantic import Field

from nav_core.plugin import Context, Input, Output, Plugin, PluginParams, path_param
from plugins.navigation.goal_controller import GoalController
from schemas.messages import BehaviorState, Goal, Header, Message, Odometry, RangeEstimate, SonarScan, Twist

__all__ = ["sonar_side", "vision_side", "Sighting", "sonar_sighting", "vision_sighting", "MotionState",
           "motion_step", "AtrvMotion"]

LEFT, RIGHT = 1, -1


def sonar_side(ranges: np.ndarray, valid: np.ndarray, max_range_m: float, left: Sequence[int],
               right: Sequence[int]) -> tuple[int, float, float]:
    """Free side from the front sonars (Tsalatsanis 2007, Eq. 13-14; spec ``atrv.md``).

    Parameters
    ----------
    ranges : (N,) float64, sonar ranges (m)
    valid : (N,) bool, False where a sensor gave nothing (counted as ``max_range_m``)
    max_range_m : range of a sensor without echo (m)
    left, right : indices of the front-left (paper 0-3) and front-right (paper 20-23) sensors

    Returns
    -------
    side : +1 turn left (``sum left > sum right``, Eq. 14), -1 turn right (Eq. 13), 0 tie
    sum_left, sum_right : the two sums (m)
    """
    r = np.where(np.asarray(valid, bool), np.asarray(ranges, np.float64), max_range_m)
    sl = float(r[list(left)].sum())
    sr = float(r[list(right)].sum())
    return (LEFT if sl > sr else RIGHT if sl < sr else 0), sl, sr


def vision_side(free_left_m: float, free_right_m: float, bearing_rad: float = float("nan")) -> int:
    """Free side from vision's free lengths (Tsalatsanis 2007, Eq. 15-17; spec ``atrv.md``).

    ``free_left_m`` / ``free_right_m`` are ``X_left = k (x_p - x_0) Z`` and
    ``X_right = k (x_W - x_p) Z`` (m), computed by the range stage. A NaN side counts as not free;
    when both are NaN the robot turns away from the obstacle's bearing (rad, left positive).
    Returns +1 (left), -1 (right) or 0 (undecided).
    """
    fl = -math.inf if math.isnan(free_left_m) else free_left_m
    fr = -math.inf if math.isnan(free_right_m) else free_right_m
    if fl > fr:
        return LEFT
    if fr > fl:
        return RIGHT
    if not math.isnan(bearing_rad) and bearing_rad != 0.0:
        return RIGHT if bearing_rad > 0 else LEFT
    return 0


@dataclass(frozen=True)
class Sighting:
    """What one sensor says this tick: alive (fresh), sees an obstacle, its range (m), free side."""

    alive: bool = False
    seen: bool = False
    range_m: float = math.inf
    side: int = 0
    source: str = ""


def sonar_sighting(scan: SonarScan, left: Sequence[int], right: Sequence[int], detect_m: float,
                   corridor_m: float = math.inf) -> Sighting:
    """Sonar sighting: a valid front sensor reads below ``detect_m`` (m) *and* its echo can lie in
    the robot's path.

    An echo at range r may come from anywhere on the beam's arc ``[yaw - b/2, yaw + b/2]``; it is
    in the path when some point of that arc is within ``corridor_m`` of the robot's x axis
    (interpretation: the paper's "sonar sees an obstacle"; with ``corridor_m = inf`` every front
    sensor below ``detect_m`` counts, so an obstacle beside the robot at 50 deg also triggers an
    avoidance, which makes the robot circle). The free side is Eq. 13-14 on the same sensors.
    """
    idx = list(left) + list(right)
    if max(idx) >= scan.ranges.shape[0]:
        raise ValueError(f"sonar indices {idx} out of range for a {scan.ranges.shape[0]}-sensor scan")
    r = scan.ranges[idx]
    hit = scan.valid[idx] & (r < detect_m)
    if math.isfinite(corridor_m):
        half = 0.5 * scan.beam_width_rad
        sy = scan.poses[idx, 1]
        y_lo = sy + r * np.sin(scan.poses[idx, 2] - half)
        y_hi = sy + r * np.sin(scan.poses[idx, 2] + half)
        lateral = np.where(np.sign(y_lo) != np.sign(y_hi), 0.0, np.minimum(np.abs(y_lo), np.abs(y_hi)))
        hit &= lateral < corridor_m
    nearest = float(r[hit].min()) if hit.any() else math.inf
    side, _, _ = sonar_side(scan.ranges, scan.valid, scan.max_range_m, left, right)
    return Sighting(True, bool(hit.any()), nearest, side, "sonar")


def vision_sighting(est: RangeEstimate, detect_m: float) -> Sighting:
    """Vision sighting: the nearest valid range below ``detect_m`` (m), side by Eq. 15-17.

    Only finite, positive ranges count: a range of 0 or below (which ``stereo.range`` never
    emits, but another producer might) is no sighting, not an obstacle in contact."""
    r = est.ranges
    good = np.isfinite(r) & (r > 0) if est.valid and r.size else np.zeros(0, bool)
    if not good.any():
        return Sighting(True, False, math.inf, 0, "vision")
    i = int(np.argmin(np.where(good, r, np.inf)))
    z = float(r[i])
    bearing = float(est.bearings[i]) if est.bearings.size > i else float("nan")
    return Sighting(True, z < detect_m, z, vision_side(est.free_left_m, est.free_right_m, bearing), "vision")


@dataclass(frozen=True)
class MotionConfig:
    """Resolved numbers of one :class:`AtrvMotion` node (SI units)."""

    max_v: float
    max_omega: float
    avoid_omega: float
    avoid_v_factor: float
    forward_extra_m: float
    stop_when_blind: bool
    arrive_fraction: float = 1.0
    #: an obstacle nearer than this (m) stops forward motion while avoiding; None: the paper's half speed
    stop_m: float | None = None
    #: the sensors that must be fresh for the robot to move (``stop_when_blind``): enabled and wired
    need: tuple[str, ...] = ("vision", "sonar")


@dataclass(frozen=True)
class MotionState:
    """The state machine's memory between ticks."""

    phase: str = "go_to_goal"
    side: int = 0
    z_m: float = 0.0
    start_xy: tuple[float, float] = (0.0, 0.0)
    goal_xy: tuple[float, float] | None = None
    reached: bool = False


def motion_step(state: MotionState, odom: Odometry, goal: Goal, vision: Sighting, sonar: Sighting,
                cfg: MotionConfig, ctl: GoalController) -> tuple[float, float, MotionState, str]:
    """One step of the Fig. 10 state machine (Tsalatsanis 2007, Sec. 4; spec ``atrv.md``).

    Parameters
    ----------
    state : memory from the previous step
    odom : current pose (odom frame, m, rad)
    goal : goal point (m) and tolerance
    vision, sonar : this tick's sightings (``alive`` False when disabled, missing or stale)
    cfg : speeds and options; ctl : the fuzzy goal controller

    Returns
    -------
    v, omega : command (m/s, rad/s; omega > 0 turns left)
    state : the new memory (``state.phase`` names the behaviour)
    reason : a short human-readable why
    """
    gxy = (goal.x, goal.y)
    if state.goal_xy != gxy:
        state = MotionState(goal_xy=gxy)
    dist = math.hypot(goal.x - odom.x, goal.y - odom.y)
    if state.reached or dist <= goal.tolerance_m * cfg.arrive_fraction:
        return (0.0, 0.0, MotionState(phase="goal_reached", goal_xy=gxy, reached=True),
                f"within {goal.tolerance_m * cfg.arrive_fraction:.2f} m (odometry)")
    if cfg.stop_when_blind:
        stale = [name for name, s in (("vision", vision), ("sonar", sonar)) if name in cfg.need and not s.alive]
        if stale or not cfg.need:
            why = f"no fresh {' or '.join(stale)} data" if stale else "no sensor enabled"
            return 0.0, 0.0, MotionState(phase="stopped", goal_xy=gxy), why
    primary = vision if vision.seen else sonar  # vision is the cardinal sensor
    seen = vision.seen or sonar.seen
    v_avoid = cfg.avoid_v_factor * cfg.max_v
    if cfg.stop_m is not None and seen:
        near = min(s.range_m for s in (vision, sonar) if s.seen)
        if near < cfg.stop_m:  # too close to drive on, even at half speed: turn on the spot
            v_avoid = 0.0
    phase = state.phase
    if phase in ("avoid_left", "avoid_right"):
        if seen:
            state = MotionState(phase=phase, side=state.side, z_m=primary.range_m, goal_xy=gxy)
            return (v_avoid, state.side * cfg.avoid_omega, state,
                    f"{primary.source} sees an obstacle at {primary.range_m:.2f} m"
                    + ("; too close: turning on the spot" if v_avoid == 0.0 else ""))
        state = MotionState(phase="forward", side=state.side, z_m=state.z_m + cfg.forward_extra_m,
                            start_xy=(odom.x, odom.y), goal_xy=gxy)
        phase = "forward"
    elif seen:
        side = primary.side
        if side == 0:
            _, w, _, _ = ctl.command(odom.x, odom.y, odom.theta, goal.x, goal.y, 1.0, 1.0)
            side = RIGHT if w < 0 else LEFT
        name = "avoid_left" if side == LEFT else "avoid_right"
        state = MotionState(phase=name, side=side, z_m=primary.range_m, goal_xy=gxy)
        return (v_avoid, side * cfg.avoid_omega, state,
                f"{primary.source} sees an obstacle at {primary.range_m:.2f} m; turning {name[6:]}"
                + (" on the spot (too close)" if v_avoid == 0.0 else ""))
    if phase == "forward":
        done = math.hypot(odom.x - state.start_xy[0], odom.y - state.start_xy[1])
        if done < state.z_m:
            return cfg.max_v, 0.0, state, f"forward {done:.2f} of {state.z_m:.2f} m"
        state = MotionState(phase="go_to_goal", goal_xy=gxy)
    v, w, dist, err = ctl.command(odom.x, odom.y, odom.theta, goal.x, goal.y, cfg.max_v, cfg.max_omega)
    return v, w, MotionState(phase="go_to_goal", goal_xy=gxy), f"d={dist:.2f} m e={err:.2f} rad"


#: the longest a sensor's last message may steer the robot (s): a timeout is a safety bound, and
#: 1e9 (accepted until session 15) let a frozen vision host's last range drive the robot into a box
MAX_STALE_S = 5.0


class AtrvMotion(Plugin):
    """ATRV-mini motion algorithm (Tsalatsanis 2007, Fig. 10): avoid with sonar and vision, then seek the goal.

    Phases on the ``state`` port: ``go_to_goal``, ``avoid_left``, ``avoid_right``, ``forward``,
    ``goal_reached``, ``stopped`` (see the module docstring).
    """

    class Params(PluginParams):
        sonar_left: tuple[int, ...] | None = Field(None, description="front-left sonar indices (Eq. 13-14: 0-3 on the ATRV-mini); None: profile sonar.front_left")
        sonar_right: tuple[int, ...] | None = Field(None, description="front-right sonar indices (Eq. 13-14: 20-23); None: profile sonar.front_right")
        sonar_detect_m: float = Field(1.0, gt=0, description="a front sonar below this sees an obstacle (m); interpretation, within sonar's reliable 2 m (Sec. 1)")
        corridor_margin_m: float | None = Field(0.2, ge=0, description="a sonar echo counts only if its beam arc comes within half the robot's width plus this of the path (m); None: every front echo below sonar_detect_m counts (interpretation)")
        vision_detect_m: float = Field(1.5, gt=0, description="a vision range below this sees an obstacle (m); interpretation")
        max_v: float | None = Field(None, gt=0, description="cruise speed (m/s); None: profile drive.max_v (ATRV-mini 0.6 m/s, Sec. 3.9)")
        max_omega: float | None = Field(None, gt=0, description="goal-seeking turn-rate limit (rad/s); None: profile drive.max_omega")
        avoid_omega: float | None = Field(None, gt=0, description="raised turn rate while avoiding (rad/s, Sec. 4); None: max_omega")
        avoid_v_factor: float = Field(0.5, gt=0, le=1, description="translational speed factor while avoiding (Sec. 4: half)")
        forward_extra_m: float = Field(0.0, ge=0, description="added to Z in the forward phase (m); the paper's 0")
        stop_m: float | None = Field(0.3, gt=0, description="an obstacle nearer than this to a front sonar or the cameras (m) stops forward motion: the robot turns on the spot toward the free side until it is clear (not in the paper, whose avoidance keeps half speed whatever the range); None: the paper's rule")
        use_sonar: bool = Field(True, description="use the sonar ring")
        use_vision: bool = Field(True, description="use vision RangeEstimates")
        sonar_timeout_s: float = Field(1.0, gt=0, le=MAX_STALE_S, description="a sonar scan older than this is ignored (s; at most 5: the robot would drive on a stopped sensor's last scan that long)")
        range_timeout_s: float = Field(1.0, gt=0, le=MAX_STALE_S, description="a RangeEstimate older than this is ignored (s; at most 5); the paper needs 0.43 s per measurement (Sec. 3.9)")
        odom_timeout_s: float = Field(0.5, gt=0, le=MAX_STALE_S, description="odometry older than this (against the run clock) stops the robot (s; at most 5)")
        stop_when_blind: bool = Field(True, description="stop while any enabled sensor (use_vision / use_sonar with its input wired) is missing or stale: sonar alone misses the low boxes vision sees")
        goal_controller: str | None = path_param(None, description="fuzzy goal-controller YAML (relative to the YAML file that sets it); None: the default table")
        arrive_fraction: float = Field(0.5, gt=0, le=1, description="stop when the odometry puts the goal within this fraction of its tolerance, leaving the rest for odometry drift")

    odom = Input(Odometry, policy="fifo", depth=4, description="robot pose; triggers a step")
    goal = Input(Goal, policy="latest", description="goal point and tolerance")
    sonar = Input(SonarScan, policy="latest", required=False, description="sonar ring")
    range = Input(RangeEstimate, policy="latest", required=False, description="vision ranges and free space (Eq. 15-17)")
    cmd_vel = Output(Twist, description="velocity command")
    state = Output(BehaviorState, description="the phase in control and why")

    @classmethod
    def check_params(cls, params: PluginParams, ctx: Context) -> list[tuple[str, str]]:
        """Besides the files: what setup() would refuse from the params and the robot profile (a
        profile without front sonars or drive limits), found by ``navflow check``."""
        return (super().check_params(params, ctx) + GoalController.check_param(params, ctx)
                + cls._profile_problems(params, ctx))

    @staticmethod
    def _profile_problems(p: PluginParams, ctx: Context) -> list[tuple[str, str]]:
        out = []
        for flag, on, port, what in (("use_vision", p.use_vision, "range", "RangeEstimate"),
                                     ("use_sonar", p.use_sonar, "sonar", "SonarScan")):
            if on and not ctx.connected(port):  # it would drive without that sensor, silently
                out.append((flag, f"{flag} is on but input {port!r} is not wired: wire it to a {what} "
                                  f"output or set {flag}: false"))
        if not (p.max_v or ctx.profile("drive", "max_v")) or not (p.max_omega or ctx.profile("drive", "max_omega")):
            out.append(("max_v", "max_v/max_omega not set and not in the robot profile (set params max_v and "
                                 "max_omega, or give the pipeline a robot profile with drive.max_v/max_omega)"))
        if p.stop_m is not None and p.stop_m >= min(p.sonar_detect_m, p.vision_detect_m):
            out.append(("stop_m", f"stop_m {p.stop_m:g} m must be below the detection distances (sonar_detect_m "
                                  f"{p.sonar_detect_m:g} m, vision_detect_m {p.vision_detect_m:g} m): an obstacle "
                                  f"is only stopped for once it is seen"))
        left = p.sonar_left if p.sonar_left is not None else ctx.profile("sonar", "front_left")
        right = p.sonar_right if p.sonar_right is not None else ctx.profile("sonar", "front_right")
        count = ctx.profile("sonar", "count")
        for name, given in (("sonar_left", p.sonar_left), ("sonar_right", p.sonar_right)):
            bad = [i for i in given or () if not (0 <= i < count if count is not None else i >= 0)]
            if bad:  # a negative one read a sensor from the ring's other end (front-right for front-left)
                ring = f"the robot profile's ring has {count} sonars (0..{count - 1})" if count is not None else "indices start at 0"
                out.append((name, f"{name} {list(given)}: {bad} {'is not a sonar index' if len(bad) == 1 else 'are not sonar indices'}: {ring}"))
        low = ctx.profile("sonar", "min_range_m")
        if p.use_sonar and ctx.connected("sonar") and low is not None and p.sonar_detect_m <= low:
            out.append(("sonar_detect_m", f"sonar_detect_m {p.sonar_detect_m:g} m is not above the robot profile's "
                                          f"sonar.min_range_m {low:g} m: an echo nearer than min_range_m is invalid, "
                                          f"so the sonars could never see an obstacle"))
        if p.use_sonar and ctx.connected("sonar") and not (left and right):
            out.append(("use_sonar", "use_sonar is on but no front sonar indices are known (set params sonar_left "
                                     "and sonar_right, give the robot profile sonar.front_left/front_right, or set "
                                     "use_sonar: false)"))
        return out

    def setup(self) -> None:
        p = self.params
        problems = self._profile_problems(p, self.ctx)
        if problems:
            raise ValueError(f"node {self.ctx.node_id!r}: {problems[0][1]}")
        max_v = p.max_v or self.ctx.profile("drive", "max_v")
        max_omega = p.max_omega or self.ctx.profile("drive", "max_omega")
        self._left = tuple(p.sonar_left if p.sonar_left is not None else self.ctx.profile("sonar", "front_left") or ())
        self._right = tuple(p.sonar_right if p.sonar_right is not None else self.ctx.profile("sonar", "front_right") or ())
        self._cfg = MotionConfig(
            max_v=float(max_v), max_omega=float(max_omega), avoid_omega=float(p.avoid_omega or max_omega),
            avoid_v_factor=p.avoid_v_factor, forward_extra_m=p.forward_extra_m, stop_when_blind=p.stop_when_blind,
            arrive_fraction=p.arrive_fraction, stop_m=p.stop_m,
            need=tuple(name for name, on, port in (("vision", p.use_vision, "range"), ("sonar", p.use_sonar, "sonar"))
                       if on and self.ctx.connected(port)),
        )
        path = None if p.goal_controller is None else self.ctx.resolve(p.goal_controller)
        self._ctl = GoalController.load(path)
        half_width = 0.5 * float(self.ctx.profile("footprint", "width_m", 0.5))
        self._corridor = math.inf if p.corridor_margin_m is None else half_width + p.corridor_margin_m
        self._state = MotionState()
        self._seq = 0

    def _out(self, stamp_ns: int, v: float, w: float, phase: str, reason: str, reached: bool = False) -> dict[str, Message]:
        h = Header(seq=self._seq, stamp_ns=stamp_ns, frame_id="base_link")
        self._seq += 1
        return {"cmd_vel": Twist(header=h, v=v, omega=w),
                "state": BehaviorState(header=h, active=phase, reason=reason, goal_reached=reached)}

    def process(self, odom: Odometry, goal: Goal | None = None, sonar: SonarScan | None = None,
                range: RangeEstimate | None = None) -> dict[str, Message]:
        p = self.params
        now = max(int(self.ctx.clock_ns()), odom.stamp_ns)
        if now - odom.stamp_ns > p.odom_timeout_s * 1e9:
            return self._out(now, 0.0, 0.0, "stopped", f"odometry {(now - odom.stamp_ns) / 1e9:.2f} s old")
        if goal is None:
            return self._out(now, 0.0, 0.0, "stopped", "no goal")
        vis = son = Sighting()
        if p.use_vision and range is not None and now - range.stamp_ns <= p.range_timeout_s * 1e9:
            vis = vision_sighting(range, p.vision_detect_m)
        if p.use_sonar and sonar is not None and now - sonar.stamp_ns <= p.sonar_timeout_s * 1e9:
            son = sonar_sighting(sonar, self._left, self._right, p.sonar_detect_m, self._corridor)
        v, w, self._state, reason = motion_step(self._state, odom, goal, vis, son, self._cfg, self._ctl)
        return self._out(now, v, w, self._state.phase, reason, self._state.reached)


def warmup() -> None:
    """Compile (or load from the cache) the goal controller's fuzzy kernel."""
    from plugins.navigation.goal_controller import warmup as _goal_warmup

    _goal_warmup()
