"""`navflow run` under SIGINT and SIGTERM: the run stops like Ctrl-C (every node torn down, the
report written, exit 130 / 143), also when a second signal arrives while the nodes are being torn
down, when the first one arrives during a normal end's teardown, and while a zenoh host waits for
its peers."""

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

# navflow's CLI with two extra plugins: a stage that signals its own process on its 3rd message
# (the signal arrives mid-run, at a known point), and a motor whose teardown (its stop command)
# signals again, then records that it finished
SCRIPT = textwrap.dedent('''
    import os, signal, sys
    import nav_core.graph
    from nav_core.cli import main
    from nav_core.plugin import Input, Output, Plugin, PluginParams
    from nav_core.registry import Registry
    from plugins.core.basic import Counter, Relay
    from schemas.messages import Twist

    SIG = getattr(signal, os.environ["SIG"])

    class Signaller(Relay):
        def setup(self):
            self.n = 0

        def process(self, twist_in):
            self.n += 1
            if self.n == 3:
                os.kill(os.getpid(), SIG)
            return super().process(twist_in)

    class Motor(Plugin):
        cmd = Input(Twist)

        def process(self, cmd):
            return None

        def teardown(self):
            for _ in range(int(os.environ.get("KILLS", "1"))):
                os.kill(os.getpid(), SIG)  # the user presses Ctrl-C again, or a service manager insists
                for _ in range(1000):  # the signal is handled on the main thread, maybe this one
                    pass
            with open(os.environ["MARKER"], "w") as f:
                f.write("motor stopped")

    class Brake(Relay):
        """Upstream of the motor, so torn down after it: records that its teardown ran too."""

        def teardown(self):
            with open(os.environ["MARKER"] + ".brake", "w") as f:
                f.write("brake set")

    nav_core.graph.default_registry = lambda: Registry(
        extra={"core.counter": Counter, "t.signaller": Signaller, "t.motor": Motor, "t.brake": Brake},
        use_entry_points=False)
    sys.exit(main(sys.argv[1:]))
''')


def _run_with_test_plugins(tmp_path, pipeline_text, executor, sig, kills=1):
    """``navflow run`` of ``pipeline_text`` with SCRIPT's plugins (the motor's teardown sends
    ``kills`` more signals); returns (result, marker, report dir)."""
    script = tmp_path / "navflow_with_test_plugins.py"
    script.write_text(SCRIPT)
    pipeline = tmp_path / "p.yaml"
    pipeline.write_text(textwrap.dedent(pipeline_text))
    marker, rep = tmp_path / "motor.txt", tmp_path / "rep"
    env = {**os.environ, "SIG": sig, "MARKER": str(marker), "KILLS": str(kills)}
    r = subprocess.run([sys.executable, str(script), "run", str(pipeline), "--executor", executor,
                        "--report", str(rep)], cwd=REPO, env=env, capture_output=True, text=True, timeout=120,
                       preexec_fn=_default_sigint)
    return r, marker, rep


@pytest.mark.parametrize("executor", ["lockstep", "realtime"])
def test_signals_hammered_during_the_teardowns_never_cut_them_short(tmp_path, executor):
    """Ctrl-C pressed again and again while the robot stops: the third signal raised
    KeyboardInterrupt inside the motor's teardown, so its stop command and every later teardown
    (the brake) were skipped, and no summary.json was written."""
    r, marker, rep = _run_with_test_plugins(tmp_path, """
        name: p
        nodes:
          a: {plugin: core.counter, params: {rate_hz: 200}}
          brake: {plugin: t.brake, inputs: {twist_in: a/twist}}
          s: {plugin: t.signaller, inputs: {twist_in: brake/twist_out}}
          motor: {plugin: t.motor, inputs: {cmd: s/twist_out}}
        """, executor, "SIGINT", kills=4)
    assert marker.read_text() == "motor stopped", r.stderr
    assert Path(str(marker) + ".brake").read_text() == "brake set", r.stderr
    assert r.returncode == 130, (r.returncode, r.stderr)
    assert json.loads((rep / "summary.json").read_text())["exit_reason"] == "interrupted (SIGINT)"
    assert "SIGKILL forces an exit" in r.stderr


