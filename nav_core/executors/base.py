"""What every executor shares: per-input queues with their policies, sync groups, metrics, results.

An :class:`InputQueue` holds what arrived on one input port:

* ``fifo`` — up to ``depth`` messages; when full the oldest is dropped and counted;
* ``latest`` — the newest message only; reading does not consume it (it stays until replaced), it
  never triggers the node, and an unread value that gets replaced counts as dropped.

A node is *ready* when every required input has data and at least one triggering (fifo) input has
a new message — or always, for a source. Inputs in one sync group are taken together: heads are
matched by ``seq`` (or by stamp within the plugin's tolerance); older unmatched heads are dropped.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import nav_core
from nav_core import gcpolicy
from nav_core.errors import exception_text
from nav_core.graph import Graph, Node
from nav_core.plugin import Context, Input, Plugin
from schemas.messages import Message


class InputQueue:
    __slots__ = ("spec", "buf", "dropped", "received", "fresh")

    def __init__(self, spec: Input):
        self.spec = spec
        self.buf: deque[Message] = deque()
        self.dropped = 0
        self.received = 0
        self.fresh = False  # latest: value not yet read

    def push(self, msg: Message) -> None:
        self.received += 1
        if self.spec.policy == "latest":
            if self.fresh:
                self.dropped += 1
            self.buf.clear()
            self.buf.append(msg)
            self.fresh = True
        else:
            if len(self.buf) >= self.spec.depth:
                self.buf.popleft()
                self.dropped += 1
            self.buf.append(msg)

    @property
    def has_data(self) -> bool:
        return bool(self.buf)

    def peek(self) -> Message | None:
        return self.buf[0] if self.buf else None

    def take(self) -> Message | None:
        if not self.buf:
            return None
        if self.spec.policy == "latest":
            self.fresh = False
            return self.buf[-1]
        return self.buf.popleft()


#: what a node's setup/process/teardown can raise that is that node's failure: SystemExit too (a
#: plugin calling sys.exit() is no Exception: on a realtime node thread it ended the thread silently
#: and the run waited forever), never KeyboardInterrupt (the user's interrupt, on the main thread)
NODE_ERRORS = (Exception, SystemExit)


#: a node's ``setup()`` still running after this long gets one warning line on stderr (a driver
#: waiting for hardware that does not answer: the run would otherwise sit silent)
SETUP_WARN_S = 10.0


def setup_node(rt: "NodeRuntime") -> None:
    """``rt.plugin.setup()``, with one stderr warning line if it runs past :data:`SETUP_WARN_S`.

    Every executor sets nodes up through this (the lockstep and real-time stages on the main
    thread, each real-time source on its own). What ``setup()`` raises propagates unchanged.
    """
    t0 = time.monotonic()
    nid = rt.node.id

    def warn() -> None:
        print(f"navflow: warning: node '{nid}' is still in setup() after {time.monotonic() - t0:.0f} s "
              f"(a device that does not answer?)", file=sys.stderr, flush=True)

    timer = threading.Timer(SETUP_WARN_S, warn)
    timer.daemon = True
    timer.start()
    try:
        rt.plugin.setup()
        rt.was_set_up = True  # its report() runs after the run (run_graph)
    finally:
        timer.cancel()


class NodeFailed(Exception):
    """A node's code raised: its constructor, ``setup``, ``process`` or ``teardown``."""

    def __init__(self, node: str, exc: BaseException, what: str = "failed"):
        self.node, self.exc = node, exc
        super().__init__(f"node '{node}' {what}: {exception_text(exc)}")


# the stop request lives in a module with no imports, so the CLI installs its signal handlers
# before numpy and pydantic load (0.2 s), and re-exported here for the executors
from nav_core.stop import STOP, StopRequest  # noqa: E402,F401

_perf_counter = time.perf_counter

#: processing times kept per node for the p99 of ``summary.json`` (mean and max cover every call)
TIMES_KEPT = 10_000


