"""Shared test setup: headless rendering, and helpers to write pipeline YAML into a temp dir."""

import os
import textwrap
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

REPO = Path(__file__).resolve().parents[1]
OPENCV_DATA = Path("/usr/share/doc/opencv-doc/examples/data")


@pytest.fixture
def write_yaml(tmp_path):
    """write_yaml("name.yaml", text) -> Path, with the text dedented."""

    def _write(name: str, text: str) -> Path:
        p = tmp_path / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(textwrap.dedent(text).lstrip("\n"))
        return p

    return _write
