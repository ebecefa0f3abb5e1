"""ATRV-mini motion algorithm in closed loop with a unicycle model and synthetic sensors.

The world is axis-aligned boxes. Sonar: rays from a 24-sensor ring (sensor i at yaw 7.5 + 15 i
deg, so 0-3 front-left and 20-23 front-right, as we read Eq. 13-14) hit only boxes taller than
the sonar height (Type I); vision: a pinhole camera (HFOV 48.8 deg, W = 320) sees only yellow boxes
(Type II, too low for the sonars) and reports their nearest depth and Eq. 15-17 free lengths.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from nav_core.plugin import Context, check_plugin_class
from plugins.navigation.atrv_motion import AtrvMotion, sonar_side, vision_side
from plugins.navigation.goal_controller import FuzzyGoal
from schemas.messages import Goal, Header, Odometry, RangeEstimate, SonarScan

DT = 0.1
HFOV = math.radians(48.8)
W = 320
SONAR_YAW = np.radians(7.5 + 15.0 * np.arange(24))
SONAR_R = 0.25
SONAR_MAX = 3.0
HALF_L, HALF_W = 0.3, 0.25  # robot footprint 0.6 x 0.5 m
ROBOT = {
    "name": "atrv_test",
    "footprint": {"length_m": 0.6, "width_m": 0.5, "height_m": 0.6},
    "drive": {"kind": "skid", "max_v": 0.6, "max_omega": 1.2},
    "sonar": {"count": 24, "max_range_m": SONAR_MAX, "front_left": [0, 1, 2, 3], "front_right": [20, 21, 22, 23]},
}


@dataclass(frozen=True)
class Box:
    cx: float
    cy: float
    sx: float
    sy: float
    yellow: bool  # Type II: vision sees it, sonar does not

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return (np.abs(x - self.cx) < self.sx / 2) & (np.abs(y - self.cy) < self.sy / 2)


def type1(cx, cy):
    return Box(cx, cy, 0.5, 0.6, False)


def type2(cx, cy):
    return Box(cx, cy, 0.4, 0.3, True)


def ray_box(ox, oy, dx, dy, b: Box) -> float:
    """Distance along a unit ray to an axis-aligned box (inf when missed; slab method)."""
    t0, t1 = -math.inf, math.inf
    for o, d, c, s in ((ox, dx, b.cx, b.sx), (oy, dy, b.cy, b.sy)):
        lo, hi = c - s / 2, c + s / 2
        if abs(d) < 1e-12:
            if not lo <= o <= hi:
                return math.inf
            continue
        a, bb = (lo - o) / d, (hi - o) / d
        t0, t1 = max(t0, min(a, bb)), min(t1, max(a, bb))
    return t0 if t1 >= max(t0, 0.0) and t0 >= 0 else math.inf


def sonar_scan(pose, boxes, stamp_ns) -> SonarScan:
    x, y, th = pose
    ranges = np.full(24, SONAR_MAX)
    for i, yaw in enumerate(SONAR_YAW):
        ox, oy = x + SONAR_R * math.cos(th + yaw), y + SONAR_R * math.sin(th + yaw)
        for dyaw in np.radians([-7.0, -3.5, 0.0, 3.5, 7.0]):  # a 14 deg beam
            a = th + yaw + dyaw
            for b in boxes:
                if not b.yellow:
                    ranges[i] = min(ranges[i], ray_box(ox, oy, math.cos(a), math.sin(a), b))
    poses = np.column_stack([SONAR_R * np.cos(SONAR_YAW), SONAR_R * np.sin(SONAR_YAW), SONAR_YAW])
    return SonarScan(header=Header(stamp_ns=stamp_ns), ranges=np.minimum(ranges, SONAR_MAX), poses=poses,
                     valid=np.ones(24, bool), fire_time_ns=np.full(24, stamp_ns, np.int64), max_range_m=SONAR_MAX)


def box_outline(b: Box, n=24):
    s = np.linspace(-0.5, 0.5, n)
    xs = np.concatenate([b.cx + s * b.sx, b.cx + s * b.sx, np.full(n, b.cx - b.sx / 2), np.full(n, b.cx + b.sx / 2)])
    ys = np.concatenate([np.full(n, b.cy - b.sy / 2), np.full(n, b.cy + b.sy / 2), b.cy + s * b.sy, b.cy + s * b.sy])
    return xs, ys


def vision_range(pose, boxes, stamp_ns) -> RangeEstimate:
    """What the vision chain would report: the nearest yellow box in view (depth, Eq. 7 bearings, Eq. 15-17)."""
    x, y, th = pose
    k = (2.0 / W) * math.tan(HFOV / 2)
    best = None
    for b in boxes:
        if not b.yellow:
            continue
        bx, by = box_outline(b)
        px = math.cos(th) * (bx - x) + math.sin(th) * (by - y)
        py = -math.sin(th) * (bx - x) + math.cos(th) * (by - y)
        vis = (px > 0.05) & (np.abs(np.arctan2(py, px)) < HFOV / 2) & (px < 8.0)
        if not vis.any():
            continue
        z = float(px[vis].min())
        if best is None or z < best[0]:
            u = np.clip(-py[vis] / px[vis] / k + (W - 1) / 2, 0, W - 1)
            i = int(np.argmin(np.where(vis, px, np.inf)))
            best = (z, float(u.min()), float(u.max()), math.atan2(py[i], px[i]), float(py[i]))
    if best is None:
        return RangeEstimate(header=Header(stamp_ns=stamp_ns), valid=False, reason="no obstacle")
    z, u0, u1, bearing, lat = best
    return RangeEstimate(header=Header(stamp_ns=stamp_ns), ranges=np.array([z]), bearings=np.array([bearing]),
                         lateral=np.array([lat]), free_left_m=k * u0 * z, free_right_m=k * ((W - 1) - u1) * z,
                         method="synthetic")


def collides(pose, boxes) -> bool:
    x, y, th = pose
    gx, gy = np.meshgrid(np.linspace(-HALF_L, HALF_L, 9), np.linspace(-HALF_W, HALF_W, 7))
    wx = x + math.cos(th) * gx - math.sin(th) * gy
    wy = y + math.sin(th) * gx + math.cos(th) * gy
    return any(b.contains(wx, wy).any() for b in boxes)


def run(boxes, goal=(6.0, 0.0), t_max=90.0, **params):
    node = AtrvMotion(params, Context(robot=ROBOT, node_id="motion"))
    node.setup()
    g = Goal(x=goal[0], y=goal[1], tolerance_m=0.2)
    pose = np.zeros(3)
    travelled = 0.0
    hit = False
    phases = []
    rng_msg = None
    for tick in range(int(t_max / DT)):
        t_ns = int(tick * DT * 1e9)
        odom = Odometry(header=Header(seq=tick, stamp_ns=t_ns), x=pose[0], y=pose[1], theta=pose[2], distance_m=travelled)
        if tick % 3 == 0:  # vision at ~3 Hz (the paper: 0.43 s per range measurement)
            rng_msg = vision_range(pose, boxes, t_ns)
        out = node.process(odom=odom, goal=g, sonar=sonar_scan(pose, boxes, t_ns), range=rng_msg)
        phases.append(out["state"].active)
        if out["state"].goal_reached:
            assert out["cmd_vel"].v == 0.0 and out["cmd_vel"].omega == 0.0
            return True, hit, pose, phases
        v, w = out["cmd_vel"].v, out["cmd_vel"].omega
        assert 0.0 <= v <= ROBOT["drive"]["max_v"] + 1e-9 and abs(w) <= ROBOT["drive"]["max_omega"] + 1e-9
        pose = pose + DT * np.array([v * math.cos(pose[2] + 0.5 * DT * w), v * math.sin(pose[2] + 0.5 * DT * w), w])
        travelled += v * DT
        hit = hit or collides(pose, boxes)
    return False, hit, pose, phases


def test_plugins_are_well_formed():
    assert check_plugin_class(AtrvMotion) == []
    assert check_plugin_class(FuzzyGoal) == []


def test_sonar_and_vision_side_rules():
    r = np.full(24, 3.0)
    r[[0, 1, 2, 3]] = 0.6  # obstacle on the front-left sensors: turn right (Eq. 13)
    assert sonar_side(r, np.ones(24, bool), 3.0, (0, 1, 2, 3), (20, 21, 22, 23))[0] == -1
    valid = np.ones(24, bool)
    valid[[0, 1, 2, 3]] = False  # no echo counts as free
    assert sonar_side(r, valid, 3.0, (0, 1, 2, 3), (20, 21, 22, 23))[0] == 0
    assert vision_side(1.0, 0.2) == 1 and vision_side(0.2, 1.0) == -1
    assert vision_side(float("nan"), 0.3) == -1
    assert vision_side(float("nan"), float("nan"), bearing_rad=0.2) == -1


def test_free_path_goes_to_goal_and_stops():
    reached, hit, pose, phases = run([])
    assert reached and not hit
    assert set(phases) <= {"go_to_goal", "goal_reached"}
    assert math.hypot(pose[0] - 6.0, pose[1]) <= 0.2


@pytest.mark.parametrize("use_sonar,use_vision,boxes", [
    (True, True, [type1(2.5, 0.1)]),
    (True, False, [type1(2.5, -0.1)]),
    (False, True, [type2(2.5, 0.1)]),
    (True, True, [type2(2.2, -0.1)]),
])
def test_one_obstacle_avoided(use_sonar, use_vision, boxes):
    reached, hit, _, phases = run(boxes, use_sonar=use_sonar, use_vision=use_vision)
    assert reached and not hit
    assert any(p.startswith("avoid_") for p in phases) and "forward" in phases


@pytest.mark.parametrize("boxes", [
    [type2(2.0, 0.1), type1(4.2, -0.2)],
    [type1(2.0, -0.1), type2(4.0, 0.4)],
])
def test_two_obstacles_avoided_with_both_sensors(boxes):
    reached, hit, _, phases = run(boxes, goal=(6.0, 0.0))
    assert reached and not hit
    assert sum(1 for a, b in zip(phases, phases[1:]) if b.startswith("avoid_") and not a.startswith("avoid_")) >= 2


def test_sonar_only_hits_the_low_yellow_obstacle():
    boxes = [type2(2.5, 0.0)]
    _, hit_sonar, _, _ = run(boxes, t_max=20.0, use_sonar=True, use_vision=False)
    assert hit_sonar  # the paper's finding: sonar alone cannot avoid Type II obstacles
    _, hit_both, _, _ = run(boxes, t_max=20.0)
    assert not hit_both


def _node(**params):
    node = AtrvMotion(params, Context(robot=ROBOT, node_id="motion", clock_ns=lambda: clock[0]))
    node.setup()
    return node


clock = [0]


def test_stale_or_missing_inputs_stop_the_robot():
    pose = (0.0, 0.0, 0.0)
    g = Goal(x=5.0, y=0.0)
    fresh = lambda t: (sonar_scan(pose, [], t), vision_range(pose, [], t))  # noqa: E731
    node = _node()
    clock[0] = 10_000_000_000
    son, rng = fresh(clock[0])
    out = node.process(odom=Odometry(header=Header(stamp_ns=clock[0])), goal=g, sonar=son, range=rng)
    assert out["cmd_vel"].v > 0.3 and out["state"].active == "go_to_goal"
    # odometry older than its timeout against the run clock
    out = node.process(odom=Odometry(header=Header(stamp_ns=clock[0] - 2_000_000_000)), goal=g, sonar=son, range=rng)
    assert (out["cmd_vel"].v, out["cmd_vel"].omega) == (0.0, 0.0) and out["state"].active == "stopped"
    # every sensor stale (2 s old) or missing
    odom = Odometry(header=Header(stamp_ns=clock[0] + 2_000_000_000))
    clock[0] += 2_000_000_000
    out = node.process(odom=odom, goal=g, sonar=son, range=rng)
    assert (out["cmd_vel"].v, out["cmd_vel"].omega) == (0.0, 0.0)
    assert out["state"].reason == "no fresh vision or sonar data", out["state"].reason
    out = node.process(odom=odom, goal=g, sonar=None, range=None)
    assert (out["cmd_vel"].v, out["cmd_vel"].omega) == (0.0, 0.0)
    # no goal
    out = node.process(odom=odom, goal=None, sonar=fresh(clock[0])[0], range=None)
    assert (out["cmd_vel"].v, out["cmd_vel"].omega) == (0.0, 0.0) and out["state"].reason == "no goal"
    # a stale range with a fresh sonar (a vision stage that hung, its host cut off): the sonar alone
    # would drive into the low Type II box right ahead, so the robot stops until vision is back
    son2 = sonar_scan(pose, [type2(1.0, 0.0)], clock[0])
    rng2 = vision_range(pose, [type2(1.0, 0.0)], clock[0] - 2_000_000_000)
    out = node.process(odom=odom, goal=g, sonar=son2, range=rng2)
    assert (out["cmd_vel"].v, out["cmd_vel"].omega) == (0.0, 0.0) and out["state"].active == "stopped"
    assert out["state"].reason == "no fresh vision data"
    rng3 = vision_range(pose, [type2(1.0, 0.0)], clock[0])
    out = node.process(odom=odom, goal=g, sonar=son2, range=rng3)
    assert out["state"].active.startswith("avoid_")
    # and a fresh range with a stale sonar stops it too (sonar sees the tall boxes vision does not)
    out = node.process(odom=odom, goal=g, sonar=sonar_scan(pose, [], clock[0] - 2_000_000_000), range=rng3)
    assert out["state"].active == "stopped" and out["state"].reason == "no fresh sonar data"
    # with stop_when_blind off the old degraded mode is back: vision stale, the sonar drives on
    lax = _node(stop_when_blind=False)
    out = lax.process(odom=odom, goal=g, sonar=son2, range=rng2)
    assert out["state"].active == "go_to_goal" and out["cmd_vel"].v > 0.0


def test_only_enabled_and_wired_sensors_must_be_fresh():
    pose = (0.0, 0.0, 0.0)
    g = Goal(x=5.0, y=0.0)
    clock[0] = 10_000_000_000
    odom = Odometry(header=Header(stamp_ns=clock[0]))
    son = sonar_scan(pose, [], clock[0])
    # vision switched off: a sonar alone drives
    out = _node(use_vision=False).process(odom=odom, goal=g, sonar=son, range=None)
    assert out["state"].active == "go_to_goal" and out["cmd_vel"].v > 0.0
    # use_vision left on with the range input not wired: refused, never vision silently dropped
    sonar_only = Context(robot=ROBOT, node_id="motion", clock_ns=lambda: clock[0], connected_inputs={"odom", "goal", "sonar"})
    with pytest.raises(ValueError, match="use_vision is on but input 'range' is not wired"):
        AtrvMotion({}, sonar_only).setup()
    assert AtrvMotion.check_params(AtrvMotion.Params(), sonar_only) == [
        ("use_vision", "use_vision is on but input 'range' is not wired: wire it to a RangeEstimate output or "
                       "set use_vision: false")]
    node = AtrvMotion({"use_vision": False}, sonar_only)
    node.setup()
    out = node.process(odom=odom, goal=g, sonar=son, range=None)
    assert out["state"].active == "go_to_goal" and out["cmd_vel"].v > 0.0
    # nothing enabled: the robot never drives blind
    out = _node(use_vision=False, use_sonar=False).process(odom=odom, goal=g, sonar=son, range=None)
    assert out["state"].active == "stopped" and out["state"].reason == "no sensor enabled"


def test_missing_profile_and_indices_are_reported():
    with pytest.raises(ValueError, match="max_v"):
        AtrvMotion({}, Context(robot={})).setup()
    with pytest.raises(ValueError, match="sonar_left"):
        AtrvMotion({"max_v": 0.6, "max_omega": 1.0}, Context(robot={})).setup()
    node = AtrvMotion({"max_v": 0.6, "max_omega": 1.0, "use_sonar": False}, Context(robot={}))
    node.setup()


def test_fuzzy_goal_plugin_reaches_goal_in_closed_loop():
    node = FuzzyGoal({}, Context(robot=ROBOT))
    node.setup()
    g = Goal(x=-2.0, y=3.0, tolerance_m=0.15)
    pose = np.zeros(3)
    for tick in range(600):
        out = node.process(odom=Odometry(header=Header(stamp_ns=tick), x=pose[0], y=pose[1], theta=pose[2]), goal=g)
        if out["state"].goal_reached:
            break
        v, w = out["cmd_vel"].v, out["cmd_vel"].omega
        pose = pose + DT * np.array([v * math.cos(pose[2]), v * math.sin(pose[2]), w])
    assert out["state"].goal_reached and out["cmd_vel"].v == 0.0
    assert math.hypot(pose[0] + 2.0, pose[1] - 3.0) <= 0.15


def test_goal_controller_yaml_is_swappable(tmp_path):
    import yaml

    from plugins.navigation.goal_controller import DEFAULT_RULES, GoalController

    table = yaml.safe_load(DEFAULT_RULES.read_text())
    for r in table["rules"]:  # a timid table: never faster than "slow"
        if r["then"]["v"] in ("mid", "fast"):
            r["then"]["v"] = "slow"
    (tmp_path / "timid.yaml").write_text(yaml.safe_dump(table))
    odom = Odometry(x=0.0, y=0.0, theta=0.0)
    g = Goal(x=4.0, y=0.0)
    default = FuzzyGoal({}, Context(robot=ROBOT))
    timid = FuzzyGoal({"goal_controller": "timid.yaml"}, Context(robot=ROBOT, base_dir=tmp_path))
    default.setup()
    timid.setup()
    assert default.process(odom=odom, goal=g)["cmd_vel"].v == pytest.approx(0.9 * 0.6, abs=1e-3)
    assert timid.process(odom=odom, goal=g)["cmd_vel"].v == pytest.approx(0.3 * 0.6, abs=1e-3)
    motion = AtrvMotion({"goal_controller": str(tmp_path / "timid.yaml"), "stop_when_blind": False}, Context(robot=ROBOT))
    motion.setup()
    assert motion.process(odom=odom, goal=g)["cmd_vel"].v == pytest.approx(0.3 * 0.6, abs=1e-3)
    table["outputs"]["speed"] = table["outputs"].pop("v")
    for r in table["rules"]:
        r["then"]["speed"] = r["then"].pop("v")
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(table))
    with pytest.raises(ValueError, match="outputs"):
        GoalController.load(tmp_path / "bad.yaml")


def test_sonar_echo_beside_the_path_does_not_trigger_avoidance():
    """A front sensor at 52.5 deg reading 0.9 m: its 30 deg beam arc stays > 0.47 m off the path
    (corridor = half the width + margin), so it is not an obstacle in the way; at 7.5 deg it is."""
    import math as _m

    import numpy as _np

    from plugins.navigation.atrv_motion import sonar_sighting
    from schemas.messages import SonarScan

    yaws = _np.deg2rad(7.5 + 15.0 * _np.arange(24))
    poses = _np.c_[0.3 * _np.cos(yaws), 0.3 * _np.sin(yaws), yaws]

    def scan(i, r):
        ranges = _np.full(24, 2.0)
        ranges[i] = r
        return SonarScan(ranges=ranges, poses=poses, valid=_np.ones(24, bool), fire_time_ns=_np.zeros(24, _np.int64),
                         max_range_m=2.0, beam_width_rad=_m.radians(30))

    left, right = [0, 1, 2, 3], [20, 21, 22, 23]
    assert not sonar_sighting(scan(3, 0.9), left, right, 1.0, corridor_m=0.47).seen
    assert sonar_sighting(scan(3, 0.9), left, right, 1.0).seen  # the literal reading: any front echo
    s = sonar_sighting(scan(0, 0.9), left, right, 1.0, corridor_m=0.47)
    assert s.seen and s.range_m == 0.9


def _scan(ranges, stamp_ns) -> SonarScan:
    poses = np.column_stack([SONAR_R * np.cos(SONAR_YAW), SONAR_R * np.sin(SONAR_YAW), SONAR_YAW])
    return SonarScan(header=Header(stamp_ns=stamp_ns), ranges=np.asarray(ranges, float), poses=poses,
                     valid=np.ones(24, bool), fire_time_ns=np.full(24, stamp_ns, np.int64), max_range_m=SONAR_MAX)


def test_an_obstacle_inside_stop_m_stops_forward_motion():
    """Every front sonar at 0.12 m: the paper's rule would still drive at half speed into it; with
    stop_m (default 0.3 m) the robot turns on the spot toward the free side, then drives on."""
    clock[0] = 10_000_000_000
    odom = Odometry(header=Header(stamp_ns=clock[0]))
    g = Goal(x=5.0, y=0.0)
    ranges = np.full(24, SONAR_MAX)
    ranges[[0, 1, 2, 3]] = 0.12
    ranges[[20, 21, 22, 23]] = 0.14  # the right side a little freer: turn right
    clear = vision_range((0.0, 0.0, 0.0), [], clock[0])
    out = _node().process(odom=odom, goal=g, sonar=_scan(ranges, clock[0]), range=clear)
    assert out["cmd_vel"].v == 0.0 and out["cmd_vel"].omega < 0.0 and out["state"].active == "avoid_right"
    assert "on the spot" in out["state"].reason
    paper = _node(stop_m=None).process(odom=odom, goal=g, sonar=_scan(ranges, clock[0]), range=clear)
    assert paper["cmd_vel"].v == pytest.approx(0.5 * ROBOT["drive"]["max_v"]) and paper["cmd_vel"].omega < 0.0
    # an obstacle at 0.6 m is avoided at half speed, as in the paper
    ranges[[0, 1, 2, 3]], ranges[[20, 21, 22, 23]] = 0.6, 0.7
    out = _node().process(odom=odom, goal=g, sonar=_scan(ranges, clock[0]), range=clear)
    assert out["cmd_vel"].v == pytest.approx(0.5 * ROBOT["drive"]["max_v"])
    # a stop distance the robot cannot see is refused before the run
    problems = AtrvMotion.check_params(AtrvMotion.Params(stop_m=1.2), Context(robot=ROBOT))
    assert [k for k, _ in problems] == ["stop_m"] and "below the detection distances" in problems[0][1]


def test_non_positive_vision_ranges_are_no_sighting():
    clock[0] = 10_000_000_000
    odom = Odometry(header=Header(stamp_ns=clock[0]))
    son = sonar_scan((0.0, 0.0, 0.0), [], clock[0])
    for bad in ([-1.0], [0.0], [np.nan, -0.5]):
        est = RangeEstimate(header=Header(stamp_ns=clock[0]), ranges=np.array(bad), bearings=np.zeros(len(bad)),
                            lateral=np.zeros(len(bad)), method="external")
        out = _node().process(odom=odom, goal=Goal(x=5.0, y=0.0), sonar=son, range=est)
        assert out["state"].active == "go_to_goal", (bad, out["state"].reason)
    # a valid range beside a bad one still counts
    est = RangeEstimate(header=Header(stamp_ns=clock[0]), ranges=np.array([-1.0, 1.0]), bearings=np.zeros(2),
                        lateral=np.zeros(2), free_left_m=1.0, free_right_m=0.5, method="external")
    out = _node().process(odom=odom, goal=Goal(x=5.0, y=0.0), sonar=son, range=est)
    assert out["state"].active == "avoid_left" and "1.00 m" in out["state"].reason


def _est(r, stamp_ns, free_left=1.0, free_right=0.5, bearing=0.0) -> RangeEstimate:
    """A vision RangeEstimate with one obstacle at ``r`` m and the given Eq. 15-17 free lengths."""
    return RangeEstimate(header=Header(stamp_ns=stamp_ns), ranges=np.array([r]), bearings=np.array([bearing]),
                         lateral=np.zeros(1), free_left_m=free_left, free_right_m=free_right, method="external")


def test_vision_is_the_cardinal_sensor_for_the_side():
    """Spec: "when both see an obstacle, use vision's range and sides". Sonar's free side is left
    (only the front-right sensor 23 echoes, Eq. 14), vision's is right (X_right > X_left): the robot
    must turn right, toward vision's free side, and report vision's range."""
    clock[0] = 10_000_000_000
    odom = Odometry(header=Header(stamp_ns=clock[0]))
    ranges = np.full(24, SONAR_MAX)
    ranges[23] = 0.8  # at -7.5 deg, in the path: sonar alone would turn left
    son = _scan(ranges, clock[0])
    node = _node()
    out = node.process(odom=odom, goal=Goal(x=5.0, y=0.0), sonar=son, range=_est(1.2, clock[0], 0.2, 1.0))
    assert out["state"].active == "avoid_right" and out["cmd_vel"].omega < 0.0, out["state"].reason
    assert out["state"].reason.startswith("vision sees an obstacle at 1.20 m"), out["state"].reason
    # the same sonar with vision clear: sonar decides, left
    out = _node().process(odom=odom, goal=Goal(x=5.0, y=0.0), sonar=son,
                          range=vision_range((0.0, 0.0, 0.0), [], clock[0]))
    assert out["state"].active == "avoid_left" and out["cmd_vel"].omega > 0.0


def test_stop_m_applies_to_a_vision_obstacle():
    """A low Type II box only vision sees, 0.2 m ahead (inside stop_m, 0.3 m by default): the robot
    turns on the spot (v = 0) toward vision's free side instead of driving on at half speed, on entry
    and while the avoidance lasts; with stop_m None (the paper's rule) it keeps half speed."""
    clock[0] = 10_000_000_000
    odom = Odometry(header=Header(stamp_ns=clock[0]))
    clear = sonar_scan((0.0, 0.0, 0.0), [], clock[0])
    node = _node()
    for _ in range(2):  # entry, then the avoid phase's own step
        out = node.process(odom=odom, goal=Goal(x=5.0, y=0.0), sonar=clear, range=_est(0.2, clock[0]))
        assert out["state"].active == "avoid_left", out["state"].reason
        assert out["cmd_vel"].v == 0.0 and out["cmd_vel"].omega == pytest.approx(ROBOT["drive"]["max_omega"])
        assert "on the spot" in out["state"].reason
    paper = _node(stop_m=None).process(odom=odom, goal=Goal(x=5.0, y=0.0), sonar=clear, range=_est(0.2, clock[0]))
    assert paper["cmd_vel"].v == pytest.approx(0.5 * ROBOT["drive"]["max_v"])


def test_range_timeout_is_separate_from_sonar_timeout():
    """range_timeout_s governs RangeEstimates, sonar_timeout_s sonar scans: with 0.3 s and 1.0 s, a
    range 0.5 s old is stale (the robot stops: no fresh vision) while a sonar 0.5 s old is fresh; a
    range 0.2 s old is fresh. With stop_when_blind off the stale range's obstacle is ignored."""
    clock[0] = 10_000_000_000
    now = clock[0]
    odom = Odometry(header=Header(stamp_ns=now))
    g = Goal(x=5.0, y=0.0)
    son = sonar_scan((0.0, 0.0, 0.0), [], now - 500_000_000)
    node = _node(range_timeout_s=0.3, sonar_timeout_s=1.0)
    out = node.process(odom=odom, goal=g, sonar=son, range=vision_range((0.0, 0.0, 0.0), [], now - 500_000_000))
    assert out["state"].active == "stopped" and out["state"].reason == "no fresh vision data", out["state"].reason
    assert (out["cmd_vel"].v, out["cmd_vel"].omega) == (0.0, 0.0)
    out = node.process(odom=odom, goal=g, sonar=son, range=vision_range((0.0, 0.0, 0.0), [], now - 200_000_000))
    assert out["state"].active == "go_to_goal" and out["cmd_vel"].v > 0.0, out["state"].reason
    lax = _node(range_timeout_s=0.3, sonar_timeout_s=1.0, stop_when_blind=False)
    out = lax.process(odom=odom, goal=g, sonar=son, range=_est(1.0, now - 500_000_000))
    assert out["state"].active == "go_to_goal", out["state"].reason
    out = lax.process(odom=odom, goal=g, sonar=son, range=_est(1.0, now - 200_000_000))
    assert out["state"].active == "avoid_left", out["state"].reason


def test_forward_leg_is_the_last_sighting_range():
    """Z, the forward leg after avoidance, is the range at the *last* sighting (module docstring):
    sightings at 1.4 m then 0.9 m give a 0.9 m leg, measured by odometry; a single sighting at 1.4 m
    gives 1.4 m, and forward_extra_m is added to it."""
    clock[0] = 10_000_000_000
    g = Goal(x=5.0, y=0.0)

    def step(node, x, r):
        odom = Odometry(header=Header(stamp_ns=clock[0]), x=x)
        rng = vision_range((x, 0.0, 0.0), [], clock[0]) if r is None else _est(r, clock[0])
        return node.process(odom=odom, goal=g, sonar=sonar_scan((x, 0.0, 0.0), [], clock[0]), range=rng)["state"]

    node = _node()
    assert step(node, 0.0, 1.4).active == "avoid_left"
    assert step(node, 0.0, 0.9).active == "avoid_left"
    s = step(node, 0.0, None)
    assert s.active == "forward" and s.reason == "forward 0.00 of 0.90 m", s.reason
    assert step(node, 0.85, None).active == "forward"
    assert step(node, 0.95, None).active == "go_to_goal"
    node = _node(forward_extra_m=0.25)
    assert step(node, 0.0, 1.4).active == "avoid_left"
    s = step(node, 0.0, None)
    assert s.active == "forward" and s.reason == "forward 0.00 of 1.65 m", s.reason


def test_wrap_angle_matches_atan2_on_half_open_interval():
    """wrap_angle documents [-pi, pi): it must agree with atan2(sin a, cos a) up to the -pi/+pi
    endpoint, which it maps to -pi, for angles near +-pi and many turns away."""
    from plugins.navigation.goal_controller import wrap_angle

    assert wrap_angle(math.pi) == -math.pi and wrap_angle(-math.pi) == -math.pi
    assert wrap_angle(0.0) == 0.0
    assert wrap_angle(math.pi - 1e-6) == pytest.approx(math.pi - 1e-6, abs=1e-12)
    assert wrap_angle(math.pi + 1e-6) == pytest.approx(-math.pi + 1e-6, abs=1e-12)
    assert wrap_angle(-math.pi - 1e-6) == pytest.approx(math.pi - 1e-6, abs=1e-12)
    assert wrap_angle(3.0 - 2 * math.pi) == pytest.approx(3.0)
    for k in (-3, -1, 1, 2, 5):
        assert wrap_angle(2 * math.pi * k) == pytest.approx(0.0, abs=1e-9)
        assert wrap_angle(0.5 + 2 * math.pi * k) == pytest.approx(0.5)
    for a in np.concatenate([np.linspace(-20.0, 20.0, 401), [math.pi * m + d for m in range(-7, 8, 2)
                                                           for d in (-1e-3, 1e-3)]]):
        w, e = wrap_angle(float(a)), math.atan2(math.sin(a), math.cos(a))
        assert -math.pi <= w < math.pi, a
        d = abs(w - e)
        assert min(d, abs(d - 2 * math.pi)) < 1e-9, (a, w, e)


def test_heading_error_takes_the_short_way_round():
    """Heading 3.0 rad with the goal at bearing -153 deg: the goal is 0.61 rad to the left across
    the +-pi cut (not 5.67 rad to the right), so the robot turns left (omega > 0), both in the fuzzy
    goal plugin and in the ATRV motion algorithm's go_to_goal phase."""
    from plugins.navigation.goal_controller import GoalController

    b = math.radians(-153.0)
    g = Goal(x=3.0 * math.cos(b), y=3.0 * math.sin(b))
    _, w, _, err = GoalController.load(None).command(0.0, 0.0, 3.0, g.x, g.y, 0.6, 1.2)
    assert err == pytest.approx(b + 2 * math.pi - 3.0) and w > 0.0
    clock[0] = 10_000_000_000
    odom = Odometry(header=Header(stamp_ns=clock[0]), theta=3.0)
    fuzzy = FuzzyGoal({}, Context(robot=ROBOT))
    fuzzy.setup()
    assert fuzzy.process(odom=odom, goal=g)["cmd_vel"].omega > 0.0
    pose = (0.0, 0.0, 3.0)
    out = _node().process(odom=odom, goal=g, sonar=sonar_scan(pose, [], clock[0]), range=vision_range(pose, [], clock[0]))
    assert out["state"].active == "go_to_goal" and out["cmd_vel"].omega > 0.0, out["state"].reason


def test_goal_reached_only_within_arrive_fraction_of_tolerance():
    """arrive_fraction (default 0.5) leaves part of the tolerance for odometry drift: with
    tolerance 0.2 m the robot drives on at 0.15 m from the goal and stops, reporting goal_reached,
    within 0.1 m; arrive_fraction 0.25 with tolerance 0.4 m stops within 0.1 m, not at 0.2 m."""
    clock[0] = 10_000_000_000

    def step(node, x, g):
        odom = Odometry(header=Header(stamp_ns=clock[0]), x=x)
        pose = (x, 0.0, 0.0)
        return node.process(odom=odom, goal=g, sonar=sonar_scan(pose, [], clock[0]), range=vision_range(pose, [], clock[0]))

    for params, tol, far, near in (({}, 0.2, 0.15, 0.08), ({"arrive_fraction": 0.25}, 0.4, 0.2, 0.09)):
        node = _node(**params)
        g = Goal(x=5.0, y=0.0, tolerance_m=tol)
        out = step(node, 5.0 - far, g)
        assert not out["state"].goal_reached and out["state"].active == "go_to_goal", (params, out["state"].reason)
        assert out["cmd_vel"].v > 0.0
        out = step(node, 5.0 - near, g)
        assert out["state"].goal_reached and out["state"].active == "goal_reached", (params, out["state"].reason)
        assert (out["cmd_vel"].v, out["cmd_vel"].omega) == (0.0, 0.0)
