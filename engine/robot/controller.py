"""The simulated FANUC controller: frames, motion at the interpolation period, position
registers, DPM, digital I/O and alarms, named as on the pendant.

The controller believes its nominal model (the URDF) and its own user and tool frames; the
true arm (`engine.robot.truth.TrueArm`) decides where the tool really is. Joint values inside
are URDF values [rad]; `read_joints` returns FANUC angles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import ControllerSpec
from engine.errors import ControllerAlarm, GeometryError, RobotError
from engine.geometry import check_transform, invert_transform, wpr_to_matrix
from engine.robot.dpm import DpmChannel
from engine.robot.joints import urdf_to_fanuc
from engine.robot.model import ArmModel, IkFailure
from engine.robot.motion import JointPath, LinearPath

# ISO 9283 RP = mean + 3·sd of the distances to the barycentre; for an isotropic 3-D normal
# error of σ per axis the distance is Maxwell distributed: mean 1.596σ, sd 0.673σ.
RP_PER_SIGMA = 2 * np.sqrt(2 / np.pi) + 3 * np.sqrt(3 - 8 / np.pi)
SINGULARITY_LIMIT = 2e-3  # smallest Jacobian singular value [m/rad] before MOTN-023
JOINT_ACCEL_TIME = 0.25  # [s] to full joint speed in a joint move
N_PLAN_SAMPLES = 16  # IK samples that check a linear path before it starts


@dataclass(frozen=True)
class PositionRegister:
    """PR[i]: a Cartesian pose ``T_U_T`` with the frame numbers it was written in."""

    T_U_T: NDArray[np.float64]
    uframe: int
    utool: int


def _pose(T: NDArray[np.float64], what: str) -> NDArray[np.float64]:
    """A finite rigid transform, or RobotError naming what is wrong (nothing reaches motion)."""
    try:
        return check_transform(T, what).copy()
    except GeometryError as exc:
        raise RobotError(str(exc)) from None


def apply_offset(T_U_T: NDArray[np.float64], offset: NDArray[np.float64]) -> NDArray[np.float64]:
    """Apply an X, Y, Z, W, P, R offset in the user frame: translate in U, rotate about U's axes
    around the TCP (as DPM does)."""
    out = T_U_T.copy()
    out[:3, 3] += offset[:3]
    out[:3, :3] = wpr_to_matrix(*offset[3:]) @ T_U_T[:3, :3]
    return out


class SimController:
    """One simulated controller with its arm.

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
        self.v_joint = nominal.velocity_limit * spec.joint_speed_fraction
        self.time = 0.0
        self.q_cmd = nominal.check_q(q_start).copy()
        self.q_servo = self.q_cmd.copy()  # motor side, what the encoders read
        self.stop_error = np.zeros(6)  # load-side error of the last FINE stop [rad]
        self.uframes: dict[int, NDArray[np.float64]] = {0: np.eye(4)}
        self.utools: dict[int, NDArray[np.float64]] = {0: np.eye(4)}
        self.uframe = 0
        self.utool = 0
        self.registers: dict[int, PositionRegister] = {}
        self.di: dict[int, bool] = {}
        self.do: dict[int, bool] = {}
        self.dpm = DpmChannel(spec.dpm)
        self.alarm: ControllerAlarm | None = None
        self._path: LinearPath | JointPath | None = None
        self._t_path = 0.0
        self._settle = 0.0
        self._hold_B_T = self._current_B_T(self.q_cmd)  # pose held when not moving

    # -- frames -------------------------------------------------------------------------

    def set_user_frame(self, n: int, T_B_U: NDArray[np.float64]) -> None:
        """UFRAME[n] = ``T_B_U`` (1..9; 0 is World)."""
        if not 1 <= n <= 9:
            raise RobotError(f"user frame number {n} out of range; allowed 1..9")
        self.uframes[n] = _pose(T_B_U, f"UFRAME[{n}]")

    def set_tool_frame(self, n: int, T_F_T: NDArray[np.float64]) -> None:
        """UTOOL[n] = ``T_F_T`` (1..10; 0 is the faceplate)."""
        if not 1 <= n <= 10:
            raise RobotError(f"tool frame number {n} out of range; allowed 1..10")
        self.utools[n] = _pose(T_F_T, f"UTOOL[{n}]")

    def select_frames(self, uframe: int, utool: int) -> None:
        """$MNUFRAMENUM / $MNUTOOLNUM: the active user and tool frames."""
        if uframe not in self.uframes or utool not in self.utools:
            raise RobotError(
                f"UFRAME[{uframe}] / UTOOL[{utool}] not defined; "
                f"defined: UF {sorted(self.uframes)}, UT {sorted(self.utools)}"
            )
        self.uframe, self.utool = uframe, utool
        self._hold_B_T = self._current_B_T(self.q_cmd)

    # -- positions ----------------------------------------------------------------------

    def _current_B_T(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.arm.fk(q) @ self.utools[self.utool]

    def current_pose(self) -> NDArray[np.float64]:
        """Current position ``T_U_T`` in the active frames, from the encoders and the nominal
        model (what the pendant shows)."""
        return invert_transform(self.uframes[self.uframe]) @ self._current_B_T(self.q_servo)

    def joints_fanuc(self) -> NDArray[np.float64]:
        """Current joint angles J1..J6 in the FANUC convention [rad]."""
        return urdf_to_fanuc(self.q_servo)

    def write_register(self, i: int, T_U_T: NDArray[np.float64]) -> None:
        """PR[i] = ``T_U_T`` in the active frames."""
        if not 1 <= i <= 100:
            raise RobotError(f"PR[{i}]: register number out of range; allowed 1..100")
        self.registers[i] = PositionRegister(_pose(T_U_T, f"PR[{i}]"), self.uframe, self.utool)

    # -- motion -------------------------------------------------------------------------

    @property
    def moving(self) -> bool:
        return self._path is not None

    def _raise(self, code: str, message: str) -> None:
        self.alarm = ControllerAlarm(code, message)
        self._path = None
        self.q_cmd = self.q_servo.copy()  # servo stop: hold where the motors are
        self._hold_B_T = self._current_B_T(self.q_cmd)
        raise self.alarm

    def _check_ready(self) -> None:
        if self.alarm is not None:
            raise ControllerAlarm(self.alarm.code, f"{self.alarm.message} (reset the alarm first)")
        if self._path is not None:
            raise RobotError("a motion is already in progress")

    def _check_limits(self, q: NDArray[np.float64]) -> None:
        bad = np.flatnonzero((q < self.arm.lower) | (q > self.arm.upper))
        if bad.size:
            j = int(bad[0])
            lo, hi = np.degrees(self.arm.lower[j]), np.degrees(self.arm.upper[j])
            where = "URDF J3 (= FANUC J3 + J2)" if j == 2 else f"J{j + 1}"
            self._raise(
                "MOTN-017",
                f"Limit error (G:1^A:{j + 1}): {where} = "
                f"{np.degrees(q[j]):.3f} deg, allowed {lo:.3f} to {hi:.3f} deg",
            )

    def _ik(self, T_B_T: NDArray[np.float64], q0: NDArray[np.float64]) -> NDArray[np.float64]:
        T_B_F = T_B_T @ invert_transform(self.utools[self.utool])
        try:
            return self.arm.ik(T_B_F, q0)
        except IkFailure:
            self._raise(
                "MOTN-018", f"Position not reachable: TCP {np.round(T_B_T[:3, 3] * 1e3, 3)} mm"
            )
        raise AssertionError  # unreachable

    def move_linear(self, T_U_T: NDArray[np.float64], speed: float) -> None:
        """``L P[...] speed FINE`` to ``T_U_T`` in the active frames; speed in m/s.

        Raises:
            ControllerAlarm: MOTN-018 out of reach, MOTN-017 joint limit, MOTN-023
                singularity on the path. The robot does not move.
        """
        self._check_ready()
        T_U_T = _pose(T_U_T, "linear move target")
        if not np.isfinite(speed) or not 0 < speed <= self.spec.linear_speed:
            raise RobotError(
                f"speed {speed * 1e3} mm/s out of range; allowed > 0 and "
                f"<= {self.spec.linear_speed * 1e3} mm/s"
            )
        target_B_T = self.uframes[self.uframe] @ T_U_T
        path = LinearPath.plan(
            self._hold_B_T,
            target_B_T,
            speed,
            self.spec.linear_accel,
            self.spec.rotation_speed,
            self.spec.rotation_accel,
        )
        # Check the path before moving: reach, joint limits, singularity, joint speeds.
        q = self.q_cmd.copy()
        s_grid = np.linspace(0.0, 1.0, N_PLAN_SAMPLES + 1)
        qs = []
        for s in s_grid[1:]:
            q = self._ik(path.pose_at(s), q)
            self._check_limits(q)
            if self.arm.singularity_measure(q) < SINGULARITY_LIMIT:
                self._raise("MOTN-023", f"In singularity on the path at s = {s:.2f}")
            qs.append(q)
        self._start(path, np.array(qs), s_grid)

    def _start(
        self,
        path: LinearPath | JointPath,
        qs: NDArray[np.float64] | None = None,
        s_grid: NDArray[np.float64] | None = None,
    ) -> None:
        if (
            isinstance(path, LinearPath)
            and qs is not None
            and s_grid is not None
            and path.profile.duration > 0
        ):
            # Joint speed: the largest dq/ds along the path times the profile's peak ds/dt.
            dq_ds = np.abs(np.diff(np.vstack([self.q_cmd, qs]), axis=0)) / np.diff(s_grid)[:, None]
            ratio = float(np.max(dq_ds.max(axis=0) * path.profile.v_peak / self.v_joint))
            if ratio > 1.0:
                path = path.with_profile(path.profile.scaled(1.0 / ratio))
        self.do[self.spec.io.do_done] = False
        self._path = path
        self._t_path = 0.0
        self._settle = 0.0

    def move_joint(self, q_target_urdf: NDArray[np.float64], speed_fraction: float = 1.0) -> None:
        """``J P[...] speed% FINE`` to URDF joint values [rad]."""
        self._check_ready()
        q1 = self.arm.check_q(q_target_urdf)
        if not 0 < speed_fraction <= 1:
            raise RobotError(f"joint speed {speed_fraction * 100}% out of range; allowed 0–100 %")
        self._check_limits(q1)
        self._start(
            JointPath.plan(
                self.q_cmd.copy(), q1.copy(), self.v_joint * speed_fraction, JOINT_ACCEL_TIME
            )
        )

    def move_to_register(self, i: int, speed: float) -> None:
        """``L PR[i] speed FINE`` in the frames the register was written in."""
        if i not in self.registers:
            raise RobotError(f"PR[{i}] is not written; written: {sorted(self.registers)}")
        pr = self.registers[i]
        if (pr.uframe, pr.utool) != (self.uframe, self.utool):
            self.select_frames(pr.uframe, pr.utool)
        self.move_linear(pr.T_U_T, speed)

    def estop(self) -> None:
        """Emergency stop: motion stops at once, SRVO-001."""
        try:
            self._raise("SRVO-001", "Operator panel E-stop")
        except ControllerAlarm:
            pass

    def reset(self) -> None:
        """RESET: clear the alarm (the cause must be gone)."""
        self.alarm = None

    # -- the interpolation period ---------------------------------------------------------

    def step(self) -> None:
        """Advance one interpolation period."""
        self.time += self.spec.itp
        if self.alarm is None:
            try:
                self._interpolate()
            except ControllerAlarm:
                pass  # recorded in self.alarm; motion stopped
        if self.alpha >= 1.0:
            self.q_servo = self.q_cmd.copy()
        else:
            self.q_servo += self.alpha * (self.q_cmd - self.q_servo)
        if self._path is not None and self._t_path >= self._path.profile.duration:
            if np.max(np.abs(self.q_cmd - self.q_servo)) < self.spec.inpos_tolerance:
                self._settle += self.spec.itp
                if self._settle >= self.spec.settle_time - 1e-12:
                    self._finish()

    def _interpolate(self) -> None:
        path = self._path
        step = self.dpm.consume()
        if path is None and step is None:
            return
        if isinstance(path, JointPath):
            self._t_path += self.spec.itp
            self.q_cmd = path.q(self._t_path)
            self._hold_B_T = self._current_B_T(self.q_cmd)
            return
        if path is not None:
            self._t_path += self.spec.itp
            self._hold_B_T = path.pose(self._t_path)
        T_B_T = self._hold_B_T
        if self.dpm.enabled and self.dpm.total.any():
            T_B_U = self.uframes[self.uframe]
            T_U_T = invert_transform(T_B_U) @ T_B_T
            T_B_T = T_B_U @ apply_offset(T_U_T, self.dpm.total)
        q = self._ik(T_B_T, self.q_cmd)
        self._check_limits(q)
        self.q_cmd = q

    def _finish(self) -> None:
        self._path = None
        self.do[self.spec.io.do_done] = True
        self.stop_error = self._draw_stop_error()

    def _draw_stop_error(self) -> NDArray[np.float64]:
        """Joint error that moves the TCP by an isotropic normal error of σ per axis."""
        if self.sigma_stop <= 0:
            return np.zeros(6)
        J = self.arm.jacobian(self.q_servo)
        r = self.arm.fk(self.q_servo)[:3, :3] @ self.utools[self.utool][:3, 3]
        J_tcp = J.copy()
        J_tcp[:3] -= np.cross(r, J[3:].T).T  # v_tcp = v_F + ω × r
        dx = np.concatenate([self.rng.normal(0.0, self.sigma_stop, 3), np.zeros(3)])
        return np.linalg.solve(J_tcp, dx)

    def dpm_enable(self) -> None:
        self.dpm.enable()

    def dpm_disable(self) -> None:
        """End tracking; the robot stays where the offsets took it."""
        if self.dpm.enabled and self.dpm.total.any():
            T_B_U = self.uframes[self.uframe]
            T_U_T = invert_transform(T_B_U) @ self._hold_B_T
            self._hold_B_T = T_B_U @ apply_offset(T_U_T, self.dpm.total)
        self.dpm.disable()
