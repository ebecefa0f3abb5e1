"""The real-time executor: every node on its own thread, driven by its inputs; sources at their rate.

Queues follow each input's declared policy (``latest`` ring of one, bounded ``fifo``) and count what
they drop. A node that raises stops the whole pipeline (so every motion sink's ``teardown`` stops
the robot) and the run exits non-zero. With a :class:`Transport` (the zenoh executor), only the
nodes placed on this host run here: outputs with consumers elsewhere are published, inputs fed from
elsewhere are subscribed, and the loss of a remote producer stops the run with an error.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable

from nav_core.executors.base import (NODE_ERRORS, STOP, NodeRuntime, RunResult, format_traceback, instantiate,
                                     metrics_of, setup_node)
from nav_core.errors import exception_text
from nav_core.graph import Graph, placed_on
from nav_core.plugin import EndOfStream, StopPipeline
from nav_core.transport import Transport, zenoh_error_text
from schemas.messages import Message


def host_of(graph: Graph, node_id: str) -> str | None:
    """Where a node runs: its ``host``, else the first declared host (None if none are declared)."""
    return placed_on(graph.spec, graph.nodes[node_id].host)


def _quiet_teardown(rt: NodeRuntime) -> None:
    """Teardown of a node whose setup failed: the setup's error is the one reported."""
    try:
        rt.plugin.teardown()
    except NODE_ERRORS:  # noqa: BLE001 - the setup failure already stopped the run and is reported
        return


class _Unwind(Exception):
    """A consumer run inline on this thread failed; the run is already stopping."""


#: a node in one process() call this long (not its first call, which may compile kernels) gets a
#: warning line on stderr; ``stall_timeout_s`` (``navflow run --stall-timeout``) fails the run
STALL_WARN_S = 2.0
#: after this long waiting for remote producers, one note line says who and where (s)
PEER_NOTE_S = 5.0
#: a node's first process() call may compile its numba kernels (seconds on an empty cache): it is
#: held to ``max(stall_timeout_s, FIRST_CALL_STALL_S)``, so a short timeout does not fail a healthy
#: cold start, while a first call that hangs is still caught
FIRST_CALL_STALL_S = 60.0


def _thread_in_process(plugin: Any) -> int | None:
    """The ident of the thread whose stack is inside ``plugin.process`` (looked up once, after a
    stall: the per-call path records no thread), or None."""
    for tid, frame in sys._current_frames().items():
        f = frame
        while f is not None:
            if f.f_code.co_name == "process" and f.f_locals.get("self") is plugin:
                return tid
            f = f.f_back
    return None


