"""Every validation error kind names file:line:col and the node, all at once, exit code 2."""

import json
import re
from pathlib import Path
import subprocess
import sys

import pytest

from nav_core.errors import PipelineError
from nav_core.graph import build_graph
from nav_core.loader import load_document
from nav_helpers import registry


def problems(path, overrides=None, reg=None):
    with pytest.raises(PipelineError) as ei:
        build_graph(load_document(path, overrides), reg or registry())
    return [str(p) for p in ei.value.problems]


def one(path, overrides=None):
    ps = problems(path, overrides)
    assert len(ps) == 1, ps
    return ps[0]


def test_unknown_plugin_names_line_and_suggests(write_yaml):
    p = write_yaml("p.yaml", """
        name: x
        nodes:
          ticks:
            plugin: core.countr
        """)
    msg = one(p)
    assert msg.startswith(f"{p}:4:13: node 'ticks' plugin: unknown plugin 'core.countr'"), msg
    assert "did you mean 'core.counter'" in msg


def test_unknown_input_port(write_yaml):
    p = write_yaml("p.yaml", """
        name: x
        nodes:
          a: {plugin: core.counter}
          b:
            plugin: core.relay
            inputs: {twist_in: a/twist, speed: a/twist}
        """)
    msg = one(p)
    assert re.match(rf"{re.escape(str(p))}:6:\d+: node 'b' inputs.speed: unknown input port 'speed'", msg), msg


def test_unknown_output_port_and_node(write_yaml):
    p = write_yaml("p.yaml", """
        name: x
        nodes:
          a: {plugin: core.counter}
          b:
            plugin: core.relay
            inputs: {twist_in: a/twists}
          c:
            plugin: core.recorder
            inputs: {msg: nobody/twist}
          d:
            plugin: core.recorder
            inputs: {msg: bb/twist_out}
        """)
    msgs = problems(p)
    assert any(m.startswith(f"{p}:6:") and "node 'b'" in m and "has no output 'twists'" in m for m in msgs), msgs
    assert any(m.startswith(f"{p}:9:") and "node 'c'" in m and m.endswith("no node 'nobody' in this pipeline")
               for m in msgs), msgs
    assert any(m.startswith(f"{p}:12:") and m.endswith("no node 'bb' in this pipeline; did you mean 'b'?")
               for m in msgs), msgs


def test_type_mismatch(write_yaml):
    p = write_yaml("p.yaml", """
        name: x
        nodes:
          a: {plugin: core.counter, params: {width: 8}}
          b:
            plugin: core.relay
            inputs:
              twist_in: a/frame
        """)
    msg = one(p)
    assert msg.startswith(f"{p}:7:") and "node 'b'" in msg
    assert "emits Image" in msg and "accepts Twist" in msg


def test_an_image_encoding_the_input_does_not_take(write_yaml, tmp_path):
    """A camera set to grayscale feeding the colour threshold passed `navflow check` and failed at
    tick 0 ("colour threshold needs an (H, W, 3) uint8 BGR image"): now a problem at the input."""
    import cv2
    import numpy as np

    from nav_core.registry import default_registry

    for name in ("l0.png", "r0.png"):
        cv2.imwrite(str(tmp_path / name), np.zeros((24, 32, 3), np.uint8))
    p = write_yaml("enc.yaml", f"""
        name: enc
        nodes:
          cam:
            plugin: source.image_folder
            params: {{pattern: "{tmp_path}/l*.png", right_pattern: "{tmp_path}/r*.png", grayscale: true}}
          mono:
            plugin: colour.threshold
            inputs: {{image: cam/image}}
          pair:
            plugin: colour.threshold_stereo
            inputs:
              stereo: cam/stereo
        """)
    reg = default_registry()
    ps = problems(p, reg=reg)
    assert len(ps) == 2, ps
    assert ps[0].startswith(f"{p}:8:") and "node 'mono'" in ps[0] and ps[0].endswith(
        "encoding mismatch: cam/image gives mono8 images with its params, input 'image' of 'colour.threshold' "
        "takes bgr8"), ps[0]
    assert ps[1].startswith(f"{p}:12:") and "node 'pair'" in ps[1] and "cam/stereo gives mono8" in ps[1], ps[1]
    build_graph(load_document(p, ["cam.params.grayscale=false"]), reg)  # colour frames: fine
    video = write_yaml("v.yaml", """
        name: v
        nodes:
          cam: {plugin: source.camera, params: {grayscale: true}}
          grey: {plugin: features.moravec, inputs: {image: cam/image}}  # (its mask left unwired)
        """)
    found = problems(video, reg=reg)
    assert not any("encoding mismatch" in m for m in found), found  # a port that takes any encoding


def test_required_input_unconnected(write_yaml):
    p = write_yaml("p.yaml", """
        name: x
        nodes:
          b:
            plugin: core.relay
        """)
    msg = one(p)
    assert msg.startswith(f"{p}:3:3: node 'b' inputs.twist_in: required input 'twist_in'"), msg


def test_cycle_without_latest_edge_is_an_error_and_with_one_is_fine(write_yaml):
    bad = write_yaml("bad.yaml", """
        name: x
        nodes:
          a: {plugin: core.relay, inputs: {twist_in: b/twist_out}}
          b: {plugin: core.relay, inputs: {twist_in: a/twist_out}}
        """)
    msg = one(bad)
    # at the input that closes the cycle (it named only the node, at its line)
    assert msg.startswith(f"{bad}:3:46: node 'a' inputs.twist_in: cycle without a 'latest'") and "a -> b -> a" in msg, msg
    good = write_yaml("good.yaml", """
        name: x
        nodes:
          plant: {plugin: t.plant, inputs: {cmd: ctl/cmd}}
          ctl: {plugin: t.controller, inputs: {state: plant/state}}
        """)
    g = build_graph(load_document(good), registry())
    assert g.order == ["plant", "ctl"]


def test_params_fail_their_model(write_yaml):
    p = write_yaml("p.yaml", """
        name: x
        nodes:
          a:
            plugin: core.counter
            params:
              count: -3
              colour: red
        """)
    msgs = problems(p)
    assert any(m.startswith(f"{p}:6:") and "node 'a' params.count" in m and "-3" in m for m in msgs), msgs
    assert any(m.startswith(f"{p}:7:") and "node 'a' params.colour: unknown field" in m for m in msgs), msgs


def test_a_misspelt_field_names_the_nearest_one_at_its_own_level(write_yaml):
    """Unknown fields said only "check the spelling"; now the nearest field of the same model is
    named, in the pipeline itself, in a node's params and in the robot profile (nested, through an
    optional section), and nothing is suggested when nothing is near."""
    p = write_yaml("spec.yaml", """
        name: x
        clock: {rate: 20}
        nodes: {a: {plugin: core.counter}}
        """)
    assert problems(p) == [f"{p}:2:15: clock.rate: unknown field (not in the model); did you mean 'rate_hz'?"]
    p = write_yaml("p.yaml", """
        name: x
        robot:
          profile: robots/atrv_mini.yaml
          camera: {hfov_deg: 0.9}
        nodes:
          a:
            plugin: core.counter
            params: {cuont: 3, zzzz: 1}
        """)
    (p.parent / "robots").mkdir()
    (p.parent / "robots" / "atrv_mini.yaml").write_text(Path("pipelines/robots/atrv_mini.yaml").read_text())
    msgs = problems(p)
    assert f"{p}:4:22: robot.camera.hfov_deg: unknown field (not in the model); did you mean 'hfov_rad'?" in msgs, msgs
    assert f"{p}:8:21: node 'a' params.cuont: unknown field (not in the model); did you mean 'count'?" in msgs, msgs
    assert f"{p}:8:30: node 'a' params.zzzz: unknown field (not in the model); check the spelling" in msgs, msgs


