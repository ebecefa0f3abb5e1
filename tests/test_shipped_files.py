"""Every robot profile and world shipped under pipelines/ loads with navflow's own loaders and builds a
simulator model: a broken shipped file fails here, not on a user's first run. Some files are used by
no pipeline or study (patrolbot.yaml, patrolbot_clutter.yaml, calibration_chessboard.yaml), so no
other test would notice."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import pytest

from drivers.sim.core import Simulator
from drivers.sim.world import build_mjcf, load_world
from schemas.robot import load_robot_profile

REPO = Path(__file__).resolve().parents[1]
ROBOTS = sorted((REPO / "pipelines" / "robots").glob("*.yaml"))
WORLDS = sorted((REPO / "pipelines" / "worlds").glob("*.yaml"))


def test_the_shipped_files_are_found():
    assert {"atrv_mini", "patrolbot", "robotank"} <= {p.stem for p in ROBOTS}
    assert {"patrolbot_clutter", "calibration_chessboard", "robotank_room"} <= {p.stem for p in WORLDS}


@pytest.mark.parametrize("path", ROBOTS, ids=lambda p: p.stem)
def test_shipped_robot_profile_loads(path):
    robot = load_robot_profile(path)
    assert robot.name
    s = robot.sonar
    if s is not None:
        assert len(s.poses) == s.count
        if s.schedule is not None:  # every sensor fired, each in one slot
            assert sorted(i for slot in s.schedule for i in slot) == list(range(s.count))


@pytest.mark.parametrize("path", WORLDS, ids=lambda p: p.stem)
def test_shipped_world_loads_and_builds_with_every_robot(path):
    for seed in (0, 1):  # with its seeded variation applied
        world = load_world(path, seed=seed)
        for rp in ROBOTS:
            model = mujoco.MjModel.from_xml_string(build_mjcf(world, load_robot_profile(rp)))
            assert model.nbody > 1


def test_patrolbot_profile_has_the_papers_values():
    """Units in the file ("59 cm", "5000 mm", "48 deg") are read as the comments say."""
    r = load_robot_profile(REPO / "pipelines" / "robots" / "patrolbot.yaml")
    assert (r.footprint.length_m, r.footprint.width_m, r.footprint.height_m) == pytest.approx((0.59, 0.48, 0.38))
    assert r.drive.kind == "diff" and r.drive.track_width_m == pytest.approx(0.40)
    assert (r.camera.rig, r.camera.width, r.camera.height, r.camera.fps) == ("mono", 640, 480, 25)
    assert r.camera.hfov_rad == pytest.approx(math.radians(48))
    s = r.sonar
    assert s.count == 16 and s.max_range_m == pytest.approx(5.0) and s.min_range_m == pytest.approx(0.15)
    assert s.front_left == [1, 2, 3] and s.front_right == [4, 5, 6]


def test_patrolbot_runs_in_its_clutter_world_and_the_chessboard_world_loads():
    robot = REPO / "pipelines" / "robots" / "patrolbot.yaml"
    world = REPO / "pipelines" / "worlds" / "patrolbot_clutter.yaml"
    with Simulator(robot, world) as sim:
        assert sorted(sim.labels.values()) == ["box_1", "box_2", "box_3", "box_4", "pink_ball", "wall"]
        for _ in range(3):
            sim.step(0.3, 0.0, 0.05)
        scan = sim.sonar()
        assert scan["ranges"].shape == (16,) and scan["valid"].all()
        assert sim.pose()[0] > 0.0
    cb = load_world(REPO / "pipelines" / "worlds" / "calibration_chessboard.yaml")
    (board,) = cb.chessboards
    assert board.squares == (10, 7) and board.square_m == pytest.approx(0.06)
    assert board.pose == pytest.approx((1.2, 0.0, 0.5, math.pi))
