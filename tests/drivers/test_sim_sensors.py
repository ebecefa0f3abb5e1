"""Sonar model against analytic distances; obstacles below the sonar plane; crosstalk vs schedule."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.sim.core import Simulator
from tests.drivers.conftest import atrv_sonar, make_robot, make_world

SOLO = [[i] for i in range(24)]


def _expected_wall(sim, i, x_face):
    """Nearest echo of sensor i's sampled rays on the plane x = x_face (closed form)."""
    s = sim.robot.sonar
    x, y, yaw = sim.sonar_world_poses()[i]
    best = math.inf
    for phi in np.linspace(-s.beam_width_rad / 2, s.beam_width_rad / 2, s.rays):
        a = yaw + phi
        if math.cos(a) <= 0 or abs(a) > s.max_incidence_rad:
            continue
        r = (x_face - x) / math.cos(a)
        if r <= s.max_range_m:
            best = min(best, r)
    return best


def test_sonar_ranges_equal_analytic_distance_within_noise():
    robot = make_robot(sonar=atrv_sonar(noise_std_m=0.01))
    world = make_world([{"name": "wall", "size": [0.2, 6.0, 1.0], "pose": [1.6, 0.0, 0.0]}])
    with Simulator(robot, world, seed=3, sonar_schedule=SOLO) as sim:
        scan = sim.sonar()
        for i in (0, 1, 2, 21, 22, 23):
            exp = _expected_wall(sim, i, 1.5)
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
        assert r[0] == pytest.approx(_expected_wall(sim, 0, 1.5), abs=1e-6)
        assert r[0] < 1.0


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
