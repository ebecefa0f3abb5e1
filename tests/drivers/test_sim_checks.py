"""`navflow check` finds what would make a simulated run blind, stuck or fail in MuJoCo: impossible
robot-profile values, world geometry, a robot that starts in a box or a wall, sensor rates the
lockstep clock cannot tick. Each is one line at its file:line:col (the profile, the world file or
the --set), exit 2 from `check` and from `run`; before, `check` said ok and the run went to its time
limit blind (exit 0) or failed in MuJoCo naming the generated model (exit 1)."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from nav_core.errors import PipelineError
from nav_core.graph import load_graph

REPO = Path(__file__).resolve().parents[2]
ROTATED = REPO / "pipelines" / "atrv_rotated.yaml"
SHIPPED = sorted([*(REPO / "pipelines").glob("*.yaml"), *(REPO / "pipelines" / "studies").glob("*.yaml"),
                  *(REPO / "pipelines" / "examples").glob("*.yaml")])


def problems(path: Path, overrides: list[str] | None = None) -> list[str]:
    with pytest.raises(PipelineError) as ei:
        load_graph(path, overrides)
    return [str(p) for p in ei.value.problems]


def at(path: Path, needle: str, nth: int = 0, shift: int = 0) -> str:
    """``path:line:col`` of the ``nth`` line holding ``needle``, at its start plus ``shift`` (1-based, as marks)."""
    hits = [(i, line.index(needle) + 1) for i, line in enumerate(path.read_text().splitlines(), 1) if needle in line]
    line, col = hits[nth]
    return f"{path}:{line}:{col + shift}"


def write(path: Path, text: str) -> Path:
    path.write_text(textwrap.dedent(text).lstrip("\n"))
    return path


def navflow(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "nav_core.cli", *args], cwd=REPO, capture_output=True, text=True)


def sim_pipeline(tmp_path: Path, world: str = "w.yaml", robot: str | None = None) -> Path:
    """The shipped rotated-rig pipeline with the world (and optionally the profile) replaced."""
    return write(tmp_path / "p.yaml", f"""
        include: [{ROTATED}]
        {f'robot: {robot}' if robot else ''}
        nodes:
          sim:
            params: {{world: {world}}}
        """)


# --- 1. robot profile ---------------------------------------------------------------------------------------
STEREO = ("the distance between its two optical centres (the ATRV-mini's is '45 cm'): at 0 both cameras see the "
          "same image and no range can be measured; for one camera use rig: mono")
TOO_BIG = ("px: the simulator renders each camera into a GL framebuffer of the image's size, which GL drivers cap, "
           "and the vision stages process every pixel of every frame")


@pytest.mark.parametrize("item, line", [
    ("robot.camera.baseline_m=0",
     f"--set:1:25: robot.camera.baseline_m: a toed_in stereo rig needs baseline_m > 0, {STEREO} (got 0)"),
    ("robot.camera.toe_in_rad=2",
     "--set:1:25: robot.camera.toe_in_rad: toe_in_rad must be in [0, 90) deg, i.e. [0, pi/2) rad: each camera turns "
     "inward by it (the ATRV-mini's '12 deg'), and at 90 deg it looks along the baseline; this is 114.6 deg (got 2)"),
    ("robot.camera.tilt_rad=-3",
     "--set:1:23: robot.camera.tilt_rad: tilt_rad must be in (-90, 90) deg, i.e. (-pi/2, pi/2) rad, positive "
     "looking down: at +-90 deg the optical axes are vertical and beyond they look backwards; this is -171.9 deg "
     "(got -3)"),
    ("robot.camera.z_m=-1",
     "--set:1:18: robot.camera.z_m: the rig must be above the floor: z_m > 0 (m, e.g. '60 cm') (got -1)"),
    ("robot.sonar.min_range_m=3",
     "--set:1:25: robot.sonar.min_range_m: min_range_m must be less than max_range_m = 2 m: every echo would be "
     "invalid (below the minimum or beyond the maximum) (got 3)"),
    ("robot.camera.width=20000", f"--set:1:20: robot.camera.width: width may be at most 4096 {TOO_BIG} (got 20000)"),
    ("robot.camera.height=100000",
     f"--set:1:21: robot.camera.height: height may be at most 4096 {TOO_BIG} (got 100000)"),
    # an infinite speed limit passed (every bound > 0 holds for inf); a NaN failed as "greater than 0"
    ("robot.drive.max_v=inf",
     "--set:1:19: robot.drive.max_v: inf is not a number a robot profile can take (got 'inf' = inf)"),
    ("robot.drive.max_omega=.nan",
     "--set:1:23: robot.drive.max_omega: NaN is not a number a robot profile can take (got nan)"),
    ("robot.camera.baseline_m=nan",
     "--set:1:25: robot.camera.baseline_m: NaN is not a number a robot profile can take (got 'nan' = nan)"),
])
def test_an_impossible_profile_value_is_one_line_at_its_set(item, line):
    assert problems(ROTATED, [item]) == [line]


def test_a_parallel_rig_needs_a_baseline_too_and_a_mono_one_does_not():
    assert problems(REPO / "pipelines" / "atrv_parallel.yaml", ["robot.camera.baseline_m=0"]) == [
        f"--set:1:25: robot.camera.baseline_m: a parallel stereo rig needs baseline_m > 0, {STEREO} (got 0)"]
    load_graph(REPO / "pipelines" / "atrv_monocular.yaml", ["robot.camera.baseline_m=0"])


def test_impossible_values_in_a_profile_file_are_reported_at_their_lines(tmp_path):
    good = (REPO / "pipelines" / "robots" / "atrv_mini.yaml").read_text()
    bad = good
    for old, new in (('baseline_m: "45 cm"', 'baseline_m: "0 cm"'), ('toe_in_rad: "12 deg"', 'toe_in_rad: "95 deg"'),
                     ('z_m: "60 cm"', 'z_m: "-5 cm"'), ('min_range_m: "10 cm"', 'min_range_m: "2.5 m"'),
                     ("width: 320", "width: 5000")):
        assert old in bad
        bad = bad.replace(old, new)
    prof = tmp_path / "r.yaml"
    prof.write_text(bad)
    p = sim_pipeline(tmp_path, world=str(REPO / "pipelines" / "worlds" / "atrv_two_obstacles.yaml"), robot=str(prof))
    q = {v: at(prof, f'"{v}"') for v in ("0 cm", "95 deg", "-5 cm", "2.5 m")}  # a quoted value's mark: its quote
    assert problems(p) == [
        f"{q['0 cm']}: robot.camera.baseline_m: a toed_in stereo rig needs baseline_m > 0, {STEREO} (got '0 cm')",
        f"{q['95 deg']}: robot.camera.toe_in_rad: toe_in_rad must be in [0, 90) deg, i.e. [0, pi/2) rad: each "
        "camera turns inward by it (the ATRV-mini's '12 deg'), and at 90 deg it looks along the baseline; this is "
        "95.0 deg (got '95 deg')",
        f"{at(prof, '5000')}: robot.camera.width: width may be at most 4096 {TOO_BIG} (got 5000)",
        f"{q['-5 cm']}: robot.camera.z_m: the rig must be above the floor: z_m > 0 (m, e.g. '60 cm') "
        "(got '-5 cm')",
        f"{q['2.5 m']}: robot.sonar.min_range_m: min_range_m must be less than max_range_m = 2 m: every echo "
        "would be invalid (below the minimum or beyond the maximum) (got '2.5 m')"]


def test_a_track_saturation_below_its_deadband_is_an_error_at_its_line(tmp_path):
    from schemas.robot import ModelFileError, load_robot_profile

    prof = tmp_path / "tank.yaml"
    prof.write_text((REPO / "pipelines" / "robots" / "robotank.yaml").read_text().replace(
        "volt_saturation: 9.0", "volt_saturation: 0.5"))
    with pytest.raises(ModelFileError) as ei:
        load_robot_profile(prof)
    assert ei.value.lines() == [
        f"robot profile {at(prof, 'volt_saturation: 0.5', shift=17)}: drive.volt_saturation: volt_saturation must be above volt_deadband = 1 V: "
        "a track's speed grows from the deadband to the saturation (robotank.md 'Kinematics'), so below it the "
        "track would run backwards (got 0.5)"]


def test_check_and_run_exit_2_on_an_impossible_profile_value():
    # the toed-in rig with baseline 0 ran to its time limit with 3 collisions, every range invalid, exit 0
    want = f"--set:1:25: robot.camera.baseline_m: a toed_in stereo rig needs baseline_m > 0, {STEREO} (got 0)\n"
    for cmd in (["check"], ["run", "--frames", "1"]):
        r = navflow(*cmd, str(ROTATED), "--set", "robot.camera.baseline_m=0")
        assert (r.returncode, r.stderr) == (2, want), (cmd, r.stderr)


# --- 2, 3. world geometry, one line per problem ---------------------------------------------------------------
def test_world_sizes_must_be_positive_each_at_its_line_in_line_order(tmp_path):
    # `check` said ok; `run` failed in MuJoCo: "size 0 must be positive in geom / Element name 'wall_py', id 3,
    # line 26" (the generated model's line), exit 1
    w = write(tmp_path / "w.yaml", """
        name: bad_sizes
        arena: {length_m: -10.0, width_m: 0, wall_thickness_m: 0}
        balls:
          - {name: ball, radius_m: 0}
        boxes:
          - {name: a, size: [0, -1, 0.2], pose: [1, 0, 0]}
        chessboards:
          - {name: board, squares: [0, 7], square_m: "0 cm"}
        """)
    p = sim_pipeline(tmp_path)
    gt0 = "Input should be greater than 0"
    want = [f"{at(w, '-10.0')}: node \'sim\' params.world: arena.length_m: {gt0} (got -10.0)",
            f"{at(w, 'width_m: 0', shift=9)}: node \'sim\' params.world: arena.width_m: {gt0} (got 0)",
            f"{at(w, 'wall_thickness_m: 0', shift=18)}: node \'sim\' params.world: arena.wall_thickness_m: {gt0} (got 0)",
            f"{at(w, 'radius_m: 0', shift=10)}: node \'sim\' params.world: balls.0.radius_m: {gt0} (got 0)",
            f"{at(w, '[0, -1', shift=1)}: node \'sim\' params.world: boxes.0.size.0: {gt0} (got 0)",
            f"{at(w, '-1,')}: node \'sim\' params.world: boxes.0.size.1: {gt0} (got -1)",
            f"{at(w, '[0, 7', shift=1)}: node \'sim\' params.world: chessboards.0.squares.0: Input should be greater than or equal to 1 "
            "(got 0)",
            f"{at(w, 'square_m: ', shift=10)}: node \'sim\' params.world: chessboards.0.square_m: {gt0} (got '0 cm' = 0)"]
    assert problems(p) == want
    r = navflow("run", str(p), "--frames", "1")
    assert (r.returncode, r.stderr) == (2, "\n".join(want) + "\n"), r.stderr


def test_start_and_goal_outside_the_arena_and_duplicate_names_at_the_later_entry(tmp_path):
    # the start outside passed check and failed nothing; the goal outside ran to the time limit; a duplicate
    # name was reported at w.yaml:1:1, all problems joined on one line after the pipeline's position
    w = write(tmp_path / "w.yaml", """
        name: misplaced
        arena: {length_m: 10.0, width_m: 6.0, centre: [3.5, 0.0]}
        start: [-2.0, 0.0, 0.0]
        goal: {x: 7.0, y: 3.5}
        boxes:
          - {name: a, preset: type_i, pose: [2.5, 0.2, 0.0]}
          - {name: b, preset: type_ii, pose: [5.0, -0.3, 0.0]}
          - {name: a, preset: type_ii, pose: [4.0, 1.0, 0.0]}
        balls:
          - {name: b, position: [6.0, 0.0]}
        """)
    p = sim_pipeline(tmp_path)
    room = "x in (-1.5, 8.5) and y in (-3, 3) m (arena centre (3.5, 0), length_m 10, width_m 6)"
    unique = "a name labels its object in gt_mask and Simulator.set_object_pose, so each must be unique"
    want = [f"{at(w, 'start:')}: node \'sim\' params.world: start: the robot's start (-2, 0) is not inside the arena, {room}",
            f"{at(w, 'goal:')}: node \'sim\' params.world: goal: the goal (7, 3.5) is not inside the arena, {room}: it cannot be reached",
            f"{at(w, 'a,', 1)}: node \'sim\' params.world: boxes.2.name: boxes.0 has this name too: {unique} (got 'a')",
            f"{at(w, 'b,', 1)}: node \'sim\' params.world: balls.0.name: boxes.1 has this name too: {unique} (got 'b')"]
    assert problems(p) == want
    r = navflow("check", str(p))
    assert (r.returncode, r.stderr) == (2, "\n".join(want) + "\n"), r.stderr


def test_a_robot_that_starts_in_a_box_or_a_wall_is_found_where_the_footprint_is_known(tmp_path):
    # the footprint is in the robot profile, so the simulator's check_params (which has both) checks it; the
    # run went 90 s with path_length_m=0, collisions=1, exit 0. A box above the robot is no obstacle.
    w = write(tmp_path / "w.yaml", """
        name: stuck
        arena: {length_m: 10.0, width_m: 6.0, centre: [3.5, 0.0]}
        start: [0.0, 2.9, 0.0]
        goal: {x: 7.0, y: 0.0}
        boxes:
          - {name: on_start, preset: type_i, pose: [0.3, 2.5, 0.0]}
          - {name: clear, preset: type_i, pose: [3.0, 0.0, 0.0]}
          - {name: overhead, preset: type_i, pose: [0.0, 2.5, 0.0], z_m: 0.5}
        """)
    p = sim_pipeline(tmp_path)
    where = "the robot's footprint at the start (0.78 x 0.54 m centred on (0, 2.9), yaw 0 deg)"
    stuck = "the robot would touch it from the first tick and could not move"
    assert problems(p) == [
        f"{at(w, 'start:')}: node \'sim\' params.world: start: {where} reaches 0.17 m into the wall at y = 3: {stuck}; move the start "
        "inside the arena by at least that",
        f"{at(w, 'pose: [0.3')}: node \'sim\' params.world: boxes.0.pose: box 'on_start' overlaps {where}: {stuck}; move the box or "
        "the world's start"]
    # the same world with the robot clear of both: no problem
    w.write_text(w.read_text().replace("start: [0.0, 2.9, 0.0]", "start: [0.0, 0.0, 0.0]").replace("[0.3, 2.5", "[0.3, 1.5"))
    load_graph(p)


def test_a_world_file_that_does_not_parse_is_reported_in_the_world_file(tmp_path):
    write(tmp_path / "w.yaml", "name: x\nstart: [0, 0\n")
    (line,) = problems(sim_pipeline(tmp_path))
    assert line.startswith(f"{tmp_path / 'w.yaml'}:3:1: node 'sim' params.world: YAML syntax error"), line


def test_an_empty_world_file_or_one_without_an_arena_is_an_error_in_the_world_file(tmp_path):
    """An audit: an empty world file, or one with only name:, passed check and ran to exit 0 in a
    default 10 x 6 m room nobody chose, with no goal (the robot never moved)."""
    w = tmp_path / "w.yaml"
    p = sim_pipeline(tmp_path)
    for empty in ("", "# nothing yet\n"):
        w.write_text(empty)
        assert problems(p) == [f"{w}:1:1: node 'sim' params.world: the file is empty: a world needs at least arena:"]
    write(w, """
        # a world
        name: bare
        """)
    assert problems(p) == [f"{w}:2:1: node 'sim' params.world: arena: field required"]
    r = navflow("run", str(p), "--frames", "1")
    assert (r.returncode, r.stderr) == (2, f"{w}:2:1: node 'sim' params.world: arena: field required\n"), r.stderr


def test_a_world_without_a_goal_is_an_error_where_the_pipeline_reads_the_goal(tmp_path):
    """The ATRV pipelines' motion node waits for sim/goal: a world without one ran to its time limit
    standing still. A goal in the node's params does instead; a pipeline that reads no goal (the
    range studies' worlds have none) needs none."""
    w = write(tmp_path / "w.yaml", """
        name: nowhere
        arena: {length_m: 6.0, width_m: 4.0}
        """)
    p = sim_pipeline(tmp_path)
    (line,) = problems(p)
    assert line.startswith(f"{w}:1:1: node 'sim' params.world: goal: field required: this pipeline reads the "
                           "simulator's goal output (sim/goal), and with no goal in the world nor in the node's "
                           "params.goal the robot has nowhere to go and never moves"), line
    load_graph(p, ["sim.params.goal=[2, 0]"])
    load_graph(p, ["motion=null", "ranges=null", "sim.inputs.cmd_vel=null"])  # nothing reads sim/goal


