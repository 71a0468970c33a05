"""FANUC joint angles versus URDF joint values: the J2/J3 coupling, in one place.

FANUC measures J3 from the horizontal, so the controller's J3 is coupled with J2:
``j3_urdf = J3_fanuc + J2_fanuc``. The other joints are equal. An operator sees FANUC
angles; pinocchio and yourdfpy see URDF values. Both sides of these functions are in the
same unit (radians inside the engine; the functions are linear, so degrees work too).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from engine.errors import RobotError

N_JOINTS = 6


def _as_joints(values: ArrayLike, what: str) -> NDArray[np.float64]:
    q = np.array(values, dtype=np.float64)
    if q.ndim == 0 or q.shape[-1] != N_JOINTS:
        raise RobotError(f"{what}: expected {N_JOINTS} joint values, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise RobotError(f"{what} must be finite, got {q.tolist()}")
    return q


def fanuc_to_urdf(joints_fanuc: ArrayLike) -> NDArray[np.float64]:
    """Convert FANUC joint angles J1..J6 to URDF joint values (same unit; also rates and
    differences, and arrays of shape (..., 6))."""
    q = _as_joints(joints_fanuc, "FANUC joint angles")
    q[..., 2] += q[..., 1]
    return q


def urdf_to_fanuc(q_urdf: ArrayLike) -> NDArray[np.float64]:
    """Convert URDF joint values to FANUC joint angles J1..J6 (same unit; also rates and
    differences, and arrays of shape (..., 6))."""
    j = _as_joints(q_urdf, "URDF joint values")
    j[..., 2] -= j[..., 1]
    return j
