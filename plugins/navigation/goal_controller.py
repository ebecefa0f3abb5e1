"""Fuzzy goal seeking: a small Mamdani controller from (heading error, goal distance) to (v, omega).

Tsalatsanis 2007 (Sec. 4) returns the robot to its path with "the fuzzy controller framework
reported in [18]", which the paper does not give; spec ``atrv.md`` §Motion algorithm asks for a
small, documented, swappable Mamdani controller. This is it; the ATRV motion algorithm
(:mod:`plugins.navigation.atrv_motion`) uses it between avoidance manoeuvres, and the plugin
``navigation.fuzzy_goal`` runs it alone.

Inputs: heading error ``e = wrap(atan2(gy - y, gx - x) - theta)`` (rad, [-pi, pi], positive when
the goal is to the left, REP-103) and goal distance ``d`` (m, clipped to [0, 5]). Outputs are
fractions of the robot's limits: ``v / max_v`` in [0, 1] and ``omega / max_omega`` in [-1, 1].

Default rule table (``goal_controller.yaml`` beside this module; each cell is ``v, omega``):

======  ==========  ==========  ==========
e \\ d   near        mid         far
======  ==========  ==========  ==========
NB      zero, NB    zero, NB    zero, NB
NS      slow, NS    slow, NS    mid, NS
Z       slow, Z     mid, Z      fast, Z
PS      slow, PS    slow, PS    mid, PS
PB      zero, PB    zero, PB    zero, PB
======  ==========  ==========  ==========

Terms (rad / m / fractions): heading NB = shoulder to -1.2 falling to -0.5, NS = (-1.2, -0.5, 0),
Z = (-0.5, 0, 0.5), PS, PB mirrored; distance near = shoulder to 0.3 falling to 1.0,
mid = (0.3, 1.0, 2.0), far = rising 1.0 to 2.0 then shoulder; v zero = (0, 0, 0.2),
slow = (0.1, 0.3, 0.5), mid = (0.4, 0.6, 0.8), fast = (0.7, 1, 1); omega NB = (-1, -1, -0.5),
NS = (-0.8, -0.4, 0), Z = (-0.2, 0, 0.2), PS, PB mirrored. A large heading error turns almost in
place; speed grows as the robot faces the goal and with distance.

Examples
--------
>>> ctl = GoalController.load(None)
>>> v, w, d, e = ctl.command(0.0, 0.0, 0.0, 0.0, 3.0, max_v=0.6, max_omega=1.2)
>>> round(v, 2), round(w, 2), round(d, 2), round(e, 2)
(0.04, 1.0, 3.0, 1.57)
"""

from __future__ import annotations

import math
from pathlib import Path


import numpy as np
from pydantic import Field

from nav_core.plugin import Context, Input, Output, Plugin, PluginParams, path_param
from plugins.fuzzy.mamdani import CompiledSystem, FuzzySystem, evaluate
from schemas.messages import BehaviorState, Goal, Header, Message, Odometry, Twist

__all__ = ["DEFAULT_RULES", "GoalController", "FuzzyGoal", "wrap_angle"]

#: The default rule table (YAML), see the module docstring.
DEFAULT_RULES = Path(__file__).with_name("goal_controller.yaml")


