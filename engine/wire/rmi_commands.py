"""RMI command packets on the simulated controller: answered at once (RMI-MAN 2.3).

`answer` takes a parsed ``{"Command": …}`` packet and returns the reply, under the peer's
lock. A packet it cannot accept gets the packet's reply with the controller's ErrorID and
the reply's other fields zero (fanuc_ucl needs them present even then); nothing changes on
the controller for a packet that is refused.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from engine.errors import RobotError
from engine.robot.controller import JointRegister
from engine.sim.links import N_SIGNALS
from engine.wire import rmi_protocol as p
from engine.wire.rmi_program import RmiProgram
from engine.wire.rmi_protocol import PacketError

N_UTOOL, N_UFRAME = 10, 9
# The configuration the simulator reports: its IK follows the arm's present branch, which
# the cells' poses never leave (no branch change is simulated), and it ignores a target's.
CONFIGURATION = {"Front": 1, "Up": 1, "Left": 0, "Flip": 0, "Turn4": 0, "Turn5": 0, "Turn6": 0}

Handler = Callable[[RmiProgram, dict[str, Any], float], dict[str, Any]]


def _time_tag(now: float) -> int:
    """The controller's TimeTag: its clock in ms (an integer that wraps at 2^31)."""
    return int(now * 1e3) % 2**31


def _config(uframe: int, utool: int) -> dict[str, int]:
    return {"UToolNumber": utool, "UFrameNumber": uframe} | CONFIGURATION


def _zero_position() -> dict[str, float]:
    return dict.fromkeys((*p.XYZWPR, *p.EXT), 0.0)


# Fields every reply of a command carries, zero when the command is refused.
_TEMPLATES: dict[str, dict[str, Any]] = {
    "FRC_GetStatus": dict.fromkeys(
        (
            "ServoReady",
            "TPMode",
            "RMIMotionStatus",
            "ProgramStatus",
            "SingleStepMode",
            "NumberUTool",
            "NextSequenceID",
            "NumberUFrame",
            "Override",
        ),
        0,
    ),
    "FRC_ReadCartesianPosition": {
        "TimeTag": 0,
        "Configuration": _config(0, 0),
        "Position": _zero_position(),
    },
    "FRC_ReadJointAngles": {"TimeTag": 0, "JointAngle": dict.fromkeys(p.JOINTS, 0.0)},
    "FRC_ReadPositionRegister": {
        "RegisterNumber": 0,
        "Configuration": _config(0, 0),
        "Position": _zero_position(),
    },
    "FRC_GetUFrameUTool": {"UFrameNumber": 0, "UToolNumber": 0},
    "FRC_ReadUFrameData": {"FrameNumber": 0, "UFrameNumber": 0, "Frame": _zero_position()},
    "FRC_ReadUToolData": {"ToolNumber": 0, "UToolNumber": 0, "Frame": _zero_position()},
    "FRC_ReadDIN": {"PortNumber": 0, "PortValue": 0},
    "FRC_ReadIOPort": {"PortType": "", "PortNumber": 0, "PortValue": 0},
    "FRC_ReadError": {"Count": 1, "ErrorData": "No Error"},
}
# Fields of the request a reply echoes (fanuc_ucl matches replies by them).
_ECHO = ("RegisterNumber", "PortNumber", "PortType", "FrameNumber", "ToolNumber", "Group")


def answer(program: RmiProgram, packet: dict[str, Any], now: float) -> dict[str, Any]:
    """The reply to a command packet (an alarm raised since the last period is seen first:
    a status never reads ServoReady 0 with the error history not yet holding why)."""
    program.note_alarm()
    name = packet["Command"]
    reply: dict[str, Any] = {"Command": name, "ErrorID": 0}
    handler = HANDLERS.get(name)
    try:
        if handler is None:
            raise PacketError(p.INVALID_COMMAND, f"unknown command {name!r}")
        if "Group" in packet:
            p.integer(packet, "Group", 1, 1, p.INVALID_GROUP)
        return reply | handler(program, packet, now)
    except PacketError as refused:
        reply["ErrorID"] = refused.error_id
    except RobotError:  # the controller refused (moving, not defined): nothing changed
        reply["ErrorID"] = p.INVALID_STATE
    reply |= _TEMPLATES.get(name, {})
    return reply | {k: packet[k] for k in _ECHO if k in packet and _echoable(packet[k])}


def _echoable(value: object) -> bool:
    return isinstance(value, int | str) and not isinstance(value, bool)


# -- RMI_MOVE -------------------------------------------------------------------------------


def _initialize(program: RmiProgram, packet: dict[str, Any], _: float) -> dict[str, Any]:
    if "GroupMask" in packet:
        p.integer(packet, "GroupMask", 1, 1, p.INVALID_GROUP_MASK)
    if program.ctl.alarm is not None:
        # Measured on a real controller with ServoReady = 0 (AIRO-DOC): not SERVO_OFF.
        raise PacketError(p.WAIT_COMMAND, "servo not ready")
    if program.running:
        raise PacketError(p.PROGRAM_EXISTS, "RMI_MOVE is running: FRC_Abort first")
    program.initialize()
    return {"GroupMask": 1} if "GroupMask" in packet else {}