def test_undeclared_host(write_yaml):
    p = write_yaml("p.yaml", """
        name: x
        hosts:
          onboard: {listen: ["tcp/127.0.0.1:7447"]}
        nodes:
          a: {plugin: core.counter, host: offboard}
        """)
    msg = one(p)
    assert re.match(rf"{re.escape(str(p))}:5:\d+: node 'a' host: host 'offboard' is not declared", msg), msg


def test_yaml_syntax_error_and_duplicate_key(write_yaml):
    p = write_yaml("p.yaml", "name: x\nnodes:\n  a: {plugin: [core.counter\n")
    assert re.match(rf"{re.escape(str(p))}:\d+:\d+: YAML syntax error", one(p))
    d = write_yaml("d.yaml", "name: x\nnodes:\n  a: {plugin: core.counter}\n  a: {plugin: core.counter}\n")
    assert one(d).startswith(f"{d}:4:3: duplicate key 'a'")


def test_an_unknown_tag_or_a_character_yaml_refuses_is_one_line_at_its_place(write_yaml):
    # PyYAML's text followed: 'in "<unicode string>", line 3, column 45:', the line and a caret (4 lines);
    # a control character was at 1:1 whatever its line
    p = write_yaml("p.yaml", 'name: x\nnodes:\n  a: {plugin: core.counter, params: {count: !!python/object:os.system "x"}}\n')
    assert one(p) == (f"{p}:3:45: YAML error: could not determine a constructor for the tag "
                      f"'tag:yaml.org,2002:python/object:os.system'")
    c = write_yaml("c.yaml", "name: x\nnodes: \x01\n")
    assert one(c) == f"{c}:2:8: YAML error: unacceptable character #x0001: special characters are not allowed"


def test_a_node_s_own_field_is_worded_as_the_node_s_in_the_spec_check_too():
    # '--set sim.params=null' said "nodes.sim.params: ..." where every other check says "node 'sim' params"
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "check", "pipelines/atrv_rotated.yaml", "--set",
                        "sim.params=null"], capture_output=True, text=True)
    assert (r.returncode, r.stderr) == (2, "--set:1:12: node 'sim' params: Input should be a valid dictionary (got None)\n")


def test_a_tag_its_value_does_not_fit_is_one_line_at_its_place(write_yaml):
    # '!!int abc' and '!!timestamp abc' ended in "navflow: error: ValueError: invalid literal for
    # int() ..." (or an AttributeError from PyYAML's internals), exit 1, no line, in a file and in --set
    p = write_yaml("p.yaml", "name: x\nnodes:\n  a: {plugin: core.counter, params: {count: !!int abc}}\n")
    assert one(p) == f"{p}:3:45: 'abc' is not a valid int (invalid literal for int() with base 10: 'abc')"
    t = write_yaml("t.yaml", "name: x\nnodes:\n  a: {plugin: core.counter, params: {count: !!timestamp abc}}\n")
    assert one(t) == f"{t}:3:45: 'abc' is not a valid timestamp"
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "check", "pipelines/atrv_rotated.yaml", "--set",
                        "motion.params.max_v=!!int abc"], capture_output=True, text=True)
    assert (r.returncode, r.stderr) == (2, "--set:1:1: override 'motion.params.max_v=!!int abc': the value does not "
                                           "fit its tag (invalid literal for int() with base 10: 'abc')\n")


def _check_line(path, *args, timeout=60):
    """`navflow check path ...`: (exit code, stderr), under 2 GB of address space (an alias bomb used 5.9)."""
    import resource

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "check", str(path), *args], capture_output=True,
                       text=True, timeout=timeout, preexec_fn=limit)
    return r.returncode, r.stderr


def test_a_recursive_alias_or_too_deep_nesting_is_one_line_at_its_place(write_yaml):
    # each was "navflow: error: RecursionError: maximum recursion depth exceeded", exit 1, no file:line
    p = write_yaml("p.yaml", "name: x\na: &a [*a]\n")
    assert _check_line(p) == (2, f"{p}:2:8: YAML error: recursive alias *a inside the node &a anchors\n")
    rc, err = _check_line("pipelines/atrv_rotated.yaml", "--set", "motion.params.max_v=&a [*a]")
    assert rc == 2 and err == ("--set:1:1: override 'motion.params.max_v=&a [*a]': value is not valid YAML "
                               "(recursive alias *a inside the node &a anchors at column 5 of the value)\n"), err
    d = write_yaml("d.yaml", "name: x\nx-deep: " + "[" * 5000 + "]" * 5000 + "\n")
    assert _check_line(d) == (2, f"{d}:2:108: YAML error: this node nests deeper than 100 levels (the nesting limit)\n")
    # what the aliases expand to counts: 30 aliases of an anchor 90 deep
    c = write_yaml("c.yaml", "x-0: &a0 " + "[" * 90 + "]" * 90 + "\n"
                   + "".join(f"x-{i}: &a{i} [*a{i - 1}]\n" for i in range(1, 30)))
    assert _check_line(c) == (2, f"{c}:11:13: YAML error: alias *a9 nests deeper than 100 levels (the nesting limit)\n")


def test_an_alias_bomb_is_refused_at_the_alias_that_crosses_the_node_budget(write_yaml):
    # "billion laughs" (x- keys are ignored by the pipeline but constructed): 407 bytes took 98 s and 5.9 GB
    text = "x-0: &a0 [lol]\n" + "".join(f"x-{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]\n" for i in range(1, 8))
    p = write_yaml("p.yaml", text)
    rc, err = _check_line(p, timeout=30)
    assert rc == 2 and err.count("\n") == 1, err
    assert err.startswith(f"{p}:7:") and "alias *a5 expands the document past 1,000,000 nodes" in err, err
    # the same bomb in a --set value
    value = "[&a0 [lol], " + ", ".join(f"&a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 8)) + "]"
    rc, err = _check_line("pipelines/atrv_rotated.yaml", "--set", f"motion.params.max_v={value}", timeout=30)
    assert rc == 2 and err.count("\n") == 1 and err.startswith("--set:1:1: ") and "1,000,000 nodes" in err, err


def test_missing_include_and_include_marks_point_into_the_included_file(write_yaml):
    p = write_yaml("p.yaml", """
        name: x
        include: [nope.yaml]
        nodes: {}
        """)
    assert one(p).startswith(f"{p}:2:11: included file 'nope.yaml' not found")
    write_yaml("base.yaml", """
        name: base
        nodes:
          a: {plugin: core.counter, params: {count: 3}}
          b: {plugin: core.relay, inputs: {twist_in: a/twist}}
        """)
    top = write_yaml("top.yaml", """
        include: [base.yaml]
        name: top
        nodes:
          a: {params: {count: -1}}
        """)
    msg = one(top)
    assert msg.startswith(f"{top}:4:") and "node 'a' params.count" in msg, msg


def test_an_unreadable_include_is_reported_at_its_include_entry(write_yaml, monkeypatch):
    """An audit (chmod 000 base.yaml): "cannot read pipeline file '.../base.yaml': [Errno 13] ...",
    with no place, where a missing include is named at its include: entry. Root reads any file, so
    the refusal is simulated where the file is read."""
    base = write_yaml("base.yaml", "name: base\nnodes:\n  a: {plugin: core.counter}\n")
    top = write_yaml("top.yaml", """
        name: top
        include: [base.yaml]
        """)
    real = Path.read_text

    def refuse(self, *a, **k):
        if self.name == "base.yaml":
            raise PermissionError(13, "Permission denied", str(self))
        return real(self, *a, **k)

    monkeypatch.setattr(Path, "read_text", refuse)
    assert one(top) == f"{top}:2:11: cannot read included file 'base.yaml' ({base}): Permission denied"


