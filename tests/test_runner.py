"""The runner under faults at its two boundaries: every fault ends by name in a safe state,
and no verdict is wrong against the simulation's ground truth."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
import pytest

from engine.dpc.cycles import CellFacts, run_cycle
from engine.dpc.result import CycleResult
from engine.dpc.settings import preset
from engine.errors import TrackerTimeout
from engine.geometry import pose_from_xyzwpr_mmdeg
from engine.sim.experiment import Experiment
from engine.sim.links import SimRobotLink, SimTrackerStream
from engine.tracker.frame import TrackerFrame

TABLE_1 = np.array([10.5, 17.5, -5.5, -0.9, -0.6, -2.0])  # mm, deg
TOL = np.array([0.050] * 3 + [0.050] * 3)  # mm, deg


class Faulty(SimTrackerStream):
    """A stream whose frames, from ``t0`` s into the cycle, pass through ``fault``."""

    def __init__(self, exp: Experiment, fault: Callable[[TrackerFrame, Faulty], TrackerFrame]):
        super().__init__(exp.cell)
        self._next = exp.stream._next
        self.fault, self.t0, self.last = fault, exp.cell.now + 0.5, None
        self.calls = 0

    def next_frame(self, timeout: float | None = None) -> TrackerFrame:
        frame = super().next_frame(timeout)
        if self.cell.now >= self.t0:
            self.calls += 1
            frame = self.fault(frame, self)
        self.last = frame
        return frame


def _setup(robot: str = "lrmate200ic", seed: int = 1) -> Experiment:
    exp = Experiment(robot, seed=seed)
    exp.teach()
    exp.move_away(TABLE_1)
    return exp


def _run(
    exp: Experiment,
    algorithm: str,
    mode: str,
    *,
    link: SimRobotLink | None = None,
    stream: SimTrackerStream | None = None,
    timeout: float = 8.0,
) -> CycleResult:
    settings = replace(preset(exp.cell.spec, algorithm, mode), timeout=timeout)  # type: ignore[arg-type]
    facts = CellFacts.of(exp.cell.spec, algorithm)
    assert exp.taught is not None
    return run_cycle(
        link or exp.link, stream or exp.stream, exp.taught, exp.T_C_U[:3, :3], settings, facts
    )


def _safe(exp: Experiment) -> None:
    """The simulation's truth: nothing moving, DPM off, the handshake cleared."""
    ctl, io = exp.cell.controller, exp.cell.spec.controller.io
    assert not ctl.moving and not ctl.dpm.enabled
    assert not ctl.di.get(io.di_start, False) and not ctl.di.get(io.di_finish, False)


def _no_false_pass(exp: Experiment, result: CycleResult) -> None:
    if result.converged:
        true = np.abs(exp.true_error()) * np.array([1e3] * 3 + [180 / np.pi] * 3)
        assert np.all(true <= TOL), (result.reason, true)


CASES = [(a, m) for a in ("best", "paper") for m in ("dpm", "pr")]


@pytest.mark.parametrize(("algorithm", "mode"), CASES)
def test_a_stalled_pc_neither_passes_falsely_nor_acts_on_stale_frames(
    algorithm: str, mode: str
) -> None:
    # One link call held 2 s mid-cycle (the PC stalls): the frames queued meanwhile are
    # dropped, not worked through.
    exp = _setup()
    calls = {"n": 0}

    class Stalling(SimRobotLink):
        def _call(self, fn):  # type: ignore[no-untyped-def]
            calls["n"] += 1
            if calls["n"] == 12:
                self.cell.advance(2.0)
            return super()._call(fn)

    result = _run(exp, algorithm, mode, link=Stalling(exp.cell))
    if algorithm == "best":
        _no_false_pass(exp, result)
    _safe(exp)
    assert result.frames["stale"] >= 1


@pytest.mark.parametrize(("algorithm", "mode"), CASES)
def test_frozen_poses_end_the_cycle_before_it_walks_away(algorithm: str, mode: str) -> None:
    exp = _setup()
    start = exp.cell.true_tool_pose()

    def frozen(frame: TrackerFrame, s: Faulty) -> TrackerFrame:
        return frame if s.last is None else replace(frame, models=s.last.models)

    result = _run(exp, algorithm, mode, stream=Faulty(exp, frozen))
    assert not result.converged and result.reason.startswith("tracker stream stale")
    _safe(exp)
    moved = np.linalg.norm(exp.cell.true_tool_pose()[:3, 3] - start[:3, 3])
    assert moved <= np.linalg.norm(TABLE_1[:3]) * 1e-3 + 5e-3  # within the envelope


