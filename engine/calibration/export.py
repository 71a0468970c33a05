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

from engine.calibration.chain import _J0, _T0, N_JOINTS, ChainGeometry
from engine.calibration.identify import Calibrated
from engine.geometry import invert_transform
from engine.robot.model import ArmModel

Array = NDArray[np.float64]


def _rz(a: float) -> Array:
    c, s = np.cos(a), np.sin(a)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def chain_frames_at_zero(calibrated: Calibrated) -> Array:
    """(6, 4, 4) the chain's frames X_i at q = 0 in the measuring frame, after each joint's
    θ and d (the frame that carries link i)."""
    x = calibrated.params
    q = np.zeros((1, N_JOINTS))
    _, per_joint = calibrated.chain.frames(x, q, np.zeros((1, N_JOINTS)))
    out = np.empty((N_JOINTS, 4, 4))
    for i, (_X, _Y, Z) in enumerate(per_joint):
        theta, d = x[_J0 + 6 * i + 3], x[_J0 + 6 * i + 4]
        out[i] = (
            Z[0]
            @ _rz(theta)
            @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, d], [0, 0, 0, 1]], dtype=float)
        )
    return out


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
