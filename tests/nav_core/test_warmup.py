"""``navflow warmup`` on worker processes: every module's kernels end up in the cache, failures are
named, and a worker that dies fails only its own module."""

from __future__ import annotations

import subprocess
import sys
import textwrap

from nav_core import warmup

KERNEL_MODULE = '''
from nav_core.jit import njit
import numpy as np


@njit(cache=True)
def _scale_{i}(a, k):
    out = np.empty_like(a)
    for j in range(a.shape[0]):
        out[j] = a[j] * k + {i}
    return out


def warmup():
    _scale_{i}(np.arange(4.0), 2.0)
'''


def _modules(tmp_path, monkeypatch, n: int) -> list[str]:
    pkg = tmp_path / "wu_pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    for i in range(n):
        (pkg / f"k{i}.py").write_text(KERNEL_MODULE.format(i=i))
    (pkg / "broken.py").write_text("def warmup():\n    raise ValueError('no camera model')\n")
    (pkg / "dies.py").write_text("import os\n\ndef warmup():\n    print(\"ok wu_pkg.dies 1.0 (a line that only looks like a reply)\")\n    os._exit(3)\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))  # the workers import them too
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    return [f"wu_pkg.k{i}" for i in range(n)]


def test_workers_fill_the_cache_and_name_what_failed(tmp_path, monkeypatch):
    mods = _modules(tmp_path, monkeypatch, 3)
    got: list[tuple[str, bool, str]] = []
    bad = warmup.parallel([*mods, "wu_pkg.broken", "wu_pkg.dies"], 2, lambda m, ok, t: got.append((m, ok, t)))
    assert sorted(bad) == ["wu_pkg.broken", "wu_pkg.dies"]
    result = {m: (ok, t) for m, ok, t in got}
    assert set(result) == {*mods, "wu_pkg.broken", "wu_pkg.dies"}  # every module reported once
    assert all(result[m][0] and float(result[m][1]) > 0 for m in mods)
    assert result["wu_pkg.broken"] == (False, "ValueError: no camera model")
    assert result["wu_pkg.dies"] == (False, "worker exited with code 3")
    # a fresh process (independent of the check pass) loads every kernel without compiling one
    code = textwrap.dedent(f"""
        import numba.core.event as ev
        from nav_core import warmup
        with ev.install_recorder("numba:compile") as rec:
            for m in {mods!r}:
                warmup.warm_one(m)
        print(sum(e.is_start for _, e in rec.buffer))
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "0"


def test_check_names_what_the_cache_lacked(tmp_path, monkeypatch):
    mods = _modules(tmp_path, monkeypatch, 2)
    assert warmup.check(mods) == ["wu_pkg.k0._scale_0", "wu_pkg.k1._scale_1"]  # nothing cached yet
    assert warmup.check(mods) == []  # loaded in this process now


def test_warmup_jobs_must_be_positive():
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "warmup", "--jobs", "0"], capture_output=True, text=True)
    assert r.returncode == 2 and "--jobs: must be > 0" in r.stderr