def test_nan_or_inf_in_a_world_is_refused_at_the_number_before_any_geometry(tmp_path):
    """An audit: a NaN box pose was reported as overlapping the robot's footprint at the start, a NaN
    goal as not inside the arena (every comparison with NaN is false). Each non-finite number is
    refused at its own line:col, in the params check's words, and the geometric checks do not run."""
    w = write(tmp_path / "w.yaml", """
        name: nan
        arena: {length_m: .inf, width_m: 4.0}
        start: [0.0, -.inf, 0.0]
        goal: {x: .nan, y: 0.0}
        boxes:
          - {name: b, pose: [2.5, .nan, 0.0], faces: {+x: [1, 1, .NaN, 1]}}
        """)
    say = "is not a number a world can take"
    assert problems(sim_pipeline(tmp_path)) == [
        f"{at(w, '.inf,')}: node 'sim' params.world: arena.length_m: inf {say} (got inf)",
        f"{at(w, '-.inf')}: node 'sim' params.world: start.1: -inf {say} (got -inf)",
        f"{at(w, '.nan, y')}: node 'sim' params.world: goal.x: NaN {say} (got nan)",
        f"{at(w, '.nan, 0.0]')}: node 'sim' params.world: boxes.0.pose.1: NaN {say} (got nan)",
        f"{at(w, '.NaN')}: node 'sim' params.world: boxes.0.faces.+x.2: NaN {say} (got nan)"]
    # YAML 1.1 leaves nan / inf without a dot as text, which pydantic reads as the float: a check of
    # floats alone let them through (a review); a name that reads 'nan' is a name
    w2 = write(tmp_path / "w2.yaml", """
        name: nan
        arena: {length_m: 6.0, width_m: 4.0, floor_rgb: [nan, 0.5, 0.5]}
        goal: {x: 4.0, y: 0.0}
        boxes:
          - {name: nan, pose: [2.5, 1.0, 0.0]}
        balls:
          - {position: [1.0, 1.5], speed_mps: -Infinity}
        """)
    assert problems(sim_pipeline(tmp_path, "w2.yaml")) == [
        f"{at(w2, 'nan, 0.5')}: node 'sim' params.world: arena.floor_rgb.0: NaN {say} (got 'nan' = nan)",
        f"{at(w2, '-Infinity')}: node 'sim' params.world: balls.0.speed_mps: -inf {say} (got '-Infinity' = -inf)"]


