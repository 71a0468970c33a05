"""FANUC's Remote Motion Interface (option R912) on the wire: what the server and the client
share.

RMI is JSON text over TCP, one packet per line ended by CR LF (RMI-MAN 2.1). The PC sends
``{"Communication":"FRC_Connect"}`` to the connect port (16001); the controller answers with
the session port and closes the connection; every other packet goes to the session port. A
packet's first key is ``Communication``, ``Command`` or ``Instruction``; every reply carries
``ErrorID`` (0 = success, else 2556928 + the RMIT alarm number, `ERRORS`). The facts here are
restated, with their sources, in the project's controller-protocol reference (§1).

Positions on the wire are FANUC's: X, Y, Z [mm], W, P, R [deg] with ``R = Rz(R)·Ry(P)·Rx(W)``,
joint angles [deg] in the RMI convention (J3 from the horizontal). A controller holds them as
32-bit REALs, so a value written and read back is the nearest float32 (`as_real`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from engine.geometry import pose_from_xyzwpr_mmdeg, xyzwpr_mmdeg_from_pose

CONNECT_PORT = 16001  # FRC_Connect only (RMI-MAN 2.2.1)
SESSION_PORT = 16002  # measured on real controllers; fanuc_rmi 0.3.1 always dials it
MAJOR_VERSION, MINOR_VERSION = 9, 0  # as measured on R-30iB Plus controllers (S636)
MAX_LINE = 4096  # [bytes] no packet of RMI-MAN comes near; a longer line is refused
IN_FLIGHT = 8  # TP instructions outstanding at most (RMI-MAN 1.4.4)
RING = 200  # lines of RMI_MOVE; the first two are comments (RMI-MAN 2.4)
EOL = b"\r\n"

# ErrorID = 2556928 + RMIT alarm number (RMI-MAN; the texts are FANUC's client's table).
_RMIT = 2556928
ERRORS: dict[int, str] = {
    _RMIT + 1: "Internal System Error.",
    _RMIT + 2: "Invalid UTool Number.",
    _RMIT + 3: "Invalid UFrame Number.",
    _RMIT + 4: "Invalid Position Register.",
    _RMIT + 5: "Invalid Speed Override.",
    _RMIT + 6: "Cannot Execute TP program.",
    _RMIT + 7: "Controller Servo is Off.",
    _RMIT + 9: "RMI is Not Running.",
    _RMIT + 10: "TP Program is Not Paused.",
    _RMIT + 11: "Cannot Resume TP Program.",
    _RMIT + 13: "Invalid RMI Command.",
    _RMIT + 14: "RMI Command Fail.",
    _RMIT + 15: "Invalid Controller State.",
    _RMIT + 18: "Invalid Motion Option.",
    _RMIT + 20: "Invalid RMI Instruction.",
    _RMIT + 21: "Invalid Value.",
    _RMIT + 22: "Invalid Text String",
    _RMIT + 23: "Invalid Position Data",
    _RMIT + 24: "RMI is In HOLD State",
    _RMIT + 25: "Remote Device Disconnected.",
    _RMIT + 26: "Robot is Already Connected.",
    _RMIT + 27: "Wait for Command Done.",
    _RMIT + 28: "Wait for Instruction Done.",
    _RMIT + 29: "Invalid sequence ID number.",
    _RMIT + 30: "Invalid Speed Type.",
    _RMIT + 31: "Invalid Speed Value.",
    _RMIT + 32: "Invalid Term Type.",
    _RMIT + 33: "Invalid Term Value.",
    _RMIT + 35: "Invalid ACC Value.",
    _RMIT + 36: "Invalid Destination Position",
    _RMIT + 38: "Invalid Port Number.",
    _RMIT + 39: "Invalid Group Number",
    _RMIT + 40: "Invalid Group Mask",
    _RMIT + 44: "Invalid Position Data Type",
    _RMIT + 49: "Invalid Instruction packet",
    _RMIT + 53: "Invalid Call Program Name",
    7015: "RMI_MOVE is the selected TP program / program already exists",
}
INTERNAL = _RMIT + 1
INVALID_UTOOL, INVALID_UFRAME, INVALID_PR = _RMIT + 2, _RMIT + 3, _RMIT + 4
INVALID_OVERRIDE, SERVO_OFF, NOT_RUNNING = _RMIT + 5, _RMIT + 7, _RMIT + 9
NOT_PAUSED, CANNOT_RESUME = _RMIT + 10, _RMIT + 11
INVALID_COMMAND, COMMAND_FAIL = _RMIT + 13, _RMIT + 14
INVALID_STATE, INVALID_MOTION_OPTION = _RMIT + 15, _RMIT + 18
INVALID_INSTRUCTION, INVALID_VALUE = _RMIT + 20, _RMIT + 21
INVALID_TEXT, INVALID_POSITION, IN_HOLD = _RMIT + 22, _RMIT + 23, _RMIT + 24
DISCONNECTED, ALREADY_CONNECTED, WAIT_COMMAND = _RMIT + 25, _RMIT + 26, _RMIT + 27
BUFFER_FULL, BAD_SEQUENCE = _RMIT + 28, _RMIT + 29
INVALID_SPEED_TYPE, INVALID_SPEED, INVALID_TERM_TYPE = _RMIT + 30, _RMIT + 31, _RMIT + 32
INVALID_TERM_VALUE, INVALID_ACC, INVALID_DESTINATION = _RMIT + 33, _RMIT + 35, _RMIT + 36
INVALID_PORT, INVALID_GROUP, INVALID_GROUP_MASK = _RMIT + 38, _RMIT + 39, _RMIT + 40
INVALID_DATA_TYPE, INVALID_PACKET, INVALID_PROGRAM = _RMIT + 44, _RMIT + 49, _RMIT + 53
PROGRAM_EXISTS = 7015

# Abbreviations the controller accepts for keys (RMI-MAN 2.4.7).
ABBREVIATIONS = {
    "SID": "SequenceID",
    "T4": "Turn4",
    "T5": "Turn5",
    "T6": "Turn6",
    "UTNum": "UToolNumber",
    "UFNum": "UFrameNumber",
}
KINDS = ("Communication", "Command", "Instruction")
XYZWPR = ("X", "Y", "Z", "W", "P", "R")
EXT = ("Ext1", "Ext2", "Ext3")
JOINTS = tuple(f"J{k}" for k in range(1, 10))
CONFIG_FLAGS = ("Front", "Up", "Left", "Flip", "Turn4", "Turn5", "Turn6")


def error_text(error_id: int) -> str:
    """``RMIT-nnn text`` of an ErrorID, as FANUC's clients print it."""
    text = ERRORS.get(error_id, "unknown error")
    if _RMIT < error_id < _RMIT + 1000:
        return f"RMIT-{error_id - _RMIT:03d} {text} (ErrorID {error_id})"
    return f"{text} (ErrorID {error_id})"


