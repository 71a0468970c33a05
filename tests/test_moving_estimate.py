"""The estimate of a DPM correction's final error from the frames taken while it executes."""

from __future__ import annotations

import numpy as np
import pytest

from engine.dpc.actuation import dpm_tracking
from engine.dpc.cycles import CellFacts
from engine.dpc.error import cycle_error, teach
from engine.dpc.loop import move_pr_and_wait
from engine.dpc.moving_estimate import MovingEstimate, _lagged, known_after, smoothing_taps
from engine.dpc.rest_estimate import EXECUTION
from engine.filters.static_model import StaticModelFilter
from engine.geometry import matrix_to_wpr, wpr_to_matrix
from engine.sim.cell import SimCell
from engine.sim.experiment import displaced, workpiece_centroid
from engine.sim.links import SimRobotLink, SimTrackerStream

DEG = np.pi / 180
RATE = np.array([0.35e-3 / 0.008] * 3 + [0.05 * DEG / 0.008] * 3)  # the M-20iA's DPM rates
TAU = 0.045
STILL = np.array([2.5e-6] * 3 + [0.0025 * DEG] * 3)
FLOOR = np.array([0.046e-3] * 3 + [0.014 * DEG] * 3)


def test_the_lagged_ramp_is_a_first_order_servo_following_the_ramp() -> None:
    u = np.array([5e-3, -3e-3, 0.0, 2 * DEG, -1 * DEG, 0.5 * DEG])
    # Integrate dy/dt = (x - y)/τ for the ramp x by small Euler steps: the closed form agrees.
    dt, y, t = 1e-5, np.zeros(6), 0.0
    for check in (0.05, 0.2, 0.4, 0.9):
        while t < check - 1e-12:
            x = np.sign(u) * np.minimum(np.abs(u), RATE * t)
            y += (x - y) * dt / TAU
            t += dt
        np.testing.assert_allclose(
            _lagged(np.full(6, t), u, RATE, TAU), y, atol=2e-3 * abs(u).max()
        )
    np.testing.assert_allclose(_lagged(np.full(6, 10.0), u, RATE, TAU), u, atol=1e-15)
    assert not _lagged(np.full(6, -0.1), u, RATE, TAU).any()


def test_a_smoothed_ramp_is_its_moving_averages_then_the_servo() -> None:
    """A ramp sampled once a period, sent through moving averages of 4 and 4 periods (as the
    Stream Motion link streams it, each point reached by the period's end, straight lines
    between), then integrated through the servo by small Euler steps: the model with the
    averages' taps agrees, ends the averages' length later, and without taps is the ramp's."""
    itp, boxes = 0.008, (4, 4)
    taps = smoothing_taps(boxes)
    assert taps is not None and len(taps) == 7 and taps.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(taps * 16, [1, 2, 3, 4, 3, 2, 1])
    assert smoothing_taps(()) is None
    u = np.array([3e-3, -1e-3, 0.5e-3, 0.4 * DEG, 0.0, -0.2 * DEG])
    n = 120
    samples = np.sign(u) * np.minimum(np.abs(u), RATE * itp * np.arange(n)[:, None])
    for box in boxes:  # the causal moving average the link computes
        padded = np.vstack([samples[:1]] * (box - 1) + [samples])
        samples = np.stack([padded[k : k + box].mean(axis=0) for k in range(n)])
    dt, y, t = 1e-5, np.zeros(6), 0.0
    for check in (0.03, 0.1, 0.25, 0.6):
        while t < check - 1e-12:
            x = np.array([np.interp(t / itp, np.arange(n), samples[:, c]) for c in range(6)])
            y += (x - y) * dt / TAU
            t += dt
        got = _lagged(np.full(6, t), u, RATE, TAU, taps, itp)
        np.testing.assert_allclose(got, y, atol=2e-3 * abs(u).max())
    plain = MovingEstimate(u, 0.0, itp, RATE, TAU, 1.8, FLOOR, STILL)
    smooth = MovingEstimate(u, 0.0, itp, RATE, TAU, 1.8, FLOOR, STILL, taps=taps, itp=itp)
    assert smooth.duration == pytest.approx(plain.duration + 6 * itp)
    assert smooth.known_after() == pytest.approx(known_after(u, RATE, TAU, itp, STILL) + 6 * itp)
    np.testing.assert_array_equal(
        _lagged(np.full(6, 0.1), u, RATE, TAU, None, itp), _lagged(np.full(6, 0.1), u, RATE, TAU)
    )