# --- 5. sensor rates on the lockstep clock --------------------------------------------------------------------
TICKS = "20 Hz tick (1 / params.dt = clock.rate_hz)"
RATES = "use 20 Hz / n: 20, 10, 6.66667, 5, 4, ..."


@pytest.mark.parametrize("item, line", [
    ("sim.params.camera_rate_hz=7",
     f"--set:1:27: node 'sim' params.camera_rate_hz: params.camera_rate_hz = 7 Hz is not the simulator's {TICKS} "
     f"over a whole number: a frame every 2.857 ticks, which the run would round to 3 (6.66667 Hz); {RATES} "
     "(nearest: 6.66667 (n = 3) or 10 (n = 2))"),
    ("sim.params.camera_rate_hz=40",
     f"--set:1:27: node 'sim' params.camera_rate_hz: params.camera_rate_hz = 40 Hz is faster than the simulator's "
     f"{TICKS}, which gives at most one frame a tick; {RATES} (nearest: 20 (n = 1))"),
    ("sim.params.sonar_rate_hz=3",
     f"--set:1:26: node 'sim' params.sonar_rate_hz: params.sonar_rate_hz = 3 Hz is not the simulator's {TICKS} over "
     f"a whole number: a scan every 6.667 ticks, which the run would round to 7 (2.85714 Hz); {RATES} "
     "(nearest: 2.85714 (n = 7) or 3.33333 (n = 6))"),
    ("sim.params.camera_rate_hz=null",  # the profile's 14 fps: it ran at 20 Hz
     "--set:1:27: node 'sim' params.camera_rate_hz: the robot profile's camera.fps = 14 Hz (params.camera_rate_hz "
     f"is not set) is not the simulator's {TICKS} over a whole number: a frame every 1.429 ticks, which the run "
     f"would round to 1 (20 Hz); {RATES} (nearest: 10 (n = 2) or 20 (n = 1)); set params.camera_rate_hz"),
])
def test_a_sensor_rate_the_clock_cannot_tick_is_one_line_at_its_param(item, line):
    # camera_rate_hz=7 on the 20 Hz clock passed check and the camera ran at 6.67 Hz; 40 gave 20 Hz
    assert problems(ROTATED, [item]) == [line]


