"""Transports that carry a graph's edges between processes and hosts.

:class:`Transport` is the interface the real-time executor drives; :class:`ZenohTransport`
(``nav_core.transport.zenoh_transport``) implements it over zenoh 1.x. Importing this package
does not import zenoh.
"""

from __future__ import annotations

from typing import Callable, Protocol

from schemas.messages import Message


class Transport(Protocol):
    """What an executor needs from a transport.

    ``subscribe``: ``deliver(msg)`` is called for each received message and then ``after()`` once
    per batch (everything that had arrived), both on a receive thread the transport owns for that
    subscription, never on a thread of the network library: ``after`` may run node code.
    ``on_lost`` and ``on_alive`` may run on the network library's threads: they must only enqueue
    or set a flag, never block. ``finish(node, reason)`` tells the peers a local node ended
    normally; ``watch_end`` reports such an end of a remote node (and its token then going away is
    not a loss). ``subscribe`` drops (and counts) a message that is not an ``expect`` (the edge's
    input type). A transport may have an ``on_duplicate(node, sessions)`` attribute, which the
    executor sets: it is called when two processes announce the same node.
    """

    def open(self, pipeline: str, host: str) -> object: ...

    def publisher(self, node: str, port: str, congestion: str | None = None) -> Callable[[Message], None]: ...

    def subscribe(
        self, node: str, port: str, deliver: Callable[[Message], None], after: Callable[[], None] | None = None,
        expect: type = Message,
    ) -> None: ...

    def announce(self, node: str) -> None: ...

    def watch(
        self, node: str, on_lost: Callable[[str], None], on_alive: Callable[[str], None] | None = None
    ) -> None: ...

    def wait_for_peers(self, nodes: list[str], timeout_s: float) -> list[str]: ...

    def finish(self, node: str, reason: str) -> None: ...

    def watch_end(self, node: str, on_end: Callable[[str, str], None]) -> None: ...

    def close(self) -> None: ...


def zenoh_error_text(exc: BaseException) -> str:
    """One line of a zenoh error for the user, without the Rust source locations zenoh appends
    (`` at /root/.cargo/.../tcp.rs:61.``).

    >>> zenoh_error_text(RuntimeError("Can not create a new TCP listener bound to tcp/127.0.0.1:7447: "
    ...     "[127.0.0.1:7447: Address already in use (os error 98) at /x/tcp.rs:61.] at /y/unicast.rs:338."))
    'Can not create a new TCP listener bound to tcp/127.0.0.1:7447: [127.0.0.1:7447: Address already in use (os error 98)]'
    """
    import re

    text = " ".join(str(exc).split())
    text = re.sub(r"\s+at\s+\S+\.rs:\d+\.?", "", text)
    return text.strip().rstrip(".") or type(exc).__name__


__all__ = ["Transport", "zenoh_error_text"]
