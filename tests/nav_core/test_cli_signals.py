"""`navflow run` under SIGINT and SIGTERM: the run stops like Ctrl-C (every node torn down, the
report written, exit 130), also when a second signal arrives while the nodes are being torn down."""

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
            os.kill(os.getpid(), SIG)  # the user presses Ctrl-C again, or a service manager insists
            for _ in range(1000):  # the signal is handled on the main thread, maybe this one
                pass
            with open(os.environ["MARKER"], "w") as f:
                f.write("motor stopped")

    nav_core.graph.default_registry = lambda: Registry(
        extra={"core.counter": Counter, "t.signaller": Signaller, "t.motor": Motor}, use_entry_points=False)
    sys.exit(main(sys.argv[1:]))
''')


@pytest.mark.parametrize("executor", ["lockstep", "realtime"])
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_stops_the_run_cleanly_and_a_second_one_does_not_abort_the_teardown(tmp_path, executor, sig):
    script = tmp_path / "navflow_with_test_plugins.py"
    script.write_text(SCRIPT)
    pipeline = tmp_path / "p.yaml"
    pipeline.write_text(textwrap.dedent("""
        name: p
        nodes:
          a: {plugin: core.counter, params: {rate_hz: 200}}
          s: {plugin: t.signaller, inputs: {twist_in: a/twist}}
          motor: {plugin: t.motor, inputs: {cmd: s/twist_out}}
        """))
    marker, rep = tmp_path / "motor.txt", tmp_path / "rep"
    env = {**os.environ, "SIG": sig, "MARKER": str(marker)}
    r = subprocess.run([sys.executable, str(script), "run", str(pipeline), "--executor", executor,
                        "--report", str(rep)], cwd=REPO, env=env, capture_output=True, text=True, timeout=120,
                       preexec_fn=_default_sigint)
    assert r.returncode == 130, (r.returncode, r.stderr)
    assert marker.read_text() == "motor stopped"  # the motor's teardown ran to its end
    s = json.loads((rep / "summary.json").read_text())
    assert s["exit_code"] == 130 and s["exit_reason"] == "interrupted"
    assert "p: interrupted after" in r.stderr


def _default_sigint():
    """A child started from a shell job may inherit SIGINT ignored; this test needs it delivered."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_DFL)
