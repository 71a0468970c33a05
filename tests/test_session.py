"""The live session: a cycle on a fresh session is ``dpc run``'s, bad input never reaches the
cell, one command at a time, E-STOP and Stop, jogging and teaching, the snapshot, the history."""

from __future__ import annotations

import io
import json
import math
import re
import threading
import time
import zipfile
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from engine.control.pid import PidGains
from engine.dpc.settings import DpcSettings
from engine.errors import InputError
from engine.geometry import (
    invert_transform,
    pose_from_xyzwpr_mmdeg,
    rot_x,
    xyzwpr_mmdeg_from_pose,
)
from engine.session import RunHistory, Session, SessionBusy, Snapshot
from engine.session.live import TRAIL_POINTS, WINDOW, LiveTrace, Ring
from engine.sim.experiment import run_experiment
from engine.sim.options import SimOptions

RESULT_KEYS = (
    "converged",
    "reason",
    "time_to_tolerance_s",
    "corrections",
    "final_error_measured",
    "final_error_true",
    "trical_mm",
)
REPEATABILITY_MM = 0.02  # the LR Mate's ISO 9283 RP (robots/lrmate200ic.toml)


@pytest.fixture
def session() -> Iterator[Session]:
    s = Session(seed=1, realtime=False)
    yield s
    s.close()


@pytest.fixture
def ran(session: Session) -> Session:
    """A session with one cycle recorded."""
    _run(session, session.start_cycle)
    assert len(session.history) == 1
    return session


@pytest.fixture(scope="module")
def ran_shared() -> Iterator[Session]:
    """One session with one cycle recorded, for the tests that must leave it unchanged."""
    s = Session(seed=1, realtime=False)
    _run(s, s.start_cycle)
    yield s
    s.close()


def _state(s: Session) -> tuple:
    """What a command that reached the cell would change."""
    snap = s.snapshot()
    return (
        s.exp.cell.now,
        snap.T_B_W.tobytes(),
        snap.pendant_mmdeg.tobytes(),
        tuple(t.name for t in snap.taught),
        snap.selected,
        id(snap.settings),
        snap.alarm,
        len(s.history),
        tuple(e.number for e in snap.events),
    )


def _run(s: Session, command: Callable[..., object], *args: object, **kwargs: object) -> Snapshot:
    """Submit ``command(*args, **kwargs)`` and wait until it has ended and its last snapshot
    is published (`wait_idle` alone may return before that: see
    test_wait_idle_returns_after_the_final_snapshot)."""
    n0 = s.snapshot().number
    command(*args, **kwargs)
    return _settled(s, n0)


def _settled(s: Session, n0: int) -> Snapshot:
    """Wait for the session to be idle with a snapshot newer than number ``n0`` published
    after the command ended (while one runs, snapshots show it busy)."""
    assert s.wait_idle()
    _wait_for(lambda: s.snapshot().number > n0 and s.snapshot().busy is None)
    return s.snapshot()


def _wait_for(predicate: Callable[[], bool], timeout: float = 30.0) -> None:
    """Poll ``predicate`` (no timing is asserted: the timeout only guards a hang)."""
    tick = threading.Event()
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "condition not reached"
        tick.wait(0.001)


# -- a cycle on a fresh session is dpc run's --------------------------------------------


@pytest.mark.parametrize(
    ("mode", "algorithm"), [("dpm", "paper"), ("pr", "paper"), ("dpm", "best"), ("pr", "best")]
)
@pytest.mark.parametrize("seed", [0, 5])
def test_fresh_session_cycle_equals_run_experiment(seed: int, mode: str, algorithm: str) -> None:
    """A cycle on a fresh session reports exactly what run_experiment does with the same seed."""
    expected = run_experiment("lrmate200ic", seed=seed, mode=mode, algorithm=algorithm)
    s = Session(seed=seed, mode=mode, algorithm=algorithm, realtime=False)
    try:
        _run(s, s.start_cycle)
        last = s.snapshot().last_run
        assert last is not None
        for key in RESULT_KEYS:
            assert last.report[key] == expected[key], key
        report = s.history.entries()[-1].report
        assert {k: report[k] for k in RESULT_KEYS} == {k: expected[k] for k in RESULT_KEYS}
        assert last.number == 1 and last.mode == mode and last.algorithm == algorithm
        assert last.final_error_true == tuple(expected["final_error_true"])
    finally:
        s.close()


def test_reset_gives_a_fresh_cell_and_keeps_the_history(ran: Session) -> None:
    """After reset(seed=s) a cycle equals run_experiment(seed=s); the earlier run is kept."""
    first = ran.history.get(1).report
    _run(ran, ran.reset, seed=4)
    assert ran.snapshot().sim is not None and ran.snapshot().sim.seed == 4
    assert [t.name for t in ran.snapshot().taught] == ["P1"]
    _run(ran, ran.start_cycle)
    expected = run_experiment("lrmate200ic", seed=4)
    assert len(ran.history) == 2 and ran.history.get(1).report is first
    last = ran.history.get(2).report
    assert {k: last[k] for k in RESULT_KEYS} == {k: expected[k] for k in RESULT_KEYS}


