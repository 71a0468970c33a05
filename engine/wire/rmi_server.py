"""The simulated controller's RMI server (option R912): the connect port and one session.

As RMI-MAN 2.2 describes it: ``FRC_Connect`` (or ``FRC_Connect_STMO``, which FANUC's own
driver sends) on the connect port is answered with the session port and the RMI version, and
the controller closes that connection; the PC then connects to the session port, where every
packet is one JSON line. The controller serves one remote device at a time: while a session
is live, another ``FRC_Connect`` gets RMIT-026 "Robot is Already Connected", and a
connection to the session port that no connect granted is closed at once.

A session that ends without ``FRC_Disconnect`` (the PC died, the cable was pulled) aborts
RMI_MOVE, which stops its motion, and leaves RMIT-025 "Remote Device Disconnected" in the
error history; a session silent for ``idle_timeout`` is sent ``FRC_Terminate`` and dropped
(``$RMI_CFG.$DISCNT_TIM``, 60 min by default). Whatever arrives that is not a packet is
answered as RMI-MAN 2.4.19 says (``{"Command":"Unknown","ErrorID":…}``) and the session goes
on; nothing a client sends stops the server or reaches the robot unparsed.
"""

from __future__ import annotations

import contextlib
import queue
import socket
import sys
import threading
import time
import traceback
from typing import Any

from engine.wire import rmi_protocol as p
from engine.wire.peer import CellPeer
from engine.wire.rmi_commands import answer
from engine.wire.rmi_program import RmiProgram
from engine.wire.rmi_protocol import LineSplitter, LineTooLong, PacketError
from engine.wire.sockets import ACCEPT_POLL, accept_loop, listen

GRANT_TIMEOUT = 5.0  # [s] a granted connect must reach the session port within this
CONNECT_READ_TIMEOUT = 2.0  # [s] for the FRC_Connect line on the connect port
SEND_TIMEOUT = 2.0  # [s] a PC that reads nothing for this long is gone
OUTBOX = 4096  # replies queued for a PC that is slow to read (it pipelines); beyond, it is dropped
MAX_CONNECTING = 16  # connect-port connections handled at once; more are closed at once
IDLE_TIMEOUT = 3600.0  # [s] $RMI_CFG.$DISCNT_TIM = 60 min


class RmiServer:
    """RMI for the controller of ``peer`` on ``host:port`` and ``host:session_port`` (0:
    one the OS chooses; `port` and `session_port` say which).

    Raises:
        OSError: A port cannot be bound.
    """

    def __init__(
        self,
        peer: CellPeer,
        host: str = "127.0.0.1",
        port: int = p.CONNECT_PORT,
        session_port: int = p.SESSION_PORT,
        *,
        idle_timeout: float = IDLE_TIMEOUT,
        advertise: int | None = None,
    ) -> None:
        self.peer = peer
        # The session port FRC_Connect names (default: the one bound; a proxy's in a test).
        self.advertise = advertise
        self.program = RmiProgram(peer.cell.controller)
        self.idle_timeout = idle_timeout
        self.internal_errors: list[str] = []  # defects met while answering (a test reads them)
        self._connect = listen(host, port)
        self._session = listen(host, session_port)
        self._lock = threading.Lock()
        self._granted_until = 0.0
        self._live: RmiSession | None = None
        self._connecting = threading.BoundedSemaphore(MAX_CONNECTING)
        self._stop = threading.Event()
        peer.on_tick(self.program.tick)
        self._threads = [
            threading.Thread(target=self._accept_connects, name="rmi-connect", daemon=True),
            threading.Thread(target=self._accept_sessions, name="rmi-session", daemon=True),
        ]
        for thread in self._threads:
            thread.start()

    @property
    def port(self) -> int:
        return int(self._connect.getsockname()[1])

    @property
    def session_port(self) -> int:
        return int(self._session.getsockname()[1])

    @property
    def session(self) -> RmiSession | None:
        with self._lock:
            return self._live

    def close(self) -> None:
        """Stop accepting and end the session (as a lost connection: RMI_MOVE aborted)."""
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=2.0)
        self._connect.close()
        self._session.close()
        live = self.session
        if live is not None:
            live.end()
        self.peer.remove_tick(self.program.tick)

    # -- the connect port ----------------------------------------------------------------

    def _accept_connects(self) -> None:
        accept_loop(self._connect, self._stop, self._take_connect)

    def _take_connect(self, conn: socket.socket) -> None:
        if not self._connecting.acquire(blocking=False):
            conn.close()
            return
        threading.Thread(target=self._connect_one, args=(conn,), daemon=True).start()

    def _connect_one(self, conn: socket.socket) -> None:
        try:
            conn.settimeout(CONNECT_READ_TIMEOUT)
            line = _first_line(conn)
            if line is not None:
                conn.sendall(p.encode(self._connect_reply(line)))
        except OSError:
            pass  # the PC went away: nothing granted that it could use
        finally:
            conn.close()
            self._connecting.release()

    def _connect_reply(self, line: bytes | LineTooLong) -> dict[str, Any]:
        try:
            if isinstance(line, LineTooLong):
                raise PacketError(p.INVALID_TEXT, str(line))
            packet = p.parse(line)
        except PacketError as bad:
            return {"Command": "Unknown", "ErrorID": bad.error_id}
        kind = next(iter(packet))
        name = packet[kind]
        if kind != "Communication" or name not in ("FRC_Connect", "FRC_Connect_STMO"):
            return {kind: name, "ErrorID": p.INVALID_COMMAND}
        reply: dict[str, Any] = {"Communication": name, "ErrorID": 0}
        with self._lock:
            if self._live is not None and self._live.alive:
                reply["ErrorID"], port = p.ALREADY_CONNECTED, 0
            else:
                self._granted_until = time.monotonic() + GRANT_TIMEOUT
                port = self.advertise or self.session_port
        return reply | {
            "PortNumber": port,
            "MajorVersion": p.MAJOR_VERSION,
            "MinorVersion": p.MINOR_VERSION,
        }

    # -- the session port ----------------------------------------------------------------

    def _accept_sessions(self) -> None:
        accept_loop(self._session, self._stop, self._take_session)

    def _take_session(self, conn: socket.socket) -> None:
        with self._lock:
            granted = time.monotonic() < self._granted_until
            if not granted or (self._live is not None and self._live.alive):
                conn.close()
                return
            self._granted_until = 0.0
            self._live = live = RmiSession(self, conn)
        live.start()

    def ended(self, session: RmiSession) -> None:
        """``session`` is over: RMI_MOVE aborted unless it was disconnected in order."""
        with self.peer.lock:
            program = self.program
            if program.reply == session.send:
                program.reply = lambda _: None
            if not session.disconnected and program.running:
                program.abort()
                program.errors.appendleft(p.error_text(p.DISCONNECTED))
        with self._lock:
            if self._live is session:
                self._live = None


