"""CLI commands as a user runs them: plugins, describe, graph, run with a report, discovery errors."""

import json
import subprocess
import sys
from importlib.metadata import EntryPoint
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
from nav_core.cli import main, render_graph
from nav_core.graph import load_graph
from nav_core.registry import GROUP, Registry


def navflow(*args, cwd=REPO):
    return subprocess.run([sys.executable, "-m", "nav_core.cli", *args], capture_output=True, text=True, cwd=cwd)


def test_broken_plugin_becomes_an_error_record_not_a_crash():
    reg = Registry(use_entry_points=False, extra_entry_points=[
        EntryPoint("good.counter", "plugins.core.basic:Counter", GROUP),
        EntryPoint("bad.missing", "no_such_module_xyz:Thing", GROUP),
        EntryPoint("bad.notaplugin", "json:dumps", GROUP),
    ])
    assert reg.record("good.counter").ok
    errs = {r.name: r.error for r in reg.errors}
    assert set(errs) == {"bad.missing", "bad.notaplugin"}
    assert "ModuleNotFoundError" in errs["bad.missing"] and "not a navflow Plugin" in errs["bad.notaplugin"]


def test_disabled_plugin(monkeypatch):
    monkeypatch.setenv("NAVFLOW_DISABLE_PLUGINS", "good.counter")
    reg = Registry(use_entry_points=False, extra_entry_points=[
        EntryPoint("good.counter", "plugins.core.basic:Counter", GROUP)])
    rec = reg.record("good.counter")
    assert rec.blocked and not rec.ok


def test_plugins_and_describe(capsys):
    assert main(["plugins"]) == 0
    out = capsys.readouterr().out
    assert "core.counter" in out and "core.recorder" in out
    assert main(["describe", "core.relay"]) == 0
    out = capsys.readouterr().out
    assert "twist_in: Twist (fifo[16], oldest dropped, required)" in out and "gain: float = 1.0" in out
    assert main(["describe", "core.nope"]) == 2


def test_graph_has_port_types_on_edges():
    g = load_graph(REPO / "pipelines/examples/counter.yaml")
    mm = render_graph(g, "mermaid")
    assert mm.startswith("flowchart LR") and 'ticks -->|"twist→twist_in: Twist"| limit' in mm
    dot = render_graph(g, "dot")
    assert '"limit" -> "log" [label="twist_out→msg\\nTwist"]' in dot


def test_run_writes_a_report_and_help_lists_commands(tmp_path):
    r = navflow("run", "pipelines/examples/counter.yaml", "--report", str(tmp_path), "--set", "ticks.params.count=7")
    assert r.returncode == 0, r.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["ticks"] == 7 and s["exit_reason"] == "end of stream"
    h = navflow("--help")
    for cmd in ("run", "check", "plugins", "describe", "schema", "graph", "warmup", "reproduce"):
        assert cmd in h.stdout


def test_run_bad_override_and_unknown_host_exit_2(tmp_path):
    r = navflow("run", "pipelines/examples/counter.yaml", "--set", "ticks.params.count=-1")
    assert r.returncode == 2 and r.stderr.startswith("--set:1:") and "node 'ticks' params.count" in r.stderr
    r = navflow("run", "pipelines/examples/counter.yaml", "--host", "mars")
    assert r.returncode == 2 and "host 'mars' is not declared" in r.stderr