@pytest.mark.parametrize("what", ["repeated", "backwards"])
def test_stuck_or_reversed_time_stamps_end_the_cycle(what: str) -> None:
    exp = _setup()

    def stuck(frame: TrackerFrame, s: Faulty) -> TrackerFrame:
        if s.last is None:
            return frame
        if what == "repeated":
            return s.last
        return replace(frame, t_exposure=s.last.t_exposure - 0.1)

    result = _run(exp, "best", "dpm", stream=Faulty(exp, stuck))
    assert not result.converged and result.reason.startswith("tracker stream stale")
    _safe(exp)


@pytest.mark.parametrize(("algorithm", "mode"), CASES)
def test_nan_and_outlier_frames_are_rejected_never_acted_on(algorithm: str, mode: str) -> None:
    exp = _setup()
    T0 = exp.cell.true_tool_pose()

    def bad(frame: TrackerFrame, s: Faulty) -> TrackerFrame:
        if s.calls > 6:
            return frame
        tool = frame.models["tool"]
        if tool.T_C_M is None:
            return frame
        T = tool.T_C_M.copy()
        if s.calls == 1:
            T[0, 3] = np.nan
        else:  # five frames 5 mm off
            T[:3, 3] += [5e-3, 0, 0]
        return replace(frame, models=frame.models | {"tool": replace(tool, T_C_M=T)})

    result = _run(exp, algorithm, mode, stream=Faulty(exp, bad))
    assert result.frames["invalid"] == 1 and result.frames["outliers"] >= 5
    assert result.converged, result.reason
    if algorithm == "best":  # the paper's verdict has no bound: it may pass falsely anyway
        _no_false_pass(exp, result)
    # Never moved the wrong way: the tool went from where it started towards the pose.
    travel = np.linalg.norm(exp.cell.true_tool_pose()[:3, 3] - T0[:3, 3])
    assert travel <= np.linalg.norm(TABLE_1[:3]) * 1e-3 + 0.5e-3


@pytest.mark.parametrize("mode", ["dpm", "pr"])
def test_a_dropped_link_ends_in_the_safe_state_with_its_cause(mode: str) -> None:
    exp = _setup()
    t_drop = exp.cell.now + 0.6

    class Dropping(SimRobotLink):
        def _call(self, fn):  # type: ignore[no-untyped-def]
            if self.cell.now >= t_drop and fn.__name__ not in ("hold", "dpm_disable"):
                raise ConnectionResetError(104, "Connection reset by peer")
            return super()._call(fn)

    result = _run(exp, "best", mode, link=Dropping(exp.cell))
    assert not result.converged and result.reason.startswith("link fault")
    assert result.cause is not None and result.cause.startswith("ConnectionResetError")
    # The DIs could not be cleared over the dropped link: the safe state says so (HOLD and
    # DPM off got through in this test's link; the TP program waits for DI[start] to drop).
    if mode == "dpm":
        assert "NOT reached: DI[101] off failed (ConnectionResetError" in result.safe_state
    ctl = exp.cell.controller
    assert not ctl.moving and not ctl.dpm.enabled


def test_a_link_back_after_a_drop_lets_the_safe_end_finish() -> None:
    # The link drops for 1.5 s mid-cycle: the cycle ends "link fault", and the safe end, tried
    # again once a frame, reaches the whole safe state once the link is back.
    exp = _setup()
    window = (exp.cell.now + 0.6, exp.cell.now + 2.1)

    class Dropping(SimRobotLink):
        def _call(self, fn):  # type: ignore[no-untyped-def]
            if window[0] <= self.cell.now < window[1]:
                self.cell.advance(self.latency)  # a refused call still costs a round trip
                raise ConnectionResetError(104, "Connection reset by peer")
            return super()._call(fn)

    result = _run(exp, "best", "dpm", link=Dropping(exp.cell))
    assert result.reason.startswith("link fault") and "NOT" not in result.safe_state
    _safe(exp)


