"""The PC's side of SNPX: one SRTP session, its assignment table, reads and writes with
deadlines.

`SnpxClient` opens the session as the reference's §2.2 says (the 56-byte init, session
control, ``CLRASG``), then maps what the DPM mode needs onto %R with ``SETASG``: DPM's six
offset channels (``$DPM_SCH[1].$GRP[1].$OFS[c].$INI_OFS``, c = 1..6) as floats at %R1..%R12,
one request writing or reading all six. Each request waits for its reply within ``timeout``
seconds (else `TimeoutError`); a 0xD1 reply raises `SnpxRefused`; a lost connection raises
`ConnectionError` and is made again (with its table) at the next request.

Why our own client: fanuc_ucl's HMI driver dials port 60008 only, so tests and a second cell
on one host cannot use another; and in 2.0.2 a single-signal read returns the first bit of
its byte, not the signal's (DO[10] reads DO[9]; seen against this project's server, whose bit
reads follow the GE convention the reference gives). fanuc_ucl is used to test the server.
"""

from __future__ import annotations

import socket
import struct
import threading
import time
from collections import deque

from engine.errors import RobotError
from engine.wire import snpx_protocol as s
from engine.wire import sockets
from engine.wire.rmi_client import ROUND_TRIPS

DEFAULT_TIMEOUT = 2.0  # [s] per request; SNPX answers in about 2 ms (UA)
DPM_ADDRESS = 1  # %R of DPM's first offset channel
DPM_CHANNELS = 6


class SnpxRefused(RobotError):
    """The controller answered 0xD1 (its status named)."""


class SnpxClient:
    """One SNPX session with the controller at ``host:port``."""

    def __init__(self, host: str, port: int = s.PORT, *, timeout: float = DEFAULT_TIMEOUT) -> None:
        self.host, self.port, self.timeout = host, port, timeout
        self._sock: socket.socket | None = None
        self._lock = threading.Lock()
        self._sequence = 0
        self.connections = 0
        self.round_trips: deque[float] = deque(maxlen=ROUND_TRIPS)  # [s] of each request

    def connect(self) -> None:
        """The session and its assignment table.

        Raises:
            ConnectionError: Not an SNPX peer, or it refused the table.
            TimeoutError / OSError: It could not be reached in time.
        """
        self.close()
        sock = socket.create_connection((self.host, self.port), timeout=self.timeout)
        try:
            sock.sendall(s.INIT_REQUEST)
            init = _exactly(sock, s.HEADER)
            if init[0] != 0x01:
                raise ConnectionError(f"SNPX init answered {init[:9].hex()}: not an SNPX peer")
            self._sock, self._sequence = sock, 0
            self._transact(s.session_request(self._next()))
            self._command("CLRASG")
            for c in range(1, DPM_CHANNELS + 1):
                address = DPM_ADDRESS + 2 * (c - 1)
                self._command(f"SETASG {address} 2 $DPM_SCH[1].$GRP[1].$OFS[{c}].$INI_OFS 0")
        except BaseException:
            self.close()
            raise
        self.connections += 1

    def close(self) -> None:
        sock, self._sock = self._sock, None
        if sock is not None:
            sockets.close(sock)

    def _next(self) -> int:
        self._sequence = self._sequence % 255 + 1  # a u8, 0 being the init's
        return self._sequence

    def _transact(self, message: bytes) -> s.Reply:
        sock = self._sock
        if sock is None:
            raise ConnectionError("SNPX session lost")
        sequence = int.from_bytes(message[2:4], "little")
        try:
            sock.settimeout(self.timeout)
            sock.sendall(message)
            header = _exactly(sock, s.HEADER)
            length = s.text_length(header)
            if length > s.MAX_PAYLOAD:
                raise ConnectionError(f"SNPX reply of {length} bytes")
            reply = s.parse_reply(header, _exactly(sock, length) if length else b"")
        except TimeoutError:
            self.close()  # a reply may still come: the session cannot be trusted
            raise TimeoutError(f"SNPX: no reply within {self.timeout:g} s") from None
        except (OSError, s.SrtpError) as exc:
            self.close()
            raise ConnectionError(f"SNPX session lost: {type(exc).__name__}: {exc}") from exc
        if reply.sequence != sequence:
            self.close()
            raise ConnectionError(f"SNPX reply {reply.sequence} to request {sequence}")
        if reply.kind == s.ERROR:
            self.close()  # a D1 ends the session, as a controller's does for fanuc_ucl
            raise SnpxRefused(
                f"SNPX refused (status {reply.status[0]:#04x}/{reply.status[1]:#04x})"
            )
        return reply

    def request(
        self, service: int, segment: int, index: int, count: int, data: bytes = b""
    ) -> bytes:
        """One request (reconnecting first if the session was lost); the data it read."""
        with self._lock:
            if self._sock is None:
                self.connect()
            t0 = time.monotonic()
            reply = self._transact(s.request(self._next(), service, segment, index, count, data))
            self.round_trips.append(time.monotonic() - t0)
        return reply.data

    def _command(self, text: str) -> None:
        data = text.encode("ascii")
        self._transact(s.request(self._next(), s.WRITE, s.G_BYTES, 0, len(data), data))

    # -- what the links use ------------------------------------------------------------------

    def read_floats(self, address: int, n: int) -> list[float]:
        """``n`` floats from %R ``address`` (1-based), 2 words each."""
        data = self.request(s.READ, s.R_WORDS, address - 1, 2 * n)
        return list(struct.unpack(f"<{n}f", data[: 4 * n]))

    def write_floats(self, address: int, values: list[float]) -> None:
        data = struct.pack(f"<{len(values)}f", *values)
        self.request(s.WRITE, s.R_WORDS, address - 1, 2 * len(values), data)

    def read_bit(self, segment: int, n: int) -> bool:
        """Signal ``n`` (1-based) of a bit segment."""
        start, nbytes = s.bit_span(n - 1, 1)
        data = self.request(s.READ, segment, start, 8 * nbytes)
        b = n - 1 - start
        return bool(data[b // 8] >> (b % 8) & 1)

    def write_bit(self, segment: int, n: int, value: bool) -> None:
        index = n - 1
        self.request(s.WRITE, segment, index, 1, bytes([int(value) << (index % 8)]))


def _exactly(sock: socket.socket, n: int) -> bytes:
    data = bytearray()
    while len(data) < n:
        chunk = sock.recv(n - len(data))
        if not chunk:
            raise ConnectionError("the controller closed the SNPX session")
        data += chunk
    return bytes(data)
