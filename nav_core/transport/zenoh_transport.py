"""navflow's graph edges over zenoh 1.x: one session per process, keys derived from the graph.

Key expressions (never typed by hand; built by :func:`data_key` and :func:`alive_key`):

- data: ``navflow/<pipeline>/<node>/<port>`` — published by the producing node's process, one
  encoded message (:mod:`nav_core.codec`) per sample;
- presence: ``navflow/<pipeline>/@alive/<node>/<zid>`` — a liveliness token per local node,
  ending in the zenoh session id of the process that runs it. ``@alive`` is a zenoh *verbatim
  chunk*: the wildcard ``navflow/<pipeline>/*/<port>`` of a data subscriber can never match a
  presence key, and a node cannot be named ``@alive`` (names may not start with ``@``). The
  session id tells two processes that announce one node apart: zenoh merges tokens with one key,
  so a second run of the pipeline on the same endpoints (or a second laptop) was invisible, its
  data mixed into the first's, and the first one's loss went unnoticed. A node seen from two
  sessions is reported to ``on_duplicate``.

Presence is zenoh liveliness: a token disappears when its session closes, when the process dies
(its TCP link closes at once) or when the link lease (``transport/link/tx/lease``, 10 s by
default) expires after a network cut. :meth:`ZenohTransport.watch` turns that into ``on_lost``.

Data subscriptions have no Python callback: each has a zenoh FIFO channel and its own receive
thread, which calls ``deliver`` per message and ``after`` per batch (it may run node code; zenoh's
threads never do). ``on_lost`` and ``on_alive`` run on a zenoh thread and must only enqueue or set
a flag. A sample that does not decode is counted in ``decode_errors`` and dropped; an exception
raised by ``deliver`` or ``after`` is counted in ``deliver_errors`` and kept in
:attr:`callback_errors`, never raised into zenoh. The real-time executor polls that list (one stderr
warning per key; the run goes on) and writes :meth:`ZenohTransport.stats` to ``summary.json``.

Examples
--------
>>> with ZenohTransport({"a": {"listen": ["tcp/127.0.0.1:0"]}}) as t:  # doctest: +SKIP
...     t.open("demo", "a")
...     send = t.publisher("cam", "frame")
"""

from __future__ import annotations

import re
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any, Callable, Mapping

from nav_core.codec import DecodeError, decode, encode_into
from nav_core.transport.zenoh_config import build_config
from schemas.messages import Message

ROOT = "navflow"
ALIVE = "@alive"
END = "@end"
_CHUNK = re.compile(r"^[^/*$?#@\s][^/*$?#\s]*$")


def _chunk(kind: str, name: str) -> str:
    if not isinstance(name, str) or not _CHUNK.match(name):
        raise ValueError(
            f"{kind} name {name!r} cannot be a zenoh key chunk: it must be non-empty, must not start "
            "with '@' and must not contain '/', '*', '$', '?', '#' or whitespace"
        )
    return name


def data_key(pipeline: str, node: str, port: str) -> str:
    """``navflow/<pipeline>/<node>/<port>``, the key a node's output port publishes on."""
    return f"{ROOT}/{_chunk('pipeline', pipeline)}/{_chunk('node', node)}/{_chunk('port', port)}"


def alive_key(pipeline: str, node: str, zid: str) -> str:
    """``navflow/<pipeline>/@alive/<node>/<zid>``, the liveliness key of a node run by session ``zid``."""
    return f"{ROOT}/{_chunk('pipeline', pipeline)}/{ALIVE}/{_chunk('node', node)}/{_chunk('session id', zid)}"


def end_key(pipeline: str, node: str) -> str:
    """``navflow/<pipeline>/@end/<node>``: a node that finished normally says so here (UTF-8 reason)."""
    return f"{ROOT}/{_chunk('pipeline', pipeline)}/{END}/{_chunk('node', node)}"