def encode(packet: Mapping[str, Any]) -> bytes:
    """One packet: compact JSON (key order kept: the identifier first), CR LF. Floats are
    written in full (JSON numbers); a non-finite one is a defect of the caller."""
    return json.dumps(packet, separators=(",", ":"), allow_nan=False).encode("ascii") + EOL


class LineTooLong(ValueError):
    """A line longer than `MAX_LINE` arrived (its bytes up to the next newline are dropped)."""


class LineSplitter:
    """Bytes from a socket into lines: split on LF, a CR before it dropped (RMI-MAN says
    CR LF; a bare LF is taken too, as a tolerant controller would). A line beyond `MAX_LINE`
    bytes is reported once by `LineTooLong` and skipped up to its end."""

    def __init__(self, max_line: int = MAX_LINE) -> None:
        self.max_line = max_line
        self._buffer = bytearray()
        self._skipping = False

    def feed(self, data: bytes) -> Iterator[bytes | LineTooLong]:
        """The complete lines in ``data`` and what came before it; an over-long line is
        yielded as a `LineTooLong` in its place."""
        self._buffer += data
        while True:
            end = self._buffer.find(b"\n")
            if end < 0:
                if len(self._buffer) > self.max_line:
                    if not self._skipping:
                        yield LineTooLong(f"line longer than {self.max_line} bytes")
                    self._skipping = True
                    self._buffer.clear()
                return
            line = bytes(self._buffer[:end]).rstrip(b"\r")
            del self._buffer[: end + 1]
            if self._skipping:
                self._skipping = False
                continue
            if len(line) > self.max_line:
                yield LineTooLong(f"line longer than {self.max_line} bytes")
                continue
            yield line


class PacketError(ValueError):
    """A field of a packet is missing or invalid; ``error_id`` is what a controller answers."""

    def __init__(self, error_id: int, message: str) -> None:
        super().__init__(message)
        self.error_id = error_id


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not JSON")


