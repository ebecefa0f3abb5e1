"""summary.json's simulator keys: a run with collisions reports 0 clearance (it said 0.000396 m after 3
collisions: the pose logged at a contact is the one before it), and sim time without float noise
(89.99999999999703 for 1800 ticks of 0.05 s)."""

import json
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_a_run_into_a_box_reports_zero_clearance_and_whole_sim_time(tmp_path):
    (tmp_path / "w.yaml").write_text(textwrap.dedent("""
        name: bump
        arena: {length_m: 6.0, width_m: 4.0, centre: [1.0, 0.0]}
        start: [0.0, 0.0, 0.0]
        goal: {x: 3.0, y: 0.0}
        boxes:
          - {name: ahead, size: [0.5, 2.0, 0.5], pose: [1.0, 0.0, 0.0]}
        """))
    p = tmp_path / "p.yaml"
    p.write_text(textwrap.dedent(f"""
        name: bump
        clock: {{rate_hz: 20}}
        robot: {REPO / "pipelines" / "robots" / "atrv_mini.yaml"}
        nodes:
          drive: {{plugin: core.counter}}   # v = tick index: full speed ahead (clamped to max_v)
          sim:
            plugin: sim.mujoco
            params: {{world: w.yaml, camera_rate_hz: 1, sonar_rate_hz: 1, max_time_s: 3, ground_truth: false}}
            inputs: {{cmd_vel: drive/twist}}
        """))
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "run", str(p), "--report", str(tmp_path / "r")],
                       cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert s["exit_reason"] == "stopped: time limit" and s["collisions"] >= 1, s
    assert s["min_clearance_m"] == 0.0 and s["sim_time_s"] == 3.0, s
    # every tick counted, the one that reached the time limit too (it said 59: one short of the steps)
    rows = (tmp_path / "r" / "trajectory.csv").read_text().strip().splitlines()
    assert s["ticks"] == 60 == len(rows) - 2 == round(s["sim_time_s"] / 0.05), s["ticks"]  # (a header, the start)
    # what was hit and how far from the goal the robot ended (the study's results had them, summary.json not)
    assert s["collided_with"] == ["ahead"], s
    last = (tmp_path / "r" / "trajectory.csv").read_text().strip().splitlines()[-1].split(",")
    assert abs(s["final_goal_distance_m"] - ((3.0 - float(last[1])) ** 2 + float(last[2]) ** 2) ** 0.5) < 1e-5, s
    assert s["path_length_m"] == round(s["path_length_m"], 6)
    assert "min_clearance_m=0," in r.stdout and "sim_time_s=3\n" in r.stdout, r.stdout
