"""The shipped ATRV-mini pipelines, end to end: validation, the photo-folder overlay, navigation."""

import json
import math
import subprocess
import sys
from pathlib import Path

import cv2
import pytest

from nav_core.graph import load_graph
from nav_core.run import run_graph

REPO = Path(__file__).resolve().parents[2]
PIPELINES = sorted((REPO / "pipelines").glob("*.yaml"))


@pytest.mark.parametrize("path", PIPELINES, ids=lambda p: p.name)
def test_every_shipped_pipeline_validates(path):
    g = load_graph(path)
    assert g.nodes


def test_colour_space_is_one_override():
    for space in ("ycbcr", "hsi", "cmyk"):
        g = load_graph(REPO / "pipelines/atrv_rotated.yaml", [f"threshold.params.space={space}"])
        assert g.nodes["threshold"].params.space == space


def _ranges_from_folder(tmp_path, pipeline: str, overlay: str, *camera_params: str) -> list[dict]:
    """``navflow run pipelines/<pipeline>.yaml --overlay pipelines/overlays/<overlay>.yaml`` with the
    camera's params set (undistorted renders: k1 = 0), as a user runs it; its ranges.jsonl records."""
    rep = tmp_path / "rep"
    sets = [a for kv in camera_params for a in ("--set", f"camera.params.{kv}")]
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "run", f"pipelines/{pipeline}.yaml",
                        "--overlay", f"pipelines/overlays/{overlay}.yaml", *sets,
                        "--set", "robot.camera.k1=0.0", "--report", str(rep)],
                       cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    return [json.loads(ln) for ln in (rep / "ranges.jsonl").read_text().splitlines()]


def test_photo_folder_overlay_writes_per_frame_ranges(tmp_path):
    """Stereo pairs rendered to PNG files stand in for photos; the range of each is in ranges.jsonl."""
    from drivers.sim.core import Simulator

    truth = []
    robot = REPO / "pipelines/robots/atrv_mini.yaml"
    with Simulator(robot, REPO / "pipelines/worlds/atrv_range.yaml", seed=1, distortion=False) as sim:
        cam_x = sim.robot.camera.x_m
        for i, d in enumerate((1.5, 2.5, 4.0)):
            half = sim.world.boxes[0].size[0] / 2
            sim.set_object_pose("target", cam_x + d + half, 0.0, 0.0)  # front face d ahead of the rig
            left, right = sim.render_stereo()
            cv2.imwrite(str(tmp_path / f"left{i}.png"), left)
            cv2.imwrite(str(tmp_path / f"right{i}.png"), right)
            truth.append(d)
    lines = _ranges_from_folder(tmp_path, "atrv_rotated", "image_folder", f"pattern={tmp_path}/left*.png",
                                f"right_pattern={tmp_path}/right*.png")
    assert len(lines) == 3
    for rec, d in zip(lines, truth):
        assert rec["valid"], rec["reason"]
        # the mechanism, not the accuracy (that is `navflow reproduce atrv`'s range experiment)
        assert rec["ranges"][0] == pytest.approx(d, rel=0.15)
    assert [rec["seq"] for rec in lines] == [0, 1, 2]


def test_two_obstacles_side_by_side_each_get_their_range(tmp_path):
    """Two yellow boxes side by side at the two-obstacle study's seeded placements (front faces
    1.5-4 m, both wholly in view), rendered by the simulator and ranged by the shipped rotated
    pipeline from the photo folder: one value per box (combine: auto), each box's own four corners
    (features.moravec_stereo split_objects). One box around both paired corners of different boxes
    (`navflow reproduce atrv --only two`: up to 159 %)."""
    import numpy as np

    from drivers.sim.core import Simulator
    from drivers.sim.studies import atrv

    robot = load_graph(REPO / "pipelines/atrv_rotated.yaml", ["robot.camera.k1=0.0"]).robot
    poses = atrv.two_poses(robot, 8, seed=0)
    with Simulator(robot, atrv.WORLDS / "atrv_range_two.yaml", seed=0, distortion=False) as sim:
        for i, pose in enumerate(poses):
            atrv._place_two(sim, robot, *pose)
            left, right = sim.render_stereo()
            cv2.imwrite(str(tmp_path / f"left{i}.png"), left)
            cv2.imwrite(str(tmp_path / f"right{i}.png"), right)
    truth = [(d1, d2) for d1, _, d2, _ in poses]  # front faces from the rig, the left box first
    lines = _ranges_from_folder(tmp_path, "atrv_rotated", "image_folder", f"pattern={tmp_path}/left*.png",
                                f"right_pattern={tmp_path}/right*.png")
    assert [len(rec["ranges"]) for rec in lines] == [2] * 8, [rec["reason"] for rec in lines]
    err = np.abs(np.array([rec["ranges"] for rec in lines]) / np.array(truth) - 1)
    assert err.max() < 0.12 and err.mean() < 0.04, np.round(100 * err, 1).tolist()


