"""One run of the fault suite measured from outside: the watches of the limits, the envelope
and the safe state on hand-made states, and on the simulated cell that an injected false
pass is counted as one, a hang as a hang, a biased tracker as an envelope violation."""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from engine.bench.fault_trial import (
    Commands,
    FaultRun,
    Prepared,
    Trial,
    WatchedChannel,
    last_resort,
    run_trial,
    seed_of,
    unsafe_state,
)
from engine.cell.description import DpmLimits, load_cell
from engine.faults import Hang, Outlier, Rewrite, Stall
from engine.geometry import make_transform
from engine.tracker.frame import TrackerFrame

MM = 1e-3
ROBOT, MODE = "lrmate200ic", "dpm"
SEED = seed_of(ROBOT, MODE, 0)


@pytest.fixture(scope="module")
def prepared() -> Prepared:
    return Prepared(ROBOT, MODE, SEED)


@pytest.fixture(scope="module")
def limits() -> DpmLimits:
    return load_cell(ROBOT).controller.dpm


def consume_all(channel: WatchedChannel) -> None:
    while channel.consume() is not None:
        pass


def test_a_watched_channel_passes_a_path_within_the_limits(limits: DpmLimits) -> None:
    channel = WatchedChannel(limits)
    channel.enable()
    channel.write(np.array([3 * MM, -2 * MM, 0, 0, 0, 0.01]))
    consume_all(channel)
    np.testing.assert_allclose(channel.total, [3 * MM, -2 * MM, 0, 0, 0, 0.01])
    assert channel.violations == set()


def test_a_watched_channel_flags_steps_and_totals_beyond_the_cells_limits(
    limits: DpmLimits,
) -> None:
    channel = WatchedChannel(limits)
    channel.per_itp = 10 * limits.per_itp  # a controller that applies the wrong limits
    channel.per_path = 2 * limits.per_path
    channel.enable()
    channel.write(np.array([1.5 * limits.per_path[0], 0, 0, 0, 0, 0]))
    consume_all(channel)
    assert channel.violations == {
        "DPM step beyond the per-ITP limit",
        "DPM path total beyond the per-path limit",
    }


class FakeController:
    def __init__(self) -> None:
        self.pose = np.eye(4)

    def current_pose(self) -> np.ndarray:
        return self.pose


def test_commands_sum_dpm_offsets_and_measure_pr_targets_from_the_start() -> None:
    ctl = FakeController()
    per_path = np.array([50 * MM] * 3 + [0.17] * 3)
    commands = Commands(ctl, per_path)  # type: ignore[arg-type]
    commands("dpm_write", (np.array([10 * MM, 0, 0, 0, 0, 0]),))
    commands("dpm_write", (np.array([-4 * MM, 0, 2 * MM, 0, 0, 0]),))
    commands("read_pose", ())  # not a correction
    np.testing.assert_allclose(commands.extent, [10 * MM, 0, 2 * MM, 0, 0, 0])
    assert commands.limits == set()
    ctl.pose = make_transform(np.eye(3), np.array([30 * MM, 0, 0]))  # the arm moved 30 mm
    commands("write_pr", (10, make_transform(np.eye(3), np.array([35 * MM, 0, 0]))))
    np.testing.assert_allclose(commands.extent, [35 * MM, 0, 2 * MM, 0, 0, 0], atol=1e-15)
    assert commands.limits == set()  # 5 mm from where the arm is
    commands("dpm_write", (np.array([0, 60 * MM, 0, 0, 0, 0]),))
    commands("write_pr", (10, make_transform(np.eye(3), np.array([-30 * MM, 0, 0]))))
    assert commands.limits == {
        "DPM write beyond the per-path limit",
        "PR correction beyond the per-path limit",  # 60 mm from where the arm is
    }


def test_the_safe_state_names_what_is_left_on() -> None:
    io = SimpleNamespace(di_start=1, di_finish=2, do_ready=3)
    ctl = SimpleNamespace(
        dpm=SimpleNamespace(enabled=True, consumed=False),
        moving=True,
        di={1: True, 2: False},
        do={3: True},
    )
    assert unsafe_state(ctl, io) == (  # type: ignore[arg-type]  # the fields it reads
        "DPM tracking on",
        "move in flight",
        "DPM offset pending",
        "DI start on",
        "DO ready on",
    )
    ctl.dpm, ctl.moving, ctl.di, ctl.do = (
        SimpleNamespace(enabled=False, consumed=False),
        False,
        {},
        {},
    )
    assert unsafe_state(ctl, io) == ()  # type: ignore[arg-type]


def test_last_resort_ends_a_loop_that_makes_no_boundary_call() -> None:
    spins = 0
    with pytest.raises(Hang, match="wall clock"), last_resort(0.2):
        while True:  # the loop under test never ends by itself
            spins += 1
    assert spins > 0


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