def test_same_seed_and_commands_give_the_same_session() -> None:
    """Two sessions given one seed and the same commands record identical runs."""
    reports = []
    for _ in range(2):
        s = Session(seed=6, realtime=False)
        try:
            _run(s, s.jog, "user", "X", 3.0)
            _run(s, s.teach)
            s.select(0)
            _run(s, s.start_cycle)
            reports.append(s.history.get(1).report)
        finally:
            s.close()
    assert reports[0] == reports[1]


# -- bad input raises at once and changes nothing -----------------------------------------


@pytest.mark.parametrize(
    "command",
    [
        pytest.param(lambda s: s.move_workpiece([math.nan, 0, 0, 0, 0, 0]), id="move-nan"),
        pytest.param(lambda s: s.move_workpiece([0, 0, math.inf, 0, 0, 0]), id="move-inf"),
        pytest.param(lambda s: s.move_workpiece([0, 0, 0, 0, 0]), id="move-5-numbers"),
        pytest.param(lambda s: s.move_workpiece("far"), id="move-text"),
        pytest.param(lambda s: s.move_workpiece([301, 0, 0, 0, 0, 0]), id="move-301mm"),
        pytest.param(lambda s: s.move_workpiece([0, 0, 0, 0, -45.5, 0]), id="move-45.5deg"),
        pytest.param(lambda s: s.jog("user", "X", 0.0), id="jog-zero"),
        pytest.param(lambda s: s.jog("user", "X", 50.5), id="jog-50.5mm"),
        pytest.param(lambda s: s.jog("tool", "W", -10.5), id="jog-10.5deg"),
        pytest.param(lambda s: s.jog("user", "Y", math.nan), id="jog-nan"),
        pytest.param(lambda s: s.jog("user", "Y", True), id="jog-bool"),
        pytest.param(lambda s: s.jog("user", "Y", "5"), id="jog-text"),
        pytest.param(lambda s: s.jog("user", "Q", 1.0), id="jog-axis"),
        pytest.param(lambda s: s.jog("world", "X", 1.0), id="jog-frame"),
        pytest.param(lambda s: s.teach("P1"), id="teach-duplicate"),
        pytest.param(lambda s: s.teach(" P1 "), id="teach-duplicate-padded"),
        pytest.param(lambda s: s.teach(""), id="teach-empty"),
        pytest.param(lambda s: s.teach("x" * 33), id="teach-33-chars"),
        pytest.param(lambda s: s.select(1), id="select-out-of-range"),
        pytest.param(lambda s: s.select(-1), id="select-negative"),
        pytest.param(lambda s: s.select(True), id="select-bool"),
        pytest.param(lambda s: s.move_to_taught(0), id="move-to-P1-without-robot"),
        pytest.param(lambda s: s.move_to_taught(3), id="move-to-missing"),
        pytest.param(lambda s: s.reset(seed=-1), id="reset-seed-negative"),
        pytest.param(lambda s: s.reset(seed=True), id="reset-seed-bool"),
        pytest.param(lambda s: s.reset(seed=1.5), id="reset-seed-float"),
        pytest.param(lambda s: s.reset(initial_error_mmdeg=[60, 0, 0, 0, 0, 0]), id="reset-e0"),
        pytest.param(
            lambda s: s.configure(DpcSettings(gains=PidGains(kp=-0.5))), id="gains-negative"
        ),
        pytest.param(
            lambda s: s.configure(DpcSettings(gains=PidGains(kp=1.0, ki=50.0))),
            id="gains-unstable",
        ),
        pytest.param(lambda s: s.configure(DpcSettings(timeout=-1.0)), id="timeout-negative"),
        pytest.param(lambda s: s.configure("fast"), id="settings-text"),
        pytest.param(lambda s: s.configure(insert="yes"), id="insert-text"),
        pytest.param(lambda s: s.load_preset("fastest"), id="preset-unknown"),
        pytest.param(lambda s: s.load_preset("paper", mode="jog"), id="preset-mode"),
    ],
)
def test_bad_input_raises_and_changes_nothing(
    ran_shared: Session, command: Callable[[Session], None]
) -> None:
    """Bad input raises InputError in the caller; nothing is queued and the cell, its taught
    poses, settings and the run already recorded are unchanged."""
    s = ran_shared
    before = _state(s)
    (run,) = s.history.entries()
    with pytest.raises(InputError):
        command(s)
    assert s.busy is None and s.wait_idle(timeout=1.0)
    assert _state(s) == before
    assert s.history.entries() == (run,)


