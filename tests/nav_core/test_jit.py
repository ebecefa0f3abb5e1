"""nav_core.jit: numba is imported on a kernel's first call; kernels calling kernels still compile."""

import subprocess
import sys
from pathlib import Path

import numpy as np

from nav_core.jit import LazyKernel, njit

REPO = Path(__file__).resolve().parents[2]


@njit(cache=False)
def _inner(x):
    return 2 * x


@njit(cache=False)
def _outer(a):
    s = 0
    for v in a:
        s += _inner(v)  # a lazy kernel called from a kernel: resolved to a dispatcher first
    return s


def test_kernels_calling_kernels_give_numba_results():
    assert isinstance(globals()["_outer"], LazyKernel)  # nothing compiled at import
    assert _outer(np.arange(5)) == 20
    assert not isinstance(globals()["_inner"], LazyKernel)  # the module global became the dispatcher


def test_importing_a_plugin_does_not_import_numba_until_a_kernel_runs():
    code = ("import sys; import plugins.stereo.correspond as c; a = 'numba' in sys.modules; c.warmup();"
            "print(a, 'numba' in sys.modules, type(c._ccorr_map).__module__.split('.')[0])")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["False", "True", "numba"]
