"""Streaming pose filters: block RMS (the paper) and the sliding average."""

from __future__ import annotations

import numpy as np
import pytest

from engine.errors import InputError
from engine.filters import BlockRms, SlidingAverage, average_poses, rms_value
from engine.geometry import exp_so3, make_transform, pose_from_xyzwpr, xyzwpr_from_pose

TRUE = pose_from_xyzwpr([0.5, -0.2, 2.2, 0.3, 0.9, 1.9])


def _noisy(rng: np.random.Generator, n: int, sigma: float = 20e-6) -> list[np.ndarray]:
    return [
        TRUE @ make_transform(exp_so3(rng.normal(0, 1e-4, 3)), rng.normal(0, sigma, 3))
        for _ in range(n)
    ]


def test_block_rms_is_equation_5_per_block() -> None:
    poses = _noisy(np.random.default_rng(1), 25)
    f = BlockRms(10)
    out = [f.update(T) for T in poses]
    assert [i for i, o in enumerate(out) if o is not None] == [9, 19]
    expected = rms_value(np.array([xyzwpr_from_pose(T) for T in poses[10:20]]))
    np.testing.assert_allclose(xyzwpr_from_pose(out[19]), expected, atol=1e-12)


def test_sliding_average_every_frame() -> None:
    poses = _noisy(np.random.default_rng(2), 15)
    f = SlidingAverage(5)
    out = [f.update(T) for T in poses]
    assert all(o is None for o in out[:4]) and all(o is not None for o in out[4:])
    np.testing.assert_allclose(out[-1], average_poses(np.array(poses[-5:])), atol=1e-15)
    f.reset()
    assert f.update(poses[0]) is None


def test_averaging_reduces_noise_by_root_n() -> None:
    rng = np.random.default_rng(3)
    f = SlidingAverage(16)
    errors = []
    for T in _noisy(rng, 4000):
        est = f.update(T)
        if est is not None:
            errors.append(est[:3, 3] - TRUE[:3, 3])
    raw = 20e-6
    sd = np.std(np.array(errors)[::16], axis=0)  # independent windows
    np.testing.assert_allclose(sd, raw / 4, rtol=0.15)


@pytest.mark.parametrize("n", [0, -3, 2.5, True])
def test_length_must_be_a_positive_integer(n: object) -> None:
    with pytest.raises(InputError, match="filter length"):
        BlockRms(n)  # type: ignore[arg-type]
    with pytest.raises(InputError, match="filter length"):
        SlidingAverage(n)  # type: ignore[arg-type]
