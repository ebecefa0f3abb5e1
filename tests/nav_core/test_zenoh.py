"""ZenohTransport across processes on 127.0.0.1: frames arrive intact, a killed producer is reported.

Run as a script, this file is the child process of the tests (``producer`` / ``consumer`` roles).
"""

from __future__ import annotations

import json
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
LOST_EXIT = 4  # consumer: the producer's liveliness token disappeared
SHAPE = (240, 320, 3)


def frame(seq: int) -> np.ndarray:
    return np.random.default_rng(seq).integers(0, 256, SHAPE, dtype=np.uint8)


def hosts_for(port: int) -> dict:
    return {"robot": {"listen": [f"tcp/127.0.0.1:{port}"]}, "base": {"connect": [f"tcp/127.0.0.1:{port}"]}}


# --- child processes -----------------------------------------------------------------------------
def producer(port: int, count: int, hold: bool) -> int:
    from nav_core.transport.zenoh_transport import ZenohTransport
    from schemas.messages import Header, Image, Twist

    with ZenohTransport(hosts_for(port), match_timeout_s=10.0) as t:
        t.open("test", "robot")
        t.announce("cam")
        send_frame = t.publisher("cam", "frame")
        send_twist = t.publisher("cam", "twist")
        for i in range(count):
            h = Header(seq=i, stamp_ns=i * 1000, frame_id="cam")
            send_frame(Image(header=h, data=frame(i)))
            send_twist(Twist(header=h, v=float(i), omega=-0.5 * i))
            time.sleep(0.005)
        print(f"SENT {count}", flush=True)
        while hold:  # wait to be killed by the test
            time.sleep(0.1)
        time.sleep(0.5)  # let the last samples drain before the session closes
    return 0


def consumer(port: int, count: int, until_lost: bool, lost_timeout_s: float) -> int:
    from nav_core.transport.zenoh_transport import ZenohTransport

    frames: queue.Queue = queue.Queue(maxsize=1000)
    twists: queue.Queue = queue.Queue(maxsize=1000)
    lost = threading.Event()
    with ZenohTransport(hosts_for(port)) as t:
        t.open("test", "base")
        t.subscribe("cam", "frame", frames.put_nowait)
        t.subscribe("cam", "twist", twists.put_nowait)
        t.watch("cam", on_lost=lambda node: lost.set())
        missing = t.wait_for_peers(["cam"], timeout_s=20.0)
        if missing:
            print(f"MISSING {missing}", flush=True)
            return 3
        for i in range(count):
            img = frames.get(timeout=20.0)
            tw = twists.get(timeout=20.0)
            assert img.header.seq == i and tw.header.seq == i, (img.header, tw.header)
            assert img.data.shape == SHAPE and img.data.dtype == np.uint8
            assert np.array_equal(img.data, frame(i)), f"frame {i} corrupted"
            assert tw.v == float(i) and tw.omega == -0.5 * i
        print(f"OK {count} decode_errors={t.decode_errors}", flush=True)
        if until_lost:
            print("WAITING", flush=True)
            if lost.wait(lost_timeout_s):
                print("LOST cam", flush=True)
                return LOST_EXIT
            print("NOT LOST", flush=True)
            return 5
    return 0


