"""Bad input never stops the ATRV pipeline: no obstacle, an obstacle in one camera only, empty masks,
NaN ranges each give a defined output (no range, with the reason) and safe motion."""

import json
import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from nav_core.plugin import Context
from plugins.navigation.atrv_motion import AtrvMotion
from schemas.messages import Goal, Header, Odometry, RangeEstimate

REPO = Path(__file__).resolve().parents[2]
ROBOT = {"drive": {"max_v": 0.6, "max_omega": 1.5}, "sonar": {"front_left": [0, 1, 2, 3], "front_right": [20, 21, 22, 23]}}


def _run_folder(tmp_path, pairs):
    for i, (left, right) in enumerate(pairs):
        cv2.imwrite(str(tmp_path / f"l{i}.png"), left)
        cv2.imwrite(str(tmp_path / f"r{i}.png"), right)
    rep = tmp_path / "rep"
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "run", "pipelines/atrv_rotated.yaml",
                        "--overlay", "pipelines/overlays/image_folder.yaml",
                        "--set", f"camera.params.pattern={tmp_path}/l*.png",
                        "--set", f"camera.params.right_pattern={tmp_path}/r*.png", "--report", str(rep)],
                       cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    # which photos each frame was: joined to its range by seq
    frames = [json.loads(ln) for ln in (rep / "camera.frames.jsonl").read_text().splitlines()]
    assert [(f["seq"], Path(f["left"]).name, Path(f["right"]).name) for f in frames] == [
        (i, f"l{i}.png", f"r{i}.png") for i in range(len(pairs))]
    return [json.loads(ln) for ln in (rep / "ranges.jsonl").read_text().splitlines()]


def test_no_obstacle_and_one_camera_only_give_no_range_with_a_reason(tmp_path):
    grey = np.full((240, 320, 3), 120, np.uint8)
    noisy = np.random.default_rng(0).integers(60, 200, (240, 320, 3), dtype=np.uint8)
    yellow = grey.copy()
    yellow[100:160, 140:200] = (20, 220, 230)  # BGR yellow patch
    recs = _run_folder(tmp_path, [(grey, grey), (noisy, noisy), (yellow, grey), (grey, yellow)])
    assert len(recs) == 4
    for rec in recs:
        assert rec["valid"] is False and rec["reason"], rec
        assert rec["ranges"] == []
    # the first cause is named: the threshold found no object in a mask
    assert recs[0]["reason"].endswith(": no object pixels in either mask"), recs[0]["reason"]
    assert recs[2]["reason"].endswith(": no object pixels in the right mask"), recs[2]["reason"]
    assert recs[3]["reason"].endswith(": no object pixels in the left mask"), recs[3]["reason"]


def _motion():
    node = AtrvMotion({"use_sonar": False}, Context(robot=ROBOT, clock_ns=lambda: 0))
    node.setup()
    return node


@pytest.mark.parametrize("rng", [
    RangeEstimate(valid=False, reason="no object"),
    RangeEstimate(ranges=np.array([math.nan]), bearings=np.array([math.nan]), lateral=np.array([math.nan])),
    RangeEstimate(ranges=np.array([-1.0]), bearings=np.array([0.0]), lateral=np.array([0.0])),
])
def test_motion_stays_finite_and_bounded_on_bad_ranges(rng):
    node = _motion()
    out = node.process(odom=Odometry(), goal=Goal(x=5.0, y=0.0), sonar=None, range=rng)
    tw = out["cmd_vel"]
    assert math.isfinite(tw.v) and math.isfinite(tw.omega)
    assert abs(tw.v) <= 0.6 + 1e-9 and abs(tw.omega) <= 1.5 + 1e-9
