"""A simulated controller's RMI on loopback for the tests, and a raw client that shows the
bytes: packets written by hand, replies read one line at a time."""

from __future__ import annotations

import json
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from engine.sim.cell import SimCell
from engine.wire.peer import CellPeer
from engine.wire.rmi_server import RmiServer


@contextmanager
def rmi_cell(
    robot: str = "lrmate200ic", *, port: int = 0, session_port: int = 0, **kwargs: Any
) -> Iterator[tuple[SimCell, CellPeer, RmiServer]]:
    """A cell running in real time with its RMI on ``port`` / ``session_port`` (0: free)."""
    cell = SimCell(robot, seed=3)
    peer = CellPeer(cell)
    server = RmiServer(peer, "127.0.0.1", port, session_port, **kwargs)
    peer.start()
    try:
        yield cell, peer, server
    finally:
        peer.stop()
        server.close()


class Raw:
    """A PC speaking RMI by hand: `send` a packet (a dict, or bytes as they are), `read` the
    next line the controller sends."""

    def __init__(self, port: int, *, connect: bool = True) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5.0)
        self.buffer = b""
        if connect:
            self.send({"Communication": "FRC_Connect"})
            reply = self.read()
            assert reply["ErrorID"] == 0, reply
            self.sock.close()
            self.sock = socket.create_connection(("127.0.0.1", reply["PortNumber"]), timeout=5.0)

    def send(self, packet: dict[str, Any] | bytes) -> None:
        data = packet if isinstance(packet, bytes) else json.dumps(packet).encode() + b"\r\n"
        self.sock.sendall(data)

    def line(self, timeout: float = 5.0) -> bytes:
        t_end = time.monotonic() + timeout
        while b"\r\n" not in self.buffer:
            self.sock.settimeout(max(t_end - time.monotonic(), 1e-3))
            data = self.sock.recv(65536)
            if not data:
                raise EOFError("the controller closed the connection")
            self.buffer += data
        line, self.buffer = self.buffer.split(b"\r\n", 1)
        return line

    def read(self, timeout: float = 5.0) -> dict[str, Any]:
        return json.loads(self.line(timeout))

    def ask(self, packet: dict[str, Any]) -> dict[str, Any]:
        self.send(packet)
        return self.read()

    def closed(self, timeout: float = 3.0) -> bool:
        """The controller has closed this connection (within ``timeout``)."""
        self.sock.settimeout(timeout)
        try:
            return self.sock.recv(1) == b""
        except (TimeoutError, ConnectionResetError):
            return False

    def close(self) -> None:
        self.sock.close()


def motion(sequence_id: int, position: dict[str, float], speed: float = 100.0) -> dict[str, Any]:
    """``FRC_LinearMotion`` to ``position`` in UF1/UT1, FINE."""
    return {
        "Instruction": "FRC_LinearMotion",
        "SequenceID": sequence_id,
        "Configuration": {
            "UToolNumber": 1,
            "UFrameNumber": 1,
            "Front": 1,
            "Up": 1,
            "Left": 0,
            "Flip": 0,
            "Turn4": 0,
            "Turn5": 0,
            "Turn6": 0,
        },
        "Position": position,
        "SpeedType": "mmSec",
        "Speed": speed,
        "TermType": "FINE",
    }