def _synthetic_frames(u, e_final, shift, times, M=None, rng=None):
    """Frames of a correction ``u`` that truly began ``shift`` after the model's start: the
    error is the final one composed with the rotation still to come (as DPM turns the tool),
    the position plus what is still to come and M·rho."""
    model = MovingEstimate(u, 0.0, 0.008, RATE, TAU, 1.8, FLOOR, STILL)
    out = []
    for t in times:
        rest = model.remaining(t, shift)
        done = u - rest
        R_err = wpr_to_matrix(*e_final[3:]) @ wpr_to_matrix(*u[3:]) @ wpr_to_matrix(*done[3:]).T
        e = np.empty(6)
        e[3:] = matrix_to_wpr(R_err)
        e[:3] = e_final[:3] + rest[:3] + (0 if M is None else M @ rest[3:])
        if rng is not None:
            e = e + rng.normal(0.0, FLOOR)
        out.append((t, e))
    return out


def test_noise_free_frames_during_an_8_degree_turn_give_the_final_error() -> None:
    # The orientation error is not the difference of W, P, R over an 8° turn (their products
    # are 0.1° there): the estimate composes the rotations, and finds the start's shift.
    u = np.array([20e-3, -15e-3, 8e-3, 8 * DEG, -5 * DEG, 3 * DEG])
    e_final = np.array([0.08e-3, -0.05e-3, 0.03e-3, 0.02 * DEG, -0.01 * DEG, 0.015 * DEG])
    est = MovingEstimate(u, 0.0, 0.008, RATE, TAU, 1.8, FLOOR, STILL)
    for t, e in _synthetic_frames(u, e_final, 0.004, np.arange(0.0, 1.6, 1 / 29)):
        est.add(t, e)
    mean, var = est.value()
    assert est.n_known >= 3
    # Exact but for what a counted frame's model may leave out (the shift's curvature):
    # below ``still`` (2.5 µm, 0.0025°).
    np.testing.assert_allclose(mean[:3], e_final[:3], atol=STILL[0])
    np.testing.assert_allclose(mean[3:], e_final[3:], atol=STILL[3])
    # The position is known as well as from several frames at rest, not from one or two.
    assert np.all(np.sqrt(var[:3]) < FLOOR[:3] / np.sqrt(4))


def test_frames_with_noise_and_a_tool_lever_are_within_their_standard_error() -> None:
    # Seeded noise of the tracker's size and a tool frame 0.3 mm off (M = skew of it): the
    # final error is recovered within 3 standard errors on every axis, 40 times over, and
    # the z-scores are of unit size (the variance is neither far too small nor too large).
    u = np.array([25e-3, 10e-3, -20e-3, -6 * DEG, 7 * DEG, 2 * DEG])
    z = []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        d = rng.normal(0.0, 0.3e-3, 3)
        M = np.array([[0, d[2], -d[1]], [-d[2], 0, d[0]], [d[1], -d[0], 0]])
        e_final = rng.normal(0.0, 0.08e-3, 6) * np.array([1] * 3 + [0.3] * 3)
        est = MovingEstimate(u, 0.0, 0.008, RATE, TAU, 1.8, FLOOR, STILL)
        for t, e in _synthetic_frames(
            u, e_final, rng.uniform(-0.008, 0.008), np.arange(0.0, 1.45, 1 / 29), M, rng
        ):
            est.add(t, e)
        mean, var = est.value()
        z.append((mean - e_final) / np.sqrt(var))
    z = np.array(z)
    assert np.all(np.abs(z) < 4.0)
    assert 0.6 < np.sqrt(np.mean(z**2)) < 1.3


