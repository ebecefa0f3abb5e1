"""The examples in the docstrings of nav_core, schemas, plugins and drivers run and give what they show.

pytest collects no doctest by itself here (no ``--doctest-modules``): this runs every module's
examples with the standard library's finder and runner, one test per module. An example marked
``# doctest: +SKIP`` (one needing a robot, a display or a long run) stays skipped. The simulator's
examples render headless: tests/conftest.py sets ``MUJOCO_GL=egl`` before anything imports mujoco.
"""

from __future__ import annotations

import doctest
import importlib
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PACKAGES = ("nav_core", "schemas", "plugins", "drivers")


def _modules_with_examples() -> list[str]:
    """Dotted names of the packages' modules whose source holds a ``>>>`` prompt (a doctest has one)."""
    out = []
    for top in PACKAGES:
        for f in sorted((REPO / top).rglob("*.py")):
            if ">>>" in f.read_text(encoding="utf-8"):
                parts = f.relative_to(REPO).with_suffix("").parts
                out.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return out


MODULES = _modules_with_examples()


def test_the_examples_are_found():
    assert len(MODULES) >= 15 and {"nav_core.codec", "schemas.robot", "drivers.sim.odometry"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    mod = importlib.import_module(name)
    tests = [t for t in doctest.DocTestFinder().find(mod) if t.examples]
    assert tests, f"{name}: '>>>' in the source but no docstring example was found"
    report: list[str] = []
    # ELLIPSIS on, as the examples are written (a float shown as "15.8..."); nothing else relaxed
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS)
    for t in tests:
        runner.run(t, out=report.append)
    assert runner.failures == 0, "".join(report)
