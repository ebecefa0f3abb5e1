"""The process's stop request: what ``navflow run``'s SIGINT / SIGTERM handler records and the
executors poll. No imports: the CLI installs its handlers before anything heavy loads."""

from __future__ import annotations


class StopRequest:
    """A stop asked for from outside the run: ``navflow run``'s SIGINT / SIGTERM handler.

    The handler only writes :attr:`signum` (a plain attribute write is safe wherever the signal
    lands; raising KeyboardInterrupt there could land inside a ``threading`` lock operation and
    hang the stop, or cut a teardown short). The executors poll :meth:`pending` between ticks,
    between node set-ups and while they wait, and end the run with :attr:`reason` and
    :attr:`code` (128 + the signal number: 130 for SIGINT, 143 for SIGTERM).
    """

    NAMES = {2: "SIGINT", 15: "SIGTERM"}

    def __init__(self) -> None:
        self.signum = 0
        #: True while the executor runs the nodes' teardowns: a further signal then never raises
        #: (a motion sink's stop command must not be cut short); SIGKILL still ends the process
        self.tearing_down = False

    def request(self, signum: int) -> bool:
        """Record the first request; False if one was recorded already."""
        if self.signum:
            return False
        self.signum = int(signum)
        return True

    def clear(self) -> None:
        self.signum = 0
        self.tearing_down = False

    def pending(self) -> bool:
        return self.signum != 0

    def interrupted(self) -> tuple[str, int]:
        """How a run that a KeyboardInterrupt ended reports it: the recorded signal's reason and
        code (navflow run's third signal), else a library caller's Ctrl-C, 130."""
        return (self.reason, self.code) if self.pending() else ("interrupted", 130)

    @property
    def reason(self) -> str:
        return f"interrupted ({self.NAMES.get(self.signum, f'signal {self.signum}')})"

    @property
    def code(self) -> int:
        return 128 + self.signum


#: the process's stop request (set by the CLI's signal handler, polled by the executors)
STOP = StopRequest()
