"""The PC's side of RMI: the connect handshake, one session, commands and instructions with
deadlines.

`RmiClient` connects as RMI-MAN 2.2 says (``FRC_Connect`` on the connect port, then the
session port the reply names) and reads the session on a thread of its own, so that an
instruction's reply, which comes when the instruction has executed, and the controller's
unsolicited ``FRC_SystemFault`` / ``FRC_Terminate`` are taken whenever they arrive. A command
waits for its reply (one command at a time, as RMI-MAN 2.3 asks) within ``timeout`` seconds
on the monotonic clock, else `TimeoutError`. A reply with a non-zero ErrorID raises
`RmiRefused`. A lost connection raises `ConnectionError` and is made again at the next call.

Why our own client rather than one of the published ones: fanuc_ucl (the most complete) dials
the connect port 16001 only, so a test or a second simulated cell on one host cannot use
another, and it runs its requests on a Rust thread with timeouts of its own; fanuc_rmi blocks
every call for up to 60 s and prints to stdout. RMI is JSON lines: a client that puts every
wait on the engine's deadline is short. The published clients are used to test the server.
"""

from __future__ import annotations

import socket
import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

from engine.errors import RobotError
from engine.wire import rmi_protocol as p
from engine.wire import sockets
from engine.wire.rmi_protocol import LineSplitter, LineTooLong, PacketError

DEFAULT_TIMEOUT = 2.0  # [s] per command; the controller answers commands at once
ROUND_TRIPS = 10_000  # round-trip times kept


class RmiRefused(RobotError):
    """The controller answered with a non-zero ErrorID (`error_id`)."""

    def __init__(self, name: str, error_id: int) -> None:
        super().__init__(f"{name}: {p.error_text(error_id)}")
        self.error_id = error_id