@pytest.mark.parametrize(
    "u",
    [
        np.array([20e-3, 0, 0, 8 * DEG, 0, 0]),
        np.array([5e-3, 5e-3, 5e-3, 3 * DEG, 3 * DEG, 3 * DEG]),  # every channel ends at once
        np.array([0.1e-3, 0, -0.05e-3, 0, 0.01 * DEG, 0]),  # within one period
    ],
)
def test_a_frame_counts_only_once_what_is_left_of_the_motion_is_known(u) -> None:
    est = MovingEstimate(u, 0.0, 0.008, RATE, TAU, 1.8, FLOOR, STILL)
    ramp = float((np.abs(u) / RATE).max())
    if ramp > 0.1:
        assert not est.add(ramp / 2, np.zeros(6))  # mid-ramp: 1 % of the rest is unknown
    t_known = est.known_after()
    assert ramp < t_known < ramp + 8 * TAU
    # From the time it names on, every frame counts on every axis (it is a bound, not a guess).
    for dt in (0.0, 0.001, 0.01, 0.1):
        assert est.add(t_known + dt, np.zeros(6)), dt
    mid = est.remaining(t_known)
    assert EXECUTION * np.linalg.norm(mid[3:]) <= STILL[3] + 1e-15


def test_the_controller_reporting_the_offset_done_too_early_or_too_late_is_caught() -> None:
    u = np.array([0, 0, 0, 6 * DEG, 0, 0])  # 0.96 s at 6.25 °/s
    est = MovingEstimate(u, 1.0, 0.008, RATE, TAU, 1.8, FLOOR, STILL)
    end = 1.0 + 6 * DEG / RATE[3]
    assert est.as_modelled(end - 0.005, done=True) and est.as_modelled(end + 0.005, done=False)
    assert not est.as_modelled(end - 0.1, done=True)  # consumed before it could be
    assert not est.as_modelled(end + 0.1, done=False)  # a joint at its limit slowed it


def test_what_was_known_before_is_kept_and_forgotten_with_the_workpiece() -> None:
    u = np.array([1e-3, 0, 0, 0, 0, 0])
    prior = (np.full(6, 0.02e-3), np.full(6, (0.01e-3) ** 2))
    est = MovingEstimate(u, 0.0, 0.008, RATE, TAU, 1.8, FLOOR, STILL, prior)
    mean, var = est.value()  # no frame yet: the prior, and what a frame's model may miss
    np.testing.assert_allclose(mean, prior[0])
    np.testing.assert_allclose(var, prior[1] + STILL**2)
    for t in np.arange(1.0, 1.5, 1 / 29):
        est.add(t, np.zeros(6))
    mean, var = est.value()
    assert np.all(np.abs(mean) < prior[0]) and np.all(var < prior[1] + STILL**2)
    est.clear(forget_prior=True)
    mean, var = est.value()
    assert np.all(np.isinf(var))