def parse(line: bytes) -> dict[str, Any]:
    """A packet from one line: a JSON object whose first key names its class, with the
    abbreviations expanded (also inside ``Configuration``).

    Raises:
        PacketError: Not one (INVALID_TEXT, as RMI-MAN 2.1 says).
    """
    try:
        packet = json.loads(line.decode("ascii"), parse_constant=_no_constant)
    except (UnicodeDecodeError, ValueError, RecursionError):
        raise PacketError(INVALID_TEXT, "not a JSON object in ASCII") from None
    if not isinstance(packet, dict) or not packet:
        raise PacketError(INVALID_TEXT, "not a JSON object")
    first = next(iter(packet))
    if first not in KINDS or not isinstance(packet[first], str):
        raise PacketError(INVALID_TEXT, f"first key {first!r}; allowed {', '.join(KINDS)}")
    return _expanded(packet)


def _expanded(packet: dict[str, Any]) -> dict[str, Any]:
    out = {ABBREVIATIONS.get(k, k): v for k, v in packet.items()}
    for key in ("Configuration", "ViaConfiguration"):
        if isinstance(out.get(key), dict):
            out[key] = {ABBREVIATIONS.get(k, k): v for k, v in out[key].items()}
    return out


def number(packet: Mapping[str, Any], key: str, error_id: int) -> float:
    """A finite JSON number (not a bool) at ``key``, or PacketError(error_id)."""
    value = packet.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise PacketError(error_id, f"{key} must be a number, got {value!r}")
    return float(value)


def integer(packet: Mapping[str, Any], key: str, lo: int, hi: int, error_id: int) -> int:
    """A JSON integer in ``lo..hi`` at ``key`` (a float with an integral value is not one:
    RMI's integer fields are integers), or PacketError(error_id)."""
    value = packet.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise PacketError(error_id, f"{key} must be an integer {lo}..{hi}, got {value!r}")
    return value


def as_real(x: float) -> float:
    """The nearest 32-bit REAL: what a controller stores of a number written to it."""
    return float(np.float32(x))


def position_fields(T: NDArray[np.float64]) -> dict[str, float]:
    """``Position`` of a pose [m]: X..R in mm and degrees as REALs, the extended axes 0."""
    v = xyzwpr_mmdeg_from_pose(T)
    return {k: as_real(x) for k, x in zip(XYZWPR, v.tolist(), strict=True)} | dict.fromkeys(
        EXT, 0.0
    )


def position_pose(position: object) -> NDArray[np.float64]:
    """The pose [m] of a ``Position`` object (X..R required, upper or lower case; the
    extended axes may be left out and must be 0 on this 6-axis arm), or
    PacketError(INVALID_POSITION) naming the field."""
    if not isinstance(position, dict):
        raise PacketError(INVALID_POSITION, f"Position must be an object, got {position!r}")
    values = []
    for key in XYZWPR:
        if key not in position and key.lower() in position:
            key = key.lower()
        values.append(as_real(number(position, key, INVALID_POSITION)))
    for key in EXT:
        if key in position and number(position, key, INVALID_POSITION) != 0.0:
            raise PacketError(INVALID_POSITION, f"{key} must be 0 (no extended axes)")
    return pose_from_xyzwpr_mmdeg(values)


def joint_fields(joints_rad: NDArray[np.float64]) -> dict[str, float]:
    """``JointAngle`` of FANUC joint angles [rad]: J1..J6 in degrees as REALs, J7..J9 0."""
    deg = np.degrees(joints_rad).tolist()
    return {k: as_real(deg[i]) if i < len(deg) else 0.0 for i, k in enumerate(JOINTS)}


def joint_values(angles: object, n: int) -> NDArray[np.float64]:
    """FANUC joint angles [rad] of a ``JointAngle`` object (J1..Jn required; J(n+1)..J9 may
    be left out and must be 0), or PacketError(INVALID_POSITION)."""
    if not isinstance(angles, dict):
        raise PacketError(INVALID_POSITION, f"JointAngle must be an object, got {angles!r}")
    deg = [as_real(number(angles, k, INVALID_POSITION)) for k in JOINTS[:n]]
    for key in JOINTS[n:]:
        if key in angles and number(angles, key, INVALID_POSITION) != 0.0:
            raise PacketError(INVALID_POSITION, f"{key} must be 0 (a {n}-axis arm)")
    return np.radians(deg)


def frame_fields(T: NDArray[np.float64]) -> dict[str, float]:
    """``Frame`` of a UFRAME/UTOOL: X..R in both cases (fanuc_ucl reads lower case, the
    manual and fanuc_rmi upper case; extra keys are ignored by both)."""
    upper = {k: v for k, v in position_fields(T).items() if k in XYZWPR}
    return upper | {k.lower(): v for k, v in upper.items()}
