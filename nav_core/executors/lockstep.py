"""The lockstep executor: one logical clock, nodes run in topological order each tick.

Per tick: the logical clock advances by ``1 / clock.rate_hz``; every source whose required inputs
have data runs once; then every other node runs once per ready set of inputs, in topological
order, so messages flow down the graph within the tick. ``latest`` edges that close a loop (motion
-> simulator) carry the previous tick's value. Nothing here reads the wall clock or a thread
scheduler: the same graph, inputs and seed give bit-identical outputs.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Callable

from nav_core.executors.base import (NODE_ERRORS, STOP, NodeFailed, NodeRuntime, RunResult, format_traceback,
                                     instantiate, metrics_of, setup_node)
from nav_core.errors import exception_text
from nav_core.graph import Graph
from nav_core.plugin import EndOfStream, StopPipeline
from schemas.messages import Message


class LockstepExecutor:
    name = "lockstep"

    def __init__(self, graph: Graph, seed: int = 0, report_dir: Path | None = None,
                 on_output: Callable[[str, str, Message], None] | None = None):
        self.graph = graph
        self.seed = seed
        self.dt_ns = int(round(1e9 / graph.spec.clock.rate_hz))
        self.tick = 0
        self.on_output = on_output
        self.rts: dict[str, NodeRuntime] = instantiate(graph, graph.order, seed, report_dir, self.name,
                                                        self.now_ns, tapped=on_output is not None)
        self._consumers = {(e.src, e.src_port): [] for e in graph.edges}
        for e in graph.edges:
            self._consumers[(e.src, e.src_port)].append((e.dst, e.dst_port))

    def now_ns(self) -> int:
        return self.tick * self.dt_ns

    def _deliver(self, src: str, out: dict[str, Message]) -> None:
        for port, msg in out.items():
            if self.on_output is not None:
                self.on_output(src, port, msg)
            for dst, dport in self._consumers.get((src, port), ()):
                self.rts[dst].push(dport, msg)

    def _run_node(self, nid: str, rt: NodeRuntime) -> None:
        try:
            out = rt.call(rt.take_inputs())
        except (EndOfStream, StopPipeline):
            raise
        except NODE_ERRORS as e:
            rt.stats.errors += 1
            raise NodeFailed(nid, e) from e
        self._deliver(nid, out)

    def step(self) -> bool:
        """Run one tick. Returns False (and counts no tick) once every source has ended. A tick in
        which a node ends the run (:class:`StopPipeline`: the simulator's time limit, the goal) ran,
        the simulator stepped and recorded its pose in it: it counts (``ticks`` was one short)."""
        sources = [rt for rt in self.rts.values() if rt.node.is_source]
        if sources and all(rt.ended for rt in sources):
            return False
        try:
            emitted = self._run_tick()
        except StopPipeline:
            self.tick += 1
            raise
        if sources and not emitted and all(rt.ended for rt in sources):
            return False
        self.tick += 1
        return True

    def _run_tick(self) -> bool:
        """Every node of one tick, in topological order; whether a source emitted."""
        emitted = False
        for nid in self.graph.order:
            rt = self.rts[nid]
            if rt.node.is_source:
                if not rt.ended and rt.ready():
                    try:
                        self._run_node(nid, rt)
                        emitted = True
                    except EndOfStream:
                        rt.ended = True
            else:
                guard = 0
                while rt.ready():
                    try:
                        self._run_node(nid, rt)
                    except EndOfStream as e:  # only sources end streams
                        raise NodeFailed(nid, RuntimeError(f"EndOfStream raised by a non-source node: {e}")) from e
                    guard += 1
                    if guard > 10_000:
                        raise NodeFailed(nid, RuntimeError("node ran 10000 times in one tick (feedback storm?)"))
        return emitted

    # manual stepping (studies, replays, tests): ``with ex: ex.step(); ...`` ---------------------
    def start(self) -> None:
        """Set every node up, in topological order (a failure tears down what was set up)."""
        self._started: list[NodeRuntime] = []
        for nid in self.graph.order:
            if STOP.pending():  # a stop asked for while the nodes were being set up
                return
            rt = self.rts[nid]
            try:
                setup_node(rt)
            except NODE_ERRORS as e:
                self._started.append(rt)  # torn down too: a half-done setup may hold resources
                self.close()  # the setup failure is the error reported
                raise NodeFailed(nid, e, "failed in setup") from e
            except KeyboardInterrupt:  # a setup given up on (a third signal): torn down like a failed one
                self._started.append(rt)
                raise
            self._started.append(rt)

    def close(self) -> str | None:
        """Tear down every started node in reverse order; returns the first teardown failure (its
        node is :attr:`teardown_failed_node`)."""
        failure = None
        self.teardown_failed_node: str | None = None
        self.teardown_traceback: str | None = None
        STOP.tearing_down = True  # navflow run's further signals no longer raise (base.StopRequest)
        for rt in reversed(getattr(self, "_started", [])):
            try:
                rt.plugin.teardown()
            except NODE_ERRORS as e:  # keep tearing the others down
                if failure is None:
                    failure = f"node '{rt.node.id}' teardown failed: {exception_text(e)}"
                    self.teardown_failed_node = rt.node.id
                    self.teardown_traceback = format_traceback(e)
        self._started = []
        return failure

    def __enter__(self) -> "LockstepExecutor":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def plugin(self, node_id: str):
        """The running plugin instance of a node (for studies that steer a simulator between ticks)."""
        return self.rts[node_id].plugin

    def run(self, frames: int | None = None, duration_s: float | None = None,
            progress: Callable[[int, int | None], None] | None = None) -> RunResult:
        limit = frames
        if duration_s is not None:
            limit = max(1, int(round(duration_s * 1e9 / self.dt_ns)))  # a positive duration runs a tick at least
            limit = min(limit, frames) if frames is not None else limit
        t0 = time.perf_counter()
        reason, code, err_node, tb = "", 0, None, None
        try:
            self.start()
            while True:
                if STOP.pending():
                    reason, code = STOP.reason, STOP.code
                    break
                if limit is not None and self.tick >= limit:
                    # the tick count is the run's own line (and summary.json's ticks)
                    reason = f"duration limit reached ({duration_s:g} s)" if duration_s is not None else "frames limit reached"
                    break
                if not self.step():
                    reason = "end of stream"
                    break
                if not self.graph.order:
                    reason = "empty pipeline"
                    break
                if progress is not None:
                    progress(self.tick, limit)
        except StopPipeline as e:
            reason = f"stopped: {e}" if str(e) else "stopped"
        except NodeFailed as e:
            reason, code, err_node, tb = str(e), 1, e.node, format_traceback(e.exc)
        except KeyboardInterrupt:  # navflow run's third signal (its first one decides the code), or a library's Ctrl-C
            reason, code = STOP.interrupted()
        finally:
            failure = self.close()
            if failure and code == 0:
                reason, code, err_node, tb = failure, 1, self.teardown_failed_node, self.teardown_traceback
        return RunResult(reason, code, self.tick, time.perf_counter() - t0, metrics_of(self.rts),
                         error_node=err_node, error_traceback=tb)
