"""The simulated cell: one clock driving the controller at its interpolation period and the
tracker at its frame rate, over the true robot, tool, workpiece and frames.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import CellSpec, load_cell
from engine.errors import SimError
from engine.geometry import check_transform, exp_so3, make_transform
from engine.robot.controller import SimController
from engine.robot.joints import fanuc_to_urdf
from engine.robot.model import ArmModel
from engine.robot.trical import TriCal
from engine.robot.truth import TrueArm
from engine.sim.clock import SimClock
from engine.tracker.ctrack import OccluderGeometry, SimTracker
from engine.tracker.frame import TrackerFrame
from engine.tracker.visibility import Occluders

FRAME_QUEUE = 256  # delivered frames kept for readers (about 9 s at 29 Hz)


def perturb(
    T: NDArray[np.float64], sigma_pos: float, sigma_rot: float, rng: np.random.Generator
) -> NDArray[np.float64]:
    """``T`` moved by a random translation and rotation (σ per axis), in its own frame."""
    return T @ make_transform(exp_so3(rng.normal(0, sigma_rot, 3)), rng.normal(0, sigma_pos, 3))


class SimCell:
    """Everything of one simulated cell, advanced by `advance_to`.

    Args:
        spec: The cell description, or a cell name / file path.
        seed: Seeds the run: per-stop errors and tracker noise. Same seed, same run.
        robot_seed: Seeds the robot's kinematic and frame errors (default: the cell file's).
        realtime: Pace the clock to the wall clock (HMI); otherwise as fast as possible.
    """

    def __init__(
        self,
        spec: CellSpec | str,
        *,
        seed: int = 0,
        robot_seed: int | None = None,
        realtime: bool = False,
    ) -> None:
        for name, value in (("seed", seed), ("robot_seed", robot_seed)):
            if value is not None and (
                isinstance(value, bool) or not isinstance(value, int) or value < 0
            ):
                raise SimError(f"{name} must be a non-negative integer, got {value!r}")
        self.spec = spec if isinstance(spec, CellSpec) else load_cell(spec)
        spec = self.spec
        self.seed = seed
        errors = spec.errors if robot_seed is None else replace(spec.errors, seed=robot_seed)
        rng_stop, rng_noise = np.random.default_rng(seed).spawn(2)
        self.nominal = ArmModel(spec.urdf)
        self.true_arm = TrueArm(self.nominal, errors, spec.payload_mass, spec.payload_com_F)
        self.controller = SimController(
            spec.controller,
            self.nominal,
            fanuc_to_urdf(spec.home_joints),
            spec.repeatability,
            rng_stop,
        )
        # The frames as they truly are, and as the controller holds them (taught with errors).
        rng_frames = np.random.default_rng([errors.seed, 1])
        self.T_F_T_true = spec.tool.T_F_T.copy()
        self.T_B_U_true = spec.T_B_U.copy()
        self.controller.set_tool_frame(
            1, perturb(self.T_F_T_true, errors.tool_frame_pos, errors.tool_frame_rot, rng_frames)
        )
        self.controller.set_user_frame(
            1, perturb(self.T_B_U_true, errors.user_frame_pos, errors.user_frame_rot, rng_frames)
        )
        self.controller.select_frames(1, 1)
        self.T_B_W = spec.workpiece.T_B_W.copy()  # true workpiece pose; may be moved
        self.tracker = SimTracker(spec.tracker, spec.models, rng_noise)
        self.occluder_geometry = OccluderGeometry(self.nominal.primitives, self.nominal.link_index)
        self._posed_key = b""  # the true joint values `_posed` was computed at
        self._posed: tuple[NDArray[np.float64], Occluders]
        self.trical = TriCal(self.T_B_U_true[:3, :3])
        self.clock = SimClock(realtime=realtime)
        self.tracking = True  # compute tracker frames (off: controller only)
        self._ticks = 0
        self._exposures = 0
        self._in_flight: deque[TrackerFrame] = deque()
        self.frames: deque[TrackerFrame] = deque(maxlen=FRAME_QUEUE)
        self.n_delivered = 0  # frames delivered so far; the queue holds the last FRAME_QUEUE

    # -- ground truth -------------------------------------------------------------------

    @property
    def now(self) -> float:
        return self.clock.now

    def _q_true(self) -> NDArray[np.float64]:
        return self.controller.q_servo + self.controller.stop_error

    def true_joint_values(self) -> NDArray[np.float64]:
        """The URDF joint values the links really take (offsets, stop error, compliance)."""
        return self.true_arm.effective_q(self._q_true())

    def true_tool_pose(self) -> NDArray[np.float64]:
        """Where the tool really is: ``T_B_T`` from the true arm and the true tool."""
        return self.true_arm.fk(self._q_true()) @ self.T_F_T_true

    def true_model_poses(
        self, T_B_T: NDArray[np.float64] | None = None
    ) -> dict[str, NDArray[np.float64]]:
        """True pose in World of each model's frame (``T_B_T``: the true tool, if known)."""
        if T_B_T is None:
            T_B_T = self.true_tool_pose()
        return self.spec.model_poses(T_B_T, self.T_B_W)

    def move_workpiece(self, T_B_W: NDArray[np.float64]) -> None:
        """Put the cube in a new configuration (an operator moves it)."""
        self.T_B_W = check_transform(T_B_W, "workpiece pose T_B_W").copy()

    def trical_read(self) -> NDArray[np.float64]:
        """TriCal readings [m] of the true TCP (zero it first with `trical_zero`)."""
        return self.trical.read(self.true_tool_pose()[:3, 3])

    def trical_zero(self) -> None:
        self.trical.zero(self.true_tool_pose()[:3, 3])

    # -- time ---------------------------------------------------------------------------

    def _posed_arm(self) -> tuple[NDArray[np.float64], Occluders]:
        """The true faceplate ``T_B_F`` and the links posed in C as occluders, computed again
        only when the true joint values change (an arm at rest is posed once)."""
        q = self._q_true()
        key = q.tobytes()
        if key != self._posed_key:
            poses = self.true_arm.link_poses(q)  # links, then the faceplate
            self._posed = poses[-1], self.occluder_geometry.posed(poses, self.tracker.T_C_B)
            self._posed_key = key
        return self._posed

    def _expose(self, t: float) -> TrackerFrame:
        T_B_F, occluders = self._posed_arm()
        T_B_T = T_B_F.dot(self.T_F_T_true)  # ndarray.dot: cheaper than @ for one 4x4 product
        return self.tracker.measure(self._exposures, t, self.true_model_poses(T_B_T), occluders)

    def advance_to(self, t: float) -> None:
        """Run the controller and the tracker up to time ``t`` [s]."""
        if not math.isfinite(t):
            raise SimError(f"simulation time must be finite, got {t}")
        itp = self.spec.controller.itp
        period = self.tracker.period
        while True:
            t_itp = (self._ticks + 1) * itp
            t_exp = self._exposures * period if self.tracking else np.inf
            t_next = min(t_itp, t_exp)
            if self._in_flight and self._in_flight[0].t_delivery <= t_next:
                t_next = self._in_flight[0].t_delivery
                if t_next > t:
                    break
                self.clock.advance_to(t_next)
                self.frames.append(self._in_flight.popleft())
                self.n_delivered += 1
                continue
            if t_next > t:
                break
            self.clock.advance_to(t_next)
            if t_itp <= t_exp:
                if self.controller.idle:
                    # Periods of a controller at rest change nothing: skip to the last one
                    # before the next exposure, delivery or ``t`` (exact, and cheap).
                    t_stop = min(
                        t_exp, t, self._in_flight[0].t_delivery if self._in_flight else np.inf
                    )
                    ticks = max(self._ticks + 1, int(t_stop / itp + 1e-9))
                    self.controller.rest(ticks - self._ticks)
                    self._ticks = ticks
                else:
                    self.controller.step()
                    self._ticks += 1
            else:
                self._in_flight.append(self._expose(t_exp))
                self._exposures += 1
        self.clock.advance_to(t)

    def advance(self, dt: float) -> None:
        self.advance_to(self.clock.now + dt)

    def set_tracking(self, on: bool) -> None:
        """Turn tracker frames on or off; when on again, exposures resume on the 29 Hz grid."""
        if on and not self.tracking:
            self._exposures = max(
                self._exposures, int(np.ceil(self.clock.now / self.tracker.period))
            )
        self.tracking = on
