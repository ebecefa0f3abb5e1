"""Run a validated graph with the chosen executor and write the run report.

With ``report_dir``, ``summary.json`` holds the pipeline, executor, seed, exit reason and code,
ticks, wall time, per-node metrics (messages in/out, dropped, processing time mean/p99) and every
key that nodes' ``report()`` returned (the simulator adds ``goal_reached``, ``collisions``,
``path_length_m``, ...). Files are written to a temporary name and renamed, so a report is
never half-written.
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

from nav_core import gcpolicy
from nav_core.executors.base import NodeFailed, RunResult, format_traceback
from nav_core.graph import Graph, executor_of
from nav_core.plugin import report_file
from schemas.messages import Message


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if hasattr(x, "tolist") and callable(x.tolist):  # numpy arrays (nested lists) and scalars
        return _jsonable(x.tolist())
    return x


def write_json(path: Path, data: Any) -> None:
    text = json.dumps(_jsonable(data), indent=2, sort_keys=False) + "\n"
    with report_file(path) as f:
        f.write(text)


class Progress:
    """A one-line progress bar on a terminal (nothing when stderr is not a tty)."""

    def __init__(self, label: str, stream=sys.stderr):
        self.label, self.stream = label, stream
        self.enabled = stream.isatty()
        self._last = 0.0

    def __call__(self, done: int, total: int | None) -> None:
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self._last < 0.1 and (total is None or done < total):
            return
        self._last = now
        if total:
            frac = min(1.0, done / total)
            bar = "#" * int(30 * frac)
            self.stream.write(f"\r{self.label} [{bar:<30}] {done}/{total}")
        else:
            self.stream.write(f"\r{self.label} {done} ticks")
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def executor_kind(graph: Graph, executor: str | None = None, host: str | None = None) -> str:
    """The executor a run uses (:func:`nav_core.graph.executor_of`)."""
    return executor_of(graph.spec, executor, host)


def make_executor(graph: Graph, executor: str | None = None, host: str | None = None, seed: int = 0,
                  report_dir: Path | None = None, on_output: Callable[[str, str, Message], None] | None = None,
                  peer_timeout_s: float = 30.0, stall_timeout_s: float | None = None):
    kind = executor_kind(graph, executor, host)
    if kind == "lockstep":
        from nav_core.executors.lockstep import LockstepExecutor
        return LockstepExecutor(graph, seed=seed, report_dir=report_dir, on_output=on_output)
    from nav_core.executors.realtime import RealtimeExecutor
    if kind == "realtime":
        return RealtimeExecutor(graph, seed=seed, report_dir=report_dir, on_output=on_output,
                                stall_timeout_s=stall_timeout_s)
    if kind == "zenoh":
        if not host:
            raise ValueError(f"the zenoh executor needs --host NAME (one of the pipeline's hosts: "
                             f"{', '.join(graph.spec.hosts) or 'none declared'})")
        if host not in graph.spec.hosts:
            raise ValueError(f"host {host!r} is not declared in the pipeline (hosts: {', '.join(graph.spec.hosts)})")
        from nav_core.transport.zenoh_transport import ZenohTransport
        transport = ZenohTransport.for_host(graph.spec.hosts, host, base_dir=graph.host_dirs.get(host, graph.base_dir))
        return RealtimeExecutor(graph, seed=seed, report_dir=report_dir, host=host, transport=transport,
                                on_output=on_output, peer_timeout_s=peer_timeout_s, stall_timeout_s=stall_timeout_s)
    raise ValueError(f"unknown executor {kind!r} (lockstep, realtime, zenoh)")


def _collect_reports(ex, rdir: Path | None, summary: dict[str, Any], result: RunResult) -> None:
    """Every set-up node's ``outcome()`` (and, with a report directory, ``report()``) keys into
    ``summary``. A node's keys never replace the run's own or another node's: a clash keeps the
    first and files the later one as ``<node>.<key>``, with a warning. A report that raises (or
    returns what JSON cannot hold) is the node's ``report_errors`` entry and a warning, and fails
    a run that had ended normally (exit 1): its report is incomplete."""
    # the run's own keys, those written after the nodes' included
    owner = dict.fromkeys([*summary, "transport", "nodes", "report_errors", "report_tracebacks", "files"], "navflow")
    for nid, rt in ex.rts.items():
        if not rt.was_set_up:  # the run stopped before its setup() returned: nothing to report
            continue
        extra: dict[str, Any] = {}
        # outcome() and report() apart: a report that cannot be written (a full disk) keeps the outcome
        for what, call in (("outcome()", rt.plugin.outcome),
                           ("report()", (lambda p=rt.plugin: p.report(rdir)) if rdir is not None else None)):
            if call is None:
                continue
            called = False
            try:
                got = call() or {}
                called = True
                json.dumps(_jsonable(got))  # a value JSON cannot take is this node's report error
            except Exception as e:  # a failing report must not hide the run's outcome
                text = f"{type(e).__name__}: {e}"
                _report_failed(summary, result, nid, what, f"a value JSON cannot hold: {text}" if called else text, e)
                continue
            extra.update(got)
        for key, value in extra.items():
            key = str(key)
            if key in owner:
                result.warnings.append(f"node '{nid}' reported key {key!r}, which {owner[key]} already set; "
                                       f"kept as '{nid}.{key}'")
                key = f"{nid}.{key}"
            owner[key] = f"node '{nid}'"
            summary[key] = value


def _report_failed(summary: dict[str, Any], result: RunResult, nid: str | None, what: str, text: str,
                   exc: BaseException) -> None:
    """A report step that failed: ``report_errors`` / ``report_tracebacks``, a warning line, and exit
    1 for a run that had ended normally (its report is incomplete)."""
    key = nid or "navflow"
    summary.setdefault("report_errors", {})[key] = text
    summary.setdefault("report_tracebacks", {})[key] = format_traceback(exc)
    who = f"node '{nid}' {what}" if nid else what
    result.warnings.append(f"{who} failed: {text}")
    if result.exit_code == 0:
        result.exit_code = 1
        result.reason = f"{result.reason}; {who} failed: {text}"
        summary["exit_reason"], summary["exit_code"] = result.reason, 1


def run_graph(graph: Graph, *, executor: str | None = None, host: str | None = None, frames: int | None = None,
              duration_s: float | None = None, seed: int = 0, report_dir: str | Path | None = None,
              progress: bool = True, on_output: Callable[[str, str, Message], None] | None = None,
              peer_timeout_s: float = 30.0, stall_timeout_s: float | None = None) -> RunResult:
    rdir = Path(report_dir) if report_dir is not None else None
    # file times come from the kernel's coarse clock, a few ms behind time_ns(): a margin, so a file
    # written just after the start still counts as this run's
    started_ns = time.time_ns() - 100_000_000
    if rdir is not None:
        if rdir.exists() and not rdir.is_dir():
            raise NotADirectoryError(f"report directory {rdir} is a file, not a directory")
        try:
            rdir.mkdir(parents=True, exist_ok=True)
            # writable? found now, not after the run (whose outcome would then be lost)
            probe = tempfile.NamedTemporaryFile(dir=rdir, prefix=".navflow-probe-", delete=True)
            probe.close()
        except OSError as e:  # before any node starts: nothing to tear down, nothing half-written
            raise OSError(f"report directory {rdir}: {e.strerror or e}") from None
        _lock_report_dir(rdir)
    try:
        return _run_graph(graph, rdir, started_ns, executor=executor, host=host, frames=frames,
                          duration_s=duration_s, seed=seed, progress=progress, on_output=on_output,
                          peer_timeout_s=peer_timeout_s, stall_timeout_s=stall_timeout_s)
    finally:
        if rdir is not None:
            (rdir / LOCK_NAME).unlink(missing_ok=True)


#: the lock a run holds on its report directory (its pid inside)
LOCK_NAME = ".navflow-run.lock"


def _lock_report_dir(rdir: Path) -> None:
    """Take ``rdir`` for this run, and clear the files an earlier run listed in its summary.json.

    Two runs writing into one directory (the two hosts of a split pipeline given the same
    ``--report``) overwrote each other's summary.json without a word: the second is refused while the
    first's process lives. The earlier run's own files (``files`` in its summary.json) are removed
    first, so its trajectory.png cannot sit beside a run that wrote none (an image-folder run after
    a simulator run). Other files in the directory are left alone.
    """
    import os

    lock = rdir / LOCK_NAME
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                pid = int(lock.read_text().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            if pid and _alive(pid):
                raise OSError(f"report directory {rdir} is in use by another navflow run (pid {pid}): give each "
                              f"run (each host of a split pipeline) its own --report directory") from None
            lock.unlink(missing_ok=True)  # left by a run that was killed
            continue
        with os.fdopen(fd, "w") as f:
            f.write(f"{os.getpid()}\n")
        break
    try:
        previous = json.loads((rdir / "summary.json").read_text(encoding="utf-8")).get("files", [])
    except (OSError, ValueError, AttributeError):
        previous = []
    for name in previous if isinstance(previous, list) else []:
        p = rdir / str(name)
        try:
            if p.resolve().is_relative_to(rdir.resolve()) and p.is_file():
                p.unlink()
        except OSError:
            pass


def _alive(pid: int) -> bool:
    import os

    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _written_since(rdir: Path, started_ns: int) -> list[str]:
    """This run's files in ``rdir`` (modified since it started), relative; summary.json is one."""
    out = []
    for p in rdir.rglob("*"):
        try:
            if p.is_file() and p.stat().st_mtime_ns >= started_ns and not p.name.endswith(".tmp") \
                    and p.name != LOCK_NAME:
                out.append(p.relative_to(rdir).as_posix())
        except OSError:
            pass
    return sorted(set(out) | {"summary.json"})