def test_include_cycles_and_directories_are_named(write_yaml, tmp_path):
    """A two-file cycle used to say "'b.yaml' includes itself" and an included directory "not found"."""
    self_inc = write_yaml("s.yaml", """
        name: s
        include: [s.yaml]
        nodes: {}
        """)
    assert one(self_inc) == f"{self_inc}:2:11: include cycle: 's.yaml' includes itself"
    a = write_yaml("a.yaml", """
        name: a
        include: [b.yaml]
        nodes: {}
        """)
    b = write_yaml("b.yaml", """
        name: b
        include: [a.yaml]
        nodes: {}
        """)
    assert one(a) == f"{b}:2:11: include cycle: {a} -> {b} -> {a}"
    (tmp_path / "robots").mkdir()
    d = write_yaml("d.yaml", """
        name: d
        include: [robots]
        nodes: {}
        """)
    assert one(d) == f"{d}:2:11: included path 'robots' is a directory, not a YAML file ({tmp_path / 'robots'})"


def test_include_merge_and_set_override(write_yaml):
    write_yaml("base.yaml", """
        name: base
        nodes:
          a: {plugin: core.counter, params: {count: 3, rate_hz: 5}}
          b: {plugin: core.relay, inputs: {twist_in: a/twist}}
        """)
    top = write_yaml("top.yaml", """
        include: [base.yaml]
        name: top
        nodes:
          a: {params: {count: 7}}
        """)
    g = build_graph(load_document(top, ["b.params.gain=0.5"]), registry())
    assert g.name == "top"
    assert g.nodes["a"].params.count == 7 and g.nodes["a"].params.rate_hz == 5
    assert g.nodes["b"].params.gain == 0.5
    msgs = problems(top, ["b.params.gain=fast"])
    assert msgs[0].startswith("--set:1:") and "node 'b' params.gain" in msgs[0], msgs


def test_all_errors_at_once(write_yaml):
    p = write_yaml("p.yaml", """
        name: x
        nodes:
          a: {plugin: core.countr}
          b: {plugin: core.relay}
          c: {plugin: core.counter, params: {count: x}}
        """)
    assert len(problems(p)) == 3


def test_cli_check_exit_code_and_lines(write_yaml):
    p = write_yaml("p.yaml", """
        name: x
        nodes:
          b:
            plugin: core.relay
        """)
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "check", str(p)], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().startswith(f"{p}:3:3: node 'b'")
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "check", str(p.with_name("missing.yaml"))],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "missing.yaml" in r.stderr and "not found" in r.stderr
    # a directory given as the pipeline was "not found" too, although it is there
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "check", str(p.parent)], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip().endswith(f"pipeline file '{p.parent}' is a directory, not a YAML file")


