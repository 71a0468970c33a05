"""Trapezoidal profiles and paths, against hand-computed times and distances."""

from __future__ import annotations

import numpy as np
import pytest

from engine.geometry import exp_so3, pose_from_xyzwpr_mmdeg, rotation_angle
from engine.robot.motion import JointPath, LinearPath, Trapezoid


def test_trapezoid_by_hand() -> None:
    # 1 m at 0.5 m/s and 1 m/s²: 0.5 s up, 0.5 s down (0.25 m), 1.5 s cruise: 2.5 s.
    p = Trapezoid.plan(1.0, 0.5, 1.0)
    assert p.duration == pytest.approx(2.5)
    assert p.fraction(0.5) == pytest.approx(0.125)
    assert p.fraction(1.25) == pytest.approx(0.5)
    assert p.fraction(2.5) == 1.0 and p.fraction(-1.0) == 0.0


def test_triangle_by_hand() -> None:
    # 0.1 m at up to 1 m/s with 1 m/s²: never cruises; peak √(0.1) m/s, 2·√0.1 s.
    p = Trapezoid.plan(0.1, 1.0, 1.0)
    assert p.v_peak == pytest.approx(np.sqrt(0.1))
    assert p.duration == pytest.approx(2 * np.sqrt(0.1))
    assert p.fraction(p.duration / 2) == pytest.approx(0.5)


def test_fraction_is_monotonic_and_speed_limited() -> None:
    p = Trapezoid.plan(0.3, 0.2, 0.8)
    t = np.linspace(0, p.duration, 2001)
    s = np.array([p.fraction(x) for x in t])
    assert np.all(np.diff(s) >= 0)
    speed = np.diff(s) * p.length / np.diff(t)
    assert speed.max() <= 0.2 * (1 + 1e-9)


def test_scaled_stretches_time() -> None:
    p = Trapezoid.plan(1.0, 0.5, 1.0)
    q = p.scaled(0.5)
    assert q.duration == pytest.approx(2 * p.duration)
    assert q.fraction(q.duration * 0.3) == pytest.approx(p.fraction(p.duration * 0.3))


def test_linear_path_is_straight_and_ends_on_target() -> None:
    T0 = pose_from_xyzwpr_mmdeg([400, 0, 300, 180, 0, 0])
    T1 = pose_from_xyzwpr_mmdeg([450, 40, 250, 170, 5, 20])
    path = LinearPath.plan(T0, T1, 0.1, 0.5, np.radians(30), np.radians(90))
    np.testing.assert_allclose(path.pose(path.profile.duration), T1, atol=1e-12)
    a, b = T0[:3, 3], T1[:3, 3]
    u = (b - a) / np.linalg.norm(b - a)
    for t in np.linspace(0, path.profile.duration, 50):
        p = path.pose(t)[:3, 3] - a
        assert np.linalg.norm(p - (p @ u) * u) < 1e-12  # on the line


def test_linear_path_pose_is_the_interpolation_formula() -> None:
    """``p0 + s (p1 − p0)`` and ``exp(s · rotvec) R0`` bit for bit, on the planned and on a
    slowed profile (the path keeps what every period needs)."""
    T0 = pose_from_xyzwpr_mmdeg([400, 0, 300, 180, 0, 0])
    T1 = pose_from_xyzwpr_mmdeg([450, 40, 250, 170, 5, 20])
    path = LinearPath.plan(T0, T1, 0.1, 0.5, np.radians(30), np.radians(90))
    for p in (path, path.with_profile(path.profile.scaled(0.5))):
        for s in np.linspace(0.0, 1.0, 11):
            T = p.pose_at(float(s))
            np.testing.assert_array_equal(T[:3, 3], T0[:3, 3] + s * (T1[:3, 3] - T0[:3, 3]))
            np.testing.assert_array_equal(T[:3, :3], exp_so3(s * p.rotvec) @ T0[:3, :3])
            np.testing.assert_array_equal(T[3], [0.0, 0.0, 0.0, 1.0])


def test_rotation_can_lead() -> None:
    T0 = pose_from_xyzwpr_mmdeg([400, 0, 300, 180, 0, 0])
    T1 = pose_from_xyzwpr_mmdeg([400, 0, 300.1, 180, 0, 90])  # 0.1 mm but 90°
    path = LinearPath.plan(T0, T1, 1.0, 4.0, np.radians(45), np.radians(90))
    # 90° at 45°/s with 90°/s²: 0.5 s up and down, 1.5 s cruise.
    assert path.profile.duration == pytest.approx(2.5)
    mid = path.pose(path.profile.duration / 2)
    assert rotation_angle(mid[:3, :3] @ T0[:3, :3].T) == pytest.approx(np.pi / 4)


def test_joint_path_synchronised() -> None:
    q0 = np.zeros(6)
    q1 = np.array([1.0, 0.5, 0, 0, 0, -0.2])
    v = np.full(6, 2.0)
    path = JointPath.plan(q0, q1, v, 0.25)
    # Lead joint: 1 rad at 2 rad/s, accel 8 rad/s² -> 0.25 s ramps, 0.5 + 0.25 s: 0.75 s.
    assert path.profile.duration == pytest.approx(0.75)
    np.testing.assert_allclose(path.q(0.375), q0 + 0.5 * (q1 - q0))