def test_monocular_photo_folder_overlay_ranges_from_the_poses_file(tmp_path):
    """Photos of one camera and the robot's pose at each (poses.csv) stand in for the drive: the
    monocular pipeline ranges the yellow box from every capture after the first."""
    from drivers.sim.core import Simulator

    robot = load_graph(REPO / "pipelines/atrv_monocular.yaml", ["robot.camera.k1=0.0"]).robot
    rows, truth = ["x,y,theta,file"], []
    with Simulator(robot, REPO / "pipelines/worlds/atrv_range.yaml", seed=1, distortion=False) as sim:
        half = sim.world.boxes[0].size[0] / 2
        sim.set_object_pose("target", 4.0, 0.5, 0.0)  # off the axis: its vertical edges move in the image
        for i in range(5):
            sim.set_robot_pose(0.5 * i, 0.0, 0.0)
            cv2.imwrite(str(tmp_path / f"img{i}.png"), sim.render_mono())
            rows.append(f"{0.5 * i},0.0,0.0,img{i}.png")
            truth.append(4.0 - half - 0.5 * i - sim.robot.camera.x_m)  # the front face, from the camera
    (tmp_path / "poses.csv").write_text("\n".join(rows) + "\n")
    lines = _ranges_from_folder(tmp_path, "atrv_monocular", "image_folder_monocular", f"pattern={tmp_path}/img*.png",
                                f"poses={tmp_path}/poses.csv")
    assert [rec["seq"] for rec in lines] == [0, 1, 2, 3, 4]
    assert not lines[0]["valid"] and "first capture" in lines[0]["reason"]
    for rec, d in zip(lines[1:], truth[1:]):
        assert rec["valid"] and "baseline 0.500 m" in rec["reason"], rec["reason"]
        # the mechanism (poses -> baseline -> Eq. 8), not the accuracy: integer pixels over 0.5 m
        assert min(rec["ranges"]) == pytest.approx(d, rel=0.2)


def test_photo_folder_overlay_missing_files_is_a_clear_error(tmp_path):
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "run", "pipelines/atrv_rotated.yaml",
                        "--overlay", "pipelines/overlays/image_folder.yaml",
                        "--set", f"camera.params.pattern={tmp_path}/nothing*.png"],
                       cwd=REPO, capture_output=True, text=True)
    # found before anything runs (exit 2), each at the line that set it: the --set, and the
    # overlay's own right_pattern default, which matches nothing next to the overlay either
    assert r.returncode == 2, r.stderr
    assert (f"--set:1:23: node 'camera' params.pattern: no file matches '{tmp_path}/nothing*.png'\n"
            in r.stderr), r.stderr
    assert ("image_folder.yaml:14:51: node 'camera' params.right_pattern: no file matches 'right*.png' "
            "(relative to ") in r.stderr, r.stderr


@pytest.mark.slow
def test_atrv_rotated_reaches_the_goal_without_collision(tmp_path):
    res = run_graph(load_graph(REPO / "pipelines/atrv_rotated.yaml"), report_dir=tmp_path, progress=False)
    s = res.summary
    assert res.exit_code == 0 and s["goal_reached"] and s["collisions"] == 0, s["exit_reason"]
    assert (tmp_path / "trajectory.png").stat().st_size > 10_000
    assert math.isfinite(s["min_clearance_m"]) and s["min_clearance_m"] > 0.05


@pytest.mark.slow
def test_atrv_rotated_drives_under_the_real_time_executor(tmp_path):
    """Wall-clock run: the simulator's stamps and the run clock start together, so the motion node's
    staleness checks pass and the robot moves (it stood still when the clock started before setup).
    The kernels are compiled first, as ``navflow warmup`` does: on an empty numba cache the first
    frames would take seconds of compiling, the motion node would rightly stop on stale vision, and
    whether the robot got 0.3 m in 4 s would depend on which tests ran before."""
    from nav_core.warmup import modules_of, warm_one

    graph = load_graph(REPO / "pipelines/atrv_rotated.yaml")
    for mod in modules_of([graph]):
        warm_one(mod)
    res = run_graph(graph, executor="realtime", duration_s=4.0, report_dir=tmp_path, progress=False)
    assert res.exit_code == 0, res.summary["exit_reason"]
    assert res.summary["path_length_m"] > 0.3 and res.summary["collisions"] == 0  # it drove (0.6 m/s cruise)