def test_cli_check_names_what_a_path_that_is_not_a_file_is_and_reads_a_pipe():
    # /dev/null and a process substitution (`<(cat p.yaml)`, a pipe) were "pipeline file ... not found"
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "check", "/dev/null"], capture_output=True, text=True)
    assert (r.returncode, r.stderr) == (2, "pipeline file '/dev/null' is a character device, not a YAML file\n")
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "check", "pipelines/examples/counter.yaml",
                        "--overlay", "/dev/zero"], capture_output=True, text=True)
    assert (r.returncode, r.stderr) == (2, "overlay file '/dev/zero' is a character device, not a YAML file\n")
    r = subprocess.run(["bash", "-c", f"'{sys.executable}' -m nav_core.cli check <(cat pipelines/examples/counter.yaml)"],
                       capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.endswith(": ok (3 nodes, 2 edges)\n"), (r.stdout, r.stderr)


def test_cli_check_does_not_import_heavy_libraries():
    code = ("import sys; from nav_core.cli import main; rc = main(['check', 'pipelines/examples/counter.yaml', 'pipelines/atrv_rotated.yaml', 'pipelines/atrv_monocular.yaml']);"
            "print(sorted(m for m in ('numba', 'cv2', 'zenoh', 'mujoco') if m in sys.modules)); sys.exit(rc)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=str(Path(__file__).resolve().parents[2]))
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[]"


def test_committed_json_schema_is_current():
    from schemas.pipeline import SCHEMA_PATH, json_schema_text
    assert SCHEMA_PATH.read_text() == json_schema_text(), "run `navflow schema --write`"


def test_every_file_that_names_the_schema_passes_it_and_a_misspelt_key_does_not():
    """The schema is what an editor checks a file against (its first line's $schema). It required
    `nodes` and each node's `plugin`, so 11 of the 13 shipped files (includes, overlays, studies,
    which leave those to another file or remove a node with null) showed errors in an editor."""
    import jsonschema
    import yaml

    from schemas.pipeline import SCHEMA_PATH

    repo = Path(__file__).resolve().parents[2]
    validator = jsonschema.Draft202012Validator(json.loads(SCHEMA_PATH.read_text()))
    files = [p for p in sorted((repo / "pipelines").rglob("*.yaml")) if "yaml-language-server" in p.read_text()]
    assert len(files) >= 14
    for p in files:
        errors = [f"{'/'.join(map(str, e.path))}: {e.message}" for e in validator.iter_errors(yaml.safe_load(p.read_text()))]
        assert not errors, (p, errors)
    for bad in ({"name": "x", "nodes": {"a": {"plugin": "core.counter", "parms": {}}}},
                {"name": "x", "executor": "zenho", "nodes": {}},
                {"name": "x", "nodes": {"a": {"plugin": "core.recorder", "inputs": {"msg": 3}}}}):
        assert list(validator.iter_errors(bad)), bad


@pytest.mark.parametrize("nid", ["a*", "cam$", "why?", "x#1", "@alive", "a/b"])
def test_node_ids_that_cannot_be_zenoh_key_chunks(write_yaml, nid):
    p = write_yaml("ids.yaml", f"""
        name: x
        nodes:
          ok: {{plugin: core.counter}}
          "{nid}": {{plugin: core.counter}}
        """)
    msg = one(p)
    assert msg.startswith(f"{p}:4:3: node '{nid}' ") and "zenoh key chunks" in msg, msg


def test_set_through_a_scalar_is_an_error_not_a_write_one_level_up(write_yaml):
    # --set a.params.count.count=9 goes through the int `count`: it used to stop at the scalar and write
    # params.count=9 one level up, exit 0 with a value the user did not set (or 'params.x: unknown field'
    # pointed at the pipeline file for a.params.count.x=9)
    p = write_yaml("p.yaml", """
        name: x
        nodes:
          a: {plugin: core.counter, params: {count: 3}}
        """)
    for item in ("a.params.count.count=9", "a.params.count.x=9"):
        msg = one(p, [item])
        assert msg.startswith("--set:1:1: ") and "nodes.a.params.count is not a mapping" in msg, msg


#: a pipeline of one counter node, the target of the --set tests below
ONE_COUNTER = """
    name: x
    nodes:
      a: {plugin: core.counter}
    """


def test_set_that_creates_a_node_or_key_points_at_the_set_not_the_file(write_yaml):
    # --set ghost.params.count=3 (no node 'ghost') was reported at p.yaml:1:1, the file's first line,
    # and --set nodes.ghost.params.count=3 at the file's `nodes:` line: neither is where the mistake is
    p = write_yaml("p.yaml", ONE_COUNTER)
    msg = one(p, ["a.params.count=2", "ghost.params.count=3"])
    assert msg.startswith("--set:2:") and "'ghost' is neither a node of this pipeline nor a pipeline field" in msg, msg
    msg = one(p, ["nodes.ghost.params.count=3"])
    assert msg.startswith("--set:1:") and "node 'ghost' plugin: field required" in msg, msg


def test_set_on_a_misspelt_node_names_the_node_meant(write_yaml):
    # --set thresold.params.space=hsi said "thresold: unknown field (not in the model); check the
    # spelling", as if a pipeline field were misspelt
    p = write_yaml("p.yaml", """
        name: x
        nodes:
          threshold: {plugin: core.counter}
          gauss: {plugin: core.counter}
        """)
    assert one(p, ["thresold.params.count=2"]) == (
        "--set:1:1: override 'thresold.params.count=2': 'thresold' is neither a node of this pipeline nor a "
        "pipeline field; did you mean node 'threshold'?")
    assert one(p, ["clok.rate_hz=5"]).endswith("did you mean 'clock'?")
    assert one(p, ["zzz.a=1"]).endswith("nor a pipeline field; its nodes: threshold, gauss")
    assert build_graph(load_document(p, ["threshold.params.count=2", "clock.rate_hz=5"]), registry())


def test_set_of_a_pipeline_field_is_never_taken_by_a_node_of_that_name(write_yaml):
    # a node called 'executor' turned --set executor=realtime into nodes.executor = 'realtime'; and on
    # a file without nodes, --set a.params.count=2 after --set nodes.a.plugin=... said "its nodes: none"
    p = write_yaml("p.yaml", """
        name: x
        nodes:
          executor: {plugin: core.counter}
        """)
    g = build_graph(load_document(p, ["executor=realtime", "nodes.executor.params.count=4"]), registry())
    assert g.spec.executor == "realtime" and g.nodes["executor"].params.count == 4
    q = write_yaml("q.yaml", """
        name: y
        """)
    g = build_graph(load_document(q, ["nodes.a.plugin=core.counter", "a.params.count=2"]), registry())
    assert g.nodes["a"].params.count == 2


def test_field_hints_follow_aliases_and_tuple_positions():
    from typing import Optional

    from pydantic import BaseModel, ConfigDict, Field, ValidationError

    from nav_core.errors import validation_message

    class Leaf(BaseModel):
        model_config = ConfigDict(extra="forbid", populate_by_name=True)
        if_: str = Field("", alias="if")
        gain: float = 1.0

    class Other(BaseModel):
        model_config = ConfigDict(extra="forbid")
        offset: float = 0.0

    class Top(BaseModel):
        model_config = ConfigDict(extra="forbid")
        rules: list[Leaf] = []
        pair: tuple[Other, Leaf] = (Other(), Leaf())
        many: Optional[tuple[Leaf, ...]] = None

    def msgs(data):
        try:
            Top.model_validate(data)
        except ValidationError as e:
            return [validation_message(err, Top) for err in e.errors()]
        return []

    assert msgs({"rules": [{"iff": "x"}]}) == ["unknown field (not in the model); did you mean 'if'?"]
    assert msgs({"pair": [{"ofset": 1}, {"gian": 2}]}) == [
        "unknown field (not in the model); did you mean 'offset'?",
        "unknown field (not in the model); did you mean 'gain'?"]
    assert msgs({"many": [{"gian": 2}]}) == ["unknown field (not in the model); did you mean 'gain'?"]
    assert msgs({"rulez": []}) == ["unknown field (not in the model); did you mean 'rules'?"]


def test_set_with_a_value_that_is_not_yaml_is_one_line(write_yaml):
    # PyYAML's message for --set a.params.count=[1 spans five lines (the snippet, a caret, "in <unicode
    # string>"): the error was not one line and named a string the user never saw
    p = write_yaml("p.yaml", ONE_COUNTER)
    for item in ("a.params.count=[1", "a.params.count=!!python/name:os.system"):
        msg = one(p, [item])
        assert "\n" not in msg and "unicode string" not in msg, msg
        assert msg.startswith("--set:1:") and f"override {item!r}: value is not valid YAML" in msg, msg


def test_robot_profile_errors_name_the_profile_file_and_line(write_yaml):
    # a bad value in the profile (a unit typo "45 cmm") was reported at the pipeline's `robot:` line, not at
    # the profile's line; a profile that is not UTF-8 or `profile: 5` crashed (exit 1, UnicodeDecodeError /
    # TypeError) instead of a validation error
    from schemas.robot import RobotProfile  # noqa: F401  (the profile model must exist for this test)

    good = (Path(__file__).resolve().parents[2] / "pipelines/robots/atrv_mini.yaml").read_text()
    assert 'baseline_m: "45 cm"' in good
    prof = write_yaml("robots/r.yaml", good.replace('baseline_m: "45 cm"', 'baseline_m: "45 cmm"'))
    line = next(i for i, t in enumerate(prof.read_text().splitlines(), 1) if "45 cmm" in t)
    for robot in ("robots/r.yaml", "{profile: robots/r.yaml}"):
        p = write_yaml("p.yaml", f"""
            name: x
            robot: {robot}
            nodes:
              a: {{plugin: core.counter}}
            """)
        msg = one(p)
        assert msg.startswith(f"{prof}:{line}:") and "robot.camera.baseline_m" in msg and "45 cmm" in msg, msg
    # an override in the pipeline is reported where it is written
    p = write_yaml("p.yaml", """
        name: x
        robot: {profile: robots/r.yaml, camera: {baseline_m: "45 cm", hfov_rad: "wide"}}
        nodes:
          a: {plugin: core.counter}
        """)
    msg = one(p)
    assert msg.startswith(f"{p}:2:") and "robot.camera.hfov_rad" in msg, msg
    prof.write_bytes(b"name: \xff\xfe\n")
    msg = one(p)
    assert "cannot read robot profile" in msg and "r.yaml" in msg and "\n" not in msg, msg
    p = write_yaml("p.yaml", """
        name: x
        robot: {profile: 5}
        nodes:
          a: {plugin: core.counter}
        """)
    msg = one(p)
    assert msg.startswith(f"{p}:2:") and "robot.profile" in msg and "file path" in msg, msg
    write_yaml("robots/l.yaml", "- 1\n")
    p = write_yaml("p.yaml", """
        name: x
        robot: robots/l.yaml
        nodes:
          a: {plugin: core.counter}
        """)
    msg = one(p)
    assert "l.yaml:1:1:" in msg and "must be a mapping" in msg, msg


def test_clock_rate_that_gives_no_tick_length_is_rejected(write_yaml):
    # rate_hz: .inf (or 1e12) made the lockstep tick 0 ns, a clock that never advances, exit 0; 1e-300 ended
    # `navflow run` with 'OverflowError: cannot convert float infinity to integer' (exit 1)
    for rate in (".inf", "1e12", "1e-300"):
        p = write_yaml("p.yaml", f"""
            name: x
            clock: {{rate_hz: {rate}}}
            nodes:
              a: {{plugin: core.counter}}
            """)
        msg = one(p)
        assert msg.startswith(f"{p}:2:") and "clock.rate_hz" in msg, msg


def test_check_finds_a_hosts_bad_endpoint_and_zenoh_config_file(write_yaml, tmp_path):
    """These were found by `navflow run --host` only, after the other hosts had started."""
    (tmp_path / "bad.json5").write_text("{\n  scouting: {multicas: {enabled: false}},\n}\n")
    p = write_yaml("split.yaml", """
        name: split
        hosts:
          a: {listen: ["tcp/127.0.0.1:7711"], zenoh_config: bad.json5}
          b:
            connect: ["tcp127.0.0.1:7711"]
            zenoh_config: missing.json5
        nodes:
          src: {plugin: core.counter, host: b}
          sink: {plugin: core.recorder, host: a, inputs: {msg: src/twist}}
        """)
    msgs = problems(p)
    assert len(msgs) == 3, msgs
    # the pipeline's own lines in line order, then the config file's line (its place is in its text)
    assert msgs[0].startswith(f"{p}:5:5: hosts.b.connect: ['tcp127.0.0.1:7711'] are not zenoh endpoints"), msgs[0]
    assert msgs[1] == (f"{p}:6:19: hosts.b.zenoh_config: zenoh config file 'missing.json5' not found "
                       f"(looked for {tmp_path / 'missing.json5'})")
    assert msgs[2] == (f"{tmp_path / 'bad.json5'}:2: unknown zenoh config key 'scouting/multicas' (known under "
                       "scouting: delay, gossip, multicast, timeout); did you mean 'multicast'? (hosts.a.zenoh_config)")


@pytest.mark.parametrize("endpoint, why", [
    ("tcp/127.0.0.1:99999", "port '99999' is not a number in 0-65535"),
    ("tcp/999.1.1.1:7447", "'999.1.1.1' is not an IP address"),
    ("tcp/[::zz]:7447", "'::zz' is not an IP address"),
    ("udp/127.0.0.1", "no port: write udp/<address>:<port>, e.g. udp/127.0.0.1:7447"),
    ("tcp/[::1]", "no port: write tcp/<address>:<port>, e.g. tcp/127.0.0.1:7447"),
    # a protocol the wheel has no link for: check said ok, the run exited 1 ("Unicast not supported")
    ("tcpx/127.0.0.1:7447", "protocol 'tcpx' is not one this zenoh can open (tcp, udp, tls, quic, ws, "
                            "unixsock-stream); did you mean 'tcp'?"),
    ("serial/dev/ttyUSB0", "protocol 'serial' is not one this zenoh can open (tcp, udp, tls, quic, ws, "
                           "unixsock-stream)"),
])
def test_check_finds_an_endpoint_address_zenoh_would_refuse_at_open(write_yaml, endpoint, why):
    # these passed `navflow check` and failed `navflow run --host` with a Rust error naming no host
    p = write_yaml("split.yaml", f"""
        name: split
        hosts:
          a: {{listen: ["{endpoint}"]}}
          b: {{connect: ["tcp/robot.local:7447", "tcp/[::1]:7447", "tcp/127.1:7447", "unixsock-stream/tmp/z.sock"]}}
        nodes:
          src: {{plugin: core.counter, host: b}}
          sink: {{plugin: core.recorder, host: a, inputs: {{msg: src/twist}}}}
        """)
    assert problems(p) == [f"{p}:3:7: hosts.a.listen: {endpoint!r}: {why}"]


def test_check_says_a_zenoh_config_that_is_a_directory_is_one(write_yaml, tmp_path):
    # it said "zenoh config file 'conf' not found (looked for .../conf)" about a directory that is there
    (tmp_path / "conf").mkdir()
    p = write_yaml("split.yaml", """
        name: split
        hosts:
          a: {listen: ["tcp/127.0.0.1:7711"], zenoh_config: conf}
        nodes:
          src: {plugin: core.counter, host: a}
        """)
    msg = one(p)
    assert msg == (f"{p}:3:53: hosts.a.zenoh_config: zenoh config path 'conf' is a directory, not a JSON5 "
                   f"file ({tmp_path / 'conf'})"), msg


def test_relative_paths_are_relative_to_the_file_that_wrote_them(tmp_path):
    """A pipeline of one's own, elsewhere, including a shipped one: its robot profile, its world and
    a host's zenoh_config were looked for next to the including file ('robot profile
    robots/atrv_mini.yaml not found (looked for <tmp>/robots/atrv_mini.yaml)'). A --set value stays
    relative to the top-level pipeline's folder."""
    from nav_core.executors.base import make_context
    from nav_core.graph import build_graph as build

    repo = Path(__file__).resolve().parents[2]
    shared = tmp_path / "shared"
    shared.mkdir()
    (shared / "z.json5").write_text("{}\n")
    (shared / "hosts.yaml").write_text('hosts:\n  robot: {listen: ["tcp/127.0.0.1:7719"], zenoh_config: z.json5}\n')
    mine = tmp_path / "mine"
    mine.mkdir()
    top = mine / "my_robot.yaml"
    top.write_text(f"include: [{repo / 'pipelines' / 'atrv_rotated.yaml'}, ../shared/hosts.yaml]\nname: my_robot\n")
    g = build(load_document(top))
    assert g.robot["camera"]["width"] == 320  # the shipped profile, found next to the shipped pipeline
    sim = g.nodes["sim"]
    ctx = make_context(g, sim, 0, None, "lockstep", lambda: 0)
    assert ctx.resolve(sim.params.world) == repo / "pipelines" / "worlds" / "atrv_two_obstacles.yaml"
    assert g.host_dirs["robot"] == shared
    (mine / "w.yaml").write_text((repo / "pipelines" / "worlds" / "atrv_two_obstacles.yaml").read_text())
    g2 = build(load_document(top, ["sim.params.world=w.yaml"]))
    ctx2 = make_context(g2, g2.nodes["sim"], 0, None, "lockstep", lambda: 0)
    assert ctx2.resolve(g2.nodes["sim"].params.world) == mine / "w.yaml"


REPO = Path(__file__).resolve().parents[2]


def test_check_finds_files_a_node_names_that_are_missing_or_broken(write_yaml, tmp_path):
    """A node's file params (the simulator's world, the goal controller's rule table) used to be
    opened only by `navflow run`, after the other nodes had started; `check` said ok."""
    (tmp_path / "rules.yaml").write_text("inputs:\n  heading: {universe: [0, 1], terms: 5}\n")
    (tmp_path / "w.yaml").write_text("boxes:\n  - {name: a, size: [1, 2], pose: [1, 0, 0]}\n")
    (tmp_path / "adir").mkdir()
    p = write_yaml("mine.yaml", f"""
        include: {REPO / 'pipelines' / 'atrv_rotated.yaml'}
        nodes:
          sim:
            params:
              world: worlds/nope.yaml
          motion:
            params: {{goal_controller: rules.yaml}}
        """)
    from nav_core.registry import default_registry

    ps = problems(p, reg=default_registry())
    assert ps[0] == (f"{p}:5:14: node 'sim' params.world: file 'worlds/nope.yaml' not found "
                     f"(looked for {tmp_path / 'worlds' / 'nope.yaml'})"), ps
    assert ps[1].startswith(f"{p}:7:31: node 'motion' params.goal_controller: fuzzy rule table "
                            f"{tmp_path / 'rules.yaml'}:2:38: inputs.heading.terms: Input should be a valid "
                            "dictionary"), ps
    assert len(ps) == 2 and all("\n" not in m for m in ps)
    ps = problems(p, ["sim.params.world=w.yaml"], default_registry())  # exists but is not a world: its own file:line
    assert ps[0] == f"{tmp_path / 'w.yaml'}:1:1: node 'sim' params.world: arena: field required", ps
    assert ps[1].startswith(f"{tmp_path / 'w.yaml'}:2:15: node 'sim' params.world: boxes.0.size.2: field required"), ps
    (tmp_path / "worlds").mkdir()
    (tmp_path / "worlds" / "room_two.yaml").write_text((REPO / "pipelines/worlds/atrv_two_obstacles.yaml").read_text())
    ps = problems(p, ["sim.params.world=worlds/room_tow.yaml"], default_registry())  # a typo: the nearest name
    assert ps[0].endswith("not found (looked for "
                          f"{tmp_path / 'worlds' / 'room_tow.yaml'}); did you mean 'worlds/room_two.yaml'?"), ps
    ps = problems(p, ["sim.params.world=adir"], default_registry())
    assert ps[0] == (f"--set:1:18: node 'sim' params.world: file 'adir' is a directory, not a file "
                     f"(looked for {tmp_path / 'adir'})"), ps
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "check", str(p)], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.splitlines()[0].startswith(f"{p}:5:14: node 'sim' params.world"), r.stderr


def test_check_a_plugin_whose_own_check_raises_is_a_problem_not_a_crash(write_yaml):
    from nav_core.plugin import Plugin, PluginParams, path_param
    from nav_core.registry import Registry
    from schemas.messages import Twist

    class Cfg(Plugin):
        class Params(PluginParams):
            table: str | None = path_param(None, description="a table")

        @classmethod
        def check_params(cls, params, ctx):
            raise RuntimeError("oops")

        def process(self, twist):
            return None

        from nav_core.plugin import Input as _In
        twist = _In(Twist)

    class Src(Plugin):
        source = True
        from nav_core.plugin import Output as _Out
        twist = _Out(Twist)

        def process(self):
            return None

    reg = Registry(extra={"t.cfg": Cfg, "t.src": Src}, use_entry_points=False)
    p = write_yaml("p.yaml", """
        name: x
        nodes:
          s: {plugin: t.src}
          c: {plugin: t.cfg, inputs: {twist: s/twist}}
        """)
    with pytest.raises(PipelineError) as ei:
        build_graph(load_document(p), reg)
    assert [str(x) for x in ei.value.problems] == [
        f"{p}:4:3: node 'c' plugin 't.cfg' check_params failed: RuntimeError: oops"]


def test_run_on_one_host_checks_only_that_hosts_files(tmp_path):
    """`navflow run --host laptop` runs the vision chain only: the robot's world file need not exist
    on the laptop, so it is not checked there (it is by `check` and by `run --host robot`)."""
    from nav_core.graph import load_graph

    split, bad = REPO / "pipelines" / "atrv_rotated_split.yaml", [f"sim.params.world={tmp_path}/robot_only.yaml"]
    assert set(load_graph(split, bad, host="laptop").nodes) >= {"sim", "threshold"}
    for host in ("robot", None):
        with pytest.raises(PipelineError) as ei:
            load_graph(split, bad, host=host)
        assert [p.field for p in ei.value.problems] == ["params.world"], host
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "run", str(split), "--host", "robot", "--set", bad[0]],
                       capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.startswith("--set:1:18: node 'sim' params.world: file "), r.stderr


