"""The zenoh config navflow builds, the checker of users' JSON5 files, and in-process transport behaviour."""

from __future__ import annotations

import json
import re
import socket
import threading
import time

import pytest

from nav_core.codec import encode
from nav_core.transport.zenoh_config import (
    KNOWN_KEYS,
    ZenohConfigError,
    build_config,
    check_zenoh_config,
    load_json5,
    navflow_settings,
    read_zenoh_config,
)
from nav_core.transport.zenoh_transport import ZenohTransport, alive_key, data_key
from schemas.messages import Twist


def _tree(d):
    return {k: (_tree(v) if isinstance(v, dict) else None) for k, v in d.items()}


def _known_subset(live, known, path=""):
    """Keys zenoh has that KNOWN_KEYS lacks, in the sections KNOWN_KEYS describes."""
    missing = []
    for k, v in live.items():
        p = f"{path}/{k}" if path else k
        if k not in known:
            missing.append(p)
        elif isinstance(known[k], dict) and isinstance(v, dict):
            missing += _known_subset(v, known[k], p)
    return missing


def test_known_keys_match_installed_zenoh():
    import zenoh

    live = json.loads(str(zenoh.Config()))
    assert _known_subset(live, KNOWN_KEYS) == []
    # and nothing in KNOWN_KEYS that zenoh does not accept: every dict section is accepted by from_json5
    extra = [k for k in KNOWN_KEYS if k not in live]
    assert extra == []


def test_json5_reader_handles_json5_and_lines():
    text = """// comment
{
  mode: 'peer', /* block */
  "listen": { endpoints: ["tcp/127.0.0.1:7447",], },
  scouting: { delay: +200, timeout: 0x10, multicast: { enabled: false } },
  x: [Infinity, -Infinity, .5, 5., 1e3],
}"""
    data, lines = load_json5(text, "f.json5")
    assert data["mode"] == "peer" and data["listen"]["endpoints"] == ["tcp/127.0.0.1:7447"]
    assert data["scouting"] == {"delay": 200, "timeout": 16, "multicast": {"enabled": False}}
    assert data["x"][:2] == [float("inf"), float("-inf")] and data["x"][2:] == [0.5, 5.0, 1000.0]
    assert lines["listen/endpoints"] == 4 and lines["scouting/multicast/enabled"] == 5


@pytest.mark.parametrize("bad", ["{mode: }", "{a: 'x}", "{a 1}", "[1, 2", "{} x", "/* open"])
def test_json5_errors_name_the_file(bad):
    with pytest.raises(ZenohConfigError, match=r"^cfg\.json5:\d+: invalid JSON5"):
        load_json5(bad, "cfg.json5")


def test_unknown_keys_are_reported_with_file_line_and_hint(tmp_path):
    f = tmp_path / "zenoh.json5"
    f.write_text("{\n  mode: 'peer',\n  scouting: {\n    multicast: { enabld: false },\n  },\n  transprt: {},\n}\n")
    with pytest.raises(ZenohConfigError) as info:
        read_zenoh_config(f)
    lines = str(info.value).splitlines()
    assert len(lines) == 2  # all problems at once
    assert lines[0].startswith(f"{f}:4: unknown zenoh config key 'scouting/multicast/enabld'")
    assert "did you mean 'enabled'?" in lines[0]
    assert lines[1].startswith(f"{f}:6: unknown zenoh config key 'transprt'") and "'transport'" in lines[1]


def _refused(f, text: str) -> list[str]:
    """The problem lines read_zenoh_config raises for ``text`` written to ``f``."""
    f.write_text(text)
    with pytest.raises(ZenohConfigError) as info:
        read_zenoh_config(f)
    return str(info.value).splitlines()