def _abort(program: RmiProgram, *_: Any) -> dict[str, Any]:
    if not program.running:
        raise PacketError(p.COMMAND_FAIL, "RMI_MOVE is not running")
    program.abort()
    return {}


def _pause(program: RmiProgram, *_: Any) -> dict[str, Any]:
    if not program.running:
        raise PacketError(p.NOT_RUNNING, "RMI_MOVE is not running")
    program.pause()
    return {}


def _continue(program: RmiProgram, *_: Any) -> dict[str, Any]:
    if not program.running:
        raise PacketError(p.NOT_RUNNING, "RMI_MOVE is not running")
    if not program.paused:
        raise PacketError(p.NOT_PAUSED, "RMI_MOVE is not paused")
    if program.ctl.alarm is not None:
        raise PacketError(p.CANNOT_RESUME, "an alarm is active: FRC_Reset first")
    program.resume()
    return {}


def _reset(program: RmiProgram, *_: Any) -> dict[str, Any]:
    program.ctl.reset()
    program.hold = False
    return {}


def _status(program: RmiProgram, *_: Any) -> dict[str, Any]:
    ctl = program.ctl
    return {
        "ServoReady": int(ctl.alarm is None),
        "TPMode": 0,  # teach pendant disabled (RMI-MAN: 0)
        "RMIMotionStatus": int(program.running),
        "ProgramStatus": program.status,
        "SingleStepMode": 0,
        "NumberUTool": N_UTOOL,
        "NextSequenceID": program.next_sequence,
        "NumberUFrame": N_UFRAME,
        "Override": ctl.override,
    }


def _read_error(program: RmiProgram, packet: dict[str, Any], _: float) -> dict[str, Any]:
    count = p.integer(packet, "Count", 1, 5, p.INVALID_VALUE) if "Count" in packet else 1
    texts = [*program.errors, *["No Error"] * 5][:count]
    out: dict[str, Any] = {"Count": count, "ErrorData": texts[0]}
    out |= {f"ErrorData{k + 1}": texts[k] for k in range(1, count)}
    return out


def _set_override(program: RmiProgram, packet: dict[str, Any], _: float) -> dict[str, Any]:
    program.ctl.override = p.integer(packet, "Value", 1, 100, p.INVALID_OVERRIDE)
    return {}


# -- frames -----------------------------------------------------------------------------------


def _get_frames(program: RmiProgram, *_: Any) -> dict[str, Any]:
    return {"UFrameNumber": program.ctl.uframe, "UToolNumber": program.ctl.utool}


def _set_frames(program: RmiProgram, packet: dict[str, Any], _: float) -> dict[str, Any]:
    ctl = program.ctl
    uframe = p.integer(packet, "UFrameNumber", 0, N_UFRAME, p.INVALID_UFRAME)
    utool = p.integer(packet, "UToolNumber", 0, N_UTOOL, p.INVALID_UTOOL)
    if uframe not in ctl.uframes:
        raise PacketError(p.INVALID_UFRAME, f"UFRAME[{uframe}] not defined")
    if utool not in ctl.utools:
        raise PacketError(p.INVALID_UTOOL, f"UTOOL[{utool}] not defined")
    ctl.select_frames(uframe, utool)
    return {}


def _frame_number(packet: dict[str, Any], key: str, lo: int, hi: int, error_id: int) -> int:
    if key not in packet and "FrameNumber" in packet:  # fanuc_ucl's ReadUToolData
        key = "FrameNumber"
    return p.integer(packet, key, lo, hi, error_id)


def _read_uframe(program: RmiProgram, packet: dict[str, Any], _: float) -> dict[str, Any]:
    n = _frame_number(packet, "FrameNumber", 0, N_UFRAME, p.INVALID_UFRAME)
    T = program.ctl.uframes.get(n, np.eye(4))
    return {"FrameNumber": n, "UFrameNumber": n, "Frame": p.frame_fields(T)}


def _read_utool(program: RmiProgram, packet: dict[str, Any], _: float) -> dict[str, Any]:
    n = _frame_number(packet, "ToolNumber", 0, N_UTOOL, p.INVALID_UTOOL)
    T = program.ctl.utools.get(n, np.eye(4))
    return {"ToolNumber": n, "UToolNumber": n, "Frame": p.frame_fields(T)}


def _write_uframe(program: RmiProgram, packet: dict[str, Any], _: float) -> dict[str, Any]:
    n = _frame_number(packet, "FrameNumber", 1, N_UFRAME, p.INVALID_UFRAME)
    program.ctl.set_user_frame(n, p.position_pose(packet.get("Frame")))
    return {}


def _write_utool(program: RmiProgram, packet: dict[str, Any], _: float) -> dict[str, Any]:
    n = _frame_number(packet, "ToolNumber", 1, N_UTOOL, p.INVALID_UTOOL)
    program.ctl.set_tool_frame(n, p.position_pose(packet.get("Frame")))
    return {}