def test_a_second_correction_on_the_path_composes_with_what_dpm_applied_before() -> None:
    # DPM turns the tool by the path's W, P, R sums as one rotation: a 1.5° correction after
    # 8°, −4°, 2° on the same path is found to the model's bound only when composed with them.
    applied = np.array([5e-3, 0, 0, 8 * DEG, -4 * DEG, 2 * DEG])
    u = np.array([0, 0, 0, 1.5 * DEG, 0.5 * DEG, -0.8 * DEG])
    e_final = np.array([0, 0, 0, 0.02 * DEG, -0.01 * DEG, 0.015 * DEG])
    model = MovingEstimate(u, 0.0, 0.008, RATE, TAU, 1.8, FLOOR, STILL, applied=applied)
    A = lambda v: wpr_to_matrix(*v)  # noqa: E731
    frames = []
    for t in np.arange(0.0, 1.0, 1 / 29):
        done = u - model.remaining(t, 0.003)
        R_err = A(e_final[3:]) @ A(applied[3:] + u[3:]) @ A(applied[3:] + done[3:]).T
        frames.append((t, np.concatenate([np.zeros(3), matrix_to_wpr(R_err)])))
    for t, e in frames:
        model.add(t, e)
    np.testing.assert_allclose(model.value()[0][3:], e_final[3:], atol=STILL[3])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_in_the_simulated_cell_the_estimate_while_moving_agrees_with_the_arm_at_rest(
    seed: int,
) -> None:
    # Known truth: the M-20iA turned by 8° through DPM; what the moving estimate says as soon
    # as it knows every axis, against the mean of 150 frames once the arm is at rest (same
    # taught pose, same workpiece estimate), within 3 standard errors of both.
    cell = SimCell("m20ia", seed=seed, robot_seed=1000 + seed)
    link, stream = SimRobotLink(cell), SimTrackerStream(cell)
    taught = teach(stream, workpiece_centroid=workpiece_centroid(cell.spec))
    R_C_U = (cell.tracker.T_C_B @ cell.T_B_U_true)[:3, :3]
    e0 = np.array([7e-3, -18e-3, 25e-3, 8 * DEG, -4 * DEG, 2 * DEG])
    move_pr_and_wait(link, stream, 1, displaced(link.read_pose(), e0), 0.1)
    ctl = cell.spec.controller
    workpiece = StaticModelFilter(taught.workpiece_centroid, reference=taught.workpiece)

    def error(frame):
        return cycle_error(
            frame.pose("tool"), workpiece.update(frame.pose("workpiece")), taught, R_C_U
        )

    with dpm_tracking(link, stream, ctl.io):
        stream.drain()
        e_start = np.mean([error(stream.next_frame()) for _ in range(20)], axis=0)
        frame = stream.next_frame()
        link.dpm_write(e_start)
        est = MovingEstimate(
            e_start,
            frame.t_delivery + ctl.itp / 4,
            ctl.itp,
            ctl.dpm.per_itp / ctl.itp,
            ctl.servo_tau,
            CellFacts.of(cell.spec, "best").lever,
            FLOOR,
            STILL,
        )
        for _ in range(120):  # 4 s: the turn takes 1.3 s
            f = stream.next_frame()
            est.add(f.t_exposure, error(f))
            if est.n_known >= 2:
                break
        assert est.n_known >= 2
        mean, var = est.value()
        for _ in range(15):  # 0.5 s more: the arm at rest
            stream.next_frame()
        rest = np.array([error(stream.next_frame()) for _ in range(150)])
    r_mean, r_var = rest.mean(axis=0), rest.var(axis=0, ddof=1) / len(rest)
    assert np.all(np.abs(mean - r_mean) <= 3 * np.sqrt(var + r_var))
    assert np.all(np.sqrt(var[:3]) < 0.035e-3)  # worth several frames of 0.046 mm