@dataclass
class NodeStats:
    """Per-node counters and processing times. Memory stays bounded on a run of any length: the
    mean and the max are exact over every call, the p99 is over the last :data:`TIMES_KEPT` calls.
    The first call is also reported alone (``proc_ms_first``): it includes one-time work such as
    loading or compiling numba kernels, which can put the mean above the p99 on a short run.
    ``first_output_s`` is when the node first emitted, in seconds since the process imported
    navflow's runtime (for ``navflow run``, its first line): the start-up latency of each stage.
    In a process that runs several graphs (a study, a test session) it counts the earlier ones too."""

    calls: int = 0
    msgs_in: int = 0
    msgs_out: int = 0
    errors: int = 0
    times: deque = field(default_factory=lambda: deque(maxlen=TIMES_KEPT))
    timed: int = 0
    time_sum: float = 0.0
    time_max: float = 0.0
    time_first: float = 0.0
    first_out_at: float | None = None  # perf_counter() when the node first emitted
    ticks_skipped: int = 0  # a real-time source's periods given up after it fell behind its rate

    def add_time(self, dt: float) -> None:
        if not self.timed:
            self.time_first = dt
        self.times.append(dt)
        self.timed += 1
        self.time_sum += dt
        if dt > self.time_max:
            self.time_max = dt

    def summary(self, queues: dict[str, InputQueue]) -> dict[str, Any]:
        return {
            "calls": self.calls,
            "msgs_in": self.msgs_in,
            "msgs_out": self.msgs_out,
            "dropped": sum(q.dropped for q in queues.values()),
            "dropped_per_input": {k: q.dropped for k, q in queues.items()},
            "proc_ms_mean": self.time_sum / self.timed * 1e3 if self.timed else 0.0,
            "proc_ms_p99": float(np.percentile(np.fromiter(self.times, float), 99) * 1e3) if self.times else 0.0,
            "proc_ms_max": self.time_max * 1e3,
            "proc_ms_first": self.time_first * 1e3,
            "first_output_s": (self.first_out_at - nav_core.STARTED) if self.first_out_at is not None else None,
        }


@dataclass
class RunResult:
    """How a run ended. ``exit_code`` 0 = normal end (frames/duration reached, end of stream,
    StopPipeline, remote producers ended), 1 = a node failed (setup, process or teardown) or a
    producer was lost, 130 = interrupted (Ctrl-C, SIGINT; an executor used as a library, by a
    KeyboardInterrupt), 143 = SIGTERM."""

    reason: str
    exit_code: int
    ticks: int
    wall_s: float
    metrics: dict[str, dict[str, Any]]
    summary: dict[str, Any] = field(default_factory=dict)
    error_node: str | None = None
    transport: dict[str, Any] | None = None  # the inter-process transport's counters, if one ran
    #: the failing node's traceback (``navflow --debug run`` prints it; summary.json keeps it)
    error_traceback: str | None = None
    #: one line each, for stderr: a node's report() or outcome() that failed or clashed (run_graph)
    warnings: list[str] = field(default_factory=list)


def format_traceback(exc: BaseException) -> str:
    """``exc``'s traceback as text (what Python prints for it, without the trailing newline)."""
    import traceback

    return "".join(traceback.format_exception(exc)).rstrip()