@pytest.mark.parametrize("item, why", [
    ("a..params.count=3", "override 'a..params.count=3': key 'a..params.count' has an empty part (two dots, or a dot at an end)"),
    ("a.params.count.=3", "override 'a.params.count.=3': key 'a.params.count.' has an empty part (two dots, or a dot at an end)"),
    (" =3", "override ' =3' has an empty key"),
])
def test_a_set_key_with_an_empty_part_is_refused(write_yaml, item, why):
    # 'a..params.count=3' was silently read as a.params.count
    assert problems(write_yaml("p.yaml", ONE_COUNTER), [item]) == [f"--set:1:1: {why}"]


@pytest.mark.parametrize("overlay, says", [
    ("pipelines/robots/atrv_mini.yaml", "pipelines/robots/atrv_mini.yaml:7:1: this is a robot profile, not an overlay: "
     "a pipeline names it with robot: <path> (or --set robot=<path>)"),
    ("pipelines/worlds/atrv_range.yaml", "pipelines/worlds/atrv_range.yaml:4:1: this is a simulator world, not an "
     "overlay: a sim.mujoco node takes it as params.world (or --set sim.params.world=<path>)"),
])
def test_a_profile_or_a_world_given_as_an_overlay_is_one_line_saying_what_it_is(overlay, says):
    # a robot profile as --overlay gave four "unknown field" lines (footprint, drive, camera, sonar)
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "check", "pipelines/atrv_rotated.yaml", "--overlay",
                        overlay], capture_output=True, text=True)
    assert (r.returncode, r.stderr) == (2, says + "\n")


