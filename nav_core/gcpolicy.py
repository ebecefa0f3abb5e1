"""Python's cyclic garbage collector around a run's start-up.

Start-up allocates some 140,000 long-lived objects (numba's typing and lowering registries, MuJoCo,
pydantic's validators). While they are being made, the collector keeps walking them: about 0.1 s
of a 0.8-0.9 s warm start here. Once they exist, every full collection still walks them, a
~28 ms pause in the middle of a control loop.

``navflow run`` therefore calls :func:`defer` first: collection is off until every node of this
process has run once (:func:`called`, from the executor's per-call bookkeeping) or ``max_s``
has passed (a timer), whichever is first. Then :func:`settle` collects once (the garbage start-up
made while collection was off: a few thousand objects warm, ~300,000 while numba compiles on a
cold cache), moves everything still alive into the permanent generation (``gc.freeze()``) and
turns collection back on, so later collections walk only what the run itself allocates. That one
collection is the price: 0.1-0.25 s here, once, right after every node's first call (in a robot's
run, between its first and second command), instead of the passes spread over start-up. The run's
end also settles; :func:`resume` turns collection back on without freezing (``navflow run``
exiting before a run started). Nothing changes for code that never calls :func:`defer` (tests,
studies, library users): the other functions are then no-ops.
"""

from __future__ import annotations

import gc
import threading
from typing import Iterable

deferred = False  # read on every node call: a plain module global, no lock
_pending: set[str] | None = None
_timer: threading.Timer | None = None
_lock = threading.Lock()


def defer(max_s: float = 10.0) -> None:
    """Turn cyclic collection off until start-up is over (at most ``max_s`` seconds)."""
    global deferred, _pending, _timer
    with _lock:
        if deferred or not gc.isenabled():
            return  # already deferred, or the caller manages the collector itself
        gc.disable()
        deferred, _pending = True, None
        _timer = threading.Timer(max_s, settle)
        _timer.daemon = True
        _timer.name = "navflow-gc-deadline"
        _timer.start()


def expect(node_ids: Iterable[str]) -> None:
    """The nodes this process runs: start-up is over once each has been called once."""
    global _pending
    with _lock:
        if deferred:
            _pending = set(node_ids) if _pending is None else _pending | set(node_ids)


def called(node_id: str) -> None:
    """A node finished a call (the executors call this only while :data:`deferred`)."""
    with _lock:
        if not deferred or _pending is None:
            return
        _pending.discard(node_id)
        if _pending:
            return
        _end(freeze=True)


def settle() -> None:
    """Start-up is over: collect, freeze what is alive, turn collection back on (idempotent)."""
    with _lock:
        _end(freeze=True)


def resume() -> None:
    """Turn collection back on without freezing anything (idempotent)."""
    with _lock:
        _end(freeze=False)


def _end(freeze: bool) -> None:
    global deferred, _pending, _timer
    if not deferred:
        return
    if _timer is not None and _timer is not threading.current_thread():
        _timer.cancel()
    deferred, _pending, _timer = False, None, None
    if freeze:
        gc.collect()  # start-up's garbage must not go into the permanent generation
        gc.freeze()
    gc.enable()