def test_rates_that_divide_the_tick_pass_and_the_check_follows_dt_and_the_clock():
    for item in ("sim.params.camera_rate_hz=20", "sim.params.camera_rate_hz=6.66667", "sim.params.sonar_rate_hz=2.5"):
        load_graph(ROTATED, [item])
    load_graph(ROTATED, ["clock.rate_hz=40", "sim.params.dt=0.025", "sim.params.camera_rate_hz=40"])
    # under the real-time executors there is no lockstep clock, but the sim still counts its own ticks
    (line,) = problems(ROTATED, ["executor=realtime", "sim.params.camera_rate_hz=7"])
    assert "is not the simulator's 20 Hz tick (1 / params.dt) over a whole number" in line, line


def test_every_shipped_pipeline_still_checks():
    assert len(SHIPPED) >= 10
    r = navflow("check", *map(str, SHIPPED))
    assert r.returncode == 0 and r.stderr == "", r.stderr


def test_a_sonar_schedule_param_with_an_index_outside_the_ring_is_found_by_check():
    # it failed in the first scan of the run (drivers.sim.sonar.slots_of), after every node had started
    assert problems(ROTATED, ["sim.params.sonar_schedule=[[0, 1], [30]]"]) == [
        "--set:1:27: node 'sim' params.sonar_schedule: slot 1 fires sensor 30, outside 0..23 (count = 24)"]