def test_a_split_pipeline_without_host_runs_whole_here_and_host_with_another_executor_is_refused(tmp_path):
    # it failed with "the zenoh executor needs --host NAME (one of the pipeline's hosts:)" (empty list)
    r = navflow("run", "pipelines/atrv_rotated_split.yaml", "--frames", "4", "--report", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert r.stderr.splitlines()[0] == ("navflow: note: no --host: every host's nodes (robot, laptop) run in this "
                                        "process, on the realtime executor"), r.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["executor"] == "realtime" and {"sim", "motion", "threshold", "range"} <= set(s["nodes"])
    # a pipeline made zenoh by --set but with no hosts said "every host's nodes () run in this process"
    r = navflow("run", "pipelines/examples/counter.yaml", "--set", "executor=zenoh", "--frames", "2")
    assert r.returncode == 0, r.stderr
    assert r.stderr.splitlines()[0] == ("navflow: note: no --host: the pipeline declares no hosts: every node runs "
                                        "in this process, on the realtime executor"), r.stderr
    # --host with lockstep ran every node here, silently
    r = navflow("run", "pipelines/atrv_rotated_split.yaml", "--host", "robot", "--executor", "lockstep")
    assert r.returncode == 2 and r.stderr.splitlines() == [
        "navflow: error: --host robot runs that host's share of the pipeline over zenoh; --executor lockstep "
        "would run every node here: drop one of the two"], r.stderr
    from nav_core.run import make_executor

    with pytest.raises(ValueError, match=r"needs --host NAME \(one of the pipeline's hosts: robot, laptop\)$"):
        make_executor(load_graph(REPO / "pipelines/atrv_rotated_split.yaml"), "zenoh")


def test_a_run_without_report_still_says_how_the_robot_did():
    # the last line had no outcome without --report ("stopped: time limit after 1799 ticks"): a
    # sonar-only run could not show that the robot hit the low box
    r = navflow("run", "pipelines/atrv_rotated.yaml", "--frames", "20")
    assert r.returncode == 0, r.stderr
    (line,) = r.stdout.splitlines()
    assert line.startswith("atrv_rotated: frames limit reached (20 ticks, ") and \
        "| goal_reached=False, collisions=0, path_length_m=" in line and "sim_time_s=1" in line, line


def test_describe_of_a_misspelt_plugin_names_the_one_meant():
    r = navflow("describe", "colour.treshold")
    assert r.returncode == 2 and r.stderr.strip() == "navflow: error: unknown plugin 'colour.treshold'; did you mean 'colour.threshold'?"
    r = navflow("describe", "zzzz")
    assert r.returncode == 2 and r.stderr.strip() == "navflow: error: unknown plugin 'zzzz'; see `navflow plugins`"


def test_every_registered_plugin_loads_and_describes(capsys):
    from nav_core.registry import default_registry

    reg = default_registry()
    recs = reg.all_records()
    assert len(recs) >= 18 and not [r.error for r in recs if not r.ok]
    for r in recs:
        assert main(["describe", r.name]) == 0
        out = capsys.readouterr().out
        assert out.startswith(r.name) and "inputs:" in out and "params:" in out


def test_warmup_byte_compiles_navflow_even_under_dontwritebytecode(monkeypatch):
    import importlib.util
    import sys as _sys

    from nav_core.cli import compile_bytecode

    monkeypatch.setattr(_sys, "dont_write_bytecode", True)
    src = Path(importlib.util.find_spec("schemas.robot").origin)
    pyc = Path(importlib.util.cache_from_source(str(src)))
    pyc.unlink(missing_ok=True)
    line = compile_bytecode(("schemas",))
    assert line.startswith("byte code of ") and str(src.parent) in line
    assert pyc.is_file() and pyc.stat().st_mtime >= src.stat().st_mtime


def test_byte_compiling_goes_on_after_a_package_that_fails(tmp_path, monkeypatch, capsys):
    # one package that cannot be compiled (here a syntax error; a read-only directory alike) must not
    # stop the packages after it from being compiled
    import importlib.util
    import sys as _sys

    from nav_core.cli import compile_bytecode

    monkeypatch.setattr(_sys, "dont_write_bytecode", True)
    monkeypatch.syspath_prepend(str(tmp_path))
    for pkg in ("aa_broken_pkg", "zz_fine_pkg"):
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "aa_broken_pkg" / "bad.py").write_text("def (:\n")
    good = tmp_path / "zz_fine_pkg" / "mod.py"
    good.write_text("X = 1\n")
    line = compile_bytecode(("aa_broken_pkg", "zz_fine_pkg"))
    assert "could not be written" in line
    assert capsys.readouterr() == ("", "")  # the one summary line says it: no compileall lines per file
    assert Path(importlib.util.cache_from_source(str(good))).is_file()


def test_run_rejects_a_non_positive_frame_count_or_duration():
    # `--frames -3` / `--duration -1` used to end the run at once with "frames limit reached (0 ticks)", exit 0
    # and `--peer-timeout -1` reported "remote producers not found within -1 s" (exit 1) without waiting
    for flag, value in (("--frames", "-3"), ("--frames", "0"), ("--duration", "-1"), ("--duration", "nan"),
                        ("--frames", "x"), ("--peer-timeout", "-1"), ("--peer-timeout", "nan"),
                        ("--stall-timeout", "0"),
                        # inf crashed the lockstep tick count (OverflowError, exit 1, no report)
                        ("--duration", "inf"), ("--duration", "1e300"), ("--seed", "-1")):
        r = navflow("run", "pipelines/examples/counter.yaml", flag, value)
        assert r.returncode == 2, (flag, value, r.stdout)
        assert f"argument {flag}:" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert "must be > 0 (got -3)" in navflow("run", "pipelines/examples/counter.yaml", "--frames", "-3").stderr


