"""The stepwise cycle's estimate at rest, against the closed forms it implements."""

from __future__ import annotations

import numpy as np
import pytest

from engine.dpc.cycle_paper import PairEstimate
from engine.dpc.error import cycle_error, teach
from engine.dpc.rest_estimate import CONFIDENCE, EXECUTION, RestEstimate, frames_to_confirm
from engine.dpc.settings import DpcSettings
from engine.filters.static_model import StaticModelFilter
from engine.sim.cell import SimCell
from engine.sim.experiment import workpiece_centroid
from engine.sim.links import SimTrackerStream

DEG = np.pi / 180


def test_frames_alone_give_their_mean_and_standard_error() -> None:
    rng = np.random.default_rng(0)
    Z = rng.normal(3e-3, 2e-5, (40, 6))  # a large offset: the arithmetic must not suffer
    est = RestEstimate(np.full(6, 1e-7))
    for z in Z:
        est.add(z)
    mean, sem = est.value()
    np.testing.assert_allclose(mean, Z.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(sem, Z.std(axis=0, ddof=1) / np.sqrt(40), rtol=1e-9)


def test_the_floor_bounds_the_scatter_of_a_few_frames() -> None:
    est = RestEstimate(np.full(6, 30e-6))
    for z in (np.full(6, 10e-6), np.full(6, 10.1e-6)):
        est.add(z)
    _, sem = est.value()
    np.testing.assert_allclose(sem, 30e-6 / np.sqrt(2))  # two equal frames are not certain


def test_what_came_before_a_correction_combines_by_inverse_variance() -> None:
    floor = np.full(6, 30e-6)
    est = RestEstimate(floor)
    before = [np.full(6, 80e-6) + d for d in (1e-6, -1e-6, 2e-6, -2e-6)]
    for z in before:
        est.add(z)
    m0, s0 = est.value()
    u = np.array([80e-6, 0, 0, 0, 0, 0])
    est.corrected(u)
    # Moved by u, uncertain by the execution: 1 % of |u| on every position axis.
    exec_pos = EXECUTION * 80e-6
    np.testing.assert_allclose(est.prior, m0 - u)
    np.testing.assert_allclose(est.prior_var[:3], s0[:3] ** 2 + exec_pos**2)
    np.testing.assert_allclose(est.prior_var[3:], s0[3:] ** 2)  # no rotation was sent
    est.add(np.full(6, 5e-6))
    est.add(np.full(6, 5e-6))
    mean, sem = est.value()
    w_new, w_prior = 2 / floor**2, 1 / est.prior_var
    np.testing.assert_allclose(mean, (5e-6 * w_new + est.prior * w_prior) / (w_new + w_prior))
    np.testing.assert_allclose(sem, 1 / np.sqrt(w_new + w_prior))


def test_frames_to_confirm_by_hand() -> None:
    tol = np.full(6, 50e-6)
    sigma_frame, fixed = np.full(6, 30e-6), np.full(6, 5e-6)
    error = np.array([20e-6, 0, 0, 0, 0, 0])
    var = np.full(6, (30e-6) ** 2 / 2)  # two frames so far
    # X: (50 - 20)/k µm of room; room² - 5² µm² for the frames, of 30² each: at k = 3.5,
    # 8.571² - 25 = 48.47 µm², 900/48.47 = 18.57 frames in all, 16.57 more than the two.
    room = 30.0 / CONFIDENCE
    expected = 900.0 / (room**2 - 25.0) - 2.0
    assert CONFIDENCE != 3.5 or expected == pytest.approx(16.57, abs=0.01)
    assert frames_to_confirm(error, var, sigma_frame, fixed, tol) == pytest.approx(expected)
    assert frames_to_confirm(np.full(6, 40e-6), var, sigma_frame, fixed, tol) == np.inf


def test_on_the_same_frames_it_beats_equation_5() -> None:
    # The tool at rest where it was taught: the true error is zero. Blocks of 10 frames of the
    # LR Mate cell: the paper's RMS of each model's pose per block (equation 5, through
    # PairEstimate), against the mean of the same frames' errors with the workpiece held as
    # taught. On the worst axis the paper's estimate is off by 0.03 mm RMS (the workpiece's
    # rotation noise through the lever), the held one by 0.01 mm.

    cell = SimCell("lrmate200ic", seed=4)
    stream = SimTrackerStream(cell)
    taught = teach(stream, workpiece_centroid=workpiece_centroid(cell.spec))
    assert taught.workpiece_centroid is not None
    R_C_U = (cell.tracker.T_C_B @ cell.T_B_U_true)[:3, :3]
    paper = PairEstimate(DpcSettings(filter="block_rms", filter_length=10), taught, R_C_U)
    held = StaticModelFilter(taught.workpiece_centroid, reference=taught.workpiece)
    e_paper, e_best, block = [], [], RestEstimate(np.full(6, 30e-6))
    for _ in range(400):
        f = stream.next_frame()
        T, W = f.pose("tool"), f.pose("workpiece")
        assert T is not None and W is not None
        block.add(cycle_error(T, held.update(W), taught, R_C_U))
        e = paper.update(T, W)
        if e is not None:  # a block of 10 is complete
            e_paper.append(e[:3])
            e_best.append(block.value()[0][:3])
            block = RestEstimate(np.full(6, 30e-6))
    rms_paper = np.sqrt(np.mean(np.square(e_paper), axis=0))
    rms_best = np.sqrt(np.mean(np.square(e_best), axis=0))
    assert len(e_paper) == 40
    assert rms_best.max() < 0.5 * rms_paper.max(), (rms_best, rms_paper)
    assert np.linalg.norm(rms_best) < 0.6 * np.linalg.norm(rms_paper)


def test_frames_to_confirm_each_is_frames_to_confirm_row_by_row() -> None:
    from engine.dpc.rest_estimate import frames_to_confirm, frames_to_confirm_each

    rng = np.random.default_rng(3)
    tol = np.array([50e-6] * 3 + [0.05 * DEG] * 3)
    sigma = np.array([45e-6, 32e-6, 35e-6, 0.01 * DEG, 0.014 * DEG, 0.009 * DEG])
    fixed = np.full(6, 2e-6)
    var = (sigma / 3) ** 2
    errors = rng.normal(0.0, 1.0, (50, 6)) * tol / 2
    each = frames_to_confirm_each(errors, var, sigma, fixed, tol)
    one = [frames_to_confirm(e, var, sigma, fixed, tol) for e in errors]
    np.testing.assert_array_equal(np.isinf(each), np.isinf(one))
    np.testing.assert_allclose(each[np.isfinite(each)], np.array(one)[np.isfinite(one)])


def test_another_stop_is_worth_it_for_a_bad_landing_not_for_a_good_one() -> None:
    # The M-20iA without DPM: a stop scatters 0.022 mm per axis, a frame 0.032-0.045 mm. A
    # landing measured at 0.005 mm is kept; one at 0.06 mm (outside: no number of frames
    # confirms it) is left for a new stop; and the dearer a stop, the worse a landing it
    # keeps.
    from engine.dpc.rest_estimate import another_stop_sooner

    tol = np.array([50e-6] * 3 + [0.05 * DEG] * 3)
    sigma = np.array([45e-6, 32e-6, 35e-6, 0.01 * DEG, 0.014 * DEG, 0.009 * DEG])
    fixed = np.full(6, 3e-6)
    var = (sigma / np.sqrt(30)) ** 2  # thirty frames at rest: the aim is good
    landing = var + np.array([22e-6] * 3 + [0.0] * 3) ** 2 + (1e-7) ** 2

    def reroll(x: float, cost: float = 7.0) -> bool:
        mean = np.array([x, 0.0, 0.0, 0.0, 0.0, 0.0])
        return another_stop_sooner(mean, var, landing, cost, sigma, fixed, tol)

    assert not reroll(5e-6) and reroll(60e-6)
    middling = [x * 1e-6 for x in range(5, 150)]
    cheap = next(x for x in middling if reroll(x, 3.0))
    dear = next(x for x in middling if reroll(x, 30.0))
    assert cheap < dear
    # After a large move the next landing carries that move's execution error (0.3 mm): no
    # landing would confirm as it is, so this is not a choice between stops.
    big = landing + np.array([0.3e-3] * 3 + [0.0] * 3) ** 2
    assert another_stop_sooner(np.zeros(6), var, big, 7.0, sigma, fixed, tol) is None


def test_the_bail_out_fixed_point_is_the_iterations_limit() -> None:
    # V = mean(min(F, K + V)) solved exactly, against iterating it from below to its limit.
    from engine.dpc.rest_estimate import _bail_out_fixed_point

    rng = np.random.default_rng(1)
    for _ in range(5):
        frames = rng.exponential(40, 256)
        frames[rng.random(256) < 0.3] = np.inf  # landings no number of frames confirms
        bail = float(rng.uniform(5, 30))
        v = 0.0
        for _ in range(5000):
            v = float(np.mean(np.minimum(frames, bail + v)))
        assert _bail_out_fixed_point(frames, bail) == pytest.approx(v, rel=1e-9)
    assert _bail_out_fixed_point(np.full(8, np.inf), 10.0) == float("inf")


def test_a_new_stop_waits_for_the_frames_that_aim_it() -> None:
    # After two frames a landing estimated 0.12 mm out is known to 0.03 mm: a stop aimed with
    # that lands with 0.039 mm scatter, one aimed after eight more frames with 0.027; so the
    # rule waits for them. With sixteen frames it stops again at once.
    from engine.dpc.rest_estimate import another_stop_sooner

    tol = np.array([50e-6] * 3 + [0.05 * DEG] * 3)
    sigma = np.array([45e-6, 32e-6, 35e-6, 0.01 * DEG, 0.014 * DEG, 0.009 * DEG])
    fixed = np.full(6, 3e-6)
    mean = np.array([120e-6, 0.0, 0.0, 0.0, 0.0, 0.0])

    def reroll(frames: int) -> bool | None:
        var = sigma**2 / frames
        landing = var + np.array([22e-6] * 3 + [0.0] * 3) ** 2
        return another_stop_sooner(mean, var, landing, 7.0, sigma, fixed, tol)

    assert reroll(2) is False and reroll(16) is True


def test_the_frames_own_mean_leaves_the_prior_out() -> None:
    # What a landing's frames alone say (the cycle separates the commanded pose's error from
    # the FINE stop's with it): their mean and, over three frames, their scatter's standard
    # error, never below the floor's; nothing before any frame.
    floor = np.full(6, 0.03e-3)
    est = RestEstimate(floor)
    est.prior, est.prior_var = np.full(6, 1e-3), np.full(6, (1e-6) ** 2)  # a strong prior
    mean, var = est.frames_only()
    assert np.all(np.isinf(var))
    rng = np.random.default_rng(5)
    frames = rng.normal(0.02e-3, 0.05e-3, (12, 6))
    for f in frames:
        est.add(f)
    mean, var = est.frames_only()
    np.testing.assert_allclose(mean, frames.mean(axis=0))
    sd = np.maximum(frames.std(axis=0, ddof=1), floor)
    np.testing.assert_allclose(var, sd**2 / 12)


def test_the_look_ahead_takes_the_landings_variance_from_its_own_terms() -> None:
    # The aim (the commanded pose's error) can be known better than this landing is, after
    # several landings: more frames of this one then shrink the next landing's variance only
    # through the aim. Subtracting this landing's variance from the next one's went negative
    # (NaN, a blind rule); with the aim's own terms it is a variance and the rule decides.
    import warnings

    from engine.dpc.rest_estimate import another_stop_sooner

    tol = np.array([50e-6] * 3 + [0.05 * DEG] * 3)
    sigma = np.array([45e-6, 32e-6, 35e-6, 0.01 * DEG, 0.014 * DEG, 0.009 * DEG])
    fixed = np.full(6, 3e-6)
    stop = np.array([22e-6] * 3 + [0.0] * 3) ** 2
    var = sigma**2 / 2  # this landing: two frames
    aim_prior = np.full(6, (8e-6) ** 2)  # the commanded error, from earlier landings
    aim = 1 / (1 / aim_prior + 1 / (var + stop))
    landing = aim + stop  # smaller than var on the position axes

    def landing_after(k: int) -> np.ndarray:
        info = 1 / var + k / sigma**2
        return 1 / (1 / aim_prior + 1 / (1 / info + stop)) + stop

    mean = np.array([60e-6, 0.0, 0.0, 0.0, 0.0, 0.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        choice = another_stop_sooner(mean, var, landing, 7.0, sigma, fixed, tol, landing_after)
    assert choice is True  # outside, the aim already good: stop again now
    assert np.all(landing_after(8) <= landing_after(0)) and np.all(landing_after(8) > stop)


def _sequential_false_accept(k: float, prior_sd: float | None, looks: int) -> float:
    """How often a verdict tested at every frame, from the second to the last of ``looks`` + 1,
    accepts a pose just outside the tolerance: frames of the LR Mate's X noise (0.030 mm),
    the truth 1 % beyond 0.050 mm, and a carried estimate of ``prior_sd`` (None: none),
    combined by inverse variance as `RestEstimate` does; |mean| + k·σ inside is a pass."""
    rng = np.random.default_rng(7)
    m_runs, tol, sd, truth = 300_000, 0.050, 0.030, 0.0505
    w_p = 0.0 if prior_sd is None else 1 / prior_sd**2
    prior = truth + rng.normal(0.0, prior_sd or 1.0, m_runs)
    total = np.zeros(m_runs)
    passed = np.zeros(m_runs, dtype=bool)
    for n in range(1, looks + 2):
        total += truth + rng.normal(0.0, sd, m_runs)
        w = w_p + n / sd**2
        mean = (prior * w_p + total / sd**2) / w
        if n >= 2:
            passed |= np.abs(mean) + k / np.sqrt(w) <= tol
    return float(passed.mean())


@pytest.mark.parametrize("prior_sd", [None, 0.012])
@pytest.mark.parametrize(("robot", "within"), [("lrmate200ic", 1.2), ("m20ia", 1.8)])
def test_the_verdicts_bound_holds_its_risk_over_every_look(
    robot: str, within: float, prior_sd: float | None
) -> None:
    # One 3σ test accepts a pose at the tolerance's edge 0.135 % of the time; tested at every
    # frame, up to the cell's cap, it does so five to nine times as often. CONFIDENCE brings
    # the risk over the LR Mate's 29 looks back to that of one test (±5 % of Monte Carlo error
    # at 300 000 runs); over the M-20iA's 89 it is left at 1.4–1.7 times it.
    from engine.cell.description import load_cell

    looks = load_cell(robot).dpc["best"].filter_length - 1  # frames 2 to the cap
    one_test = 0.00135
    assert _sequential_false_accept(3.0, prior_sd, looks) > 4 * one_test
    assert _sequential_false_accept(CONFIDENCE, prior_sd, looks) < within * one_test


def test_what_was_carried_gives_way_to_frames_that_disagree_with_it() -> None:
    # Carried over a correction: 0.002 ± 0.012 mm. Frames at 0.150 mm (a fit a bad frame had
    # leant on) are 5σ of their difference away after two frames: the carried estimate is
    # not what they measure. Frames at 0.030 mm (1.4σ) agree with it.
    from engine.dpc.rest_estimate import PRIOR_CONFLICT

    floor = np.full(6, 30e-6)
    for level, conflict in ((150e-6, True), (30e-6, False)):
        est = RestEstimate(floor)
        est.prior, est.prior_var = np.full(6, 2e-6), np.full(6, (12e-6) ** 2)
        est.add(np.full(6, level))
        assert not est.conflicts()  # one frame: no test yet
        est.add(np.full(6, level))
        gap = (level - 2e-6) / np.hypot(30e-6 / np.sqrt(2), 12e-6)
        assert est.conflicts() == conflict == (gap > PRIOR_CONFLICT)
        if conflict:
            est.forget_prior()
            mean, sem = est.value()
            np.testing.assert_allclose(mean, level)
            np.testing.assert_allclose(sem, 30e-6 / np.sqrt(2))
