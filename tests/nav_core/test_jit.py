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


def test_first_kernel_skips_numbas_scipy_import_but_blas_kernels_still_work():
    # numba's import-time BLAS probe imports scipy.linalg (0.13-0.2 s); nav_core.jit answers it from
    # the files. The answer must equal numba's own, and a kernel using np.dot must still compile.
    code = ("import sys; from plugins.stereo.correspond import warmup; warmup();"
            "lin = 'scipy.linalg' in sys.modules;"
            "import numba.np.arraymath as am, numba.np.linalg as nl, numpy as np, numba;"
            "real = am.ensure_blas is nl.ensure_blas and nl.ensure_blas.__module__ == 'numba.np.linalg';"
            "d = numba.njit(lambda a, b: np.dot(a, b))(np.ones(3), np.arange(3.0));"
            "nl.ensure_blas(); print(lin, am._HAVE_BLAS, real, d, 'scipy.linalg' in sys.modules)")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["False", "True", "True", "3.0", "True"]


def test_blas_probe_reports_a_missing_scipy(monkeypatch):
    import importlib.util

    from nav_core import jit

    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None)
    assert jit._scipy_has_cython_blas() is False


def test_blas_probe_wants_the_compiled_module_not_a_left_over_pxd(tmp_path, monkeypatch):
    import importlib.machinery
    import importlib.util

    from nav_core import jit

    (tmp_path / "linalg").mkdir()
    (tmp_path / "linalg" / "cython_blas.pxd").write_text("")
    spec = importlib.machinery.ModuleSpec("scipy", None, is_package=True)
    spec.submodule_search_locations = [str(tmp_path)]
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: spec)
    assert jit._scipy_has_cython_blas() is False
    (tmp_path / "linalg" / ("cython_blas" + importlib.machinery.EXTENSION_SUFFIXES[0])).write_bytes(b"")
    assert jit._scipy_has_cython_blas() is True


def test_no_kernel_reads_a_module_constant():
    """STYLE: kernels take every threshold as an argument and never read module globals (numba
    freezes a global's value into the compiled, cached code: changing the module constant later
    silently keeps the old value in every cached kernel). Functions, modules and types are fine."""
    import importlib
    import pkgutil

    import numpy as np

    import plugins
    from nav_core.jit import LazyKernel

    kernels, constants = 0, []
    for info in pkgutil.walk_packages(plugins.__path__, "plugins."):
        mod = importlib.import_module(info.name)
        for name, k in vars(mod).items():
            if not (isinstance(k, LazyKernel) and k.py_func.__module__ == mod.__name__):
                continue
            kernels += 1
            g = k.py_func.__globals__
            for ref in k.py_func.__code__.co_names:
                v = g.get(ref)
                if isinstance(v, (int, float, str, tuple, list, dict, np.ndarray, np.generic)):
                    constants.append(f"{mod.__name__}.{name} reads {ref} = {v!r}")
    assert kernels > 30 and constants == [], constants
