"""Stream Motion (option J519) on the wire: UDP packets, big-endian, what the server and the
client share (the project's controller-protocol reference §3).

Two families of packets exist. The classic one (the J519 manual's protocol versions 1-3,
which fanuc_ucl speaks): start and status type 0, commands type 1 (float32) or 5 (float64),
stop 2, threshold 3, command position 4, version 6. The 200-series (FANUC's own ROS 2 driver,
airo_fanuc; measured on a V9.40 controller): capability 7, start 200, command 201 (float64
joints, the reserved word 0xFFFF for joint data), status 202 (v3). Both share stop (2) and
threshold (3). A packet is told by its type and its length. Joint angles are degrees in
Stream Motion's convention, J3 = RMI's J3 + J2 (the URDF's J3).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

PORT = 60015
VERSION = 3  # the protocol version served (classic) and available (200-series)
SAMPLING_MS = 8  # one status per interpolation period
JOINT_DATA = 0xFFFF  # the 200-series' reserved word for joint data

START, STATUS, COMMAND, STOP, THRESHOLD, COMMAND_POSITION, COMMAND_DOUBLE, VERSION_REQ = (
    0,
    0,
    1,
    2,
    3,
    4,
    5,
    6,
)
CAPABILITY, SET_CAPABILITY, START_V3, COMMAND_V3, STATUS_V3 = 7, 8, 200, 201, 202

# Status bits (byte 12 of both families): ready for commands, command received, SYSRDY,
# in motion. 200-series robot_status: in error, TP enabled, e-stopped.
READY, RECEIVED, SYSRDY, IN_MOTION = 0x01, 0x02, 0x04, 0x08
IN_ERROR, TP_ENABLED, E_STOPPED = 0x01, 0x02, 0x04

_HEAD = struct.Struct(">II")
_CLASSIC_STATUS = struct.Struct(">IIIBBHHHI9f9f9f")  # 132
_CLASSIC_COMMAND = struct.Struct(">IIIBBHHBBHHHH9f")  # 64
_CLASSIC_DOUBLE = struct.Struct(">IIIBBHHBBHHHHHH9d")  # 104
_THRESHOLD_REQ = struct.Struct(">IIII")  # 16
_THRESHOLD = struct.Struct(">IIIIII20f20f")  # 184
_COMMAND_POSITION = struct.Struct(">III9f9f")  # 84
_CAPABILITY = struct.Struct(">IIIIIII")  # 28
_V3_COMMAND = struct.Struct(">IIIBBH9d256s")  # 344
_V3_STATUS = struct.Struct(">IIIBBBBI9f9f9ff256s")  # 388

assert _CLASSIC_STATUS.size == 132 and _CLASSIC_COMMAND.size == 64
assert _CLASSIC_DOUBLE.size == 104 and _THRESHOLD.size == 184 and _COMMAND_POSITION.size == 84
assert _CAPABILITY.size == 28 and _V3_COMMAND.size == 344 and _V3_STATUS.size == 388


class StmoError(ValueError):
    """A datagram that is not a Stream Motion packet."""


def head(data: bytes) -> tuple[int, int]:
    """(packet type, version) of a datagram."""
    if len(data) < 8:
        raise StmoError(f"{len(data)} bytes: shorter than a packet's header")
    t, v = _HEAD.unpack_from(data)
    return int(t), int(v)


def simple(packet_type: int, version: int = VERSION) -> bytes:
    """An 8-byte packet: start (0, 200), stop (2), version (6), command-position request (4)."""
    return _HEAD.pack(packet_type, version)


@dataclass(frozen=True)
class Status:
    """What a status packet says (both families)."""

    sequence: int
    status: int
    robot_status: int
    time_ms: int
    pose: tuple[float, ...]  # X, Y, Z [mm], W, P, R [deg], E1-E3
    joints: tuple[float, ...]  # J1-J9 [deg]

    @property
    def motion_possible(self) -> bool:
        return bool(self.status & READY)


def status_classic(version: int, st: Status) -> bytes:
    return _CLASSIC_STATUS.pack(
        STATUS, version, st.sequence, st.status, 0, 0, 0, 0, st.time_ms,
        *st.pose, *st.joints, *([0.0] * 9),
    )  # fmt: skip


def status_v3(version: int, st: Status) -> bytes:
    return _V3_STATUS.pack(
        STATUS_V3, version, st.sequence, st.status, st.robot_status, 0, 0, st.time_ms,
        *st.pose, *st.joints, *([0.0] * 9), 1.0, bytes(256),
    )  # fmt: skip


def parse_status(data: bytes) -> Status:
    t, _ = head(data)
    if t == STATUS and len(data) == _CLASSIC_STATUS.size:
        f = _CLASSIC_STATUS.unpack(data)
        return Status(f[2], f[3], 0, f[8], tuple(f[9:18]), tuple(f[18:27]))
    if t == STATUS_V3 and len(data) == _V3_STATUS.size:
        f = _V3_STATUS.unpack(data)
        return Status(f[2], f[3], f[4], f[7], tuple(f[8:17]), tuple(f[17:26]))
    raise StmoError(f"type {t} of {len(data)} bytes is not a status")


@dataclass(frozen=True)
class Command:
    """A command: joint targets J1-J9 [deg] (or Cartesian, which this controller refuses)."""

    sequence: int
    last: bool
    joints: tuple[float, ...]
    joint_data: bool = True


def command_v3(version: int, cmd: Command) -> bytes:
    reserved = JOINT_DATA if cmd.joint_data else 0
    return _V3_COMMAND.pack(
        COMMAND_V3, version, cmd.sequence, int(cmd.last), 1, reserved, *cmd.joints, bytes(256)
    )


def command_classic(version: int, cmd: Command) -> bytes:
    style = 1 if cmd.joint_data else 0
    return _CLASSIC_COMMAND.pack(
        COMMAND, version, cmd.sequence, int(cmd.last), 0, 0, 0, style, 0, 0, 0, 0, 0xFFFF,
        *cmd.joints,
    )  # fmt: skip


def parse_command(data: bytes) -> Command:
    """A command of either family.

    Raises:
        StmoError: Not one (its length does not match its type).
    """
    t, _ = head(data)
    if t == COMMAND_V3 and len(data) == _V3_COMMAND.size:
        f = _V3_COMMAND.unpack(data)
        return Command(f[2], bool(f[3]), tuple(f[6:15]), f[5] == JOINT_DATA)
    if t == COMMAND and len(data) == _CLASSIC_COMMAND.size:
        f = _CLASSIC_COMMAND.unpack(data)
        return Command(f[2], bool(f[3]), tuple(f[13:22]), f[7] == 1)
    if t == COMMAND_DOUBLE and len(data) == _CLASSIC_DOUBLE.size:
        f = _CLASSIC_DOUBLE.unpack(data)
        return Command(f[2], bool(f[3]), tuple(f[15:24]), f[7] == 1)
    raise StmoError(f"type {t} of {len(data)} bytes is not a command")


def capability_request(version: int = VERSION) -> bytes:
    """Get capability (7), id 1, as airo_fanuc sends it."""
    return _CAPABILITY.pack(CAPABILITY, version, 1, 0, 0, 0, 0)


def capability(version: int, start_move: int, packet_type: int = CAPABILITY) -> bytes:
    """A capability result (7, or 8 answering a set)."""
    return _CAPABILITY.pack(packet_type, version, 1, SAMPLING_MS, start_move, VERSION, 0)


def parse_capability(data: bytes) -> dict[str, int]:
    if len(data) != _CAPABILITY.size:
        raise StmoError(f"a capability is {_CAPABILITY.size} bytes, got {len(data)}")
    f = _CAPABILITY.unpack(data)
    keys = ("type", "version", "id", "sampling_rate", "start_move", "available_version", "tcp")
    return dict(zip(keys, (int(x) for x in f), strict=True))


def threshold_request(axis: int, kind: int, version: int = VERSION) -> bytes:
    return _THRESHOLD_REQ.pack(THRESHOLD, version, axis, kind)


def parse_threshold_request(data: bytes) -> tuple[int, int]:
    if len(data) != _THRESHOLD_REQ.size:
        raise StmoError(f"a threshold request is 16 bytes, got {len(data)}")
    _, _, axis, kind = _THRESHOLD_REQ.unpack(data)
    return int(axis), int(kind)


def threshold(version: int, axis: int, kind: int, vmax: int, value: float) -> bytes:
    """The threshold response: the same limit in every speed column, loaded or not (this
    controller's limits do not vary with the TCP's speed)."""
    return _THRESHOLD.pack(THRESHOLD, version, axis, kind, vmax, 0, *([value] * 40))


def parse_threshold(data: bytes) -> tuple[int, int, float]:
    """(axis, kind, the smallest limit over the columns) of a threshold response."""
    if len(data) != _THRESHOLD.size:
        raise StmoError(f"a threshold response is 184 bytes, got {len(data)}")
    f = _THRESHOLD.unpack(data)
    return int(f[2]), int(f[3]), float(min(f[6:46]))


def command_position(
    version: int, time_ms: int, pose: tuple[float, ...], joints: tuple[float, ...]
) -> bytes:
    return _COMMAND_POSITION.pack(COMMAND_POSITION, version, time_ms, *pose, *joints)