@pytest.mark.parametrize("executor", ["lockstep", "realtime"])
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_run_cleanly_and_a_second_one_does_not_abort_the_teardown(tmp_path, executor, sig):
    r, marker, rep = _run_with_test_plugins(tmp_path, """
        name: p
        nodes:
          a: {plugin: core.counter, params: {rate_hz: 200}}
          s: {plugin: t.signaller, inputs: {twist_in: a/twist}}
          motor: {plugin: t.motor, inputs: {cmd: s/twist_out}}
        """, executor, sig)
    code = {"SIGINT": 130, "SIGTERM": 143}[sig]
    assert r.returncode == code, (r.returncode, r.stderr)
    assert marker.read_text() == "motor stopped"  # the motor's teardown ran to its end
    s = json.loads((rep / "summary.json").read_text())
    assert s["exit_code"] == code and s["exit_reason"] == f"interrupted ({sig})"
    assert f"p: interrupted ({sig}) (" in r.stderr
    assert "navflow: already stopping" in r.stderr  # the teardown's own signal was the second one


@pytest.mark.parametrize("executor", ["lockstep", "realtime"])
def test_a_signal_during_a_normal_ends_teardown_does_not_cut_it_short(tmp_path, executor):
    """The run ends by its frame limit; the motor's teardown (the robot's stop command) is where the
    first SIGTERM lands. It used to raise KeyboardInterrupt inside that teardown."""
    r, marker, rep = _run_with_test_plugins(tmp_path, """
        name: p
        nodes:
          a: {plugin: core.counter, params: {rate_hz: 200, count: 5}}
          motor: {plugin: t.motor, inputs: {cmd: a/twist}}
        """, executor, "SIGTERM")
    assert marker.read_text() == "motor stopped", r.stderr  # the teardown ran to its end
    s = json.loads((rep / "summary.json").read_text())
    assert r.returncode == 0 and s["exit_code"] == 0, (r.returncode, r.stderr)  # the run had ended normally
    assert "Traceback" not in r.stderr


def _split_pipeline(tmp_path, src_params: str, sink_plugin: str):
    """A two-host pipeline on a free local port: ``src`` (core.counter) on host b, ``sink`` on host a."""
    import socket

    with socket.socket() as sk:
        sk.bind(("127.0.0.1", 0))
        port = sk.getsockname()[1]
    pipeline = tmp_path / "split.yaml"
    pipeline.write_text(textwrap.dedent(f"""
        name: split
        executor: zenoh
        hosts:
          a: {{listen: ["tcp/127.0.0.1:{port}"]}}
          b: {{connect: ["tcp/127.0.0.1:{port}"]}}
        nodes:
          src: {{plugin: core.counter, host: b, params: {src_params}}}
          sink: {{plugin: {sink_plugin}, host: a, inputs: {{msg: src/twist}}}}
        """))
    return pipeline


def test_sigterm_while_a_zenoh_host_waits_for_its_peers_stops_it(tmp_path):
    """A host whose peers never come up waits up to --peer-timeout (here 300 s) before it fails;
    SIGTERM during that wait ends it at once, with the report (its sources torn down)."""
    import signal

    pipeline = _split_pipeline(tmp_path, "{rate_hz: 50}", "core.recorder")
    rep = tmp_path / "rep"
    p = subprocess.Popen([sys.executable, "-m", "nav_core.cli", "run", str(pipeline), "--host", "a",
                          "--peer-timeout", "300", "--report", str(rep)], cwd=REPO, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)
    try:
        # the host's note that it is waiting for 'src' (host b is never started; the note comes
        # PEER_NOTE_S into the wait): a sleep instead could signal a slow start before the wait
        import threading

        guard = threading.Timer(60.0, p.kill)  # the note never coming must not hang the test 300 s
        guard.start()
        first = ""
        while "is waiting for 'src' of host 'b'" not in first:
            line = p.stderr.readline()
            assert line, (first, p.poll())  # ended, or closed stderr, before it waited
            first += line
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=60)  # a hang guard: far below the 300 s it would wait for
    finally:
        guard.cancel()
        if p.poll() is None:
            p.kill()
    assert p.returncode == 143, (p.returncode, first + err)
    s = json.loads((rep / "summary.json").read_text())
    assert s["exit_reason"] == "interrupted (SIGTERM)"


