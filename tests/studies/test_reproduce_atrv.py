"""``navflow reproduce atrv --quick``: results.json layout and sanity (spec atrv.md "Reported ...")."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from drivers.sim.studies import atrv


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    assert atrv.main(["--quick", "--out", str(out), "--seed", "0"]) == 0
    return out, json.loads((out / "results.json").read_text())


@pytest.mark.slow
def test_layout_and_figures(quick):
    out, res = quick
    assert {"range", "two", "colour", "nav", "seed", "quick"} <= set(res)
    for rig in ("rotated", "parallel"):
        assert set(res["two"]["rigs"][rig]) == set(atrv.TWO_METHODS)
        for r in res["two"]["rigs"][rig].values():
            assert {"n_two", "n_total", "max_pct", "mean_pct", "points"} <= set(r) and r["n_total"] == 4
    for rig in ("rotated", "parallel", "monocular"):
        assert (out / f"range_{rig}.png").is_file()
        for method in ("integer", "subpixel"):
            r = res["range"]["rigs"][rig][method]
            assert {"n", "max_pct", "nrmse", "mean_pct", "std_pct", "points"} <= set(r)
            assert len(r["points"]) == len(res["range"]["poses"])
    assert (out / "colour_grid.png").is_file()
    for stage in ("raw", "filtered", "in_view"):
        assert set(res["colour"][stage]) == set(atrv.SPACES)
        for space in atrv.SPACES:
            assert set(res["colour"][stage][space]) == set(atrv.COLOURS)
    for colour, by in res["colour"]["channels"].items():  # what the fixed bounds see, per light
        assert colour in atrv.COLOURS and set(by) == set(res["colour"]["lights"])
        for st in by.values():
            assert st["n"] > 0 and all(len(st[k]) == 3 and st[k][0] <= st[k][1] <= st[k][2]
                                       for k in ("Cr", "Cb", "H_deg", "S", "C", "M", "Y"))
    nav = res["nav"]["atrv_two_obstacles"]
    assert (out / "nav" / "atrv_two_obstacles" / "vision_sonar" / "trajectory.png").is_file()
    assert set(nav) == {"vision+sonar", "sonar"}


@pytest.mark.slow
def test_sanity(quick):
    _, res = quick
    # stereo rigs, integer-pixel regions: every quick pose measured, errors small
    for rig in ("rotated", "parallel"):
        r = res["range"]["rigs"][rig]["integer"]
        assert r["n"] == r["n_total"]
        assert r["mean_pct"] < 5.0
        assert r["strict"]["n"] == r["n"] and r["strict"]["mean_pct"] < 5.0
        for p in r["points"]:
            assert math.isfinite(p["true_m"]) and p["true_m"] > 0.5
            assert math.isfinite(p["true_strict_m"]) and p["true_strict_m"] > 0.5
    # two boxes side by side: one value per box, each near its front face, from each box's own corners
    for rig in ("rotated", "parallel"):
        r = res["two"]["rigs"][rig]["split"]
        assert r["n_two"] == r["n_total"] and r["max_pct"] < 10.0, r
    # YCbCr finds the yellow face where it is in view, with little background
    y = res["colour"]["in_view"]["ycbcr"]["yellow"]
    assert y["detected"] > 0.9 and y["fp"] < 0.005
    # vision + sonar reaches the goal without collision; sonar alone runs into the low Type II box
    nav = res["nav"]["atrv_two_obstacles"]
    assert nav["vision+sonar"]["goal_reached"] and nav["vision+sonar"]["collisions"] == 0
    assert nav["sonar"]["collisions"] >= 1 and any("type_ii" in c for c in nav["sonar"]["collided_with"])


def test_channel_stats_of_known_colours():
    """Closed-form values: BT.601 full range (Cb = 128 + 0.564 (B - Y), Cr = 128 + 0.713 (R - Y)),
    Gonzalez & Woods HSI, CMY = 255 - RGB; a red spread across 0 deg reads -2.5..2.5, not 2.5..357.5."""
    def bgr(*px):
        return np.array(px, np.uint8)

    y = atrv.channel_stats(bgr((0, 255, 255)))  # pure yellow: Y = 225.9
    assert y["n"] == 1 and y["H_deg"] == pytest.approx([60.0] * 3) and y["S"] == pytest.approx([1.0] * 3)
    assert y["Cb"][1] == pytest.approx(128 + 0.564 * (0 - 225.9), abs=1) and y["Cr"][1] == pytest.approx(
        128 + 0.713 * (255 - 225.9), abs=1)
    assert (y["C"][1], y["M"][1], y["Y"][1]) == (0.0, 0.0, 255.0)
    grey = atrv.channel_stats(bgr((90, 90, 90)))
    assert grey["S"] == [0.0] * 3 and grey["Cb"] == [128.0] * 3 and grey["Cr"] == [128.0] * 3
    # red with a little blue and a little green: hue acos(0.99902) = 2.543 deg either side of 0
    red = atrv.channel_stats(bgr(*([(10, 0, 200)] * 10 + [(0, 10, 200)] * 10)))
    assert red["H_deg"][0] == pytest.approx(-2.543, abs=1e-3) and red["H_deg"][2] == pytest.approx(2.543, abs=1e-3)
    assert atrv.channel_stats(np.zeros((0, 3), np.uint8))["S"] == []


def test_bad_only_is_a_usage_error(tmp_path, capsys):
    assert atrv.main(["--only", "range,foo", "--out", str(tmp_path)]) == 2
    assert "foo" in capsys.readouterr().err


@pytest.mark.parametrize("only", ["", ",", " , "])
def test_an_empty_only_is_a_usage_error(tmp_path, capsys, only):
    """An audit: `--only ''` (or `--only ,`) ran nothing, exit 0, and wrote `"experiments": [],
    "complete": true`; it is a usage error, as `--only bogus` is, and nothing is written."""
    assert atrv.main(["--only", only, "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "argument --only: no experiment named" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_poses_are_seeded_and_visible():
    robot = atrv.load_graph(atrv.STUDIES / "atrv_range_rotated.yaml").robot
    a, b = atrv.range_poses(robot, 32, 3), atrv.range_poses(robot, 32, 3)
    assert a == b and a != atrv.range_poses(robot, 32, 4)
    near, far = atrv.visible_span(robot)
    assert len(a) >= 30 and a[0][0] == pytest.approx(near) and a[-1][0] == pytest.approx(far)
    assert all(abs(y) <= 0.6 * d for d, y, _ in a)


def test_two_box_placements_are_seeded_and_wholly_in_view():
    robot = atrv.load_graph(atrv.STUDIES / "atrv_range_rotated.yaml").robot
    a = atrv.two_poses(robot, 6, 2)
    assert a == atrv.two_poses(robot, 6, 2) and a != atrv.two_poses(robot, 6, 3) and len(a) == 6
    lo, hi = atrv.TWO_DEPTH_M
    ylo, yhi = atrv.TWO_LATERAL_M
    assert all(lo <= d1 <= hi and lo <= d2 <= hi and ylo <= y1 <= yhi and ylo <= -y2 <= yhi for d1, y1, d2, y2 in a)
    assert "two" in atrv.EXPERIMENTS


def test_combine_single_is_the_paper_rule():
    assert atrv.combine_single([1.0, 2.0, 2.2, 9.0]) == pytest.approx(2.1)
    assert atrv.combine_single([1.0, 3.0]) == pytest.approx(2.0)


def test_mono_baseline_grows_with_distance_and_fits_the_arena():
    assert atrv.mono_baseline(0.78) == pytest.approx(atrv.MONO_MIN_B_M)
    assert atrv.mono_baseline(8.0) == pytest.approx(4.0)
    # first capture at d + B from the rig centre, box 0.4 m deep: inside the 14 m arena (x <= 12 m)
    first_x = atrv.MONO_START_X_M + 0.42 + 0.2
    assert first_x + 8.0 + atrv.mono_baseline(8.0) + atrv.TARGET_SIZE[0] < 12.0


def test_drive_lands_on_the_distance():
    """Regression: braking only once there overshot by v^2 / 2a (~8 cm at 0.4 m/s), so the second
    capture was not at the planned distance."""
    from drivers.sim.core import Simulator

    root = atrv.STUDIES.parent
    sim = Simulator(root / "robots" / "atrv_mini.yaml", root / "worlds" / "atrv_range.yaml", seed=0)
    try:
        sim.set_object_pose("target", -1.5, 3.0, 0.0)
        for dist in (0.42, 1.5, 4.0):
            travel = atrv._drive(sim, dist)
            assert travel == pytest.approx(dist, abs=0.015)
            sim.set_robot_pose(-1.3, 0.0, 0.0)
    finally:
        sim.close()


def test_strict_truth_is_the_truth_of_the_pairs_the_rule_kept():
    import numpy as np

    from schemas.messages import RangeEstimate

    depths = np.array([5.0, 4.0, np.nan, 6.0, 4.5])  # kept: 4.5 and 5.0 (4.0 and 6.0 dropped)
    truths = np.array([1.0, 100.0, 7.0, 200.0, 3.0])
    rng = RangeEstimate(ranges=np.array([4.75]), depths=depths)
    assert atrv.strict_truth(rng, truths) == 2.0  # the truths' own middle would be (3 + 7 + 100) / 3
    assert math.isnan(atrv.strict_truth(RangeEstimate(ranges=np.array([4.9]), depths=depths), truths))  # other rule
    assert math.isnan(atrv.strict_truth(rng, truths[:4]))  # a point count that does not match
    assert math.isnan(atrv.strict_truth(RangeEstimate(valid=False, reason="x"), truths))
    truths[0] = np.nan
    assert math.isnan(atrv.strict_truth(rng, truths))  # a kept point without truth


def test_colour_runs_with_a_relative_out_dir(tmp_path, monkeypatch):
    # `navflow reproduce atrv --out runs/repro` (and the default --out) failed after the range table: the lit
    # world went to runs/repro/worlds/ but `sim.params.world` resolved it against pipelines/studies/
    monkeypatch.chdir(tmp_path)
    res = atrv.run_colour(Path("runs/repro"), [2.0], ("lab",), 0)
    assert set(res["raw"]) == set(atrv.SPACES)
    assert (tmp_path / "runs/repro/worlds/atrv_colours_lab.yaml").is_file()


EPIPOLAR_REFINE = ["correspond.params.refine=epipolar", "correspond.params.image=grey",
                   "correspond.params.subpixel=true", "correspond.params.zero_mean=true",
                   "correspond.params.refine_radius=2", "correspond.params.refine_max_shift_px=1.0"]


@pytest.mark.parametrize("rig,poses", [
    # rotated: seed 3's 3.34 m pose (the top corners' windows span the top face), seed 0's 5.90 m pose
    # (a side face seen by both cameras, the mask holding the front face only)
    ("rotated", [(3.3419354838709676, -0.17170704173245105, -0.05194490750878171),
                 (5.903870967741935, -0.16556934600614692, 0.10898515885713533)]),
    # parallel: seed 2's 6.60 m pose (the right edge between the cameras: one camera sees the side face)
    ("parallel", [(6.60258064516129, 0.3457386757948344, -0.01216686589866418)]),
])
def test_subpixel_face_edge_on_the_poses_the_epipolar_refine_missed(rig, poses):
    """Simulator frames: the study's sub-pixel method (refine: face_edge) measures these poses to
    < 1 %, where the epipolar Eq. 6 refinement it replaced was off by 1.9-2.6 %."""
    def errors(overrides):
        res = atrv._range_stereo(rig, overrides, poses, 0, lambda: None)
        return [100 * abs(p["measured_m"] - p["true_m"]) / p["true_m"] for p in res["points"]]

    assert max(errors(atrv.RANGE_METHODS["stereo"]["subpixel"])) < 1.0
    assert min(errors(EPIPOLAR_REFINE)) > 1.8


@pytest.mark.slow
def test_vision_and_sonar_reach_the_goal_in_every_world_and_sonar_alone_misses_the_low_boxes(tmp_path):
    """The paper's finding (Figs. 13-22) in the worlds the quick run leaves out (it has
    atrv_two_obstacles only): vision + sonar reaches the goal without collision in each, and sonar
    alone drives into the low Type II boxes that only the camera sees."""
    worlds = tuple(w for w in atrv.NAV_WORLDS if w != "atrv_two_obstacles")
    both = atrv.run_nav(tmp_path, worlds, {"vision+sonar": atrv.NAV_MODES["vision+sonar"]}, 0)
    for world in worlds:
        r = both[world]["vision+sonar"]
        assert r["goal_reached"] and r["collisions"] == 0 and r["min_clearance_m"] > 0.2, (world, r)
        assert (tmp_path / "nav" / world / "vision_sonar" / "trajectory.png").stat().st_size > 10_000
    sonar = atrv.run_nav(tmp_path, ("atrv_vision_only",), {"sonar": atrv.NAV_MODES["sonar"]}, 0)
    r = sonar["atrv_vision_only"]["sonar"]
    assert r["collisions"] >= 1 and all(c.startswith("type_ii") for c in r["collided_with"]), r


def test_only_keeps_what_matches_and_an_interrupt_keeps_what_finished(tmp_path, monkeypatch, capsys):
    """An audit: `--only two` over an earlier `--quick` run rewrote results.json (only `two`, quick:
    false) beside the quick run's PNGs, and Ctrl-C 4 s in left a range PNG and no results.json. A
    review: a first fix dropped every experiment when only range's --range-points differed, dropped
    everything an older results.json held, and rmtree'd nav/ and worlds/ with files navflow never wrote."""
    out = tmp_path / "out"
    out.mkdir()

    def fake_range(o, n, seed, bar=None):
        (o / "range_rotated.png").write_bytes(b"png")
        return {"n": n}

    monkeypatch.setattr(atrv, "run_range", fake_range)
    monkeypatch.setattr(atrv, "run_colour", lambda *a, **k: {"fake": "colour"})
    monkeypatch.setattr(atrv, "run_nav", lambda *a, **k: {})
    monkeypatch.setattr(atrv, "run_two", lambda *a, **k: {"fake": "two"})
    for name in ("range_table", "colour_table", "colour_light_table", "colour_channel_table", "nav_table", "two_table"):
        monkeypatch.setattr(atrv, name, lambda *a: "")

    def results():
        return json.loads((out / "results.json").read_text())

    assert atrv.main(["--quick", "--out", str(out), "--only", "range,two"]) == 0
    r = results()
    assert r["experiments"] == ["range", "two"] and r["complete"] is True and r["files"]["range"] == ["range_rotated.png"]
    # the same settings: --only two keeps range and its PNG
    assert atrv.main(["--quick", "--out", str(out), "--only", "two"]) == 0
    r = results()
    assert r["experiments"] == ["range", "two"] and r["ran"] == ["two"] and (out / "range_rotated.png").exists()
    # another --range-points concerns range only: two is kept when range runs again
    assert atrv.main(["--quick", "--out", str(out), "--only", "range", "--range-points", "8"]) == 0
    assert results()["experiments"] == ["range", "two"] and results()["range"] == {"n": 8}
    # other settings (not quick): the quick results and the files they listed go, a user's file stays
    (out / "worlds").mkdir()
    (out / "worlds" / "my_world.yaml").write_text("mine")
    assert atrv.main(["--out", str(out), "--only", "two"]) == 0
    r = results()
    assert r["experiments"] == ["two"] and r["quick"] is False and not (out / "range_rotated.png").exists()
    assert (out / "worlds" / "my_world.yaml").read_text() == "mine"
    # an older results.json (no settings, no files): its experiments are kept, nothing is deleted
    (out / "results.json").write_text(json.dumps({"study": "atrv", "seed": 0, "quick": False, "colour": {"x": 1}}))
    (out / "colour_grid.png").write_bytes(b"png")
    assert atrv.main(["--out", str(out), "--only", "two"]) == 0
    assert results()["experiments"] == ["two", "colour"] and (out / "colour_grid.png").exists()

    # Ctrl-C during the colour experiment: range and two are saved, exit 130
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(atrv, "run_colour", interrupted)
    assert atrv.main(["--out", str(out), "--seed", "5"]) == 130
    r = results()
    assert r["ran"] == ["range", "two"] and r["interrupted"] is True and r["complete"] is False
    assert r["seed"] == 5 and "colour" not in r
    assert "interrupted: finished experiments (range, two)" in capsys.readouterr().err


