"""`engine.interfaces.RobotLink` over RMI: frames, position registers, moves, reads, alarms.

This is the PR mode's link to a FANUC controller with option R912. Each `RobotLink` call is
one or a few RMI packets (the mapping, with what RMI cannot do):

==========================  ==================================================================
``set_user_frame``          ``FRC_WriteUFrameData``
``set_tool_frame``          ``FRC_WriteUToolData``
``select_frames``           ``FRC_SetUFrameUTool``
``read_pose``               ``FRC_ReadCartesianPosition``
``read_joints``             ``FRC_ReadJointAngles``
``write_pr``                ``FRC_WritePositionRegister`` (Cartesian, in the active frames)
``write_pr_joints``         ``FRC_WritePositionRegister`` (``Representation`` Joint)
``move_pr``                 ``FRC_ReadPositionRegister``, then ``FRC_LinearMotion`` to what the
                            controller holds, FINE (RMI has no "move to PR[i]")
``move_pr_joint``           ``FRC_ReadPositionRegister``, then ``FRC_JointMotionJRep``, FINE
``motion_done``             the move's reply (it comes once executed) or ``FRC_SystemFault``
``check_reach``             RMI has no CHECK_EPOS: the arm's nominal model on the PC (the
                            cell file's URDF), with the frames and joints read from the
                            controller
``hold``                    ``FRC_Pause`` (RMI_MOVE held; the next move starts it afresh)
``alarm``                   ``FRC_GetStatus`` (``ServoReady``), then ``FRC_ReadError``
``reset``                   ``FRC_Reset``
``get_do``                  ``FRC_ReadIOPort`` (DO)
``set_di``, ``dpm_*``       not over RMI (it reads DIs and writes DOs; DPM's offsets are
                            system variables): refused, the DPM mode needs SNPX
==========================  ==================================================================

RMI_MOVE is created on the first move (``FRC_Initialize``, after ``FRC_Abort`` if one is
running) and again after a hold, a reset or a lost session. Sequence IDs follow the
controller's ``NextSequenceID`` (read after every Initialize: controllers differ on whether
it restarts at 1). Speeds on the wire are integers (RMI's ``Speed`` is a short): a speed that
is not a whole mm/s or percent is refused, not rounded.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np
from numpy.typing import NDArray

from engine.errors import ControllerAlarm, DpmRefused, RobotError
from engine.geometry import check_transform
from engine.robot.controller import reach_problem
from engine.robot.joints import fanuc_to_urdf
from engine.robot.model import ArmModel
from engine.wire import rmi_protocol as p
from engine.wire.rmi_client import DEFAULT_TIMEOUT, RmiClient, RmiRefused
from engine.wire.rmi_commands import CONFIGURATION

_ALARM = re.compile(r"^([A-Z]{3,5}-\d{3})\s*(.*)$")
# A poll of a move waits this long for its reply [s]: a poll costs what a round trip to a
# controller does, and a loop of polls does not spin.
POLL_WAIT = 0.002


def _pose(T: NDArray[np.float64], what: str) -> NDArray[np.float64]:
    try:
        return check_transform(T, what)
    except Exception as exc:
        raise RobotError(str(exc)) from None


def _whole(value: float, lo: float, hi: float, what: str) -> int:
    """An integer wire value in ``lo..hi`` for ``value``, or RobotError (never rounded)."""
    if not np.isfinite(value) or abs(value - round(value)) > 1e-9 or not lo <= value <= hi:
        raise RobotError(f"{what} {value:g} cannot be sent: RMI takes whole numbers {lo}..{hi}")
    return round(value)


class RmiLink:
    """The robot link to a controller's RMI at ``host:port``.

    Args:
        host: The controller's address.
        port: Its RMI connect port.
        arm: The arm's nominal model (the cell file's URDF), for `check_reach`.
        timeout: Deadline of each packet's reply [s].
    """

    def __init__(
        self,
        host: str,
        port: int = p.CONNECT_PORT,
        *,
        arm: ArmModel,
        timeout: float = DEFAULT_TIMEOUT,
    ) -> None:
        self.rmi = RmiClient(host, port, timeout=timeout)
        self.arm = arm
        self._ready_in = -1  # the session number RMI_MOVE was created in (-1: not created)
        self._sequence = 1
        self._motion: int | None = None  # the SequenceID of the move in flight
        self._faults_seen = 0
        self._motion_session = -1

    def connect(self) -> None:
        self.rmi.connect()

    def close(self) -> None:
        """``FRC_Disconnect`` if the session is up, then close."""
        self.rmi.disconnect()

    # -- frames --------------------------------------------------------------------------

    def set_user_frame(self, n: int, T_B_U: NDArray) -> None:
        frame = p.position_fields(_pose(T_B_U, f"UFRAME[{n}]"))
        self.rmi.command("FRC_WriteUFrameData", FrameNumber=n, Frame=_xyzwpr(frame))

    def set_tool_frame(self, n: int, T_F_T: NDArray) -> None:
        frame = p.position_fields(_pose(T_F_T, f"UTOOL[{n}]"))
        self.rmi.command("FRC_WriteUToolData", ToolNumber=n, Frame=_xyzwpr(frame))

    def select_frames(self, uframe: int, utool: int) -> None:
        self.rmi.command("FRC_SetUFrameUTool", UFrameNumber=uframe, UToolNumber=utool)

    def _frames(self) -> tuple[int, int]:
        reply = self.rmi.command("FRC_GetUFrameUTool")
        return int(reply["UFrameNumber"]), int(reply["UToolNumber"])

    # -- positions ---------------------------------------------------------------------

    def read_pose(self) -> NDArray:
        return p.position_pose(self.rmi.command("FRC_ReadCartesianPosition")["Position"])

    def read_joints(self) -> NDArray:
        reply = self.rmi.command("FRC_ReadJointAngles")
        return p.joint_values(reply["JointAngle"], self.arm.model.nq)

    def check_reach(self, T_U_T: NDArray) -> str | None:
        T_U_T = _pose(T_U_T, "pose to check")
        uframe, utool = self._frames()
        T_B_U = _frame(self.rmi.command("FRC_ReadUFrameData", FrameNumber=uframe))
        T_F_T = _frame(self.rmi.command("FRC_ReadUToolData", ToolNumber=utool))
        q0 = fanuc_to_urdf(self.read_joints())
        return reach_problem(self.arm, T_B_U @ T_U_T, T_F_T, q0)

    # -- position registers and motion -----------------------------------------------

    def write_pr(self, i: int, T_U_T: NDArray) -> None:
        position = p.position_fields(_pose(T_U_T, f"PR[{i}]"))
        uframe, utool = self._frames()
        config = {"UToolNumber": utool, "UFrameNumber": uframe} | CONFIGURATION
        self.rmi.command(
            "FRC_WritePositionRegister", RegisterNumber=i, Configuration=config, Position=position
        )

    def write_pr_joints(self, i: int, joints: NDArray) -> None:
        q = self.arm.check_q(joints)
        self.rmi.command(
            "FRC_WritePositionRegister",
            RegisterNumber=i,
            Representation="Joint",
            JointAngle=p.joint_fields(q),
        )

    def _register(self, i: int) -> dict[str, Any]:
        return self.rmi.command("FRC_ReadPositionRegister", RegisterNumber=i)

    def move_pr(self, i: int, speed: float) -> None:
        mm_s = _whole(speed * 1e3, 1, 2000, "speed [mm/s]")
        pr = self._register(i)
        if pr.get("Representation") == "Joint":
            raise RobotError(f"PR[{i}] is in joint representation: move to it with a joint move")
        self._move(
            "FRC_LinearMotion",
            Configuration=pr["Configuration"],
            Position=pr["Position"],
            SpeedType="mmSec",
            Speed=mm_s,
            TermType="FINE",
        )

    def move_pr_joint(self, i: int, speed_fraction: float) -> None:
        percent = _whole(speed_fraction * 100, 1, 100, "joint speed [%]")
        pr = self._register(i)
        if "JointAngle" not in pr:
            raise RobotError(f"PR[{i}] holds no joint representation")
        self._move(
            "FRC_JointMotionJRep",
            JointAngle=pr["JointAngle"],
            SpeedType="Percent",
            Speed=percent,
            TermType="FINE",
        )

    def _move(self, name: str, **fields: Any) -> None:
        self._ensure_program()
        sid = self._sequence
        self.rmi.instruct(name, sid, **fields)
        self._sequence = sid + 1 if sid < 2**31 - 1 else 1
        self._motion, self._motion_session = sid, self.rmi.connections

    def _ensure_program(self) -> None:
        """RMI_MOVE running, made afresh if this session has none (or it was held)."""
        if self._ready_in == self.rmi.connections:
            return
        status = self.rmi.command("FRC_GetStatus")
        if status["RMIMotionStatus"]:
            self.rmi.command("FRC_Abort")
        self.rmi.command("FRC_Initialize")
        self._sequence = int(self.rmi.command("FRC_GetStatus")["NextSequenceID"])
        self._faults_seen = len(self.rmi.faults)
        self._ready_in = self.rmi.connections

    def motion_done(self) -> bool:
        if self._motion is None:
            return True
        if self._motion_session != self.rmi.connections:
            self._motion = None
            raise ConnectionError("the RMI session was lost during the move (RMI_MOVE aborted)")
        if len(self.rmi.faults) > self._faults_seen:
            self._faults_seen = len(self.rmi.faults)
            self._motion, self._ready_in = None, -1
            alarm = self.alarm()
            raise alarm or RobotError("FRC_SystemFault during the move, and no alarm active")
        reply = self.rmi.reply_of(self._motion, wait=POLL_WAIT)
        if reply is None:
            return False
        self._motion = None
        if reply.get("ErrorID") != 0:
            self._ready_in = -1  # a refused instruction leaves RMI in HOLD
            raise RmiRefused(str(reply.get("Instruction")), int(reply.get("ErrorID", -1)))
        return True

    # -- I/O, hold, alarms -------------------------------------------------------------

    def set_di(self, n: int, value: bool) -> None:
        raise RobotError(
            f"DI[{n}] cannot be written over RMI (it reads DIs and writes DOs): "
            "the TP program's handshake needs the SNPX link (--dpm snpx://HOST)"
        )

    def get_do(self, n: int) -> bool:
        return bool(self.rmi.command("FRC_ReadIOPort", PortType="DO", PortNumber=n)["PortValue"])

    def _forget_program(self) -> None:
        """RMI_MOVE is held or gone: no move in flight, the next one makes it afresh."""
        self._motion, self._ready_in = None, -1

    def hold(self) -> None:
        self._forget_program()
        try:
            self.rmi.command("FRC_Pause")
        except RmiRefused as refused:
            if refused.error_id != p.NOT_RUNNING:  # nothing of RMI's moving: held already
                raise

    def alarm(self) -> ControllerAlarm | None:
        if self.rmi.command("FRC_GetStatus")["ServoReady"]:
            return None
        reply = self.rmi.command("FRC_ReadError", Count=5)
        texts = [
            str(reply.get(k, "")) for k in ("ErrorData", *(f"ErrorData{i}" for i in range(2, 6)))
        ]
        # The newest that stops servos: RMI's own (RMIT-nnn, a lost session) are warnings.
        for text in texts:
            match = _ALARM.match(text)
            if match and not text.startswith("RMIT-"):
                return ControllerAlarm(*match.groups())
        return ControllerAlarm("ALARM", texts[0])

    def reset(self) -> None:
        self._forget_program()  # an alarm paused RMI_MOVE: the next move makes it afresh
        self.rmi.command("FRC_Reset")

    # -- DPM: not over RMI -------------------------------------------------------------

    def dpm_enable(self) -> None:
        raise DpmRefused("DPM is fed over SNPX, not RMI: connect it with --dpm snpx://HOST")

    def dpm_write(self, offset: NDArray) -> None:
        raise DpmRefused("DPM is fed over SNPX, not RMI: connect it with --dpm snpx://HOST")

    def dpm_consumed(self) -> bool:
        return True  # nothing is ever pending on this link

    def dpm_disable(self) -> None:
        """Nothing to end: this link never starts DPM tracking."""


def _xyzwpr(position: dict[str, float]) -> dict[str, float]:
    return {k: position[k] for k in p.XYZWPR}


def _frame(reply: dict[str, Any]) -> NDArray[np.float64]:
    return p.position_pose(reply["Frame"])
