"""``navflow`` command line. Heavy imports (numba, cv2, zenoh, mujoco) happen inside commands.

Exit codes: 0 success, 1 the run failed (a node raised, a producer was lost), 2 the pipeline or the
command line is wrong (every problem printed, one per line, as file:line:col: node 'id' field: msg),
130 interrupted (Ctrl-C, SIGINT), 143 terminated (SIGTERM); either stops the run cleanly (teardown, report).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
from pathlib import Path

EPILOG = """examples:
  navflow check pipelines/atrv_rotated.yaml
  navflow run pipelines/atrv_rotated.yaml --set threshold.params.space=hsi --report runs/hsi
  navflow run pipelines/atrv_rotated_split.yaml --host robot     # and --host laptop in another shell
  navflow describe colour.threshold
  navflow graph pipelines/atrv_rotated.yaml > graph.mmd
"""


class ArgumentParser(argparse.ArgumentParser):
    """argparse with the one-line error of every other navflow error: ``prog: error: message (see
    'prog --help')`` and exit 2, not the usage block above it (subcommands inherit the class)."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def non_negative_int(text: str) -> int:
    """An argparse type: an integer >= 0 (a seed: numpy's generators refuse negative ones)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0 (got {text})")
    return v


def path_arg(text: str) -> str:
    """An argparse type: a path that is not empty (``--report ""`` silently wrote no report)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("an empty path")
    return text


def positive(kind, most: float | None = None, unset: str = ""):
    """An argparse type: a number > 0 (``--frames -3`` or ``--duration 0`` would end the run at once,
    exit 0), and with ``most`` at most that (``--duration inf`` overflowed the lockstep tick count);
    ``unset`` says what leaving the option out does, for that message."""
    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a{'n integer' if kind is int else ' number'}") from None
        if not v > 0:  # also rejects NaN
            raise argparse.ArgumentTypeError(f"must be > 0 (got {text})")
        if most is not None and not v <= most:
            raise argparse.ArgumentTypeError(f"must be at most {most:.0e} (got {text}){f'; {unset}' if unset else ''}")
        return v
    parse.__name__ = kind.__name__
    return parse


def _parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="navflow", description="YAML dataflow pipelines for vision-based robot "
                                "navigation (simulator by default).", epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    sub = p.add_subparsers(dest="cmd", metavar="COMMAND")

    r = sub.add_parser("run", help="run a pipeline")
    r.add_argument("pipeline")
    r.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a value, e.g. threshold.params.space=hsi (repeatable)")
    r.add_argument("--overlay", dest="overlays", action="append", default=[], metavar="FILE", type=path_arg,
                   help="a YAML file merged on top of the pipeline, e.g. pipelines/overlays/image_folder.yaml")
    r.add_argument("--host", help="run only the nodes placed on this host, over zenoh")
    r.add_argument("--executor", choices=["lockstep", "realtime", "zenoh"], help="override the pipeline's executor")
    g = r.add_mutually_exclusive_group()
    until = "leave it out to run until the pipeline ends"
    g.add_argument("--frames", type=positive(int, 1e9, until), help="stop after N ticks / source frames")
    g.add_argument("--duration", type=positive(float, 1e9, until), metavar="S",
                   help="stop after S seconds (sim time under lockstep)")
    r.add_argument("--seed", type=non_negative_int, default=0,
                   help="random seed of the run (simulator noise, each node's seed); lockstep reruns are bit-identical")
    r.add_argument("--report", metavar="DIR", type=path_arg, help="write summary.json and node reports here")
    r.add_argument("--peer-timeout", type=positive(float), default=30.0, metavar="S",
                   help="seconds to wait for remote producers")
    r.add_argument("--stall-timeout", type=positive(float), default=None, metavar="S",
                   help="fail the run (exit 1, every other node torn down) when one process() call of a node "
                        "runs longer than S seconds (a first call, which may compile kernels: 60 s at least; realtime and zenoh "
                        "executors; without it: a warning after 2 s)")

    c = sub.add_parser("check", help="validate pipelines without running them")
    c.add_argument("pipelines", nargs="+")
    c.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="check with this override, as navflow run --set (repeatable)")
    c.add_argument("--overlay", dest="overlays", action="append", default=[], metavar="FILE", type=path_arg,
                   help="check with this YAML merged on top, as navflow run --overlay")

    sub.add_parser("plugins", help="list registered plugins and load errors")
    d = sub.add_parser("describe", help="ports and params of a plugin")
    d.add_argument("plugin")
    s = sub.add_parser("schema", help="print the pipeline JSON Schema")
    s.add_argument("--write", action="store_true",
                   help="write it to schemas/pipeline.schema.json beside navflow's schemas module (in a source "
                        "checkout, the committed copy the pipelines' $schema lines point at)")
    gr = sub.add_parser("graph", help="print the wired graph as Mermaid or DOT")
    gr.add_argument("pipeline")
    gr.add_argument("--format", choices=["mermaid", "dot"], default="mermaid")
    gr.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="draw with this override, as navflow run --set (repeatable)")
    gr.add_argument("--overlay", dest="overlays", action="append", default=[], metavar="FILE", type=path_arg,
                    help="draw with this YAML merged on top, as navflow run --overlay")
    wu = sub.add_parser("warmup", help="compile (and cache) every numba kernel and navflow's byte code once")
    wu.add_argument("pipelines", nargs="*", metavar="PIPELINE",
                    help="compile only the kernels of these pipelines' plugins (default: every plugin's)")
    wu.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="as navflow run --set: the kernels of the pipeline as overridden (repeatable)")
    wu.add_argument("--overlay", dest="overlays", action="append", default=[], metavar="FILE", type=path_arg,
                    help="as navflow run --overlay")
    wu.add_argument("--jobs", type=positive(int), default=None, metavar="N",
                    help="worker processes compiling at once (default: one per available core)")
    rp = sub.add_parser("reproduce", help="reproduce a paper's experiments (see `navflow reproduce --list`)")
    rp.add_argument("study", nargs="?")
    rp.add_argument("args", nargs=argparse.REMAINDER)
    rp.add_argument("--list", action="store_true")
    runs_nodes = {"run", "reproduce"}
    for name, cmd in sub.choices.items():  # `navflow run ... --debug` as well as `navflow --debug run ...`
        cmd.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                         help="show tracebacks (a failing node's and a report's too)" if name in runs_nodes
                         else "show tracebacks (a plugin's that failed to load too)")
    return p