def test_values_zenoh_refuses_are_named_at_their_line(tmp_path):
    # known keys with a wrong value passed `navflow check`; the run then failed with zenoh's own
    # words ("unknown variant `rooter` ...") and no line
    f = tmp_path / "zenoh.json5"
    lines = _refused(f, '{\n  mode: "rooter",\n  scouting: { multicast: { enabled: "yes" } },\n'
                        '  transport: { link: { tx: { lease: 3000 } } },\n}\n')  # then zenoh's own words
    assert len(lines) == 2, lines
    assert lines[0].startswith(f'{f}:2: zenoh refuses mode = "rooter": ') and len(lines[0]) > len(str(f)) + 40, lines
    assert lines[1].startswith(f'{f}:3: zenoh refuses scouting/multicast/enabled = "yes": '), lines
    f.write_text('{ transport: { link: { tx: { lease: 3000 } } } }')
    assert read_zenoh_config(f) == {"transport": {"link": {"tx": {"lease": 3000}}}}


def test_numbers_zenoh_would_read_otherwise_are_refused_at_their_line(tmp_path):
    # zenoh 1.10 read lease: -5 as 0 without a word: `navflow check` passed and the split run's
    # hosts each reported the other "lost" within seconds, pointing at a dead host, not the file
    f = tmp_path / "zenoh.json5"
    lines = _refused(f, "{\n  transport: {\n    link: {\n      tx: { lease: -5,\n            batch_size: 70000 },\n"
                        "    },\n  },\n  scouting: { timeout: 2.5 },\n}\n")
    assert len(lines) == 3, lines
    assert lines[0].startswith(f"{f}:4: zenoh would read transport/link/tx/lease = -5 as 0 "), lines
    assert lines[1].startswith(f"{f}:5: zenoh would read transport/link/tx/batch_size = 70000 as 65535 "), lines
    assert lines[2].startswith(f"{f}:8: zenoh would read scouting/timeout = 2.5 as 2 "), lines
    for key, line in (("lease", 1), ("keep_alive", 1), ("batch_size", 1)):
        f.write_text(f"{{ transport: {{ link: {{ tx: {{ {key}: 0 }} }} }} }}")
        with pytest.raises(ZenohConfigError, match=rf"^{re.escape(str(f))}:{line}: transport/link/tx/{key} = 0: .* must be > 0$"):
            read_zenoh_config(f)
    f.write_text("{ transport: { link: { tx: { lease: 2000, keep_alive: 4 } } }, scouting: { timeout: 3000 } }")
    assert read_zenoh_config(f)["transport"]["link"]["tx"] == {"lease": 2000, "keep_alive": 4}


def test_lowlatency_is_refused():
    errors = check_zenoh_config({"transport": {"unicast": {"lowlatency": True}}}, "z.json5")
    assert len(errors) == 1 and "lowlatency" in errors[0] and "50 KB" in errors[0]


def test_free_form_sections_are_not_descended():
    assert check_zenoh_config({"plugins": {"rest": {"http_port": 8000}}, "listen": {"endpoints": {"peer": []}}}) == []
    assert check_zenoh_config({"scouting": 3}) != []


def test_navflow_settings_from_hosts():
    hosts = {"robot": {"listen": ["tcp/127.0.0.1:7447"], "nodes": ["cam"]}, "base": {"connect": ["tcp/127.0.0.1:7447"]}}
    assert navflow_settings(hosts, "robot") == {
        "mode": "peer",
        "scouting/multicast/enabled": False,
        "listen/endpoints": ["tcp/127.0.0.1:7447"],
        "connect/endpoints": [],
    }
    assert navflow_settings(hosts, "base")["connect/endpoints"] == ["tcp/127.0.0.1:7447"]
    user = {"mode": "client", "scouting": {"multicast": {"enabled": True}}}
    assert navflow_settings(None, None, user) == {}
    with pytest.raises(ZenohConfigError, match="'nowhere' is not in the pipeline's hosts"):
        navflow_settings(hosts, "nowhere")
    with pytest.raises(ZenohConfigError, match=r"hosts\.robot\.listen: \['127.0.0.1:7447'\]"):
        navflow_settings({"robot": {"listen": ["127.0.0.1:7447"]}}, "robot")