@pytest.mark.parametrize(
    "kwargs",
    [{"speed": 0.0}, {"speed": math.nan}, {"mode": "jog"}, {"options": 2.0}, {"seed": -1}],
)
def test_bad_session_arguments_raise(kwargs: dict) -> None:
    """A session is not made from an invalid speed, mode, options or seed."""
    with pytest.raises(InputError):
        Session(realtime=False, **kwargs)


def test_configure_takes_valid_settings(session: Session) -> None:
    """Valid settings are shown (once published) with their algorithm name and the insert
    flag."""
    settings = DpcSettings(gains=PidGains(kp=0.5), dwell=0.5)
    session.configure(settings, algorithm="custom", insert=True)
    assert session.wait_idle()
    snap = session.snapshot()
    assert snap.settings is settings and snap.algorithm == "custom" and snap.insert is True
    loaded = session.load_preset("best", mode="pr")
    assert session.wait_idle()
    assert session.snapshot().settings is loaded and loaded.mode == "pr"
    assert loaded.filter == "stepwise" and session.snapshot().algorithm == "best"


def test_wait_idle_returns_after_the_final_snapshot() -> None:
    """Once wait_idle() returns, snapshot() shows what the command did (here: the pose taught)."""
    s = Session(seed=0, realtime=False)
    publish = s._publish
    gate = threading.Event()

    def late_publish() -> None:
        # The cell's thread publishing at the end of a command is scheduled late (as the OS may).
        if threading.current_thread() is s.worker._thread and s.busy is None:
            gate.wait(10.0)
        publish()

    s._publish = late_publish  # type: ignore[method-assign]
    try:
        s.teach()
        assert s.wait_idle()
        names = [t.name for t in s.snapshot().taught]
    finally:
        gate.set()
        s.close()
    assert names == ["P1", "P2"]


def test_closed_session_refuses_commands() -> None:
    """After close() commands raise InputError; closing twice is harmless."""
    s = Session(realtime=False)
    s.close()
    s.close()
    with pytest.raises(InputError, match="closed"):
        s.start_cycle()
    with pytest.raises(InputError, match="closed"):
        s.jog("user", "X", 1.0)


# -- one command at a time; Stop and E-STOP -------------------------------------------


def test_busy_session_refuses_commands_and_stop_ends_the_cycle() -> None:
    """While a cycle runs every other command raises SessionBusy (an InputError); Stop ends
    the cycle, recorded as not converged, stopped by the operator."""
    assert issubclass(SessionBusy, InputError)
    s = Session(seed=2, realtime=True, speed=1.0)  # a cycle takes seconds of wall time
    try:
        s.start_cycle()
        for command in (
            s.teach,
            s.start_cycle,
            s.reset_alarm,
            s.pivot_tcp,
            lambda: s.jog("user", "X", 1.0),
            lambda: s.move_workpiece([1, 0, 0, 0, 0, 0]),
            lambda: s.reset(seed=3),
        ):
            with pytest.raises(SessionBusy):
                command()
        _wait_for(lambda: s.busy == "Correction cycle")
        _run(s, s.stop)
        assert [t.name for t in s.snapshot().taught] == ["P1"]  # the teach never ran
        (run,) = s.history.entries()
        assert run.report["converged"] is False
        assert run.report["reason"] == "stopped by the operator"
        assert s.snapshot().last_run.reason == "stopped by the operator"
        assert s.snapshot().alarm is None
        assert s.snapshot().events[-1].level == "warning"
    finally:
        s.close()


def test_estop_during_a_cycle_ends_it_in_alarm() -> None:
    """E-STOP during a cycle ends it (reason names E-STOP), records it, leaves SRVO-001 until
    Reset."""
    s = Session(seed=2, realtime=True, speed=1.0)
    try:
        s.start_cycle()
        _wait_for(lambda: len(s.snapshot().plots.t_estimates) > 0)  # the loop runs
        _run(s, s.estop)
        (run,) = s.history.entries()
        assert run.report["converged"] is False
        assert run.report["reason"].startswith("E-STOP (SRVO-001)")
        snap = s.snapshot()
        assert snap.alarm is not None and snap.alarm.startswith("SRVO-001")
        assert any(e.level == "error" and e.title == "E-STOP" for e in snap.events)
        with pytest.raises(InputError, match="Reset"):
            s.start_cycle()
        _run(s, s.reset_alarm)
        assert s.snapshot().alarm is None
    finally:
        s.close()


def test_estop_right_after_start_is_recorded() -> None:
    """E-STOP pressed as the cycle starts still ends it as a recorded, E-STOP run."""
    s = Session(seed=2, realtime=True, speed=1.0)
    try:
        n0 = s.snapshot().number
        s.start_cycle()
        _wait_for(lambda: s.busy == "Correction cycle")
        s.estop()  # the DPM handshake takes a few frames: the E-STOP lands in it
        _settled(s, n0)
        assert s.snapshot().alarm is not None
        assert not any("failed" in e.title for e in s.snapshot().events)
        (run,) = s.history.entries()
        assert run.report["converged"] is False
        assert "E-STOP" in run.report["reason"]
    finally:
        s.close()


