"""The DPM channel: per-period and per-path limits hold; refusals when they must."""

from __future__ import annotations

import numpy as np
import pytest

from engine.cell.description import DpmLimits
from engine.errors import DpmRefused
from engine.robot.dpm import DpmChannel

LIMITS = DpmLimits(
    max_per_path_pos=2e-3, max_per_path_rot=0.01, max_per_itp_pos=0.1e-3, max_per_itp_rot=0.001
)


def test_refused_when_disabled() -> None:
    with pytest.raises(DpmRefused, match="not enabled"):
        DpmChannel(LIMITS).write(np.zeros(6))


def test_refused_before_consumed() -> None:
    ch = DpmChannel(LIMITS)
    ch.enable()
    ch.write([0.3e-3, 0, 0, 0, 0, 0])
    ch.consume()
    with pytest.raises(DpmRefused, match="not consumed"):
        ch.write([0.1e-3, 0, 0, 0, 0, 0])
    ch.consume()
    ch.consume()
    assert ch.consumed
    ch.write([0.1e-3, 0, 0, 0, 0, 0])  # accepted now


@pytest.mark.parametrize("bad", [[np.nan, 0, 0, 0, 0, 0], [0, 0, 0], [0, 0, np.inf, 0, 0, 0]])
def test_bad_offsets_refused(bad: list) -> None:
    ch = DpmChannel(LIMITS)
    ch.enable()
    with pytest.raises(DpmRefused, match="6 finite numbers"):
        ch.write(bad)
    assert ch.consumed and not ch.total.any()


def test_limits_never_exceeded() -> None:
    rng = np.random.default_rng(4)
    ch = DpmChannel(LIMITS)
    ch.enable()
    per_itp = np.array([LIMITS.max_per_itp_pos] * 3 + [LIMITS.max_per_itp_rot] * 3)
    per_path = np.array([LIMITS.max_per_path_pos] * 3 + [LIMITS.max_per_path_rot] * 3)
    requested = np.zeros(6)
    for _ in range(400):
        if ch.consumed:
            d = rng.normal(0, 1, 6) * per_itp * 5
            ch.write(d)
            requested += d
        step = ch.consume()
        if step is not None:
            assert np.all(np.abs(step) <= per_itp * (1 + 1e-12))
        assert np.all(np.abs(ch.total) <= per_path * (1 + 1e-12))
    assert ch.clamped  # a random walk of 400 writes reaches the path limit


def test_increment_applied_in_full_over_periods() -> None:
    ch = DpmChannel(LIMITS)
    ch.enable()
    ch.write([0.35e-3, -0.05e-3, 0, 0.0025, 0, 0])
    steps = []
    while (s := ch.consume()) is not None:
        steps.append(s)
    assert len(steps) == 4  # ceil(0.35 / 0.1) periods for X, ceil(2.5 / 1) for W
    np.testing.assert_allclose(ch.total, [0.35e-3, -0.05e-3, 0, 0.0025, 0, 0], atol=1e-15)


def test_disable_returns_total_and_resets() -> None:
    ch = DpmChannel(LIMITS)
    ch.enable()
    ch.write([0.05e-3, 0, 0, 0, 0, 0])
    ch.consume()
    total = ch.disable()
    assert total[0] == pytest.approx(0.05e-3)
    assert not ch.enabled and not ch.total.any()