def test_an_overlay_with_a_stray_profile_key_is_still_an_overlay(write_yaml):
    # a review: any overlay without nodes but with a profile key was called a robot profile
    ov = write_yaml("ov.yaml", "executor: realtime\nsonar: 1\n")
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "check", "pipelines/atrv_rotated.yaml", "--overlay",
                        str(ov)], capture_output=True, text=True)
    assert (r.returncode, r.stderr) == (2, f"{ov}:2:8: sonar: unknown field (not in the model); check the spelling\n")


def test_an_overlay_s_misspelt_node_names_the_node_meant(tmp_path):
    # it said only "nodes.thresh.plugin: field required"
    from nav_core.graph import load_graph

    ov = tmp_path / "ov.yaml"
    ov.write_text("nodes:\n  thresh: {params: {space: hsi}}\n")
    with pytest.raises(PipelineError) as ei:
        load_graph(REPO / "pipelines/atrv_rotated.yaml", overlays=[ov])
    assert [str(p) for p in ei.value.problems] == [
        f"{ov}:2:3: node 'thresh' plugin: field required (a new node needs a plugin; did you mean node 'threshold'?)"]


def test_a_node_or_an_input_set_to_null_is_removed_as_in_an_overlay():
    # --set sim=null was "Input should be a valid dictionary or instance of NodeSpec", while an
    # overlay's `sim: null` removes the node; a param set to null stays None (its meaning: "the profile's")
    from nav_core.graph import load_graph

    g = load_graph(REPO / "pipelines/atrv_rotated.yaml", ["ranges=null", "motion.inputs.range=null",
                                                          "motion.params.use_vision=false", "motion.params.max_v=null"])
    assert "ranges" not in g.nodes and not any(e.dst == "motion" and e.dst_port == "range" for e in g.edges)
    assert g.nodes["motion"].params.max_v is None
    with pytest.raises(PipelineError) as ei:
        load_graph(REPO / "pipelines/atrv_rotated.yaml", ["sim=null"])
    assert all("no node 'sim' in this pipeline" in str(p) for p in ei.value.problems), ei.value.problems
    # removing what is not there says so (and makes nothing): it was a silent no-op, or a new node
    with pytest.raises(PipelineError) as ei:
        load_graph(REPO / "pipelines/atrv_rotated.yaml", ["nodes.rnage=null", "nodes.ghost.inputs.x=null",
                                                          "motion.inputs.rnage=null"])
    assert [str(p) for p in ei.value.problems] == [
        "--set:1:1: override 'nodes.rnage=null': no node 'rnage' to remove; did you mean 'range'?",
        "--set:2:1: override 'nodes.ghost.inputs.x=null': node 'ghost' has no input 'x' to remove",
        "--set:3:1: override 'motion.inputs.rnage=null': node 'motion' has no input 'rnage' to remove; "
        "did you mean 'range'?"]


@pytest.mark.parametrize("raw", ["nan", ".nan", "-NaN"])
def test_a_nan_param_is_named_as_such(raw):
    # it said "Input should be less than 1" (every comparison with NaN is false); unbounded, it passed
    from nav_core.graph import load_graph

    with pytest.raises(PipelineError) as ei:
        load_graph(REPO / "pipelines/atrv_rotated.yaml", [f"threshold.params.tolerance={raw}"])
    (prob,) = ei.value.problems
    assert str(prob).startswith("--set:1:28: node 'threshold' params.tolerance: NaN is not a number a param can take (got "), str(prob)


def test_a_missing_file_is_offered_a_near_name_only_when_it_is_near(write_yaml, tmp_path):
    """An audit: a missing 'nowhere.yaml' got "did you mean 'negrate.yaml'?" (the shared '.yaml' made
    whole names look alike); file names are compared by their stems, more strictly."""
    from nav_core.errors import nearest_file
    from nav_core.registry import default_registry

    (tmp_path / "negrate.yaml").write_text("x: 1\n")
    (tmp_path / "room_two.yaml").write_text("x: 1\n")
    p = write_yaml("mine.yaml", f"include: {REPO / 'pipelines' / 'atrv_rotated.yaml'}\n")
    ps = problems(p, ["sim.params.world=nowhere.yaml"], default_registry())
    assert ps[0] == (f"--set:1:18: node 'sim' params.world: file 'nowhere.yaml' not found "
                     f"(looked for {tmp_path / 'nowhere.yaml'})"), ps
    ps = problems(p, ["sim.params.world=room_tow.yaml"], default_registry())
    assert ps[0].endswith("; did you mean 'room_two.yaml'?"), ps
    names = ["negrate.yaml", "room_two.yaml", "w.yml", "notes.txt"]
    assert [nearest_file(n, names) for n in ("nowhere.yaml", "room_tow.yaml", "w.yaml", "notes.yaml")] == [
        None, "room_two.yaml", "w.yml", "notes.txt"]  # (another suffix only for the same stem)


