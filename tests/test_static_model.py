"""The estimate of a model at rest: rotation averaged, position per frame, reset on a move."""

from __future__ import annotations

import numpy as np
import pytest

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


def test_noise_of_a_distant_workpiece_is_not_taken_for_moves() -> None:
    # The M-20iA cell's workpiece, 2.8 m from the tracker: about 0.03° a frame on each axis,
    # with tails past 0.1°. A fixed 0.1° threshold restarted the average every few frames.
    rng = np.random.default_rng(2)
    f = StaticModelFilter(CENTROID)
    for _ in range(300):
        about_centroid = make_transform(np.eye(3), CENTROID)
        wobble = make_transform(exp_so3(rng.normal(0, np.radians(0.03), 3)), np.zeros(3))
        f.update(TRUE @ about_centroid @ wobble @ np.linalg.inv(about_centroid))
    assert f.frames == 300
    # The average is as good as 300 frames allow, and says so.
    avg = f.average()
    assert rotation_angle(avg.R @ TRUE[:3, :3].T) < 3 * avg.sem
    assert avg.sem == pytest.approx(np.radians(0.03) * np.sqrt(3 / 300), rel=0.15)


def test_a_reference_is_held_until_the_mean_disagrees() -> None:
    rng = np.random.default_rng(3)
    first = StaticModelFilter(CENTROID)
    for _ in range(300):
        first.update(_frame(rng, TRUE, np.zeros(3)))
    reference = first.average()
    # The same workpiece: the reference's rotation is the estimate, exactly.
    f = StaticModelFilter(CENTROID, reference=reference)
    for _ in range(50):
        est = f.update(_frame(rng, TRUE, np.zeros(3)))
    assert f.holds_reference and f.rotation_sem() == 0.0
    np.testing.assert_array_equal(est[:3, :3], reference.R)
    # Nudged by 0.03°, one frame's RMS deviation: no single frame shows it (a move is 5 RMS
    # away), the mean does, and the filter lets go of the reference for its own average.
    nudged = TRUE @ pose_from_xyzwpr_mmdeg([0, 0, 0, 0.03, 0, 0])
    f = StaticModelFilter(CENTROID, reference=reference)
    for _ in range(100):
        est = f.update(_frame(rng, nudged, np.zeros(3)))
    assert not f.holds_reference and f.frames == 100  # no single frame looked like a move
    assert rotation_angle(est[:3, :3] @ nudged[:3, :3].T) < np.radians(0.01)
    assert f.rotation_sem() > 0
