"""What every server and client on the wire does with its sockets, in one place.

`close` shuts a socket down before closing it: on Linux a close alone does not wake a thread
blocked in ``recv`` on it, and no FIN leaves until that call returns. `accept_loop` is each
server's accepting thread: it polls so that it can stop, and ends when its socket closes.
"""

from __future__ import annotations

import contextlib
import socket
import struct
import threading
from collections.abc import Callable

ACCEPT_POLL = 0.2  # [s] how often an accepting thread looks whether it should stop


def listen(host: str, port: int) -> socket.socket:
    """A TCP server socket on ``host:port`` (0: one the OS chooses), polled by `accept_loop`."""
    sock = socket.create_server((host, port))
    sock.settimeout(ACCEPT_POLL)
    return sock


def connect(host: str, port: int, timeout: float) -> socket.socket:
    """A TCP connection made within ``timeout`` seconds, blocking from then on (a reader
    thread owns it). Raises OSError (TimeoutError included) if it cannot be made."""
    sock = socket.create_connection((host, port), timeout=timeout)
    sock.settimeout(None)
    return sock


def close(sock: socket.socket, *, reset: bool = False) -> None:
    """Shut ``sock`` down and close it (``reset``: with an RST, as a dropped cable's peer
    sees a reset). Never raises."""
    with contextlib.suppress(OSError):
        if reset:
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        sock.shutdown(socket.SHUT_RDWR)
    sock.close()


def accept_loop(
    sock: socket.socket, stop: threading.Event, handle: Callable[[socket.socket], None]
) -> None:
    """``handle(conn)`` for every connection ``sock`` accepts, until ``stop`` is set or the
    socket is closed."""
    while not stop.is_set():
        try:
            conn, _ = sock.accept()
        except TimeoutError:
            continue
        except OSError:
            return
        handle(conn)