# --- tests ---------------------------------------------------------------------------------------
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def spawn(*args: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        [sys.executable, __file__, *args], cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


class Lines:
    """Reads a child's stdout on a thread; ``until(word)`` waits for a line starting with it."""

    def __init__(self, proc: subprocess.Popen):
        self.proc = proc
        self.lines: list[str] = []
        self._box: queue.Queue = queue.Queue()
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        try:
            for line in self.proc.stdout:
                self._box.put(line.strip())
        except (ValueError, OSError):  # the test ended and closed the pipe while this thread read it
            pass
        self._box.put(None)

    def until(self, word: str, timeout_s: float) -> list[str]:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                line = self._box.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                raise AssertionError(f"no {word!r} within {timeout_s} s: {self.lines}") from None
            if line is None:
                raise AssertionError(f"process exited before {word!r}: {self.lines} {self.proc.stderr.read()}")
            self.lines.append(line)
            if line.startswith(word):
                return self.lines


def test_frames_arrive_intact_between_processes():
    port = free_port()
    cons = spawn("consumer", str(port), "40")
    prod = spawn("producer", str(port), "40")
    try:
        out, err = cons.communicate(timeout=60)
        assert cons.returncode == 0, (out, err)
        assert "OK 40 decode_errors=0" in out
        assert prod.wait(timeout=30) == 0, prod.stderr.read()
    finally:
        for p in (cons, prod):
            if p.poll() is None:
                p.kill()
                p.wait()


def test_killed_producer_makes_consumer_exit_nonzero():
    port = free_port()
    cons = spawn("consumer", str(port), "10", "until_lost", "15")
    prod = spawn("producer", str(port), "10", "hold")
    try:
        cons_out = Lines(cons)
        Lines(prod).until("SENT", 60)
        cons_out.until("WAITING", 60)
        prod.send_signal(signal.SIGKILL)
        prod.wait(timeout=10)
        # the bound: the consumer must notice (liveliness) well before its own 15 s limit
        cons_out.until("LOST cam", 10)
        assert cons.wait(timeout=10) == LOST_EXIT, cons_out.lines
    finally:
        for p in (cons, prod):
            if p.poll() is None:
                p.kill()
                p.wait()


TWO_HOST = REPO / "tests" / "nav_core" / "data" / "two_host.yaml"


def spawn_cli(host: str, port: int, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")
    args = [
        sys.executable, "-m", "nav_core.cli", "run", str(TWO_HOST), "--host", host,
        "--set", f"hosts.robot.listen=[tcp/127.0.0.1:{port}]",
        "--set", f"hosts.base.connect=[tcp/127.0.0.1:{port}]",
        *extra,
    ]  # fmt: skip
    return subprocess.Popen(args, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_cli_two_hosts_killed_robot_stops_base(tmp_path):
    port = free_port()
    base = spawn_cli("base", port, "--report", str(tmp_path), "--peer-timeout", "30")
    robot = spawn_cli("robot", port)
    try:
        time.sleep(4.0)  # let frames flow (the recorder's report below proves they did)
        assert robot.poll() is None and base.poll() is None, (robot.communicate(), base.communicate())
        robot.send_signal(signal.SIGKILL)
        robot.wait(timeout=10)
        out, err = base.communicate(timeout=20)
        assert base.returncode != 0, (out, err)
        assert "producer 'ticks'" in out + err and "lost" in out + err, (out, err)
        summary = json.loads((tmp_path / "summary.json").read_text())
        assert summary["exit_code"] != 0 and summary["error_node"] == "ticks"
        frames = (tmp_path / "log.jsonl").read_text().splitlines()
        assert len(frames) > 5 and json.loads(frames[0])["type"] == "Image"
        assert summary["nodes"]["limit"]["msgs_in"] > 5
    finally:
        for p in (base, robot):
            if p.poll() is None:
                p.kill()
                p.wait()


@pytest.mark.slow
def test_cli_two_hosts_normal_end_is_not_a_loss(tmp_path):
    """The robot's source ends normally (count reached): it announces the end, so the base finishes
    with exit 0 instead of reporting a lost producer."""
    port = free_port()
    base = spawn_cli("base", port, "--report", str(tmp_path), "--peer-timeout", "30")
    robot = spawn_cli("robot", port, "--set", "ticks.params.count=40")
    try:
        r_out, r_err = robot.communicate(timeout=60)
        assert robot.returncode == 0, (r_out, r_err)
        out, err = base.communicate(timeout=30)
        assert base.returncode == 0, (out, err)
        assert "remote producers ended: ticks: end of stream" in out + err, (out, err)
        summary = json.loads((tmp_path / "summary.json").read_text())
        assert summary["exit_code"] == 0 and summary["nodes"]["limit"]["msgs_in"] > 5
        tr = summary["transport"]  # the zenoh transport's counters: what arrived, nothing corrupt
        assert tr["transport.received"]["navflow/two_host/ticks/twist"] >= summary["nodes"]["limit"]["msgs_in"]
        assert tr["transport.decode_errors"] == 0
    finally:
        for p in (base, robot):
            if p.poll() is None:
                p.kill()
                p.wait()


@pytest.mark.slow
def test_frozen_vision_host_stops_the_robot_before_the_loss_is_reported(tmp_path):
    """The ATRV split pipeline with the laptop (the vision chain) frozen mid-run (SIGSTOP: a hung
    process or a dead link, the connection stays open). The robot's motion node stops it as soon as
    its RangeEstimate goes stale (1 s), instead of driving on into the low box sonar cannot see;
    the loss is reported after zenoh's lease (10 s) and the robot exits 1. The frames for the
    frozen host are dropped, not blocking the simulator (the latest-policy ports are DROP)."""
    port = free_port()
    env = dict(os.environ, PYTHONPATH=str(REPO), PYTHONUNBUFFERED="1")

    def host(name: str) -> subprocess.Popen:
        args = [sys.executable, "-m", "nav_core.cli", "run", "pipelines/atrv_rotated_split.yaml", "--host", name,
                "--set", f"hosts.robot.listen=[tcp/127.0.0.1:{port}]",
                "--set", f"hosts.laptop.connect=[tcp/127.0.0.1:{port}]",
                "--duration", "90", "--report", str(tmp_path / name)]  # fmt: skip
        return subprocess.Popen(args, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    robot, laptop = host("robot"), host("laptop")
    try:
        time.sleep(12.0)  # both set up (warm kernels: ~2 s), the robot driving for several seconds
        assert robot.poll() is None and laptop.poll() is None, (robot.communicate(), laptop.communicate())
        laptop.send_signal(signal.SIGSTOP)
        out, err = robot.communicate(timeout=60)
        assert robot.returncode == 1, (out, err)
        assert "producer 'range' (host laptop) was lost" in out + err, (out, err)
        summary = json.loads((tmp_path / "robot" / "summary.json").read_text())
        assert summary["collisions"] == 0, summary
        cc = summary["transport"]["transport.congestion"]
        assert cc["navflow/atrv_rotated_split/sim/stereo"] == "drop", cc
        rows = np.loadtxt(tmp_path / "robot" / "trajectory.csv", delimiter=",", skiprows=1).reshape(-1, 6)
        moving = np.flatnonzero((rows[:, 4] != 0) | (rows[:, 5] != 0))
        assert moving.size > 20, "the robot never drove before the freeze"
        # it stopped long before the lease ran out: several seconds of sim time standing still
        assert rows[-1, 0] - rows[moving[-1], 0] > 4.0, rows[moving[-1]:moving[-1] + 3]
        assert (rows[-1, 4], rows[-1, 5]) == (0.0, 0.0)
    finally:
        for p in (robot, laptop):
            if p.poll() is None:
                p.send_signal(signal.SIGCONT)
                p.kill()
                p.wait()


def test_a_listen_port_in_use_is_one_line_naming_the_host_and_the_report_keeps_it(tmp_path):
    # it was "navflow: error: ZError: Can not create a new TCP listener ... at /root/.cargo/...rs:61.]"
    # from the CLI's last-resort handler, with no summary.json and an empty report directory
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        r = subprocess.run([sys.executable, "-m", "nav_core.cli", "run", str(TWO_HOST), "--host", "robot",
                            "--set", f"hosts.robot.listen=[tcp/127.0.0.1:{port}]", "--report", str(tmp_path)],
                           cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 1, r.stderr
    want = (f"host 'robot': the zenoh session did not open: Can not create a new TCP listener bound to "
            f"tcp/127.0.0.1:{port}: [127.0.0.1:{port}: Address already in use (os error 98)]")
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"two_host: {want} (0 ticks, "), r.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["exit_code"] == 1 and s["exit_reason"] == want


def _with_dtype(payload: bytes, dtype: str) -> bytes:
    """``payload`` (format 1, 2 or 3) with its first array's dtype string replaced, CRC recomputed
    (as format 1 or 2)."""
    import struct
    import zlib

    ver = payload[3]
    if ver in (2, 3):  # 3: the block ends with the CRC-32 of the (small) data section, left out here
        hlen, blen = struct.unpack_from("<II", payload, 4)
        head, block, rest = payload[16:16 + hlen], payload[16 + hlen:16 + hlen + blen], payload[16 + hlen + blen:]
        block = block[:-4] if ver == 3 else block
        meta = json.loads(head)
        meta["a"][0][1] = dtype
        head = json.dumps(meta).encode()
        out = struct.pack("<3sBIII", b"NVF", 2, len(head), len(block), zlib.crc32(head + block)) + head + block
    else:
        (hlen,) = struct.unpack_from("<I", payload, 4)
        head, rest = payload[12:12 + hlen], payload[12 + hlen:]
        meta = json.loads(head)
        meta["a"][0][1] = dtype
        head = json.dumps(meta).encode()
        out = struct.pack("<3sBII", b"NVF", 1, len(head), zlib.crc32(head)) + head
    return out + bytes((-len(out)) % 8) + bytes(64)


def test_a_delete_sample_is_ignored_and_a_corrupt_one_counted():
    """The receive loop decodes first and looks at a sample's kind only when it does not decode:
    a DELETE on a data key (no payload) is still no data and no decode error, a corrupt PUT is one
    decode error, and the messages around them arrive in order."""
    from nav_core.codec import encode
    from nav_core.transport.zenoh_transport import ZenohTransport, data_key
    from schemas.messages import Header, Image, Twist

    port = free_port()
    got: queue.Queue = queue.Queue()
    with ZenohTransport(hosts_for(port), match_timeout_s=10.0) as prod, ZenohTransport(hosts_for(port)) as cons:
        prod.open("test", "robot")
        cons.open("test", "base")
        cons.subscribe("cam", "twist", got.put)
        send = prod.publisher("cam", "twist")
        raw = prod._session.declare_publisher(data_key("test", "cam", "twist"))
        send(Twist(header=Header(seq=0), v=1.0))
        assert got.get(timeout=20).header.seq == 0
        raw.delete()
        raw.put(b"NVF\x02 not a navflow message")
        # a header with a valid CRC whose dtype numpy's parser fails on with SyntaxError: it escaped
        # decode() and ended this subscription's receive thread (a data audit); later messages were lost
        raw.put(_with_dtype(encode(Image(header=Header(seq=8), data=np.zeros((1, 1), np.uint8))), ","))
        raw.put(encode(Twist(header=Header(seq=1), v=2.0)))
        one = got.get(timeout=20)
        assert (one.header.seq, one.v) == (1, 2.0)
        assert cons.decode_errors == 2, cons.callback_errors  # the corrupt PUTs, not the DELETE
        assert cons.received[data_key("test", "cam", "twist")] == 2 and got.empty()



def test_a_host_waiting_for_its_producers_says_who_and_where():
    """The wait was silent for 30 s, then 'remote producers not found within 30 s: sim', naming
    neither the producers' host nor where this one looks."""
    port = free_port()
    r = subprocess.run([sys.executable, "-m", "nav_core.cli", "run", str(TWO_HOST), "--host", "base",
                        "--set", f"hosts.base.connect=[tcp/127.0.0.1:{port}]", "--peer-timeout", "5.5"],
                       cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 1, r.stderr
    where = f"'ticks' of host 'robot'; this host is connecting to tcp/127.0.0.1:{port}"
    assert f"navflow: note: host 'base' is waiting for {where} (up to 5.5 s, --peer-timeout)" in r.stderr, r.stderr
    assert f"remote producers not found within 5.5 s: {where} (is that host running and reachable?)" in r.stderr


def test_a_message_of_another_type_on_a_key_is_dropped_and_counted():
    """An audit published Twists on the range key: the motion node got them and failed on
    'Twist' object has no attribute 'valid' (exit 1). The receiver now checks the edge's type."""
    from nav_core.transport.zenoh_transport import ZenohTransport, data_key
    from schemas.messages import Header, RangeEstimate, Twist

    port = free_port()
    got: queue.Queue = queue.Queue()
    with ZenohTransport(hosts_for(port), match_timeout_s=10.0) as prod, ZenohTransport(hosts_for(port)) as cons:
        prod.open("test", "robot")
        cons.open("test", "base")
        cons.subscribe("range", "range", got.put, expect=RangeEstimate)
        send = prod.publisher("range", "range")
        send(Twist(header=Header(seq=0), v=1.0))  # another program on the key
        send(RangeEstimate(header=Header(seq=1), method="test", valid=False, reason="nothing"))
        one = got.get(timeout=20)
        assert isinstance(one, RangeEstimate) and one.header.seq == 1 and got.empty()
        assert cons.decode_errors == 1 and "a Twist where this key carries RangeEstimate" in cons.callback_errors[0]
        assert cons.received[data_key("test", "range", "range")] == 1


def test_a_node_announced_by_two_processes_is_reported_and_its_loss_still_seen():
    """zenoh merges liveliness tokens with one key: a second laptop (or a second run of the same
    split pipeline on the same endpoints) announcing 'range' was invisible, its data mixed in, and
    the first laptop's death went unnoticed. Presence keys end in the session id now."""
    from nav_core.transport.zenoh_transport import ZenohTransport

    port = free_port()
    dup: queue.Queue = queue.Queue()
    lost = threading.Event()
    with ZenohTransport(hosts_for(port)) as robot, ZenohTransport(hosts_for(port)) as lap1:
        robot.open("test", "robot")
        robot.on_duplicate = lambda node, zids: dup.put((node, zids))
        lap1.open("test", "base")
        lap1.announce("range")
        assert robot.wait_for_peers(["range"], 20.0) == []
        robot.watch("range", on_lost=lambda node: lost.set())
        with ZenohTransport(hosts_for(port)) as lap2:
            lap2.open("test", "base")
            lap2.announce("range")
            node, zids = dup.get(timeout=20)
            assert node == "range" and sorted(zids) == sorted([lap1.zid, lap2.zid])
            # a process that joins later gets both tokens from the liveliness history, during its
            # set-up, before the executor sets on_duplicate (a review): told once the callback is set
            import types

            import zenoh

            late = ZenohTransport(hosts_for(port))
            for zid in ("aaaa", "bbbb"):
                late._on_liveliness(types.SimpleNamespace(key_expr=f"navflow/test/@alive/range/{zid}",
                                                          kind=zenoh.SampleKind.PUT))
            told: list = []
            late.on_duplicate = lambda node, zids: told.append((node, zids))
            assert told == [("range", ["aaaa", "bbbb"])] and late.alive() == {"range"}
        assert not lost.wait(1.0), "one of the two is still there: not lost"
        lap1.close()  # the last one goes: lost
        assert lost.wait(20.0)


if __name__ == "__main__":
    role, port, count, *rest = sys.argv[1:]
    if role == "producer":
        sys.exit(producer(int(port), int(count), hold="hold" in rest))
    sys.exit(consumer(int(port), int(count), until_lost="until_lost" in rest, lost_timeout_s=float(rest[-1]) if rest else 0))