@pytest.mark.parametrize("robot", ["lrmate200ic", "m20ia"])
def test_the_model_of_the_motion_is_the_simulated_controllers(robot: str) -> None:
    # The controller's own pose (its encoders through its model: no tracker noise, no
    # kinematic error) fed as the frames, at the tracker's rate, the offset sent at every
    # phase of the interpolation period (1 ms apart): the final error found is zero to a few
    # times the model's bound STILL, as soon as every axis counts. Measured over the 16 sends
    # of each arm: worst 2.0 STILL on the LR Mate, 3.5 STILL on the M-20iA (8.8 µm, when the
    # write lands in the first 2 ms of a period or at 5 ms), 0.1–0.8 STILL at 6–7 ms. So the
    # model's timing prior (a quarter period after sending) leaves up to 3.5 times what it
    # means to: a known limit, checked here so that it cannot grow unseen. (Two phases only,
    # as this test had until the handshake's timing changed, saw at most 2.)
    from engine.geometry import apply_pose_error, pose_error

    cell = SimCell(robot, seed=0)
    link, ctl = SimRobotLink(cell), cell.spec.controller
    rate = ctl.dpm.per_itp / ctl.itp
    lever = CellFacts.of(cell.spec, "best").lever
    worst = 0.0
    for u in (
        np.array([7e-3, -20e-3, 25e-3, 6 * DEG, -8 * DEG, 2 * DEG]),
        np.array([5e-3, 17e-3, -5e-3, -0.9 * DEG, -0.6 * DEG, -2 * DEG]),
    ):
        u = np.minimum(np.abs(u), 0.9 * ctl.dpm.per_path) * np.sign(u)
        for phase in np.arange(8) * 1e-3:
            with dpm_tracking(link, SimTrackerStream(cell), ctl.io):
                cell.advance(0.1)
                cell.advance_to(np.ceil(cell.now / ctl.itp) * ctl.itp + phase)
                start = cell.controller.current_pose().copy()
                final = apply_pose_error(start, u, np.eye(3))
                t_sent = cell.now
                link.dpm_write(u)
                est = MovingEstimate(
                    u, t_sent + ctl.itp / 4, ctl.itp, rate, ctl.servo_tau, lever, FLOOR, STILL
                )
                t = t_sent + 0.011
                while est.n_known < 2 and t < t_sent + 3.0:
                    cell.advance_to(t)
                    est.add(t, pose_error(cell.controller.current_pose(), final, np.eye(3)))
                    t += 1 / 29
                mean, _ = est.value()
            assert est.n_known >= 2
            worst = max(worst, float((np.abs(mean) / STILL).max()))
    assert worst <= 4.0, worst


def test_a_servo_tail_gives_where_the_decay_ends_within_its_standard_error() -> None:
    from engine.dpc.moving_estimate import TAIL_SHARE, ServoTail

    z = []
    for seed in range(40):
        rng = np.random.default_rng(seed)
        a = rng.normal(0.0, 0.1e-3, 6) * np.array([1] * 3 + [0.3] * 3)
        c = rng.normal(0.0, 2e-3, 6) * np.array([1] * 3 + [0.1] * 3)
        tail = ServoTail(0.0, TAU, FLOOR)
        times = np.arange(-0.2, 0.3, 1 / 29) + rng.uniform(0, 1 / 29)
        for t in times:
            e = a + c * np.exp(-t / TAU) * (t > 0) + rng.normal(0.0, FLOOR)
            tail.add(t, e)
        # Only the frames once the end's lag is down to TAIL_SHARE count.
        assert tail.frames == np.sum((times > 0) & (np.exp(-times / TAU) <= TAIL_SHARE))
        value = tail.value()
        assert value is not None
        mean, var = value
        z.append((mean - a) / np.sqrt(var))
    z = np.array(z)
    assert np.all(np.abs(z) < 4.0) and 0.7 < np.sqrt(np.mean(z**2)) < 1.3
    assert ServoTail(0.0, TAU, FLOOR).value() is None


def test_the_servo_tail_of_a_simulated_linear_move_ends_where_the_move_does() -> None:
    # The controller's own pose (encoders: no tracker noise, no FINE stop, which the encoders
    # do not see) through a 36 mm, 8° move on the M-20iA: the fit ends at the target, to
    # what its first-order model leaves out.
    from engine.dpc.moving_estimate import ServoTail
    from engine.geometry import apply_pose_error, pose_error
    from engine.robot.motion import Trapezoid

    cell = SimCell("m20ia", seed=0)
    link, ctl = SimRobotLink(cell), cell.spec.controller
    u = np.array([7e-3, -20e-3, 25e-3, 6 * DEG, -8 * DEG, 2 * DEG])
    target = apply_pose_error(link.read_pose(), u, np.eye(3))
    t0 = cell.now
    link.write_pr(1, target)
    link.move_pr(1, 0.1)
    lin = Trapezoid.plan(float(np.linalg.norm(u[:3])), 0.1, ctl.linear_accel)
    rot = Trapezoid.plan(float(np.linalg.norm(u[3:])), ctl.rotation_speed, ctl.rotation_accel)
    tail = ServoTail(t0 + max(lin.duration, rot.duration) + 2 * ctl.itp, ctl.servo_tau, FLOOR)
    t = t0 + 0.01
    while cell.controller.moving:
        cell.advance_to(t)
        tail.add(t, pose_error(cell.controller.current_pose(), target, np.eye(3)))
        t += 1 / 29
    value = tail.value()
    assert value is not None and tail.frames >= 3
    assert np.all(np.abs(value[0]) <= STILL), value[0] / STILL


