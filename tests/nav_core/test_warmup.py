"""``navflow warmup`` on worker processes: every module's kernels end up in the cache, failures are
named, and a worker that dies fails only its own module."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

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


SPECIAL_MODULES = {
    # a message with a carriage return (text-mode pipes end lines there too)
    "broken": "def warmup():\n    raise ValueError('no camera\\rmodel')\n",
    # a worker that dies, after writing a fake reply to fd 1 from below Python's sys.stdout
    "dies": "import os\n\ndef warmup():\n    os.write(1, b'ok {pkg}.dies 1.0 (only looks like a reply)\\n')\n    os._exit(3)\n",
    # a module that reads stdin (the worker's command pipe, were it not moved out of the way)
    "reads": "import sys\n\ndef warmup():\n    assert sys.stdin.readline() == ''\n",
}


def _modules(tmp_path, monkeypatch, n: int) -> tuple[str, list[str]]:
    pkg_name = f"wu_{tmp_path.name}"  # one package per test: sys.modules keeps what a test imported
    pkg = tmp_path / pkg_name
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    for i in range(n):
        (pkg / f"k{i}.py").write_text(KERNEL_MODULE.format(i=i))
    for name, src in SPECIAL_MODULES.items():
        (pkg / f"{name}.py").write_text(src.format(pkg=pkg_name))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", str(tmp_path))  # the workers import them too
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    return pkg_name, [f"{pkg_name}.k{i}" for i in range(n)]


def test_workers_fill_the_cache_and_name_what_failed(tmp_path, monkeypatch):
    pkg, mods = _modules(tmp_path, monkeypatch, 3)
    got: list[tuple[str, bool, str]] = []
    # the dying module first, on one of two workers: the modules queued behind it get a new worker
    order = [f"{pkg}.dies", *mods, f"{pkg}.broken", f"{pkg}.reads"]
    bad = warmup.parallel(order, 2, lambda m, ok, t: got.append((m, ok, t)))
    assert sorted(bad) == [f"{pkg}.broken", f"{pkg}.dies"]
    result = {m: (ok, t) for m, ok, t in got}
    assert sorted(result) == sorted(order) and len(got) == len(order)  # every module reported once
    assert all(result[m][0] and float(result[m][1]) > 0 for m in mods)  # compiled: takes a while
    assert result[f"{pkg}.reads"][0]  # it read EOF, not the next command
    assert result[f"{pkg}.broken"] == (False, "ValueError: no camera model")
    assert result[f"{pkg}.dies"] == (False, "worker exited with code 3")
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


def test_check_names_what_the_cache_lacked_and_what_failed(tmp_path, monkeypatch):
    pkg, mods = _modules(tmp_path, monkeypatch, 2)
    assert warmup.check([*mods, f"{pkg}.broken"]) == (
        [f"{pkg}.k0._scale_0", f"{pkg}.k1._scale_1"], {f"{pkg}.broken": "ValueError: no camera model"})
    assert warmup.check(mods) == ([], {})  # loaded in this process now


def test_warmup_jobs_must_be_positive():
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "warmup", "--jobs", "0"], capture_output=True, text=True)
    assert r.returncode == 2 and "--jobs: must be > 0" in r.stderr


def test_warmup_of_pipelines_takes_only_their_plugins_modules():
    from pathlib import Path

    from nav_core.graph import load_graph

    repo = Path(__file__).resolve().parents[2]
    rotated = warmup.modules_of([load_graph(repo / "pipelines/atrv_rotated.yaml")])
    mono = warmup.modules_of([load_graph(repo / "pipelines/atrv_monocular.yaml")])
    assert "plugins.stereo.correspond" in rotated and "plugins.stereo.monocular" not in rotated
    assert "plugins.stereo.monocular" in mono and "plugins.stereo.correspond" not in mono
    assert set(rotated) | set(mono) <= set(warmup.modules())  # never a module without kernels
    both = warmup.modules_of([load_graph(repo / "pipelines/atrv_rotated.yaml"),
                              load_graph(repo / "pipelines/atrv_monocular.yaml")])
    assert set(both) == set(rotated) | set(mono)
    # a pipeline without kernels compiles nothing (and says so); a bad one is named, exit 2
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "warmup", "pipelines/examples/counter.yaml"],
                       cwd=repo, capture_output=True, text=True)
    assert r.returncode == 0 and "no kernels to compile" in r.stdout and "warm-up done" in r.stdout, r.stderr
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "warmup", "pipelines/nosuch.yaml"],
                       cwd=repo, capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.strip() == "pipeline file 'pipelines/nosuch.yaml' not found", r.stderr


@pytest.mark.slow
def test_a_run_after_warming_its_pipeline_compiles_nothing(tmp_path):
    """`navflow warmup PIPELINE` must cover every kernel the run calls: combine: auto's column-gap
    kernel was reached by no module's warmup(), so the first run after a warm-up still compiled it
    (its first range late by the compile time). Counted by the cache's index files."""
    import os
    from pathlib import Path

    repo = Path(__file__).resolve().parents[2]
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), MUJOCO_GL=os.environ.get("MUJOCO_GL", "egl"))
    cli = [sys.executable, "-m", "nav_core.cli"]
    r = subprocess.run([*cli, "warmup", "--jobs", "1", "pipelines/atrv_rotated.yaml", "pipelines/atrv_monocular.yaml"],
                       cwd=repo, env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    before = sorted(p.name for p in (tmp_path / "cache").rglob("*.nbi"))
    for pipeline in ("atrv_rotated", "atrv_monocular"):
        r = subprocess.run([*cli, "run", f"pipelines/{pipeline}.yaml", "--frames", "30"], cwd=repo, env=env,
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
    after = sorted(p.name for p in (tmp_path / "cache").rglob("*.nbi"))
    assert after == before, sorted(set(after) - set(before))