def _split(host, port, *extra):
    import os

    args = [sys.executable, "-m", "nav_core.cli", "run", "pipelines/atrv_rotated_split.yaml", "--host", host,
            "--set", f"hosts.robot.listen=[tcp/127.0.0.1:{port}]",
            "--set", f"hosts.laptop.connect=[tcp/127.0.0.1:{port}]", *extra]
    return subprocess.Popen(args, cwd=REPO, env=dict(os.environ, PYTHONUNBUFFERED="1"), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)


def _finish(robot, laptop, robot_timeout_s: float):
    """Both hosts' (stdout, stderr) once they ended; either is killed if the test fails first."""
    try:
        return robot.communicate(timeout=robot_timeout_s), laptop.communicate(timeout=30)
    finally:
        for p in (robot, laptop):
            if p.poll() is None:
                p.kill()


def _free_port():
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_split_pipeline_ends_on_both_hosts_when_the_robot_runs_a_frame_count(tmp_path):
    """An audit's top finding: `--frames 60` on the robot hung both processes for ever. The graph
    has a cycle across the hosts (sim -> laptop -> range -> motion): the robot waited for 'range' to
    end, the laptop for 'sim', whose end was only announced when the robot's whole run was over. A
    source that ends now says so at once. A frame count on the laptop, which runs no source, is
    refused (it was ignored)."""
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "run", "pipelines/atrv_rotated_split.yaml", "--host",
                        "laptop", "--frames", "30"], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 2 and "host 'laptop' runs no source" in r.stderr, r.stderr
    port = _free_port()
    laptop = _split("laptop", port, "--report", str(tmp_path / "laptop"))
    robot = _split("robot", port, "--frames", "40", "--report", str(tmp_path / "robot"))
    (r_out, r_err), (l_out, l_err) = _finish(robot, laptop, robot_timeout_s=120)
    assert robot.returncode == 0 and "frames limit reached (40 ticks, " in r_out, (r_out, r_err)
    assert laptop.returncode == 0 and "sim: frames limit reached (40)" in l_out, (l_out, l_err)
    rows = (tmp_path / "robot" / "trajectory.csv").read_text().strip().splitlines()
    assert rows[-1].endswith(",0.000000,0.000000")  # the robot's last command: stop


@pytest.mark.slow
def test_split_pipeline_over_zenoh_and_the_robot_stops_when_the_laptop_dies(tmp_path):
    """Simulator + motion on 'robot', vision on 'laptop', two processes over zenoh on 127.0.0.1.
    A normal end (time limit) ends both with exit 0 and ranges crossed the link; killing the
    laptop makes the robot stop and exit 1."""
    import signal
    import time

    port = _free_port()
    laptop = _split("laptop", port, "--report", str(tmp_path / "laptop"))
    robot = _split("robot", port, "--set", "sim.params.max_time_s=6", "--report", str(tmp_path / "robot"))
    (r_out, r_err), (l_out, l_err) = _finish(robot, laptop, robot_timeout_s=90)
    assert robot.returncode == 0 and "time limit" in r_out + r_err, (r_out, r_err)
    assert laptop.returncode == 0 and "remote producers ended" in l_out + l_err, (l_out, l_err)
    assert "messages received (no source on host laptop)" in l_out, l_out  # it said "after 0 ticks"
    rs = json.loads((tmp_path / "robot" / "summary.json").read_text())
    ls = json.loads((tmp_path / "laptop" / "summary.json").read_text())
    # on a fresh clone the laptop compiles its numba kernels during the run (threshold ~1 s), so only
    # the frames after that reach the range stage: count that ranges crossed, not how many
    assert ls["nodes"]["range"]["msgs_out"] >= 3 and rs["nodes"]["motion"]["msgs_in"] > ls["nodes"]["range"]["msgs_out"]
    assert rs["path_length_m"] > 0.5

    port = _free_port()
    laptop = _split("laptop", port)
    robot = _split("robot", port, "--report", str(tmp_path / "robot2"))
    try:
        time.sleep(8)
        assert robot.poll() is None, robot.communicate()
        laptop.send_signal(signal.SIGKILL)
        r_out, r_err = robot.communicate(timeout=30)
    finally:
        for p in (robot, laptop):
            if p.poll() is None:
                p.kill()
    assert robot.returncode == 1 and "was lost" in r_out + r_err, (r_out, r_err)
    s2 = json.loads((tmp_path / "robot2" / "summary.json").read_text())
    assert s2["exit_code"] == 1 and s2["collisions"] == 0