def _first_line(conn: socket.socket) -> bytes | LineTooLong | None:
    """The first line a PC sends, or None if it closed first."""
    splitter = LineSplitter()
    while True:
        data = conn.recv(p.MAX_LINE)
        if not data:
            return None
        for line in splitter.feed(data):
            return line


class RmiSession:
    """One PC on the session port: a reading thread that answers, a writing thread that
    sends (the controller's per-period replies never wait for a slow PC)."""

    def __init__(self, server: RmiServer, conn: socket.socket) -> None:
        self.server = server
        self.conn = conn
        self.disconnected = False  # ended by FRC_Disconnect
        self._outbox: queue.Queue[bytes | None] = queue.Queue(OUTBOX)
        self._ended = threading.Event()
        self._reader = threading.Thread(target=self._read, name="rmi-read", daemon=True)
        self._writer = threading.Thread(target=self._write, name="rmi-write", daemon=True)

    @property
    def alive(self) -> bool:
        return not self._ended.is_set()

    def start(self) -> None:
        with self.server.peer.lock:
            self.server.program.reply = self.send
        self._reader.start()
        self._writer.start()

    def send(self, packet: dict[str, Any]) -> None:
        """Queue a packet for the PC (never waits); a PC that lets `OUTBOX` pile up is gone."""
        if self._ended.is_set():
            return
        try:
            self._outbox.put_nowait(p.encode(packet))
        except queue.Full:
            self.end()

    def end(self) -> None:
        if self._ended.is_set():
            return
        self._ended.set()
        with contextlib.suppress(queue.Full):
            self._outbox.put_nowait(None)
        with contextlib.suppress(OSError):
            self.conn.shutdown(socket.SHUT_RDWR)  # wakes the reader; the writer closes it
        self.server.ended(self)

    def _write(self) -> None:
        self.conn.settimeout(SEND_TIMEOUT)
        while True:
            try:
                data = self._outbox.get(timeout=ACCEPT_POLL)
            except queue.Empty:
                if self._ended.is_set():
                    break  # ended with the outbox full: no sentinel came
                continue
            if data is None:
                break
            try:
                self.conn.sendall(data)
            except OSError:
                self.end()
                break
        with contextlib.suppress(OSError):
            self.conn.close()

    def _read(self) -> None:
        splitter = LineSplitter()
        self.conn.settimeout(self.server.idle_timeout)
        try:
            while not self._ended.is_set():
                try:
                    data = self.conn.recv(65536)
                except TimeoutError:
                    self.send({"Communication": "FRC_Terminate"})
                    break
                if not data:
                    break
                for line in splitter.feed(data):
                    self._handle(line)
                    if self.disconnected:
                        return
        except OSError:
            pass
        finally:
            self._drain_then_end()

    def _drain_then_end(self) -> None:
        # Let the writer send what is queued (FRC_Terminate, a disconnect's reply) first.
        deadline = time.monotonic() + SEND_TIMEOUT
        while not self._outbox.empty() and time.monotonic() < deadline and self.alive:
            time.sleep(0.005)
        self.end()

    def _handle(self, line: bytes | LineTooLong) -> None:
        kind, name = "Command", "Unknown"
        try:
            if isinstance(line, LineTooLong):
                raise PacketError(p.INVALID_TEXT, str(line))
            packet = p.parse(line)
            kind = next(iter(packet))
            name = packet[kind]
            self._dispatch(kind, packet)
        except PacketError as bad:
            self.send({kind: name, "ErrorID": bad.error_id})
        except Exception:  # a defect: answered, recorded, and the session goes on
            self.server.internal_errors.append(traceback.format_exc())
            print(traceback.format_exc(), file=sys.stderr)
            self.send({kind: name, "ErrorID": p.INTERNAL})

    def _dispatch(self, kind: str, packet: dict[str, Any]) -> None:
        peer, program = self.server.peer, self.server.program
        if kind == "Command":
            with peer.lock:
                self.send(answer(program, packet, peer.cell.now))
        elif kind == "Instruction":
            with peer.lock:
                program.accept(packet)
        elif packet[kind] == "FRC_Disconnect":
            with peer.lock:
                if program.running:
                    program.abort()
            self.disconnected = True
            self.send({"Communication": "FRC_Disconnect", "ErrorID": 0})
        else:
            raise PacketError(p.INVALID_COMMAND, f"{packet[kind]!r} on the session port")