def test_estop_on_an_idle_session(ran: Session) -> None:
    """E-STOP at rest raises SRVO-001; start, jog, teach, move and pivot are refused naming
    Reset, nothing moves; Reset clears it and a cycle runs again."""
    _run(ran, ran.estop)
    snap = ran.snapshot()
    assert snap.alarm == "SRVO-001 Operator panel E-stop"
    before = _state(ran)
    for command in (
        ran.start_cycle,
        lambda: ran.jog("user", "X", 1.0),
        ran.teach,
        ran.pivot_tcp,
        ran.jog_over_hole,
    ):
        with pytest.raises(InputError, match="Reset"):
            command()
    assert ran.busy is None and ran.wait_idle(timeout=1.0)
    assert _state(ran) == before
    _run(ran, ran.reset_alarm)
    assert ran.snapshot().alarm is None
    _run(ran, ran.start_cycle)
    assert len(ran.history) == 2 and ran.history.get(2).report["converged"]


# -- jogging, teaching, the cube ----------------------------------------------------------


def test_user_frame_jog_moves_the_pendant_along_the_axis(session: Session) -> None:
    """A user-frame jog X +5 mm moves the pendant's X by 5 mm; Y, Z, W, P, R stay."""
    before = session.snapshot().pendant_mmdeg
    _run(session, session.jog, "user", "X", 5.0)
    after = session.snapshot().pendant_mmdeg
    expected = before + np.array([5.0, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(after[:3], expected[:3], atol=REPEATABILITY_MM)
    np.testing.assert_allclose(after[3:], expected[3:], atol=1e-4)


def test_user_frame_rotation_jog_turns_about_the_tcp(session: Session) -> None:
    """A user-frame jog W +1° turns the tool by Rx(1°) in the user frame, the TCP staying."""
    before = session.snapshot().pendant_mmdeg
    _run(session, session.jog, "user", "W", 1.0)
    after = session.snapshot().pendant_mmdeg
    np.testing.assert_allclose(after[:3], before[:3], atol=REPEATABILITY_MM)
    R_expected = rot_x(math.radians(1.0)) @ pose_from_xyzwpr_mmdeg(before)[:3, :3]
    # to the in-position band of a FINE stop (0.0005 deg per joint, 9e-6 rad)
    np.testing.assert_allclose(pose_from_xyzwpr_mmdeg(after)[:3, :3], R_expected, atol=3e-5)


def test_tool_frame_jog_moves_along_the_tool_axis(session: Session) -> None:
    """A tool-frame jog Z +5 mm moves the TCP 5 mm along the tool's z in the user frame, the
    orientation unchanged."""
    before = session.snapshot().pendant_mmdeg
    z_tool = pose_from_xyzwpr_mmdeg(before)[:3, 2]
    _run(session, session.jog, "tool", "Z", 5.0)
    after = session.snapshot().pendant_mmdeg
    np.testing.assert_allclose(after[:3], before[:3] + 5.0 * z_tool, atol=REPEATABILITY_MM)
    np.testing.assert_allclose(after[3:], before[3:], atol=1e-4)


def test_teach_adds_a_selected_pose_and_move_to_taught_returns() -> None:
    """Teach adds P2, selected, with the robot's position, where the tool truly is on the cube
    (noise-free tracker); move_to_taught brings the robot back there after a jog."""
    s = Session(seed=3, realtime=False, options=SimOptions(noise_scale=0))
    try:
        _run(s, s.teach)
        snap = s.snapshot()
        assert [t.name for t in snap.taught] == ["P1", "P2"] and snap.selected == 1
        p2 = snap.taught[1]
        assert p2.has_robot_position and not snap.taught[0].has_robot_position
        assert p2.frames > 0
        truth = xyzwpr_mmdeg_from_pose(invert_transform(snap.T_B_W) @ snap.T_B_T)
        np.testing.assert_allclose(p2.xyzwpr_W, truth, atol=1e-3)  # listed to 0.001
        at_teach = snap.pendant_mmdeg
        _run(s, s.jog, "user", "Y", -10.0)
        assert abs(s.snapshot().pendant_mmdeg[1] - at_teach[1] + 10.0) < REPEATABILITY_MM
        _run(s, s.move_to_taught)
        np.testing.assert_allclose(
            s.snapshot().pendant_mmdeg[:3], at_teach[:3], atol=REPEATABILITY_MM
        )
        np.testing.assert_allclose(s.snapshot().pendant_mmdeg[3:], at_teach[3:], atol=1e-3)
        s.select(0)
        assert s.wait_idle()
        assert s.snapshot().selected == 0
    finally:
        s.close()


def test_teach_names_are_stripped_and_numbered(session: Session) -> None:
    """A named pose is stripped of blanks; unnamed poses take the next free P-number."""
    _run(session, session.teach, "  pick ")
    _run(session, session.teach)
    assert [t.name for t in session.snapshot().taught] == ["P1", "pick", "P3"]
    with pytest.raises(InputError, match="already taught"):
        session.teach("pick")


def test_move_workpiece_puts_the_cube_relative_to_the_cell_file(session: Session) -> None:
    """move_workpiece sets T_B_W to the cell file's pose times the move, each time from the
    file's pose (not cumulative)."""
    T_file = session.exp.cell.spec.workpiece.T_B_W
    for move in ([20, -10, 0, 0, 0, 5], [0, 5, 2, 1, 0, 0]):
        _run(session, session.move_workpiece, move)
        np.testing.assert_allclose(
            session.snapshot().T_B_W, T_file @ pose_from_xyzwpr_mmdeg(move), atol=1e-12
        )


def test_desired_pose_follows_the_moved_cube(session: Session) -> None:
    """After the cube is moved, the taught pose shown (T_B_T_desired) moves with it."""
    before = session.snapshot()
    assert before.T_B_T_desired is not None
    _run(session, session.move_workpiece, [20, -10, 0, 0, 0, 5])
    after = session.snapshot()
    assert after.T_B_T_desired is not None
    moved = after.T_B_W @ invert_transform(before.T_B_W) @ before.T_B_T_desired
    np.testing.assert_allclose(after.T_B_T_desired[:3, 3], moved[:3, 3], atol=0.2e-3)
    np.testing.assert_allclose(after.T_B_T_desired[:3, :3], moved[:3, :3], atol=1e-3)


def test_cycle_after_moving_the_cube_corrects_onto_it(session: Session) -> None:
    """A cycle after the cube is moved ends truly in tolerance of the pose taught on the cube,
    where the cube now is."""
    _run(session, session.move_workpiece, [5, -5, 0, 0, 0, 2])
    _run(session, session.start_cycle)
    last = session.snapshot().last_run
    assert last is not None and last.converged
    assert last.report["true_in_tolerance"]
    assert last.final_error_true is not None
    assert np.all(np.abs(last.final_error_true[:3]) <= 0.05 + 0.02)


# -- the snapshot ---------------------------------------------------------------------


def test_snapshot_models_match_the_cell(session: Session) -> None:
    """Each model view has one state per target; seen targets are measured near their true
    places (a few tracker sigmas), unseen ones are NaN."""
    snap = session.snapshot()
    spec = session.exp.cell.spec
    assert [m.name for m in snap.models] == [m.name for m in spec.models]
    for view, model in zip(snap.models, spec.models, strict=True):
        n = len(model.points)
        assert view.states.shape == (n,) and view.points_B.shape == (n, 3)
        assert view.measured_B.shape == (n, 3)
        seen = view.states == 0
        assert seen.any() and view.lost is None
        # Depth sigma at 2.5 m is 0.056 mm x (2.5 / 2)^2 = 0.09 mm: 0.4 mm is over 4 sigma.
        assert np.abs(view.measured_B[seen] - view.points_B[seen]).max() < 0.4e-3
        assert np.isnan(view.measured_B[~seen]).all()


def test_noise_free_snapshot_measures_true_points() -> None:
    """With noise_scale 0 the tracker measures the fixed models' targets exactly, and the
    tool's to the arm's in-position settling."""
    s = Session(seed=0, realtime=False, options=SimOptions(noise_scale=0))
    try:
        snap = s.snapshot()
        assert snap.sim is not None and snap.sim.options == SimOptions(noise_scale=0)
        for view in snap.models:
            seen = view.states == 0
            err = np.abs(view.measured_B[seen] - view.points_B[seen]).max()
            assert err < (20e-6 if view.name == "tool" else 1e-9), view.name
    finally:
        s.close()


def test_snapshot_plots_match_the_run_record(ran: Session) -> None:
    """After a cycle the plot windows have matching lengths, the estimates and corrections
    plotted are the run's record, and the frames lie in time order within the window."""
    snap = ran.snapshot()
    plots = snap.plots
    assert plots.error_frames.shape == (len(plots.t_frames), 6)
    assert plots.error_estimates.shape == (len(plots.t_estimates), 6)
    assert plots.offsets.shape == (len(plots.t_estimates), 6)
    series = ran.history.get(1).series
    np.testing.assert_array_equal(plots.error_estimates, series["error"])
    np.testing.assert_array_equal(plots.offsets, series["offset"])
    assert len(plots.t_frames) > 0 and np.all(np.diff(plots.t_frames) > 0)
    assert plots.t_frames[0] >= snap.t - WINDOW and plots.t_frames[-1] <= snap.t
    assert snap.error is not None
    np.testing.assert_array_equal(snap.error, plots.error_frames[-1])


def test_trail_grows_and_ends_at_the_tool(session: Session) -> None:
    """The trail grows while the robot moves and ends where the TCP truly stands."""
    n0 = len(session.snapshot().trail)
    _run(session, session.jog, "user", "Z", 10.0)
    snap = session.snapshot()
    assert n0 < len(snap.trail) <= TRAIL_POINTS
    np.testing.assert_allclose(snap.trail[-1], snap.T_B_T[:3, 3], atol=REPEATABILITY_MM * 1e-3)


def test_snapshot_lists_the_runs(ran: Session) -> None:
    """The snapshot's runs are the history's in order, each its report; last_run is the newest."""
    _run(ran, ran.start_cycle)
    snap = ran.snapshot()
    assert snap.runs == tuple(e.view() for e in ran.history.entries())
    assert [r.number for r in snap.runs] == [1, 2]
    assert snap.last_run is not None and snap.last_run.number == 2
    report = ran.history.get(2).report
    assert dict(snap.last_run.report) == report
    assert snap.events[-1].title == "Run 2: Converged"


# -- the history ------------------------------------------------------------------------


def _report(n: int) -> dict:
    return {
        "robot": "lrmate200ic",
        "mode": "dpm",
        "algorithm": "paper",
        "converged": n % 2 == 1,
        "reason": "converged" if n % 2 else "timeout",
        "time_to_tolerance_s": 1.5 if n % 2 else None,
        "corrections": 3,
        "final_error_measured": [0.01, -0.02, 0.02, 0.003, -0.006, 0.001],
        "final_error_true": [0.01, -0.03, 0.02, 0.004, -0.007, 0.001],
        "passed": True,
    }


def _series(rows: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(9)
    return {"t": np.arange(rows) * 0.5, "error": rng.normal(0, 1e-3, (rows, 6))}


def test_history_numbers_runs_and_get_checks_the_number() -> None:
    """Runs are numbered from 1 in order; get() of a missing or non-integer number raises."""
    history = RunHistory()
    with pytest.raises(InputError, match="none yet"):
        history.get(1)
    a = history.add(_report(1), _series(3))
    b = history.add(_report(2), _series(4))
    assert len(history) == 2 and history.entries() == (a, b)
    assert (a.number, b.number) == (1, 2)
    assert history.get(1) is a and history.get(2) is b
    assert re.fullmatch(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ", a.started)
    for bad in (0, 3, -1):
        with pytest.raises(InputError, match=r"1\.\.2"):
            history.get(bad)
    for bad in (True, 1.0, "1"):
        with pytest.raises(InputError, match="integer"):
            history.get(bad)  # type: ignore[arg-type]


def test_run_view_takes_the_largest_true_errors() -> None:
    """A run's view shows the largest absolute true position and rotation errors."""
    entry = RunHistory().add(_report(1), _series(2))
    view = entry.view()
    assert view.true_pos_mm == pytest.approx(0.03)
    assert view.true_rot_deg == pytest.approx(0.007)
    assert view.number == 1 and view.converged is True
    assert view.time_to_tolerance_s == 1.5 and view.passed is True


def test_a_run_without_truth_has_no_true_error_and_no_pass() -> None:
    """Without a truth source (a real cell) the report has no true error: the view says None,
    and the verdict has no independent check (passed None), whatever the cycle's outcome."""
    from engine.session.history import verdict

    report = {k: v for k, v in _report(1).items() if k != "final_error_true"} | {"trical_mm": None}
    settings = DpcSettings()
    assert verdict(report, settings) == {"true_in_tolerance": None, "passed": None}
    view = RunHistory().add(report | {"passed": None}, _series(2)).view()
    assert view.final_error_true is None and view.true_pos_mm is None and view.passed is None


def test_run_archive_holds_the_report_and_series() -> None:
    """archive() is a zip of run.json (the report) and series.csv (t_s first, mm)."""
    history = RunHistory()
    history.add(_report(1), _series(2))
    report, series = _report(2), _series(5)
    entry = history.add(report, series)
    name = entry.filename()
    assert re.fullmatch(r"run002-\d{8}T\d{6}Z-lrmate200ic-dpm\.zip", name)
    folder = name.removesuffix(".zip")
    with zipfile.ZipFile(io.BytesIO(entry.archive())) as z:
        assert sorted(z.namelist()) == [f"{folder}/run.json", f"{folder}/series.csv"]
        assert json.loads(z.read(f"{folder}/run.json")) == report
        lines = z.read(f"{folder}/series.csv").decode().splitlines()
    header = lines[0].split(",")
    assert header[0] == "t_s" and header[1:] == [
        f"error_{a}" for a in ("x_mm", "y_mm", "z_mm", "w_deg", "p_deg", "r_deg")
    ]
    table = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    assert table.shape == (5, 7)
    np.testing.assert_allclose(table[:, 0], series["t"])
    to_mm_deg = np.array([1e3] * 3 + [180 / np.pi] * 3)
    np.testing.assert_allclose(table[:, 1:], series["error"] * to_mm_deg, atol=1e-6)


def test_session_archive_is_the_recorded_run(ran: Session) -> None:
    """A session run's archive holds its report and one series row per estimate."""
    entry = ran.history.get(1)
    with zipfile.ZipFile(io.BytesIO(entry.archive())) as z:
        names = z.namelist()
        run_json = next(n for n in names if n.endswith("/run.json"))
        csv_name = next(n for n in names if n.endswith("/series.csv"))
        assert json.loads(z.read(run_json)) == entry.report
        lines = z.read(csv_name).decode().splitlines()
    assert lines[0].split(",")[0] == "t_s"
    assert len(lines) - 1 == len(entry.series["t"])


def test_session_writes_runs_to_record_dir(tmp_path: Path) -> None:
    """With record_dir, a run is written there (run.json: the report but its own folder) and
    its folder named in the report."""
    s = Session(seed=0, realtime=False, record_dir=tmp_path)
    try:
        _run(s, s.start_cycle)
        report = s.history.get(1).report
    finally:
        s.close()
    folder = Path(report["run_folder"])
    assert folder.parent == tmp_path and folder.is_dir()
    written = json.loads((folder / "run.json").read_text())
    assert written == {k: v for k, v in report.items() if k != "run_folder"}


# -- the live rings ---------------------------------------------------------------------


def test_ring_keeps_the_newest_rows_in_order() -> None:
    """A ring returns its rows in time order, the newest ``size`` after wrapping round."""
    ring = Ring(4, 2)
    t, v = ring.arrays()
    assert t.shape == (0,) and v.shape == (0, 2)
    for k in range(3):
        ring.append(float(k), np.array([k, 10 * k]))
    t, v = ring.arrays()
    np.testing.assert_array_equal(t, [0, 1, 2])
    np.testing.assert_array_equal(v[:, 1], [0, 10, 20])
    for k in range(3, 10):
        ring.append(float(k), np.array([k, 10 * k]))
    t, v = ring.arrays()
    np.testing.assert_array_equal(t, [6, 7, 8, 9])
    np.testing.assert_array_equal(v, [[6, 60], [7, 70], [8, 80], [9, 90]])


def test_ring_since_filters() -> None:
    """arrays(since) keeps the rows at or after ``since``; what arrays() returns is a copy."""
    ring = Ring(5, 1)
    for k in range(8):
        ring.append(float(k), np.array([k]))
    t, v = ring.arrays(since=5.0)
    np.testing.assert_array_equal(t, [5, 6, 7])
    np.testing.assert_array_equal(v[:, 0], [5, 6, 7])
    assert len(ring.arrays(since=100.0)[0]) == 0
    t[:] = -1
    np.testing.assert_array_equal(ring.arrays()[0], [3, 4, 5, 6, 7])


def test_live_trace_sizes() -> None:
    """A trace holds the plot window of frames at the tracker's rate."""
    trace = LiveTrace(29.0)
    for k in range(700):
        t = k / 29.0
        trace.frames.append(t, np.full(6, k))
        trace.estimates.append(t, np.full(12, k))
        trace.trail.append(t, np.full(3, k))
    assert len(trace.frames.arrays()[0]) == math.ceil(WINDOW * 29.0) + 1
    assert trace.estimates.arrays()[1].shape == (math.ceil(WINDOW * 29.0) + 1, 12)
    assert len(trace.trail.arrays()[0]) == TRAIL_POINTS
    assert trace.trail.arrays()[1][-1, 0] == 699


def test_probing_and_pivoting_from_the_session(session: Session) -> None:
    """Probing the frames reports them (the user frame then used by the cycles), pivoting
    reports the TCP and brings the robot back; a cycle with the probed user frame converges."""
    start = session.snapshot().pendant_mmdeg
    snap = _run(session, session.pivot_tcp)
    tcp = snap.frames.tcp
    assert tcp is not None and tcp.poses == 5 and tcp.rms_residual_mm < 0.1
    assert tcp.max_rotation_deg == pytest.approx(16.0, abs=0.1)
    np.testing.assert_allclose(snap.pendant_mmdeg[:3], start[:3], atol=REPEATABILITY_MM)
    snap = _run(session, session.probe_user_frame)
    assert snap.frames.user_frame == "probed"
    user = snap.frames.user
    assert user is not None and user.against == "the true user frame"
    assert np.all(np.abs(user.deviation_mmdeg[:3]) < 0.12)
    snap = _run(session, session.probe_workpiece_frame)
    assert snap.frames.tcp is not None and snap.frames.user is not None
    assert snap.frames.workpiece is not None
    assert np.all(np.abs(snap.frames.workpiece.deviation_mmdeg[:3]) < 0.15)
    snap = _run(session, session.start_cycle)
    assert snap.last_run is not None and snap.last_run.converged
    assert snap.last_run.report["user_frame"] == "probed"


# -- what a review found ----------------------------------------------------------------


def test_estop_during_reset_is_applied_to_the_new_cell() -> None:
    """An E-STOP pressed while Reset builds the new cell (no instant of a cell ticks for it)
    is applied when the command ends: the new controller is in alarm."""
    s = Session(seed=0, realtime=False)
    try:
        s.reset(seed=2)
        s.estop()  # the reset is queued or running: the E-STOP waits for an instant
        assert s.wait_idle()
        assert s.snapshot().alarm is not None and "SRVO-001" in s.snapshot().alarm
        with pytest.raises(InputError, match="Reset it first"):
            s.start_cycle()
    finally:
        s.close()


def test_an_alarm_in_the_insertion_keeps_the_cycles_result() -> None:
    """The insertion after a converged cycle stopped by an alarm: the report keeps the
    cycle's result and says why the insertion has none."""
    from engine.dpc.settings import preset
    from engine.sim.experiment import Experiment, resolved_settings
    from engine.sim.task import insertion_fit, jog_to_hole

    exp = Experiment("lrmate200ic", seed=0)
    jog_to_hole(exp.cell, exp.link)
    exp.teach()
    exp.move_away(np.array([1.0, 0.0, 0.0, 0.0, 0.0, 0.0]))
    settings, facts = resolved_settings(exp.cell.spec, "dpm", "paper", None)
    assert settings.as_record() == preset(exp.cell.spec, "paper", "dpm").as_record()
    result = exp.correct(settings, facts)
    assert result.converged and insertion_fit(exp.cell).fits  # the pin would go in
    exp.cell.controller.estop()
    report = exp.report(result, settings, algorithm="paper", insert=True)
    assert report["converged"] and report["insertion"]["fits"] is False
    assert "SRVO-001" in report["insertion"]["alarm"]


def test_a_run_that_cannot_be_written_is_kept(tmp_path: Path) -> None:
    """A record folder that cannot be made: the run is in the history all the same, and the
    operator is warned."""
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    s = Session(seed=0, realtime=False, record_dir=blocker)
    try:
        _run(s, s.start_cycle)
        assert len(s.history) == 1 and s.history.get(1).report["converged"]
        assert any(e.level == "warning" and "not written" in e.title for e in s.snapshot().events)
    finally:
        s.close()


def test_select_and_configure_are_refused_while_a_command_runs() -> None:
    """While a command runs the selected pose and the settings stay as they are."""
    s = Session(seed=0, realtime=True, speed=1.0)
    try:
        s.teach("P2")  # 300 frames: 10 s in real time
        with pytest.raises(SessionBusy):
            s.select(0)
        with pytest.raises(SessionBusy):
            s.configure(DpcSettings(gains=PidGains(kp=0.5)), algorithm="custom")
        s.estop()
        assert s.wait_idle()
    finally:
        s.close()


def test_a_failing_snapshot_leaves_the_session_working(monkeypatch: pytest.MonkeyPatch) -> None:
    """A snapshot that cannot be built (a bug) does not kill the cell's thread: the command
    ends, and the next one runs."""
    import engine.session.session as module

    s = Session(seed=0, realtime=False)
    try:
        real = module.take_snapshot
        monkeypatch.setattr(module, "take_snapshot", lambda *a, **k: 1 / 0)
        s.jog("user", "X", 1.0)
        assert s.wait_idle(timeout=30)
        monkeypatch.setattr(module, "take_snapshot", real)
        _run(s, s.start_cycle)
        assert len(s.history) == 1
    finally:
        s.close()


@pytest.mark.parametrize(
    "kwargs",
    [{"mode": "jog"}, {"algorithm": "fastest"}, {"options": "noisy"}, {"seed": -1}],
    ids=["mode", "algorithm", "options", "seed"],
)
def test_reset_checks_its_arguments_in_the_caller(session: Session, kwargs: dict) -> None:
    """Reset's mode, preset, options and seed are checked before it is queued."""
    with pytest.raises(InputError):
        session.reset(**kwargs)
    assert session.busy is None and session.wait_idle()


def test_insertion_task_from_the_session_equals_dpc_run_insert() -> None:
    """Set up over the hole, insert after convergence: the same result as ``dpc run
    --insert`` with the same seed, the insertion included."""
    s = Session(seed=3, realtime=False, over_hole=True)
    try:
        s.configure(insert=True)
        _run(s, s.start_cycle)
        report = s.history.get(1).report
    finally:
        s.close()
    reference = run_experiment("lrmate200ic", seed=3, insert=True)
    for key in (*RESULT_KEYS, "insertion"):
        assert report[key] == reference[key], key
