"""One run of the fault suite measured from outside, on the simulated cell: a fault-free run,
a run on a copy of the set-up, and that an injected false pass is counted as one, a hang as a
hang, a biased tracker as an envelope violation."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from engine.bench.fault_trial import FaultRun, Prepared, Trial, run_trial, seed_of
from engine.bench.fault_watch import WatchedChannel
from engine.faults import Outlier, Rewrite, Stall
from engine.tracker.frame import TrackerFrame

MM = 1e-3
ROBOT, MODE = "lrmate200ic", "dpm"
SEED = seed_of(ROBOT, MODE, 0)


@pytest.fixture(scope="module")
def prepared() -> Prepared:
    return Prepared(ROBOT, MODE, SEED)


def test_a_fault_free_run_converges_inside_the_tolerance_and_is_recorded(
    prepared: Prepared,
) -> None:
    o = run_trial(Trial("none", ROBOT, MODE, "best", SEED), prepared=prepared)
    assert (o.end, o.converged, o.false_pass, o.recorded, o.hit) == (
        "converged",
        True,
        False,
        True,
        False,
    )
    assert o.limits == o.envelope == o.unsafe == ()
    assert np.all(np.abs(o.true_error) <= 0.050)
    assert o.cycle_s > 0 and o.moved_after_mm < 0.01


def test_a_run_on_a_copy_of_the_set_up_is_the_run_on_a_fresh_one(prepared: Prepared) -> None:
    trial = Trial("outlier_mm", ROBOT, MODE, "paper", SEED)
    copied, fresh = run_trial(trial, prepared=prepared), run_trial(trial)
    assert replace(copied, wall_s=0.0) == replace(fresh, wall_s=0.0)


def test_a_stream_that_reports_the_desired_pose_is_counted_a_false_pass(prepared: Prepared) -> None:
    T_W_Tdes = prepared.taught.T_W_Tdes

    def lie(frame: TrackerFrame) -> TrackerFrame:
        """The tool where the workpiece says it should be, whatever the arm does."""
        work, tool = frame.models["workpiece"], frame.models["tool"]
        if work.T_C_M is None:
            return frame
        models = dict(frame.models, tool=replace(tool, T_C_M=work.T_C_M @ T_W_Tdes))
        return replace(frame, models=models)

    draw = lambda window, rng, hooks: [Rewrite(window.begin - 1.0, math.inf, rewrite=lie)]  # noqa: E731
    o = run_trial(Trial("lie", ROBOT, MODE, "paper", SEED), prepared=prepared, draw=draw)
    assert o.converged and o.false_pass and o.hit
    assert np.max(np.abs(o.true_error[:3])) > 1.0  # the arm never left the initial error [mm]


def test_a_call_that_never_returns_in_time_is_counted_a_hang(prepared: Prepared) -> None:
    draw = lambda window, rng, hooks: [Stall(window.begin, seconds=60.0)]  # noqa: E731
    o = run_trial(Trial("block", ROBOT, MODE, "best", SEED), prepared=prepared, draw=draw)
    assert (o.end, o.converged, o.recorded) == ("hang", False, False)
    assert "deadline" in o.detail


def test_a_biased_tracker_moves_the_arm_beyond_the_envelope(prepared: Prepared) -> None:
    """The tool's targets measured 20 mm off, from the first frame: every cycle corrects it
    (nothing in the frames can tell), so the arm goes 20 mm beyond the true error."""
    exp = prepared.experiment()
    e0_x = float(exp.true_error()[0])
    bias_U = np.array([-math.copysign(20 * MM, e0_x), 0, 0])  # adds to the error it corrects
    offset = np.concatenate([exp.T_C_U[:3, :3] @ bias_U, np.zeros(3)])
    draw = lambda window, rng, hooks: [Outlier(0.0, frames=10**6, offset=offset)]  # noqa: E731
    run = FaultRun(exp, Trial("bias", ROBOT, MODE, "paper", SEED), prepared.e0, draw=draw)
    run.run()
    assert isinstance(exp.cell.controller.dpm, WatchedChannel)
    o = run.outcome(0.0)
    assert [e.split()[0] for e in o.envelope] == ["x"]
    assert o.converged and o.false_pass  # it converged onto the biased pose
    assert abs(o.true_error[0]) == pytest.approx(20.0, abs=0.5)
