"""The correction cycles on the simulated cell: convergence against ground truth, the DPM
handshake, holding on a lost model, bad settings refused before anything moves."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from engine.control import PidGains
from engine.dpc.cycles import CellFacts, run_cycle
from engine.dpc.error import teach
from engine.dpc.loop import move_pr_and_wait
from engine.dpc.settings import DpcSettings
from engine.errors import InputError
from engine.geometry import pose_from_xyzwpr_mmdeg
from engine.sim.cell import SimCell
from engine.sim.experiment import per_correction_limit, run_experiment
from engine.sim.links import SimRobotLink, SimTrackerStream

TABLE_1 = (10.5, 17.5, -5.5, -0.9, -0.6, -2.0)  # mm, deg
MM_DEG = np.array([1e-3] * 3 + [np.pi / 180] * 3)


def _away_from_taught(seed: int, e0_mmdeg=TABLE_1):
    """A cell taught where the robot stands, then the robot moved away by ``e0_mmdeg``."""
    from engine.sim.experiment import displaced

    cell = SimCell("lrmate200ic", seed=seed)
    link, stream = SimRobotLink(cell), SimTrackerStream(cell)
    taught = teach(stream)
    target = displaced(link.read_pose(), np.array(e0_mmdeg) * MM_DEG)
    move_pr_and_wait(link, stream, 1, target, 0.1)
    R_C_U = (cell.tracker.T_C_B @ cell.T_B_U_true)[:3, :3]
    return cell, link, stream, taught, R_C_U


@pytest.mark.parametrize("mode", ["dpm", "pr"])
def test_cycle_converges_from_table_1(mode: str) -> None:
    r = run_experiment("lrmate200ic", mode=mode, initial_error_mmdeg=TABLE_1, seed=1)
    assert r["converged"] and r["reason"] == "converged"
    assert r["corrections"] >= 1  # PR mode corrects the full error: one move can do
    measured = np.abs(r["final_error_measured"])
    assert np.all(measured[:3] <= 0.050) and np.all(measured[3:] <= 0.050)
    # Ground truth: the simulated TriCal and the true pose agree that the tool is back
    # (the measurement's own noise, about 0.01 mm after equation 5, allows a little more).
    true = np.abs(r["final_error_true"])
    assert np.all(true[:3] <= 0.080) and np.all(true[3:] <= 0.050)
    np.testing.assert_allclose(np.linalg.norm(r["trical_mm"]), np.linalg.norm(true[:3]), atol=0.01)


def test_time_series_recorded() -> None:
    r = run_experiment("lrmate200ic", initial_error_mmdeg=TABLE_1, seed=2)
    rec = r["record"].arrays()
    assert len(rec["t"]) >= r["corrections"] and np.all(np.diff(rec["t"]) > 0)
    # The first estimate shows the initial error (the arm moves it by a relative jog).
    np.testing.assert_allclose(rec["error"][0][:3] * 1e3, TABLE_1[:3], atol=0.3)
    # The true error follows the measured one.
    assert np.linalg.norm(rec["truth"][-1][:3] - rec["error"][-1][:3]) < 0.05e-3


def test_dpm_offsets_stay_within_the_limits() -> None:
    r = run_experiment("lrmate200ic", algorithm="paper", initial_error_mmdeg=TABLE_1, seed=3)
    cell = SimCell("lrmate200ic")
    limit = per_correction_limit(cell, DpcSettings()) * np.array([1e3] * 3 + [180 / np.pi] * 3)
    assert np.all(np.array(r["max_offset"]) <= limit + 1e-3)  # reported to 4 decimals


def test_lost_workpiece_holds_the_robot() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    link, stream = SimRobotLink(cell), SimTrackerStream(cell)
    taught = teach(stream)
    link.write_pr(1, link.read_pose() @ pose_from_xyzwpr_mmdeg([0, 5, 0, 0, 0, 0]))
    link.move_pr(1, 0.1)
    while not link.motion_done():
        pass
    before = link.read_pose()
    cell.move_workpiece(cell.T_B_W @ pose_from_xyzwpr_mmdeg([0, 0, -3000, 0, 0, 0]))  # away
    settings = DpcSettings(timeout=1.5)
    result = run_cycle(
        link,
        stream,
        taught,
        (cell.tracker.T_C_B @ cell.T_B_U_true)[:3, :3],
        settings,
        CellFacts.of(cell.spec),
    )
    assert not result.converged and result.reason.startswith("timeout: workpiece lost (")
    assert result.corrections == 0
    # Nothing was sent: the pose moves only by the servo settling inside its FINE band.
    np.testing.assert_allclose(link.read_pose(), before, atol=5e-6)
    assert not cell.controller.dpm.enabled  # tracking ended by the handshake
    assert not link.get_do(cell.spec.controller.io.do_ready)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"tolerance_pos": 0.0}, "tolerance_pos"),
        ({"tolerance_rot": float("nan")}, "tolerance_rot"),
        ({"mode": "fast"}, "mode"),
        ({"filter": "kalmann"}, "filter"),
        ({"filter_length": 0}, "filter length"),
        ({"timeout": -1.0}, "timeout"),
    ],
)
def test_bad_settings_refused(kwargs: dict, message: str) -> None:
    with pytest.raises(InputError, match=message):
        DpcSettings(**kwargs)


def test_bad_gains_and_initial_error_refused_before_anything_moves() -> None:
    with pytest.raises(InputError, match="Kp"):
        DpcSettings(gains=PidGains(kp=-1.0))
    with pytest.raises(InputError, match="initial error"):
        run_experiment("lrmate200ic", initial_error_mmdeg=(1, 2, 3))


def test_gains_the_loop_cannot_run_with_are_refused_before_anything_moves() -> None:
    # Each gain is in its own range, but together they make the loop unstable: refused by
    # the experiment before the robot is moved, and by the cycle itself before DPM starts.
    unstable = DpcSettings(gains=PidGains(kp=1.5, kd=0.3))
    with pytest.raises(InputError, match="unstable"):
        run_experiment("lrmate200ic", settings=unstable)
    cell, link, stream, taught, R_C_U = _away_from_taught(2)
    before = link.read_pose()
    with pytest.raises(InputError, match="spectral radius"):
        run_cycle(link, stream, taught, R_C_U, unstable, CellFacts.of(cell.spec))
    assert not cell.controller.dpm.enabled and not link.get_do(cell.spec.controller.io.do_ready)
    # Nothing was sent: the pose moves only by the servo settling inside its FINE band.
    np.testing.assert_allclose(link.read_pose(), before, atol=5e-6)
    # Stable, but an error of one tolerance would already ask for more than DPM applies
    # between two estimates (a cell whose DPM limit is 0.02 mm a block).
    tight = np.array([0.02e-3] * 3 + [np.radians(0.05)] * 3)
    with pytest.raises(InputError, match=r"X ask for 0\.0375 mm"):
        DpcSettings(gains=PidGains(kp=0.75)).check_loop(tight, 29.0)
    tight[:3] = 0.04e-3  # 0.75 × 0.05 mm = 0.0375 mm fits
    DpcSettings(gains=PidGains(kp=0.75)).check_loop(tight, 29.0)


@pytest.mark.parametrize("mode", ["dpm", "pr"])
def test_stepwise_cycle_converges_with_few_corrections(mode: str) -> None:
    cell, link, stream, taught, R_C_U = _away_from_taught(5)
    settings = DpcSettings(
        mode=mode, filter="stepwise", filter_length=30, pr_speed=0.1, pr_settle=0.05
    )
    facts = replace(
        CellFacts.of(cell.spec, "best"), frame_sigma=np.array([20e-6] * 3 + [2.6e-4] * 3)
    )
    result = run_cycle(link, stream, taught, R_C_U, settings, facts)
    assert result.converged and 1 <= result.corrections <= 6
    assert np.all(np.abs(result.final_error) <= settings.tolerance)


def test_the_papers_task_inserts_the_pin() -> None:
    r = run_experiment("lrmate200ic", initial_error_mmdeg=TABLE_1, seed=6, insert=True)
    assert r["converged"]
    ins = r["insertion"]
    assert ins["clearance_mm"] == pytest.approx(0.05)
    # The verdict follows the true pose: it fits exactly when the pin's axis is inside.
    assert ins["fits"] == (ins["max_offset_mm"] <= ins["clearance_mm"])


def test_handshake_cleared_when_the_cycle_cannot_start() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    link, stream = SimRobotLink(cell), SimTrackerStream(cell)
    taught = teach(stream)
    link.write_pr(1, link.read_pose() @ pose_from_xyzwpr_mmdeg([0, 60, 0, 0, 0, 0]))
    link.move_pr(1, 0.02)  # moving for 3 s: the TP program cannot start tracking
    io = cell.spec.controller.io
    settings = DpcSettings()
    result = run_cycle(
        link,
        stream,
        taught,
        (cell.tracker.T_C_B @ cell.T_B_U_true)[:3, :3],
        settings,
        CellFacts.of(cell.spec),
    )
    # Ended by name in the safe state: the move held, the handshake cleared, nothing sent.
    assert not result.converged and "DO[101] did not become True" in result.reason
    assert result.safe_state.startswith("held") and "NOT" not in result.safe_state
    assert result.corrections == 0
    assert not cell.controller.moving  # held
    assert not cell.controller.di.get(io.di_start) and not cell.controller.di.get(io.di_finish)
    while not link.motion_done():
        pass
    cell.advance(0.1)
    assert not cell.controller.dpm.enabled  # no tracking started behind the PC's back


def test_tp_program_accepts_tracking_already_on() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    link = SimRobotLink(cell)
    link.dpm_enable()
    link.set_di(cell.spec.controller.io.di_start, True)
    cell.advance(0.05)
    assert link.get_do(cell.spec.controller.io.do_ready) and link.alarm() is None


def test_initial_error_beyond_the_dpm_path_limit_refused() -> None:
    with pytest.raises(InputError, match="max offset per path"):
        run_experiment("lrmate200ic", initial_error_mmdeg=(60, 0, 0, 0, 0, 0))


def test_a_sliding_window_under_streamed_offsets_refused() -> None:
    with pytest.raises(InputError, match="oscillates"):
        DpcSettings(mode="dpm", filter="sliding")
    with pytest.raises(InputError, match="not a pose filter"):
        DpcSettings(mode="dpm", filter="stepwise").make_filter()


@pytest.mark.parametrize("robot", ["lrmate200ic", "m20ia"])
def test_the_cells_frame_noise_floors_are_current(robot: str) -> None:
    # The stepwise cycle's floor under the measured scatter must be what the cell's tracker
    # really gives (a stale, larger floor slows every cycle; a smaller one overstates
    # confidence on two or three frames).
    from engine.cell.description import load_cell
    from engine.sim.experiment import frame_noise

    floor = load_cell(robot).dpc["best"].frame_sigma
    assert floor is not None
    measured = np.mean([frame_noise(robot, seed=s) for s in (0, 1)], axis=0)
    np.testing.assert_allclose(floor, measured, rtol=0.1)


@pytest.mark.parametrize(
    ("mode", "algorithm"), [("dpm", "paper"), ("pr", "paper"), ("dpm", "best")]
)
def test_a_desired_pose_out_of_reach_is_refused_before_anything_moves(
    mode: str, algorithm: str
) -> None:
    from engine.dpc.cycles import CellFacts, run_cycle
    from engine.dpc.settings import preset

    cell = SimCell("lrmate200ic", seed=0)
    link, stream = SimRobotLink(cell), SimTrackerStream(cell)
    taught = teach(stream, 30)
    # The cube is carried 0.8 m sideways (still in the tracker's view): the taught pose would
    # put the tool beyond the arm's 0.7 m reach.
    moved = cell.T_B_W.copy()
    moved[:3, 3] += [0.0, 0.8, 0.0]
    cell.move_workpiece(moved)
    settings = preset(cell.spec, algorithm, mode)  # type: ignore[arg-type]
    before = link.read_pose()
    R_C_U = (cell.tracker.T_C_B @ cell.T_B_U_true)[:3, :3]
    with pytest.raises(InputError, match="out of the robot's reach"):
        run_cycle(link, stream, taught, R_C_U, settings, CellFacts.of(cell.spec, algorithm))
    np.testing.assert_allclose(link.read_pose(), before, atol=5e-6)
    assert cell.controller.alarm is None and not cell.controller.dpm.enabled


def test_check_reach_says_why_and_raises_no_alarm() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    link = SimRobotLink(cell)
    here = link.read_pose()
    assert link.check_reach(here) is None
    far = here.copy()
    far[:3, 3] += [2.0, 0.0, 0.0]
    assert "not reachable" in str(link.check_reach(far))
    assert cell.controller.alarm is None


@pytest.mark.parametrize(
    ("robot", "mode"), [(r, m) for r in ("lrmate200ic", "m20ia") for m in ("dpm", "pr")]
)
def test_the_projects_cycle_ends_truly_inside_and_sooner(robot: str, mode: str) -> None:
    # The simulation's ground truth, not the cycle's own estimate: for initial errors of the
    # paper's size the project's cycle ends with the true tool inside the tolerance, and
    # takes less simulated time than the paper's algorithm on the same draws.
    from engine.bench.dpc import ROBOTS, initial_error

    times: dict[str, list[float]] = {"paper": [], "best": []}
    for k in range(3):
        e0 = initial_error(ROBOTS[robot], np.random.default_rng([k, 17]))
        for algorithm in ("paper", "best"):
            r = run_experiment(
                robot, mode=mode, algorithm=algorithm, initial_error_mmdeg=e0, seed=k
            )
            assert r["converged"], r["reason"]
            times[algorithm].append(r["time_to_tolerance_s"])
            if algorithm == "best":
                assert np.all(np.abs(r["final_error_true"]) <= 0.050), r["final_error_true"]
    assert np.median(times["best"]) < np.median(times["paper"])


def test_gains_stable_per_block_but_not_over_a_pr_move_are_refused() -> None:
    # Kp 0.75 with Ki 3 1/s is stable at one correction every block (0.34 s), but a PR
    # correction takes a move and the settling: at 1.2 s between corrections the same gains
    # oscillate (radius 2.2). Refused before anything moves.
    from engine.control import closed_loop_radius

    gains = PidGains(kp=0.75, ki=3.0)
    assert closed_loop_radius(gains, 10 / 29)[0] < 1 < closed_loop_radius(gains, 1.2)[0]
    settings = DpcSettings(mode="pr", gains=gains, pr_speed=0.02, pr_settle=0.5)
    with pytest.raises(InputError, match="between corrections"):
        run_experiment("lrmate200ic", mode="pr", settings=settings)


def test_a_cube_nudged_below_one_frames_noise_is_found_out() -> None:
    # Between teaching and the cycle the cube turns by 0.08° about its targets' centroid:
    # under the 0.17° a single frame must jump to look like a move on this cell, but through
    # the 180 mm lever 0.25 mm at the TCP. Holding the taught rotation would converge onto
    # the old pose; the cycle's frames depart from it, the cycle averages afresh, and ends
    # with the true tool inside the tolerance of the nudged cube.
    from engine.dpc.cycles import CellFacts, run_cycle
    from engine.dpc.settings import preset
    from engine.geometry import exp_so3, invert_transform, make_transform, pose_error
    from engine.sim.experiment import displaced, workpiece_centroid

    cell = SimCell("lrmate200ic", seed=1)
    link, stream = SimRobotLink(cell), SimTrackerStream(cell)
    c = workpiece_centroid(cell.spec)
    taught = teach(stream, workpiece_centroid=c)
    T_W_T = invert_transform(cell.T_B_W) @ cell.true_tool_pose()
    axis = np.cross(T_W_T[:3, 3] - c, [0.0, 0.0, 1.0])
    about = make_transform(np.eye(3), c)
    turn = make_transform(exp_so3(axis / np.linalg.norm(axis) * np.radians(0.08)), np.zeros(3))
    cell.move_workpiece(cell.T_B_W @ about @ turn @ invert_transform(about))
    start = displaced(link.read_pose(), np.array([1e-3, 1e-3, 1e-3, 0.0035, 0.0017, 0.0017]))
    move_pr_and_wait(link, stream, 1, start, 0.1)
    settings = preset(cell.spec, "best", "dpm")
    R_C_U = (cell.tracker.T_C_B @ cell.T_B_U_true)[:3, :3]
    r = run_cycle(link, stream, taught, R_C_U, settings, CellFacts.of(cell.spec, "best"))
    true = pose_error(cell.true_tool_pose(), cell.T_B_W @ T_W_T, cell.T_B_U_true[:3, :3])
    assert r.converged, r.reason
    assert np.all(np.abs(true[:3]) <= 0.050e-3) and np.all(np.abs(true[3:]) <= np.radians(0.05))


def test_the_stepwise_cycle_refuses_a_pose_taught_over_too_few_frames() -> None:
    from engine.dpc.cycles import CellFacts, run_cycle
    from engine.dpc.settings import preset

    cell = SimCell("lrmate200ic", seed=0)
    link, stream = SimRobotLink(cell), SimTrackerStream(cell)
    taught = teach(stream, 5)
    R_C_U = (cell.tracker.T_C_B @ cell.T_B_U_true)[:3, :3]
    settings = preset(cell.spec, "best", "dpm")
    with pytest.raises(InputError, match="at least 10 frames"):
        run_cycle(link, stream, taught, R_C_U, settings, CellFacts.of(cell.spec, "best"))
    assert not cell.controller.dpm.enabled


@pytest.mark.parametrize("algorithm", ["paper", "best"])
def test_a_cycle_holds_while_the_workpiece_is_hidden_and_resumes(algorithm: str) -> None:
    # Someone walks between the tracker and the cube for a second, early in the cycle: no
    # correction is sent on the frames without it, and the cycle carries on once it is back.
    from engine.dpc.cycles import CellFacts, run_cycle
    from engine.dpc.settings import preset

    cell, link, _stream, taught, R_C_U = _away_from_taught(6)
    here, away = cell.T_B_W.copy(), cell.T_B_W @ pose_from_xyzwpr_mmdeg([0, 0, -3000, 0, 0, 0])
    hidden: list[bool] = []

    t_begin = cell.now

    class Walker(SimTrackerStream):
        def next_frame(self, timeout=None):  # type: ignore[override]
            t = cell.now - t_begin
            cell.move_workpiece(away if 0.3 <= t < 1.3 else here)
            frame = super().next_frame(timeout)
            hidden.append(frame.pose("workpiece") is None)
            return frame

    sent_while_hidden = []
    link_write = link.dpm_write

    def watched_write(u):  # type: ignore[no-untyped-def]
        sent_while_hidden.append(bool(hidden and hidden[-1]))
        link_write(u)

    link.dpm_write = watched_write  # type: ignore[method-assign]
    settings = preset(cell.spec, algorithm, "dpm")
    result = run_cycle(
        link, Walker(cell), taught, R_C_U, settings, CellFacts.of(cell.spec, algorithm)
    )
    assert sum(hidden) >= 20  # hidden for most of the second
    assert result.converged, result.reason
    assert not any(sent_while_hidden)


def test_the_stepwise_cycle_holds_a_dwell() -> None:
    # With a dwell, convergence is declared only once the confirmed estimate has stayed
    # inside that long; the time to tolerance is when it got there.
    from engine.bench.dpc import ROBOTS, initial_error

    e0 = initial_error(ROBOTS["lrmate200ic"], np.random.default_rng([0, 17]))
    base = run_experiment("lrmate200ic", algorithm="best", initial_error_mmdeg=e0, seed=0)
    from engine.dpc.settings import preset
    from engine.sim.cell import SimCell as _Cell

    settings = replace(preset(_Cell("lrmate200ic").spec, "best", "dpm"), dwell=0.5)
    held = run_experiment(
        "lrmate200ic", algorithm="best", initial_error_mmdeg=e0, seed=0, settings=settings
    )
    assert base["converged"] and held["converged"]
    t = held["record"].t
    assert t[-1] - held["time_to_tolerance_s"] >= 0.5 - 1e-9
    assert np.all(np.abs(held["final_error_true"]) <= 0.050)


@pytest.mark.parametrize("robot", ["lrmate200ic", "m20ia"])
def test_the_servo_decay_after_a_small_dpm_step_is_as_the_stepwise_cycle_models_it(
    robot: str,
) -> None:
    # The stepwise cycle subtracts u·exp(-(t - t_sent - itp/4)/τ) from frames after a
    # one-period step u, and trusts it to |u|·(itp/τ)·exp(-Δt/τ) (the decay begins a quarter
    # period after sending, give or take one). The simulated arm must be inside that bound.
    cell = SimCell(robot, seed=0)
    link = SimRobotLink(cell)
    ctl = cell.spec.controller
    tau, itp = ctl.servo_tau, ctl.itp
    link.set_di(ctl.io.di_start, True)
    while not link.get_do(ctl.io.do_ready):
        cell.advance(itp)
    for phase in (0.0, 0.003, 0.0061):
        cell.advance(0.4 + phase)
        u = np.array([0.08e-3, -0.05e-3, 0.03e-3, 0.0, 0.0, 0.0])
        t_sent = cell.now
        link.dpm_write(u)
        samples = []
        for _ in range(40):
            cell.advance(0.003)
            samples.append((cell.now - t_sent - itp / 4, cell.true_tool_pose()[:3, 3].copy()))
        cell.advance(0.5)
        final = cell.true_tool_pose()[:3, 3]
        size = np.linalg.norm(u[:3])
        for dt, p in samples:
            if dt < 2 * itp:
                continue
            model = size * np.exp(-dt / tau)
            assert abs(np.linalg.norm(final - p) - model) <= size * itp / tau * np.exp(-dt / tau)


@pytest.mark.parametrize("algorithm", ["paper", "best"])
def test_a_cycle_whose_corrections_make_it_worse_aborts(algorithm: str) -> None:
    # The user frame given to the cycle is turned 180° about its z axis (a wrongly probed
    # frame): every X and Y correction goes the wrong way, the error grows, and the cycle
    # ends "diverged", or at its envelope (the first error plus 5 mm), whichever comes first,
    # instead of driving the tool away until the timeout.
    from engine.dpc.cycles import CellFacts, run_cycle
    from engine.dpc.settings import preset
    from engine.geometry import rot_z

    cell, link, stream, taught, R_C_U = _away_from_taught(7, e0_mmdeg=(2, 3, 0, 0, 0, 0))
    wrong = R_C_U @ rot_z(np.pi)
    settings = preset(cell.spec, algorithm, "dpm")
    result = run_cycle(link, stream, taught, wrong, settings, CellFacts.of(cell.spec, algorithm))
    assert result.reason.startswith(("diverged", "envelope")), result.reason
    assert not cell.controller.dpm.enabled
    assert result.envelope is not None
    assert np.all(result.max_offset <= result.envelope + 1e-9)


@pytest.mark.parametrize(
    ("mode", "algorithm"), [("dpm", "paper"), ("pr", "paper"), ("dpm", "best"), ("pr", "best")]
)
def test_the_operators_stop_ends_a_cycle_at_the_next_frame(mode: str, algorithm: str) -> None:
    # Stop is set at the cycle's first estimate: it ends at once with that reason, DPM
    # tracking ended (the TP program back to waiting), the robot at rest and no alarm.
    import threading

    from engine.dpc.cycles import CellFacts, run_cycle
    from engine.dpc.settings import preset

    cell, link, stream, taught, R_C_U = _away_from_taught(3, e0_mmdeg=(2, 3, -1, 0.3, 0, 0))
    stop = threading.Event()
    settings = preset(cell.spec, algorithm, mode)
    result = run_cycle(
        link,
        stream,
        taught,
        R_C_U,
        settings,
        CellFacts.of(cell.spec, algorithm),
        observer=lambda *_: (stop.set(), {})[1],
        stop=stop,
    )
    assert result.reason == "stopped by the operator" and not result.converged
    assert result.corrections <= 1
    assert not cell.controller.dpm.enabled and cell.controller.alarm is None
    while not link.motion_done():  # a move already sent completes
        stream.next_frame()
