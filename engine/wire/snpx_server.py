"""The simulated controller's SNPX server (the HMI device, option R553): SRTP sessions on one
port, each with its own ``$SNPX_ASG`` table.

Per connection: the 56-byte init, the session-control request, then requests answered in
order. Services: read (0x04) and write (0x07) of %R (the assignment table,
`engine.wire.snpx_asg`), of the signal bits %I (robot outputs: DO[n] at index n - 1, UO at
6000) and %Q (robot inputs: DI, UI at 6000), and command strings written to %G (``CLRASG``,
``SETASG``, ``SETVAR``, ``CLRALM``); session control (0x4F). Each connection's table starts
as the factory's and ``CLRASG`` clears its own (``$SNPX_PARAM.$VERSION`` 2 with
multi-connection on, the reference's §2.2).

The UOP inputs act on their edges: UI[2] *HOLD going off holds the robot (its motion stops,
DPM tracking ends, RMI_MOVE pauses), UI[5] RESET going on clears the alarm. The UOP outputs
read: UO[1] CMDENBL and UO[2] SYSRDY (no alarm), UO[3] PROGRUN, UO[4] PAUSED, UO[6] FAULT.

A request that cannot be taken is answered 0xD1 (an error; fanuc_ucl ends its session on
one); a message that cannot be framed (a header that is not one, a payload beyond
`MAX_PAYLOAD`) ends the connection. Nothing is written to the robot from a request that did
not parse, and one connection's fault never touches another's.
"""

from __future__ import annotations

import socket
import sys
import threading
import traceback
from collections.abc import Callable

from engine.robot.controller import SimController
from engine.wire import snpx_protocol as s
from engine.wire import sockets
from engine.wire.peer import CellPeer
from engine.wire.snpx_asg import AsgError, AsgTable, variable
from engine.wire.snpx_protocol import Request, SrtpError

READ_TIMEOUT = 3600.0  # [s] a silent PC is dropped after an hour
MAX_CLIENTS = 8
UI_HOLD, UI_RESET = 2, 5  # UOP inputs: *HOLD (active low), RESET
_SIGNALS = 5000  # DI/DO occupy indices 0..4999 of their segment


class SnpxServer:
    """SNPX for the controller of ``peer`` on ``host:port`` (0: one the OS chooses).

    Args:
        on_hold: Called under the peer's lock when UI[2] *HOLD goes off (the cell pauses
            RMI_MOVE there as well).
    """

    def __init__(
        self,
        peer: CellPeer,
        host: str = "127.0.0.1",
        port: int = s.PORT,
        *,
        on_hold: Callable[[], None] | None = None,
        running: Callable[[], tuple[bool, bool]] = lambda: (False, False),
    ) -> None:
        self.peer = peer
        self.on_hold = on_hold
        self.running = running  # (a program running, paused): for UO[3], UO[4]
        self.ui: dict[int, bool] = {1: True, 2: True, 3: True}  # *IMSTP, *HOLD, *SFSPD on
        self.internal_errors: list[str] = []
        self._sock = sockets.listen(host, port)
        self._stop = threading.Event()
        self._clients: list[socket.socket] = []
        self._lock = threading.Lock()
        self._thread = threading.Thread(
            target=sockets.accept_loop,
            args=(self._sock, self._stop, self._take),
            name="snpx-accept",
            daemon=True,
        )
        self._thread.start()

    @property
    def port(self) -> int:
        return int(self._sock.getsockname()[1])

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._sock.close()
        with self._lock:
            for conn in self._clients:
                sockets.close(conn)

    def _take(self, conn: socket.socket) -> None:
        with self._lock:
            self._clients = [c for c in self._clients if c.fileno() >= 0]
            if len(self._clients) >= MAX_CLIENTS:
                conn.close()
                return
            self._clients.append(conn)
        threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn: socket.socket) -> None:
        session = _Session(self)
        try:
            conn.settimeout(READ_TIMEOUT)
            if _exactly(conn, s.HEADER) is None:
                return
            conn.sendall(s.INIT_REPLY)  # to any 56 bytes: the init carries nothing
            while not self._stop.is_set():
                header = _exactly(conn, s.HEADER)
                if header is None:
                    return
                length = s.text_length(header)
                if length > s.MAX_PAYLOAD:
                    return  # cannot be framed safely: the connection ends
                payload = _exactly(conn, length) if length else b""
                if payload is None:
                    return
                conn.sendall(session.answer(header, payload))
        except OSError:
            pass
        finally:
            conn.close()


def _exactly(conn: socket.socket, n: int) -> bytes | None:
    data = bytearray()
    while len(data) < n:
        chunk = conn.recv(n - len(data))
        if not chunk:
            return None
        data += chunk
    return bytes(data)


