"""The live session on a cell over the network: the simulated cell served on loopback
(`CellServer`, free ports) and a `Session.connect`ed to it through RMI, SNPX, the tracker's
stream and, where given, the truth port. The session's commands are the same as in process;
what needs the simulation is refused by name; the truth is shown only where a truth port is;
E-STOP holds the controller; a controller that stops answering is shown and ends a command in
an error, never a dead session."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest
from waiting import until

from engine.errors import InputError
from engine.session import Session
from engine.sim.cell import SimCell
from engine.wire.serve import CellServer, Ports

HOST = "127.0.0.1"
MM, DEG = 1e-3, np.pi / 180


@pytest.fixture(scope="module")
def server() -> Iterator[CellServer]:
    served = CellServer(SimCell("lrmate200ic", seed=4), ports=Ports(0, 0, 0, 0, 0, 0))
    yield served
    served.close()


@contextmanager
def connected(server: CellServer, *, dpm: bool = True, truth: bool = True) -> Iterator[Session]:
    p = server.ports()
    s = Session.connect(
        "lrmate200ic",
        controller=f"rmi://{HOST}:{p['rmi']}",
        tracker=f"tcp://{HOST}:{p['tracker']}",
        dpm=f"snpx://{HOST}:{p['snpx']}" if dpm else None,
        truth=f"tcp://{HOST}:{p['truth']}" if truth else None,
    )
    try:
        yield s
    finally:
        s.close()


def _done(s: Session, command: object, *args: object, timeout: float = 60.0) -> None:
    command(*args)  # type: ignore[operator]
    assert s.wait_idle(timeout)


def _live(s: Session) -> None:
    """Wait for the controller's first read (the worker reads it while idle, over the
    network)."""
    until(lambda: s.snapshot().pendant_mmdeg is not None and s.snapshot().q is not None, 10)


def test_teach_jog_and_correct_over_the_network_with_the_truth(server: CellServer) -> None:
    """Nothing is taught or moved at the start; teach, jog 2 mm away, Start: the cycle
    converges in the DPM mode and its report carries the true error and the TriCal, both
    within the tolerance, as in process."""
    with connected(server) as s:
        _live(s)
        snap = s.snapshot()
        assert snap.taught == () and snap.selected is None and snap.sim is None
        assert snap.backend.kind == "network" and snap.backend.truth
        assert snap.backend.modes == ("dpm", "pr") and snap.settings.mode == "dpm"
        _done(s, s.teach)
        _done(s, s.jog, "user", "X", 2.0)
        # One frame's error: the jog, plus that frame's noise (5 σ of 0.03 mm) and what the
        # true arm does of a nominal 2 mm move and its FINE stop (a few 0.01 mm).
        error = s.snapshot().error
        assert error is not None and abs(error[0] / MM) == pytest.approx(2.0, abs=0.25)
        _done(s, s.start_cycle)
        run = s.snapshot().last_run
        assert run is not None and run.converged, run.reason
        assert run.final_error_true is not None and run.trical_mm is not None
        tol = np.array([0.05] * 3 + [0.05] * 3)
        assert np.all(np.abs(run.final_error_true) <= tol + 0.02)
        assert run.passed is not None
        assert run.report["backend"].startswith("rmi://")
        truth = s.snapshot().truth
        assert truth is not None
        np.testing.assert_allclose(s.snapshot().T_B_T, truth.T_B_T)


def test_without_a_truth_port_nothing_true_is_shown(server: CellServer) -> None:
    """Without a truth port the snapshot has no truth, the tool drawn where the tracker
    measures it, and a run's true error, TriCal and PASS are None (no independent check)."""
    with connected(server, truth=False) as s:
        _live(s)
        snap = s.snapshot()
        assert snap.truth is None and not snap.backend.truth
        tool = next(m for m in snap.models if m.name == "tool")
        if tool.lost is None:
            assert snap.T_B_T is not None
            seen = tool.states == 0
            np.testing.assert_allclose(tool.points_B[seen], tool.measured_B[seen], atol=1e-3)
        _done(s, s.teach)
        _done(s, s.jog, "user", "Y", 1.0)
        _done(s, s.start_cycle)
        run = s.snapshot().last_run
        assert run is not None and run.converged, run.reason
        assert run.final_error_true is None and run.trical_mm is None and run.passed is None
        assert "final_error_true" not in run.report


def test_what_only_the_simulation_has_is_refused_by_name(server: CellServer) -> None:
    """The simulated probe, the cube's move, the hole, the metrology, a new cell: refused
    before anything is queued, naming the simulated cell and where this session is."""
    with connected(server) as s:
        for command in (
            s.probe_user_frame,
            s.probe_workpiece_frame,
            lambda: s.move_workpiece([1, 0, 0, 0, 0, 0]),
            s.jog_over_hole,
            s.run_repeatability,
            s.run_calibration,
            s.identify_calibration,
            lambda: s.use_calibrated_model(True),
            s.reset,
            lambda: s.configure(insert=True),
        ):
            with pytest.raises(InputError, match=r"needs the simulated cell.*rmi://"):
                command()
        assert s.snapshot().events == ()


def test_rmi_alone_runs_the_pr_mode_only(server: CellServer) -> None:
    """Without a DPM link the session starts in the PR mode and refuses the DPM mode."""
    with connected(server, dpm=False) as s:
        assert s.snapshot().settings.mode == "pr" and s.snapshot().backend.modes == ("pr",)
        with pytest.raises(InputError, match="DPM mode needs --dpm"):
            s.load_preset("best", "dpm")


def test_estop_holds_the_controller_and_ends_the_cycle(server: CellServer) -> None:
    """E-STOP during a cycle: HOLD goes to the controller at the next frame, the cycle ends
    recorded with E-STOP in its reason, and the arm is at rest."""
    with connected(server) as s:
        _live(s)
        _done(s, s.teach)
        _done(s, s.jog, "user", "Z", 3.0)
        s.start_cycle()
        until(lambda: len(s.snapshot().plots.t_estimates) > 0, 20)  # the loop corrects
        s.estop()
        assert s.wait_idle(30)
        run = s.snapshot().last_run
        assert run is not None and not run.converged
        assert run.reason.startswith("E-STOP (HOLD)")
        assert any(e.title == "E-STOP" and "HOLD sent" in e.text for e in s.snapshot().events)
        with server.peer.lock:
            assert not server.cell.controller.moving


def test_a_controller_that_stops_answering_is_shown_not_fatal() -> None:
    """The cell goes away: the snapshot names the link's fault, a jog ends in an error
    event, and the session still answers and closes."""
    served = CellServer(SimCell("lrmate200ic", seed=1), ports=Ports(0, 0, 0, 0, 0, 0))
    try:
        with connected(served) as s:
            _live(s)
            served.close()
            until(lambda: s.snapshot().link_fault is not None, 10)
            _done(s, s.jog, "user", "X", 1.0)
            assert s.snapshot().events[-1].level == "error"
            assert s.snapshot().number > 0
    finally:
        served.close()
