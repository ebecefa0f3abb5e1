"""Sonar model against analytic distances; obstacles below the sonar plane; crosstalk vs schedule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.sim.core import Simulator
from tests.drivers.conftest import atrv_sonar, make_robot, make_world

SOLO = [[i] for i in range(24)]


def _sensor_pose(robot, i, pose):
    """Sensor i's world x, y, yaw from the profile's sonar layout (base frame) and the robot's
    world pose, by a closed-form 2-D rotation (independent of the simulator's own transform)."""
    px, py, pyaw = robot.sonar.poses[i]
    x, y, th = pose
    return (x + math.cos(th) * px - math.sin(th) * py, y + math.sin(th) * px + math.cos(th) * py, th + pyaw)


def _expected_echo(robot, i, pose, planes):
    """Nearest echo of sensor i's sampled rays on walls given as planes ``(axis, coordinate)``
    (``("x", 1.5)``: the plane x = 1.5), in closed form: each ray stops at the first plane ahead of
    it and echoes if that is within range and at most ``max_incidence_rad`` from the normal."""
    s = robot.sonar
    x, y, yaw = _sensor_pose(robot, i, pose)
    best = math.inf
    for phi in np.linspace(-s.beam_width_rad / 2, s.beam_width_rad / 2, s.rays):
        a = yaw + phi
        first, cos_inc = math.inf, 0.0
        for axis, face in planes:
            d, start = (math.cos(a), x) if axis == "x" else (math.sin(a), y)
            if (face - start) * d > 0 and (face - start) / d < first:
                first, cos_inc = (face - start) / d, abs(d)
        if first <= s.max_range_m and cos_inc >= math.cos(s.max_incidence_rad):
            best = min(best, first)
    return best


def _expected_wall(robot, i, x_face, pose=(0.0, 0.0, 0.0)):
    """Nearest echo of sensor i's sampled rays on the plane x = x_face (closed form)."""
    return _expected_echo(robot, i, pose, [("x", x_face)])


def test_sonar_ranges_equal_analytic_distance_within_noise():
    robot = make_robot(sonar=atrv_sonar(noise_std_m=0.01))
    world = make_world([{"name": "wall", "size": [0.2, 6.0, 1.0], "pose": [1.6, 0.0, 0.0]}])
    with Simulator(robot, world, seed=3, sonar_schedule=SOLO) as sim:
        scan = sim.sonar()
        for i in (0, 1, 2, 21, 22, 23):
            exp = _expected_wall(robot, i, 1.5)
            assert math.isfinite(exp)
            assert scan["ranges"][i] == pytest.approx(exp, abs=4 * 0.01), i
            assert scan["valid"][i]
        # sensors facing away see nothing within 2 m: max range
        assert np.all(scan["ranges"][8:16] == 2.0)


def test_sonar_follows_robot_pose():
    robot = make_robot(sonar=atrv_sonar())
    world = make_world([{"name": "wall", "size": [0.2, 6.0, 1.0], "pose": [1.6, 0.0, 0.0]}])
    with Simulator(robot, world, sonar_schedule=SOLO) as sim:
        sim.set_robot_pose(0.5, 0.0, 0.0)
        r = sim.sonar()["ranges"]
        assert r[0] == pytest.approx(_expected_wall(robot, 0, 1.5, (0.5, 0.0, 0.0)), abs=1e-6)
        assert r[0] < 1.0


@pytest.mark.parametrize("yaw_deg", [45.0, 30.0, -60.0])
def test_sonar_at_a_turned_pose_sees_the_wall_where_geometry_puts_it(yaw_deg):
    """At a non-zero heading the ring turns with the robot: each sensor's range to a wall (x = 1.5,
    and y = 1.4 on the left) is the closed-form distance from its pose rotated by hand, and the
    sensors facing away see nothing. (At yaw 0 a wrong rotation of the sonar offsets is invisible.)"""
    robot = make_robot(sonar=atrv_sonar())
    pose = (0.2, -0.3, math.radians(yaw_deg))
    walls = [{"name": "front", "size": [0.2, 8.0, 1.0], "pose": [1.6, 0.0, 0.0]},
             {"name": "left", "size": [8.0, 0.2, 1.0], "pose": [0.0, 1.5, 0.0]}]
    with Simulator(robot, make_world(walls), sonar_schedule=SOLO) as sim:
        sim.set_robot_pose(*pose)
        r = sim.sonar()["ranges"]
    hits = 0
    for i in range(24):
        exp = _expected_echo(robot, i, pose, [("x", 1.5), ("y", 1.4)])
        if math.isfinite(exp):
            hits += 1
            assert r[i] == pytest.approx(exp, abs=1e-6), i
        else:
            assert r[i] == 2.0, i
    assert hits >= 6


def test_sonar_world_poses_rotate_the_layout_with_the_robot():
    robot = make_robot(sonar=atrv_sonar())
    pose = (1.0, -2.0, math.radians(30.0))
    with Simulator(robot, make_world([]), sonar_schedule=SOLO) as sim:
        sim.set_robot_pose(*pose)
        got = sim.sonar_world_poses()
    for i in range(24):
        # the ring's documented layout: radius 0.3 at (i + 0.5) * 15 deg CCW from the front
        a = math.radians((i + 0.5) * 15.0)
        want = (1.0 + 0.3 * math.cos(a + pose[2]), -2.0 + 0.3 * math.sin(a + pose[2]), a + pose[2])
        assert got[i, :2] == pytest.approx(want[:2], abs=1e-12), i
        assert math.cos(got[i, 2] - want[2]) == pytest.approx(1.0, abs=1e-12), i


@pytest.mark.parametrize("preset,seen", [("type_i", True), ("type_ii", False)])
def test_obstacle_below_sonar_plane_is_not_seen(preset, seen):
    robot = make_robot(sonar=atrv_sonar())
    world = make_world([{"name": "box", "preset": preset, "pose": [1.2, 0.0, 0.0]}])
    with Simulator(robot, world, sonar_schedule=SOLO) as sim:
        r = sim.sonar()["ranges"]
        front = r[[0, 1, 22, 23]]
        if seen:
            assert np.all(front < 1.2)
        else:
            assert np.all(front == 2.0)


def test_specular_loss_beyond_max_incidence():
    robot = make_robot(sonar=atrv_sonar(beam_width_rad=math.radians(2), rays=1,
                                        max_incidence_rad=math.radians(40)))
    # a long wall turned 60 deg: sensor 0's axis (7.5 deg) meets it at ~52 deg incidence -> no echo
    world = make_world([{"name": "wall", "size": [0.1, 6.0, 1.0], "pose": [1.5, 0.0, math.radians(60)]}])
    with Simulator(robot, world, sonar_schedule=SOLO) as sim:
        assert sim.sonar()["ranges"][0] == 2.0
    world = make_world([{"name": "wall", "size": [0.1, 6.0, 1.0], "pose": [1.5, 0.0, math.radians(7.5)]}])
    with Simulator(robot, world, sonar_schedule=SOLO) as sim:
        assert sim.sonar()["ranges"][0] < 1.5


def test_crosstalk_with_simultaneous_firing_disappears_with_schedule():
    robot = make_robot(sonar=atrv_sonar())
    # a thin pole in sensor 1's cone (7.5..37.5 deg) but outside sensor 2's (22.5..52.5 deg)
    pole = {"name": "pole", "size": [0.05, 0.05, 1.0], "pose": [0.95, 0.31, 0.0]}
    with Simulator(robot, make_world([pole])) as sim:            # all at once (default)
        r_all = sim.sonar()["ranges"]
    with Simulator(robot, make_world([pole]), sonar_schedule=[[0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22],
                                                               [1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23]]) as sim:
        scan = sim.sonar(t_ns=1000)
        r_sched = scan["ranges"]
    assert r_all[1] < 1.0 and r_sched[1] == pytest.approx(r_all[1])
    assert r_sched[2] == 2.0                       # its own cone is empty
    assert r_all[2] < 1.0                          # it heard sensor 1's echo
    assert r_all[2] == pytest.approx(r_all[1] + 0.5 * 2 * 0.3 * math.sin(math.pi / 24), abs=1e-9)
    assert scan["fire_time_ns"][1] == 1000 + 40_000_000 and scan["fire_time_ns"][2] == 1000


def test_unscheduled_sensors_are_invalid():
    robot = make_robot(sonar=atrv_sonar())
    with Simulator(robot, make_world([]), sonar_schedule=[[0, 1]]) as sim:
        v = sim.sonar()["valid"]
    assert v[0] and v[1] and not v[2:].any()


def test_gt_mask_labels_objects():
    robot = make_robot("mono")
    world = make_world([{"name": "a", "size": [0.3, 0.3, 0.3], "pose": [2.0, 0.4, 0.0]},
                        {"name": "b", "size": [0.3, 0.3, 0.3], "pose": [2.0, -0.4, 0.0],
                         "faces": {"-x": [1, 0, 0, 1]}}])
    with Simulator(robot, world) as sim:
        mask, labels = sim.gt_mask()
        img = sim.render_mono()
    inv = {v: k for k, v in labels.items()}
    cols_a = np.nonzero((mask == inv["a"]).any(axis=0))[0]
    cols_b = np.nonzero((mask == inv["b"]).any(axis=0))[0]
    assert cols_a.max() < 160 < cols_b.min()          # a is left (+y), b right
    red = img[mask == inv["b"]]
    assert np.median(red[:, 2]) > 3 * np.median(red[:, 1])   # its -x face (towards the robot) is red (BGR)