class NodeRuntime:
    """A plugin instance with its input queues and counters (executor-private)."""

    def __init__(self, node: Node, plugin: Plugin):
        self.node = node
        self.plugin = plugin
        self.queues: dict[str, InputQueue] = {p: InputQueue(node.cls.inputs[p]) for p in node.inputs}
        self.stats = NodeStats()
        self.ended = False
        self.was_set_up = False  # setup() returned (setup_node)
        self.busy_since: float | None = None  # perf_counter() at the start of a process() in progress
        self.lock = threading.Lock()
        groups: dict[str, list[str]] = {}
        for p in node.inputs:
            g = node.cls.inputs[p].sync
            if g:
                groups.setdefault(g, []).append(p)
        self.sync_groups = [ports for ports in groups.values() if len(ports) > 1]
        self.triggers = [p for p, q in self.queues.items() if q.spec.policy == "fifo"]
        # hot-path lookups, resolved once
        self.is_source = bool(node.cls.source)
        self._trigger_bufs = [self.queues[p].buf for p in self.triggers]
        self._required_bufs = [q.buf for q in self.queues.values() if q.spec.required]
        self._outputs = {name: port.type for name, port in node.cls.outputs.items()}
        self._arg_names = tuple(node.cls.inputs)
        # one wired input that is the node's only one, a fifo without a sync group: the per-message
        # path of take_ready() (most nodes); None for every other node
        self._single = None
        if len(self._arg_names) == 1 and len(self.queues) == 1 and not self.sync_groups and self.triggers:
            self._single = (self.triggers[0], self.queues[self.triggers[0]])

    def push(self, port: str, msg: Message) -> None:
        with self.lock:
            self.queues[port].push(msg)

    def _sync_ready(self) -> bool:
        for ports in self.sync_groups:
            qs = [self.queues[p] for p in ports]
            while all(q.has_data for q in qs):
                keys = [self._key(q.peek()) for q in qs]
                target = max(keys)
                if all(self._match(k, target) for k in keys):
                    break
                for q, k in zip(qs, keys):
                    if not self._match(k, target):
                        q.buf.popleft()
                        q.dropped += 1
            else:
                return False
        return True

    def _key(self, msg: Message) -> int:
        return msg.header.seq if self.node.cls.sync_by == "seq" else msg.header.stamp_ns

    def _match(self, k: int, target: int) -> bool:
        if self.node.cls.sync_by == "seq":
            return k == target
        return target - k <= self.node.cls.sync_tolerance_ns

    def ready(self) -> bool:
        """True when the node should run now (caller holds no lock)."""
        with self.lock:
            if self.is_source:
                return not self.ended and all(self._required_bufs)
            return self._ready_locked()

    def _ready_locked(self) -> bool:
        for buf in self._trigger_bufs:
            if buf:
                break
        else:
            return False
        if not all(self._required_bufs):
            return False
        return self._sync_ready() if self.sync_groups else True

    def take_ready(self) -> dict[str, Message | None] | None:
        """``take_inputs()`` if ``ready()`` (None otherwise) under one acquisition of the lock; not
        for sources."""
        single = self._single
        with self.lock:
            if single is not None:  # ready() and take_inputs() of a lone fifo input, inlined
                port, q = single
                if not q.buf:
                    return None
                msg = q.buf.popleft()
                self.stats.msgs_in += 1
                return {port: msg}
            return self._take_locked() if self._ready_locked() else None

    def take_inputs(self) -> dict[str, Message | None]:
        with self.lock:
            return self._take_locked()

    def _take_locked(self) -> dict[str, Message | None]:
        args: dict[str, Message | None] = dict.fromkeys(self._arg_names)
        for p, q in self.queues.items():
            msg = q.take()
            if msg is not None:
                self.stats.msgs_in += 1
            args[p] = msg
        return args

    def call(self, args: dict[str, Message | None]) -> dict[str, Message]:
        t0 = self.busy_since = _perf_counter()  # read by the real-time executor's stall watchdog
        try:
            out = self.plugin.process(**args)
        finally:
            self.busy_since = None
        t1 = _perf_counter()
        stats = self.stats
        stats.add_time(t1 - t0)
        stats.calls += 1
        if gcpolicy.deferred:
            gcpolicy.called(self.node.id)
        if not out:
            return {}
        if type(out) is not dict:
            if not isinstance(out, dict):  # a message returned bare: 'Twist' object has no attribute 'items'
                raise TypeError(f"node {self.node.id!r}: process() must return a dict {{output port: message}} "
                                f"or None, got {type(out).__name__}")
        if stats.first_out_at is None:
            stats.first_out_at = t1
        outs = self._outputs
        for port, msg in out.items():
            want = outs.get(port)
            if want is None:
                from nav_core.errors import nearest

                near = nearest(str(port), list(outs))
                raise TypeError(f"node {self.node.id!r} emitted on unknown output {port!r} (outputs: "
                                f"{', '.join(outs) or 'none'}){f'; did you mean {near!r}?' if near else ''}")
            if not isinstance(msg, want):
                raise TypeError(f"node {self.node.id!r} output {port!r} must be {want.__name__}, "
                                f"got {type(msg).__name__}")
        stats.msgs_out += len(out)
        return out


