"""Geometry of the cell: transforms, FANUC WPR, the paper's pose error, registration, probing."""

from __future__ import annotations

from engine.geometry.pose_error import apply_pose_error, desired_tool_pose, pose_error
from engine.geometry.probing import (
    Fit321,
    PivotResult,
    fit_321,
    frame_from_321,
    frame_from_three_points,
    tcp_from_pivot,
)
from engine.geometry.registration import (
    MaskedFit,
    Registration,
    register,
    register_masked,
    tre_factor,
)
from engine.geometry.transforms import (
    check_transform,
    exp_so3,
    invert_transform,
    log_so3,
    make_transform,
    matrix_to_wpr,
    pose_from_xyzwpr,
    pose_from_xyzwpr_mmdeg,
    rot_x,
    rot_y,
    rot_z,
    rotation_angle,
    wpr_to_matrix,
    xyzwpr_from_pose,
    xyzwpr_mmdeg_from_pose,
)

__all__ = [
    "Fit321",
    "MaskedFit",
    "PivotResult",
    "Registration",
    "apply_pose_error",
    "check_transform",
    "desired_tool_pose",
    "exp_so3",
    "fit_321",
    "frame_from_321",
    "frame_from_three_points",
    "invert_transform",
    "log_so3",
    "make_transform",
    "matrix_to_wpr",
    "pose_error",
    "pose_from_xyzwpr",
    "pose_from_xyzwpr_mmdeg",
    "register",
    "register_masked",
    "rot_x",
    "rot_y",
    "rot_z",
    "rotation_angle",
    "tcp_from_pivot",
    "tre_factor",
    "wpr_to_matrix",
    "xyzwpr_from_pose",
    "xyzwpr_mmdeg_from_pose",
]