class RealtimeExecutor:
    """Threads per node; with ``inline=True`` (the default) a producer runs an idle consumer's work
    on its own thread (run-to-completion, no thread wake-up on the hop); a busy consumer gets the
    message queued and is woken on its own thread, so queue policies and drop counters still hold.
    A source with a wired input (an actuator driver, the simulator) never runs others inline: its
    loop, and its command watchdog, keep their period whatever a stage downstream does.
    """

    name = "realtime"

    def __init__(self, graph: Graph, seed: int = 0, report_dir: Path | None = None,
                 host: str | None = None, transport: Transport | None = None, peer_timeout_s: float = 30.0,
                 on_output: Callable[[str, str, Message], None] | None = None, inline: bool | None = None,
                 stall_timeout_s: float | None = None, stall_warn_s: float | None = STALL_WARN_S):
        self.graph = graph
        self.stall_timeout_s = stall_timeout_s
        self.stall_warn_s = stall_warn_s
        self._stall_warned: dict[str, float] = {}  # node -> busy_since of the call warned about
        self._stalled: str | None = None  # the node whose stuck call stopped the run
        self._stalled_thread: int | None = None  # the ident of the thread inside that call
        self.inline = graph.spec.dispatch == "inline" if inline is None else inline
        self.host = host
        self.transport = transport
        self.peer_timeout_s = peer_timeout_s
        self.on_output = on_output
        local = [n for n in graph.order if host is None or host_of(graph, n) == host]
        if host is not None and not local:
            raise ValueError(f"no node of pipeline {graph.name!r} is placed on host {host!r}")
        self._t0 = time.monotonic_ns()
        self.rts: dict[str, NodeRuntime] = instantiate(graph, local, seed, report_dir, self.name, self.now_ns,
                                                        tapped=on_output is not None)
        self._wake = {nid: threading.Event() for nid in self.rts}
        self._running = {nid: threading.Lock() for nid in self.rts}
        self._go = threading.Event()  # set once every node is set up: sources start emitting
        self._stop = threading.Event()
        # plain-attribute mirrors of _go and _stop for the per-message path (Event.is_set is a
        # Python call, ~10x dearer after a wake-up); written just before the events are set
        self._started = False
        self._halted = False
        self._lock = threading.Lock()
        self._reason: str | None = None
        self._code = 0
        self._err_node: str | None = None
        self._tb: str | None = None  # the failure's traceback
        self._emitted = {nid: 0 for nid in self.rts if self.rts[nid].node.is_source}
        # actuator sources (a source with a wired input: a driver taking commands, the simulator)
        # never run other nodes on their own thread: a slow or hung stage downstream would hold the
        # driver's loop, and with it its command watchdog. Their consumers are woken on their own
        # threads (one wake-up per hop, ~50 us); pure sensor sources still run them inline.
        self._announced: set[str] = set()  # local nodes whose normal end was announced to the peers
        self._handoff = frozenset(nid for nid, rt in self.rts.items()
                                  if rt.node.is_source and any(e.dst == nid for e in graph.edges))
        self._busy = {nid: False for nid in self.rts}
        # routing: (src, port) -> local consumers, and remote publishers
        self._local: dict[tuple[str, str], list[tuple[str, str]]] = {}
        self._remote: dict[tuple[str, str], Callable[[Message], None]] = {}
        self.remote_producers: set[str] = set()
        self.remote_ended: dict[str, str] = {}  # remote producer -> the reason it ended with
        for e in graph.edges:
            if e.dst in self.rts and e.src in self.rts:
                self._local.setdefault((e.src, e.src_port), []).append((e.dst, e.dst_port))
            elif e.dst in self.rts:
                self.remote_producers.add(e.src)
        self._routes: dict[str, dict[str, tuple[tuple[tuple[str, str], ...], Callable[[Message], None] | None]]] = {}
        self._build_routes()

    def _build_routes(self) -> None:
        """src -> port -> (local consumers, remote publisher or None): one lookup per output."""
        routes: dict[str, dict] = {nid: {} for nid in self.rts}
        for (src, port), dsts in self._local.items():
            routes[src][port] = (tuple(dsts), None)
        for (src, port), pub in self._remote.items():
            routes[src][port] = (routes[src].get(port, ((), None))[0], pub)
        self._routes = routes

    def now_ns(self) -> int:
        return time.monotonic_ns() - self._t0

    # stopping -------------------------------------------------------------------------------
    def stop(self, reason: str, code: int = 0, node: str | None = None, exc: BaseException | None = None) -> None:
        with self._lock:
            if self._reason is None:
                self._reason, self._code, self._err_node = reason, code, node
                self._tb = format_traceback(exc) if exc is not None else None
        self._halted = True
        self._stop.set()
        for ev in self._wake.values():
            ev.set()

    def _teardown_failed(self, nid: str, e: BaseException) -> None:
        """A teardown raised: the run fails (exit 1) even if its outcome was decided already as a
        normal end (a teardown comes after it); an earlier failure or an interrupt stays.

        It does not stop a run still going: only a source that ended (end of stream, its frame
        count) is torn down before the end, and stopping then cut off the consumers still working
        through its last messages (a full test run once failed that way)."""
        with self._lock:
            if self._code == 0:
                self._reason, self._code, self._err_node = f"node '{nid}' teardown failed: {exception_text(e)}", 1, nid
                self._tb = format_traceback(e)

    # delivery -------------------------------------------------------------------------------
    def _enqueue(self, dst: str, port: str, msg: Message) -> None:
        self.rts[dst].push(port, msg)
        self._wake[dst].set()

    def _inlet(self, dst: str, port: str) -> tuple[Callable[[Message], None], Callable[[], None] | None]:
        """``(deliver, after)`` of a remote input for the transport: ``deliver`` queues one message
        on ``dst``'s ``port``; ``after``, once the transport queued a batch, runs ``dst`` here (on
        the transport's receive thread, never zenoh's) if it is idle, so a remote message wakes one
        thread, not two; a busy or non-inline consumer is woken on its own thread instead. Both
        are closures with their lookups done (the per-message path, ~10x slower after a wake-up)."""
        rt = self.rts[dst]
        q, lock = rt.queues[port], rt.lock
        push = q.push

        def deliver(msg: Message) -> None:
            with lock:
                push(msg)

        if rt.is_source:
            return deliver, None  # a source reads its (latest) inputs on its own thread, at its own rate
        wake = self._wake[dst]
        if not self.inline:
            return deliver, wake.set
        acquire, release = self._running[dst].acquire, self._running[dst].release
        drain = self._drain if rt._single is None else self._drain_single
        ex = self

        def after() -> None:
            if not (ex._started and acquire(False)):
                wake.set()  # before the start (setup still running) or busy: its own thread runs it
                return
            try:
                drain(dst, rt)
            except _Unwind:
                pass  # a consumer run inline further down failed and already stopped the run
            except EndOfStream:
                rt.ended = True
            except StopPipeline as e:
                self.stop(f"stopped: {e}" if str(e) else "stopped")
            except NODE_ERRORS as e:
                rt.stats.errors += 1
                self.stop(f"node '{dst}' failed: {exception_text(e)}", 1, dst, exc=e)
            finally:
                release()

        return deliver, after

    def _push_local(self, dst: str, port: str, msg: Message) -> None:
        rt = self.rts[dst]
        rt.push(port, msg)
        if self.inline and not rt.is_source and self._running[dst].acquire(blocking=False):
            try:
                if rt._single is None:
                    self._drain(dst, rt)
                else:  # a lone fifo input (most nodes): the remote inlet's fast path, here too
                    self._drain_single(dst, rt)
            except _Unwind:
                raise
            except StopPipeline as e:  # a normal end requested by the consumer
                self.stop(f"stopped: {e}" if str(e) else "stopped")
                raise _Unwind() from e
            except EndOfStream:
                rt.ended = True
            except NODE_ERRORS as e:
                rt.stats.errors += 1
                self.stop(f"node '{dst}' failed: {exception_text(e)}", 1, dst, exc=e)
                raise _Unwind() from e
            finally:
                self._running[dst].release()
        else:
            self._wake[dst].set()

    def _deliver(self, src: str, out: dict[str, Message]) -> None:
        routes, on_output = self._routes[src], self.on_output
        push = self._enqueue if src in self._handoff else self._push_local
        for port, msg in out.items():
            if on_output is not None:
                on_output(src, port, msg)
            route = routes.get(port)
            if route is not None:
                local, pub = route
                for dst, dport in local:
                    push(dst, dport, msg)
                if pub is not None:
                    pub(msg)

    def _drain(self, nid: str, rt: NodeRuntime) -> None:
        """Run a (non-source) node while it is ready: what ``while rt.ready(): _run_once()`` does,
        with one lock acquisition per run for the check and the take (``take_ready``)."""
        take, call, busy, stopped = rt.take_ready, rt.call, self._busy, self._stop.is_set
        while not stopped():
            busy[nid] = True
            try:
                args = take()
                if args is None:
                    return
                out = call(args)
                if out:
                    self._deliver(nid, out)
            finally:
                busy[nid] = False

    def _drain_single(self, nid: str, rt: NodeRuntime) -> None:
        """:meth:`_drain` of a node whose only input is one fifo without a sync group (most nodes;
        ``rt._single``), with ``take_ready`` inlined: the per-message path of a remote input."""
        port, q = rt._single
        buf, lock, stats, call, busy = q.buf, rt.lock, rt.stats, rt.call, self._busy
        while not self._halted:
            busy[nid] = True  # before the take: _idle() never sees the message in neither place
            try:
                with lock:
                    if not buf:
                        return
                    msg = buf.popleft()
                    stats.msgs_in += 1
                out = call({port: msg})
                if out:
                    self._deliver(nid, out)
            finally:
                busy[nid] = False

    def _run_once(self, nid: str, rt: NodeRuntime) -> None:
        self._busy[nid] = True
        try:
            out = rt.call(rt.take_inputs())
            self._deliver(nid, out)
        finally:
            self._busy[nid] = False

    # threads --------------------------------------------------------------------------------
    def _source_thread(self, nid: str, rt: NodeRuntime, max_emits: int | None, ready: threading.Event) -> None:
        """A source's whole life on its own thread: setup, wait for the start, emit, teardown.

        Thread-affine resources (a GL context, a camera handle) are opened, used and closed by
        the same thread.
        """
        try:
            setup_node(rt)
        except NODE_ERRORS as e:
            self.stop(f"node '{nid}' failed in setup: {exception_text(e)}", 1, nid, exc=e)
            _quiet_teardown(rt)  # release what a half-done setup opened (teardown is idempotent)
            ready.set()
            return
        ready.set()
        try:
            self._go.wait()
            if not self._stop.is_set():
                self._guard(nid, lambda: self._source_loop(nid, rt, max_emits))
                self._announce_end(nid, rt, max_emits)
        finally:
            try:
                rt.plugin.teardown()
            except NODE_ERRORS as e:  # an earlier failure stays; after a normal end, this one is reported
                self._teardown_failed(nid, e)

    def _source_loop(self, nid: str, rt: NodeRuntime, max_emits: int | None) -> None:
        period = 1.0 / max(rt.plugin.rate_hz(), 1e-6)
        nxt = time.monotonic()
        while not self._stop.is_set():
            if rt.ready():
                try:
                    self._run_once(nid, rt)
                except StopPipeline:  # the tick that ended the run ran (the simulator stepped): it counts
                    self._emitted[nid] += 1
                    raise
                except _Unwind:  # a consumer run inline on this thread ended the run (or failed: not counted)
                    if self._code == 0:
                        self._emitted[nid] += 1
                    raise
                self._emitted[nid] += 1
                if max_emits is not None and self._emitted[nid] >= max_emits:
                    rt.ended = True
                    return
            nxt += period
            delay = nxt - time.monotonic()
            if delay < -period:  # fell behind: do not try to catch up with a burst; count what was lost
                rt.stats.ticks_skipped += int(-delay / period)
                nxt = time.monotonic()
            elif delay > 0:
                self._stop.wait(delay)

    def _stage_loop(self, nid: str, rt: NodeRuntime) -> None:
        wake, running = self._wake[nid], self._running[nid]
        while not self._stop.is_set():
            wake.wait(0.2)
            wake.clear()
            with running:
                self._drain(nid, rt)

    def _guard(self, nid: str, fn: Callable[[], None]) -> None:
        try:
            fn()
        except EndOfStream:
            self.rts[nid].ended = True
        except _Unwind:
            pass  # a consumer failed inline on this thread and already stopped the run
        except StopPipeline as e:
            self.stop(f"stopped: {e}" if str(e) else "stopped")
        except NODE_ERRORS as e:
            self.rts[nid].stats.errors += 1
            self.stop(f"node '{nid}' failed: {exception_text(e)}", 1, nid, exc=e)

    def _idle(self) -> bool:
        """All local sources ended and nothing left to process."""
        return (all(rt.ended for rt in self.rts.values() if rt.node.is_source) and self._stages_idle()
                and self._remote_ended())

    def _remote_all_ended(self) -> bool:
        """Every remote producer announced a normal end, and no local stage is running or has input."""
        return bool(self.remote_producers) and self._remote_ended() and self._stages_idle()

    def _remote_ended(self) -> bool:
        return all(p in self.remote_ended for p in self.remote_producers)

    def _stages_idle(self) -> bool:
        """No node is running and no stage (non-source) has input waiting."""
        return not any(self._busy[n] or (not rt.node.is_source and rt.ready()) for n, rt in self.rts.items())

    def _on_remote_end(self, node: str, reason: str) -> None:
        self.remote_ended[node] = reason
        for ev in self._wake.values():
            ev.set()

    @staticmethod
    def _warn_transport(problems: list[str], start: int, warned: set[str]) -> int:
        """One stderr line for the first problem the transport kept per key (a sample that did not
        decode, a delivery that raised): the sample was dropped and counted, the run goes on
        (issue 2: a corrupt payload never stops a node), and summary.json has the counts."""
        end = len(problems)
        for text in problems[start:end]:
            key = text.split(": ", 1)[0]
            if key not in warned:
                warned.add(key)
                print(f"navflow: warning: {text} (sample dropped; later ones on this key are only counted, "
                      f"summary.json 'transport')", file=sys.stderr, flush=True)
        return end

    def _check_stalls(self) -> bool:
        """The watchdog, on the main loop's 20 ms beat: a node stuck in one ``process()`` call.

        Past ``stall_warn_s`` (a call after the node's first) one warning line per stuck call; past
        ``stall_timeout_s`` (a first call: :data:`FIRST_CALL_STALL_S` at least) the run fails naming
        the node (exit 1): every other node is torn down,
        so a motion sink commands zero, while the stuck thread cannot be stopped from outside.
        Returns True when it stopped the run."""
        now = time.perf_counter()
        for nid, rt in self.rts.items():
            since = rt.busy_since
            if since is None:
                continue
            stuck = now - since
            first = rt.stats.calls == 0
            limit = self.stall_timeout_s
            if limit is not None and first:
                limit = max(limit, FIRST_CALL_STALL_S)
            if limit is not None and stuck > limit:
                self._stalled = nid
                self._stalled_thread = _thread_in_process(rt.plugin)
                why = (f"node '{nid}' stalled: {'its first' if first else 'one'} process() call has run "
                       f"{stuck:.1f} s (stall timeout {limit:g} s)")
                # said now, not only in the run's last line after the teardown budget
                print(f"navflow: {why}: stopping the run (every other node is torn down)", file=sys.stderr, flush=True)
                self.stop(why, 1, nid)
                return True
            if (self.stall_warn_s is not None and stuck > self.stall_warn_s and not first
                    and self._stall_warned.get(nid) != since):
                self._stall_warned[nid] = since
                print(f"navflow: warning: node '{nid}' has been in one process() call for {stuck:.1f} s "
                      f"(stalled? --stall-timeout S fails the run)", file=sys.stderr, flush=True)
        return False

    def _stop_requested(self) -> bool:
        """Stop the run if a stop was asked for from outside (``navflow run``'s signal handler)."""
        if STOP.pending():
            self.stop(STOP.reason, STOP.code)
            return True
        return False

    def _wait_for_peers(self, nodes: list[str]) -> list[str]:
        """The transport's ``wait_for_peers`` in slices of 0.1 s, so that a stop request (a signal)
        ends the wait within one slice, not after ``--peer-timeout``."""
        t0 = time.monotonic()
        deadline = t0 + self.peer_timeout_s
        said = False
        while True:
            missing = self.transport.wait_for_peers(nodes, min(0.1, max(0.0, deadline - time.monotonic())))
            if not missing or STOP.pending() or time.monotonic() >= deadline:
                return missing
            if not said and time.monotonic() - t0 >= PEER_NOTE_S:  # a silent wait looked like a hang
                said = True
                print(f"navflow: note: host '{self.host}' is waiting for {self._peers_text(missing)} "
                      f"(up to {self.peer_timeout_s:g} s, --peer-timeout)", file=sys.stderr, flush=True)

    def _peers_text(self, missing: list[str]) -> str:
        """``node 'sim' of host 'robot' (listen tcp/...)``: who is missing and where this host looks."""
        by_host: dict[str | None, list[str]] = {}
        for n in missing:
            by_host.setdefault(host_of(self.graph, n), []).append(n)
        mine = self.graph.spec.hosts.get(self.host) if self.host else None
        where = ""
        if mine is not None:
            eps = [f"{k} {', '.join(v)}" for k, v in (("listening on", mine.listen), ("connecting to", mine.connect)) if v]
            where = f"; this host is {' and '.join(eps)}" if eps else ""
        return "; ".join(f"{', '.join(repr(n) for n in ns)} of host '{h}'" for h, ns in by_host.items()) + where

    def _congestion(self, src: str, port: str) -> str | None:
        """``"drop"`` for an output every remote consumer keeps only the newest message of (a
        ``latest`` input, or a ``fifo`` of depth 1: a camera frame). While the link's queue is full
        (a frozen peer, a saturated link) zenoh then discards the sample being sent instead of
        blocking the producing node, which on the robot may be the driver that also applies the
        motion commands; for a periodic stream the next sample takes its place. None (the
        transport's default, ``block``: nothing lost, the sender waits) as soon as one remote
        consumer queues more than one message: that producer can still be held up by such a peer."""
        remote = [e for e in self.graph.edges if e.src == src and e.src_port == port and e.dst not in self.rts]

        def newest_only(e) -> bool:
            spec = self.graph.nodes[e.dst].cls.inputs[e.dst_port]
            return spec.policy == "latest" or spec.depth == 1

        return "drop" if remote and all(newest_only(e) for e in remote) else None

    def _on_lost(self, node: str) -> None:
        self.stop(f"producer '{node}' (host {host_of(self.graph, node)}) was lost", 1, node)

    def _on_duplicate(self, node: str, sessions: list[str]) -> None:
        """A node announced by two processes: another run of this pipeline on the same endpoints, or
        a host started twice. Their data would mix into this run's: stop (the robot stops)."""
        host = host_of(self.graph, node) if node in self.graph.nodes else None  # another version's node
        where = f"host {host}" if host else "a host this pipeline does not place it on"
        self.stop(f"node '{node}' ({where}) is announced by {len(sessions)} processes (zenoh sessions "
                  f"{', '.join(s[:8] for s in sessions)}): is another run of pipeline '{self.graph.name}' using "
                  f"these endpoints, or {'host ' + host if host else 'a host'} started twice? Give each run its "
                  f"own endpoints", 1, node if host else None)

    def _announce_end(self, nid: str, rt: NodeRuntime, max_emits: int | None) -> None:
        """A local source that ended normally says so at once (not only when this host's run ends):
        a consumer host then ends in turn, and its end lets this host end. Without it, a split
        pipeline with a cycle across hosts (sim -> laptop -> range -> motion) waited for ever."""
        if self.transport is None or not rt.ended or self._code != 0 or nid in self._announced:
            return
        self._announced.add(nid)
        n = self._emitted.get(nid, 0)
        why = f"frames limit reached ({n})" if max_emits is not None and n >= max_emits else "end of stream"
        try:
            self.transport.finish(nid, why)
        except Exception:  # the run's own end announces it again; the peers see a loss at worst
            self._announced.discard(nid)

    def run(self, frames: int | None = None, duration_s: float | None = None,
            progress: Callable[[int, int | None], None] | None = None) -> RunResult:
        t0 = time.perf_counter()
        switch = sys.getswitchinterval()
        sys.setswitchinterval(min(switch, 0.0005))  # hand the GIL over sooner to woken node threads
        started: list[NodeRuntime] = []
        threads: list[threading.Thread] = []
        transport_stats: dict | None = None
        try:
            opened = True
            if self.transport is not None:
                try:
                    self.transport.open(self.graph.name, self.host or "")
                except Exception as e:  # a port in use, an address not on this machine: no node starts
                    opened = False
                    self.stop(f"host '{self.host}': the zenoh session did not open: {zenoh_error_text(e)}", 1, exc=e)
            if self.transport is not None and opened:
                for e in self.graph.edges:
                    if e.src in self.rts and e.dst not in self.rts and (e.src, e.src_port) not in self._remote:
                        self._remote[(e.src, e.src_port)] = self.transport.publisher(
                            e.src, e.src_port, congestion=self._congestion(e.src, e.src_port))
                    if e.dst in self.rts and e.src not in self.rts:
                        # queue each message, then run the idle consumer on the transport's receive
                        # thread (one thread wake per hop); zenoh's own threads never run node code
                        deliver, after = self._inlet(e.dst, e.dst_port)
                        self.transport.subscribe(e.src, e.src_port, deliver, after=after,
                                                 expect=self.rts[e.dst].node.cls.inputs[e.dst_port].type)
                self._build_routes()
            for nid, rt in self.rts.items():
                if rt.node.is_source:
                    continue
                if self._stop.is_set() or self._stop_requested():  # the session did not open, or a signal
                    break
                try:
                    setup_node(rt)
                except NODE_ERRORS as e:
                    self.stop(f"node '{nid}' failed in setup: {exception_text(e)}", 1, nid, exc=e)
                    _quiet_teardown(rt)  # release what a half-done setup opened
                    break
                except KeyboardInterrupt:  # a setup given up on (a third signal): torn down like a failed one
                    started.append(rt)
                    raise
                started.append(rt)
            if not self._stop.is_set():
                readies = []
                for nid, rt in self.rts.items():
                    if rt.node.is_source:
                        ev = threading.Event()
                        th = threading.Thread(target=self._source_thread, args=(nid, rt, frames, ev),
                                              name=f"navflow:{nid}", daemon=True)
                        threads.append(th)
                        readies.append(ev)
                        th.start()
                for ev in readies:
                    while not ev.wait(0.05) and not STOP.pending():
                        pass
                self._stop_requested()
            if self.transport is not None and not self._stop.is_set():
                if hasattr(self.transport, "on_duplicate"):
                    self.transport.on_duplicate = self._on_duplicate
                for nid in self.rts:
                    self.transport.announce(nid)
                missing = self._wait_for_peers(sorted(self.remote_producers))
                if not self._stop_requested() and missing:
                    self.stop(f"remote producers not found within {self.peer_timeout_s:g} s: "
                              f"{self._peers_text(missing)} (is that host running and reachable?)", 1)
                for src in sorted(self.remote_producers):
                    self.transport.watch(src, self._on_lost)
                    self.transport.watch_end(src, self._on_remote_end)
            if not self._stop.is_set():
                # the run clock starts with the first tick, not before setup (opening a simulator or
                # a camera takes a while): a source stamping tick * period stays in step with it
                self._t0 = time.monotonic_ns()
                for nid, rt in self.rts.items():
                    if rt.node.is_source:
                        continue
                    th = threading.Thread(target=self._guard, args=(nid, lambda n=nid, r=rt: self._stage_loop(n, r)),
                                          name=f"navflow:{nid}", daemon=True)
                    threads.append(th)
                    th.start()
                self._started = True
                self._go.set()
            deadline = None if duration_s is None else time.monotonic() + duration_s
            problems = getattr(self.transport, "callback_errors", None)
            reported, warned = 0, set()
            while not self._stop.is_set():
                self._stop.wait(0.02)
                if self._stop_requested() or self._check_stalls():
                    break
                if problems is not None and len(problems) > reported:  # dropped, counted: say so once per key
                    reported = self._warn_transport(problems, reported, warned)
                if deadline is not None and time.monotonic() >= deadline:
                    self.stop(f"duration limit reached ({duration_s:g} s)")
                elif self._remote_all_ended() and not self._idle():
                    # every producer on other hosts ended normally: this host's consumers of theirs get
                    # nothing more (the robot of a split pipeline would stand blind until its time limit)
                    self._stop.wait(0.02)  # let in-flight deliveries land before the final check
                    if self._remote_all_ended():
                        why = "; ".join(f"{n}: {r}" for n, r in sorted(self.remote_ended.items()))
                        self.stop(f"remote producers ended ({why})")
                elif self._idle():
                    self._stop.wait(0.02)  # let in-flight deliveries land before the final check
                    if self._idle():
                        ended = frames is not None and all(v >= frames for v in self._emitted.values())
                        if ended:
                            self.stop("frames limit reached")  # the count is the run's line (and summary.json's ticks)
                        elif self.remote_ended:
                            why = "; ".join(f"{n}: {r}" for n, r in sorted(self.remote_ended.items()))
                            self.stop(f"end of stream (remote producers ended: {why})")
                        else:
                            self.stop("end of stream")
                if progress is not None and frames:
                    progress(min(self._emitted.values(), default=0), frames)
        except KeyboardInterrupt:  # navflow run's third signal (its first one decides the code), or a library's Ctrl-C
            self.stop(*STOP.interrupted())
        finally:
            self._halted = True
            self._stop.set()
            self._started = True
            self._go.set()  # release source threads still waiting, so they tear down
            for ev in self._wake.values():
                ev.set()
            # one budget for every thread, not 5 s each; after a stall the stuck thread will not
            # finish, so waiting for it would only hold the motion sink's stop back: 0.5 s before
            # the teardowns, the rest of the 5 s after them (a healthy source closing its camera)
            budget_end = time.monotonic() + 5.0
            deadline = budget_end - 4.5 if self._stalled else budget_end
            gave_up = False
            try:
                for th in threads:
                    th.join(timeout=max(0.0, deadline - time.monotonic()))
            except KeyboardInterrupt:  # navflow run's third signal: stop waiting, still tear the nodes down
                deadline, gave_up = time.monotonic(), True
            STOP.tearing_down = True  # navflow run's further signals no longer raise (base.StopRequest)
            for rt in reversed(started):
                # wait (within the budget) for a run still in progress on another thread, so a node
                # is never torn down while its process() runs; a motion sink stops either way
                lock = self._running[rt.node.id]
                try:
                    held = lock.acquire(timeout=max(0.0, deadline - time.monotonic()))
                except KeyboardInterrupt:  # the third signal, as above
                    held, deadline, gave_up = False, time.monotonic(), True
                try:
                    rt.plugin.teardown()
                except NODE_ERRORS as e:  # keep tearing the others down; report the first failure
                    self._teardown_failed(rt.node.id, e)
                finally:
                    if held:
                        lock.release()
            if self._stalled and not gave_up:  # the motion sink is stopped; the other threads end now
                # wait for every thread but those the stuck call holds (the one inside it and, when it
                # runs inline elsewhere, the node's own, which waits for its lock): waiting for them
                # waited out the whole budget every time. The node's teardown may just have released
                # the call (a driver's close ends a blocked read): 0.25 s for it to return, and then
                # for its threads too (a source that ran it inline still has its teardown to do)
                stuck_rt, own = self.rts[self._stalled], f"navflow:{self._stalled}"
                held = [th for th in threads if th.ident == self._stalled_thread or th.name == own]
                try:
                    for th in threads:
                        if th not in held:
                            th.join(timeout=max(0.0, budget_end - time.monotonic()))
                    for th in held:
                        th.join(timeout=max(0.0, min(0.25, budget_end - time.monotonic())))
                    if stuck_rt.busy_since is None:  # the call returned: its thread's own teardown may follow
                        for th in held:
                            th.join(timeout=max(0.0, budget_end - time.monotonic()))
                except KeyboardInterrupt:  # the third signal: stop waiting
                    pass
            if self.transport is not None:
                stats = getattr(self.transport, "stats", None)
                transport_stats = stats() if stats is not None else None
                # a normal end, or this host stopped by its operator (SIGINT / SIGTERM: the reason
                # says which): peers consuming our outputs finish instead of reporting a lost producer
                if self._code in (0, 130, 143):
                    for nid in [n for n in self.rts if n not in self._announced]:
                        try:
                            self.transport.finish(nid, self._reason or "stopped")
                        except Exception as e:  # the run's outcome stands; the peers will see a loss
                            self._reason = f"{self._reason}; could not announce the end: {e}"
                self.transport.close()
            sys.setswitchinterval(switch)
        ticks = max(self._emitted.values(), default=0)
        return RunResult(self._reason or "stopped", self._code, ticks, time.perf_counter() - t0,
                         metrics_of(self.rts), error_node=self._err_node, transport=transport_stats,
                         error_traceback=self._tb)