def _err(msg: str) -> None:
    print(f"navflow: error: {msg}", file=sys.stderr)


def _load(path: str, args, host: str | None = None):
    """The validated graph, or None after printing every problem (one per line) to stderr."""
    from nav_core.errors import PipelineError
    from nav_core.graph import load_graph

    try:
        return load_graph(path, args.overrides, overlays=args.overlays, host=host,
                          executor=getattr(args, "executor", None))
    except PipelineError as e:
        for prob in e.problems:
            print(prob, file=sys.stderr)
        if getattr(args, "debug", False):  # the import tracebacks of the unusable plugins named
            text = "\n".join(map(str, e.problems))
            _print_plugin_tracebacks(lambda r: f"plugin {r.name!r} is unusable" in text)
        return None


def _print_plugin_tracebacks(want) -> None:
    """``--debug``: the traceback of each plugin that failed to load and that ``want(record)`` picks."""
    from nav_core.registry import default_registry

    for rec in default_registry().all_records():
        if not rec.ok and rec.detail and want(rec):
            print(f"plugin {rec.name!r} ({rec.target}):\n{rec.detail.rstrip()}", file=sys.stderr)


def cmd_check(args) -> int:
    bad = 0
    for path in args.pipelines:
        g = _load(path, args)
        if g is None:
            bad += 1
        else:
            print(f"{path}: ok ({len(g.nodes)} nodes, {len(g.edges)} edges)")
    return 2 if bad else 0