def test_a_dead_pc_leaves_no_tracking_on() -> None:
    # The link drops for good: the PC cannot end tracking, the TP program's watchdog does
    # (the heartbeat stopped with the link).
    exp = _setup()
    t_drop = exp.cell.now + 0.6

    class Dead(SimRobotLink):
        def _call(self, fn):  # type: ignore[no-untyped-def]
            if self.cell.now >= t_drop:
                self.cell.advance(self.latency)
                raise ConnectionResetError(104, "Connection reset by peer")
            return super()._call(fn)

    result = _run(exp, "best", "dpm", link=Dead(exp.cell))
    assert result.reason.startswith("link fault") and "NOT reached" in result.safe_state
    # Within the safe end's 10 s the watchdog's 3 s ran out: tracking ended on the robot's
    # side, and it stays ended although the dead PC's DI[start] is still on.
    ctl, io = exp.cell.controller, exp.cell.spec.controller.io
    for _ in range(2):
        assert not ctl.moving and not ctl.dpm.enabled and not ctl.do.get(io.do_ready, False)
        exp.cell.advance(5.0)


def test_a_transient_timeout_is_retried() -> None:
    exp = _setup()
    failed = {"n": 0}

    class Flaky(SimRobotLink):
        def read_pose(self):  # type: ignore[no-untyped-def]
            if failed["n"] == 0:
                failed["n"] += 1
                raise TimeoutError("no answer within 0.5 s")
            return super().read_pose()

    result = _run(exp, "best", "pr", link=Flaky(exp.cell))
    assert failed["n"] == 1 and result.converged, result.reason
    _no_false_pass(exp, result)


@pytest.mark.parametrize("mode", ["dpm", "pr"])
def test_an_alarm_ends_the_cycle_by_its_code(mode: str) -> None:
    exp = _setup()

    def estop(frame: TrackerFrame, s: Faulty) -> TrackerFrame:
        if s.calls == 1:
            exp.cell.controller.estop()
        return frame

    result = _run(exp, "best", mode, stream=Faulty(exp, estop))
    assert not result.converged and result.reason.startswith("alarm SRVO-001")
    _safe(exp)


def test_a_dropout_holds_then_a_long_one_ends_the_cycle() -> None:
    exp = _setup()

    class Dropout(SimTrackerStream):
        def __init__(self, seconds: float) -> None:
            super().__init__(exp.cell)
            self._next = exp.stream._next
            self.window = (exp.cell.now + 0.5, exp.cell.now + 0.5 + seconds)

        def next_frame(self, timeout: float | None = None) -> TrackerFrame:
            deadline = None if timeout is None else self.cell.now + timeout
            while True:
                left = None if deadline is None else deadline - self.cell.now
                if left is not None and left <= 0:
                    raise TrackerTimeout("no frame")
                frame = super().next_frame(left)
                if not self.window[0] <= frame.t_delivery < self.window[1]:
                    return frame

    short = _run(exp, "best", "dpm", stream=Dropout(0.3))
    assert short.converged, short.reason
    _no_false_pass(exp, short)
    exp = _setup()
    long = _run(exp, "best", "dpm", stream=Dropout(3.0))
    assert not long.converged and long.reason.startswith("tracker stream silent")
    _safe(exp)


@pytest.mark.parametrize("mode", ["dpm", "pr"])
def test_a_workpiece_moved_far_ends_at_the_envelope(mode: str) -> None:
    # The cube pushed 20 mm mid-cycle: the pose moves with it, beyond the envelope of this
    # cycle (its first error plus 5 mm): the cycle stops there rather than follow.
    exp = _setup()
    T_B_W = exp.cell.T_B_W.copy()

    def bump(frame: TrackerFrame, s: Faulty) -> TrackerFrame:
        if s.calls == 1:
            exp.cell.move_workpiece(T_B_W @ pose_from_xyzwpr_mmdeg([20, 0, 0, 0, 0, 0]))
        return frame

    result = _run(exp, "best", mode, stream=Faulty(exp, bump))
    assert not result.converged and result.reason.startswith("envelope"), result.reason
    assert result.envelope is not None
    _safe(exp)


def test_a_timeout_names_the_axis_the_verdict_could_not_confirm() -> None:
    # 0.5 s is too short for the first correction (17.5 mm on Y): the last estimate was still
    # the first, and the timeout says which axis's bound was furthest outside, and by how much.
    exp = _setup()
    result = _run(exp, "best", "pr", timeout=0.5)
    assert not result.converged
    assert result.reason.startswith("timeout: not confirmed inside the tolerance: on Y, "), result
    assert "> 0.050 mm" in result.reason