def test_build_config_sets_the_keys(tmp_path):
    import zenoh  # noqa: F401  (a declared dependency: missing fails, never skips)
    f = tmp_path / "z.json5"
    f.write_text("{ transport: { link: { tx: { lease: 3000 } } } }")
    cfg = build_config({"a": {"listen": ["tcp/127.0.0.1:7999"]}}, "a", f)
    assert json.loads(cfg.get_json("mode")) == "peer"
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7999"]
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert json.loads(cfg.get_json("transport/link/tx/lease")) == 3000
    assert json.loads(cfg.get_json("transport/unicast/lowlatency")) is False


def test_keys_are_derived_and_checked():
    assert data_key("atrv", "cam", "frame") == "navflow/atrv/cam/frame"
    assert alive_key("atrv", "cam", "2b2a8d95b194edf9") == "navflow/atrv/@alive/cam/2b2a8d95b194edf9"
    for bad in ["", "a/b", "*", "@alive", "x y", "a$"]:
        with pytest.raises(ValueError, match="zenoh key chunk"):
            data_key("p", bad, "out")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def pair():
    import zenoh  # noqa: F401  (a declared dependency: missing fails, never skips)
    port = _free_port()
    hosts = {"a": {"listen": [f"tcp/127.0.0.1:{port}"]}, "b": {"connect": [f"tcp/127.0.0.1:{port}"]}}
    a = ZenohTransport(hosts, match_timeout_s=5.0).open("t", "a")
    b = ZenohTransport(hosts).open("t", "b")
    yield a, b
    b.close()
    a.close()


def _wait(pred, timeout_s=5.0):
    deadline = time.monotonic() + timeout_s
    while not pred() and time.monotonic() < deadline:
        time.sleep(0.01)
    return pred()


def test_garbage_is_counted_not_raised(pair):
    a, b = pair
    got = []
    b.subscribe("cam", "twist", got.append)
    send = a.publisher("cam", "twist")
    send(Twist(v=1.0))
    raw = a._session.declare_publisher(data_key("t", "cam", "twist"))
    raw.put(b"not a navflow message")
    raw.put(bytes(encode(Twist(v=2.0)))[:-3])
    send(Twist(v=3.0))
    assert _wait(lambda: len(got) == 2 and b.decode_errors == 2)
    assert [m.v for m in got] == [1.0, 3.0]
    st = b.stats()
    assert st["transport.received"] == {"navflow/t/cam/twist": 2} and st["transport.decode_errors"] == 2
    assert a.stats()["transport.sent"] == {"navflow/t/cam/twist": 2}
    raw.undeclare()


def test_deliver_exceptions_stay_off_zenoh_thread(pair):
    a, b = pair

    def deliver(msg):
        raise RuntimeError("queue full")

    b.subscribe("cam", "twist", deliver)
    a.publisher("cam", "twist")(Twist())
    assert _wait(lambda: b.deliver_errors == 1)
    assert "deliver raised RuntimeError: queue full" in b.callback_errors[0]


def test_liveliness_watch_and_wait(pair):
    a, b = pair
    assert b.wait_for_peers(["cam"], 0.2) == ["cam"]
    alive, lost = threading.Event(), threading.Event()
    b.watch("cam", on_lost=lambda n: lost.set(), on_alive=lambda n: alive.set())
    a.announce("cam")
    assert b.wait_for_peers(["cam"], 5.0) == []
    assert alive.wait(5.0)
    a.close()
    assert lost.wait(5.0)
    assert "cam" not in b.alive()


def test_close_is_idempotent_and_requires_open():
    t = ZenohTransport()
    t.close()
    with pytest.raises(RuntimeError, match="open"):
        t.publisher("a", "b")