def test_an_interrupted_navigation_run_stops_the_study(tmp_path, monkeypatch):
    """A review: the lockstep executor returns Ctrl-C as a result (exit 130), so run_nav went on with
    the next world and saved the cut-short run as a result (goal not reached, 3.5 s): the study now
    stops there, exit 130, without a nav result."""
    from nav_core.executors.base import RunResult

    calls = []

    def fake_run_graph(graph, **kw):
        calls.append(graph.name)
        return RunResult("interrupted (SIGINT)", 130, 10, 0.1, {})

    monkeypatch.setattr(atrv, "run_graph", fake_run_graph)
    out = tmp_path / "o"
    assert atrv.main(["--quick", "--out", str(out), "--only", "nav"]) == 130
    r = json.loads((out / "results.json").read_text())
    assert "nav" not in r and r["interrupted"] is True and len(calls) == 1


def test_files_a_run_removes_are_only_its_own_and_unchanged(tmp_path, monkeypatch):
    """A second review: every worlds/atrv_colours_*.yaml was listed as the colour experiment's (a
    user's atrv_colours_mine.yaml was then deleted), an interrupted navigation's report folders were
    never listed (so never removed), and a listed file the user had edited since was deleted."""
    import os

    from nav_core.executors.base import RunResult

    out = tmp_path / "o"
    (out / "worlds").mkdir(parents=True)
    (out / "worlds" / "atrv_colours_mine.yaml").write_text("mine")

    def fake_colour(o, dists, lights, seed, bar=None):
        for light in lights:
            (o / "worlds" / f"atrv_colours_{light}.yaml").write_text(light)
        (o / "colour_grid.png").write_bytes(b"png")
        return {"lights": list(lights)}

    n = [0]

    def fake_run_graph(graph, report_dir=None, **kw):  # the second navigation run is interrupted
        n[0] += 1
        report_dir.mkdir(parents=True, exist_ok=True)
        (report_dir / "trajectory.png").write_bytes(b"png")
        (report_dir / "summary.json").write_text(json.dumps({"files": ["summary.json", "trajectory.png"]}))
        if n[0] == 2:
            return RunResult("interrupted (SIGINT)", 130, 1, 0.1, {})
        return RunResult("stopped: goal reached", 0, 1, 0.1, {}, summary={"goal_reached": True})

    monkeypatch.setattr(atrv, "run_colour", fake_colour)
    monkeypatch.setattr(atrv, "run_graph", fake_run_graph)
    for name in ("colour_table", "colour_light_table", "colour_channel_table", "nav_table"):
        monkeypatch.setattr(atrv, name, lambda *a: "")
    assert atrv.main(["--quick", "--out", str(out), "--only", "colour,nav"]) == 130
    r = json.loads((out / "results.json").read_text())
    assert "worlds/atrv_colours_mine.yaml" not in r["files"]["colour"] and "worlds/atrv_colours_lab.yaml" in r["files"]["colour"]
    assert "nav" not in r and len(r["files"]["nav"]) == 4  # two report folders, two files each
    (out / "worlds" / "atrv_colours_lab.yaml").write_text("edited")  # changed since: kept
    later = (out / "results.json").stat().st_mtime_ns + 10**9
    os.utime(out / "worlds" / "atrv_colours_lab.yaml", ns=(later, later))
    monkeypatch.setattr(atrv, "run_two", lambda *a, **k: {})
    monkeypatch.setattr(atrv, "two_table", lambda *a: "")
    assert atrv.main(["--out", str(out), "--only", "two"]) == 0  # other settings: the quick files go
    assert not (out / "nav").exists() and not (out / "colour_grid.png").exists()
    assert (out / "worlds" / "atrv_colours_mine.yaml").read_text() == "mine"
    assert (out / "worlds" / "atrv_colours_lab.yaml").read_text() == "edited"


