"""FaultyStream on the simulated tracker: frames unchanged outside a fault, and inside each
fault what it promises (no frame in a dropout, the timeout honoured, 4 targets registered at
the minimum, a lost model below it, one NaN pose, a burst, frozen content, stuck and
backwards timestamps), and the watchdog on a loop that never ends."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.errors import TrackerTimeout
from engine.faults import (
    Backwards,
    Corrupt,
    Dropout,
    FaultSchedule,
    FaultyStream,
    Frozen,
    Hang,
    Occlusion,
    Outlier,
    Stuck,
    Watchdog,
)
from engine.faults.stream import occluded
from engine.geometry import exp_so3, invert_transform, make_transform, register, tre_factor
from engine.interfaces import TrackerStream
from engine.sim.cell import SimCell
from engine.sim.links import SimTrackerStream
from engine.tracker.frame import ModelMeasurement
from engine.tracker.visibility import TargetState

PERIOD = 1 / 29  # [s] the cells' tracker


def make(faults: list, seed: int = 0, watchdog: Watchdog | None = None):
    cell = SimCell("lrmate200ic", seed=seed)
    inner = SimTrackerStream(cell)
    models = {m.name: m.points for m in cell.spec.models}
    schedule = FaultSchedule(faults, inner.now, watchdog=watchdog)
    return cell, FaultyStream(inner, schedule, models=models)


def frames(stream: FaultyStream, until: float) -> list:
    out = []
    while stream.now() < until:
        out.append(stream.next_frame())
    return out


def test_without_a_fault_in_its_window_the_frames_are_the_inner_ones() -> None:
    cell, stream = make([Dropout(100.0, 1.0)])
    assert isinstance(stream, TrackerStream)
    got = frames(stream, 1.0)
    assert got == list(cell.frames)[: len(got)]  # the same objects, in order
    assert stream.latest() is cell.frames[-1]


def test_a_dropout_delivers_no_frame_in_its_window() -> None:
    _, stream = make([Dropout(0.5, 1.0)])
    got = frames(stream, 2.0)
    t = np.array([f.t_delivery for f in got])
    assert not np.any((t >= 0.5) & (t < 1.5))
    assert np.any(t < 0.5) and np.any(t >= 1.5)
    assert stream.discarded == pytest.approx(1.0 / PERIOD, abs=1)


def test_a_dropout_honours_the_readers_timeout_on_now() -> None:
    _, stream = make([Dropout(0.0, 5.0)])
    with pytest.raises(TrackerTimeout):
        stream.next_frame(timeout=0.3)
    assert stream.now() == pytest.approx(0.3)
    frame = stream.next_frame(timeout=10.0)  # waits out the dropout
    assert 5.0 <= frame.t_delivery < 5.0 + PERIOD + 1e-9


def test_occlusion_at_the_minimum_registers_the_pose_from_four_targets() -> None:
    cell, stream = make([Occlusion(0.0, math.inf, model="tool", visible=4, order=(7, 1, 4, 2))])
    points = cell.spec.model("tool").points
    full = SimTrackerStream(SimCell("lrmate200ic", seed=0))  # the same frames, not occluded
    diffs, expected = [], []
    for _ in range(60):
        m, m8 = stream.next_frame().models["tool"], full.next_frame().models["tool"]
        assert m.n_visible == 4 and list(np.flatnonzero(m.states == TargetState.VISIBLE)) == [
            1,
            2,
            4,
            7,
        ]
        assert m.T_C_M is not None and m8.T_C_M is not None
        diffs.append(m.T_C_M[:3, 3] - m8.T_C_M[:3, 3])  # at the TCP, the model's origin
        # The white noise's expected spread of the two fits at the TCP (Fitzpatrick's TRE):
        fle2 = float((cell.tracker.noise.sigma(m8.points_C) ** 2).sum(axis=1).mean())
        tre4, tre8 = (
            tre_factor(points[[1, 2, 4, 7]], np.zeros(3)),
            tre_factor(points, 0 * points[0]),
        )
        expected.append(fle2 / 4 * tre4**2 + fle2 / 8 * tre8**2)
    rms = float(np.sqrt(np.mean(np.sum(np.square(diffs), axis=1))))
    # The two fits share four targets' noise: their difference is below the sum of both.
    assert 0 < rms < np.sqrt(np.mean(expected))


def test_occlusion_of_exact_points_returns_the_exact_pose() -> None:
    points = np.array([[0.1, 0, 0], [0, 0.1, 0], [0, 0, 0.1], [0.1, 0.1, 0], [0.05, 0, 0.1]])
    T = make_transform(exp_so3(np.array([0.3, -0.2, 0.1])), np.array([0.2, -0.1, 1.5]))
    measured = points @ T[:3, :3].T + T[:3, 3]
    full = ModelMeasurement("tool", T, 0.0, np.zeros(5, dtype=np.int8), measured, None)
    four = occluded(full, points, Occlusion(0.0, 1.0, visible=4, order=(4, 0, 1, 2, 3)))
    assert four.T_C_M is not None and four.n_visible == 4
    np.testing.assert_allclose(four.T_C_M, T, atol=1e-12)
    assert np.isnan(four.points_C[3]).all() and four.states[3] == TargetState.OCCLUDED


def test_occlusion_below_the_minimum_loses_the_model_for_its_window() -> None:
    _, stream = make([Occlusion(0.5, 0.5, model="tool", visible=3)])
    for f in frames(stream, 1.5):
        m = f.models["tool"]
        if 0.5 <= f.t_delivery < 1.0:
            assert m.T_C_M is None and m.n_visible == 3
            assert m.lost_reason == "3 of 8 targets visible, 4 needed (5 occluded by the fault)"
        else:
            assert m.T_C_M is not None and m.n_visible == 8
        assert f.models["workpiece"].T_C_M is not None  # the other model untouched


def test_nan_or_inf_reaches_exactly_one_pose() -> None:
    _, stream = make([Corrupt(0.5, model="workpiece", value=math.inf, element=(1, 3))])
    bad = [f for f in frames(stream, 1.5) if not np.isfinite(f.pose("workpiece")).all()]
    assert len(bad) == 1 and bad[0].t_delivery >= 0.5
    T = bad[0].pose("workpiece")
    assert T[1, 3] == math.inf and np.isfinite(np.delete(T.ravel(), 7)).all()


def test_an_outlier_burst_displaces_the_model_for_its_frames() -> None:
    offset = np.array([3e-3, 0, -4e-3, 0, 0, 0])  # 5 mm
    _, stream = make([Outlier(0.5, model="tool", frames=3, offset=offset)])
    clean = SimTrackerStream(SimCell("lrmate200ic", seed=0))
    moved = []
    for f in frames(stream, 1.5):
        g = clean.next_frame()
        assert f.index == g.index
        d = f.pose("tool")[:3, 3] - g.pose("tool")[:3, 3]
        np.testing.assert_allclose(f.pose("workpiece"), g.pose("workpiece"))
        if np.linalg.norm(d) > 1e-12:
            np.testing.assert_allclose(d, offset[:3], atol=1e-12)
            np.testing.assert_allclose(
                f.models["tool"].points_C - g.models["tool"].points_C, np.tile(offset[:3], (8, 1))
            )
            moved.append(f.t_delivery)
    assert len(moved) == 3 and moved[0] >= 0.5 and np.allclose(np.diff(moved), PERIOD)


def test_an_outlier_rotation_turns_the_model_about_its_origin() -> None:
    offset = np.array([0, 0, 0, 0, np.radians(5.0), 0])
    _, stream = make([Outlier(0.0, frames=1, offset=offset)])
    clean = SimTrackerStream(SimCell("lrmate200ic", seed=0))
    T, T0 = stream.next_frame().pose("tool"), clean.next_frame().pose("tool")
    np.testing.assert_allclose(T[:3, 3], T0[:3, 3], atol=1e-15)
    np.testing.assert_allclose(T[:3, :3] @ T0[:3, :3].T, exp_so3(offset[3:]), atol=1e-12)


def test_frozen_content_repeats_the_poses_with_fresh_timestamps() -> None:
    _, stream = make([Frozen(0.5, 1.0)])
    got = frames(stream, 2.0)
    before = max((f for f in got if f.t_delivery < 0.5), key=lambda f: f.t_delivery)
    inside = [f for f in got if 0.5 <= f.t_delivery < 1.5]
    assert len(inside) >= 28
    assert all(f.models is before.models for f in inside)
    assert np.allclose(np.diff([f.t_delivery for f in inside]), PERIOD)
    assert np.all(np.diff([f.index for f in inside]) == 1)
    after = [f for f in got if f.t_delivery >= 1.5]
    assert after and not np.array_equal(after[0].pose("tool"), before.pose("tool"))


def test_stuck_timestamps_return_the_same_frame_while_time_passes() -> None:
    _, stream = make([Stuck(0.5, math.inf)])
    frames(stream, 0.5)
    last = stream.next_frame()
    t0 = stream.now()
    repeated = [stream.next_frame() for _ in range(30)]
    assert all(f is last for f in repeated)  # same index, same times
    assert stream.now() - t0 == pytest.approx(30 * PERIOD, abs=PERIOD)
    assert stream.latest() is last


def test_backwards_timestamps_run_back_from_the_start() -> None:
    _, stream = make([Backwards(0.5, math.inf)])
    got = frames(stream, 1.5)
    stamps = [f.t_delivery for f in got if f.index * PERIOD + 0.045 >= 0.5 + PERIOD]
    assert len(stamps) > 20 and np.allclose(np.diff(stamps), -PERIOD)
    assert all(
        f.t_delivery - f.t_exposure == pytest.approx(got[0].t_delivery - got[0].t_exposure)
        for f in got
    )
    assert np.all(np.diff([f.index for f in got]) == 1)  # the index stays fresh


def test_the_watchdog_raises_hang_on_a_reader_that_never_ends() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    inner = SimTrackerStream(cell)
    schedule = FaultSchedule([Stuck(0.2, math.inf)], inner.now, watchdog=Watchdog(3.0))
    stream = FaultyStream(inner, schedule)
    first = stream.next_frame()
    with pytest.raises(Hang, match=r"deadline 3\.0 s"):
        while stream.next_frame().t_delivery - first.t_delivery < 1.0:  # a 1 s wait, for ever
            pass
    assert 3.0 < cell.now < 3.0 + 2 * PERIOD


def test_latest_shows_the_last_delivered_frame_during_a_dropout() -> None:
    _, stream = make([Dropout(0.5, math.inf)])
    delivered = []
    with pytest.raises(TrackerTimeout):
        while True:
            delivered.append(stream.next_frame(timeout=1.0))
    assert delivered[-1].t_delivery < 0.5 <= delivered[-1].t_delivery + PERIOD
    assert stream.latest() is delivered[-1]


def test_a_frames_pose_registered_again_is_its_models_fit() -> None:
    """The independent check of `occluded` on a real frame: the same registration by hand."""
    cell, stream = make([Occlusion(0.0, 1.0, model="workpiece", visible=5, order=(0, 2, 3, 5, 6))])
    m = stream.next_frame().models["workpiece"]
    keep = np.flatnonzero(m.states == TargetState.VISIBLE)
    fit = register(cell.spec.model("workpiece").points[keep], m.points_C[keep])
    np.testing.assert_allclose(m.T_C_M, fit.T_meas_model, atol=1e-12)
    truth = cell.tracker.T_C_B @ cell.T_B_W
    assert np.linalg.norm((invert_transform(truth) @ m.T_C_M)[:3, 3]) < 0.5e-3
