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


def _all_kernels():
    """Every kernel defined in navflow's packages, {"module.name": python function}, whatever its
    state: a LazyKernel not called yet, or the numba dispatcher that replaced it in its module's
    globals once some kernel of the module ran (earlier in the session: another test, a warmup)."""
    import importlib
    import pkgutil

    import drivers
    import nav_core
    import plugins
    import schemas

    numba = sys.modules.get("numba")  # no dispatcher can exist before numba is imported
    dispatcher = numba.core.dispatcher.Dispatcher if numba is not None else ()
    found = {}
    for pkg in (plugins, drivers, nav_core, schemas):
        for info in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + "."):
            mod = importlib.import_module(info.name)
            for name, k in vars(mod).items():
                if isinstance(k, LazyKernel) or (dispatcher and isinstance(k, dispatcher)):
                    if k.py_func.__module__ == mod.__name__:  # defined here, not imported from elsewhere
                        found[f"{mod.__name__}.{name}"] = k.py_func
    return found


def _njit_defs_in_source():
    """Independent count: every ``@njit``-decorated ``def`` in the packages' source files."""
    import re

    out = set()
    for top in ("plugins", "drivers", "nav_core", "schemas"):
        for f in sorted((REPO / top).rglob("*.py")):
            mod = ".".join(f.relative_to(REPO).with_suffix("").parts)
            for m in re.finditer(r"^@njit\b[^\n]*\n(?:@[^\n]*\n)*def (\w+)", f.read_text(), re.M):
                out.add(f"{mod}.{m.group(1)}")
    return out


def test_no_kernel_reads_a_module_constant():
    """STYLE: kernels take every threshold as an argument and never read module globals (numba
    freezes a global's value into the compiled, cached code: changing the module constant later
    silently keeps the old value in every cached kernel). Functions, modules and types are fine.

    Every kernel is inspected, compiled or not: a kernel that ran earlier in the session is a
    numba dispatcher in its module by now (it used to be skipped, so the check depended on the
    order of the tests)."""
    import plugins.fuzzy.mamdani as mamdani

    mamdani.membership(np.linspace(0, 1, 5), (0.0, 0.2, 0.4, 0.6))  # some kernels are dispatchers now
    assert not isinstance(vars(mamdani)["_trap"], LazyKernel)
    kernels = _all_kernels()
    assert set(kernels) == _njit_defs_in_source() and len(kernels) > 30
    constants = []
    for qual, fn in sorted(kernels.items()):
        g = fn.__globals__
        for ref in fn.__code__.co_names:
            v = g.get(ref)
            if isinstance(v, (int, float, str, tuple, list, dict, np.ndarray, np.generic)):
                constants.append(f"{qual} reads {ref} = {v!r}")
    assert constants == [], constants
