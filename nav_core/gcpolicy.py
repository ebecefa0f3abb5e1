"""Python's cyclic garbage collector around a run's start-up.

Start-up allocates some 140,000 long-lived objects (numba's typing and lowering registries, MuJoCo,
pydantic's validators). While they are being made, the collector keeps walking them: about 0.1 s
of a 0.8-0.9 s warm start here. Once they exist, every full collection still walks them, a
~28 ms pause in the middle of a control loop.

``navflow run`` therefore calls :func:`defer` first: collection is off until every node of this
process has run once (:func:`called`, from the executor's per-call bookkeeping) or ``max_s``
has passed, whichever is first. Then :func:`settle` moves everything alive into the permanent
generation (``gc.freeze()``) and turns collection back on, so later collections walk only what
the run itself allocates. The run's end also settles. Nothing changes for code that never calls
:func:`defer` (tests, studies, library users): :func:`called` and :func:`settle` are no-ops.
"""

from __future__ import annotations

import gc
import threading
import time
from typing import Iterable

deferred = False  # read on every node call: a plain module global, no lock
_pending: set[str] | None = None
_deadline = 0.0
_lock = threading.Lock()


def defer(max_s: float = 10.0) -> None:
    """Turn cyclic collection off until start-up is over (at most ``max_s`` seconds)."""
    global deferred, _deadline, _pending
    with _lock:
        if deferred or not gc.isenabled():
            return  # already deferred, or the caller manages the collector itself
        gc.disable()
        deferred, _deadline, _pending = True, time.monotonic() + max_s, None


def expect(node_ids: Iterable[str]) -> None:
    """The nodes this process runs: start-up is over once each has been called once."""
    global _pending
    with _lock:
        if deferred:
            _pending = set(node_ids) if _pending is None else _pending | set(node_ids)


def called(node_id: str) -> None:
    """A node finished a call (the executors call this only while :data:`deferred`)."""
    with _lock:
        if not deferred:
            return
        if _pending is not None:
            _pending.discard(node_id)
        if (_pending is not None and not _pending) or time.monotonic() > _deadline:
            _settle()


def settle() -> None:
    """Start-up is over: freeze what is alive and turn collection back on (idempotent)."""
    with _lock:
        _settle()


def _settle() -> None:
    global deferred, _pending
    if deferred:
        gc.freeze()
        gc.enable()
        deferred, _pending = False, None