@contextlib.contextmanager
def _interrupt_once():
    """During a run, SIGINT and SIGTERM ask the executor to stop, once: it stops after the current
    tick, tears every node down (a motion sink commands zero) and the report is written; exit 130
    (SIGINT) or 143 (SIGTERM).

    The handler only records the signal (``executors.base.STOP``), which the executors poll between
    ticks, between set-ups and while they wait: it never raises into the main thread, where an
    exception could land inside a lock operation of ``threading`` (a stop that hung) or in the
    middle of a teardown (cut short). Without it SIGTERM (kill, systemd, docker stop) ended the
    process at once, with no teardown and no report. A second signal only prints a note (the nodes
    are being torn down); a third gives up waiting and raises KeyboardInterrupt, for a main thread
    stuck in a node's set-up or the stop's wait for the threads, but never while the teardowns run
    (``STOP.tearing_down``: a motion sink's stop command is not cut short); SIGKILL still ends anything. A signal the process inherited as
    ignored (nohup) stays ignored.
    """
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():  # only the main thread sets handlers
        yield
        return
    from nav_core.stop import STOP

    extra = 0

    def handler(signum, frame):
        nonlocal extra
        if STOP.request(signum):
            return
        extra += 1
        if STOP.tearing_down:  # never cut a teardown short: it sends the motion stop command
            os.write(2, b"navflow: already stopping (tearing the nodes down; SIGKILL forces an exit)\n")
            return
        if extra >= 2:
            os.write(2, b"navflow: third signal: not waiting for the stop any longer\n")
            raise KeyboardInterrupt
        os.write(2, b"navflow: already stopping (tearing the nodes down; a third signal stops waiting)\n")

    STOP.clear()  # before the handlers are in place: a signal right after installing them is kept
    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        prev = signal.getsignal(sig)
        if prev is not signal.SIG_IGN:
            old[sig] = signal.SIG_DFL if prev is None else prev  # None: set outside Python
            signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, prev in old.items():
            signal.signal(sig, prev)
        STOP.clear()


@contextlib.contextmanager
def sigterm_as_interrupt():
    """During a study (``navflow reproduce``), SIGTERM stops it as Ctrl-C does: the first one is
    recorded in ``STOP`` and raises KeyboardInterrupt (a run inside ends with 143, see
    ``STOP.interrupted()``); later ones are ignored, so the interrupted study's results are written
    whole. Without it SIGTERM (kill, systemd, docker stop) ended the study at once (-15): no
    ``interrupted`` in results.json, its files unlisted and a report directory's lock left behind.
    SIGINT keeps Python's own handler; a SIGTERM the process inherited as ignored stays ignored."""
    import signal
    import threading

    from nav_core.stop import STOP

    if threading.current_thread() is not threading.main_thread():  # only the main thread sets handlers
        yield
        return

    def handler(signum, frame):
        if STOP.request(signum):
            raise KeyboardInterrupt

    STOP.clear()
    prev = signal.getsignal(signal.SIGTERM)
    if prev is not signal.SIG_IGN:
        signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        if prev is not signal.SIG_IGN:
            signal.signal(signal.SIGTERM, signal.SIG_DFL if prev is None else prev)
        STOP.clear()


def cmd_run(args) -> int:
    # the signal handlers from the start: a SIGTERM while the pipeline loads (0.1-0.3 s) used to end
    # the process with no line and no report; now the run stops before its first tick and says so
    with _interrupt_once():
        return _cmd_run(args)


def _cmd_run(args) -> int:
    from nav_core.errors import RunError
    from nav_core.run import executor_kind, run_graph

    graph = _load(args.pipeline, args, args.host)
    if graph is None:
        return 2
    try:
        if args.host is not None and args.host not in graph.spec.hosts:
            from nav_core.errors import nearest

            near = nearest(args.host, graph.spec.hosts)
            _err(f"host {args.host!r} is not declared in {args.pipeline} "
                 f"(hosts: {', '.join(graph.spec.hosts) or 'none'}){f'; did you mean {near!r}?' if near else ''}")
            return 2
        if args.host is not None and args.executor not in (None, "zenoh"):
            _err(f"--host {args.host} runs that host's share of the pipeline over zenoh; --executor "
                 f"{args.executor} would run every node here: drop one of the two")
            return 2
        if graph.spec.executor == "zenoh" and executor_kind(graph, args.executor, args.host) == "realtime" \
                and args.executor is None:
            hosts = graph.spec.hosts
            what = f"every host's nodes ({', '.join(hosts)})" if hosts else "the pipeline declares no hosts: every node"
            print(f"navflow: note: no --host: {what} run{'s' if not hosts else ''} in this process, on the realtime "
                  f"executor", file=sys.stderr)
        if args.frames is not None and args.host is not None:
            from nav_core.graph import placed_on

            if not any(n.cls.source for n in graph.nodes.values() if placed_on(graph.spec, n.host) == args.host):
                _err(f"--frames counts this host's source ticks, and host {args.host!r} runs no source: use "
                     f"--duration S here, or --frames on the host that runs the sources (this one then ends "
                     f"when they do)")
                return 2
        if args.stall_timeout is not None and executor_kind(graph, args.executor, args.host) == "lockstep":
            _err("--stall-timeout needs --executor realtime or zenoh: under lockstep every node runs on the "
                 "main thread, one tick at a time, and nothing can watch it")
            return 2
        result = run_graph(graph, executor=args.executor, host=args.host, frames=args.frames,
                           duration_s=args.duration, seed=args.seed, report_dir=args.report,
                           peer_timeout_s=args.peer_timeout, stall_timeout_s=args.stall_timeout)
    except RunError as e:  # the run could not start (a full disk under --report): not a command-line error
        _err(str(e))
        return e.exit_code
    except (ValueError, OSError) as e:
        _err(str(e))
        return 2
    here = [graph.nodes[nid] for nid in result.metrics]  # the nodes this process ran
    if any(n.cls.source for n in here) or not here:
        done = f"{result.ticks} ticks"
    else:  # a host of consumers only (the laptop of a split pipeline): ticks are the other host's
        got = sum((result.transport or {}).get("transport.received", {}).values())
        done = f"{got} messages received (no source on host {args.host})"
    # the count in its own parentheses: "failed: ValueError: boom after 10 ticks" read as the error's text
    line = f"{graph.name}: {result.reason} ({done}, {result.wall_s:.2f} s wall clock)"
    keys = [k for k in ("goal_reached", "collisions", "path_length_m", "min_clearance_m", "sim_time_s")
            if k in result.summary]
    if keys:
        line += " | " + ", ".join(f"{k}={result.summary[k]:.3g}" if isinstance(result.summary[k], float)
                                  else f"{k}={result.summary[k]}" for k in keys)
    for w in result.warnings:
        print(f"navflow: warning: {w}", file=sys.stderr)
    print(line, file=sys.stderr if result.exit_code else sys.stdout)
    if args.debug and result.error_traceback:
        print(result.error_traceback, file=sys.stderr)
    if args.debug:
        for nid, tb in result.summary.get("report_tracebacks", {}).items():
            print(f"node '{nid}' report:\n{tb}", file=sys.stderr)
    if args.report and "navflow" not in result.summary.get("report_errors", {}):  # (summary.json written)
        print(f"report: {Path(args.report) / 'summary.json'}")
    return result.exit_code


