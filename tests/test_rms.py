"""The paper's RMS filter (equation 5): the published formula, and where it breaks."""

from __future__ import annotations

import numpy as np
import pytest

from engine.errors import InputError
from engine.filters import rms_value


def test_hand_computed() -> None:
    V = np.array([[3.0, -1.0], [4.0, -7.0]])
    np.testing.assert_allclose(rms_value(V), [np.sqrt(12.5), -5.0])


def test_equals_the_mean_far_from_zero() -> None:
    rng = np.random.default_rng(2)
    V = 500.0 + rng.normal(0, 0.02, (10, 6))
    np.testing.assert_allclose(rms_value(V), V.mean(axis=0), atol=1e-6)


def test_breaks_near_zero() -> None:
    # A component that is really 0 with ±0.02 noise: the mean is ~0, the RMS is ~σ.
    rng = np.random.default_rng(3)
    V = rng.normal(0, 0.02, (10, 1))
    assert abs(V.mean()) < 0.02
    assert abs(rms_value(V)[0]) == pytest.approx(np.sqrt(np.mean(V**2)))
    assert abs(rms_value(V)[0]) > 2 * abs(V.mean())


def test_breaks_at_the_angle_wrap() -> None:
    # W near ±180°: samples 179.9 and −179.9 are 0.2° apart, the RMS says ±179.9.
    V = np.array([[179.9], [-179.9]])
    assert abs(abs(rms_value(V)[0]) - 179.9) < 1e-9
    # but the true mean direction is 180°: the sign follows the last sample, not the data.
    assert rms_value(V)[0] < 0 and rms_value(V[::-1])[0] > 0


def test_bad_input() -> None:
    with pytest.raises(InputError, match="N, K"):
        rms_value(np.zeros(3))
    with pytest.raises(InputError, match="finite"):
        rms_value(np.full((10, 6), np.nan))