class RmiClient:
    """One RMI session with the controller at ``host`` (connect port ``port``).

    Args:
        host: The controller's address.
        port: Its connect port (RMI-MAN: 16001).
        timeout: Deadline of a command and of connecting [s].
        clock: The monotonic clock the deadlines are on.
    """

    def __init__(
        self,
        host: str,
        port: int = p.CONNECT_PORT,
        *,
        timeout: float = DEFAULT_TIMEOUT,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.host, self.port, self.timeout = host, port, timeout
        self.clock = clock
        self.version: tuple[int, int] | None = None
        self._sock: socket.socket | None = None
        self._reader: threading.Thread | None = None
        self._command_lock = threading.Lock()  # one command at a time (RMI-MAN 2.3)
        self._cond = threading.Condition()
        self._command_reply: dict[str, Any] | None = None
        self._done: dict[int, dict[str, Any]] = {}  # instruction replies by SequenceID
        self.faults: list[int] = []  # SequenceIDs of FRC_SystemFault, in order
        self.connections = 0  # sessions made so far (a reconnect counts)
        self._lost: str | None = "not connected"
        # [s] of the latest commands, for the benchmark (bounded: a session may run for days)
        self.round_trips: deque[float] = deque(maxlen=ROUND_TRIPS)

    # -- the session -----------------------------------------------------------------------

    @property
    def connected(self) -> bool:
        with self._cond:
            return self._lost is None

    def connect(self) -> None:
        """The handshake and the session (a live one is closed first).

        Raises:
            ConnectionError: The controller could not be reached or refused (ErrorID named).
            TimeoutError: It did not answer within ``timeout``.
        """
        self.close()
        packet = {"Communication": "FRC_Connect"}
        with socket.create_connection((self.host, self.port), timeout=self.timeout) as conn:
            conn.sendall(p.encode(packet))
            reply = self._read_one(conn)
        if reply.get("ErrorID") != 0:
            raise ConnectionError(f"FRC_Connect: {p.error_text(int(reply.get('ErrorID', -1)))}")
        port = reply.get("PortNumber")
        if isinstance(port, bool) or not isinstance(port, int) or not 0 < port < 65536:
            raise ConnectionError(f"FRC_Connect: PortNumber {port!r} is not a port")
        self.version = (int(reply.get("MajorVersion", 0)), int(reply.get("MinorVersion", 0)))
        sock = sockets.connect(self.host, port, self.timeout)
        with self._cond:
            self._sock, self._lost = sock, None
            self._command_reply, self._done, self.faults = None, {}, []
            self.connections += 1
        self._reader = threading.Thread(target=self._read, args=(sock,), daemon=True)
        self._reader.start()

    def close(self) -> None:
        """End the session without a word (a PC that goes away)."""
        with self._cond:
            sock, self._sock = self._sock, None
            self._lost = self._lost or "closed by the PC"
            self._cond.notify_all()
        if sock is not None:
            sockets.close(sock)

    def disconnect(self) -> None:
        """``FRC_Disconnect`` (RMI_MOVE ends) and close."""
        try:
            if self.connected:
                self._exchange({"Communication": "FRC_Disconnect"}, "Communication")
        finally:
            self.close()

    def _read_one(self, conn: socket.socket) -> dict[str, Any]:
        splitter, deadline = LineSplitter(), self.clock() + self.timeout
        while True:
            conn.settimeout(max(deadline - self.clock(), 1e-3))
            data = conn.recv(p.MAX_LINE)
            if not data:
                raise ConnectionError("FRC_Connect: the controller closed the connection")
            for line in splitter.feed(data):
                if isinstance(line, LineTooLong):
                    raise ConnectionError(f"FRC_Connect: {line}")
                return p.parse(line)

    def _read(self, sock: socket.socket) -> None:
        splitter, why = LineSplitter(), "the controller closed the session"
        try:
            while True:
                data = sock.recv(65536)
                if not data:
                    break
                for line in splitter.feed(data):
                    self._take(line)
        except OSError as exc:
            why = f"{type(exc).__name__}: {exc}"
        except PacketError as exc:
            why = f"the controller sent what is not a packet ({exc})"
        with self._cond:
            if self._sock is sock:
                self._lost = self._lost or why
            self._cond.notify_all()

    def _take(self, line: bytes | LineTooLong) -> None:
        if isinstance(line, LineTooLong):
            raise PacketError(p.INVALID_TEXT, str(line))
        packet = p.parse(line)
        kind = next(iter(packet))
        with self._cond:
            if kind == "Instruction":
                self._done[int(packet.get("SequenceID", 0))] = packet
            elif packet[kind] == "FRC_SystemFault":
                self.faults.append(int(packet.get("SequenceID", 0)))
            elif packet[kind] == "FRC_Terminate":
                self._lost = "the controller terminated the session (FRC_Terminate)"
            else:
                self._command_reply = packet
            self._cond.notify_all()

    # -- requests ----------------------------------------------------------------------------

    def _send(self, packet: dict[str, Any]) -> None:
        with self._cond:
            if self._lost is not None or self._sock is None:
                raise ConnectionError(f"RMI session lost: {self._lost}")
            sock = self._sock
        try:
            sock.sendall(p.encode(packet))
        except OSError as exc:
            self.close()
            raise ConnectionError(f"RMI session lost: {type(exc).__name__}: {exc}") from exc

    def _exchange(self, packet: dict[str, Any], kind: str) -> dict[str, Any]:
        name = packet[kind]
        with self._command_lock:
            with self._cond:
                self._command_reply = None
            t0 = self.clock()
            self._send(packet)
            deadline = t0 + self.timeout
            with self._cond:
                while self._command_reply is None:
                    if self._lost is not None:
                        raise ConnectionError(f"{name}: RMI session lost: {self._lost}")
                    left = deadline - self.clock()
                    if left <= 0:
                        raise TimeoutError(f"{name}: no reply within {self.timeout:g} s")
                    self._cond.wait(left)
                reply, self._command_reply = self._command_reply, None
            self.round_trips.append(self.clock() - t0)
        if reply.get(kind) != name and reply.get("Command") != "Unknown":
            raise ConnectionError(f"{name}: the controller answered {reply!r}")
        error_id = reply.get("ErrorID")
        if error_id != 0:
            raise RmiRefused(name, int(error_id) if isinstance(error_id, int) else -1)
        return reply

    def command(self, name: str, **fields: Any) -> dict[str, Any]:
        """Send a command and return its reply (ErrorID 0).

        Raises:
            RmiRefused: A non-zero ErrorID.
            TimeoutError: No reply within ``timeout``.
            ConnectionError: The session is lost (it is made again at the next call).
        """
        self._reconnect_if_lost()
        return self._exchange({"Command": name, **fields}, "Command")

    def instruct(self, name: str, sequence_id: int, **fields: Any) -> None:
        """Send an instruction; its reply comes when it has executed (`reply_of`)."""
        self._reconnect_if_lost()
        with self._cond:
            self._done.pop(sequence_id, None)
        self._send({"Instruction": name, "SequenceID": sequence_id, **fields})

    def reply_of(self, sequence_id: int, wait: float = 0.0) -> dict[str, Any] | None:
        """The reply of instruction ``sequence_id`` if it comes within ``wait`` seconds
        (taken once), or an ``FRC_SystemFault`` arrives first; else None."""
        deadline = self.clock() + wait
        with self._cond:
            faults = len(self.faults)
            while True:
                reply = self._done.pop(sequence_id, None)
                if reply is None and self._lost is not None:
                    raise ConnectionError(f"RMI session lost: {self._lost}")
                left = deadline - self.clock()
                if reply is not None or left <= 0 or len(self.faults) > faults:
                    return reply
                self._cond.wait(left)

    def _reconnect_if_lost(self) -> None:
        with self._cond:
            lost = self._lost is not None
        if lost:
            self.connect()
