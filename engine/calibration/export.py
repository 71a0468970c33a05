"""A calibrated chain as a controller model: the pinocchio arm whose joint placements are the
identified ones, with its World frame placed in the measuring frame, so that the controller's
own forward and inverse kinematics use the calibration.

The chain's frame i and the URDF's joint frame i share joint i's axis; at zero they differ by
a constant ``K_i`` (the nominal arm gives it), which the calibrated arm keeps. The chain's
World (``B'``) is put where joint 1's frame would be in B if it were nominal:
``T_C_B' = X_1 · (X_1^nom)⁻¹``. Compliances are not carried over (a FANUC controller does not
compensate the sag); the tool point's rotation about J6, which position measurements cannot
see, stays nominal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from engine.calibration.chain import _T0, N_JOINTS, ChainGeometry
from engine.calibration.identify import Calibrated
from engine.geometry import invert_transform
from engine.robot.model import ArmModel

Array = NDArray[np.float64]


def chain_frames_at_zero(calibrated: Calibrated) -> Array:
    """(6, 4, 4) the chain's frames X_1 … X_6 at q = 0 in the measuring frame (each after its
    joint's θ and d: the frame that carries link i)."""
    zero = np.zeros((1, N_JOINTS))
    X6, per_joint = calibrated.chain.frames(calibrated.params, zero, zero)
    # Each joint's first frame is the previous joint's X: X_1 … X_5, then X_6.
    return np.array([X[0] for X, _, _ in per_joint[1:]] + [X6[0]])


def _joint_frames_B(arm: ArmModel) -> Array:
    """(6, 4, 4) the URDF's joint frames in B at q = 0."""
    pin.forwardKinematics(arm.model, arm.data, pin.neutral(arm.model))
    return np.array([arm.T_B_root @ arm.data.oMi[j].homogeneous for j in range(1, N_JOINTS + 1)])


@dataclass(frozen=True)
class ControllerModel:
    """What a controller needs of a calibration.

    Attributes:
        arm: The calibrated arm (World B').
        T_C_B: Where B' is in the measuring frame.
        p_F: The measured point in the faceplate F of the calibrated arm [m].
    """

    arm: ArmModel
    T_C_B: Array
    p_F: Array

    def tool_frame(self, T_F_T: Array, p_T: Array) -> Array:
        """``T_F_T`` (its rotation kept) moved so that the point ``p_T`` (in T: the
        calibration's point) is where the calibration puts it in F."""
        out = np.array(T_F_T, dtype=np.float64)
        out[:3, 3] = self.p_F - out[:3, :3] @ p_T
        return out


def controller_model(
    nominal_arm: ArmModel, nominal: ChainGeometry, calibrated: Calibrated
) -> ControllerModel:
    """The calibrated arm for the controller (see the module's docstring)."""
    X_nom = nominal.X  # in B
    J_nom = _joint_frames_B(nominal_arm)
    K = np.array([invert_transform(X_nom[i]) @ J_nom[i] for i in range(N_JOINTS)])
    X_cal = chain_frames_at_zero(calibrated)  # in C
    T_C_B = X_cal[0] @ invert_transform(X_nom[0])
    T_B_C = invert_transform(T_C_B)
    J_cal_B = np.array([T_B_C @ X_cal[i] @ K[i] for i in range(N_JOINTS)])
    model = pin.Model(nominal_arm.model)
    J_root = [nominal_arm.T_root_B @ J for J in J_cal_B]  # pinocchio works in the root
    parent = np.eye(4)
    for j in range(1, N_JOINTS + 1):
        model.jointPlacements[j] = pin.SE3(invert_transform(parent) @ J_root[j - 1])
        parent = J_root[j - 1]
    arm = nominal_arm.with_model(model)
    # The point: in the chain's frame 6, then in the faceplate (F's placement on joint 6 is
    # nominal).
    M_6_F = model.frames[model.getFrameId("tool0")].placement.homogeneous
    p6 = np.append(calibrated.params[_T0:], 1.0)
    p_J6 = invert_transform(K[5]) @ p6  # chain frame 6 = J6 frame · K6⁻¹ at zero
    p_F = (invert_transform(M_6_F) @ p_J6)[:3]
    return ControllerModel(arm, T_C_B, np.asarray(p_F))
