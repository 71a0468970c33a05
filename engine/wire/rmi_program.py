"""RMI_MOVE on the simulated controller: the TP program RMI instructions are appended to.

`RmiProgram` holds what RMI-MAN describes (§1.6-1.7 of the project's reference): created by
``FRC_Initialize``; instructions accepted only while it runs, each with the next sequence ID
(a wrong one puts RMI in HOLD until ``FRC_Reset``), at most `IN_FLIGHT` outstanding, executed
one after the other and each answered *when it has executed*; an alarm pauses it and pushes
``FRC_SystemFault`` with the instruction it stopped; ``FRC_Pause`` / ``FRC_Continue`` hold and
resume it, ``FRC_Abort`` ends it and flushes what is queued (no replies for those).

Everything here runs under the peer's lock: requests from the session's thread, `tick` from
the peer's thread once an interpolation period.

What the simulator does not do, and says so by an error ID rather than pretending: CR
termination (it needs the Advanced Constant Path option), speeds given as a time
(``Time``/``mSec``), motion modifiers (offset PRs, ACC, wrist joint, LCB), circular and
spline motion, payload schedules and ``FRC_Call`` of any program but ``STREAM_MOTN`` (Stream
Motion's, which runs until its stream ends). A CNT motion is answered as RMI-MAN says
(only once the next motion has arrived, or at once with ``NoBlend``), but the simulated
planner stops at its point (no blending).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from engine.errors import ControllerAlarm, RobotError
from engine.geometry import pose_from_xyzwpr_mmdeg, xyzwpr_mmdeg_from_pose
from engine.robot.controller import SimController
from engine.robot.joints import fanuc_to_urdf
from engine.wire import rmi_protocol as p
from engine.wire.rmi_protocol import PacketError

Reply = Callable[[dict[str, Any]], None]
INCH_MIN = 25.4 / 600.0  # [mm/s] per unit of InchMin (0.1 inch/min)
UNSUPPORTED_OPTIONS = (
    "OffsetPRNumber",
    "VisionPRNumber",
    "ToolOffsetPRNumber",
    "ACC",
    "WristJoint",
    "MROT",
    "LCBType",
    "ALIM",
    "ALIMREG",
    "RTSA",
)


@dataclass
class Instruction:
    """One accepted instruction: its packet, and what executing it means."""

    name: str
    sequence_id: int
    packet: dict[str, Any]
    started: bool = False
    t_end: float = 0.0  # WaitTime: when it is over
    target: NDArray[np.float64] | None = field(default=None, repr=False)  # relative moves

    def reply(self, error_id: int = 0) -> dict[str, Any]:
        out: dict[str, Any] = {"Instruction": self.name, "ErrorID": error_id}
        out["SequenceID"] = self.sequence_id
        if "Group" in self.packet:
            out["Group"] = self.packet["Group"]
        return out

    @property
    def motion(self) -> bool:
        return self.name in MOTIONS

    @property
    def cnt(self) -> bool:
        return self.packet.get("TermType") == "CNT" and self.packet.get("NoBlend") != "ON"


LINEAR = ("FRC_LinearMotion", "FRC_LinearRelative", "FRC_LinearMotionJRep")
JOINT = ("FRC_JointMotion", "FRC_JointRelative", "FRC_JointMotionJRep", "FRC_JointRelativeJRep")
MOTIONS = (*LINEAR, "FRC_LinearRelativeJRep", *JOINT)
OTHERS = ("FRC_WaitTime", "FRC_WaitDIN", "FRC_SetUFrame", "FRC_SetUTool", "FRC_Call")
STREAM_PROGRAM = "STREAM_MOTN"  # the one program this controller can call: Stream Motion's
NOT_SIMULATED = (
    "FRC_CircularMotion",
    "FRC_CircularRelative",
    "FRC_SplineMotion",
    "FRC_SplineMotionJRep",
    "FRC_SetPayLoad",
)


class RmiProgram:
    """RMI_MOVE of one controller. ``reply`` sends a packet to the connected PC (or drops it
    when none is connected)."""

    def __init__(self, ctl: SimController) -> None:
        self.ctl = ctl
        self.reply: Reply = lambda _: None
        self.running = False  # FRC_Initialize returned; RMI_MOVE exists
        self.paused = False
        self.status = 0  # ProgramStatus: 0 running (or none), 1 paused, 2 aborted
        self.hold = False  # RMI's HOLD state (a bad sequence ID, an invalid instruction)
        self.check_sequence = True  # $RMI_CFG.$CHK_SEQID
        self.next_sequence = 1
        self._continuation: int | None = None  # also accepted first after Initialize
        self.queue: deque[Instruction] = deque()
        self.head: Instruction | None = None
        self.errors: deque[str] = deque(maxlen=5)  # alarm history, newest first
        self._alarm: ControllerAlarm | None = None

    # -- state changes ------------------------------------------------------------------

    def initialize(self) -> None:
        self.running, self.paused, self.hold, self.status = True, False, False, 0
        self._continuation = self.next_sequence if self.next_sequence != 1 else None
        self.next_sequence = 1
        self.queue.clear()
        self.head = None

    def abort(self) -> None:
        """End RMI_MOVE: the motion in progress stops, what is queued is dropped unanswered."""
        if self.head is not None and self.head.motion and self.head.started:
            self.ctl.hold()
        self.queue.clear()
        self.head = None
        self.running, self.paused, self.status = False, False, 2

    def pause(self) -> None:
        """HOLD RMI_MOVE: the motion stops where the motors are; it restarts on continue."""
        if self.head is not None and self.head.started and self.head.motion:
            self.ctl.hold()
            self.head.started = False
        self.paused, self.status = True, 1

    def resume(self) -> None:
        self.paused, self.status = False, 0

    def in_flight(self) -> int:
        return len(self.queue) + (self.head is not None)

    # -- accepting an instruction --------------------------------------------------------

    def accept(self, packet: dict[str, Any]) -> None:
        """Queue an instruction, or reply at once with why not (and HOLD where RMI-MAN says
        so). Nothing is queued that could not be parsed."""
        name = packet["Instruction"]
        sid = packet.get("SequenceID")
        if isinstance(sid, bool) or not isinstance(sid, int):
            self.reply({"Instruction": name, "ErrorID": p.INVALID_PACKET, "SequenceID": 0})
            return
        instruction = Instruction(name, sid, packet)
        error = self._refusal(instruction)
        if error is not None:
            self.reply(instruction.reply(error))
            return
        self._continuation = None
        self.next_sequence = sid + 1 if sid < 2**31 - 1 else 1
        self.queue.append(instruction)

    def _refusal(self, ins: Instruction) -> int | None:
        if not self.running:
            return p.NOT_RUNNING
        if self.hold:
            return p.IN_HOLD
        if self.check_sequence and ins.sequence_id not in (self.next_sequence, self._continuation):
            self.hold = True
            return p.BAD_SEQUENCE
        if self.in_flight() >= p.IN_FLIGHT:
            return p.BUFFER_FULL
        try:
            check_instruction(ins, self.ctl)
        except PacketError as bad:
            self.hold = True  # RMI-MAN 2.4.7: no new instructions until FRC_Reset
            return bad.error_id
        return None

    # -- execution, once a period ----------------------------------------------------------

    def tick(self, now: float) -> None:
        """Watch for an alarm (pause, ``FRC_SystemFault``), then run the program: complete
        the head instruction if it has executed, start the next."""
        alarm = self.note_alarm()
        if not self.running or self.paused or alarm is not None:
            return
        while True:
            if self.head is None:
                if not self.queue or (self.queue[0].cnt and len(self.queue) == 1):
                    return  # CNT: it waits for the next motion (or NoBlend)
                self.head = self.queue.popleft()
            head = self.head
            if not head.started and not self._start(head, now):
                return
            if not self._executed(head, now):
                return
            self.head = None
            self.reply(head.reply())

    def note_alarm(self) -> ControllerAlarm | None:
        """The controller's alarm, a new one recorded in the error history, RMI_MOVE paused
        and ``FRC_SystemFault`` pushed with the instruction it stopped (at the period it is
        raised, or earlier if a command asks first)."""
        alarm = self.ctl.alarm
        if alarm is not None and alarm is not self._alarm:
            self.errors.appendleft(str(alarm))
            if self.running:
                sid = self.head.sequence_id if self.head is not None else 0
                if self.head is not None:
                    self.head.started = False
                self.paused, self.status = True, 1
                self.reply({"Communication": "FRC_SystemFault", "SequenceID": sid})
        self._alarm = alarm
        return alarm

    def _start(self, ins: Instruction, now: float) -> bool:
        """Start ``ins``; False if it could not (an alarm, recorded by the controller and
        seen at the next tick; or a refusal: answered with its error, RMI in HOLD)."""
        try:
            start_instruction(ins, self.ctl, now, self.ctl.override)
        except ControllerAlarm:
            return False
        except RobotError:
            self.head = None
            self.hold = True
            self.reply(ins.reply(p.INVALID_DESTINATION))
            return False
        except PacketError as bad:
            self.head = None
            self.hold = True
            self.reply(ins.reply(bad.error_id))
            return False
        ins.started = True
        return True

    def _executed(self, ins: Instruction, now: float) -> bool:
        if ins.motion:
            return not self.ctl.moving
        if ins.name == "FRC_WaitTime":
            return now >= ins.t_end
        if ins.name == "FRC_Call":
            return not self.ctl.stream_program  # answered once the called program ends
        if ins.name == "FRC_WaitDIN":
            port = int(ins.packet["PortNumber"])
            return self.ctl.di.get(port, False) == (ins.packet["PortValue"] == "ON")
        return True


# -- what each instruction is -------------------------------------------------------------


def check_instruction(ins: Instruction, ctl: SimController) -> None:
    """Every field an instruction needs, present and valid (PacketError otherwise)."""
    packet, name = ins.packet, ins.name
    if name in NOT_SIMULATED:
        raise PacketError(p.INVALID_INSTRUCTION, f"{name} is not simulated")
    if name not in MOTIONS and name not in OTHERS:
        raise PacketError(p.INVALID_INSTRUCTION, f"unknown instruction {name!r}")
    if "Group" in packet:
        p.integer(packet, "Group", 1, 1, p.INVALID_GROUP)
    if name == "FRC_WaitTime":
        if not 0 <= p.number(packet, "Time", p.INVALID_VALUE) <= 3600:
            raise PacketError(p.INVALID_VALUE, "Time must be 0..3600 s")
    elif name == "FRC_WaitDIN":
        p.integer(packet, "PortNumber", 1, 1024, p.INVALID_PORT)
        if packet.get("PortValue") not in ("ON", "OFF"):
            raise PacketError(p.INVALID_VALUE, "PortValue must be ON or OFF")
    elif name == "FRC_SetUFrame":
        p.integer(packet, "FrameNumber", 0, 9, p.INVALID_UFRAME)
    elif name == "FRC_SetUTool":
        p.integer(packet, "ToolNumber", 0, 10, p.INVALID_UTOOL)
    elif name == "FRC_Call":
        if packet.get("ProgramName") != STREAM_PROGRAM:
            raise PacketError(p.INVALID_PROGRAM, f"only {STREAM_PROGRAM} can be called here")
    else:
        _check_motion(packet, name, ctl)


def _check_motion(packet: dict[str, Any], name: str, ctl: SimController) -> None:
    for option in UNSUPPORTED_OPTIONS:
        if option in packet:
            raise PacketError(p.INVALID_MOTION_OPTION, f"{option} is not simulated")
    if name.endswith("JRep"):
        p.joint_values(packet.get("JointAngle"), ctl.arm.model.nq)
    else:
        p.position_pose(packet.get("Position"))
        config = packet.get("Configuration")
        if not isinstance(config, dict):
            raise PacketError(p.INVALID_POSITION, "Configuration must be an object")
        p.integer(config, "UFrameNumber", 0, 9, p.INVALID_UFRAME)
        p.integer(config, "UToolNumber", 0, 10, p.INVALID_UTOOL)
    speed_type = packet.get("SpeedType")
    allowed = ("Percent",) if name in JOINT else ("mmSec", "InchMin")
    if speed_type not in allowed:
        raise PacketError(p.INVALID_SPEED_TYPE, f"SpeedType {speed_type!r}; allowed {allowed}")
    speed = p.number(packet, "Speed", p.INVALID_SPEED)
    limit = 100.0 if name in JOINT else ctl.spec.linear_speed * 1e3
    if speed_type == "InchMin":
        speed *= INCH_MIN
    if not 0 < speed <= limit:
        raise PacketError(p.INVALID_SPEED, f"Speed {speed:g} out of range 0..{limit:g}")
    term = packet.get("TermType")
    if term not in ("FINE", "CNT"):
        raise PacketError(p.INVALID_TERM_TYPE, f"TermType {term!r}; allowed FINE, CNT")
    if term == "CNT":
        p.integer(packet, "TermValue", 0, 100, p.INVALID_TERM_VALUE)


def start_instruction(ins: Instruction, ctl: SimController, now: float, override: int) -> None:
    """Execute the start of ``ins`` on the controller (a motion is planned and begins)."""
    packet, name = ins.packet, ins.name
    if name == "FRC_WaitTime":
        ins.t_end = now + float(packet["Time"])
    elif name == "FRC_SetUFrame":
        _select(ctl, int(packet["FrameNumber"]), ctl.utool)
    elif name == "FRC_SetUTool":
        _select(ctl, ctl.uframe, int(packet["ToolNumber"]))
    elif name == "FRC_Call":
        ctl.stream_program = True  # STREAM_MOTN waits at IBGN start for the PC's stream
    elif ins.motion:
        _start_motion(ins, ctl, override)


def _select(ctl: SimController, uframe: int, utool: int) -> None:
    try:
        ctl.select_frames(uframe, utool)
    except RobotError:
        code = p.INVALID_UFRAME if uframe not in ctl.uframes else p.INVALID_UTOOL
        raise PacketError(code, "frame not defined or the robot is moving") from None


def _start_motion(ins: Instruction, ctl: SimController, override: int) -> None:
    packet, name = ins.packet, ins.name
    scale = override / 100.0
    if name in JOINT:
        q = _joint_target(ins, ctl)
        ctl.move_joint(fanuc_to_urdf(q), float(packet["Speed"]) / 100.0 * scale)
        return
    speed = float(packet["Speed"]) * (INCH_MIN if packet["SpeedType"] == "InchMin" else 1.0)
    ctl.move_linear(_linear_target(ins, ctl), speed * 1e-3 * scale)


def _joint_target(ins: Instruction, ctl: SimController) -> NDArray[np.float64]:
    """FANUC joint angles [rad] a joint motion goes to (fixed when it first starts)."""
    if ins.target is None:
        packet, name = ins.packet, ins.name
        if name.endswith("JRep"):
            q = p.joint_values(packet["JointAngle"], ctl.arm.model.nq)
            ins.target = q + ctl.joints_fanuc() if name == "FRC_JointRelativeJRep" else q
        else:  # a Cartesian target reached by joint interpolation
            T = _linear_target(ins, ctl)
            ins.target = ctl.reach_joints(T)
    return ins.target


def _linear_target(ins: Instruction, ctl: SimController) -> NDArray[np.float64]:
    """``T_U_T`` a Cartesian motion goes to, in the active frames (fixed when it first
    starts: a relative move resumed after a pause still ends where it would have)."""
    if ins.target is not None and ins.target.shape == (4, 4):
        return ins.target
    packet, name = ins.packet, ins.name
    if name == "FRC_LinearMotionJRep":
        q = p.joint_values(packet["JointAngle"], ctl.arm.model.nq)
        target = ctl.pose_at_joints(q)
    elif name == "FRC_LinearRelativeJRep":
        q = p.joint_values(packet["JointAngle"], ctl.arm.model.nq) + ctl.joints_fanuc()
        target = ctl.pose_at_joints(q)
    else:
        config = packet["Configuration"]
        if (config["UFrameNumber"], config["UToolNumber"]) != (ctl.uframe, ctl.utool):
            code = p.INVALID_UFRAME if config["UFrameNumber"] != ctl.uframe else p.INVALID_UTOOL
            raise PacketError(code, "the motion's frames are not the active ones")
        T = p.position_pose(packet["Position"])
        if name in ("FRC_LinearRelative", "FRC_JointRelative"):
            # INC: the increments added component by component to where the arm is.
            here = xyzwpr_mmdeg_from_pose(ctl.current_pose())
            target = pose_from_xyzwpr_mmdeg(here + xyzwpr_mmdeg_from_pose(T))
        else:
            target = T
    if name not in JOINT:
        ins.target = target
    return target
