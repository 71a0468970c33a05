"""A TCP proxy that injects the wire's own faults between the PC and a server: late bytes,
a connection that stalls (lost packets, as TCP shows them: nothing arrives, then everything
at once, in order), and connections reset.

It forwards every connection to its target, each direction on a thread of its own that
holds a chunk until it is due (``delay`` after it arrived, and not before a stall ends), so
the order of the bytes never changes and a faulty proxy never reorders what TCP would not.
"""

from __future__ import annotations

import contextlib
import queue
import socket
import threading
import time

from engine.wire import sockets


class FaultProxy:
    """``host:port`` (0: free; `port` says which) forwarded to ``target``."""

    def __init__(self, target: tuple[str, int], host: str = "127.0.0.1", port: int = 0) -> None:
        self.target = target
        self.delay = 0.0  # [s] every chunk is held this long
        self._stall_until = 0.0
        self._sock = sockets.listen(host, port)
        self._lock = threading.Lock()
        self._pairs: list[tuple[socket.socket, socket.socket]] = []
        self._stop = threading.Event()
        threading.Thread(
            target=sockets.accept_loop,
            args=(self._sock, self._stop, self._take),
            name="proxy-accept",
            daemon=True,
        ).start()

    @property
    def port(self) -> int:
        return int(self._sock.getsockname()[1])

    def stall(self, seconds: float) -> None:
        """Nothing passes for ``seconds`` from now (what arrives meanwhile waits)."""
        self._stall_until = time.monotonic() + seconds

    def reset(self) -> None:
        """Every connection through the proxy closed at once (new ones are taken)."""
        with self._lock:
            pairs, self._pairs = self._pairs, []
        for a, b in pairs:
            sockets.close(a, reset=True)
            sockets.close(b, reset=True)

    def close(self) -> None:
        self._stop.set()
        self._sock.close()
        self.reset()

    def _take(self, client: socket.socket) -> None:
        try:
            server = sockets.connect(*self.target, timeout=2.0)
        except OSError:
            client.close()
            return
        with self._lock:
            self._pairs.append((client, server))
        for a, b in ((client, server), (server, client)):
            threading.Thread(target=self._pump, args=(a, b), daemon=True).start()

    def _pump(self, src: socket.socket, dst: socket.socket) -> None:
        try:
            while True:
                data = src.recv(65536)
                if not data:
                    break
                due = max(time.monotonic() + self.delay, self._stall_until)
                while (wait := max(due, self._stall_until) - time.monotonic()) > 0:
                    time.sleep(min(wait, 0.01))
                dst.sendall(data)
        except OSError:
            pass
        finally:
            for s in (src, dst):
                with contextlib.suppress(OSError):
                    s.shutdown(socket.SHUT_RDWR)


class UdpFaultProxy:
    """UDP ``host:port`` (0: free) relayed to ``target`` and back to the last client heard:
    each datagram released ``delay`` seconds after it came (late, in order, none lost), or
    dropped during a `drop` window (lost, as UDP loses them)."""

    def __init__(self, target: tuple[str, int], host: str = "127.0.0.1", port: int = 0) -> None:
        self.target = target
        self.delay = 0.0
        self._drop_until = 0.0
        self._front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._front.bind((host, port))
        self._back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._back.bind((host, 0))
        self._client: tuple[str, int] | None = None
        self._stop = threading.Event()
        self._due: queue.Queue[tuple[float, bytes, bool]] = queue.Queue()
        for src, upstream in ((self._front, True), (self._back, False)):
            src.settimeout(sockets.ACCEPT_POLL)
            threading.Thread(target=self._receive, args=(src, upstream), daemon=True).start()
        threading.Thread(target=self._release, daemon=True).start()

    @property
    def port(self) -> int:
        return int(self._front.getsockname()[1])

    def drop(self, seconds: float) -> None:
        """Every datagram either way is lost for ``seconds`` from now."""
        self._drop_until = time.monotonic() + seconds

    def close(self) -> None:
        self._stop.set()
        self._front.close()
        self._back.close()

    def _receive(self, src: socket.socket, upstream: bool) -> None:
        while not self._stop.is_set():
            try:
                data, addr = src.recvfrom(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            now = time.monotonic()
            if now < self._drop_until:
                continue
            if upstream:
                self._client = addr
            self._due.put((now + self.delay, data, upstream))

    def _release(self) -> None:
        while not self._stop.is_set():
            try:
                due, data, upstream = self._due.get(timeout=sockets.ACCEPT_POLL)
            except queue.Empty:
                continue
            if (wait := due - time.monotonic()) > 0:
                time.sleep(wait)
            try:
                if upstream:
                    self._back.sendto(data, self.target)
                elif self._client is not None:
                    self._front.sendto(data, self._client)
            except OSError:
                return
