"""Run a validated graph with the chosen executor and write the run report.

With ``report_dir``, ``summary.json`` holds the pipeline, executor, seed, exit reason and code,
ticks, wall time, per-node metrics (messages in/out, dropped, processing time mean/p99) and every
key that nodes' ``report()`` returned (the simulator adds ``goal_reached``, ``collisions``,
``path_length_m``, ...). Files are written to a temporary name and renamed, so a report is
never half-written.
"""

from __future__ import annotations

import errno
import json
import math
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

from nav_core import gcpolicy
from nav_core.errors import RunError, exception_text
from nav_core.executors.base import NodeFailed, RunResult, format_traceback
from nav_core.graph import Graph, executor_of
from nav_core.plugin import REPORT_LOG, ReportLog, report_file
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


def check_executor(graph: Graph, executor: str | None = None, host: str | None = None) -> str:
    """The executor kind a run uses, or ValueError (the CLI's exit 2) for a choice that cannot run:
    the zenoh executor without ``--host``, a host the pipeline does not declare, an unknown
    executor (a declared host without nodes is a validation error already). Called before a run touches its report directory, so a command-line
    mistake never clears the previous run's report."""
    kind = executor_kind(graph, executor, host)
    if kind not in ("lockstep", "realtime", "zenoh"):
        raise ValueError(f"unknown executor {kind!r} (lockstep, realtime, zenoh)")
    if kind == "zenoh":
        if not host:
            raise ValueError(f"the zenoh executor needs --host NAME (one of the pipeline's hosts: "
                             f"{', '.join(graph.spec.hosts) or 'none declared'})")
        if host not in graph.spec.hosts:
            raise ValueError(f"host {host!r} is not declared in the pipeline (hosts: {', '.join(graph.spec.hosts)})")
    return kind


def make_executor(graph: Graph, executor: str | None = None, host: str | None = None, seed: int = 0,
                  report_dir: Path | None = None, on_output: Callable[[str, str, Message], None] | None = None,
                  peer_timeout_s: float = 30.0, stall_timeout_s: float | None = None):
    kind = check_executor(graph, executor, host)
    if kind == "lockstep":
        from nav_core.executors.lockstep import LockstepExecutor
        return LockstepExecutor(graph, seed=seed, report_dir=report_dir, on_output=on_output)
    from nav_core.executors.realtime import RealtimeExecutor
    if kind == "realtime":
        return RealtimeExecutor(graph, seed=seed, report_dir=report_dir, on_output=on_output,
                                stall_timeout_s=stall_timeout_s)
    if kind == "zenoh":
        from nav_core.transport.zenoh_transport import ZenohTransport
        transport = ZenohTransport.for_host(graph.spec.hosts, host, base_dir=graph.host_dirs.get(host, graph.base_dir))
        return RealtimeExecutor(graph, seed=seed, report_dir=report_dir, host=host, transport=transport,
                                on_output=on_output, peer_timeout_s=peer_timeout_s, stall_timeout_s=stall_timeout_s)
    raise AssertionError(kind)  # check_executor knows every kind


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
                text = exception_text(e)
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
    lock = None
    check_executor(graph, executor, host)  # a command-line mistake leaves the previous report alone
    if rdir is not None:
        if rdir.exists() and not rdir.is_dir():
            raise NotADirectoryError(f"report directory {rdir} is a file, not a directory")
        try:
            rdir.mkdir(parents=True, exist_ok=True)
            # writable? found now, not after the run (whose outcome would then be lost)
            with tempfile.NamedTemporaryFile(dir=rdir, prefix=".navflow-probe-", delete=True) as probe:
                probe.write(b"\0")  # a byte, not only a name: an empty file is created on a full disk too
                probe.flush()
        except OSError as e:  # before any node starts: nothing to tear down, nothing half-written
            if e.errno in (errno.ENOSPC, errno.EDQUOT):  # the disk, not the command line: exit 1
                raise RunError(f"report directory {rdir}: {e.strerror or e}") from None
            raise OSError(f"report directory {rdir}: {e.strerror or e}") from None
        lock = _lock_report_dir(rdir)
    log = ReportLog()
    REPORT_LOG[0] = log
    try:
        if rdir is not None:  # in the try: an interrupt while it clears still removes the lock
            _clear_earlier_report(rdir)
        return _run_graph(graph, rdir, log, executor=executor, host=host, frames=frames,
                          duration_s=duration_s, seed=seed, progress=progress, on_output=on_output,
                          peer_timeout_s=peer_timeout_s, stall_timeout_s=stall_timeout_s)
    finally:
        REPORT_LOG[0] = None
        if lock is not None:
            _unlock_report_dir(rdir, lock)