def test_a_profile_camera_rate_matters_only_when_a_camera_is_read(tmp_path):
    """A review: the PatrolBot profile's 25 fps on the default 20 Hz tick was an error in a pipeline
    that reads only the sonar (its camera never renders); it is one where a camera output is read."""
    def pipe(wire: str) -> Path:
        return write(tmp_path / "s.yaml", f"""
            name: s
            clock: {{rate_hz: 20}}
            robot: {REPO / "pipelines" / "robots" / "patrolbot.yaml"}
            nodes:
              sim: {{plugin: sim.mujoco, params: {{world: {REPO / "pipelines" / "worlds" / "patrolbot_clutter.yaml"}}}}}
              rec: {{plugin: core.recorder, inputs: {{msg: sim/{wire}}}}}
            """)

    load_graph(pipe("sonar"))
    (line,) = problems(pipe("image"))
    assert "node 'sim' params.camera_rate_hz: the robot profile's camera.fps = 25 Hz" in line, line


def test_a_deadband_alone_and_a_params_goal_outside_are_found():
    """A review: Drive's saturation check did not run with volt_saturation left at its default (a
    deadband of 12 V passed), and sim.params.goal (which replaces the world's) was not checked."""
    (line,) = problems(ROTATED, ["robot.drive.volt_deadband=12"])
    assert "robot.drive.volt_saturation: volt_saturation must be above volt_deadband = 12 V" in line, line
    (line,) = problems(ROTATED, ["sim.params.goal=[50, 0]"])
    assert line.startswith("--set:1:17: node 'sim' params.goal: the goal (50, 0) is not inside the arena"), line
    load_graph(ROTATED, ["sim.params.goal=[3, 0]"])


