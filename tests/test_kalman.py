"""The correction-aware Kalman filter: averaging at rest, corrections in flight accounted for."""

from __future__ import annotations

import numpy as np
import pytest

from engine.errors import InputError
from engine.filters.kalman import CorrectionAwareKalman

SIGMA = np.array([20e-6] * 3 + [2.6e-4] * 3)


def _filter(**kw: float) -> CorrectionAwareKalman:
    return CorrectionAwareKalman(
        SIGMA, np.zeros(6), delay=kw.get("delay", 0.01), tau=kw.get("tau", 0.05)
    )


def test_at_rest_it_is_the_running_mean() -> None:
    rng = np.random.default_rng(0)
    truth = np.array([1e-3, -2e-3, 0.5e-3, 1e-3, 0.0, -1e-3])
    kf = _filter()
    zs = truth + rng.normal(0, 1, (50, 6)) * SIGMA
    for k, z in enumerate(zs):
        x = kf.measure(k / 29, z)
    np.testing.assert_allclose(x, zs.mean(axis=0), rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(kf.sigma, SIGMA / np.sqrt(50), rtol=1e-9)


def test_a_correction_in_flight_is_not_counted_twice() -> None:
    # The true error is 5 mm; a 5 mm correction is commanded at t = 0.1 s. A frame exposed
    # before the arm moves still shows 5 mm: the estimate must stay at 0, not go to -5 mm.
    kf = _filter(delay=0.02, tau=0.05)
    e = np.array([5e-3, 0, 0, 0, 0, 0])
    kf.measure(0.0, e)
    kf.command(0.1, e)
    x = kf.measure(0.11, e)  # exposed during the dead time
    np.testing.assert_allclose(x[0], 0.0, atol=1e-9)
    # Later, the arm has moved as modelled: the measurement shows what is left.
    lag = 0.3 - 0.1 - 0.02
    x = kf.measure(0.3, e * np.exp(-lag / 0.05))
    np.testing.assert_allclose(x[0], 0.0, atol=1e-9)
    assert not kf.settled(0.2) and kf.settled(0.1 + 0.02 + 4.7 * 0.05)


def test_a_correction_makes_it_less_certain() -> None:
    kf = _filter()
    for k in range(20):
        kf.measure(k / 29, np.zeros(6))
    before = kf.sigma.copy()
    kf.command(1.0, np.array([1e-3, 0, 0, 0, 0, 0]))
    assert kf.sigma[0] > before[0] and kf.sigma[1] == pytest.approx(before[1])


def test_bad_parameters() -> None:
    with pytest.raises(InputError, match="noise"):
        CorrectionAwareKalman(np.zeros(6), np.zeros(6), 0.01, 0.05)
    with pytest.raises(InputError, match="tau"):
        CorrectionAwareKalman(SIGMA, np.zeros(6), 0.01, 0.0)
