"""Metrology from a session: the repeatability tests and the calibration run as commands, show
their progress, keep what was measured when stopped, and continue it."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from engine.errors import InputError
from engine.session import Session, SessionBusy


@pytest.fixture
def session():
    s = Session(seed=0, realtime=False)
    yield s
    s.close()


def _done(s: Session, timeout: float = 120.0):
    assert s.wait_idle(timeout)
    return s.snapshot()


def _progressed(s: Session, n: int, timeout: float = 30.0) -> None:
    """Wait until the running command reports ``n`` steps done."""
    t_end = time.monotonic() + timeout
    while time.monotonic() < t_end:
        p = s.snapshot().progress
        if p is not None and p[1] >= n:
            return
        time.sleep(0.005)
    raise AssertionError(f"no progress to {n} within {timeout} s")


def test_the_paper_repeatability_test_from_a_session(session: Session) -> None:
    session.run_repeatability("paper", 10)
    snap = _done(session)
    rec = snap.metrology.repeatability["paper"]
    assert rec["visits"] == 10 and len(rec["readings_mm"]) == 10
    assert 0.0 < rec["rp_mm"] < 0.05 and snap.progress is None
    assert any("RP =" in e.text for e in snap.events)


def test_a_calibration_stopped_keeps_its_poses_and_continues(session: Session) -> None:
    """Stop after a few poses: they are kept; the same request goes on from there; the
    identification then uses every pose."""
    seen: list[tuple[str, int, int]] = []

    def watch() -> None:
        while session.busy is None:
            time.sleep(0.001)
        while session.busy is not None:
            p = session.snapshot().progress
            if p is not None:
                seen.append(p)
                if p[1] >= 5:
                    session.stop()
                    return
            time.sleep(0.002)

    t = threading.Thread(target=watch)
    t.start()
    session.run_calibration(40, 15, frames=10)
    t.join(60)
    snap = _done(session)
    m = snap.metrology.measurement
    assert seen and seen[-1][0] == "calibration, configurations" and seen[-1][2] == 40
    assert 5 <= m.measured < 40 and not m.complete
    assert snap.metrology.calibration is None
    kept = m.measured
    session.run_calibration(40, 15, frames=10)  # the same request: continues
    snap = _done(session)
    m = snap.metrology.measurement
    assert m.complete and m.measured + m.skipped == 40 and m.measured > kept
    cal = snap.metrology.calibration
    assert cal["poses_identified"] == 15 and cal["poses_validated"] == m.measured - 15
    assert cal["rank"] == 27 and len(cal["o1_curve"]) == 15
    assert sum(cal["histogram_mm"]["counts"]) == cal["poses_validated"]
    before = cal["uncalibrated"]["against_truth"]["mean_mm"]
    assert cal["calibrated"]["against_truth"]["mean_mm"] < 0.5 * before


def test_the_calibrated_model_drives_the_controller(session: Session) -> None:
    """Where the controller believes the calibration's point (the tool targets' centroid) is,
    in the tracker's frame: with the calibrated model (its World, UT1's TCP from the calibrated
    point) closer to where it truly is than with the nominal model. (The TCP itself is off by
    UT1's taught rotation too, which position measurements cannot correct.) Back to nominal,
    UT1 as it was taught."""
    with pytest.raises(InputError):
        session.use_calibrated_model("yes")  # type: ignore[arg-type]
    session.use_calibrated_model(True)
    snap = _done(session)
    assert any(e.level == "error" and "no calibration" in e.text for e in snap.events)
    session.run_calibration(60, 30, frames=10)
    _done(session)
    cell = session.exp.cell
    ctl = cell.controller
    run = session.metrology.run
    assert run is not None
    from engine.sim.comparison import open_loop_models, point_frame

    ut1 = ctl.utools[1].copy()
    T_T_P = point_frame(cell)
    true_C = cell.tracker.T_C_B @ cell.true_tool_pose() @ T_T_P

    def believed_C(T_C_World: np.ndarray) -> np.ndarray:
        return T_C_World @ ctl.arm.fk(ctl.q_servo) @ ctl.utools[1] @ T_T_P

    T_C_B_nominal = open_loop_models(cell, run)["nominal"][0].T_C_B
    miss_nominal = np.linalg.norm(believed_C(T_C_B_nominal)[:3, 3] - true_C[:3, 3])
    session.use_calibrated_model(True)
    snap = _done(session)
    assert snap.metrology.model_in_use == "calibrated"
    from engine.calibration.export import controller_model

    cm = controller_model(cell.nominal, run.nominal, run.identification.model)
    miss_calibrated = np.linalg.norm(believed_C(cm.T_C_B)[:3, 3] - true_C[:3, 3])
    assert miss_calibrated < 0.5 * miss_nominal and miss_calibrated < 0.15e-3
    with pytest.raises(InputError, match="switch back to the nominal model"):
        session.run_calibration(60, 30)
    with pytest.raises(InputError, match="switch back to the nominal model"):
        session.identify_calibration(30)
    session.use_calibrated_model(False)
    _done(session)
    np.testing.assert_array_equal(ctl.utools[1], ut1)
    assert ctl.arm is cell.nominal


def test_a_fit_with_compliance_is_not_put_in_the_controller(session: Session) -> None:
    session.run_calibration(40, 15, frames=10, compliance=True)
    _done(session)
    session.use_calibrated_model(True)
    snap = _done(session)
    assert snap.metrology.model_in_use == "nominal"
    assert any("compliances" in e.text for e in snap.events if e.level == "error")


def test_an_estop_during_a_calibration_keeps_the_poses_measured() -> None:
    s = Session(seed=0, realtime=True, speed=20.0)
    try:
        s.run_calibration(40, 15, frames=10)
        _progressed(s, 3)
        s.estop()
        assert s.wait_idle(30)
        snap = s.snapshot()
        m = snap.metrology.measurement
        assert snap.alarm is not None and "SRVO-001" in snap.alarm
        assert 3 <= m.measured < 40 and not m.complete
    finally:
        s.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"candidates": 5}, r"configurations to measure 5 invalid; allowed an integer 11\.\.2000"),
        ({"selected": 900}, "must be fewer than the configurations"),
        ({"filter": "kalman"}, "allowed rms, mean, median"),
        ({"candidates": 2.5}, "configurations to measure 2.5 invalid"),
    ],
)
def test_bad_calibration_requests_are_refused(session: Session, kwargs, message) -> None:
    with pytest.raises(InputError, match=message):
        session.run_calibration(**kwargs)
    assert session.busy is None


def test_repeatability_requests_are_checked_and_one_runs_at_a_time() -> None:
    s = Session(seed=0, realtime=True, speed=10.0)  # 30 visits: about 5 s
    try:
        with pytest.raises(InputError, match="allowed: paper, iso"):
            s.run_repeatability("laser")
        with pytest.raises(InputError, match=r"allowed an integer 2\.\.100"):
            s.run_repeatability("paper", 1)
        s.run_repeatability("paper", 30)
        with pytest.raises(SessionBusy, match="Calibration refused: the cell is busy"):
            s.run_calibration(40, 15)
        _progressed(s, 3)  # a few visits in real time, then Stop
        s.stop()
        assert s.wait_idle(30)
        rec = s.snapshot().metrology.repeatability["paper"]
        assert rec["stopped"] and rec["visits"] < 30
    finally:
        s.close()
