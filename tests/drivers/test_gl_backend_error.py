"""A GL backend that cannot load gives one actionable line naming the packages, and exit 1."""

import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_unusable_gl_backend_names_what_to_install():
    env = dict(os.environ, MUJOCO_GL="no_such_backend")
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "run", "pipelines/atrv_rotated.yaml", "--frames", "2"],
                       cwd=REPO, env=env, capture_output=True, text=True)
    assert r.returncode == 1
    line = r.stderr.strip().splitlines()[-1]
    # found when the node sets up (the GL context opens there), before the first tick
    assert "node 'sim' failed in setup" in line and "MUJOCO_GL=no_such_backend" in line
    assert "apt-get install libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1" in line