def cmd_plugins(args) -> int:
    from nav_core.registry import default_registry

    reg = default_registry()
    recs = reg.all_records()
    width = max((len(r.name) for r in recs), default=10)
    for r in recs:
        if r.ok:
            doc = (r.cls.__doc__ or "").strip().splitlines()[0] if r.cls.__doc__ else ""
            print(f"{r.name:<{width}}  {doc}")
    errs = [r for r in recs if not r.ok]
    if errs:
        print("\nunusable plugins:")
        for r in errs:
            print(f"{r.name:<{width}}  ERROR {r.error}")
        if args.debug:
            sys.stdout.flush()
            _print_plugin_tracebacks(lambda r: True)
    return 0


def _type_str(ann) -> str:
    """``int``, ``Literal['ycbcr', 'hsi', 'cmyk']``, ``tuple[float, float] | None``: a generic keeps its arguments
    (its ``__name__`` alone is the bare ``Literal`` / ``Optional`` / ``tuple``, hiding the allowed values)."""
    import typing

    s = str(ann) if typing.get_args(ann) else (getattr(ann, "__name__", None) or str(ann))
    return s.replace("typing.", "")


def cmd_describe(args) -> int:
    from nav_core.registry import default_registry
    from nav_core.plugin import PATH_KIND

    reg = default_registry()
    if args.plugin not in reg:
        from nav_core.errors import nearest

        near = nearest(args.plugin, reg.names())
        _err(f"unknown plugin {args.plugin!r}; {f'did you mean {near!r}?' if near else 'see `navflow plugins`'}")
        return 2
    rec = reg.record(args.plugin)
    if not rec.ok:
        _err(f"plugin {args.plugin!r} is unusable: {rec.error}")
        if args.debug:
            _print_plugin_tracebacks(lambda r: r.name == args.plugin)
        return 1
    cls = rec.cls
    print(f"{rec.name}  ({rec.target}){'  [source]' if cls.source else ''}")
    if cls.__doc__:
        print("\n" + "\n".join("  " + ln.strip() for ln in cls.__doc__.strip().splitlines()))
    print("\ninputs:")
    for n, p in cls.inputs.items():
        # fifo[1]: each arriving message replaces a waiting one (the oldest is dropped and counted)
        extra = f"{p.policy}" + (f"[{p.depth}], oldest dropped" if p.policy == "fifo" else "")
        extra += ", required" if p.required else ", optional"
        extra += f", sync={p.sync}" if p.sync else ""
        extra += f", {' or '.join(p.encodings)} only" if p.encodings else ""
        print(f"  {n}: {p.type.__name__} ({extra})  {p.description}")
    if not cls.inputs:
        print("  (none)")
    print("outputs:")
    for n, p in cls.outputs.items():
        print(f"  {n}: {p.type.__name__}  {p.description}")
    if not cls.outputs:
        print("  (none)")
    print("params:")
    fields = cls.Params.model_fields
    for n, f in fields.items():
        default = "required" if f.is_required() else repr(f.get_default(call_default_factory=True))
        extra = f.json_schema_extra if isinstance(f.json_schema_extra, dict) else {}
        kind = f" [{extra[PATH_KIND]}, checked]" if PATH_KIND in extra else ""
        print(f"  {n}: {_type_str(f.annotation)} = {default}  {f.description or ''}{kind}")
    if not fields:
        print("  (none)")
    return 0


