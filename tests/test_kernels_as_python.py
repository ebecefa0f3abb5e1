"""The kernel tests again with NUMBA_DISABLE_JIT=1, so every kernel body also runs as plain Python
(stumpy's coverage trick, STYLE.md): a kernel that only works compiled, or a test that only passes
because of numba's typing, fails here."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
KERNEL_TESTS = ["test_threshold.py", "test_gauss.py", "test_moravec.py", "test_correspond.py", "test_range.py",
                "test_monocular.py", "test_fuzzy.py", "test_atrv_motion.py"]


@pytest.mark.slow
def test_kernel_tests_pass_without_jit():
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    files = [str(REPO / "tests" / "plugins" / f) for f in KERNEL_TESTS]
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *files], cwd=REPO, env=env,
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert " passed" in r.stdout