def test_command_line_mistakes_are_one_line_each():
    # argparse printed its usage block (5 lines for run) above the error; every other navflow error is one line
    cases = [
        (("run", "pipelines/examples/counter.yaml", "--frames", "-3"), "navflow run: error: argument --frames: must be > 0"),
        (("run",), "navflow run: error: the following arguments are required: pipeline"),
        (("nosuch",), "navflow: error: argument COMMAND: invalid choice: 'nosuch'"),
        (("reproduce",), "navflow: error: reproduce: name a study (known: atrv)"),
        # the study's own parser: a negative seed reached numpy ("ValueError: expected non-negative integer")
        # and --range-points 0 ran the default number of poses
        (("reproduce", "atrv", "--seed", "-1"), "navflow reproduce atrv: error: argument --seed: must be >= 0 (got -1)"),
        (("reproduce", "atrv", "--range-points", "0"), "navflow reproduce atrv: error: argument --range-points: must be > 0"),
        (("reproduce", "atrv", "--only", "foo"), "navflow reproduce atrv: error: argument --only: unknown experiment(s) foo"),
        # was "navflow: error: NotADirectoryError: [Errno 20] ..." with exit 1
        (("reproduce", "atrv", "--out", "README.md/x"), "navflow reproduce atrv: error: argument --out: README.md/x: Not a directory"),
        (("reproduce", "atrv", "--out", "README.md"), "navflow reproduce atrv: error: argument --out: README.md: is a file"),
        # was taken as the current directory: results.json and the PNGs written there
        (("reproduce", "atrv", "--out", ""), "navflow reproduce atrv: error: argument --out: an empty path"),
        # was "pipeline file 'nothere.yaml' not found"
        (("check", "pipelines/examples/counter.yaml", "--overlay", "nothere.yaml"), "overlay file 'nothere.yaml' not found"),
    ]
    for args, start in cases:
        r = navflow(*args)
        assert r.returncode == 2, (args, r.stderr)
        lines = r.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith(start), (args, r.stderr)
        assert r.stdout == "", (args, r.stdout)


def test_stall_timeout_is_refused_under_lockstep_and_taken_under_realtime(capsys):
    # under lockstep a node runs on the main thread: nothing could watch it, so the flag is an error
    assert main(["run", "pipelines/examples/counter.yaml", "--stall-timeout", "5", "--executor", "lockstep"]) == 2
    assert "--stall-timeout needs --executor realtime or zenoh" in capsys.readouterr().err
    assert main(["run", "pipelines/examples/counter.yaml", "--stall-timeout", "5", "--executor", "realtime",
                 "--frames", "3"]) == 0


def test_describe_shows_the_allowed_values_of_a_literal_param(capsys):
    # it printed `space: Literal = 'ycbcr'` and `rig: Optional = None`: the bare generic's name, not the choices
    assert main(["describe", "colour.threshold"]) == 0
    out = capsys.readouterr().out
    assert "space: Literal['ycbcr', 'hsi', 'cmyk'] = 'ycbcr'" in out
    assert "colours: tuple[Literal['red', 'green', 'blue', 'yellow'], ...] = ('yellow',)" in out
    assert "h: int = 50" in out and "neutral_band: int | None = 10" in out
    assert main(["describe", "stereo.correspond"]) == 0
    assert "rig: Optional[Literal['parallel', 'toed_in']] = None" in capsys.readouterr().out


def test_graph_stays_valid_for_node_ids_mermaid_or_dot_cannot_take_as_is(tmp_path):
    # node ids are free YAML keys: `end` (a Mermaid keyword) broke the whole Mermaid diagram, and `my node` /
    # `a"b` gave a Mermaid id with a space / quote and a DOT string with an unescaped quote
    p = tmp_path / "p.yaml"
    p.write_text('name: ids\nnodes:\n  "my node": {plugin: core.counter, params: {count: 3}}\n'
                 '  end: {plugin: core.relay, inputs: {twist_in: my node/twist}}\n'
                 '  \'a"b\': {plugin: core.recorder, inputs: {msg: end/twist_out}}\n'
                 '  n1: {plugin: core.recorder, inputs: {msg: end/twist_out}}\n')
    g = load_graph(p)
    mm = render_graph(g, "mermaid").splitlines()
    assert mm[1:5] == ['  n0[/"my node<br/><small>core.counter</small>"/]',
                       '  n1_["end<br/><small>core.relay</small>"]',      # n1 is a real node's id
                       '  n2["a#quot;b<br/><small>core.recorder</small>"]',
                       '  n1["n1<br/><small>core.recorder</small>"]']
    assert '  n0 -->|"twist→twist_in: Twist"| n1_' in mm and '  n1_ -->|"twist_out→msg: Twist"| n2' in mm
    dot = render_graph(g, "dot")
    assert '"a\\"b" [label="a\\"b\\ncore.recorder", shape=box];' in dot
    assert '"end" -> "a\\"b" [label="twist_out→msg\\nTwist"];' in dot


