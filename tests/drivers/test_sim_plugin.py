"""The sim.mujoco plugin: ports, stamps, goal / time-limit stops, report files."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from drivers.sim.plugin import MujocoSim
from nav_core.plugin import Context, StopPipeline, check_plugin_class
from schemas.messages import Header, TrackCommand, Twist
from schemas.robot import load_robot_profile

ROOT = Path(__file__).resolve().parents[2]


def _node(**params):
    ctx = Context(base_dir=ROOT / "pipelines", seed=4,
                  robot=load_robot_profile(ROOT / "pipelines/robots/atrv_mini.yaml").model_dump())
    return MujocoSim({"world": "worlds/atrv_two_obstacles.yaml", **params}, ctx)


def test_plugin_class_is_well_formed():
    assert check_plugin_class(MujocoSim) == []
    assert MujocoSim.inputs["cmd_vel"].policy == "latest" and not MujocoSim.inputs["cmd_vel"].required


def test_outputs_stamps_and_goal_reached(tmp_path):
    node = _node(goal=(1.0, 0.0), goal_tolerance_m=0.2, dt=0.05, camera_rate_hz=10, sonar_rate_hz=5)
    node.setup()
    try:
        seen: dict[str, list] = {}
        with pytest.raises(StopPipeline, match="goal reached"):
            for k in range(200):
                out = node.process(cmd_vel=Twist(header=Header(seq=k), v=0.5, omega=0.0))
                for port, msg in out.items():
                    seen.setdefault(port, []).append(msg)
        assert node.goal_reached
        stamps = [m.stamp_ns for m in seen["gt_pose"]]
        assert stamps[:3] == [50_000_000, 100_000_000, 150_000_000]
        assert [m.stamp_ns for m in seen["stereo"]][:2] == [100_000_000, 200_000_000]
        assert [m.stamp_ns for m in seen["sonar"]][:1] == [200_000_000]
        st = seen["stereo"][0]
        assert st.left.data.shape == (240, 320, 3) and st.right.header.frame_id == "right"
        assert seen["gt_mask"][0].labels[1] == "type_i_1"
        assert seen["gt_depth"][0].data.dtype == np.float32
        assert seen["goal"][0].x == 1.0 and "pot" not in seen
        summary = node.report(tmp_path)
    finally:
        node.teardown()
        node.teardown()                                   # idempotent
    assert summary["goal_reached"] and summary["collisions"] == 0
    assert summary["path_length_m"] == pytest.approx(0.8, abs=0.1)
    assert summary["min_clearance_m"] > 0.5
    rows = list(csv.reader(open(tmp_path / "trajectory.csv")))
    assert rows[0] == ["t", "x", "y", "theta", "v", "omega"] and len(rows) > 10
    assert (tmp_path / "trajectory.png").stat().st_size > 10_000


def test_teardown_commands_zero_velocity_and_logs_it(tmp_path):
    # a run that ends mid-drive (frames limit, signal, a lost host) leaves the robot told to stop
    node = _node(ground_truth=False)
    node.setup()
    for k in range(10):
        node.process(cmd_vel=Twist(header=Header(seq=k), v=0.5, omega=0.2))
    moving = node.sim.trajectory[-1]
    assert moving[4] > 0.0 and moving[5] > 0.0
    node.teardown()
    node.teardown()                                   # idempotent: one zero row
    assert node.sim.trajectory[-1] == (*moving[:4], 0.0, 0.0) and node.sim.trajectory[-2] == moving
    node.report(tmp_path)
    last = list(csv.reader(open(tmp_path / "trajectory.csv")))[-1]
    assert [float(v) for v in last[4:]] == [0.0, 0.0]


def test_time_limit_and_command_timeout():
    node = _node(max_time_s=1.0, command_timeout_s=0.2, ground_truth=False)
    node.setup()
    try:
        cmd = Twist(header=Header(seq=1), v=0.5)
        with pytest.raises(StopPipeline, match="time limit"):
            for _ in range(100):
                node.process(cmd_vel=cmd)              # the same (stale) message every tick
        # moved only while the command was fresh (0.2 s + deceleration)
        assert node.sim.pose()[0] < 0.2
    finally:
        node.teardown()


def test_track_commands_and_potentiometer_output():
    ctx = Context(base_dir=ROOT / "pipelines", robot={})
    node = MujocoSim({"robot": "robots/robotank.yaml", "world": "worlds/robotank_room.yaml",
                      "camera_rate_hz": 5, "ground_truth": False}, ctx)
    node.setup()
    try:
        for k in range(10):
            out = node.process(track_cmd=TrackCommand(header=Header(seq=k), left=6.0, right=6.0))
        assert "pot" in out and 0.0 <= out["pot"].left_v <= 5.0
        assert node.sim.pose()[0] > 0.05
    finally:
        node.teardown()


def test_missing_robot_is_a_clear_error():
    node = MujocoSim({"world": "worlds/atrv_range.yaml"}, Context(base_dir=ROOT / "pipelines"))
    with pytest.raises(ValueError, match="no robot profile"):
        node.setup()


def test_ground_truth_is_rendered_only_when_something_reads_it(tmp_path):
    """Default ``ground_truth: None``: gt_mask / gt_depth come with the camera frames only when the
    context says something reads one (the renders cost more than the colour pair); an explicit
    setting wins. The executors fill the context: the wired output ports, or None (all) under a tap."""
    from nav_core.executors.lockstep import LockstepExecutor
    from nav_core.graph import load_graph

    def ports(consumed, **params):
        node = _node(camera_rate_hz=20, **params)
        node.ctx.consumed_outputs = consumed
        node.setup()
        try:
            return set(node.process()) | set(node.process())
        finally:
            node.teardown()

    only_image = ports(frozenset({"image"}))
    assert {"image", "stereo"} <= only_image and not {"gt_mask", "gt_depth"} & only_image
    assert {"gt_mask", "gt_depth"} <= ports(frozenset({"gt_depth"}))
    assert {"gt_mask", "gt_depth"} <= ports(None)
    assert {"gt_mask", "gt_depth"} <= ports(frozenset(), ground_truth=True)
    assert not {"gt_mask", "gt_depth"} & ports(None, ground_truth=False)

    p = tmp_path / "gt.yaml"
    p.write_text(f"name: gt\nclock: {{rate_hz: 20}}\nrobot: {ROOT}/pipelines/robots/atrv_mini.yaml\nnodes:\n"
                 f"  sim: {{plugin: sim.mujoco, params: {{world: {ROOT}/pipelines/worlds/atrv_two_obstacles.yaml, "
                 f"camera_rate_hz: 10}}}}\n"
                 f"  img: {{plugin: core.recorder, inputs: {{msg: sim/image}}}}\n"
                 f"  gt: {{plugin: core.recorder, inputs: {{msg: sim/gt_depth}}}}\n")
    g = load_graph(p)
    assert LockstepExecutor(g).rts["sim"].plugin.ctx.consumed_outputs == frozenset({"image", "gt_depth"})
    assert LockstepExecutor(g).rts["img"].plugin.ctx.consumed_outputs == frozenset()
    assert LockstepExecutor(g, on_output=lambda *a: None).rts["sim"].plugin.ctx.consumed_outputs is None
    assert Context().consumes("anything") and not Context(consumed_outputs=frozenset({"a"})).consumes("b")