def wrap_angle(a: float) -> float:
    """An angle wrapped to [-pi, pi) (rad)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class GoalController:
    """A compiled goal-seeking system with inputs ``heading_error``, ``distance`` and outputs ``v``, ``omega``."""

    def __init__(self, system: FuzzySystem):
        need_in, need_out = {"heading_error", "distance"}, {"v", "omega"}
        if set(system.inputs) != need_in or set(system.outputs) != need_out:
            raise ValueError(
                f"goal controller {system.name!r} must have inputs {sorted(need_in)} and outputs "
                f"{sorted(need_out)}; got inputs {sorted(system.inputs)} and outputs {sorted(system.outputs)}"
            )
        self.system = system
        self._engine: CompiledSystem = system.compile()
        self._ie = self._engine.input_names.index("heading_error")
        self._iv = self._engine.output_names.index("v")
        self._iw = self._engine.output_names.index("omega")
        self._row = np.zeros((1, 2))

    @classmethod
    def load(cls, path: str | Path | None) -> "GoalController":
        """Load a rule table from YAML (``None``: the default table :data:`DEFAULT_RULES`)."""
        return cls(FuzzySystem.from_yaml(DEFAULT_RULES if path is None else path))

    @staticmethod
    def check_param(params: PluginParams, ctx: Context) -> list[tuple[str, str]]:
        """``params.goal_controller``'s rule table validated before the run (for ``check_params``)."""
        path = getattr(params, "goal_controller", None)
        if path is None or not ctx.resolve(path).is_file():
            return []  # the default table, or a missing file the generic path check reports
        try:
            FuzzySystem.from_yaml(ctx.resolve(path))
        except (OSError, ValueError) as e:
            return [("goal_controller", str(e))]
        return []

    def fractions(self, heading_error: float, distance: float) -> tuple[float, float]:
        """``(v / max_v, omega / max_omega)`` for a heading error (rad) and goal distance (m)."""
        self._row[0, self._ie] = heading_error
        self._row[0, 1 - self._ie] = distance
        y = evaluate(self._engine, self._row)
        return float(y[0, self._iv]), float(y[0, self._iw])

    def command(self, x: float, y: float, theta: float, gx: float, gy: float, max_v: float,
                max_omega: float) -> tuple[float, float, float, float]:
        """Velocity toward a goal from a planar pose.

        Parameters
        ----------
        x, y, theta : robot pose in the odom frame (m, m, rad)
        gx, gy : goal in the same frame (m)
        max_v, max_omega : limits the output fractions scale (m/s, rad/s)

        Returns
        -------
        v, omega, distance, heading_error : (m/s, rad/s, m, rad)
        """
        dx, dy = gx - x, gy - y
        dist = math.hypot(dx, dy)
        err = wrap_angle(math.atan2(dy, dx) - theta) if dist > 0.0 else 0.0
        fv, fw = self.fractions(err, dist)
        return fv * max_v, fw * max_omega, dist, err


class FuzzyGoal(Plugin):
    """Drive to a goal with the fuzzy goal controller; stop inside the goal tolerance.

    Emits a zero Twist and ``BehaviorState(goal_reached=True)`` once within ``goal.tolerance_m``
    (latched until the goal moves).
    """

    class Params(PluginParams):
        max_v: float | None = Field(None, gt=0, description="forward speed limit (m/s); None: profile drive.max_v (ATRV-mini 0.6 m/s, Tsalatsanis 2007 Sec. 3.9)")
        max_omega: float | None = Field(None, gt=0, description="turn rate limit (rad/s); None: profile drive.max_omega")
        goal_controller: str | None = path_param(None, description="rule-table YAML (relative to the YAML file that sets it); None: the default table in goal_controller.yaml")

    odom = Input(Odometry, policy="fifo", depth=4, description="robot pose (trigger)")
    goal = Input(Goal, policy="latest", description="goal point and tolerance")
    cmd_vel = Output(Twist, description="velocity command")
    state = Output(BehaviorState, description="'go_to_goal' or 'goal_reached'")

    @classmethod
    def check_params(cls, params: PluginParams, ctx: Context) -> list[tuple[str, str]]:
        return super().check_params(params, ctx) + GoalController.check_param(params, ctx)

    def setup(self) -> None:
        p = self.params
        self._max_v = p.max_v or self.ctx.profile("drive", "max_v")
        self._max_omega = p.max_omega or self.ctx.profile("drive", "max_omega")
        if not self._max_v or not self._max_omega:
            raise ValueError(
                f"node {self.ctx.node_id!r}: max_v/max_omega not set and not in the robot profile "
                "(set params max_v and max_omega, or give the pipeline a robot profile)"
            )
        path = None if p.goal_controller is None else self.ctx.resolve(p.goal_controller)
        self._ctl = GoalController.load(path)
        self._seq = 0
        self._reached_goal: tuple[float, float] | None = None

    def process(self, odom: Odometry, goal: Goal | None = None) -> dict[str, Message]:
        h = Header(seq=self._seq, stamp_ns=odom.stamp_ns, frame_id="base_link")
        self._seq += 1
        if goal is None:
            return {"cmd_vel": Twist(header=h), "state": BehaviorState(header=h, active="stopped", reason="no goal")}
        v, w, dist, err = self._ctl.command(odom.x, odom.y, odom.theta, goal.x, goal.y, self._max_v, self._max_omega)
        if self._reached_goal == (goal.x, goal.y) or dist <= goal.tolerance_m:
            self._reached_goal = (goal.x, goal.y)
            return {
                "cmd_vel": Twist(header=h),
                "state": BehaviorState(header=h, active="goal_reached", reason=f"within {goal.tolerance_m} m", goal_reached=True),
            }
        return {
            "cmd_vel": Twist(header=h, v=v, omega=w),
            "state": BehaviorState(header=h, active="go_to_goal", reason=f"d={dist:.2f} m e={err:.2f} rad"),
        }


def warmup() -> None:
    """Compile (or load from the cache) the fuzzy engine's kernel with the default rule table."""
    GoalController.load(None).fractions(0.1, 1.0)