def test_run_with_a_report_path_that_is_a_file_says_so(tmp_path):
    # it printed "navflow: error: [Errno 17] File exists: '...'" (not saying it was the report directory)
    f = tmp_path / "afile"
    f.write_text("x")
    r = navflow("run", "pipelines/examples/counter.yaml", "--frames", "2", "--report", str(f))
    assert r.returncode == 2 and f.read_text() == "x", r.stderr
    assert r.stderr.strip().splitlines() == [f"navflow: error: report directory {f} is a file, not a directory"], r.stderr


def test_debug_shows_a_failing_nodes_traceback_and_the_report_keeps_it(tmp_path):
    # --debug only re-raised errors of the command itself: a node's failure was one line either way
    import cv2
    import numpy as np

    cv2.imwrite(str(tmp_path / "a0.png"), np.zeros((8, 8, 3), np.uint8))
    (tmp_path / "a1.png").write_bytes(b"not an image")
    (tmp_path / "p.yaml").write_text(
        "name: p\nnodes:\n  cam: {plugin: source.image_folder, params: {pattern: 'a*.png'}}\n"
        "  rec: {plugin: core.recorder, inputs: {msg: cam/image}}\n")
    for executor in ("lockstep", "realtime"):
        plain = navflow("run", str(tmp_path / "p.yaml"), "--executor", executor)
        assert plain.returncode == 1 and "Traceback" not in plain.stderr, plain.stderr
        assert "node 'cam' failed: ValueError: cannot decode image file" in plain.stderr
        for args in (("run", str(tmp_path / "p.yaml"), "--debug"), ("--debug", "run", str(tmp_path / "p.yaml"))):
            r = navflow(*args, "--executor", executor, "--report", str(tmp_path / executor))
            assert r.returncode == 1, r.stderr
            assert "Traceback (most recent call last)" in r.stderr and "in read_image" in r.stderr, r.stderr
        tb = json.loads((tmp_path / executor / "summary.json").read_text())["error_traceback"]
        assert tb.startswith("Traceback") and tb.endswith("a1.png (corrupt or not an image)"), tb


def _fake_dist(root, name, entry):
    info = root / f"{name}-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(f"[navflow.plugins]\n{entry}\n")


def test_a_plugin_name_two_distributions_register_is_an_error_naming_both(tmp_path):
    # the first on sys.path won silently: `navflow plugins` then blamed the built-in's name for the
    # other package's class ("not a navflow Plugin subclass"), and a pipeline got whichever loaded
    import os

    _fake_dist(tmp_path, "thirdparty", "core.counter = json:dumps")
    _fake_dist(tmp_path, "samecopy", "core.relay = plugins.core.basic:Relay")  # same target: no clash
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]))
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "plugins"], capture_output=True, text=True,
                       cwd=REPO, env=env)
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("core.counter") and "ERROR" in ln)
    assert "registered more than once, by" in line and "json:dumps (thirdparty 0.1)" in line, line
    assert "plugins.core.basic:Counter (navflow" in line, line
    assert not any(ln.startswith("core.relay") and "ERROR" in ln for ln in r.stdout.splitlines()), r.stdout
    c = subprocess.run([sys.executable, "-m", "nav_core.cli", "check", "pipelines/examples/counter.yaml"],
                       capture_output=True, text=True, cwd=REPO, env=env)
    assert c.returncode == 2 and "plugin 'core.counter' is unusable: registered more than once" in c.stderr, c.stderr


def test_an_explicit_entry_point_settles_a_clashing_name(tmp_path, monkeypatch):
    import sys as _sys

    _fake_dist(tmp_path, "thirdparty", "core.counter = json:dumps")
    monkeypatch.syspath_prepend(str(tmp_path))
    import importlib

    importlib.invalidate_caches()
    assert "registered more than once" in (Registry().record("core.counter").error or "")
    reg = Registry(extra_entry_points=[EntryPoint("core.counter", "plugins.core.basic:Counter", GROUP)])
    assert reg.record("core.counter").ok and _sys.path[0] == str(tmp_path)


