"""The runner's frame guards: liveness, freshness, finiteness, frozen content, outliers."""

from __future__ import annotations

import numpy as np
import pytest

from engine.dpc.guards import (
    FROZEN_LIMIT,
    INITIAL_NOISE,
    INVALID_LIMIT,
    JUMP_CONFIRM,
    NOT_LIVE_LIMIT,
    OUTLIER_LIMIT,
    OUTLIER_SIGMAS,
    Check,
    FrameGuard,
    StreamEnded,
)
from engine.tracker.frame import ModelMeasurement, TrackerFrame

RATE = 29.0
NAMES = ("tool", "workpiece")


def _frame(k: int, T: np.ndarray | None = None, *, t: float | None = None) -> TrackerFrame:
    """Frame k at 29 Hz, its tool at ``T`` (a noisy identity by default)."""
    rng = np.random.default_rng(k)
    if T is None:
        T = np.eye(4)
        T[:3, 3] = rng.normal(0, 1e-5, 3)
    t_exp = k / RATE if t is None else t
    models = {
        name: ModelMeasurement(name, T.copy(), 0.0, np.zeros(4, np.int8), np.zeros((4, 3)), None)
        for name in NAMES
    }
    return TrackerFrame(k, t_exp, t_exp + 0.03, models)


def test_a_live_stream_passes() -> None:
    g = FrameGuard(RATE)
    for k in range(1, 50):
        f = _frame(k)
        assert g.live(f, f.t_delivery) is Check.ACCEPT
        assert g.content(f, NAMES) is Check.ACCEPT
    assert g.counts.as_record() == dict.fromkeys(g.counts.as_record(), 0)


def test_repeated_frames_end_the_cycle_as_stale() -> None:
    g = FrameGuard(RATE)
    f = _frame(1)
    g.live(f, f.t_delivery)
    for _ in range(NOT_LIVE_LIMIT - 1):
        assert g.live(f, f.t_delivery + 0.1) is Check.REJECT
    with pytest.raises(StreamEnded, match="stale: it repeats a frame"):
        g.live(f, f.t_delivery + 0.2)


def test_time_running_backwards_ends_the_cycle() -> None:
    g = FrameGuard(RATE)
    g.live(_frame(10), 1.0)
    with pytest.raises(StreamEnded, match="runs backwards"):
        for k in range(11, 11 + NOT_LIVE_LIMIT):
            g.live(_frame(k, t=0.1), 1.0)  # new indices, an exposure before frame 10's


def test_a_frame_that_waited_behind_a_stall_is_stale() -> None:
    g = FrameGuard(RATE)
    f = _frame(5)
    # Read 1.5 frame periods after its delivery: still fresh; 2 s after: stale.
    assert g.live(f, f.t_delivery + 1.4 / RATE) is Check.ACCEPT
    assert g.live(_frame(6), _frame(6).t_delivery + 2.0) is Check.STALE
    assert g.counts.stale == 1


def test_nan_poses_are_rejected_then_end_the_cycle() -> None:
    g = FrameGuard(RATE)
    bad = np.eye(4)
    bad[0, 3] = np.nan
    for k in range(1, INVALID_LIMIT):
        assert g.content(_frame(k, bad), NAMES) is Check.REJECT
    assert g.content(_frame(50), NAMES) is Check.ACCEPT  # the run of bad frames is broken
    with pytest.raises(StreamEnded, match="NaN or inf"):
        for k in range(100, 100 + INVALID_LIMIT):
            inf = np.eye(4)
            inf[1, 1] = np.inf
            g.content(_frame(k, inf), NAMES)


def test_frozen_poses_end_the_cycle_as_stale() -> None:
    g = FrameGuard(RATE)
    T = _frame(1).pose("tool")
    assert g.content(_frame(1, T), NAMES) is Check.ACCEPT
    for k in range(2, FROZEN_LIMIT + 1):
        assert g.content(_frame(k, T), NAMES) is Check.REJECT
    with pytest.raises(StreamEnded, match="repeated bit for bit"):
        g.content(_frame(FROZEN_LIMIT + 1, T), NAMES)


