"""World and robot-profile files (read by the simulator at setup): every error is one line naming file:line."""

from pathlib import Path

import pytest

from schemas.robot import RobotProfile, World, load_model_file

REPO = Path(__file__).resolve().parents[2]


def _line(path: Path, text: str) -> int:
    return next(i for i, t in enumerate(path.read_text().splitlines(), 1) if text in t)


def test_a_world_value_error_is_one_line_with_the_file_and_line(tmp_path):
    # it was pydantic's block: '1 validation error for World', the field, the message with
    # [type=literal_error, input_value=...], 'For further information visit https://...', over four lines,
    # with the file but no line
    good = (REPO / "pipelines/worlds/atrv_two_obstacles.yaml").read_text()
    assert "preset: type_i," in good and 'yaw_rad: "3 deg"' in good
    p = tmp_path / "w.yaml"
    p.write_text(good.replace("preset: type_i,", "preset: type_x,").replace('yaw_rad: "3 deg"', 'yaw_rad: "3 degg"'))
    with pytest.raises(ValueError) as ei:
        load_model_file(p, World, "world")
    msg = str(ei.value)
    assert "\n" not in msg and "errors.pydantic.dev" not in msg, msg
    # in line order (variation: comes before boxes: in the file), each at its own line
    yaw, preset = _line(p, '3 degg'), _line(p, 'type_x')
    assert yaw < preset
    assert msg.startswith(f"world {p}:{yaw}:") and "variation.yaw_rad" in msg, msg
    assert f"; {p}:{preset}:" in msg and "boxes.0.preset" in msg and "'type_x'" in msg, msg


def test_a_model_file_that_is_not_utf8_names_the_file(tmp_path):
    # it was a bare UnicodeDecodeError ("'utf-8' codec can't decode byte 0xff in position 6"), no file named
    p = tmp_path / "r.yaml"
    p.write_bytes(b"name: \xff\xfe\n")
    with pytest.raises(ValueError) as ei:
        load_model_file(p, RobotProfile, "robot profile")
    assert str(ei.value).startswith(f"robot profile {p}: ") and "UTF-8" in str(ei.value), str(ei.value)


def test_a_duplicate_key_in_a_world_file_is_an_error_with_its_line(tmp_path):
    # a world file was read with yaml.safe_load, which keeps the last of two equal keys silently
    # (a second 'start:' replaced the first); world files are now read as pipelines are
    p = tmp_path / "w.yaml"
    good = (REPO / "pipelines/worlds/atrv_two_obstacles.yaml").read_text()
    assert "\nstart: [0.0, 0.0, 0.0]" in good
    p.write_text(good.replace("\nstart: [0.0, 0.0, 0.0]", "\nstart: [0.0, 0.0, 0.0]\nstart: [1.0, 0.0, 0.0]", 1))
    with pytest.raises(ValueError) as ei:
        load_model_file(p, World, "world")
    line = [i for i, t in enumerate(p.read_text().splitlines(), 1) if t.startswith("start:")][1]
    assert str(ei.value) == f"world {p}:{line}:1: duplicate key 'start'", str(ei.value)


def test_exponent_notation_without_a_dot_is_a_number_in_world_files_and_pipelines(tmp_path):
    """An audit: YAML 1.1 reads `1e1` as a string, so `arena: {length_m: 1e1}` was refused as "expected
    a length such as 0.45" while `clock.rate_hz: 1e300` passed (pydantic converted the string): every
    file navflow reads, and a --set value, now read `1e1` and `2E-3` as numbers (YAML 1.2, JSON)."""
    from nav_core.graph import load_graph
    from nav_core.loader import parse_yaml

    p = tmp_path / "w.yaml"
    p.write_text("name: e\narena: {length_m: 1e1, width_m: 6E0, wall_thickness_m: 5e-2}\nstart: [-2e0, 0, 0]\n")
    w = load_model_file(p, World, "world")
    assert (w.arena.length_m, w.arena.width_m, w.arena.wall_thickness_m, w.start[0]) == (10.0, 6.0, 0.05, -2.0)
    data, _ = parse_yaml("a: 2E-3\nb: +1e3\nc: 1\nd: 1e\ne: e5\nf: 0x1F\n", "x.yaml")
    assert data == {"a": 0.002, "b": 1000.0, "c": 1, "d": "1e", "e": "e5", "f": 31}
    g = load_graph(REPO / "pipelines/atrv_rotated.yaml", ["clock.rate_hz=2e1", "sim.params.max_time_s=5e0"])
    assert g.spec.clock.rate_hz == 20.0 and g.nodes["sim"].params.max_time_s == 5.0
