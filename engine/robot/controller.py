"""The simulated FANUC controller: frames, motion at the interpolation period, position
registers, DPM, digital I/O and alarms, named as on the pendant.

The controller believes its nominal model (the URDF) and its own user and tool frames; the
true arm (`engine.robot.truth.TrueArm`) decides where the tool really is. Joint values inside
are URDF values [rad]; `read_joints` returns FANUC angles.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import RP_PER_SIGMA, ControllerSpec, IoMap
from engine.errors import ControllerAlarm, DpmRefused, GeometryError, RobotError
from engine.geometry import apply_pose_error, check_transform, invert_transform
from engine.geometry.pose_error import _apply_pose_error
from engine.robot.dpm import DpmChannel
from engine.robot.joints import fanuc_to_urdf, urdf_to_fanuc
from engine.robot.model import ArmModel, IkFailure
from engine.robot.motion import JointPath, LinearPath

# MOTN-023 when the smallest singular value of the faceplate Jacobian falls below this
# [m/rad]: there a 1 mm/s TCP speed in the worst direction needs 0.5 rad/s at some joint, so
# any useful linear speed would exceed the joint speed limits (and IK loses accuracy).
SINGULARITY_LIMIT = 2e-3
JOINT_ACCEL_TIME = 0.25  # [s] to full speed in a joint move (FANUC ACC 100 order)
N_PLAN_SAMPLES = 16  # IK samples that check a linear path before it starts
# Below this the servo has caught up with its command [rad]: 1e-12 rad is a picometre at 1 m.
SERVO_AT_REST = 1e-12


@dataclass(frozen=True)
class PositionRegister:
    """PR[i]: a Cartesian pose ``T_U_T`` with the frame numbers it was written in."""

    T_U_T: NDArray[np.float64]
    uframe: int
    utool: int


@dataclass(frozen=True)
class JointRegister:
    """PR[i] in joint representation: FANUC joint angles J1..J6 [rad]."""

    joints: NDArray[np.float64]


def _number(n: object, lo: int, hi: int, what: str) -> None:
    """An integer register, frame or signal number in ``lo..hi``, or RobotError."""
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or not lo <= n <= hi:
        raise RobotError(f"{what} {n!r} invalid; allowed integers {lo}..{hi}")


def _pose(T: NDArray[np.float64], what: str) -> NDArray[np.float64]:
    """A finite rigid transform, or RobotError naming what is wrong (nothing reaches motion)."""
    try:
        return check_transform(T, what).copy()
    except GeometryError as exc:
        raise RobotError(str(exc)) from None


class _Inverse:
    """The inverse of a frame the controller holds, computed again only when the frame
    changes (the active tool and user frames are inverted at every period)."""

    def __init__(self) -> None:
        self._key = b""
        self._inverse = np.eye(4)

    def of(self, T: NDArray[np.float64]) -> NDArray[np.float64]:
        key = T.tobytes()
        if key != self._key:
            self._key, self._inverse = key, invert_transform(T)
        return self._inverse


def apply_offset(T_U_T: NDArray[np.float64], offset: NDArray[np.float64]) -> NDArray[np.float64]:
    """Apply an X, Y, Z, W, P, R offset in the user frame: translate in U, rotate about U's axes
    around the TCP, as DPM does. The W, P, R of the offset are the per-channel sums of the DPM
    increments, applied as one rotation Rz(R)·Ry(P)·Rx(W); for the small corrections DPM makes
    this equals composing the increments to second order."""
    return apply_pose_error(T_U_T, offset, np.eye(3))  # the paper's error, in U itself


def reach_problem(
    arm: ArmModel, T_B_T: NDArray[np.float64], T_F_T: NDArray[np.float64], q0: NDArray[np.float64]
) -> str | None:
    """Why the tool ``T_F_T`` cannot stand at ``T_B_T`` with the arm ``arm`` on the branch of
    URDF joint values ``q0`` (out of reach, a joint beyond its limit, a singularity), or None
    if it can. Nothing moves."""
    try:
        q = arm.ik(T_B_T @ invert_transform(T_F_T), q0)
    except IkFailure:
        return f"not reachable: TCP at {np.round(T_B_T[:3, 3] * 1e3, 3)} mm in World"
    j = urdf_to_fanuc(q)
    lower, upper = arm.lower, arm.upper
    for k in range(len(j)):
        if not lower[k] <= j[k] <= upper[k]:
            return (
                f"J{k + 1} would be at {np.degrees(j[k]):.3f} deg, allowed "
                f"{np.degrees(lower[k]):.3f} to {np.degrees(upper[k]):.3f} deg"
            )
    if arm.singularity_measure(q) < SINGULARITY_LIMIT:
        return "in a singularity"
    return None


class SimController:
    """One simulated controller with its arm.

    State invariant: ``_base_B_T`` is the commanded tool pose in World *without* the DPM
    offsets (the path's pose while moving, the held pose at rest); the command sent to the
    servos is that pose with ``dpm.total`` applied in the user frame. Every operation that
    could break it (changing frames, enabling DPM twice, ending tracking mid-motion, joint
    moves under DPM) is refused; an alarm ends DPM tracking and holds the robot where it is.

    Args:
        spec: Controller limits and timing from the cell file.
        nominal: The model the controller believes.
        q_start: Initial URDF joint values [rad].
        repeatability: ISO 9283 RP of the arm [m]; each FINE stop draws a new error of it.
        rng: Random generator for the per-stop errors.
    """

    def __init__(
        self,
        spec: ControllerSpec,
        nominal: ArmModel,
        q_start: NDArray[np.float64],
        repeatability: float,
        rng: np.random.Generator,
    ) -> None:
        self.spec = spec
        self.arm = nominal
        self.rng = rng
        self.sigma_stop = repeatability / RP_PER_SIGMA  # [m] per axis at the TCP
        self.alpha = 1.0 - np.exp(-spec.itp / spec.servo_tau) if spec.servo_tau > 0 else 1.0
        self.v_joint = nominal.velocity_limit * spec.joint_speed_fraction  # [rad/s]
        self.q_cmd = nominal.check_q(q_start).copy()  # URDF values [rad]
        self.q_servo = self.q_cmd.copy()  # motor side, what the encoders read
        self.stop_error = np.zeros(6)  # load-side error of the last FINE stop [rad]
        self.uframes: dict[int, NDArray[np.float64]] = {0: np.eye(4)}
        self.utools: dict[int, NDArray[np.float64]] = {0: np.eye(4)}
        self.uframe = 0
        self.utool = 0
        self.registers: dict[int, PositionRegister | JointRegister] = {}
        self.di: dict[int, bool] = {}
        self.do: dict[int, bool] = {}
        self.numeric_registers: dict[int, float] = {}  # R[i], read and written by the PC
        # $MCR.$GENOVERRIDE [%]: scales the speeds of the motions the PC commands over RMI.
        self.override = 100
        # Stream Motion (J519): STREAM_MOTN waits at IBGN start (called over RMI), and the
        # joint command comes from the PC's packets while `streaming`.
        self.stream_program = False
        self.streaming = False
        self.dpm = DpmChannel(spec.dpm)
        self.alarm: ControllerAlarm | None = None
        self._path: LinearPath | JointPath | None = None
        self._t_path = 0.0  # [s] into the path
        self._settle = 0.0  # [s] in position so far
        self._base_B_T = self._tool_in_world(self.q_cmd)
        self._servo_busy = False  # the servos still move toward q_cmd
        self._tp_tracking = False  # the TP program's DPM tracking is on
        self._step_limit = (self.v_joint * spec.itp).tolist()  # [rad] a joint in one period
        self._T_T_F = _Inverse()  # of the active tool frame
        self._T_U_B = _Inverse()  # of the active user frame
        # The TP program's watchdog on the PC's heartbeat: the DI's last state, and how long
        # it has not changed while tracking [s].
        self._beat = False
        self._silent = 0.0
        self._tp_latched = False  # held while tracking: waits for DI[start] to drop

    # -- frames -------------------------------------------------------------------------

    def set_user_frame(self, n: int, T_B_U: NDArray[np.float64]) -> None:
        """UFRAME[n] = ``T_B_U`` (1..9; 0 is World). Not the active frame while it is in use."""
        _number(n, 1, 9, "user frame number")
        if n == self.uframe and (self.moving or self.dpm.enabled):
            raise RobotError(f"UFRAME[{n}] is in use by the motion or DPM; change it at rest")
        self.uframes[n] = _pose(T_B_U, f"UFRAME[{n}]")

    def set_tool_frame(self, n: int, T_F_T: NDArray[np.float64]) -> None:
        """UTOOL[n] = ``T_F_T`` (1..10; 0 is the faceplate)."""
        _number(n, 1, 10, "tool frame number")
        if n == self.utool and (self.moving or self.dpm.enabled):
            raise RobotError(f"UTOOL[{n}] is in use by the motion or DPM; change it at rest")
        self.utools[n] = _pose(T_F_T, f"UTOOL[{n}]")
        if n == self.utool:
            self._base_B_T = self._tool_in_world(self.q_cmd)

    def select_frames(self, uframe: int, utool: int) -> None:
        """$MNUFRAMENUM / $MNUTOOLNUM: the active user and tool frames (at rest only)."""
        _number(uframe, 0, 9, "user frame number")
        _number(utool, 0, 10, "tool frame number")
        if uframe not in self.uframes or utool not in self.utools:
            raise RobotError(
                f"UFRAME[{uframe}] / UTOOL[{utool}] not defined; "
                f"defined: UF {sorted(self.uframes)}, UT {sorted(self.utools)}"
            )
        if self.moving or self.dpm.enabled:
            raise RobotError("frames can only be changed at rest, with DPM tracking ended")
        self.uframe, self.utool = uframe, utool
        self._base_B_T = self._tool_in_world(self.q_cmd)

    def load_model(self, arm: ArmModel) -> None:
        """Use another kinematic model of the same arm (a calibration's) from now on, at rest:
        the positions the controller reports and the moves it plans follow it."""
        if self.moving or self.dpm.enabled:
            raise RobotError("the model can only be changed at rest, with DPM tracking ended")
        if arm.model.nq != self.arm.model.nq:
            raise RobotError(f"model of {arm.model.nq} joints; this arm has {self.arm.model.nq}")
        self.arm = arm
        self._base_B_T = self._tool_in_world(self.q_cmd)

    # -- positions ----------------------------------------------------------------------

    def _tool_in_world(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """``T_B_T`` of the active tool with the joints at ``q``, by the nominal model."""
        return self.arm.fk(q).dot(self.utools[self.utool])  # ndarray.dot: the cheapest 4x4 product

    def _commanded_B_T(self, base_B_T: NDArray[np.float64]) -> NDArray[np.float64]:
        """The base pose with the DPM offsets applied in the active user frame."""
        if not (self.dpm.enabled and any(self.dpm.total.tolist())):
            return base_B_T
        T_B_U = self.uframes[self.uframe]
        T_U_T = self._T_U_B.of(T_B_U).dot(base_B_T)
        return T_B_U.dot(_apply_pose_error(T_U_T, self.dpm.total, None))  # apply_offset

    def current_pose(self) -> NDArray[np.float64]:
        """Current position ``T_U_T`` in the active frames, from the encoders and the nominal
        model (what the pendant shows)."""
        return self._T_U_B.of(self.uframes[self.uframe]) @ self._tool_in_world(self.q_servo)

    def joints_fanuc(self) -> NDArray[np.float64]:
        """Current joint angles J1..J6 in the FANUC convention [rad]."""
        return urdf_to_fanuc(self.q_servo)

    def write_register(
        self,
        i: int,
        T_U_T: NDArray[np.float64],
        uframe: int | None = None,
        utool: int | None = None,
    ) -> None:
        """PR[i] = ``T_U_T``, recorded with its frame numbers (default: the active ones; a
        frame need not be defined to be named, as on the pendant)."""
        _number(i, 1, 100, "PR number")
        uframe = self.uframe if uframe is None else uframe
        utool = self.utool if utool is None else utool
        _number(uframe, 0, 9, "user frame number")
        _number(utool, 0, 10, "tool frame number")
        self.registers[i] = PositionRegister(_pose(T_U_T, f"PR[{i}]"), uframe, utool)

    def write_register_joints(self, i: int, joints_fanuc: NDArray[np.float64]) -> None:
        """PR[i] = FANUC joint angles [rad] (joint representation); refused outside the
        joint limits, as the pendant refuses such a value."""
        _number(i, 1, 100, "PR number")
        j = self.arm.check_q(joints_fanuc).copy()
        if (k := self._beyond_limits(j.tolist())) is not None:
            lo, hi = np.degrees(self.arm.lower[k]), np.degrees(self.arm.upper[k])
            raise RobotError(
                f"PR[{i}]: J{k + 1} = {np.degrees(j[k]):.3f} deg is outside its limits, "
                f"allowed {lo:.3f} to {hi:.3f} deg"
            )
        self.registers[i] = JointRegister(j)

    def move_joint_to_register(self, i: int, speed_fraction: float) -> None:
        """``J PR[i] speed% FINE`` to a register in joint representation."""
        _number(i, 1, 100, "PR number")
        pr = self.registers.get(i)
        if not isinstance(pr, JointRegister):
            raise RobotError(
                f"PR[{i}] holds no joint representation; write it with joint angles first"
            )
        self.move_joint(fanuc_to_urdf(pr.joints), speed_fraction)

    # -- motion -------------------------------------------------------------------------

    @property
    def moving(self) -> bool:
        return self._path is not None

    @property
    def idle(self) -> bool:
        """At rest with nothing to do: no motion, no DPM offset pending, servos caught up, so
        an interpolation period changes nothing."""
        return (
            self._path is None
            and self.dpm.consumed
            and not self._servo_busy
            and not self._tp_waiting()
        )

    def _raise(self, code: str, message: str) -> None:
        """Raise an alarm: motion stops where the motors are, DPM tracking ends."""
        self.alarm = ControllerAlarm(code, message)
        self._path = None
        self.q_cmd = self.q_servo.copy()  # servo stop: hold where the motors are
        self.dpm.disable()
        self._tp_tracking = False  # the TP program is aborted with the alarm
        self.streaming = self.stream_program = False  # and STREAM_MOTN with it
        self.do[self.spec.io.do_ready] = False
        self._base_B_T = self._tool_in_world(self.q_cmd)
        raise self.alarm

    def _check_ready(self) -> None:
        if self.alarm is not None:
            raise ControllerAlarm(self.alarm.code, f"{self.alarm.message} (reset the alarm first)")
        if self._path is not None:
            raise RobotError("a motion is already in progress")
        if self.streaming:
            raise RobotError("Stream Motion commands the arm: end the stream first")

    def _beyond_limits(self, j: list[float]) -> int | None:
        """The first FANUC axis (0-based) of joint angles ``j`` [rad] outside its limits (the
        manuals' limits, which the URDFs carry, are in the FANUC convention: J3 from the
        horizontal), or None. Plain floats: this runs every period."""
        lower, upper = self.arm.lower.tolist(), self.arm.upper.tolist()
        for k in range(len(j)):
            if j[k] < lower[k] or j[k] > upper[k]:
                return k
        return None

    def _check_limits(self, q: NDArray[np.float64]) -> None:
        """MOTN-017 unless every FANUC joint angle of URDF values ``q`` is inside its limits."""
        j = q.tolist()
        j[2] -= j[1]  # urdf_to_fanuc, inline: this runs every period
        if (k := self._beyond_limits(j)) is not None:
            lo, hi = np.degrees(self.arm.lower[k]), np.degrees(self.arm.upper[k])
            self._raise(
                "MOTN-017",
                f"Limit error (G:1^A:{k + 1}): J{k + 1} = "
                f"{np.degrees(j[k]):.3f} deg, allowed {lo:.3f} to {hi:.3f} deg",
            )

    def _ik(self, T_B_T: NDArray[np.float64], q0: NDArray[np.float64]) -> NDArray[np.float64]:
        T_B_F = T_B_T.dot(self._T_T_F.of(self.utools[self.utool]))
        try:
            return self.arm.ik(T_B_F, q0)
        except IkFailure:
            mm = np.round(T_B_T[:3, 3] * 1e3, 3)
            self._raise("MOTN-018", f"Position not reachable: TCP at {mm} mm in World")
        raise AssertionError  # unreachable

    def pose_at_joints(self, joints_fanuc: NDArray[np.float64]) -> NDArray[np.float64]:
        """``T_U_T`` in the active frames with the arm at FANUC joint angles [rad] (nominal
        model), without moving."""
        q = fanuc_to_urdf(self.arm.check_q(joints_fanuc))
        return self._T_U_B.of(self.uframes[self.uframe]) @ self._tool_in_world(q)

    def reach_joints(self, T_U_T: NDArray[np.float64]) -> NDArray[np.float64]:
        """FANUC joint angles [rad] that put the active tool at ``T_U_T`` in the active user
        frame, on the arm's present branch (MOTN-018 if there are none)."""
        T_B_T = self.uframes[self.uframe] @ _pose(T_U_T, "pose to reach")
        return urdf_to_fanuc(self._ik(T_B_T, self.q_cmd))

    def check_reach(self, T_U_T: NDArray[np.float64]) -> str | None:
        """Whether the arm can stand at ``T_U_T`` in the active frames (KAREL's CHECK_EPOS):
        None if it can, else why not (out of reach, a joint beyond its limit, a singularity).
        No alarm is raised and nothing moves."""
        T_B_T = self.uframes[self.uframe] @ _pose(T_U_T, "pose to check")
        return reach_problem(self.arm, T_B_T, self.utools[self.utool], self.q_cmd)

    def move_linear(self, T_U_T: NDArray[np.float64], speed: float) -> None:
        """``L P[...] speed FINE`` to ``T_U_T`` in the active frames; speed in m/s.

        With DPM tracking active the offsets stay applied along the path (modal DPM).

        Raises:
            ControllerAlarm: MOTN-018 out of reach, MOTN-017 joint limit, MOTN-023
                singularity on the path. The robot does not move.
        """
        self._check_ready()
        T_U_T = _pose(T_U_T, "linear move target")
        if (
            isinstance(speed, bool)
            or not isinstance(speed, int | float | np.floating)
            or not np.isfinite(speed)
            or not 0 < speed <= self.spec.linear_speed
        ):
            raise RobotError(
                f"speed {speed!r} m/s invalid; allowed a number > 0 and "
                f"<= {self.spec.linear_speed} m/s ({self.spec.linear_speed * 1e3:g} mm/s)"
            )
        spec = self.spec
        path = LinearPath.plan(
            self._base_B_T,
            self.uframes[self.uframe] @ T_U_T,
            speed,
            spec.linear_accel,
            spec.rotation_speed,
            spec.rotation_accel,
        )
        # Check the path before moving: reach, joint limits, singularity, joint speeds.
        q = self.q_cmd.copy()
        s_grid = np.linspace(0.0, 1.0, N_PLAN_SAMPLES + 1)
        qs = [q]
        for s in s_grid[1:]:
            q = self._ik(self._commanded_B_T(path.pose_at(s)), q)
            self._check_limits(q)
            if self.arm.singularity_measure(q) < SINGULARITY_LIMIT:
                self._raise("MOTN-023", f"In singularity on the path at s = {s:.2f}")
            qs.append(q)
        if path.profile.duration > 0:
            # The largest dq/ds along the path times the profile's peak ds/dt: slow the whole
            # move down if a joint would exceed its speed (and again per period if needed).
            dj = urdf_to_fanuc(np.diff(np.array(qs), axis=0))  # FANUC axes' motions
            dj_ds = np.abs(dj) / np.diff(s_grid)[:, None]
            ratio = float((dj_ds.max(axis=0) * path.profile.v_peak / self.v_joint).max())
            if ratio > 1.0:
                path = path.with_profile(path.profile.scaled(1.0 / ratio))
        self._start(path)

    def _start(self, path: LinearPath | JointPath) -> None:
        self._servo_busy = True
        self.do[self.spec.io.do_done] = False
        self._path = path
        self._t_path = 0.0
        self._settle = 0.0

    def move_joint(self, q_target_urdf: NDArray[np.float64], speed_fraction: float = 1.0) -> None:
        """``J P[...] speed% FINE`` to URDF joint values [rad] (not under DPM tracking)."""
        self._check_ready()
        q1 = self.arm.check_q(q_target_urdf)
        if not 0 < speed_fraction <= 1:
            raise RobotError(f"joint speed {speed_fraction * 100}% out of range; allowed 0–100 %")
        if self.dpm.enabled:
            raise RobotError("joint motion refused: DPM tracking is active (Track End first)")
        self._check_limits(q1)
        # Joint interpolation in the FANUC axes, whose speeds the limits are for.
        self._start(
            JointPath.plan(
                urdf_to_fanuc(self.q_cmd),
                urdf_to_fanuc(q1),
                self.v_joint * speed_fraction,
                JOINT_ACCEL_TIME,
            )
        )

    def move_to_register(self, i: int, speed: float) -> None:
        """``L PR[i] speed FINE``; the register must be in the active frames, as on FANUC."""
        _number(i, 1, 100, "PR number")
        if i not in self.registers:
            raise RobotError(f"PR[{i}] is not written; written: {sorted(self.registers)}")
        pr = self.registers[i]
        if isinstance(pr, JointRegister):
            raise RobotError(f"PR[{i}] is in joint representation: move to it with a joint move")
        if (pr.uframe, pr.utool) != (self.uframe, self.utool):
            raise RobotError(
                f"PR[{i}] frame mismatch: written in UF{pr.uframe}/UT{pr.utool}, "
                f"active UF{self.uframe}/UT{self.utool}"
            )
        self.move_linear(pr.T_U_T, speed)

    # -- Stream Motion (J519) ----------------------------------------------------------

    def stream_begin(self) -> None:
        """STREAM_MOTN past IBGN start: from now on the PC's packets command the joints."""
        self._check_ready()
        if not self.stream_program:
            raise RobotError("Stream Motion refused: STREAM_MOTN is not waiting at IBGN start")
        if self.dpm.enabled:
            raise RobotError("Stream Motion refused: DPM tracking is active")
        self.streaming = True

    def stream_to(self, q_urdf: NDArray[np.float64]) -> None:
        """One interpolation period's command, URDF joint values [rad]: the servos follow
        it (MOTN-017 beyond a joint's limits)."""
        if not self.streaming:
            raise RobotError("no Stream Motion session commands the arm")
        q = self.arm.check_q(q_urdf)
        self._check_limits(q)
        self.q_cmd = q.copy()
        self._servo_busy = True

    def stream_end(self) -> None:
        """IBGN end: the stream stops commanding the arm, which stays where it was sent."""
        self.streaming = self.stream_program = False
        self._base_B_T = self._tool_in_world(self.q_cmd)

    def estop(self) -> None:
        """Emergency stop: motion stops at once, SRVO-001."""
        with contextlib.suppress(ControllerAlarm):
            self._raise("SRVO-001", "Operator panel E-stop")

    def raise_alarm(self, code: str, message: str) -> None:
        """An alarm from outside the PC's requests (a collision detected, a fence opened):
        motion stops at once and DPM tracking ends, as in `estop`; the next request sees it."""
        with contextlib.suppress(ControllerAlarm):
            self._raise(code, message)

    def hold(self) -> None:
        """HOLD from the PC (a controlled stop, no alarm): the motion in progress stops where
        the motors are, a DPM offset not yet applied is dropped and tracking ends, the TP
        program's handshake is answered no more (DO ready off) and it starts again only once
        DI[start] has dropped (its last line waits for it). Nothing moves afterwards."""
        self._tp_latched = self._tp_tracking or self._tp_latched
        self._path = None
        self.q_cmd = self.q_servo.copy()
        self.dpm.disable()
        self._tp_tracking = False
        self.streaming = self.stream_program = False
        self.do[self.spec.io.do_ready] = False
        self._base_B_T = self._tool_in_world(self.q_cmd)

    def reset(self) -> None:
        """RESET: clear the alarm (the cause must be gone)."""
        self.alarm = None

    # -- the interpolation period ---------------------------------------------------------

    def _tp_program(self) -> None:
        """The TP program of DPC with DPM (the paper's Figure 11a): DI[start] starts tracking
        and answers DO[ready]; DI[finish] ends it at rest (offsets consumed), DO[ready] off."""
        io = self.spec.io
        if self.alarm is not None:
            return
        if self._tp_tracking and self._heartbeat_lost(io):
            self.hold()  # the PC fell silent: tracking ends where the arm is
            return
        start = self.di.get(io.di_start, False)
        if self._tp_latched:  # held while tracking: wait for DI[start] to drop first
            self._tp_latched = start
            return
        if not self._tp_tracking and start and not self.moving:
            if not self.di.get(io.di_finish, False):
                if not self.dpm.enabled:  # already tracking (enabled directly): just report it
                    self.dpm_enable()
                self._tp_tracking = True
                self._beat, self._silent = self.di.get(io.di_heartbeat, False), 0.0
                self.do[io.do_ready] = True
        elif (
            self._tp_tracking
            and self.di.get(io.di_finish, False)
            and not self.moving
            and self.dpm.consumed
        ):
            self.dpm_disable()
            self._tp_tracking = False
            self.do[io.do_ready] = False

    def _heartbeat_lost(self, io: IoMap) -> bool:
        """The TP program's watchdog: DI[heartbeat] unchanged for the timeout while
        tracking (counted in periods, those skipped at rest included: `rest`)."""
        beat = self.di.get(io.di_heartbeat, False)
        if beat != self._beat:
            self._beat, self._silent = beat, 0.0
            return False
        self._silent += self.spec.itp
        return self._silent >= self.spec.heartbeat_timeout

    def rest(self, periods: int) -> None:
        """``periods`` interpolation periods went by at rest (skipped: nothing moved); the
        watchdog counts them."""
        if self._tp_tracking:
            self._silent += periods * self.spec.itp

    def _tp_waiting(self) -> bool:
        """The TP program would act at the next period."""
        io = self.spec.io
        start, finish = self.di.get(io.di_start, False), self.di.get(io.di_finish, False)
        if self._tp_tracking and (
            finish
            or self.di.get(io.di_heartbeat, False) != self._beat
            or self._silent + self.spec.itp >= self.spec.heartbeat_timeout
        ):
            return True  # tracking ends, the heartbeat is seen, or the watchdog runs out
        if self._tp_latched:
            return not start  # DI[start] dropped: the program goes back to waiting
        return not self._tp_tracking and start and not finish

    def step(self) -> None:
        """Advance one interpolation period."""
        if self._tp_tracking or self.di:
            self._tp_program()
        if self.alarm is None:
            try:
                self._interpolate()
            except ControllerAlarm:  # recorded in self.alarm; motion stopped
                pass
        if self._servo_busy:
            gap = self.q_cmd - self.q_servo
            if self.alpha >= 1.0 or max(map(abs, gap.tolist())) < SERVO_AT_REST:
                self.q_servo = self.q_cmd.copy()
                self._servo_busy = False
            else:
                self.q_servo += self.alpha * gap
        if self._path is not None and self._t_path >= self._path.profile.duration:
            if max(map(abs, (self.q_cmd - self.q_servo).tolist())) < self.spec.inpos_tolerance:
                self._settle += self.spec.itp
                if self._settle >= self.spec.settle_time - 1e-12:
                    self._finish()

    def _interpolate(self) -> None:
        path = self._path
        step = self.dpm.consume()
        if path is None and step is None:
            return
        self._servo_busy = True
        itp = self.spec.itp
        if isinstance(path, JointPath):  # never under DPM (refused); planned in FANUC angles
            self._t_path += itp
            self.q_cmd = fanuc_to_urdf(path.q(self._t_path))
            return
        # Cartesian: the path's pose (or the held pose) with the DPM offsets.
        t0 = self._t_path
        t = t0 if path is None else min(t0 + itp, path.profile.duration)
        q, base = self._cartesian_q(path, t)
        ratio = self._speed_ratio(q)
        if ratio > 1.0:
            # A joint would exceed its speed (DPM offsets, or between the planning samples):
            # take a shorter step along the path and only part of the DPM increment, the rest
            # staying pending for the next periods.
            if path is not None:
                t = t0 + (t - t0) / ratio
            if step is not None:
                self.dpm.give_back(step * (1.0 - 1.0 / ratio))
            q, base = self._cartesian_q(path, t)
            ratio = self._speed_ratio(q)
            if ratio > 1.05:
                self._raise(
                    "MOTN-023",
                    f"In singularity: a joint would move at {ratio:.1f} times its speed limit",
                )
        # A planned path was checked at its samples; a DPM offset can take the arm anywhere.
        if step is not None and (sigma := self.arm.singularity_measure(q)) < SINGULARITY_LIMIT:
            self._raise(
                "MOTN-023", f"In singularity (smallest Jacobian singular value {sigma:.1e} m/rad)"
            )
        self._check_limits(q)
        self._t_path = t
        self._base_B_T = base
        self.q_cmd = q

    def _cartesian_q(
        self, path: LinearPath | None, t: float
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The joint values of the path's pose at ``t`` (or of the held pose) with the DPM
        offsets, and that pose without them."""
        base = self._base_B_T if path is None else path.pose(t)
        return self._ik(self._commanded_B_T(base), self.q_cmd), base

    def _speed_ratio(self, q: NDArray[np.float64]) -> float:
        """Largest joint speed of a step from ``q_cmd`` to ``q``, as a fraction of its limit
        (FANUC axes: J3's motor turns with J3 − J2 of the URDF)."""
        dj = (q - self.q_cmd).tolist()
        dj[2] -= dj[1]  # urdf_to_fanuc of a difference, inline: this runs every period
        return max(abs(d) / lim for d, lim in zip(dj, self._step_limit, strict=True))

    def _finish(self) -> None:
        if isinstance(self._path, JointPath):  # the base pose follows joint motion at its end
            self._base_B_T = self._tool_in_world(self.q_cmd)
        self._path = None
        self.do[self.spec.io.do_done] = True
        self.stop_error = self._draw_stop_error()

    def _draw_stop_error(self) -> NDArray[np.float64]:
        """Joint error that moves the TCP by an isotropic normal error of σ per axis.

        Position only (the orientation part of repeatability is not modelled); drawn at each
        FINE stop and kept until the next one, on the load side (the encoders do not see it).
        """
        if self.sigma_stop <= 0:
            return np.zeros(6)
        J = self.arm.jacobian(self.q_servo)
        r = self.arm.fk(self.q_servo)[:3, :3] @ self.utools[self.utool][:3, 3]
        J_tcp = J.copy()
        J_tcp[:3] -= np.cross(r, J[3:].T).T  # v_tcp = v_F + ω × r
        dx = np.concatenate([self.rng.normal(0.0, self.sigma_stop, 3), np.zeros(3)])
        return np.linalg.solve(J_tcp, dx)

    # -- DPM ------------------------------------------------------------------------------

    def dpm_enable(self) -> None:
        """``Track DPM[n]``: start tracking (at rest or on a linear move)."""
        if self.alarm is not None:
            raise DpmRefused(f"DPM refused: alarm {self.alarm.code} active (reset it first)")
        if self.dpm.enabled:
            raise DpmRefused("DPM tracking is already active")
        if isinstance(self._path, JointPath):
            raise DpmRefused("DPM refused during a joint move: DPM works in Cartesian space")
        self.dpm.enable()

    def dpm_write(self, offset: NDArray[np.float64]) -> None:
        """Write an incremental offset (X, Y, Z [m], W, P, R [rad], in the user frame)."""
        if self.alarm is not None:
            raise DpmRefused(f"DPM offset refused: alarm {self.alarm.code} active")
        self.dpm.write(offset)

    def dpm_disable(self) -> None:
        """``Track End`` at rest: the robot stays where the offsets took it."""
        if not self.dpm.enabled:
            return
        if self.moving:
            raise DpmRefused("Track End refused during motion: end tracking at rest")
        self._base_B_T = self._commanded_B_T(self._base_B_T)
        self.dpm.disable()