def test_sigterm_stops_the_study_like_ctrl_c_with_exit_143(tmp_path):
    """User audit: SIGTERM (kill, systemd, docker stop) ended `navflow reproduce atrv` at once (-15,
    no message): results.json had no "interrupted" and listed none of the files written, and the
    navigation run's .navflow-run.lock stayed in its half-done folder. Now it stops as Ctrl-C does,
    with exit 143."""
    import signal
    import subprocess
    import sys
    import time

    out = tmp_path / "o"
    lock = out / "nav" / "atrv_two_obstacles" / "sonar" / ".navflow-run.lock"
    p = subprocess.Popen([sys.executable, "-m", "nav_core.cli", "reproduce", "atrv", "--quick", "--only", "nav",
                          "--out", str(out)], cwd=Path(__file__).resolve().parents[2],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # the second navigation run holds its report folder (its pid in the lock): the signal comes
        # while it runs, after the first one's files were written
        deadline = time.monotonic() + 300  # a hang guard, not a timing assertion
        while not (lock.is_file() and lock.read_text().strip()):
            assert p.poll() is None and time.monotonic() < deadline, p.communicate(timeout=60)
            time.sleep(0.02)
        p.send_signal(signal.SIGTERM)
        _, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 143, (p.returncode, err)
    assert "interrupted (SIGTERM): finished experiments (none)" in err, err
    r = json.loads((out / "results.json").read_text())
    assert r["interrupted"] is True and r["complete"] is False and "nav" not in r
    on_disk = sorted(f.relative_to(out).as_posix() for f in out.rglob("*") if f.is_file())
    assert sorted(r["files"]["nav"]) == [f for f in on_disk if f != "results.json"]
    assert "nav/atrv_two_obstacles/vision_sonar/trajectory.png" in r["files"]["nav"]
    assert not list(out.rglob(".navflow-run.lock"))