@pytest.mark.parametrize("overrides, where, field, text", [
    # each ran (exit 0) with every range invalid: "no correspondences ... correlation:no-stereo"
    (["correspond.params.method=correlation", "correspond.params.image=grey"], "--set:2:", "params.image",
     "image: grey correlates the grey images of input 'stereo', which is not wired"),
    (["correspond.params.refine=face_edge"], "--set:1:", "params.refine",
     "refine: face_edge measures edges in the colour pair of input 'stereo', which is not wired"),
    (["correspond.params.refine=epipolar", "correspond.params.image=grey"], "--set:2:", "params.image",
     "image: grey refines on the grey images of input 'stereo'"),
    # failed the run in the range node's setup (exit 1)
    (["robot.camera.rig=mono"], "--set:1:18:", "robot.camera.rig",  # where the profile value is set
     "camera rig 'mono' (the robot profile's camera.rig) has no stereo range"),
])
def test_settings_the_wiring_cannot_serve_are_found_before_the_run(overrides, where, field, text):
    from nav_core.errors import PipelineError

    with pytest.raises(PipelineError) as e:
        load_graph(REPO / "pipelines/atrv_rotated.yaml", overrides)
    (prob,) = e.value.problems
    line = str(prob)
    assert where in line and text in line, line
    assert prob.field == field and prob.node in ("correspond", "range"), line


def test_a_robot_profile_the_motion_node_cannot_drive_is_found_before_the_run():
    # the Robotank profile has no sonar ring: `navflow check` said ok and the run failed in the
    # motion node's setup (exit 1); sonar off, the same profile checks
    from nav_core.errors import PipelineError

    with pytest.raises(PipelineError) as e:
        load_graph(REPO / "pipelines/atrv_monocular.yaml", ["robot=robots/robotank.yaml"])
    (prob,) = e.value.problems
    assert prob.node == "motion" and prob.field == "params.use_sonar", str(prob)
    assert "use_sonar is on but no front sonar indices are known" in str(prob)
    load_graph(REPO / "pipelines/atrv_monocular.yaml", ["robot=robots/robotank.yaml", "motion.params.use_sonar=false"])


def test_the_colour_pair_settings_validate_once_the_pair_is_wired():
    g = load_graph(REPO / "pipelines/atrv_rotated.yaml",
                   ["correspond.params.refine=face_edge", "correspond.params.image=grey",
                    "correspond.inputs.stereo=sim/stereo"])
    assert any(e.dst == "correspond" and e.dst_port == "stereo" for e in g.edges)


def test_a_list_set_on_the_command_line_is_reported_there_once():
    # --set 'threshold.params.colours=[purple]' was reported at atrv_base.yaml's colours line (the
    # replaced list's item 0 kept its mark), plus "Tuple should have at least 1 item after validation"
    from nav_core.errors import PipelineError

    with pytest.raises(PipelineError) as e:
        load_graph(REPO / "pipelines/atrv_rotated.yaml", ["threshold.params.colours=[purple]"])
    assert [str(p) for p in e.value.problems] == [
        "--set:1:26: node 'threshold' params.colours.0: Input should be 'red', 'green', 'blue' or 'yellow' "
        "(got 'purple')"]
    with pytest.raises(PipelineError) as e:  # an empty list is still too short, said once
        load_graph(REPO / "pipelines/atrv_rotated.yaml", ["threshold.params.colours=[]"])
    (prob,) = e.value.problems
    assert str(prob).startswith("--set:1:26: node 'threshold' params.colours: Tuple should have at least 1 item")


def test_a_clock_the_simulator_cannot_follow_is_found_before_a_lockstep_run():
    # --set clock.rate_hz=10 (sim dt 0.05 s) passed navflow check and failed the run in the
    # simulator's setup, exit 1; the real-time executors have no tick, so there it is no problem
    from nav_core.errors import PipelineError

    with pytest.raises(PipelineError) as e:
        load_graph(REPO / "pipelines/atrv_rotated.yaml", ["clock.rate_hz=10"])
    (prob,) = e.value.problems
    assert prob.node == "sim" and prob.field == "params.dt", str(prob)
    assert "0.05 s but the pipeline's clock ticks every 0.1 s" in str(prob) and "set clock.rate_hz = 20" in str(prob)
    assert load_graph(REPO / "pipelines/atrv_rotated.yaml", ["clock.rate_hz=10"], executor="realtime")
    assert load_graph(REPO / "pipelines/atrv_rotated.yaml", ["clock.rate_hz=10", "executor=realtime"])
    # a host's run is lockstep only when --executor says so (the zenoh executor otherwise)
    split = REPO / "pipelines/atrv_rotated_split.yaml"
    assert load_graph(split, ["clock.rate_hz=10"], host="robot")
    with pytest.raises(PipelineError):
        load_graph(split, ["clock.rate_hz=10"], host="robot", executor="lockstep")
