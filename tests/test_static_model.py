"""The estimate of a model at rest: rotation averaged, position per frame, reset on a move."""

from __future__ import annotations

import numpy as np

from engine.filters.static_model import StaticModelFilter
from engine.geometry import exp_so3, make_transform, pose_from_xyzwpr_mmdeg, rotation_angle

TRUE = pose_from_xyzwpr_mmdeg([400, -50, 2300, -160, 50, 110])
CENTROID = np.array([0.05, 0.05, -0.05])


def _frame(rng: np.random.Generator, T: np.ndarray, drift: np.ndarray) -> np.ndarray:
    """A registration-like measurement: rotation noise about the targets' centroid (where the
    fit is most precise), a little position noise there, and the frame's common drift."""
    about_centroid = make_transform(np.eye(3), CENTROID)
    wobble = make_transform(exp_so3(rng.normal(0, 3e-4, 3)), rng.normal(0, 1e-6, 3))
    noisy = T @ about_centroid @ wobble @ np.linalg.inv(about_centroid)
    noisy[:3, 3] += drift
    return noisy


def test_rotation_averages_and_the_drift_still_shows() -> None:
    rng = np.random.default_rng(0)
    f = StaticModelFilter(CENTROID)
    for _ in range(200):
        est = f.update(_frame(rng, TRUE, np.zeros(3)))
    assert rotation_angle(est[:3, :3] @ TRUE[:3, :3].T) < 3 * 3e-4 / np.sqrt(200) * 2
    drift = np.array([8e-6, -5e-6, 9e-6])
    est = f.update(_frame(rng, TRUE, drift))
    # The common drift of this frame passes into the position (so it cancels against the tool).
    c_est = est[:3, :3] @ CENTROID + est[:3, 3]
    c_true = TRUE[:3, :3] @ CENTROID + TRUE[:3, 3]
    assert np.linalg.norm(c_est - c_true - drift) < 5e-6


def test_a_moved_model_starts_again() -> None:
    rng = np.random.default_rng(1)
    f = StaticModelFilter(CENTROID)
    for _ in range(20):
        f.update(_frame(rng, TRUE, np.zeros(3)))
    moved = TRUE @ pose_from_xyzwpr_mmdeg([2, 0, 0, 0, 0, 1])
    est = f.update(_frame(rng, moved, np.zeros(3)))
    assert f.frames == 1
    assert rotation_angle(est[:3, :3] @ moved[:3, :3].T) < 2e-3
