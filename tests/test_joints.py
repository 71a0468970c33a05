"""FANUC ⇄ URDF joint conversion, checked with the robots.md test vectors through the model."""

from __future__ import annotations

import numpy as np
import pytest

from engine.errors import RobotError
from engine.geometry import xyzwpr_mmdeg_from_pose
from engine.robot.joints import fanuc_to_urdf, urdf_to_fanuc
from engine.robot.model import ArmModel

# robots.md: FANUC J1..J6 (deg) -> faceplate tool0 in World: X, Y, Z (mm), W, P, R (deg).
VECTORS = [
    ("lrmate", [0, 0, 0, 0, 0, 0], [475, 0, 375], None),
    ("lrmate", [0, 0, 0, 0, -90, 0], [395, 0, 295], [180, 0, 0]),
    ("lrmate", [30, 20, -10, 40, -50, 60], [494.501, 240.014, 245.039], [137.981, 21.855, 99.615]),
    ("m20ia", [0, 0, 0, 0, 0, 0], [1085, 0, 1040], None),
    ("m20ia", [0, 0, 0, 0, -90, 0], [985, 0, 940], [180, 0, 0]),
]


def test_coupling_by_hand() -> None:
    assert fanuc_to_urdf([1, 2, 3, 4, 5, 6]).tolist() == [1, 2, 5, 4, 5, 6]
    assert urdf_to_fanuc([1, 2, 5, 4, 5, 6]).tolist() == [1, 2, 3, 4, 5, 6]


def test_round_trip() -> None:
    q = np.random.default_rng(3).uniform(-3, 3, (50, 6))
    for row in q:
        np.testing.assert_allclose(urdf_to_fanuc(fanuc_to_urdf(row)), row, atol=1e-15)


def test_wrong_length_refused() -> None:
    with pytest.raises(RobotError, match="6 joint values"):
        fanuc_to_urdf([0, 0, 0])


@pytest.mark.parametrize(("robot", "joints", "xyz", "wpr"), VECTORS)
def test_robots_md_vectors(
    robot: str, joints: list, xyz: list, wpr: list | None, lrmate: ArmModel, m20ia: ArmModel
) -> None:
    arm = lrmate if robot == "lrmate" else m20ia
    T = arm.fk(fanuc_to_urdf(np.radians(joints)))
    v = xyzwpr_mmdeg_from_pose(T)
    np.testing.assert_allclose(v[:3], xyz, atol=1e-3)
    expected = [180, -90, 0] if wpr is None else wpr  # P = -90°: the singularity, R = 0
    wrapped = (v[3:] - np.array(expected) + 180.0) % 360.0 - 180.0  # ±180° are one angle
    np.testing.assert_allclose(wrapped, 0.0, atol=1e-3)
