"""Kinematics, collisions, odometry, potentiometers and determinism of the simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.sim.core import Simulator
from drivers.sim.odometry import potentiometer_volts, track_speed, unwrap_potentiometer
from tests.drivers.conftest import make_robot, make_world

TRACKS = {"kind": "tracks", "command": "track_voltage", "volt_deadband": 1.0, "volt_saturation": 9.0,
          "speed_per_volt": 0.05, "track_width_m": 0.42, "pulley_radius_m": 0.03, "pot_v_max": 5.0,
          "pot_noise_v": 0.03}


def _arc(v, w, T):
    if w == 0:
        return v * T, 0.0, 0.0
    return v / w * math.sin(w * T), v / w * (1 - math.cos(w * T)), w * T


@pytest.mark.parametrize("v,w", [(0.4, 0.0), (0.3, 0.5), (-0.2, -0.8), (0.0, 1.0)])
def test_twist_gives_arc_pose(v, w):
    with Simulator(make_robot(), make_world([])) as sim:
        for _ in range(40):
            sim.step(v, w, 0.05)
        x, y, th = sim.pose()
    ex, ey, eth = _arc(v, w, 2.0)
    assert (x, y) == pytest.approx((ex, ey), abs=1e-9)
    assert math.atan2(math.sin(th - eth), math.cos(th - eth)) == pytest.approx(0.0, abs=1e-9)


def test_acceleration_and_speed_limits():
    robot = make_robot(drive={"max_accel": 0.5, "max_v": 0.6})
    with Simulator(robot, make_world([])) as sim:
        for _ in range(20):
            sim.step(5.0, 0.0, 0.1)     # 2 s: ramps at 0.5 m/s^2 to 0.6 m/s (1.2 s), then cruises
        x, _, _ = sim.pose()
    ramp = 0.5 * 0.5 * 1.2 ** 2
    # discrete ramp: v_k = 0.05 k for k = 1..12, then 0.6 for 8 ticks
    assert x == pytest.approx(sum(0.05 * k * 0.1 for k in range(1, 13)) + 0.6 * 0.8, abs=1e-9)
    assert abs(x - (ramp + 0.6 * 0.8)) < 0.05


@pytest.mark.parametrize("vl,vr", [(3.0, 6.0), (-4.0, 4.0), (12.0, 10.0), (0.5, -0.8)])
def test_track_voltages_give_kinematic_pose(vl, vr):
    robot = make_robot(drive=TRACKS)
    sl = 0.05 * (min(abs(vl), 9.0) - 1.0) * np.sign(vl) if abs(vl) > 1 else 0.0
    sr = 0.05 * (min(abs(vr), 9.0) - 1.0) * np.sign(vr) if abs(vr) > 1 else 0.0
    v, w = (sl + sr) / 2, (sr - sl) / 0.42
    with Simulator(robot, make_world([])) as sim:
        for _ in range(30):
            sim.step_tracks(vl, vr, 0.05)
        x, y, th = sim.pose()
    ex, ey, eth = _arc(v, w, 1.5)
    assert (x, y) == pytest.approx((ex, ey), abs=1e-9)
    assert th == pytest.approx(math.atan2(math.sin(eth), math.cos(eth)), abs=1e-9)
    if vr > vl:
        assert th > 0 or w == 0      # higher right-track voltage turns left


def test_track_speed_deadband_saturation():
    assert track_speed(0.9, 1.0, 9.0, 0.05) == 0.0
    assert track_speed(-5.0, 1.0, 9.0, 0.05) == pytest.approx(-0.2)
    assert track_speed(10.0, 1.0, 9.0, 0.05) == track_speed(9.0, 1.0, 9.0, 0.05)


def test_potentiometer_unwrap_recovers_distance():
    robot = make_robot(drive=TRACKS)
    with Simulator(robot, make_world([]), seed=5) as sim:
        volts = [sim.potentiometers()]
        for _ in range(200):
            sim.step_tracks(5.0, 7.0, 0.05)
            volts.append(sim.potentiometers())
        volts = np.asarray(volts)
        left = unwrap_potentiometer(volts[:, 0], 5.0, 0.03)
        right = unwrap_potentiometer(volts[:, 1], 5.0, 0.03)
        assert sim.travel_left > 4 * 2 * math.pi * 0.03          # several revolutions (wraps)
        # noise 0.03 V of 5 V per revolution: ~1 mm of track travel
        assert left[-1] == pytest.approx(sim.travel_left, abs=0.005)
        assert right[-1] == pytest.approx(sim.travel_right, abs=0.005)
    wraps = np.sum(np.diff(volts[:, 0]) < -2.5)
    assert wraps >= 4


def test_potentiometer_sawtooth_shape(rng):
    r = 0.03
    assert potentiometer_volts(0.0, r, 5.0, 0.0, rng) == 0.0
    assert potentiometer_volts(math.pi * r, r, 5.0, 0.0, rng) == pytest.approx(2.5)
    assert potentiometer_volts(2.25 * math.pi * r, r, 5.0, 0.0, rng) == pytest.approx(0.625)


def test_collision_stops_robot_and_counts_once():
    world = make_world([{"name": "b", "size": [0.3, 1.0, 0.4], "pose": [1.0, 0.0, 0.0]}])
    with Simulator(make_robot(), world) as sim:
        blocked = [sim.step(0.5, 0.0, 0.05) for _ in range(60)]
        x, _, _ = sim.pose()
        assert any(blocked)
        assert sim.collisions == 1
        assert len(sim.collision_xy) == 1 and sim.collision_xy[0] == pytest.approx((x, 0.0), abs=1e-9)  # plotted
        assert x + 0.25 <= 1.0 - 0.15 + 1e-9          # the footprint never entered the box
        assert sim.last_contact == "b"
        assert sim.min_clearance < 0.03
        for _ in range(10):
            sim.step(-0.5, 0.0, 0.05)                   # backing off is allowed
        assert sim.pose()[0] < x and not sim.colliding


def test_odometry_drifts_with_noise_and_is_exact_without():
    with Simulator(make_robot(drive={"encoder_noise": 0.0}), make_world([])) as sim:
        for _ in range(40):
            sim.step(0.3, 0.4, 0.05)
        assert (sim.odom.x, sim.odom.y) == pytest.approx(sim.pose()[:2], abs=1e-3)
    with Simulator(make_robot(drive={"encoder_noise": 0.05}), make_world([]), seed=2) as sim:
        for _ in range(40):
            sim.step(0.3, 0.4, 0.05)
        err = math.hypot(sim.odom.x - sim.pose()[0], sim.odom.y - sim.pose()[1])
        assert 0 < err < 0.1
        assert sim.odom.distance_m == pytest.approx(0.6, rel=0.1)


def test_set_object_pose_moves_box():
    world = make_world([{"name": "target", "preset": "type_ii", "pose": [2.0, 0.0, 0.0]}])
    with Simulator(make_robot("mono"), world) as sim:
        d1 = np.nanmedian(sim.depth()[sim.gt_mask()[0] == 1])
        sim.set_object_pose("target", 4.0, 0.0, 0.0)
        d2 = np.nanmedian(sim.depth()[sim.gt_mask()[0] == 1])
        assert d2 > d1 + 1.5
        with pytest.raises(KeyError, match="target"):
            sim.set_object_pose("nothing", 0, 0)


def test_same_seed_same_images_and_trajectory():
    def run(seed):
        with Simulator("pipelines/robots/atrv_mini.yaml", "pipelines/worlds/atrv_two_obstacles.yaml", seed=seed) as sim:
            frames = []
            for k in range(30):
                sim.step(0.4, 0.3 * math.sin(k / 5), 0.05)
                if k % 10 == 0:
                    frames.append(sim.render_stereo())
            return frames, np.asarray(sim.trajectory), sim.sonar()["ranges"], (sim.odom.x, sim.odom.y)

    a, b, c = run(11), run(11), run(12)
    for (l1, r1), (l2, r2) in zip(a[0], b[0]):
        assert np.array_equal(l1, l2) and np.array_equal(r1, r2)
    assert np.array_equal(a[1], b[1]) and np.array_equal(a[2], b[2]) and a[3] == b[3]
    assert not np.array_equal(a[0][0][0], c[0][0][0])        # another seed: another world variation
