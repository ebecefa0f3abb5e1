"""Per-hop latency of navflow's edges: in-process, over ZenohTransport, and raw zenoh-python.

For a 64 B-class message (a Twist) and a 320x240x3 Image:

(a) in-process hop between two nodes under ``nav_core.executors.realtime.RealtimeExecutor``
    (``on_output`` stamps: producer output -> pass-through node output, same seq);
(b) two processes over the zenoh executor, ping-pong, RTT / 2: the pong process runs a
    pass-through node under ``RealtimeExecutor`` + ``ZenohTransport`` (what ``navflow run --host``
    runs); the ping process uses the same transport (encode + put; receive thread + decode);
(c) two processes over raw zenoh-python pub/sub with the same payload sizes, same ping-pong
    (``arr.tobytes()`` + put, ``np.frombuffer(payload.to_bytes())`` on receive).

Prints a table with median and p99 per hop and the navflow/raw ratio of (b)/(c), plus the
codec's own cost beside one ``tobytes()`` copy.

Usage::

    .venv/bin/python benchmarks/transport.py [--blocks 40] [--block 100] [--warm 200] [--pin | --split]
                                             [--alloc default|fixed|both]

(b) and (c) are measured together: both ping-pong pairs (four processes: one ping process pings
both) are alive at once and the round trips alternate in ``--blocks`` blocks of ``--block`` (the
order swaps every block), after ``--warm`` trips of each. The shared 2-core VM has slow spells lasting
seconds; measured one after the other (as this benchmark did until session 8, in 3-5 rounds of
2000), a spell fell on whichever side was running and the per-round image ratio ranged 0.64-2.27.
Interleaved, both sides see the same spells; the table gives the pooled medians and the median and
interquartile range of the per-block ratios. What interleaving cannot even out is where the
scheduler puts each run's threads (one placement per run): ``--split`` fixes it, each side on its
own core as on two hosts. The idle pair's threads cost the measured one a little CPU (navflow's idle
pong polls its stop flag every 20 ms; raw's polls nothing): a bias of well under 1 %, against navflow.

**Each row runs in a fresh ping process, and under two malloc settings.** Raw zenoh's frame hop
depends on the state of glibc's allocator by ~60-100 us: each raw round trip allocates and frees
two 230 KB buffers per process (``tobytes``, ``to_bytes``), and whether those come back as pages
already mapped or are faulted in afresh depends on malloc's dynamic mmap and trim thresholds, i.e.
on what the process allocated before. Measured in session 9 (image, 3000 round trips per run): in a
fresh ping process, navflow/raw 1.04-1.12 unpinned; in the same process right after a 20-frame
in-process run (what this benchmark did until then, (a) before (b)/(c)), 1.22-1.34, with raw
~70-100 us faster and navflow unchanged; with every process started with fixed thresholds
(``--alloc fixed``), where raw is at its fast value every time, 1.26 unpinned, 1.36-1.39 ``--split``
and 1.36-1.53 ``--pin``. navflow's own hop barely moves with the
allocator: it encodes into one buffer per publisher, reused. ``--alloc both`` (the default)
prints a row of each, so the reference raw program is both as a fresh process runs it and at its
best.

``--pin`` pins every process to CPU 0 (cross-core wake-ups cost ~70-140 us here); ``--split`` pins
the ping process to CPU 0 and the pongs to CPU 1 (each side its own core, as on two hosts).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

SHAPE = (240, 320, 3)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _hosts(port: int) -> dict:
    return {"ping": {"listen": [f"tcp/127.0.0.1:{port}"]}, "pong": {"connect": [f"tcp/127.0.0.1:{port}"]}}


def _stats(hops_s: np.ndarray) -> tuple[float, float]:
    us = np.asarray(hops_s) * 1e6
    return float(np.median(us)), float(np.percentile(us, 99))


# --- (b) navflow: the zenoh executor ----------------------------------------------------------
# The pipeline of the ping-pong: ``src`` (host ping) -> ``fwd`` (host pong, a pass-through) ->
# ``sink`` (host ping). The pong process runs ``fwd`` under the real ``RealtimeExecutor`` with a
# ``ZenohTransport`` (exactly what ``navflow run --host pong`` runs: subscription, dispatch to the
# node, ``process``, encode, put). The ping process stands in for ``src`` and ``sink`` with the
# same transport (encode + put; subscription + decode) and times each round trip on its main
# thread, like the raw ping below.
# Both message types pass through a zero-work node, as the raw pong echoes its bytes untouched: the
# hop measures the framework, not a node's own work (core.relay would build a new, validated Twist).
_PORTS = {"twist": ("twist", "bench.pass_twist", "twist_in", "twist_out"),
          "image": ("frame", "bench.pass_image", "frame_in", "frame_out")}


def _pass_plugins() -> dict:
    from nav_core.plugin import Input, Output, Plugin
    from schemas.messages import Image, Twist

    class PassImage(Plugin):
        """Pass-through of an Image (a zero-work consumer)."""

        frame_in = Input(Image, policy="fifo", depth=64)
        frame_out = Output(Image)

        def process(self, frame_in):
            return {"frame_out": frame_in}

    class PassTwist(Plugin):
        """Pass-through of a Twist (a zero-work consumer)."""

        twist_in = Input(Twist, policy="fifo", depth=64)
        twist_out = Output(Twist)

        def process(self, twist_in):
            return {"twist_out": twist_in}

    return {"bench.pass_image": PassImage, "bench.pass_twist": PassTwist}


def _pingpong_graph(port: int, kind: str):
    from nav_core.graph import build_graph
    from nav_core.loader import load_document
    from nav_core.registry import Registry

    out, plugin, fin, fout = _PORTS[kind]
    yaml_text = "\n".join([
        "name: bench_pingpong",
        "executor: zenoh",
        "hosts:",
        f"  ping: {{listen: [\"tcp/127.0.0.1:{port}\"]}}",
        f"  pong: {{connect: [\"tcp/127.0.0.1:{port}\"]}}",
        "nodes:",
        "  src: {plugin: core.counter, host: ping, params: {count: 0, width: 320, height: 240}}",
        f"  fwd: {{plugin: {plugin}, host: pong, inputs: {{{fin}: src/{out}}}}}",
        f"  sink: {{plugin: core.recorder, host: ping, inputs: {{msg: fwd/{fout}}}}}",
        "",
    ])  # fmt: skip
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "bench_pingpong.yaml"
        p.write_text(yaml_text)
        return build_graph(load_document(p), Registry(extra=_pass_plugins()))


def _navflow_pong(port: int, kind: str, n: int) -> None:
    from nav_core.executors.realtime import RealtimeExecutor
    from nav_core.transport.zenoh_transport import ZenohTransport

    graph = _pingpong_graph(port, kind)
    transport = ZenohTransport.for_host(graph.spec.hosts, "pong", base_dir=graph.base_dir, match_timeout_s=10.0)
    res = RealtimeExecutor(graph, host="pong", transport=transport, peer_timeout_s=20.0).run()
    if "src" not in res.reason:  # the ping process closing its session is the normal end here
        raise SystemExit(f"pong executor stopped early: {res.reason}")


@contextlib.contextmanager
def _navflow_pinger(port: int, kind: str):
    """The ping side over ``ZenohTransport``: yields ``trip()``, one timed round trip (s)."""
    import queue

    from nav_core.transport.zenoh_transport import ZenohTransport
    from schemas.messages import Header, Image, Twist

    out, _, _, fout = _PORTS[kind]
    graph = _pingpong_graph(port, kind)
    box: queue.SimpleQueue = queue.SimpleQueue()
    frame = np.random.default_rng(0).integers(0, 256, SHAPE, dtype=np.uint8)
    with ZenohTransport.for_host(graph.spec.hosts, "ping", match_timeout_s=10.0) as t:
        t.open(graph.name, "ping")
        t.subscribe("fwd", fout, box.put)
        send = t.publisher("src", out)
        t.announce("src")
        t.announce("sink")
        if t.wait_for_peers(["fwd"], 30.0):
            raise RuntimeError("pong process did not come up")
        seq = [0]

        def trip() -> float:
            i = seq[0]
            seq[0] += 1
            h = Header(seq=i)
            msg = Twist(header=h, v=1.0, omega=0.5) if kind == "twist" else Image(header=h, data=frame)
            t0 = time.perf_counter()
            send(msg)
            back = box.get(timeout=10)
            dt = time.perf_counter() - t0
            assert back.header.seq == i
            return dt

        yield trip


# --- (c) raw zenoh-python ---------------------------------------------------------------------
def _raw_session(port: int, host: str):
    import zenoh

    from nav_core.transport.zenoh_config import build_config

    return zenoh.open(build_config(_hosts(port), host))


def _raw_pong(port: int, kind: str, n: int) -> None:
    import threading

    import zenoh

    done = threading.Event()
    with _raw_session(port, "pong") as s:
        pub = s.declare_publisher("raw/pong", congestion_control=zenoh.CongestionControl.BLOCK)
        tok = s.liveliness().declare_token("raw/@alive/pong")
        count = [0]

        def echo(sample):
            buf = sample.payload.to_bytes()
            arr = np.frombuffer(buf, np.uint8)  # what a receiver of raw bytes does at least
            pub.put(arr.tobytes())
            count[0] += 1
            if count[0] >= n:
                done.set()

        sub = s.declare_subscriber("raw/ping", echo)
        done.wait(120)
        time.sleep(0.2)
        sub.undeclare()
        tok.undeclare()


@contextlib.contextmanager
def _raw_pinger(port: int, kind: str):
    """The ping side over raw zenoh-python: yields ``trip()``, one timed round trip (s)."""
    import queue
    import threading

    import zenoh

    box: queue.SimpleQueue = queue.SimpleQueue()
    payload = np.random.default_rng(0).integers(0, 256, SHAPE, dtype=np.uint8) if kind == "image" else np.zeros(64, np.uint8)
    with _raw_session(port, "ping") as s:
        alive = threading.Event()
        live = s.liveliness().declare_subscriber("raw/@alive/*", lambda smp: alive.set(), history=True)
        sub = s.declare_subscriber("raw/pong", lambda smp: box.put(np.frombuffer(smp.payload.to_bytes(), np.uint8)))
        pub = s.declare_publisher("raw/ping", congestion_control=zenoh.CongestionControl.BLOCK)
        if not alive.wait(20):
            raise RuntimeError("raw pong did not come up")
        t_end = time.monotonic() + 10
        while not pub.matching_status.matching and time.monotonic() < t_end:
            time.sleep(0.01)

        def trip() -> float:
            t0 = time.perf_counter()
            pub.put(payload.tobytes())
            box.get(timeout=10)
            return time.perf_counter() - t0

        yield trip
        sub.undeclare()
        live.undeclare()


def _interleaved(kind: str, blocks: int, block: int, warm: int, pin: str | None) -> dict[str, np.ndarray]:
    """Per-hop latencies (s, RTT / 2), shape (blocks, block), of navflow and raw zenoh, measured
    with both ping-pong pairs alive at once, in alternating blocks of ``block`` round trips
    (the order swaps every block). ``pin``: None (the scheduler places the threads), ``"same"``
    (every process on CPU 0) or ``"split"`` (this ping process on CPU 0, the pongs on CPU 1)."""
    total = blocks * block + warm
    every = os.sched_getaffinity(0)
    pongs = []
    if pin:  # before the pingers open: threads started later inherit it, earlier ones keep every CPU
        os.sched_setaffinity(0, {0})
    try:
        with contextlib.ExitStack() as stack:
            trips = {}
            for mode, pinger in (("navflow", _navflow_pinger), ("raw", _raw_pinger)):
                port = _free_port()
                code = (f"import sys; sys.path[:0] = [{str(Path(__file__).parent)!r}, {str(REPO)!r}]; "
                        f"import transport as bench; bench._{mode}_pong({port}, {kind!r}, {total})")
                cmd = [sys.executable, "-c", code]
                if pin:
                    cmd = ["taskset", "-c", "0" if pin == "same" else "1", *cmd]
                pongs.append(subprocess.Popen(cmd, cwd=REPO))
                trips[mode] = stack.enter_context(pinger(port, kind))
            for trip in trips.values():
                for _ in range(warm):
                    trip()
            hops: dict[str, list[list[float]]] = {m: [] for m in trips}
            for b in range(blocks):
                for m in (("navflow", "raw") if b % 2 == 0 else ("raw", "navflow")):
                    trip = trips[m]
                    hops[m].append([trip() / 2 for _ in range(block)])
    finally:
        os.sched_setaffinity(0, every)
        for p in pongs:
            p.wait(timeout=60)
    return {m: np.array(v) for m, v in hops.items()}


# --- (a) in-process hop under the real-time executor -------------------------------------------
def _inprocess(kind: str, n: int, rate_hz: float = 500.0) -> np.ndarray:
    from nav_core.executors.realtime import RealtimeExecutor
    from nav_core.graph import build_graph
    from nav_core.loader import load_document
    from nav_core.registry import Registry

    w = 320 if kind == "image" else 0
    src_port, dst = ("frame", "fwd/frame_out") if kind == "image" else ("twist", "fwd/twist_out")
    fwd_plugin, fwd_inputs = (
        ("bench.pass_image", "{frame_in: src/frame}") if kind == "image" else ("bench.pass_twist", "{twist_in: src/twist}")
    )
    yaml_text = "\n".join([
        "name: bench_inprocess",
        "executor: realtime",
        "nodes:",
        "  src:",
        "    plugin: core.counter",
        f"    params: {{count: {n}, rate_hz: {rate_hz}, width: {w}, height: {240 if w else 0}}}",
        "  fwd:",
        f"    plugin: {fwd_plugin}",
        f"    inputs: {fwd_inputs}",
        "",
    ])  # fmt: skip
    stamps: dict[tuple[str, int], float] = {}

    def on_output(node: str, port: str, msg) -> None:
        stamps.setdefault((f"{node}/{port}", msg.header.seq), time.perf_counter())

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "bench.yaml"
        p.write_text(yaml_text)
        graph = build_graph(load_document(p), Registry(extra=_pass_plugins()))
        RealtimeExecutor(graph, on_output=on_output).run(frames=n)
    hops = [stamps[(dst, s)] - stamps[(f"src/{src_port}", s)] for k, s in stamps if k == f"src/{src_port}" and (dst, s) in stamps]
    return np.array(hops[min(10, len(hops) // 2):])  # the first hops warm up (a short run keeps half)


def _codec_cost(n: int = 2000) -> tuple[float, float, float]:
    import timeit

    from nav_core.codec import decode, encode
    from schemas.messages import Image

    a = np.random.default_rng(0).integers(0, 256, SHAPE, dtype=np.uint8)
    m = Image(data=a)
    b = encode(m)
    t_copy = min(timeit.repeat(a.tobytes, number=n, repeat=5)) / n
    t_enc = min(timeit.repeat(lambda: encode(m), number=n, repeat=5)) / n
    t_dec = min(timeit.repeat(lambda: decode(b), number=n, repeat=5)) / n
    return t_copy * 1e6, t_enc * 1e6, t_dec * 1e6


PIN_TEXT = {None: "", "same": ", every process pinned to CPU 0", "split": ", ping pinned to CPU 0 and pongs to CPU 1"}

#: glibc malloc settings of ``--alloc fixed``: no mmap for buffers below 4 MiB and no trimming of the
#: heap's top, so a freed 230 KB buffer's pages are reused instead of being faulted in afresh
FIXED_ALLOC = {"MALLOC_MMAP_THRESHOLD_": str(4 << 20), "MALLOC_TRIM_THRESHOLD_": str(128 << 20)}


def _fresh_interleaved(kind: str, args, alloc: str) -> dict[str, np.ndarray]:
    """:func:`_interleaved` in a new ping process (its pongs are its children): its allocator starts
    from a fresh process's state, not from what this process did before (see the module docstring).
    The hops come back as JSON on stdout."""
    env = dict(os.environ)
    for k in FIXED_ALLOC:
        env.pop(k, None)
    if alloc == "fixed":
        env.update(FIXED_ALLOC)
    cmd = [sys.executable, __file__, "--_one", kind, "--blocks", str(args.blocks), "--block", str(args.block),
           "--warm", str(args.warm)]
    if args.pin:
        cmd += ["--pin" if args.pin == "same" else "--split"]
    out = subprocess.run(cmd, env=env, cwd=REPO, check=True, stdout=subprocess.PIPE, text=True).stdout
    return {m: np.array(v) for m, v in json.loads(out.strip().splitlines()[-1]).items()}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--blocks", type=int, default=40, help="alternating navflow/raw blocks per message type")
    ap.add_argument("--block", type=int, default=100, help="round trips per block")
    ap.add_argument("--warm", type=int, default=200, help="warm-up round trips of each pair (shared memory starts lazily)")
    ap.add_argument("--pin", action="store_const", const="same", help="pin every process to CPU 0")
    ap.add_argument("--split", dest="pin", action="store_const", const="split",
                    help="pin the ping process to CPU 0 and the pong processes to CPU 1 (two hosts' worth)")
    ap.add_argument("--alloc", choices=("default", "fixed", "both"), default="both",
                    help="glibc malloc of the zenoh processes: as started (default), with fixed thresholds "
                         "(no page faults on reused frame buffers), or one run of each (both)")
    ap.add_argument("--_one", choices=tuple(_PORTS), help=argparse.SUPPRESS)  # internal: one fresh measurement
    args = ap.parse_args()
    if args._one:
        hops = _interleaved(args._one, args.blocks, args.block, args.warm, args.pin)
        print(json.dumps({m: v.tolist() for m, v in hops.items()}))
        return

    copy_us, enc_us, dec_us = _codec_cost()
    print(f"codec, 320x240x3 Image: tobytes {copy_us:.1f} us | encode {enc_us:.1f} us | decode {dec_us:.1f} us "
          f"| encode+decode / tobytes = {(enc_us + dec_us) / copy_us:.2f}")
    n = args.blocks * args.block
    allocs = ("default", "fixed") if args.alloc == "both" else (args.alloc,)
    rows = []
    for kind in ("twist", "image"):
        a = _stats(_inprocess(kind, n))
        for alloc in allocs:
            hops = _fresh_interleaved(kind, args, alloc)
            b, c = hops["navflow"], hops["raw"]
            per_block = np.median(b, axis=1) / np.median(c, axis=1)
            rows.append((kind, alloc, a, _stats(b.ravel()), _stats(c.ravel()), np.percentile(per_block, [25, 50, 75])))
    print()
    print(f"per-hop latency, us (median / p99 of {n} round trips each; navflow and raw alternate in "
          f"{args.blocks} blocks of {args.block}, in a fresh ping process per row{PIN_TEXT[args.pin]})")
    print(f"{'message':<14}{'malloc':<9}{'(a) in-process':>16}{'(b) navflow zenoh':>22}{'(c) raw zenoh':>18}"
          f"{'b/c median':>12}{'b/c p99':>10}   b/c per block: median (IQR)")
    for kind, alloc, a, b, c, q in rows:
        label = "Twist (64 B)" if kind == "twist" else "Image 230 KB"
        print(f"{label:<14}{alloc:<9}{a[0]:>7.1f} /{a[1]:>7.1f}{b[0]:>12.1f} /{b[1]:>7.1f}{c[0]:>9.1f} /{c[1]:>7.1f}"
              f"{b[0] / c[0]:>12.2f}{b[1] / c[1]:>10.2f}   {q[1]:.2f} ({q[0]:.2f}-{q[2]:.2f})")
    print("\n(a) is at a 500 Hz source: the CPU idles 2 ms between hops, so caches are cold on each one.")
    if "fixed" in allocs:
        print("malloc 'fixed': every zenoh process runs with " + " ".join(f"{k}={v}" for k, v in FIXED_ALLOC.items()))
    for kind in ("twist", "image"):
        m, p99 = _stats(_inprocess(kind, n, rate_hz=20000.0))
        print(f"(a) back to back (20 kHz source), {kind}: median {m:.1f} us, p99 {p99:.1f} us")


if __name__ == "__main__":
    main()