class _Session:
    """One connection's state: its assignment table and its privilege byte."""

    def __init__(self, server: SnpxServer) -> None:
        self.server = server
        self.table = AsgTable()
        self.privilege = 0x02

    def answer(self, header: bytes, payload: bytes) -> bytes:
        try:
            req = s.parse_request(header, payload)
        except SrtpError as bad:
            req = Request(2, int.from_bytes(header[2:4], "little"), header[30], 0, 0, 0, 0, 0, b"")
            return s.reply(req, s.ERROR, status=bad.status)
        try:
            with self.server.peer.lock:
                return self._serve(req)
        except (SrtpError, AsgError) as bad:
            status = bad.status if isinstance(bad, SrtpError) else (0x05, 0xF4)
            return s.reply(req, s.ERROR, status=status)
        except Exception:  # a defect: answered as an error, recorded, the session goes on
            self.server.internal_errors.append(traceback.format_exc())
            print(traceback.format_exc(), file=sys.stderr)
            return s.reply(req, s.ERROR, status=(0x05, 0x00))

    def _serve(self, req: Request) -> bytes:
        if req.service == s.SESSION:
            self.privilege = 0x04
            return s.reply(req, s.ACK, privilege=self.privilege)
        if req.service == s.READ:
            data = self._read(req)
            if len(data) <= 6:
                return s.reply(req, s.ACK, data, privilege=self.privilege)
            return s.reply(req, s.ACK_DATA, data, privilege=self.privilege)
        if req.service == s.WRITE:
            self._write(req)
            return s.reply(req, s.ACK, privilege=self.privilege)
        raise SrtpError(f"service {req.service:#x} not served", (0x05, 0xF4))

    # -- reading and writing -------------------------------------------------------------

    def _read(self, req: Request) -> bytes:
        ctl = self.server.peer.cell.controller
        if req.segment == s.R_WORDS:
            _limit(req.count * 2)
            return self.table.read(ctl, req.index, req.count)
        if req.segment in (s.I_BITS, s.Q_BITS):
            start, nbytes = s.bit_span(req.index, req.count)
            _limit(nbytes)
            bit = self._output if req.segment == s.I_BITS else self._input
            out = bytearray(nbytes)
            for b in range(8 * nbytes):
                if bit(ctl, start + b):
                    out[b // 8] |= 1 << (b % 8)
            return bytes(out)
        raise SrtpError(f"segment {req.segment:#x} not readable here", (0x05, 0xE4))

    def _write(self, req: Request) -> None:
        ctl = self.server.peer.cell.controller
        if req.segment == s.R_WORDS:
            data = _sized(req, 2 * req.count)
            self.table.write(ctl, req.index, data)
        elif req.segment == s.Q_BITS:
            data = _sized(req, (req.index % 8 + req.count + 7) // 8)
            first = req.index % 8
            for k in range(req.count):
                value = bool(data[(first + k) // 8] >> ((first + k) % 8) & 1)
                self._set_input(ctl, req.index + k, value)
        elif req.segment == s.G_BYTES:
            self._command(ctl, _sized(req, req.count).rstrip(b"\x00"))
        else:
            raise SrtpError(f"segment {req.segment:#x} not writable here", (0x05, 0xE4))

    def _output(self, ctl: SimController, index: int) -> bool:
        if index < _SIGNALS:
            return ctl.do.get(index + 1, False)
        n = index - s.UO_OFFSET + 1
        running, paused = self.server.running()
        ready = ctl.alarm is None
        return {1: ready, 2: ready, 3: running and not paused, 4: paused, 6: not ready}.get(
            n, False
        )

    def _input(self, ctl: SimController, index: int) -> bool:
        if index < _SIGNALS:
            return ctl.di.get(index + 1, False)
        return self.server.ui.get(index - s.UI_OFFSET + 1, False)

    def _set_input(self, ctl: SimController, index: int, value: bool) -> None:
        if index < _SIGNALS:
            ctl.di[index + 1] = value
            return
        if not s.UI_OFFSET <= index < s.UI_OFFSET + 1000:
            raise SrtpError(f"%Q {index}: not a DI or UI of this controller", (0x05, 0xF4))
        n, ui = index - s.UI_OFFSET + 1, self.server.ui
        before, ui[n] = ui.get(n, False), value
        if n == UI_HOLD and before and not value:
            ctl.hold()
            if self.server.on_hold is not None:
                self.server.on_hold()
        elif n == UI_RESET and value and not before:
            ctl.reset()

    def _command(self, ctl: SimController, text: bytes) -> None:
        try:
            words = text.decode("ascii").split()
        except UnicodeDecodeError:
            raise SrtpError("a command is ASCII text") from None
        if words == ["CLRASG"]:
            self.table.clear()
        elif words == ["CLRALM"]:
            ctl.reset()
        elif words and words[0] == "SETASG" and len(words) in (4, 5):
            try:
                address, size = int(words[1]), int(words[2])
                multiply = int(words[4]) if len(words) == 5 else 1
            except ValueError:
                raise AsgError(f"SETASG {' '.join(words[1:])}: numbers expected") from None
            self.table.assign(address, size, words[3], multiply)
        elif words and words[0] == "SETVAR" and len(words) == 3:
            var, _ = variable(words[1])
            try:
                value = float(words[2])
            except ValueError:
                raise AsgError(f"SETVAR {words[1]} {words[2]!r}: a number expected") from None
            var.set(ctl, value)
        else:
            raise SrtpError(f"command {text!r} unknown; allowed CLRASG, SETASG, SETVAR, CLRALM")


def _limit(nbytes: int) -> None:
    if nbytes > s.MAX_PAYLOAD:
        raise SrtpError(f"{nbytes} bytes asked; at most {s.MAX_PAYLOAD} in one request")


def _sized(req: Request, nbytes: int) -> bytes:
    """The request's data, which must hold ``nbytes`` (inline: at most 6)."""
    if nbytes > s.MAX_PAYLOAD or len(req.data) < nbytes:
        raise SrtpError(f"{len(req.data)} bytes of data for a write of {nbytes}")
    if req.kind == s.EXTENDED and len(req.data) != nbytes:
        raise SrtpError(f"{len(req.data)} bytes of data for a write of {nbytes}")
    return req.data[:nbytes]