def cmd_schema(args) -> int:
    from schemas.pipeline import SCHEMA_PATH, json_schema_text

    text = json_schema_text()
    if args.write:
        SCHEMA_PATH.write_text(text)
        print(f"wrote {SCHEMA_PATH}")
    else:
        sys.stdout.write(text)
    return 0


def cmd_graph(args) -> int:
    g = _load(args.pipeline, args)
    if g is None:
        return 2
    print(render_graph(g, args.format))
    return 0


# Words Mermaid's flowchart lexer takes as keywords: a node with one of these ids breaks the whole diagram.
_MERMAID_KEYWORDS = {"end", "graph", "flowchart", "subgraph", "style", "class", "classdef", "click", "linkstyle",
                     "call", "href", "interpolate"}


def _mermaid_ids(node_ids) -> dict[str, str]:
    """Node id -> Mermaid id: the id itself when Mermaid parses it as a plain id, else ``n<i>`` (unique).

    Node ids are free YAML keys (``end``, ``my node``, ``a"b`` all validate); the label shows the real id.
    """
    import re

    ids = list(node_ids)
    taken = set(ids)
    out = {}
    for i, nid in enumerate(ids):
        if re.fullmatch(r"[A-Za-z0-9_]+", nid) and nid.lower() not in _MERMAID_KEYWORDS:
            out[nid] = nid
            continue
        mid = f"n{i}"
        while mid in taken:
            mid += "_"
        taken.add(mid)
        out[nid] = mid
    return out


def render_graph(g, fmt: str = "mermaid") -> str:
    lines = []
    if fmt == "mermaid":
        def text(s) -> str:  # inside a quoted Mermaid label
            return str(s).replace('"', "#quot;").replace("<", "#lt;").replace(">", "#gt;")
        mid = _mermaid_ids(g.nodes)
        lines.append("flowchart LR")
        for nid, n in g.nodes.items():
            shape = ("[/", "/]") if n.is_source else ("[", "]")
            lines.append(f'  {mid[nid]}{shape[0]}"{text(nid)}<br/><small>{text(n.plugin)}</small>"{shape[1]}')
        for e in g.edges:
            arrow = "-.->" if e.policy == "latest" else "-->"
            lines.append(f'  {mid[e.src]} {arrow}|"{text(e.src_port)}→{text(e.dst_port)}: {text(e.type_name)}"| '
                         f'{mid[e.dst]}')
    else:
        def q(s) -> str:  # inside a quoted DOT string
            return str(s).replace("\\", "\\\\").replace('"', '\\"')
        lines.append(f'digraph "{q(g.name)}" {{\n  rankdir=LR;')
        for nid, n in g.nodes.items():
            shape = "invhouse" if n.is_source else "box"
            lines.append(f'  "{q(nid)}" [label="{q(nid)}\\n{q(n.plugin)}", shape={shape}];')
        for e in g.edges:
            style = ", style=dashed" if e.policy == "latest" else ""
            label = f"{q(e.src_port)}→{q(e.dst_port)}\\n{q(e.type_name)}"
            lines.append(f'  "{q(e.src)}" -> "{q(e.dst)}" [label="{label}"{style}];')
        lines.append("}")
    return "\n".join(lines)


