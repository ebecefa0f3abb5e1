"""Cyclic GC around start-up (nav_core/gcpolicy.py): off until every local node ran once, then
everything alive is frozen and collection resumes; a run's end always resumes it."""

import gc
import time
import weakref

import pytest

import nav_core
from nav_core import cli, gcpolicy
from nav_core.executors.lockstep import LockstepExecutor
from nav_core.graph import build_graph
from nav_core.loader import load_document
from nav_core.run import run_graph
from nav_helpers import registry

FRAMES = """
    name: frames
    nodes:
      cam: {plugin: core.counter, params: {count: 12, width: 16, height: 8}}
      log: {plugin: core.recorder, inputs: {msg: cam/frame}}
    """


@pytest.fixture(autouse=True)
def restore_gc():
    assert gc.isenabled() and not gcpolicy.deferred
    yield
    gcpolicy.settle()
    gc.unfreeze()
    gc.enable()


def test_collection_resumes_frozen_once_every_node_has_run(write_yaml):
    g = build_graph(load_document(write_yaml("f.yaml", FRAMES)), registry())
    gcpolicy.defer()
    assert not gc.isenabled()
    ex = LockstepExecutor(g)  # instantiate() tells gcpolicy which nodes run here
    ex.start()
    assert not gc.isenabled()  # set up, but no node has run yet
    frozen = gc.get_freeze_count()
    ex.step()  # cam emits, log records: both ran once
    assert gc.isenabled() and not gcpolicy.deferred
    assert gc.get_freeze_count() > frozen  # start-up's objects went to the permanent generation
    ex.close()


def test_a_run_that_ends_before_every_node_ran_resumes_collection(write_yaml):
    g = build_graph(load_document(write_yaml("f.yaml", FRAMES)), registry())
    gcpolicy.defer()
    res = run_graph(g, frames=0, progress=False)  # no tick: no node ever runs
    assert res.ticks == 0
    assert gc.isenabled() and not gcpolicy.deferred


def test_the_deadline_resumes_collection_when_no_node_runs_at_all():
    gcpolicy.defer(max_s=1.0)
    gcpolicy.expect(["cam", "never"])
    gcpolicy.called("cam")
    assert not gc.isenabled()  # 'never' has not run and the deadline is ahead
    # nothing is called meanwhile: the timer thread ends the deferral. Its collection walks the
    # whole test session's heap, which can take a while on a loaded host: wait for it, bounded.
    give_up = time.monotonic() + 60.0
    while not (gc.isenabled() and not gcpolicy.deferred) and time.monotonic() < give_up:
        time.sleep(0.02)
    assert gc.isenabled() and not gcpolicy.deferred


def test_garbage_made_while_deferred_is_collected_not_frozen():
    class Cycle:
        pass

    gcpolicy.defer()
    c = Cycle()
    c.me = c  # only the cyclic collector can free it
    gone = []
    ref = weakref.ref(c, lambda _: gone.append(True))
    del c
    gcpolicy.expect(["a"])
    gcpolicy.called("a")
    assert gone and ref() is None
    assert gc.isenabled()


def test_navflow_run_that_never_starts_turns_collection_back_on(tmp_path, capsys):
    assert cli.main(["run", str(tmp_path / "missing.yaml")]) == 2
    assert gc.isenabled() and not gcpolicy.deferred
    assert gc.get_freeze_count() == 0  # nothing frozen: no run happened


def test_without_defer_nothing_changes():
    frozen = gc.get_freeze_count()
    gcpolicy.expect(["a"])
    gcpolicy.called("a")
    gcpolicy.settle()
    assert gc.isenabled() and gc.get_freeze_count() == frozen


def test_defer_leaves_a_collector_the_caller_turned_off_alone():
    gc.disable()
    gcpolicy.defer()
    assert not gcpolicy.deferred
    gcpolicy.settle()
    assert not gc.isenabled()  # still the caller's choice


def test_summary_reports_when_each_node_first_emitted(write_yaml, tmp_path):
    g = build_graph(load_document(write_yaml("f.yaml", FRAMES)), registry())
    res = run_graph(g, frames=3, progress=False, report_dir=tmp_path)
    nodes = res.summary["nodes"]
    since_start = time.perf_counter() - nav_core.STARTED
    assert 0 < nodes["cam"]["first_output_s"] < since_start
    assert nodes["log"]["first_output_s"] is None  # a sink never emits