@pytest.mark.parametrize("raw, got", [(".nan", "nan"), ("-.NaN", "'-.NaN'"), ("nan", "'nan'")])
def test_a_nan_clock_rate_is_named_as_such(raw, got):
    # it said "Input should be less than or equal to 1000000000 (got nan)"
    from nav_core.graph import load_graph

    with pytest.raises(PipelineError) as ei:
        load_graph(REPO / "pipelines/atrv_rotated.yaml", [f"clock.rate_hz={raw}"])
    assert [str(p) for p in ei.value.problems] == [
        f"--set:1:15: clock.rate_hz: NaN is not a number a clock rate can take (got {got})"], ei.value.problems


def test_a_nan_inside_a_param_is_refused_and_a_file_called_nan_is_not():
    from nav_core.graph import load_graph

    with pytest.raises(PipelineError) as ei:  # a goal of (nan, 1) loaded, and was never reached
        load_graph(REPO / "pipelines/atrv_rotated.yaml", ["sim.params.goal=[.nan, 1.0]"])
    assert [p.field for p in ei.value.problems] == ["params.goal"], ei.value.problems
    assert "NaN is not a number a param can take" in str(ei.value.problems[0])
    with pytest.raises(PipelineError) as ei:  # text: a file name like any other
        load_graph(REPO / "pipelines/atrv_rotated.yaml", ["sim.params.world=nan"])
    assert "file 'nan' not found" in str(ei.value.problems[0]), ei.value.problems


def test_every_mistake_of_one_command_line_is_named_at_once(write_yaml):
    # a malformed --set stopped the load: the bad value of a well-formed one was reported only on
    # the next try
    p = write_yaml("p.yaml", ONE_COUNTER)
    ps = problems(p, ["a.params.count=abc", "ghost.params.x=1", "badformat"])
    assert len(ps) == 3, ps
    assert ps[0].startswith("--set:1:16: node 'a' params.count: Input should be a valid integer"), ps
    assert ps[1].startswith("--set:2:1: override 'ghost.params.x=1': 'ghost' is neither a node"), ps
    assert ps[2] == "--set:3:1: override 'badformat' must look like key.path=value", ps


def test_a_wrong_top_level_value_does_not_hide_the_nodes_problems(write_yaml):
    # an invalid name: stopped the check there; the plugin and param typos came out one fix later
    p = write_yaml("p3.yaml", """
        name: "bad name!"
        executor: lockstepp
        nodes:
          a: {plugin: core.countr}
          b: {plugin: core.relay, params: {gian: 2}, inputs: {twist_in: a/twist}}
        """)
    msgs = problems(p)
    assert [m.split(": ", 1)[0] for m in msgs] == [f"{p}:1:7", f"{p}:2:11", f"{p}:4:15", f"{p}:5:42"], msgs
    assert "name" in msgs[0] and "lockstep" in msgs[1] and "did you mean 'core.counter'" in msgs[2]
    assert "gian" in msgs[3] and "did you mean 'gain'" in msgs[3]


def test_a_robot_profile_error_is_not_followed_by_the_nodes_complaints_about_it():
    # a misspelt profile key resolved the profile to {}, and the motion node then said the profile had
    # no drive limits and no sonar indices: two false errors under the real one
    repo = Path(__file__).resolve().parents[2]
    from nav_core.registry import default_registry

    msgs = problems(repo / "pipelines/atrv_rotated.yaml", ["robot.camera.baselin_m=0.3"], reg=default_registry())
    assert len(msgs) == 1 and "did you mean 'baseline_m'?" in msgs[0], msgs
    # the nodes' file checks still run (a review: they were skipped too, hiding a missing world file)
    msgs = problems(repo / "pipelines/atrv_rotated.yaml", ["sim.params.world=worlds/nope.yaml",
                                                           "robot.camera.baselin_m=0.3"], reg=default_registry())
    assert len(msgs) == 2 and "'worlds/nope.yaml' not found" in msgs[0], msgs
    # a wrong top-level value stands in as its default: the nodes' own checks do not judge it
    for bad, want in (("robot=5", "robot: must be a profile file path"), ("clock.rate_hz=0", "clock.rate_hz")):
        msgs = problems(repo / "pipelines/atrv_rotated.yaml", [bad], reg=default_registry())
        assert msgs and all(want in m for m in msgs), msgs


@pytest.mark.parametrize("value, kind", [("5", "int (got 5)"), ("[a, b]", "list"), ("true", "bool (got True)")])
def test_a_robot_that_is_neither_a_path_nor_a_mapping_is_one_line(write_yaml, value, kind):
    # pydantic reported one line per member of the field's union: "robot.dict[str,any]: Input should be
    # a valid dictionary" and "robot.str: Input should be a valid string", at the same mark
    p = write_yaml("p.yaml", f"""
        name: x
        robot: {value}
        nodes:
          a: {{plugin: core.counter}}
        """)
    msg = one(p)
    assert msg.endswith(f"robot: must be a profile file path or a mapping (profile: path plus overrides), not {kind}")
    line = next(i for i, t in enumerate(p.read_text().splitlines(), 1) if t.startswith("robot:"))
    assert msg.startswith(f"{p}:{line}:"), msg
    assert problems(p, [f"robot={value}"])[0].startswith("--set:1:7: robot: must be")


def test_an_empty_pipeline_and_a_host_without_nodes_are_errors(write_yaml):
    """An audit: `nodes: {}` passed check and ran ("empty pipeline", exit 0), and a misspelt host in
    `--set hosts.robto.listen=...` made a new, empty host (the real one kept its endpoints)."""
    p = write_yaml("p.yaml", """
        name: x
        nodes: {}
        """)
    assert one(p) == f"{p}:2:1: nodes: a pipeline needs at least one node (nodes: is empty)"
    p = write_yaml("h.yaml", """
        name: h
        executor: zenoh
        hosts:
          robot: {listen: ["tcp/127.0.0.1:7447"]}
          laptop: {connect: ["tcp/127.0.0.1:7447"]}
        nodes:
          a: {plugin: core.counter, params: {count: 3}}
          b: {plugin: core.recorder, host: laptop, inputs: {msg: a/twist}}
        """)
    build_graph(load_document(p), registry())  # a: on the first host; b: laptop
    msg = one(p, ['hosts.robto.listen=["tcp/127.0.0.1:1"]'])
    assert msg.startswith("--set:1:1: hosts: host 'robto' has no nodes") and msg.endswith("a typo of 'robot'?"), msg
    msg = one(p, ["b.host=laptp"])
    assert "host 'laptp' is not declared under hosts: (laptop, robot); did you mean 'laptop'?" in msg, msg


def test_a_null_that_removes_nothing_names_the_node(write_yaml):
    """`nodes: {rangs: null}` in an overlay (a typo of a node to remove) gave pydantic's "should be
    a valid dictionary or instance of NodeSpec (got None)"."""
    write_yaml("base.yaml", """
        name: b
        nodes:
          ticks: {plugin: core.counter, params: {count: 3}}
          ranges: {plugin: core.recorder, inputs: {msg: ticks/twist}}
        """)
    p = write_yaml("p.yaml", """
        include: [base.yaml]
        name: p
        nodes:
          rangs: null
        """)
    assert one(p) == (f"{p}:4:10: nodes.rangs: null removes a node of an included file, but there is no node "
                      "'rangs' to remove; did you mean 'ranges'?")


