"""SNPX (FANUC's HMI device, option R553) on the wire: GE SRTP messages, what the server and
the client share.

One TCP connection is one SRTP session. The PC opens it with 56 zero bytes, answered by the
56-byte image `INIT_REPLY`; then a session-control request (service 0x4F); then requests,
each a 56-byte header (little-endian) and, for an extended one, a payload after it. A short
request (0xC0) carries service, segment, index and count at bytes 42-47 and up to 6 bytes of
data at 48-53; an extended one (0x80) carries them at 50-55 and its data after the header. A
reply echoes the sequence at bytes 2 and 30: 0xD4 (an ack, with up to 6 bytes of read data at
44-49), 0x94 (an ack with the data after the header), or 0xD1 (an error, which ends a
fanuc_ucl session). The layout is the project's controller-protocol reference §2.3, from the
fanuc-snpx and fanuc_ucl sources and loopback captures.

Robot data reaches %R through ``$SNPX_ASG`` (`engine.wire.snpx_server`): a float is 2 words,
low word first (plain little-endian bytes). Robot outputs are PLC inputs (%I, segment 0x46)
and robot inputs PLC outputs (%Q, segment 0x48); a signal n is at index n - 1.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

PORT = 60008  # fanuc_ucl's (hard-coded); GE SRTP's own is 18245
HEADER = 56
INIT_REQUEST = bytes(HEADER)
INIT_REPLY = bytes([1, 0, 0, 0, 0, 0, 0, 0, 1]) + bytes(HEADER - 9)
MAX_PAYLOAD = 2048  # [bytes] of one request's data (Kepware allows 32-2048)

# Message types (byte 31) and services (RMI-like names from the reference's table).
SHORT, EXTENDED = 0xC0, 0x80
ACK, ACK_DATA, ERROR = 0xD4, 0x94, 0xD1
READ, WRITE, SESSION = 0x04, 0x07, 0x4F
# Segments.
R_WORDS = 0x08  # %R: the $SNPX_ASG window
I_BITS = 0x46  # %I: robot outputs (DO; RO +5000, UO +6000, SO +7000)
Q_BITS = 0x48  # %Q: robot inputs (DI; RI +5000, UI +6000, SI +7000)
G_BYTES = 0x38  # %G: command strings (CLRASG, SETASG, SETVAR, CLRALM)
UO_OFFSET = UI_OFFSET = 6000


class SrtpError(ValueError):
    """A message that is not a valid SRTP request (``status``: GE major/minor code)."""

    def __init__(self, message: str, status: tuple[int, int] = (0x05, 0xF4)) -> None:
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class Request:
    """One SRTP request: where it goes and what it carries."""

    packet_type: int
    sequence: int
    tag: int  # byte 30, echoed
    kind: int  # SHORT or EXTENDED
    service: int
    segment: int
    index: int
    count: int
    data: bytes  # inline (short) or after the header (extended)


def text_length(header: bytes) -> int:
    """The bytes that follow a 56-byte header (bytes 4-5)."""
    return int(struct.unpack_from("<H", header, 4)[0])


def parse_request(header: bytes, payload: bytes) -> Request:
    """A request from its header and payload.

    Raises:
        SrtpError: Not a request the server can take (named).
    """
    if len(header) != HEADER:
        raise SrtpError(f"header of {len(header)} bytes; allowed {HEADER}")
    packet_type, sequence, length = struct.unpack_from("<HHH", header, 0)
    if packet_type not in (0x02, 0x08):
        raise SrtpError(f"packet type {packet_type:#x}; allowed 0x02 (request), 0x08")
    if length != len(payload):
        raise SrtpError(f"text length {length} but {len(payload)} bytes follow")
    tag, kind = header[30], header[31]
    if kind == SHORT:
        service, segment = header[42], header[43]
        index, count = struct.unpack_from("<HH", header, 44)
        data = bytes(header[48:54])
    elif kind == EXTENDED:
        service, segment = header[50], header[51]
        index, count = struct.unpack_from("<HH", header, 52)
        data = bytes(payload)
    else:
        raise SrtpError(f"message type {kind:#x}; allowed 0xC0 (short), 0x80 (extended)")
    return Request(packet_type, sequence, tag, kind, service, segment, index, count, data)


def request(
    sequence: int, service: int, segment: int, index: int, count: int, data: bytes = b""
) -> bytes:
    """A request as fanuc_ucl writes it: short with ``data`` inline when it fits 6 bytes,
    extended with the data after the header otherwise."""
    header = bytearray(HEADER)
    write = service == WRITE
    short = len(data) <= 6
    struct.pack_into("<HHH", header, 0, 0x02, sequence & 0xFFFF, 0 if short else len(data))
    op = 0x00000100 if write else 0x00000200
    struct.pack_into("<I", header, 8, op)
    struct.pack_into("<I", header, 16, op)
    header[30], header[31] = sequence & 0xFF, SHORT if short else EXTENDED
    header[36:40] = b"\x10\x0e\x00\x00"
    header[40], header[41] = 1, 1
    if short:
        header[42], header[43] = service, segment
        struct.pack_into("<HH", header, 44, index, count)
        header[48 : 48 + len(data)] = data
        return bytes(header)
    header[48], header[49], header[50], header[51] = 1, 1, service, segment
    struct.pack_into("<HH", header, 52, index, count)
    return bytes(header) + data


def session_request(sequence: int = 1) -> bytes:
    """The session-control ("magic") request fanuc_ucl sends after the init."""
    header = bytearray(request(sequence, SESSION, 0x01, 0, 0))
    header[0] = 0x08
    return bytes(header)


def reply(
    req: Request,
    kind: int,
    data: bytes = b"",
    *,
    privilege: int = 0x02,
    status: tuple[int, int] = (0, 0),
) -> bytes:
    """The reply to ``req``: ACK (``data`` of at most 6 bytes inline), ACK_DATA (``data``
    after the header) or ERROR."""
    header = bytearray(HEADER)
    length = len(data) if kind == ACK_DATA else 0
    struct.pack_into("<HHH", header, 0, 0x03, req.sequence, length)
    header[9] = header[17] = 1
    header[30], header[31] = req.tag, kind
    header[32:36] = b"\x10\x0e\x00\x00"
    header[36:40] = b"\x30\x3a\x00\x00"
    header[40], header[41] = 1, 1
    header[42], header[43] = status
    if kind == ACK and data:
        if len(data) > 6:
            raise ValueError("an inline reply holds 6 bytes at most")
        header[44 : 44 + len(data)] = data
    elif kind in (ACK, ACK_DATA):
        header[48], header[49], header[50], header[51] = 1, 1, 0xFF, privilege
    header[54], header[55] = 0x7C, 0x21
    return bytes(header) + (data if kind == ACK_DATA else b"")


@dataclass(frozen=True)
class Reply:
    sequence: int
    kind: int
    status: tuple[int, int]
    data: bytes  # inline bytes 44-49 (ACK) or the payload (ACK_DATA)


def parse_reply(header: bytes, payload: bytes) -> Reply:
    """A reply from its header and payload.

    Raises:
        SrtpError: Not one.
    """
    if len(header) != HEADER or header[0] != 0x03:
        raise SrtpError("not an SRTP reply")
    sequence = struct.unpack_from("<H", header, 2)[0]
    kind = header[31]
    if kind not in (ACK, ACK_DATA, ERROR):
        raise SrtpError(f"reply type {kind:#x}")
    data = bytes(header[44:50]) if kind == ACK else bytes(payload)
    return Reply(sequence, kind, (header[42], header[43]), data)


def bit_span(index: int, count: int) -> tuple[int, int]:
    """The first bit address and the number of bytes a bit read of ``count`` bits from
    ``index`` returns: whole bytes from ``index`` rounded down to a multiple of 8."""
    start = index - index % 8
    return start, (index % 8 + count + 7) // 8
