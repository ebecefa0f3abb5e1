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