class ZenohTransport:
    """The :class:`nav_core.transport.Transport` of the zenoh executor.

    Parameters
    ----------
    hosts : the pipeline's ``hosts:`` map (``{name: {listen: [...], connect: [...]}}``) or None
        for a single-host run; see :func:`nav_core.transport.zenoh_config.navflow_settings`.
    config_file : optional user zenoh config (JSON5), checked before the session opens.
    match_timeout_s : how long the first ``send`` on a key waits for a matching subscriber (s).
        Without the wait, messages put before zenoh has propagated the subscriber's interest are
        lost (measured-facts); after the first match no send waits again.
    congestion : ``"block"`` (default: a full link queue blocks the sender, nothing is dropped)
        or ``"drop"`` (zenoh drops the sample instead).
    end_grace_s : after a remote node's liveliness token disappears, how long to wait for its
        end announcement (``finish``) before reporting it lost (s).
    rx_capacity : capacity (samples) of each subscription's zenoh FIFO channel. The receive thread
        drains it completely after each ``after()``, so it only fills while one ``after()`` (a node
        run) lasts; when full, zenoh's network thread waits (back-pressure, nothing is lost).
    """

    def __init__(
        self,
        hosts: Mapping[str, Mapping[str, Any]] | None = None,
        config_file: str | Path | None = None,
        *,
        match_timeout_s: float = 2.0,
        congestion: str = "block",
        rx_capacity: int = 64,
        end_grace_s: float = 0.25,
    ):
        if congestion not in ("block", "drop"):
            raise ValueError(f"congestion must be 'block' or 'drop', got {congestion!r}")
        self.hosts = hosts
        self.config_file = config_file
        self.match_timeout_s = float(match_timeout_s)
        self.congestion = congestion
        self.rx_capacity = int(rx_capacity)
        self.end_grace_s = float(end_grace_s)
        self._threads: list[threading.Thread] = []
        self.pipeline = ""
        self.host: str | None = None
        self._session = None
        self._entities: list[Any] = []
        self._tokens: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._alive_cv = threading.Condition(self._lock)
        self._alive: set[str] = set()
        self._alive_in: dict[str, set[str]] = defaultdict(set)  # node -> session ids announcing it
        self._on_duplicate: Callable[[str, list[str]], None] | None = None
        self._duplicates: list[tuple[str, list[str]]] = []  # seen before on_duplicate was set
        self.zid = ""
        self._ended: dict[str, str] = {}  # node -> reason it finished with (normal end, not a loss)
        self._watchers: dict[str, list[tuple[Callable[[str], None], Callable[[str], None] | None]]] = defaultdict(list)
        self._end_watchers: dict[str, list[Callable[[str, str], None]]] = defaultdict(list)
        self.sent: dict[str, int] = defaultdict(int)
        self._rx_counts: list[tuple[str, list[int]]] = []  # (key, [count]) per subscription
        self.unmatched: dict[str, int] = defaultdict(int)
        self.congestion_of: dict[str, str] = {}  # key -> "block" / "drop", per publisher
        self.decode_errors = 0
        self.deliver_errors = 0
        self.callback_errors: list[str] = []

    @property
    def on_duplicate(self) -> Callable[[str, list[str]], None] | None:
        """Called ``(node, session ids)`` when a node is announced by more than one process (on a
        zenoh thread: it must only set a flag or stop). Duplicates seen before it is set (in the
        liveliness history, during set-up) are passed to it when it is."""
        return self._on_duplicate

    @on_duplicate.setter
    def on_duplicate(self, fn: Callable[[str, list[str]], None] | None) -> None:
        with self._lock:
            self._on_duplicate = fn
            pending, self._duplicates = self._duplicates, []
        for node, zids in pending if fn is not None else ():
            self._call("duplicate", fn, node, zids)

    @classmethod
    def for_host(
        cls, hosts: Mapping[str, Any], host: str, base_dir: str | Path | None = None, **kw: Any
    ) -> "ZenohTransport":
        """The transport of ``host``, with that host's ``zenoh_config`` file (relative to ``base_dir``)."""
        from nav_core.transport.zenoh_config import ZenohConfigError, config_path, host_entry

        if host not in hosts:
            raise ZenohConfigError(f"host {host!r} is not in the pipeline's hosts: map (known: {', '.join(sorted(hosts))})")
        cfg = host_entry(hosts[host]).get("zenoh_config")
        return cls(hosts, None if cfg is None else config_path(cfg, base_dir), **kw)

    # lifecycle ---------------------------------------------------------------------------------
    def open(self, pipeline: str, host: str | None = None) -> "ZenohTransport":
        """Open the zenoh session of ``host`` for ``pipeline`` (returns self)."""
        import zenoh

        if self._session is not None:
            raise RuntimeError("ZenohTransport is already open")
        _chunk("pipeline", pipeline)
        cfg = build_config(self.hosts, host, self.config_file)
        self.pipeline, self.host = pipeline, host
        self._session = zenoh.open(cfg)
        self.zid = str(self._session.zid())
        sub = self._session.liveliness().declare_subscriber(
            f"{ROOT}/{pipeline}/{ALIVE}/*/*", self._on_liveliness, history=True
        )
        self._entities.append(sub)
        self._entities.append(self._session.declare_subscriber(f"{ROOT}/{pipeline}/{END}/*", self._on_end))
        return self

    def close(self) -> None:
        """Undeclare everything and close the session; safe to call twice."""
        session, self._session = self._session, None
        if session is None:
            return
        for tok in self._tokens.values():
            tok.undeclare()
        self._tokens.clear()
        for ent in reversed(self._entities):
            ent.undeclare()  # closes the subscribers' channels: their receive threads return
        self._entities.clear()
        session.close()
        me = threading.current_thread()
        for th in self._threads:
            if th is not me:
                th.join(timeout=2.0)
        self._threads.clear()

    def __enter__(self) -> "ZenohTransport":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _require(self):
        if self._session is None:
            raise RuntimeError("ZenohTransport.open() must be called first")
        return self._session

    # data --------------------------------------------------------------------------------------
    def publisher(self, node: str, port: str, congestion: str | None = None) -> Callable[[Message], None]:
        """A function that encodes and publishes one message on ``node``'s output ``port``.

        ``congestion`` (``"block"`` / ``"drop"``) overrides the transport's for this port: the
        executor asks for ``drop`` where every remote consumer reads the port as ``latest``.
        """
        import zenoh

        congestion = self.congestion if congestion is None else congestion
        if congestion not in ("block", "drop"):
            raise ValueError(f"congestion must be 'block' or 'drop', got {congestion!r}")
        session = self._require()
        key = data_key(self.pipeline, node, port)
        cc = zenoh.CongestionControl.BLOCK if congestion == "block" else zenoh.CongestionControl.DROP
        self.congestion_of[key] = congestion
        pub = session.declare_publisher(key, congestion_control=cc)
        matched = threading.Event()
        # [matching now, first send done]: plain values for the per-message path (an Event's
        # is_set is a Python call, ~10x dearer after a wake-up); the Event is for the first wait
        state = [False, False]

        def on_matching(status) -> None:
            state[0] = status.matching
            if status.matching:
                matched.set()
            else:
                matched.clear()

        listener = pub.declare_matching_listener(on_matching)
        self._entities += [pub, listener]
        if pub.matching_status.matching:  # a MatchingStatus object (always truthy), not a bool
            state[0] = True
            matched.set()
        sent, unmatched, timeout = self.sent, self.unmatched, self.match_timeout_s
        # one encode buffer per publisher, reused for every message (zenoh copies it inside put):
        # no allocation per frame, and no page faults on memory the allocator gave back meanwhile
        buf = bytearray()
        buf_lock = threading.Lock()  # two threads sending on one port take turns with the buffer
        put = pub.put

        def send(msg: Message) -> None:
            if not state[1]:
                matched.wait(timeout)
                state[1] = True
            with buf_lock:
                encode_into(msg, buf)
                if not state[0]:
                    unmatched[key] += 1
                put(buf)
                sent[key] += 1

        send.key = key  # type: ignore[attr-defined]
        return send

    def subscribe(
        self, node: str, port: str, deliver: Callable[[Message], None], after: Callable[[], None] | None = None,
        expect: type = Message,
    ) -> None:
        """Deliver every message of ``node``'s ``port`` on a receive thread of this subscription.

        The subscriber has a zenoh FIFO channel (no Python callback): zenoh's network thread only
        pushes the sample into it, and the subscription's own thread (``navflow-rx:<node>/<port>``)
        blocks in ``recv()`` without the GIL, so a sample wakes exactly one Python thread. That
        thread takes everything queued (``recv`` then ``try_recv`` until empty), decodes each and
        calls ``deliver(msg)``, then calls ``after()`` once. ``after`` may run node code: it runs on
        this thread, never on zenoh's. The thread ends when the transport closes. A message that
        decodes to another type than ``expect`` (another program, or another version of the
        pipeline, publishing on the key) is dropped and counted like one that does not decode.
        """
        import zenoh

        session = self._require()
        key = data_key(self.pipeline, node, port)
        sub = session.declare_subscriber(key, zenoh.handlers.FifoChannel(self.rx_capacity))
        self._entities.append(sub)
        count = [0]  # written by this subscription's thread only: no lock per message
        with self._lock:
            self._rx_counts.append((key, count))
        th = threading.Thread(
            target=self._receive, args=(key, sub.handler, deliver, after, count, expect),
            name=f"navflow-rx:{node}/{port}", daemon=True
        )
        self._threads.append(th)
        th.start()

    @property
    def received(self) -> dict[str, int]:
        """Messages received and decoded per key (all subscriptions of a key together)."""
        with self._lock:
            counts = list(self._rx_counts)
        out: dict[str, int] = defaultdict(int)
        for key, count in counts:
            out[key] += count[0]
        return out

    def _receive(self, key: str, handler, deliver: Callable[[Message], None], after: Callable[[], None] | None,
                 count: list[int], expect: type = Message) -> None:
        import zenoh

        put, closed = zenoh.SampleKind.PUT, zenoh.ZError
        recv, try_recv = handler.recv, handler.try_recv
        done = False
        while not done:
            try:
                sample = recv()  # blocks without the GIL; raises once the subscriber is undeclared
            except closed:
                return
            while sample is not None:  # the per-message path, inlined: every line costs ~10x hot
                try:  # after a wake-up (cold caches)
                    msg = decode(sample.payload.to_bytes())
                except DecodeError as e:
                    # a DELETE sample (no payload) is no data: only looked at when a sample does
                    # not decode, so a PUT costs no kind check
                    if sample.kind == put:
                        self._decode_error(key, e)
                except Exception as e:  # decode() names every malformed payload; this thread must live on
                    self._decode_error(key, DecodeError(f"{type(e).__name__}: {e}"))
                else:
                    if type(msg) is not expect and not isinstance(msg, expect):
                        self._decode_error(key, DecodeError(
                            f"a {type(msg).__name__} where this key carries {expect.__name__} (another program "
                            f"or pipeline version publishing on it?)"))
                    else:
                        count[0] += 1
                        try:
                            deliver(msg)
                        except Exception as e:  # keep receiving: count and keep for the executor
                            self._callback_error(f"{key}: deliver raised {type(e).__name__}: {e}")
                try:
                    sample = try_recv()
                except closed:  # undeclared while this batch ran (the transport closing): finish it
                    sample, done = None, True
            if after is not None:
                try:
                    after()
                except Exception as e:  # keep receiving: count and keep for the executor
                    self._callback_error(f"{key}: after() raised {type(e).__name__}: {e}")

    def _decode_error(self, key: str, e: DecodeError) -> None:
        with self._lock:
            self.decode_errors += 1
            if len(self.callback_errors) < 100:
                self.callback_errors.append(f"{key}: {e}")

    def _callback_error(self, text: str) -> None:
        with self._lock:
            self.deliver_errors += 1
            if len(self.callback_errors) < 100:
                self.callback_errors.append(text)

    # presence ----------------------------------------------------------------------------------
    def announce(self, node: str) -> None:
        """Declare the liveliness token of a node that runs in this process."""
        session = self._require()
        key = alive_key(self.pipeline, node, self.zid)
        if node not in self._tokens:
            self._tokens[node] = session.liveliness().declare_token(key)

    def finish(self, node: str, reason: str) -> None:
        """Tell the peers that local ``node`` ended normally (before its token goes away with close)."""
        import zenoh

        session = self._require()
        session.put(end_key(self.pipeline, node), reason.encode("utf-8", "replace"),
                    congestion_control=zenoh.CongestionControl.BLOCK, express=True)

    def _on_end(self, sample) -> None:
        node = str(sample.key_expr).rsplit("/", 1)[-1]
        reason = sample.payload.to_bytes().decode("utf-8", "replace")
        with self._lock:
            self._ended[node] = reason
            watchers = list(self._end_watchers.get(node, ()))
        for fn in watchers:
            self._call("end", fn, node, reason)

    def _on_liveliness(self, sample) -> None:
        import zenoh

        node, zid = str(sample.key_expr).rsplit("/", 2)[-2:]
        alive = sample.kind == zenoh.SampleKind.PUT
        duplicate: list[str] = []
        with self._alive_cv:
            zids = self._alive_in[node]
            was_alive = bool(zids)
            if alive:
                zids.add(zid)
                self._alive.add(node)
                self._ended.pop(node, None)
                if len(zids) > 1:
                    duplicate = sorted(zids)
                    fn = self._on_duplicate
                    if fn is None:
                        self._duplicates.append((node, duplicate))
            else:
                zids.discard(zid)
                if zids:  # another process still announces it: not gone
                    return
                self._alive.discard(node)
            self._alive_cv.notify_all()
            watchers = list(self._watchers.get(node, ()))
        if duplicate:
            self._call("duplicate", fn, node, duplicate)
            return
        if alive and was_alive:
            return
        if alive:
            for _, on_alive in watchers:
                self._call("liveliness", on_alive, node)
        elif watchers:
            # the end announcement and the token's removal travel separately: give the first
            # end_grace_s to arrive before calling the disappearance a loss
            t = threading.Timer(self.end_grace_s, self._lost_unless_ended, args=(node, watchers))
            t.daemon = True
            t.start()

    def _lost_unless_ended(self, node: str, watchers: list) -> None:
        with self._lock:
            if node in self._ended or node in self._alive:
                return  # it said it ended normally (or came back): not a loss
        for on_lost, _ in watchers:
            self._call("liveliness", on_lost, node)

    def _call(self, kind: str, fn: Callable[..., None] | None, node: str, *args: Any) -> None:
        """``fn(node, *args)`` (a ``kind`` callback: liveliness, end, duplicate), never raising into
        zenoh's thread: a failure is counted and kept for the executor."""
        if fn is None:
            return
        try:
            fn(node, *args)
        except Exception as e:
            with self._lock:
                self.deliver_errors += 1
                self.callback_errors.append(f"{kind} callback for {node!r} raised {type(e).__name__}: {e}")

    def watch(
        self, node: str, on_lost: Callable[[str], None], on_alive: Callable[[str], None] | None = None
    ) -> None:
        """Call ``on_lost(node)`` when ``node``'s token disappears, ``on_alive(node)`` when it appears.

        If the node is alive already, ``on_alive`` is called at once (on the caller's thread).
        """
        self._require()
        _chunk("node", node)
        with self._lock:
            self._watchers[node].append((on_lost, on_alive))
            alive_now = node in self._alive
        if alive_now:
            self._call("liveliness", on_alive, node)

    def watch_end(self, node: str, on_end: Callable[[str, str], None]) -> None:
        """Call ``on_end(node, reason)`` when ``node`` announces a normal end (runs on zenoh's thread:
        it must only set a flag or enqueue)."""
        self._require()
        _chunk("node", node)
        with self._lock:
            self._end_watchers[node].append(on_end)
            done = self._ended.get(node)
        if done is not None:
            on_end(node, done)

    def alive(self) -> set[str]:
        """Names of the nodes whose liveliness token is currently seen (local ones included)."""
        with self._lock:
            return set(self._alive)

    def wait_for_peers(self, nodes: list[str], timeout_s: float) -> list[str]:
        """Wait until every node in ``nodes`` is alive; returns those still missing after ``timeout_s``."""
        self._require()
        deadline = time.monotonic() + timeout_s
        with self._alive_cv:
            while True:
                missing = [n for n in nodes if n not in self._alive]
                left = deadline - time.monotonic()
                if not missing or left <= 0:
                    return missing
                self._alive_cv.wait(left)

    # metrics -----------------------------------------------------------------------------------
    def stats(self) -> dict[str, Any]:
        """Counters for ``summary.json``: sent/received per key, unmatched first sends, errors."""
        received = dict(self.received)
        with self._lock:
            return {
                "transport.sent": dict(self.sent),
                "transport.received": received,
                "transport.unmatched": dict(self.unmatched),
                "transport.decode_errors": self.decode_errors,
                "transport.deliver_errors": self.deliver_errors,
                "transport.congestion": dict(self.congestion_of),
            }
