"""How much noisier a pose from a subset of its targets is: identities, and the simulation."""

from __future__ import annotations

import numpy as np

from engine.dpc.target_set import noise_ratio
from engine.geometry import register

RNG = np.random.default_rng(4)
RING = np.array(
    [
        [np.cos(a) * 0.12, np.sin(a) * 0.12, -0.07 + 0.01 * np.sin(3 * a)]
        for a in np.arange(8) * 0.75
    ]
)  # eight targets around a tool, the TCP at the origin


def test_every_target_seen_is_the_reference() -> None:
    full = np.arange(8)
    assert noise_ratio(RING, full, full, np.zeros(3)) == 1.0


def test_half_the_targets_is_at_least_root_two_noisier() -> None:
    # Fitzpatrick: the 1/N part alone makes four of eight √2 times noisier.
    ratio = noise_ratio(RING, np.arange(8), np.arange(4), np.zeros(3))
    assert ratio >= np.sqrt(2.0) - 1e-12


def test_the_ratio_bounds_the_registrations_own_scatter() -> None:
    # Monte Carlo of the fit itself: isotropic target noise, the TCP's position and the
    # rotation from all eight targets and from four; the measured growth of the worse of the
    # two is within 15 % of the ratio (seeded, 2000 draws each).
    full, seen = np.arange(8), np.array([0, 1, 2, 4])
    sigma = 30e-6

    def scatter(idx: np.ndarray) -> tuple[float, float]:
        pos, rot = [], []
        for _ in range(2000):
            fit = register(RING[idx], RING[idx] + RNG.normal(0.0, sigma, (len(idx), 3)))
            T = np.asarray(fit.T_meas_model)
            pos.append(T[:3, 3])
            rot.append([T[2, 1], T[0, 2], T[1, 0]])  # small angles
        return float(np.std(pos, axis=0).max()), float(np.std(rot, axis=0).max())

    (p8, r8), (p4, r4) = scatter(full), scatter(seen)
    measured = max(p4 / p8, r4 / r8)
    assert abs(measured / noise_ratio(RING, full, seen, np.zeros(3)) - 1.0) < 0.15