def test_for_host_accepts_hostspec_and_relative_config(tmp_path):
    from schemas.pipeline import HostSpec

    (tmp_path / "z.json5").write_text("{ transport: { link: { tx: { lease: 2000 } } } }")
    hosts = {
        "robot": HostSpec(listen=["tcp/127.0.0.1:7450"], zenoh_config="z.json5"),
        "base": HostSpec(connect=["tcp/127.0.0.1:7450"], multicast_scouting=True),
    }
    t = ZenohTransport.for_host(hosts, "robot", base_dir=tmp_path)
    assert t.config_file == tmp_path / "z.json5"
    assert navflow_settings(hosts, "base")["scouting/multicast/enabled"] is True
    assert navflow_settings(hosts, "robot")["listen/endpoints"] == ["tcp/127.0.0.1:7450"]
    with pytest.raises(ZenohConfigError, match="'moon'"):
        ZenohTransport.for_host(hosts, "moon")


def test_for_host_expands_a_home_relative_config(tmp_path, monkeypatch):
    """`navflow check` expands `~` in zenoh_config (the file is found, the check passes) but the
    run kept the string '~/z.json5' and failed: 'cannot read zenoh config file: No such file'."""
    from schemas.pipeline import HostSpec

    monkeypatch.setenv("HOME", str(tmp_path))
    (tmp_path / "z.json5").write_text("{ transport: { link: { tx: { lease: 2000 } } } }")
    hosts = {"robot": HostSpec(listen=["tcp/127.0.0.1:7450"], zenoh_config="~/z.json5")}
    t = ZenohTransport.for_host(hosts, "robot", base_dir=tmp_path / "pipelines")
    assert t.config_file == tmp_path / "z.json5"
    build_config(hosts, "robot", t.config_file)  # readable, as the check found it


@pytest.mark.parametrize("raw", [b"\xff\xfe{ mode: 'peer' }", b"{ id: '\\u12' }", b"{ id: '\\u"],
                         ids=["not-utf8", "short-u-escape", "u-escape-at-eof"])
def test_an_undecodable_config_file_is_a_config_error(tmp_path, raw):
    """These escaped read_zenoh_config as UnicodeDecodeError / ValueError: `navflow check` (which
    reads every host's file since it checks hosts) ended with exit 1 'UnicodeDecodeError: ...' and
    no file:line, instead of a problem naming the file (exit 2)."""
    f = tmp_path / "z.json5"
    f.write_bytes(raw)
    with pytest.raises(ZenohConfigError, match=rf"^{f}(:\d+)?: "):
        read_zenoh_config(f)


def test_a_subscription_closed_mid_batch_ends_its_thread_quietly():
    """The receive thread's try_recv() raised zenoh.ZError ('channel is empty and closed') when the
    transport closed while a batch was being delivered: an unhandled exception in thread
    navflow-rx:<node>/<port> on stderr at shutdown (seen in a CI-like clean-clone run). The batch
    is finished (after() runs) and the thread ends."""
    import zenoh

    from nav_core.codec import encode
    from schemas.messages import Header, Twist

    class Sample:
        kind = zenoh.SampleKind.PUT

        def __init__(self, payload):
            self.payload = zenoh.ZBytes(payload)

    class ClosingChannel:
        def __init__(self):
            self.given = 0

        def recv(self):
            if self.given:
                raise zenoh.ZError("channel is empty and closed")
            self.given += 1
            return Sample(encode(Twist(header=Header(seq=1), v=0.5)))

        def try_recv(self):
            raise zenoh.ZError("channel is empty and closed")

    got, after = [], []
    t = ZenohTransport()
    t._receive("navflow/p/src/twist", ClosingChannel(), got.append, lambda: after.append(1), [0])  # returns
    assert [m.v for m in got] == [0.5] and after == [1]
    assert t.callback_errors == [] and t.decode_errors == 0