def make_context(graph: Graph, node: Node, seed: int, report_dir: Path | None, executor: str,
                 clock_ns, tapped: bool = False) -> Context:
    """The node's :class:`Context`; ``tapped``: the executor hands every output to an observer
    (``on_output``), so every output counts as consumed."""
    tick = 1.0 / graph.spec.clock.rate_hz if executor == "lockstep" else None
    consumed = None if tapped else frozenset(e.src_port for e in graph.edges if e.src == node.id)
    wired = frozenset(e.dst_port for e in graph.edges if e.dst == node.id)
    return Context(pipeline=graph.name, node_id=node.id, robot=graph.robot, seed=seed, base_dir=graph.base_dir,
                   report_dir=report_dir, executor=executor, clock_ns=clock_ns, tick_s=tick,
                   consumed_outputs=consumed, connected_inputs=wired, param_dirs=node.value_dirs())


def node_seed(seed: int, node_id: str) -> int:
    """The seed of node ``node_id`` in a run of ``seed`` (>= 0): a pure function of the two, and
    distinct run seeds give a node distinct seeds.

    Below 2**31 it is ``(seed * 1_000_003 + h(node_id)) % 2**31``, the derivation the documented
    results were made with (a bijection of the seed there: 1_000_003 is odd). That alone aliased
    every 2**31 (``--seed 2147483648`` ran as ``--seed 0``): the multiples of 2**31 in the seed are
    kept on top, so a larger seed gets a seed of its own, >= 2**31 (numpy's generators take any
    size of integer).

    Examples
    --------
    >>> node_seed(0, "sim") != node_seed(2**31, "sim")
    True
    """
    low = (seed * 1_000_003 + sum((i + 1) * ord(c) for i, c in enumerate(node_id))) % (2**31)
    high = max(seed, 0) - max(seed, 0) % (2**31)  # (a negative seed, which the CLI refuses: as before)
    return high + low


def instantiate(graph: Graph, ids: list[str], seed: int, report_dir: Path | None, executor: str,
                clock_ns, tapped: bool = False) -> dict[str, NodeRuntime]:
    gcpolicy.expect(ids)
    rts = {}
    for nid in ids:
        node = graph.nodes[nid]
        ctx = make_context(graph, node, node_seed(seed, nid), report_dir, executor, clock_ns, tapped)
        try:
            plugin = node.cls(node.params, ctx)
        except NODE_ERRORS as e:  # named like a failed setup, not a bare exception out of the CLI
            raise NodeFailed(nid, e, f"({node.plugin}) could not be created") from e
        rts[nid] = NodeRuntime(node, plugin)
    return rts


def metrics_of(rts: dict[str, NodeRuntime]) -> dict[str, dict[str, Any]]:
    out = {nid: rt.stats.summary(rt.queues) for nid, rt in rts.items()}
    for nid, rt in rts.items():
        # what a node discarded itself (a recorder past its keep) is lost as a full queue's is
        out[nid]["dropped_by_node"] = rt.plugin.dropped_by_node
        out[nid]["dropped"] += rt.plugin.dropped_by_node
        if rt.is_source:  # periods a real-time source could not keep (0 under lockstep: no clock to miss)
            out[nid]["ticks_skipped"] = rt.stats.ticks_skipped
    return out