def test_a_box_the_world_variation_can_move_onto_the_start_is_found(tmp_path):
    """start_problems checked the nominal poses only: a box 5 cm clear of the footprint in a world
    with position_m: 0.1 passed check, and the seeds that moved it onto the robot ran to the time
    limit without moving. Checked now at the farthest the variation can move it; vary: false, or a
    box beyond that reach, passes."""
    w = write(tmp_path / "w.yaml", """
        name: near
        arena: {length_m: 10.0, width_m: 6.0, centre: [3.5, 0.0]}
        start: [0.0, 0.0, 0.0]
        goal: {x: 7.0, y: 0.0}
        variation: {position_m: 0.1, yaw_rad: "3 deg"}
        boxes:
          - {name: close, preset: type_i, pose: [0.0, 0.67, 0.0]}
          - {name: far, preset: type_i, pose: [3.0, 0.0, 0.0]}
        """)
    p = sim_pipeline(tmp_path)
    (line,) = problems(p)
    where = "the robot's footprint at the start (0.78 x 0.54 m centred on (0, 0), yaw 0 deg)"
    # clear by 0.67 - 0.27 - half the box's width; reach sqrt(2) * 0.1 + half-diagonal * 3 deg
    assert line.startswith(f"{at(w, 'pose: [0.0, 0.67')}: node 'sim' params.world: boxes.0.pose: box 'close' is "), line
    assert f"m from {where}, and the world's variation (position_m 0.1 m, yaw_rad 3 deg) can move it " in line, line
    assert line.endswith("some seeds would put it on the robot from the first tick; move the box or the world's "
                         "start, reduce the variation, or give the box vary: false"), line
    from drivers.sim.world import rect_corners, polygon_distance, vary_world
    from schemas.robot import World, load_model_file
    world = load_model_file(w, World, "world")
    foot = rect_corners(0.0, 0.0, 0.0, 0.78, 0.54)
    hits = []
    for seed in range(200):  # the check is not idle: some seeds do put the box on the robot
        b = vary_world(world, seed).boxes[0]
        hits.append(polygon_distance(foot, rect_corners(b.pose[0], b.pose[1], b.pose[2], b.size[0], b.size[1])) <= 0)
    assert any(hits)
    w.write_text(w.read_text().replace("pose: [0.0, 0.67, 0.0]}", "pose: [0.0, 0.67, 0.0], vary: false}"))
    load_graph(p)
    w.write_text(w.read_text().replace("pose: [0.0, 0.67, 0.0], vary: false}", "pose: [0.0, 0.9, 0.0]}"))
    load_graph(p)


