"""The tracker's side of the wire: frames served to every client that connects, in the
project's format (`engine.wire.tracker_format`), as a bridge on the tracker's PC serves them
(the simulated cell's `dpc sim serve` is one).

Each client has a thread and a queue of its own: `publish` never waits for a client. A client
that reads too slowly loses its oldest frames (its queue holds `CLIENT_QUEUE`), one that goes
away is dropped; neither holds up the others or the cell. What a client sends is ignored:
the stream runs one way.
"""

from __future__ import annotations

import contextlib
import queue
import socket
import threading
from collections.abc import Callable
from typing import Generic, TypeVar

from engine.tracker.frame import TrackerFrame
from engine.wire import sockets
from engine.wire.tracker_format import encode_frame

CLIENT_QUEUE = 58  # frames a slow client may be behind: 2 s at 29 Hz

M = TypeVar("M")


class BroadcastServer(Generic[M]):
    """Messages (``encode(message)``) to every client of ``host:port`` (port 0: one the OS
    chooses, `port` says which).

    Raises:
        OSError: The port cannot be bound.
    """

    def __init__(
        self, encode: Callable[[M], bytes], host: str = "127.0.0.1", port: int = 0
    ) -> None:
        self._encode = encode
        self._sock = sockets.listen(host, port)
        self._clients: list[_Client] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._acceptor = threading.Thread(
            target=sockets.accept_loop,
            args=(self._sock, self._stop, self._take),
            name="broadcast-accept",
            daemon=True,
        )
        self._acceptor.start()

    @property
    def port(self) -> int:
        return int(self._sock.getsockname()[1])

    @property
    def clients(self) -> int:
        """Clients connected now."""
        with self._lock:
            self._clients = [c for c in self._clients if c.alive]
            return len(self._clients)

    def publish(self, item: M) -> None:
        """Send ``item`` to every client (queued; never waits)."""
        message = self._encode(item)
        with self._lock:
            self._clients = [c for c in self._clients if c.alive]
            for client in self._clients:
                client.put(message)

    def close(self) -> None:
        """Stop accepting, drop every client."""
        self._stop.set()
        self._acceptor.join(timeout=2.0)
        self._sock.close()
        with self._lock:
            for client in self._clients:
                client.close()
            self._clients = []

    def _take(self, conn: socket.socket) -> None:
        with self._lock:
            self._clients.append(_Client(conn))


class TrackerServer(BroadcastServer[TrackerFrame]):
    """Tracker frames to every client of ``host:port``, in the project's wire format."""

    def __init__(self, host: str = "127.0.0.1", port: int = 0) -> None:
        super().__init__(encode_frame, host, port)


class _Client:
    """One connection: a queue of messages and the thread that sends them."""

    def __init__(self, conn: socket.socket) -> None:
        self.conn = conn
        self.queue: queue.Queue[bytes] = queue.Queue(maxsize=CLIENT_QUEUE)
        self.alive = True
        self.thread = threading.Thread(target=self._send, name="tracker-client", daemon=True)
        self.thread.start()

    def put(self, message: bytes) -> None:
        while True:
            try:
                self.queue.put_nowait(message)
                return
            except queue.Full:  # too slow: its oldest frame goes
                with contextlib.suppress(queue.Empty):
                    self.queue.get_nowait()

    def close(self) -> None:
        self.alive = False
        self.put(b"")  # an empty message wakes the sender, which then stops
        sockets.close(self.conn)

    def _send(self) -> None:
        try:
            while self.alive:
                message = self.queue.get()
                if not message:
                    break
                self.conn.sendall(message)
        except OSError:
            pass  # the client went away
        finally:
            self.alive = False