# -- positions and registers ------------------------------------------------------------------


def _read_pose(program: RmiProgram, _: dict[str, Any], now: float) -> dict[str, Any]:
    ctl = program.ctl
    return {
        "TimeTag": _time_tag(now),
        "Configuration": _config(ctl.uframe, ctl.utool),
        "Position": p.position_fields(ctl.current_pose()),
    }


def _read_joints(program: RmiProgram, _: dict[str, Any], now: float) -> dict[str, Any]:
    return {"TimeTag": _time_tag(now), "JointAngle": p.joint_fields(program.ctl.joints_fanuc())}


def _read_pr(program: RmiProgram, packet: dict[str, Any], _: float) -> dict[str, Any]:
    ctl = program.ctl
    n = p.integer(packet, "RegisterNumber", 1, 100, p.INVALID_PR)
    pr = ctl.registers.get(n)
    if pr is None:
        raise PacketError(p.INVALID_PR, f"PR[{n}] is not written")
    if isinstance(pr, JointRegister):
        return {
            "RegisterNumber": n,
            "Representation": "Joint",
            "Configuration": _config(ctl.uframe, ctl.utool),
            "Position": p.position_fields(ctl.pose_at_joints(pr.joints)),
            "JointAngle": p.joint_fields(pr.joints),
        }
    return {
        "RegisterNumber": n,
        "Representation": "Cartesian",
        "Configuration": _config(pr.uframe, pr.utool),
        "Position": p.position_fields(pr.T_U_T),
    }


def _write_pr(program: RmiProgram, packet: dict[str, Any], _: float) -> dict[str, Any]:
    ctl = program.ctl
    n = p.integer(packet, "RegisterNumber", 1, 100, p.INVALID_PR)
    representation = packet.get("Representation", "Cartesian")
    if representation in ("Joint", "JOINT"):
        ctl.write_register_joints(n, p.joint_values(packet.get("JointAngle"), ctl.arm.model.nq))
    elif representation in ("Cartesian", "CARTESIAN"):
        config = packet.get("Configuration")
        if not isinstance(config, dict):
            raise PacketError(p.INVALID_POSITION, "Configuration must be an object")
        uframe = p.integer(config, "UFrameNumber", 0, N_UFRAME, p.INVALID_UFRAME)
        utool = p.integer(config, "UToolNumber", 0, N_UTOOL, p.INVALID_UTOOL)
        ctl.write_register(n, p.position_pose(packet.get("Position")), uframe, utool)
    else:
        raise PacketError(p.INVALID_DATA_TYPE, f"Representation {representation!r}")
    return {"RegisterNumber": n}


# -- I/O ----------------------------------------------------------------------------------------


def _port(packet: dict[str, Any]) -> int:
    return p.integer(packet, "PortNumber", 1, N_SIGNALS, p.INVALID_PORT)


def _read_din(program: RmiProgram, packet: dict[str, Any], _: float) -> dict[str, Any]:
    n = _port(packet)
    return {"PortNumber": n, "PortValue": int(program.ctl.di.get(n, False))}


def _write_dout(program: RmiProgram, packet: dict[str, Any], _: float) -> dict[str, Any]:
    n, value = _port(packet), packet.get("PortValue")
    if value not in ("ON", "OFF"):
        raise PacketError(p.INVALID_VALUE, "PortValue must be ON or OFF")
    program.ctl.do[n] = value == "ON"
    return {}


def _read_io(program: RmiProgram, packet: dict[str, Any], _: float) -> dict[str, Any]:
    kind, n = packet.get("PortType"), _port(packet)
    tables = {"DI": program.ctl.di, "DO": program.ctl.do}
    signals = tables.get(kind) if isinstance(kind, str) else None
    if signals is None:
        raise PacketError(p.INVALID_PORT, f"PortType {kind!r}; allowed DI, DO")
    return {"PortType": kind, "PortNumber": n, "PortValue": int(signals.get(n, False))}


HANDLERS: dict[str, Handler] = {
    "FRC_Initialize": _initialize,
    "FRC_Abort": _abort,
    "FRC_Pause": _pause,
    "FRC_Continue": _continue,
    "FRC_Reset": _reset,
    "FRC_GetStatus": _status,
    "FRC_ReadError": _read_error,
    "FRC_SetOverRide": _set_override,
    "FRC_GetUFrameUTool": _get_frames,
    "FRC_SetUFrameUTool": _set_frames,
    "FRC_ReadUFrameData": _read_uframe,
    "FRC_WriteUFrameData": _write_uframe,
    "FRC_ReadUToolData": _read_utool,
    "FRC_WriteUToolData": _write_utool,
    "FRC_ReadCartesianPosition": _read_pose,
    "FRC_ReadJointAngles": _read_joints,
    "FRC_ReadPositionRegister": _read_pr,
    "FRC_WritePositionRegister": _write_pr,
    "FRC_ReadDIN": _read_din,
    "FRC_WriteDOUT": _write_dout,
    "FRC_ReadIOPort": _read_io,
}