# --- 4. sensor settings that would leave the robot blind, found at check ---------------------------------------------
BLIND = "an unfired sensor is invalid every scan, and the motion algorithm reads it as free space"


@pytest.mark.parametrize("override, where, says", [
    # a front sonar that never fires is invalid every scan, which sonar_side / sonar_sighting read as free
    ("sim.params.sonar_schedule=[[10]]", "--set:1:27: node 'sim' params.sonar_schedule",
     f"never fires front sonars [0, 1, 2, 3, 20, 21, 22, 23] (sonar.front_left/front_right): {BLIND}; put them in a slot"),
    ("sim.params.sonar_schedule=[[0, 1, 2, 3, 20, 21, 22], [4]]", "--set:1:27: node 'sim' params.sonar_schedule",
     f"never fires front sonar [23] (sonar.front_left/front_right): {BLIND}; put it in a slot"),
    ("robot.sonar.schedule=[[5]]", "--set:1:1: robot.sonar",
     f"sonar.schedule never fires front sonars [0, 1, 2, 3, 20, 21, 22, 23] (sonar.front_left/front_right): {BLIND}; "
     "put them in a slot"),
    # every echo nearer than min_range_m is invalid: with it above sonar_detect_m no obstacle is ever seen
    ("robot.sonar.min_range_m=1.5", "node 'motion' params.sonar_detect_m",
     "sonar_detect_m 1 m is not above the robot profile's sonar.min_range_m 1.5 m: an echo nearer than "
     "min_range_m is invalid, so the sonars could never see an obstacle"),
    # 99 failed at tick 1 (exit 1); -1..-4 read sensors 23..20, the front-RIGHT ones, as front-left (exit 0)
    ("motion.params.sonar_left=[0,1,99]", "--set:1:26: node 'motion' params.sonar_left",
     "sonar_left [0, 1, 99]: [99] is not a sonar index: the robot profile's ring has 24 sonars (0..23)"),
    ("motion.params.sonar_left=[-1,-2,-3,-4]", "--set:1:26: node 'motion' params.sonar_left",
     "sonar_left [-1, -2, -3, -4]: [-1, -2, -3, -4] are not sonar indices: the robot profile's ring has 24 sonars (0..23)"),
    # a timeout is a safety bound: 1e9 let a frozen vision host's last range drive the robot into a box
    ("motion.params.range_timeout_s=1e9", "--set:1:31: node 'motion' params.range_timeout_s",
     "Input should be less than or equal to 5 (got 1000000000.0)"),
    ("sim.params.command_timeout_s=100", "--set:1:30: node 'sim' params.command_timeout_s",
     "Input should be less than or equal to 5 (got 100)"),
    # sensors off the body: the simulator cast the sonar rays from 3 m out, rendered from 100 m ahead
    ("robot.sonar.ring_radius_m=3", "--set:1:1: robot.sonar: sonar 0 at (2.97, 0.392) m lies outside the robot's "
     "footprint (0.78 x 0.54 m, centred on the base frame) by more than 0.1 m",
     "a sensor sits on the body (check sonar.poses / sonar.ring_radius_m)"),
    ("robot.camera.x_m=100", "--set:1:1: robot.camera: the cameras at x = 100 m, y = +-0.225 m lie outside",
     "a sensor sits on the body (check camera.x_m / camera.y_m / camera.baseline_m)"),
    ("robot.camera.y_m=50", "--set:1:1: robot.camera: the cameras at x = 0.2 m, y = 50 +- 0.225 m lie outside",
     "a sensor sits on the body (check camera.x_m / camera.y_m / camera.baseline_m)"),
])
def test_sensor_settings_that_would_leave_the_robot_blind_are_refused_at_check(override, where, says):
    """An audit: each of these passed check, and a sonar-only run drove into boxes (collisions 2-4,
    exit 0), failed at its first tick, or read the wrong side's sensors."""
    r = navflow("check", str(ROTATED), "--set", override)
    assert r.returncode == 2, r.stderr
    (line,) = r.stderr.splitlines()
    assert where in line and line.endswith(says), line


@pytest.mark.parametrize("overrides, says", [
    (["correspond.params.min_disparity=400", "correspond.params.max_disparity=-400"],
     "--set:2:33: node 'correspond' params.max_disparity: max_disparity -400 is below min_disparity 400: no "
     "disparity would be searched (got -400)"),
    (["sim.params.seed=-5"], "--set:1:17: node 'sim' params.seed: Input should be greater than or equal to 0 (got -5)"),
])
def test_params_that_failed_at_the_first_tick_are_refused_at_check(overrides, says):
    """An audit: both passed check and then failed the run (exit 1) with a message naming no param:
    'ValueError: max_disparity -400 < min_disparity 400' from the first frame's match, and numpy's
    'expected non-negative integer' from the simulator's setup."""
    args = [a for o in overrides for a in ("--set", o)]
    r = navflow("check", str(ROTATED), *args)
    assert (r.returncode, r.stderr) == (2, says + "\n"), r.stderr