PROBE_SCRIPT = textwrap.dedent('''
    import os, sys
    import nav_core.graph
    from nav_core.cli import main
    from nav_core.registry import Registry
    from plugins.core.basic import Counter, Recorder

    class Probe(Recorder):  # a recorder that says when its first message came
        def process(self, msg):
            if not self.received:
                open(os.environ["GOT"], "w").close()
            return super().process(msg)

    nav_core.graph.default_registry = lambda: Registry(
        extra={"core.counter": Counter, "t.probe": Probe}, use_entry_points=False)
    sys.exit(main(sys.argv[1:]))
''')


def test_a_host_stopped_by_its_operator_ends_its_peers_normally(tmp_path):
    """An audit: Ctrl-C on the robot host of a split pipeline (exit 130, correct) made the laptop
    report "producer 'src' (host b) was lost", exit 1, as if the robot had crashed. An interrupted
    host now announces its end with the signal as the reason; its peers end with exit 0 and say why."""
    import signal
    import time

    pipeline = _split_pipeline(tmp_path, "{count: 1000000, rate_hz: 50}", "t.probe")
    script = tmp_path / "navflow_with_probe.py"
    script.write_text(PROBE_SCRIPT)
    got = tmp_path / "got"
    kw = dict(cwd=REPO, env={**os.environ, "GOT": str(got)}, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
              text=True, preexec_fn=_default_sigint)
    a = subprocess.Popen([sys.executable, str(script), "run", str(pipeline), "--host", "a"], **kw)
    b = subprocess.Popen([sys.executable, str(script), "run", str(pipeline), "--host", "b"], **kw)
    try:
        t0 = time.monotonic()  # until host a has received a message: the pair is up and running
        while not got.exists():
            assert a.poll() is None and b.poll() is None and time.monotonic() - t0 < 60, (a.poll(), b.poll())
            time.sleep(0.05)
        b.send_signal(signal.SIGINT)
        b_out, b_err = b.communicate(timeout=60)
        a_out, a_err = a.communicate(timeout=60)
    finally:
        for p in (a, b):
            if p.poll() is None:
                p.kill()
    assert b.returncode == 130, b_err
    assert a.returncode == 0, a_out + a_err
    assert "end of stream (remote producers ended: src: interrupted (SIGINT))" in a_out, a_out + a_err
    assert "lost" not in a_err, a_err