@pytest.mark.parametrize("text, kind", [
    ("name: bot\ncamera: {rig: mono}\ndrive: {max_v: 1.0}\n", "this is a robot profile, not a pipeline"),
    ("name: w\narena: {length_m: 5}\nboxes: []\n", "this is a simulator world, not a pipeline"),
    ("nodes:\n  sim: null\n  cam: {plugin: core.counter}\n", "this is an overlay (no name:, nodes removed with null)"),
    # a params fragment (pipelines/params/atrv_colour_bounds.yaml) said name: and plugin: field required
    ("nodes:\n  threshold:\n    params: {ycbcr_red_cb_min: 130}\n", "this is a part of a pipeline (no name:, and "
     "its nodes only set the params or inputs of nodes another file defines), not a pipeline: a pipeline includes it"),
])
def test_a_file_that_is_not_a_pipeline_says_what_it_is(write_yaml, text, kind):
    """`navflow check` of a robot profile listed `nodes: field required`, `camera: unknown field (did you
    mean 'name'?)`, ...; of an overlay, `name: field required` and one line per removal."""
    p = write_yaml("f.yaml", text)
    msg = one(p)
    assert msg.startswith(f"{p}:1:1: {kind}"), msg


def test_problems_come_in_line_order_and_a_profile_value_where_it_is_set(write_yaml):
    """An audit: check listed 6:11, 5:18, 3:65 (pydantic's order, then the graph's), and a range node's
    refusal of `--set robot.camera.rig=mono` was reported at the node in the shipped base file."""
    p = write_yaml("misc.yaml", """
        name: misc
        bogus_field: 1
        executor: fast
        clock: {rate_hz: -5}
        nodes:
          ticks: {plugin: core.counter, params: {count: 3, width: 32, height: 24}}
          relay: {plugin: core.relay, inputs: {twist_in: ticks/frame}}
        """)
    lines = [(int(m.group(1)), int(m.group(2))) for m in
             (re.match(rf"{re.escape(str(p))}:(\d+):(\d+): ", x) for x in problems(p)) if m]
    assert len(lines) == 4 and lines == sorted(lines), problems(p)
    from nav_core.graph import load_graph

    with pytest.raises(PipelineError) as ei:
        load_graph("pipelines/atrv_rotated.yaml", ["robot.camera.rig=mono"])
    assert [str(x) for x in ei.value.problems] == [
        "--set:1:18: node 'range' robot.camera.rig: camera rig 'mono' (the robot profile's camera.rig) has no "
        "stereo range; expected parallel or toed_in (use stereo.monocular for a single camera)"]


def test_yaml_merge_keys_and_x_anchors(write_yaml):
    """An audit: a YAML merge key (`<<: *defaults`) was reported as an unknown field '<<'. Merge keys
    work as in YAML 1.1 (the mapping's own keys win), and top-level `x-` keys hold the anchors."""
    p = write_yaml("m.yaml", """
        name: m
        x-slow: &slow {count: 3, rate_hz: 5, width: 0}
        nodes:
          a: {plugin: core.counter, params: {<<: *slow, count: 4}}
          b: {plugin: core.counter, params: {<<: [*slow], rate_hz: 7}}
        """)
    g = build_graph(load_document(p), registry())
    assert (g.nodes["a"].params.count, g.nodes["a"].params.rate_hz) == (4, 5)
    assert (g.nodes["b"].params.count, g.nodes["b"].params.rate_hz) == (3, 7)
    p = write_yaml("bad.yaml", """
        name: m
        x-n: &n 3
        nodes:
          a: {plugin: core.counter, params: {<<: *n}}
        """)
    assert one(p) == (f"{p}:4:38: a merge key (<<) takes a mapping (an anchored one, *name) or a list of them")
    p = write_yaml("unit.yaml", """
        name: u
        robot: {profile: robots/atrv_mini.yaml, camera: {hfov_rad: "190 deg"}}
        nodes:
          a: {plugin: core.counter}
        """)
    (p.parent / "robots").mkdir()
    (p.parent / "robots" / "atrv_mini.yaml").write_text(Path("pipelines/robots/atrv_mini.yaml").read_text())
    assert one(p).endswith("robot.camera.hfov_rad: Input should be less than 3.141592653589793 "
                           "(got '190 deg' = 3.31613)"), one(p)


def test_merged_keys_come_first_and_keep_their_own_lines(write_yaml):
    """A review: merged keys were appended after the mapping's own (PyYAML and YAML 1.1 put them
    first), which moved the nodes without a host to another machine (the first declared host takes
    them); and they lost their marks, so an error pointed at the anchor's `&` and a relative path
    merged in an included file resolved from the including file's folder."""
    p = write_yaml("h.yaml", """
        name: h
        x-lab: &lab
          robot: {listen: ["tcp/127.0.0.1:7447"]}
        executor: zenoh
        hosts:
          <<: *lab
          laptop: {connect: ["tcp/127.0.0.1:7447"]}
        nodes:
          ticks: {plugin: core.counter, params: {count: 3}}
          rec: {plugin: core.recorder, host: laptop, inputs: {msg: ticks/twist}}
        """)
    g = build_graph(load_document(p), registry())
    assert list(g.spec.hosts) == ["robot", "laptop"]
    p = write_yaml("e.yaml", """
        name: e
        x-p: &p
          count: -5
        nodes:
          a: {plugin: core.counter, params: {<<: *p}}
        """)
    assert one(p).startswith(f"{p}:3:10: node 'a' params.count: ")
    # a path merged in an included file is relative to that file, as one written out there
    write_yaml("base/worlds/w.yaml", "name: w\narena: {length_m: 4, width_m: 4}\n")  # (a world needs its room)
    write_yaml("base/b.yaml", """
        name: b
        clock: {rate_hz: 20}
        x-sim: &sim {world: worlds/w.yaml, max_time_s: 1}
        nodes:
          sim: {plugin: sim.mujoco, params: {<<: *sim}}
        """)
    top = write_yaml("top/t.yaml", """
        include: [../base/b.yaml]
        name: t
        robot: ../robots/atrv_mini.yaml
        """)
    write_yaml("robots/atrv_mini.yaml", Path("pipelines/robots/atrv_mini.yaml").read_text())
    from nav_core.registry import default_registry

    build_graph(load_document(top), default_registry())


def test_merge_keys_match_pyyaml_and_report_each_problem_once():
    """A second review: a key of its own that overrides a merged one moved to the end (PyYAML keeps
    its place: with hosts, the first host changed), problems of an inline merged mapping were dropped,
    and an anchor merged twice would report its problems once per merge."""
    import yaml

    from nav_core.loader import parse_yaml

    for text in ("a: &l {robot: 1, laptop: 2}\nh: {<<: *l, robot: 9}\n", "x: {<<: {a: 1, b: 2, c: 3}, a: 9}\n",
                 "x:\n  <<: [{a: 1}, {a: 2, b: 3}]\n  c: 4\n"):
        data, _ = parse_yaml(text, "f")
        want = yaml.safe_load(text)
        assert data == want and [list(v) for v in data.values()] == [list(v) for v in want.values()], text
    with pytest.raises(PipelineError) as ei:
        parse_yaml("x:\n  <<: {k: 1, k: 2}\n  y: 1\n", "f")
    assert [str(p) for p in ei.value.problems] == ["f:2:14: duplicate key 'k'"]
    with pytest.raises(PipelineError) as ei:
        parse_yaml("a: &p {k: 1, k: 2}\nb: {<<: *p}\nc: {<<: *p}\n", "f")
    assert [str(p) for p in ei.value.problems] == ["f:1:14: duplicate key 'k'"]


def test_a_required_input_removed_by_set_is_reported_at_the_set():
    """An audit: `--set threshold.inputs.stereo=null` was reported at the threshold node in the
    shipped base file, which the user never touched."""
    from nav_core.graph import load_graph

    with pytest.raises(PipelineError) as ei:
        load_graph("pipelines/atrv_rotated.yaml", ["threshold.params.h=100", "threshold.inputs.stereo=null"])
    assert [str(p) for p in ei.value.problems] == [
        "--set:2:1: node 'threshold' inputs.stereo: required input 'stereo' (StereoPair) is not connected "
        "(removed by this --set)"]