#: the lock a run holds on its report directory (an flock; its pid inside, for the message)
LOCK_NAME = ".navflow-run.lock"


def _lock_report_dir(rdir: Path):
    """Take ``rdir`` for this run: an exclusive ``flock`` on ``rdir/.navflow-run.lock``, held until
    the run ends and the file removed (the kernel drops the lock when a process dies, so a killed
    run's leftover file is no lock).

    Two runs writing into one directory (the two hosts of a split pipeline given the same
    ``--report``) overwrote each other's summary.json without a word: the second is refused.
    """
    import fcntl
    import os

    path = rdir / LOCK_NAME
    while True:
        f = open(path, "a+", encoding="utf-8")
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            f.seek(0)
            pid = f.read().strip()
            f.close()
            raise OSError(f"report directory {rdir} is in use by another navflow run{f' (pid {pid})' if pid else ''}: "
                          f"give each run (each host of a split pipeline) its own --report directory") from None
        except OSError as e:  # a file system without locks: run without one
            f.close()
            if e.errno not in (errno.ENOLCK, errno.EOPNOTSUPP, errno.ENOSYS):
                raise OSError(f"report directory {rdir}: cannot lock {path}: {e.strerror or e}") from None
            return None
        try:  # the file a run that just ended removed (this one opened it before): take the new one
            if os.stat(path).st_ino == os.fstat(f.fileno()).st_ino:
                break
        except FileNotFoundError:
            pass
        f.close()
    try:
        f.seek(0)
        f.truncate()
        f.write(f"{os.getpid()}\n")
        f.flush()
    except OSError as e:  # a full disk: no run starts, and no empty lock file is left behind
        try:
            path.unlink(missing_ok=True)
        finally:
            try:
                f.close()
            except OSError:  # (close flushes the pid again, and fails again)
                pass
        raise RunError(f"report directory {rdir}: cannot write {path}: {e.strerror or e}") from None
    return f


def _unlock_report_dir(rdir: Path, f) -> None:
    """Remove the lock file while still holding it (a run waiting on it re-checks it is linked), then
    release it."""
    try:
        (rdir / LOCK_NAME).unlink(missing_ok=True)
    finally:
        f.close()


def _clear_earlier_report(rdir: Path) -> None:
    """Remove the files the previous run into ``rdir`` wrote (``files`` of its summary.json), so its
    trajectory.png cannot sit beside a run that wrote none (an image-folder run after a simulator
    run). Only files navflow wrote through ``report_file`` are listed, and one changed after that
    run's summary.json (someone edited or replaced it) is kept, as is everything else.

    The previous summary.json goes too (when it is navflow's: it parses and lists itself): a run
    killed before it wrote its own (SIGKILL, power loss) left the earlier run's beside this run's
    partial files, a finished, successful run to anyone reading the directory."""
    summary = rdir / "summary.json"
    try:
        previous = json.loads(summary.read_text(encoding="utf-8")).get("files", [])
        written_by = summary.stat().st_mtime_ns
    except (OSError, ValueError, AttributeError):
        return
    root = rdir.resolve()
    names = [str(n) for n in previous] if isinstance(previous, list) else []
    for name in names:
        p = rdir / name
        try:
            if p.name != "summary.json" and p.resolve().is_relative_to(root) and p.is_file() \
                    and p.stat().st_mtime_ns <= written_by:
                p.unlink()
        except OSError:
            pass
    if "summary.json" in names:
        try:
            summary.unlink()
        except OSError:
            pass


def _report_files(rdir: Path, log: ReportLog) -> list[str]:
    """The files this run wrote into ``rdir`` through ``report_file`` (relative), summary.json included."""
    root = rdir.resolve()
    out = {"summary.json"}
    for p in log.paths:
        try:
            rel = p.resolve().relative_to(root)
        except (OSError, ValueError):  # a report written elsewhere: not this directory's to clear
            continue
        out.add(rel.as_posix())
    return sorted(out)


def _run_graph(graph: Graph, rdir: Path | None, log: ReportLog, *, executor: str | None, host: str | None,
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
        summary["files"] = _report_files(rdir, log)
        try:
            write_json(rdir / "summary.json", summary)
        except OSError as e:  # the run's outcome is still printed; exit 1, not 2 (a command-line error)
            _report_failed(summary, result, None, "writing summary.json", str(e), e)
    return result