def _default_sigint():
    """A child started from a shell job may inherit SIGINT ignored; this test needs it delivered."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)


# a stage and a source whose setup hangs (a driver handshake that never answers) until RELEASE
# exists, each recording its teardown; and a motor that records its teardown (its stop command)
HANG_SCRIPT = textwrap.dedent('''
    import os, sys, time
    import nav_core.graph
    from nav_core.cli import main
    from nav_core.plugin import Input, Plugin
    from nav_core.registry import Registry
    from plugins.core.basic import Counter, Relay
    from schemas.messages import Twist

    def note(text):
        with open(os.environ["LOG"], "a") as f:
            f.write(text + "\\n")

    def hang(node):
        note(f"{node} setup")
        t0 = time.monotonic()
        while not os.path.exists(os.environ["RELEASE"]) and time.monotonic() - t0 < 60:
            time.sleep(0.01)

    class HangingStage(Relay):
        def setup(self):
            hang(self.ctx.node_id)

        def teardown(self):
            note(f"{self.ctx.node_id} teardown")

    class HangingSource(Counter):
        def setup(self):
            hang(self.ctx.node_id)

    class Motor(Plugin):
        cmd = Input(Twist)

        def process(self, cmd):
            return None

        def teardown(self):
            note("motor teardown")

    nav_core.graph.default_registry = lambda: Registry(
        extra={"core.counter": Counter, "t.hang_stage": HangingStage, "t.hang_source": HangingSource,
               "t.motor": Motor}, use_entry_points=False)
    sys.exit(main(sys.argv[1:]))
''')


def _three_sigterms_while_hanging(tmp_path, pipeline_text, executor):
    """Start the run, wait for the hanging setup, send SIGTERM three times; returns (process, stderr, log)."""
    import signal
    import time

    script = tmp_path / "navflow_with_test_plugins.py"
    script.write_text(HANG_SCRIPT)
    pipeline = tmp_path / "p.yaml"
    pipeline.write_text(textwrap.dedent(pipeline_text))
    log, release = tmp_path / "log.txt", tmp_path / "release"
    env = {**os.environ, "LOG": str(log), "RELEASE": str(release)}
    p = subprocess.Popen([sys.executable, str(script), "run", str(pipeline), "--executor", executor,
                          "--report", str(tmp_path / "rep")], cwd=REPO, env=env, stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint)
    try:
        for _ in range(600):  # up to the hanging setup
            if log.exists() and "setup" in log.read_text():
                break
            time.sleep(0.1)
        for _ in range(3):
            p.send_signal(signal.SIGTERM)
            time.sleep(0.5)  # one signal handled at a time (two pending at once would count as one)
        _, err = p.communicate(timeout=50)  # a hang guard: below the 60 s the setup would hang
    finally:
        release.touch()
        if p.poll() is None:
            p.kill()
    return p, err, log.read_text()


@pytest.mark.parametrize("executor", ["lockstep", "realtime"])
def test_a_third_sigterm_in_a_hanging_setup_keeps_the_sigterm_exit_and_tears_that_node_down(tmp_path, executor):
    """The third signal raises KeyboardInterrupt into the hanging setup (on the main thread). The run
    then ended 'interrupted', exit 130, for a SIGTERM (143), and the node whose setup was given up
    on was never torn down (a setup that raises is)."""
    p, err, log = _three_sigterms_while_hanging(tmp_path, """
        name: p
        nodes:
          a: {plugin: core.counter, params: {rate_hz: 100}}
          s: {plugin: t.hang_stage, inputs: {twist_in: a/twist}}
          motor: {plugin: t.motor, inputs: {cmd: s/twist_out}}
        """, executor)
    assert "third signal" in err, err
    assert p.returncode == 143, (p.returncode, err)
    s = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert s["exit_code"] == 143 and s["exit_reason"] == "interrupted (SIGTERM)", s
    assert "s teardown" in log, log


def test_a_third_signal_while_the_stop_waits_for_a_hanging_source_still_stops_the_motor(tmp_path):
    """A source sets up on its own thread; on a signal the main thread stops and waits (up to 5 s)
    for the source threads. A third signal there raised KeyboardInterrupt out of that wait: the
    motor was never torn down (its stop command never sent) and no summary.json was written."""
    p, err, log = _three_sigterms_while_hanging(tmp_path, """
        name: p
        nodes:
          cam: {plugin: t.hang_source, params: {rate_hz: 100}}
          motor: {plugin: t.motor, inputs: {cmd: cam/twist}}
        """, "realtime")
    assert "third signal" in err, err
    assert "motor teardown" in log, (log, err)
    assert p.returncode == 143, (p.returncode, err)
    s = json.loads((tmp_path / "rep" / "summary.json").read_text())
    assert s["exit_reason"] == "interrupted (SIGTERM)", s


def test_a_signal_right_after_the_handler_is_installed_is_not_lost(monkeypatch):
    """_interrupt_once installed its handlers, then cleared STOP: a SIGTERM in between was recorded,
    then erased, and the run went on as if it had never come (systemd's stop ignored)."""
    import signal

    from nav_core import cli
    from nav_core.executors.base import STOP

    real = signal.signal

    def install_then_signal(sig, handler):
        prev = real(sig, handler)
        if sig == signal.SIGTERM and callable(handler):  # the handler is in place: the signal comes now
            signal.raise_signal(signal.SIGTERM)
        return prev

    monkeypatch.setattr(signal, "signal", install_then_signal)
    with cli._interrupt_once():
        assert STOP.pending() and STOP.code == 143
    assert not STOP.pending()


def test_the_signal_handlers_are_in_place_before_the_heavy_imports():
    """A SIGTERM in the first 0.2-0.5 s (numpy and pydantic loading) ended navflow run with no line
    and no report: the handlers came with the executors' module. They need nothing heavy now."""
    code = ("import signal, sys; from nav_core.cli import _interrupt_once; cm = _interrupt_once(); cm.__enter__(); "
            "print(signal.getsignal(signal.SIGTERM) not in (signal.SIG_DFL, None), "
            "sorted(m for m in ('numpy', 'pydantic', 'yaml') if m in sys.modules))")
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.split() == ["True", "[]"], (r.stdout, r.stderr)
