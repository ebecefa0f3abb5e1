"""``navflow warmup [PIPELINE ...]``: compile every plugin module's numba kernels into the cache, on
every core (with pipelines: only the modules of their nodes' plugins).

Each plugin module with kernels has a ``warmup()`` function that calls them once on tiny inputs.
Compiling is one core's work per process (numba holds a global compiler lock and the GIL), so
``jobs`` worker processes (``python -m nav_core.warmup``) share the modules: the parent writes one
module name per line to a free worker's stdin and reads back one line per module,
``ok <module> <seconds>`` or ``fail <module> <error>`` (plain text: nothing is pickled). The
largest modules go first (kernel count), so the last one to finish is a small one.

Two processes that compile the same shared kernel (a module's kernels calling another module's)
both write its cache entry; numba writes each file atomically, but the index of one function is
rewritten whole, so one signature may be lost. The parent therefore loads every module once more
in-process (:func:`check`): everything then comes from the cache, and whatever does not is
compiled there and named in the summary line, so a finished warm-up always leaves a complete cache.
"""

from __future__ import annotations

import importlib
import os
import selectors
import subprocess
import sys
import time
from typing import Callable


def modules() -> list[str]:
    """The modules of the registered plugins that have a ``warmup()`` (importing them costs no numba)."""
    from nav_core.registry import default_registry

    out: list[str] = []
    for rec in default_registry().all_records():
        mod = rec.cls.__module__ if rec.ok else None
        if mod is not None and mod not in out and callable(getattr(importlib.import_module(mod), "warmup", None)):
            out.append(mod)
    return out


def modules_of(graphs) -> list[str]:
    """The :func:`modules` that the nodes of ``graphs`` (validated pipelines) use, in that order."""
    used = {node.cls.__module__ for g in graphs for node in g.nodes.values()}
    return [m for m in modules() if m in used]


def _kernel_count(mod: str) -> int:
    from nav_core.jit import LazyKernel

    return sum(isinstance(v, LazyKernel) for v in vars(importlib.import_module(mod)).values())


def warm_one(mod: str) -> float:
    """Import ``mod`` and run its ``warmup()``; returns the seconds it took."""
    t0 = time.perf_counter()
    importlib.import_module(mod).warmup()
    return time.perf_counter() - t0


def serve() -> None:
    """Worker: warm each module named on the command pipe (fd 0), one reply line each, until it
    closes. The protocol has both pipes to itself: a module's output (Python or C) goes to stderr,
    and a module that reads stdin reads /dev/null instead of the next command."""
    commands = os.fdopen(os.dup(0), "r", newline="\n")
    reply = os.fdopen(os.dup(1), "w", buffering=1)
    devnull = os.open(os.devnull, os.O_RDONLY)
    os.dup2(devnull, 0)
    os.close(devnull)
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    for line in commands:
        mod = line.strip()
        if not mod:
            continue
        try:
            dt = warm_one(mod)
        except Exception as e:  # noqa: BLE001  reported by the parent, which counts the failure
            text = " ".join(f"{type(e).__name__}: {e}".split())  # one line, whatever the message holds
            reply.write(f"fail {mod} {text}\n")
        else:
            reply.write(f"ok {mod} {dt:.2f}\n")


def parallel(mods: list[str], jobs: int, report: Callable[[str, bool, str], None]) -> list[str]:
    """Warm ``mods`` on ``jobs`` worker processes; ``report(module, ok, seconds or error)`` per
    module as it finishes. Returns the modules that failed. A worker that dies fails the module it
    was warming, and a new worker takes over the modules still queued."""
    queue = sorted(mods, key=_kernel_count, reverse=True)
    failed: list[str] = []
    sel = selectors.DefaultSelector()
    workers: list[subprocess.Popen] = []
    busy: dict[subprocess.Popen, str] = {}

    def spawn() -> None:
        w = subprocess.Popen([sys.executable, "-m", "nav_core.warmup"], stdin=subprocess.PIPE,
                             stdout=subprocess.PIPE, text=True, bufsize=1)
        workers.append(w)
        sel.register(w.stdout, selectors.EVENT_READ, w)
        feed(w)

    def feed(w: subprocess.Popen) -> None:
        try:
            if queue:
                busy[w] = queue.pop(0)
                w.stdin.write(busy[w] + "\n")
                w.stdin.flush()
            else:
                w.stdin.close()  # the worker ends at EOF
        except OSError:  # it died after its last reply: the module goes back, its EOF follows
            mod = busy.pop(w, None)
            if mod is not None:
                queue.insert(0, mod)

    try:
        for _ in range(min(jobs, len(queue))):
            spawn()
        while sel.get_map():
            for key, _ in sel.select():
                w = key.data
                line = w.stdout.readline()
                if not line:  # the worker ended (EOF after its last module, or it died)
                    sel.unregister(w.stdout)
                    code = w.wait()
                    mod = busy.pop(w, None)
                    if mod is not None:
                        failed.append(mod)
                        report(mod, False, f"worker exited with code {code}")
                    if queue and len(workers) < jobs + len(mods):  # a bound: workers that die at once
                        spawn()  # the modules still queued get a new worker
                    continue
                kind, mod, rest = (line.rstrip("\n").split(" ", 2) + ["", ""])[:3]
                busy.pop(w, None)
                if kind != "ok":
                    failed.append(mod)
                report(mod, kind == "ok", rest)
                feed(w)
    finally:
        for w in workers:
            if w.poll() is None:
                w.kill()
            w.wait()
    for mod in queue:  # only if workers kept dying before taking a module
        failed.append(mod)
        report(mod, False, "no worker process lived to take it")
    return failed


def check(mods: list[str]) -> tuple[list[str], dict[str, str]]:
    """Load every module's kernels in this process. Returns the kernels that had to be compiled
    (none after a complete warm-up: each then comes from the cache; numba's own overloads that a
    compile pulls in, ``np.empty_like``'s, ..., are not listed: they are never cached by
    themselves) and the modules whose warm-up raised, with the error."""
    import numba.core.event as ev

    errors: dict[str, str] = {}
    with ev.install_recorder("numba:compile") as rec:
        for mod in mods:
            try:
                warm_one(mod)
            except Exception as e:  # noqa: BLE001  reported by the caller, which counts the failure
                errors[mod] = " ".join(f"{type(e).__name__}: {e}".split())
    names: list[str] = []
    for _, e in rec.buffer:
        f = e.data["dispatcher"].py_func
        name = f"{f.__module__}.{f.__qualname__}"
        if e.is_start and not f.__module__.startswith("numba.") and name not in names:
            names.append(name)
    return names, errors


def default_jobs() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


if __name__ == "__main__":
    serve()
