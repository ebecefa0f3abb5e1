"""What a normal (non-editable) install gets: the wheel built from this checkout."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_the_wheel_ships_the_pipelines_their_profiles_worlds_and_package_data(tmp_path):
    # `navflow reproduce atrv` from a pip-installed navflow failed: "pipeline file
    # '.../site-packages/pipelines/studies/atrv_range_rotated.yaml' not found" (pipelines/ was not
    # in the wheel), and no robot profile or world could be used without a checkout
    src = tmp_path / "src"  # the tracked files as they are now: pip builds in-tree (build/, egg-info)
    files = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True).stdout
    for rel in filter(None, files.decode().split("\0")):
        if (REPO / rel).is_file():
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / rel, src / rel)
    r = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(src), "-w", str(tmp_path)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    (whl,) = tmp_path.glob("navflow-*.whl")
    names = set(zipfile.ZipFile(whl).namelist())
    shipped = {p.relative_to(REPO).as_posix() for p in (REPO / "pipelines").rglob("*.yaml")}
    assert shipped and shipped <= names, sorted(shipped - names)
    for data in ("schemas/pipeline.schema.json", "plugins/navigation/goal_controller.yaml", "nav_core/cli.py"):
        assert data in names
    assert not any(n.startswith(("tests/", "benchmarks/")) for n in names)