def test_debug_after_reproduce_reaches_the_study():
    # `navflow reproduce atrv --debug` was "unrecognized arguments: --debug"
    r = navflow("reproduce", "atrv", "--only", "foo", "--debug")
    assert r.returncode == 2 and "unknown experiment(s) foo" in r.stderr and "unrecognized" not in r.stderr, r.stderr
    r = navflow("reproduce", "--debug", "atrv", "--only", "foo")
    assert r.returncode == 2 and "unknown experiment(s) foo" in r.stderr, r.stderr


def test_debug_shows_why_a_plugin_did_not_load(tmp_path, monkeypatch, capsys):
    """--debug used to show nothing more than 'failed to load ...: NameError: ...' (an audit's typo
    on line 3 of a plugin module): the import traceback, with file and line, is printed now."""
    import nav_core.registry as registry

    (tmp_path / "typo_plugin.py").write_text("from pydantic import Field\n\nY = Feild(0.5)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    reg = Registry(use_entry_points=False, extra_entry_points=[
        EntryPoint("core.counter", "plugins.core.basic:Counter", GROUP),
        EntryPoint("bad.typo", "typo_plugin:Boom", GROUP)])
    monkeypatch.setattr(registry, "_default", reg)
    assert main(["describe", "bad.typo"]) == 1
    err = capsys.readouterr().err
    assert "NameError" in err and "Traceback" not in err
    assert main(["--debug", "describe", "bad.typo"]) == 1
    err = capsys.readouterr().err
    assert "Traceback" in err and "typo_plugin.py\", line 3" in err
    assert main(["--debug", "plugins"]) == 0
    cap = capsys.readouterr()
    assert "bad.typo" in cap.out and "typo_plugin.py\", line 3" in cap.err
    p = tmp_path / "p.yaml"
    p.write_text("name: p\nnodes:\n  a: {plugin: bad.typo}\n")
    assert main(["--debug", "check", str(p)]) == 2
    err = capsys.readouterr().err
    assert "is unusable" in err and "typo_plugin.py\", line 3" in err


def test_params_must_be_plugin_params():
    from pydantic import BaseModel, ConfigDict

    from nav_core.plugin import Input, Plugin, check_plugin_class
    from schemas.messages import Twist

    class Plain(Plugin):
        class Params(BaseModel):
            max_v: float = 1.0

        cmd = Input(Twist)

        def process(self, cmd):
            return None

    assert any("must subclass nav_core.plugin.PluginParams" in p for p in check_plugin_class(Plain))

    class Forbidding(Plain):  # a model that refuses unknown keys is fine (a review: it was refused too)
        class Params(BaseModel):
            model_config = ConfigDict(extra="forbid")
            max_v: float = 1.0

    assert check_plugin_class(Forbidding) == []


def test_command_line_slips_are_named_by_the_command_that_has_them(tmp_path):
    """An audit: `navflow run x.yaml --bogus` pointed at 'navflow --help' (the top level's parser saw
    the argument), `--report ""` silently wrote no report, and a relative pattern in --set that names
    files from the shell's directory said only "no file matches ... (relative to <pipeline folder>)"."""
    import os

    import cv2
    import numpy as np

    def err_of(*argv):
        r = subprocess.run([sys.executable, "-m", "nav_core.cli", *argv], cwd=tmp_path, capture_output=True,
                           text=True, env={**os.environ, "PYTHONPATH": str(REPO)})
        return r.returncode, r.stderr.strip()

    pipe = str(REPO / "pipelines" / "atrv_rotated.yaml")
    assert err_of("run", pipe, "--bogus") == (
        2, "navflow run: error: unrecognized arguments: --bogus (see 'navflow run --help')")
    assert err_of("--bogus", "check", pipe) == (  # before the command: the top level's
        2, "navflow: error: unrecognized arguments: --bogus (see 'navflow --help')")
    assert err_of("run", pipe, "--report", "") == (
        2, "navflow run: error: argument --report: an empty path (see 'navflow run --help')")
    (tmp_path / "photos").mkdir()
    cv2.imwrite(str(tmp_path / "photos" / "left1.png"), np.zeros((240, 320, 3), np.uint8))
    code, err = err_of("check", pipe, "--overlay", str(REPO / "pipelines" / "overlays" / "image_folder.yaml"),
                       "--set", "camera.params.pattern=photos/left*.png")
    assert code == 2 and err.splitlines()[0].endswith(
        "it does name files from the current directory, but relative paths are the pipeline's folder's: "
        f"give '{tmp_path.resolve() / 'photos' / 'left*.png'}'"), err
