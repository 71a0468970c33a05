"""Pose averaging: the mean that equation 5 is not, where equation 5 breaks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from engine.errors import InputError
from engine.filters import average_poses, average_rotation, rms_value
from engine.geometry import (
    matrix_to_wpr,
    pose_from_xyzwpr_mmdeg,
    rot_z,
    rotation_angle,
    xyzwpr_from_pose,
)


def test_symmetric_rotations_average_to_the_middle() -> None:
    R0 = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    mean = average_rotation([rot_z(0.1) @ R0, rot_z(-0.1) @ R0])
    assert rotation_angle(mean @ R0.T) < 1e-12


def test_agrees_with_scipy_mean_for_a_tight_cluster() -> None:
    rng = np.random.default_rng(3)
    base = Rotation.from_rotvec([1.0, 0.4, -0.7])
    cluster = [base * Rotation.from_rotvec(rng.normal(0, 1e-3, 3)) for _ in range(50)]
    ours = average_rotation([r.as_matrix() for r in cluster])
    theirs = Rotation.concatenate(cluster).mean().as_matrix()
    assert rotation_angle(ours @ theirs.T) < 1e-8


def test_where_equation_5_breaks_the_average_does_not() -> None:
    # W at 179.95° and -179.95°: the same orientation within 0.1°.
    a = pose_from_xyzwpr_mmdeg([500, 0.02, 300, 179.95, 10, 20])
    b = pose_from_xyzwpr_mmdeg([500, -0.02, 300, -179.95, 10, 20])
    mean = average_poses([a, b])
    w, _, _ = matrix_to_wpr(mean[:3, :3])
    assert abs(abs(np.degrees(w)) - 180.0) < 1e-9
    assert mean[1, 3] == pytest.approx(0.0, abs=1e-15)
    V = rms_value(np.array([xyzwpr_from_pose(a), xyzwpr_from_pose(b)]))
    assert abs(V[1]) == pytest.approx(0.02e-3)  # y: RMS of ±0.02 mm is 0.02 mm, not 0
    assert abs(np.degrees(V[3])) < 180.0  # and W comes out as ±179.95, a sign at random


def test_bad_input() -> None:
    with pytest.raises(InputError, match=r"\(N, 4, 4\)"):
        average_poses(np.eye(4))
    with pytest.raises(InputError, match="finite"):
        average_rotation(np.full((2, 3, 3), np.nan))