def _noisy_errors(n: int, sigma: np.ndarray, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(0.0, 1.0, (n, 6)) * sigma


def test_the_noise_is_learned_from_the_frames_at_rest() -> None:
    g = FrameGuard(RATE)
    sigma = np.array([0.05e-3] * 3 + [np.radians(0.02)] * 3)
    assert np.array_equal(g.noise(), INITIAL_NOISE)
    for e in _noisy_errors(200, sigma):
        assert g.consistent(e, 0.0) is Check.ACCEPT  # none of 200 Gaussian frames rejected
    # From the median of the last 87 differences: within 35 % of the truth (its spread is
    # ~12 %).
    np.testing.assert_allclose(g.noise(), sigma, rtol=0.35)


def test_an_outlier_burst_is_rejected_and_counted() -> None:
    g = FrameGuard(RATE)
    sigma = np.array([0.05e-3] * 3 + [np.radians(0.02)] * 3)
    errors = _noisy_errors(120, sigma)
    errors[60:65, 1] += 5e-3  # five frames 5 mm off on Y
    checks = [g.consistent(e, 0.0) for e in errors]
    assert all(c is Check.REJECT for c in checks[60:65])
    assert all(c is Check.ACCEPT for c in checks[:60] + checks[65:])
    assert g.counts.outliers == 5 and g.counts.jumps == 0


def test_a_correction_in_flight_widens_the_gate_its_way_only() -> None:
    g = FrameGuard(RATE)
    sigma = np.array([0.05e-3] * 3 + [np.radians(0.02)] * 3)
    for e in _noisy_errors(40, sigma):
        g.consistent(e, 0.0)
    # A correction of +10 mm on X: the error can have moved by up to 10 mm down on X.
    motion = np.array([-10e-3, 0, 0, 0, 0, 0])
    ref = g._ref
    assert ref is not None
    back = ref + np.array([2e-3, 0, 0, 0, 0, 0])  # 2 mm the other way: no correction does that
    assert g.consistent(back, 0.0, motion) is Check.REJECT
    off = ref + np.array([-9.9e-3, 5e-3, 0, 0, 0, 0])  # and 5 mm off on Y, where nothing moves
    assert g.consistent(off, 0.0, motion) is Check.REJECT
    assert g.consistent(ref + np.array([-9.9e-3, 0, 0, 0, 0, 0]), 0.0, motion) is Check.ACCEPT


def test_a_jump_the_frames_confirm_is_accepted_once() -> None:
    # A workpiece bumped by 1 mm: the frames after it agree with each other, not with those
    # before: rejected until JUMP_CONFIRM of them agree, then accepted as a discontinuity.
    g = FrameGuard(RATE)
    sigma = np.array([0.05e-3] * 3 + [np.radians(0.02)] * 3)
    errors = _noisy_errors(100, sigma)
    errors[50:, 0] += 1e-3
    checks = [g.consistent(e, 0.0) for e in errors]
    assert all(c is Check.REJECT for c in checks[50 : 50 + JUMP_CONFIRM - 1])
    assert checks[50 + JUMP_CONFIRM - 1] is Check.JUMP
    assert all(c is Check.ACCEPT for c in checks[50 + JUMP_CONFIRM :])
    assert g.counts.jumps == 1 and g.counts.outliers == 0


def test_frames_that_never_agree_end_the_cycle_as_outliers() -> None:
    g = FrameGuard(RATE)
    sigma = np.array([0.05e-3] * 3 + [np.radians(0.02)] * 3)
    for e in _noisy_errors(40, sigma):
        g.consistent(e, 0.0)
    rng = np.random.default_rng(3)
    with pytest.raises(StreamEnded, match=f"{OUTLIER_LIMIT} frames in a row inconsistent"):
        for _ in range(OUTLIER_LIMIT):
            g.consistent(rng.normal(0.0, 5e-3, 6), 0.0)  # scattered millimetres


def test_the_gate_is_six_sigma_of_a_difference() -> None:
    # Hand-computed: with the noise known, a difference of 6·√2·σ passes, 1.05 times it not.
    g = FrameGuard(RATE)
    sigma = np.array([0.05e-3] * 3 + [np.radians(0.02)] * 3)
    for e in _noisy_errors(100, sigma, seed=5):
        g.consistent(e, 0.0)
    gate = OUTLIER_SIGMAS * g.noise()
    ref = g._ref
    assert ref is not None
    assert g.consistent(ref + 0.99 * gate * np.eye(6)[2], 0.0) is Check.ACCEPT
    ref = g._ref
    assert ref is not None
    assert g.consistent(ref + 1.05 * gate * np.eye(6)[2], 0.0) is Check.REJECT
