"""``njit`` that imports numba on a kernel's first call, not when its module is imported.

Plugin modules declare kernels exactly as with numba::

    from nav_core.jit import njit

    @njit(cache=True)
    def _kernel(a, out): ...

so importing a plugin (what ``navflow check``, ``describe`` and ``plugins`` do) costs no numba
import (~0.15-0.5 s). On the first call of any lazy kernel, numba is imported and every lazy kernel
reachable from it — in its own module's globals and, recursively, in those of the kernels it
calls — is replaced in those globals by the real numba dispatcher, so kernels calling kernels
compile exactly as with ``numba.njit`` and ``cache=True`` caching is unchanged (the dispatcher is
made from the same function object). Later calls through a name bound to the lazy object (e.g.
``from mod import _kernel``) forward to the dispatcher.

Start time: numba's first kernel load imports ``numba.np.arraymath``, which checks that a BLAS
exists by importing ``scipy.linalg`` (0.13-0.2 s here, a sixth of a warm start) although no navflow
kernel calls BLAS. :func:`_quick_blas_check` makes that one check find scipy's ``cython_blas``
module without importing it; numba's own ``ensure_blas`` is restored right after, so a kernel that
does use ``np.dot`` or ``np.linalg`` still imports and checks scipy exactly as numba does.
"""

from __future__ import annotations

import functools
import importlib.util
import sys
from importlib.machinery import EXTENSION_SUFFIXES
import threading
from pathlib import Path
from typing import Any, Callable

_LOCK = threading.RLock()  # two threads calling their first kernel at once resolve once


class LazyKernel:
    """A numba kernel made on first use (see the module docstring)."""

    def __init__(self, fn: Callable, options: dict[str, Any]):
        self.py_func = fn
        self.options = options
        self._dispatcher: Any = None
        functools.update_wrapper(self, fn)

    @property
    def dispatcher(self) -> Any:
        """The numba dispatcher (imports numba and resolves reachable lazy kernels once)."""
        if self._dispatcher is None:
            with _LOCK:
                if self._dispatcher is None:
                    _resolve(self, set())
        return self._dispatcher

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self.dispatcher(*args, **kwargs)

    def __repr__(self) -> str:
        state = "compiled" if self._dispatcher is not None else "lazy"
        return f"<{state} kernel {self.py_func.__module__}.{self.py_func.__qualname__}>"


def _scipy_has_cython_blas() -> bool:
    """Whether ``scipy.linalg.cython_blas`` can be imported, judged from the files (no import)."""
    spec = importlib.util.find_spec("scipy")
    for loc in (spec.submodule_search_locations or ()) if spec is not None else ():
        # the compiled module itself (a left-over cython_blas.pxd alone does not import)
        if any(Path(loc, "linalg", "cython_blas" + suffix).is_file() for suffix in EXTENSION_SUFFIXES):
            return True
    return False


def _quick_blas_check() -> None:
    """Import ``numba.np.arraymath`` with its import-time BLAS probe answered from the file system.

    Numba computes ``arraymath._HAVE_BLAS`` once, at import, by calling ``ensure_blas()``; the
    probe here gives the same answer (scipy's ``cython_blas`` present or not) without importing
    scipy.linalg. Numba's function is put back in both modules before anything else runs.
    """
    if "numba.np.arraymath" in sys.modules:
        return
    import numba.np.linalg as nl

    real = nl.ensure_blas

    def probe() -> None:
        if not _scipy_has_cython_blas():
            raise ImportError("scipy 0.16+ is required for linear algebra")

    nl.ensure_blas = probe
    try:
        import numba.np.arraymath as am
    finally:
        nl.ensure_blas = real
    am.ensure_blas = real


def _resolve(kernel: LazyKernel, seen: set[int]) -> None:
    import numba

    _quick_blas_check()

    if id(kernel) in seen:
        return
    seen.add(id(kernel))
    if kernel._dispatcher is None:
        kernel._dispatcher = numba.njit(**kernel.options)(kernel.py_func)
    g = kernel.py_func.__globals__
    for name, val in list(g.items()):
        if isinstance(val, LazyKernel):
            _resolve(val, seen)
            g[name] = val._dispatcher


def njit(fn: Callable | None = None, **options: Any) -> Any:
    """Drop-in for ``numba.njit`` (``@njit``, ``@njit(cache=True, ...)``), resolved lazily."""
    if fn is not None and callable(fn):
        return LazyKernel(fn, options)
    return lambda f: LazyKernel(f, options)