def test_a_fine_stops_error_stays_through_the_next_move_until_that_moves_stop() -> None:
    # Why the servo tail's end is uncertain by two stops' scatter, not one: the arm's true
    # pose through the tail still carries the last FINE stop's error (a joint's offset on the
    # load side), and the move's own stop replaces it by a new one. Fitted on the true TCP
    # (no tracker noise), where the arm stands after the stop differs from the tail's end by
    # the difference of two independent stops: √2 times one stop's scatter per axis.
    from engine.dpc.moving_estimate import ServoTail
    from engine.geometry import apply_pose_error
    from engine.robot.motion import Trapezoid

    cell = SimCell("m20ia", seed=4)
    link, ctl = SimRobotLink(cell), cell.spec.controller
    sigma = cell.controller.sigma_stop
    ends = []
    for k in range(30):
        u = np.array([(-1) ** k * 12e-3, 4e-3, -3e-3, 0.0, 0.0, 0.0])
        target = apply_pose_error(link.read_pose(), u, np.eye(3))
        t0 = cell.now
        link.write_pr(1, target)
        link.move_pr(1, 0.1)
        lin = Trapezoid.plan(float(np.linalg.norm(u[:3])), 0.1, ctl.linear_accel)
        tail = ServoTail(t0 + lin.duration + 2 * ctl.itp, ctl.servo_tau, FLOOR)
        t = t0 + 0.01
        while cell.controller.moving:
            cell.advance_to(t)
            if cell.controller.moving:
                tail.add(t, cell.true_tool_pose()[:3, 3].tolist() + [0.0] * 3)
            t += 1 / 29
        value = tail.value()
        assert value is not None
        ends.append(cell.true_tool_pose()[:3, 3] - value[0][:3])
    spread = float(np.std(np.array(ends)))  # 90 samples: ±8 % on the spread
    assert 0.85 * np.sqrt(2) * sigma < spread < 1.15 * np.sqrt(2) * sigma, (spread, sigma)


def test_frames_with_other_targets_are_weighed_by_their_own_noise() -> None:
    # A pose from fewer of the tool's targets is noisier: once cleared for them, the frames
    # count by the new floor, not by the one the estimate began with.
    u = np.array([1e-3, 0, 0, 0, 0, 0])
    est = MovingEstimate(u, 0.0, 0.008, RATE, TAU, 1.8, FLOOR, STILL)
    est.clear(forget_prior=True, floor=3 * FLOOR)
    for t in (1.0, 1.0 + 1 / 29):  # two frames at rest: too few for a scatter of their own
        est.add(t, np.zeros(6))
    _, var = est.value()
    np.testing.assert_allclose(var, (3 * FLOOR) ** 2 / 2 + STILL**2, rtol=1e-6)


def test_a_servo_tail_with_a_frame_the_decay_does_not_explain_gives_no_end() -> None:
    # One frame of the tail 3 mm off (a bad frame the gate let through during the move): a
    # line through four or five frames would lean far off; none is given, and the frames at
    # rest tell where the move ended.
    from engine.dpc.moving_estimate import ServoTail

    rng = np.random.default_rng(3)
    a, c = np.full(6, 20e-6), np.full(6, 0.8e-3)
    clean, bad = ServoTail(0.0, TAU, FLOOR), ServoTail(0.0, TAU, FLOOR)
    for k, t in enumerate(np.arange(0.06, 0.3, 1 / 29)):
        e = a + c * np.exp(-t / TAU) + rng.normal(0.0, FLOOR)
        clean.add(t, e)
        bad.add(t, e + (np.array([3e-3, 0, 0, 0, 0, 0]) if k == 1 else 0.0))
    assert clean.frames == bad.frames >= 4
    assert clean.value() is not None and bad.value() is None