def compile_bytecode(packages: tuple[str, ...] = ("nav_core", "schemas", "plugins", "drivers")) -> str:
    """Byte-compile navflow's packages (``compileall``; it writes even under PYTHONDONTWRITEBYTECODE).

    Without it a process started with PYTHONDONTWRITEBYTECODE set, or the first one after an
    install from source, compiles navflow's sources on every start (~0.1 s of a warm start here).
    Returns a one-line summary; a read-only install is reported, not an error (starts stay correct).
    """
    import compileall
    import importlib
    import time
    from pathlib import Path

    t0 = time.perf_counter()
    roots = sorted({str(Path(importlib.import_module(p).__file__).parent) for p in packages})
    if all([compileall.compile_dir(r, quiet=2) for r in roots]):  # a list: every root, even after a failure
        return f"byte code of {', '.join(roots)}: {time.perf_counter() - t0:.2f} s"
    return f"byte code: some files under {', '.join(roots)} could not be written (read-only?)"


def cmd_warmup(args) -> int:
    import time

    from nav_core import warmup

    t_all = time.perf_counter()
    if args.pipelines:
        graphs = [_load(p, args) for p in args.pipelines]
        if any(g is None for g in graphs):
            return 2
        mods = warmup.modules_of(graphs)
        if not mods:
            print(f"no kernels to compile: {', '.join(args.pipelines)} use(s) no plugin with numba kernels")
    else:
        mods = warmup.modules()
    jobs = args.jobs or warmup.default_jobs()
    failed = 0

    def report(mod: str, ok: bool, text: str) -> None:
        if ok:
            print(f"{mod}: {text} s", flush=True)
        else:
            _err(f"warmup of {mod} failed: {text}")

    if jobs == 1:
        for mod in mods:
            try:
                report(mod, True, f"{warmup.warm_one(mod):.2f}")
            except Exception as e:
                failed += 1
                report(mod, False, f"{type(e).__name__}: {e}")
    else:
        bad = warmup.parallel(mods, jobs, report)
        t0 = time.perf_counter()
        good = [m for m in mods if m not in bad]
        again, errors = warmup.check(good)
        for mod, text in errors.items():
            _err(f"warmup of {mod} failed in the check: {text}")
        failed = len(bad) + len(errors)
        what = ("every kernel loads from the cache" if not again else
                f"compiled {len(again)} kernels the workers' cache lacked: {', '.join(again)}")
        print(f"check of {len(good)} modules after {jobs} workers: {what} ({time.perf_counter() - t0:.2f} s)")
    print(compile_bytecode())
    print(f"warm-up done in {time.perf_counter() - t_all:.1f} s")
    return 1 if failed else 0


def cmd_reproduce(args) -> int:
    from importlib.metadata import entry_points

    eps = {ep.name: ep for ep in entry_points(group="navflow.reproduce")}
    if args.list:
        for name in sorted(eps):
            print(name)
        return 0
    if not args.study:
        _err(f"reproduce: name a study (known: {', '.join(sorted(eps)) or 'none'}), e.g. navflow reproduce atrv")
        return 2
    if "--debug" in args.args:  # `navflow reproduce atrv ... --debug`: the study's arguments hold it
        args.args = [a for a in args.args if a != "--debug"]
        args.debug = True
    if args.study not in eps:
        _err(f"unknown study {args.study!r} (known: {', '.join(sorted(eps)) or 'none'})")
        return 2
    return int(eps[args.study].load()(args.args) or 0)


COMMANDS = {"run": cmd_run, "check": cmd_check, "plugins": cmd_plugins, "describe": cmd_describe,
            "schema": cmd_schema, "graph": cmd_graph, "warmup": cmd_warmup, "reproduce": cmd_reproduce}


def main(argv: list[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    parser = _parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # named by the command's own parser ("see 'navflow run --help'"), unless before the command
        words = list(sys.argv[1:] if argv is None else argv)
        first = words.index(extra[0]) if extra[0] in words else len(words)
        after = args.cmd is not None and args.cmd in words and words.index(args.cmd) < first
        subs = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        (subs.choices.get(args.cmd) if after else parser).error(f"unrecognized arguments: {' '.join(extra)}")
    if not args.cmd:
        parser.print_help()
        return 2
    gc_deferred = args.cmd == "run"
    if gc_deferred:
        from nav_core import gcpolicy

        gcpolicy.defer()  # no cyclic GC passes over start-up's objects (nav_core/gcpolicy.py)
    try:
        return COMMANDS[args.cmd](args)
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        return 0
    except Exception as e:
        if args.debug:
            raise
        _err(f"{type(e).__name__}: {e} (run with --debug for the traceback)")
        return 1
    finally:
        if gc_deferred:
            gcpolicy.resume()  # a run that never started (bad pipeline, unknown host): collection back on


if __name__ == "__main__":
    sys.exit(main())
