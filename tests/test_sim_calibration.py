"""The calibration on the simulated cell: planning what the tracker sees, the measuring
program through the robot link and the tracker stream, and the calibration against the truth
only the simulation knows."""

from __future__ import annotations

import threading
from dataclasses import replace

import numpy as np
import pytest

from engine.calibration.chain import position_only
from engine.calibration.measure import MeasureSettings, filtered, measure_poses
from engine.calibration.plan import ViewPredictor, measured_point, plan_configurations
from engine.cell.description import CellSpec
from engine.errors import CalibrationError, RobotError
from engine.robot.joints import fanuc_to_urdf
from engine.sim.calibration import calibrate, measure_cell
from engine.sim.cell import SimCell
from engine.sim.links import SimRobotLink, SimTrackerStream
from engine.tracker.frame import MIN_TARGETS


def test_the_plan_keeps_what_the_tracker_will_see(lrmate_spec: CellSpec, lrmate) -> None:
    plan = plan_configurations(lrmate_spec, lrmate, 30, np.random.default_rng(0))
    again = plan_configurations(lrmate_spec, lrmate, 30, np.random.default_rng(0))
    np.testing.assert_array_equal(plan.joints, again.joints)  # seeded
    assert plan.joints.shape == (30, 6) and plan.tried >= 30
    assert np.all(plan.joints >= lrmate.lower) and np.all(plan.joints <= lrmate.upper)
    view = ViewPredictor(lrmate_spec, lrmate)
    assert all(view.visible(q) >= MIN_TARGETS + 2 for q in plan.q)
    # Nearest neighbour from home: each step no longer than the jump to any later pose.
    steps = np.abs(np.diff(plan.joints, axis=0)).max(axis=1)
    far = [np.abs(plan.joints[k + 1 :] - plan.joints[k]).max(axis=1).min() for k in range(29)]
    np.testing.assert_allclose(steps, far)


def test_a_plan_that_cannot_be_met_says_so(lrmate_spec: CellSpec, lrmate) -> None:
    with pytest.raises(CalibrationError, match=r"only .* of 20 configurations"):
        plan_configurations(lrmate_spec, lrmate, 20, np.random.default_rng(0), max_tries=30)
    with pytest.raises(CalibrationError, match="allowed 1 or more"):
        plan_configurations(lrmate_spec, lrmate, 0, np.random.default_rng(0))


def test_a_joint_register_moves_the_arm_there() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    link = SimRobotLink(cell)
    target = np.radians([10.0, 5.0, -10.0, 20.0, -60.0, 15.0])
    link.write_pr_joints(20, target)
    link.move_pr_joint(20, 0.5)
    while not link.motion_done():
        pass
    inpos = cell.spec.controller.inpos_tolerance  # FINE: done within it of the command
    np.testing.assert_allclose(link.read_joints(), target, atol=inpos)
    with pytest.raises(RobotError, match="joint move"):
        link.move_pr(20, 0.1)  # a linear move to a joint register is refused
    with pytest.raises(RobotError, match="outside its limits"):
        link.write_pr_joints(21, np.radians([0.0, 0.0, 0.0, 0.0, 500.0, 0.0]))
    with pytest.raises(RobotError, match="no joint representation"):
        link.move_pr_joint(22, 0.5)


def test_the_filters_agree_on_steady_frames() -> None:
    rng = np.random.default_rng(0)
    frames = np.array([0.8, -0.2, 1.9]) + rng.normal(0.0, 30e-6, (80, 3))
    for how in ("rms", "mean", "median"):
        np.testing.assert_allclose(filtered(frames, how), [0.8, -0.2, 1.9], atol=15e-6)
    with pytest.raises(CalibrationError, match="allowed rms, mean, median"):
        MeasureSettings(filter="kalman").check()
    with pytest.raises(CalibrationError, match=r"allowed 1\.\.1000"):
        MeasureSettings(frames=0).check()


@pytest.fixture(scope="module")
def measured():
    cell = SimCell("lrmate200ic", seed=0)
    return cell, measure_cell(cell, 24, seed=1)


def test_the_measured_point_is_the_true_point_to_the_trackers_noise(measured) -> None:
    """80 frames filtered: the point within a few hundredths of a millimetre of the truth;
    the joints read back are those planned (the controller's FINE stop)."""
    cell, m = measured
    assert len(m) == 24 and not m.skipped
    err = np.linalg.norm(m.point_array() - m.truth_array(), axis=1)
    assert err.max() < 0.05e-3
    plan = plan_configurations(cell.spec, cell.nominal, 24, np.random.default_rng(1))
    np.testing.assert_allclose(m.q, fanuc_to_urdf(plan.joints), atol=1e-7)
    assert np.all(np.array(m.scatter) > 1e-6)  # the frames did scatter


def test_stop_keeps_what_was_measured() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    plan = plan_configurations(cell.spec, cell.nominal, 10, np.random.default_rng(0))
    stop = threading.Event()
    seen: list[int] = []

    def progress(k: int, n: int) -> None:
        seen.append(k)
        if k == 3:
            stop.set()

    p_M, _ = measured_point(cell.spec)
    m = measure_poses(
        SimRobotLink(cell),
        SimTrackerStream(cell),
        plan.joints,
        p_M,
        MeasureSettings(frames=10),
        progress=progress,
        stop=stop,
    )
    assert len(m) == 3 and m.planned == [0, 1, 2] and seen == [1, 2, 3]


def test_a_pose_where_the_tool_is_hidden_is_skipped_with_the_reason() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    away = np.radians([[0.0, 0.0, 0.0, 0.0, -30.0, 180.0]])  # the targets turned away
    p_M, _ = measured_point(cell.spec)
    m = measure_poses(
        SimRobotLink(cell), SimTrackerStream(cell), away, p_M, MeasureSettings(frames=10)
    )
    assert len(m) == 0 and m.skipped and "lost" in m.skipped[0][1]


def test_calibration_on_a_kinematic_arm_finds_the_truth(lrmate_spec: CellSpec) -> None:
    """No compliance, no gear errors: what is left after calibrating is the tracker's noise
    and the stops' scatter (0.02 mm repeatability), not the 0.4 mm of the nominal model."""
    errors = replace(lrmate_spec.errors, compliance=np.zeros(6), transmission=np.zeros(6))
    cell = SimCell(replace(lrmate_spec, errors=errors), seed=0)
    m = measure_cell(cell, 90, seed=2, settings=MeasureSettings(frames=40))
    run = calibrate(cell, m, selected=45)
    assert run.identification.rank == 27
    assert run.uncalibrated.truth.mean() > 0.2e-3
    assert run.calibrated.truth.mean() < 0.025e-3 and run.calibrated.truth.max() < 0.06e-3
    assert run.identification.sigma < 0.03e-3
    assert run.observability_selected.o1 > run.o1_random
    counts, edges = run.histogram()
    assert counts.sum() == 45 and edges[0] == 0.0


def test_the_cells_unmodelled_errors_stay_after_a_kinematic_calibration(measured) -> None:
    """The cell as it is: compliance and gear errors are not in the 27 parameters; a
    kinematic calibration leaves them (and the fit with c2, c3 removes the sag's share)."""
    cell, m = measured
    kin = calibrate(cell, m, selected=12)
    assert kin.calibrated.truth.mean() > 0.03e-3
    assert kin.calibrated.truth.mean() < 0.5 * kin.uncalibrated.truth.mean()
    with pytest.raises(CalibrationError, match="more than the 24"):
        calibrate(cell, m, selected=24, free=position_only())