def _run_graph(graph: Graph, rdir: Path | None, started_ns: int, *, executor: str | None, host: str | None,
               frames: int | None, duration_s: float | None, seed: int, progress: bool,
               on_output: Callable[[str, str, Message], None] | None, peer_timeout_s: float,
               stall_timeout_s: float | None) -> RunResult:
    bar = None
    ex = None
    try:
        try:
            ex = make_executor(graph, executor, host, seed, rdir, on_output, peer_timeout_s=peer_timeout_s,
                               stall_timeout_s=stall_timeout_s)
        except NodeFailed as e:  # a plugin's constructor raised: no node was set up, nothing to tear down
            result = RunResult(str(e), 1, 0, 0.0, {}, error_node=e.node, error_traceback=format_traceback(e.exc))
        else:
            bar = Progress(f"{graph.name}") if progress else None
            result = ex.run(frames=frames, duration_s=duration_s, progress=bar)
    finally:
        gcpolicy.settle()  # a run that ended (or failed to start) before every node ran once
        if bar is not None:
            bar.close()
    summary: dict[str, Any] = {
        "pipeline": graph.name,
        "executor": "zenoh" if host else ex.name if ex is not None else executor_kind(graph, executor, host),
        "host": host,
        "seed": seed,
        "exit_reason": result.reason,
        "exit_code": result.exit_code,
        "error_node": result.error_node,
        "error_traceback": result.error_traceback,
        "ticks": result.ticks,
        "wall_s": result.wall_s,
    }
    if ex is not None:
        _collect_reports(ex, rdir, summary, result)
    if result.transport is not None:
        summary["transport"] = result.transport
    summary["nodes"] = result.metrics
    result.summary = summary
    if rdir is not None:
        summary["files"] = _written_since(rdir, started_ns)
        try:
            write_json(rdir / "summary.json", summary)
        except OSError as e:  # the run's outcome is still printed; exit 1, not 2 (a command-line error)
            _report_failed(summary, result, None, "writing summary.json", str(e), e)
    return result
