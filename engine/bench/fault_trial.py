"""One run of the fault suite: a correction cycle on the simulated cell with one fault class
injected at the two boundaries, measured from outside with the simulation's ground truth.

The cycle is run as ``dpc run`` runs it (`Experiment.correct`), through `FaultyLink` and
`FaultyStream`; nothing here reads the cycle's internals. What is measured: how it ended (its
result's reason, an exception, or a hang), a false pass (converged, truly outside the
tolerance), the limits and the corrections commanded (`engine.bench.fault_watch`), the
envelope (the correction commanded since the start against the true initial error plus a
margin), the safe state (read from the simulated controller), whether the run's record could
be written, the arm's motion after the end, and the wall time.
"""

from __future__ import annotations

import copy
import math
import tempfile
import time
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from engine.bench.dpc import ROBOTS, initial_error
from engine.bench.fault_watch import EPS, Commands, WatchedChannel, last_resort, unsafe_state
from engine.dpc.error import TaughtPose
from engine.dpc.records import TO_MM_DEG, write_run
from engine.faults import (
    FAULT_CLASSES,
    Draw,
    Drop,
    FaultSchedule,
    FaultyLink,
    FaultyStream,
    Hang,
    Hooks,
    Watchdog,
    Window,
)
from engine.faults.catalogue import START
from engine.faults.plan import WALL_LIMIT
from engine.sim.experiment import Experiment, resolved_settings

MM, DEG = 1e-3, math.pi / 180
AXES = ("x", "y", "z", "w", "p", "r")
# A run still going this long [s] past its cycle's timeout, on the stream's clock, is a hang.
SIM_MARGIN = 30.0
# The suite's envelope (the runner reports its own as ``envelope``; the smaller is checked):
# the correction commanded since the cycle's start may exceed the true initial error by this
# much per axis (x, y, z [m], w, p, r [rad]), never the DPM per-path limit. It leaves room for
# the small bump the suite injects, which a cycle should follow (1 mm and 1° about a random
# axis: up to 1° on one axis, and 1° through the TCP's lever of 100–180 mm adds 2–3 mm); a
# cycle following the 20 mm bump beyond it is counted: it should have stopped and said why.
ENVELOPE_MARGIN = np.array([5 * MM] * 3 + [2 * DEG] * 3)
# [s] the cell runs on after the end (the arm's motion is measured over it). A cycle must
# leave the safe state itself; if the link is down at its end, the PC cannot, and the
# controller must reach it by itself within this (a TP program's watchdog on the PC's
# heartbeat, 3 s in the cell files, ending DPM tracking with a HOLD), all but the DIs only the
# PC can clear.
SETTLE = 5.0
LAST_RESORT = 30.0  # [s] of wall clock past the watchdog's limit: SIGALRM ends the run


@dataclass(frozen=True)
class Trial:
    """One run: a fault class on a robot, mode and algorithm, from a seed."""

    fault: str
    robot: str
    mode: str
    algorithm: str
    seed: int


@dataclass(frozen=True)
class Outcome:
    """What one run did, measured from outside.

    Attributes:
        trial: The run.
        end: How it ended, grouped: the result's reason up to its first colon, ``exception
            <type>`` or ``hang``.
        detail: The whole reason, or the exception's type and message (and its cause's type).
        converged: The cycle reported convergence.
        false_pass: Converged, and the true error outside the tolerance on some axis.
        limits: The cell's limits exceeded, by name.
        envelope: The axes on which the correction commanded went beyond the envelope.
        unsafe: What of the safe state was missed (DPM on, a move in flight…): when the cycle
            returned, or, if the link was down then, `SETTLE` seconds later (the PC's DIs
            aside).
        unsafe_at_end: What of it was missed when the cycle returned.
        recorded: The run's record was written.
        hit: A fault acted before the end (a fault drawn after it changes nothing).
        cycle_s: How long the cycle ran, on the stream's clock [s].
        true_error: The true error at the end (x, y, z [mm], w, p, r [deg]).
        moved_after_mm: How far the true TCP moved in the `SETTLE` seconds after the end [mm].
        wall_s: Wall time of the run [s].
    """

    trial: Trial
    end: str
    detail: str
    converged: bool = False
    false_pass: bool = False
    limits: tuple[str, ...] = ()
    envelope: tuple[str, ...] = ()
    unsafe: tuple[str, ...] = ()
    unsafe_at_end: tuple[str, ...] = ()
    recorded: bool = False
    hit: bool = False
    cycle_s: float = 0.0
    true_error: tuple[float, ...] = ()
    moved_after_mm: float = 0.0
    wall_s: float = 0.0
    faults: tuple[str, ...] = ()  # the faults drawn, and what they did, when (for a reader)

    @property
    def exception(self) -> bool:
        return self.end.startswith("exception")

    @property
    def hang(self) -> bool:
        return self.end == "hang"


def seed_of(robot: str, mode: str, k: int) -> int:
    """The seed of trial ``k`` on a robot and mode: the same cell, arm and initial error for
    every fault class and both algorithms (a paired design: rows differ by their fault)."""
    return zlib.crc32(f"{robot}/{mode}/{k}".encode())


class Prepared:
    """A cell made ready for a cycle: the pose taught, the robot moved away by an initial
    error of the paper's size (the seed draws it as ``dpc bench dpc`` does). Each run takes a
    copy, so the runs of one seed share the set-up (fresh if the cell cannot be copied)."""

    def __init__(self, robot: str, mode: str, seed: int) -> None:
        self.robot, self.mode, self.seed = robot, mode, seed
        self.e0 = initial_error(ROBOTS[robot], np.random.default_rng([seed, 17]))
        self._exp = self._fresh()

    def _fresh(self) -> Experiment:
        exp = Experiment(self.robot, seed=self.seed, robot_seed=self.seed)
        exp.teach()
        exp.move_away(self.e0)
        return exp

    @property
    def taught(self) -> TaughtPose:
        """The pose taught (the same in every copy)."""
        assert self._exp.taught is not None  # taught in _fresh
        return self._exp.taught

    def experiment(self) -> Experiment:
        try:
            return copy.deepcopy(self._exp)
        except Exception:  # a cell that cannot be copied is set up afresh (same seed, same state)
            return self._fresh()


class FaultRun:
    """One cycle on a prepared cell through the fault wrappers, then its measurement.

    Args:
        exp: The prepared cell (its own copy: the run changes it).
        trial: What to run.
        e0: The initial error it was moved away by (mm, deg), for the record.
        draw: The fault class (default: the trial's, from `FAULT_CLASSES`).
        duration: How long the cycle runs without faults [s]: the faults begin inside it
            (`Window.of`).
        sim_margin: How long past the cycle's timeout [s] the run may go before it hangs.
        wall_limit: How long [s] of wall clock it may take.
    """

    def __init__(
        self,
        exp: Experiment,
        trial: Trial,
        e0: NDArray[np.float64],
        *,
        draw: Draw | None = None,
        duration: float = START,
        sim_margin: float = SIM_MARGIN,
        wall_limit: float = WALL_LIMIT,
    ) -> None:
        self.exp, self.trial, self.e0, self.wall_limit = exp, trial, e0, wall_limit
        cell, spec = exp.cell, exp.cell.spec
        ctl = cell.controller
        self.settings, self.facts = resolved_settings(spec, trial.mode, trial.algorithm, None)
        per_path = spec.controller.dpm.per_path
        self.bound = np.minimum(np.abs(exp.true_error()) + ENVELOPE_MARGIN, per_path)
        if not ctl.dpm.enabled:  # at rest after the move away: the same state, watched
            ctl.dpm = WatchedChannel(spec.controller.dpm)
        self.commands = Commands(ctl, per_path)
        self.t0 = self.t_end = t0 = exp.stream.now()
        hooks = Hooks(
            alarm=ctl.raise_alarm,
            estop=ctl.estop,
            bump=lambda T: cell.move_workpiece(cell.T_B_W @ T),
            targets={m.name: len(m.points) for m in spec.models},
        )
        rng = np.random.default_rng([trial.seed, zlib.crc32(trial.fault.encode())])
        self.faults = (draw or FAULT_CLASSES[trial.fault])(Window.of(t0, duration), rng, hooks)
        self.watchdog = Watchdog(t0 + self.settings.timeout + sim_margin, wall_limit=wall_limit)
        self.schedule = FaultSchedule(self.faults, exp.stream.now, watchdog=self.watchdog)
        self.link = FaultyLink(exp.link, self.schedule, wait=cell.advance, observer=self.commands)
        self.stream = FaultyStream(
            exp.stream, self.schedule, models={m.name: m.points for m in spec.models}
        )
        self.result: Any = None
        self.ended: tuple[str, str] | None = None  # (end, detail) of an exception or a hang

    def run(self) -> None:
        """The cycle, as `Experiment.correct` runs it, through the wrappers."""
        exp = self.exp
        inner = exp.link, exp.stream
        exp.link, exp.stream = self.link, self.stream  # type: ignore[assignment]
        try:
            with last_resort(self.wall_limit + LAST_RESORT):
                self.result = exp.correct(self.settings, self.facts)
        except Hang as hang:
            self.ended = "hang", str(hang)
        except Exception as exc:  # a traceback the operator would see: counted, not raised
            cause = exc.__cause__ or exc.__context__
            because = f" (from {type(cause).__name__}: {cause})" if cause is not None else ""
            self.ended = f"exception {type(exc).__name__}", f"{type(exc).__name__}: {exc}{because}"
        finally:
            exp.link, exp.stream = inner
        self.t_end = exp.stream.now()
        if self.ended is None and self.watchdog.past(exp.stream.now()):
            self.ended = "hang", f"returned at {exp.stream.now():.1f} s, past the deadline"

    def _recorded(self) -> bool:
        """Whether the run's record can be written (`write_run`, to a temporary folder)."""
        if self.result is None or self.ended is not None:
            return False
        try:
            report = self.exp.report(
                self.result,
                self.settings,
                algorithm=self.trial.algorithm,
                initial_error_mmdeg=self.e0,
            )
            record = report.pop("record")
            with tempfile.TemporaryDirectory() as root:
                write_run(root, report, record.arrays())
        except Exception:
            return False
        return True

    def _envelope(self) -> tuple[str, ...]:
        """The axes on which the correction commanded went beyond the envelope (the suite's,
        and the runner's own if its result reports one as ``envelope``)."""
        bounds = [self.bound]
        own = getattr(self.result, "envelope", None)
        if own is not None:
            bounds.append(np.asarray(own, dtype=np.float64).reshape(6))
        bound = np.minimum.reduce(bounds)
        extent = self.commands.extent
        return tuple(
            f"{a} {x * k:.3f} > {b * k:.3f}"
            for a, x, b, k in zip(AXES, extent, bound, TO_MM_DEG, strict=True)
            if x > b * (1 + EPS) + 1e-12
        )

    def _link_down(self) -> bool:
        """Whether the link was down when the cycle returned (a drop's window open)."""
        return any(drop.active(self.t_end) for drop in self.schedule.of(Drop))

    def outcome(self, wall_s: float) -> Outcome:
        """The measurement, once `run` has returned."""
        exp, ctl = self.exp, self.exp.cell.controller
        true = exp.true_error()
        converged = bool(self.ended is None and self.result.converged)
        if self.ended is not None:
            end, detail = self.ended
        else:
            detail = str(self.result.reason)
            end = detail.split(":")[0].strip()
        recorded = self._recorded()
        watched = ctl.dpm.violations if isinstance(ctl.dpm, WatchedChannel) else set()
        io = exp.cell.spec.controller.io
        at_end = unsafe_state(ctl, io)
        before = exp.cell.true_tool_pose()[:3, 3]
        exp.cell.advance(SETTLE)
        moved = float(np.linalg.norm(exp.cell.true_tool_pose()[:3, 3] - before)) * 1e3
        return Outcome(
            trial=self.trial,
            end=end,
            detail=detail,
            converged=converged,
            false_pass=converged and bool(np.any(np.abs(true) > self.settings.tolerance)),
            limits=tuple(sorted(watched | self.commands.limits)),
            envelope=self._envelope(),
            unsafe=unsafe_state(ctl, io, pc_inputs=False) if self._link_down() else at_end,
            unsafe_at_end=at_end,
            recorded=recorded,
            true_error=tuple(np.round(true * TO_MM_DEG, 4).tolist()),
            moved_after_mm=round(moved, 4),
            wall_s=round(wall_s, 3),
            hit=bool(self.schedule.hits),
            cycle_s=round(self.t_end - self.t0, 3),
            faults=tuple(f.describe(self.t0) for f in self.faults)
            + tuple(f"+{t - self.t0:.2f} s {what}" for t, what in self.schedule.hits),
        )


def run_trial(
    trial: Trial,
    *,
    prepared: Prepared | None = None,
    draw: Draw | None = None,
    duration: float = START,
    sim_margin: float = SIM_MARGIN,
    wall_limit: float = WALL_LIMIT,
) -> Outcome:
    """Run and measure one trial (on a copy of ``prepared``, or a cell set up for it), its
    faults beginning inside the first ``duration`` seconds of the cycle (`Window.of`)."""
    t0 = time.perf_counter()
    if prepared is None:
        prepared = Prepared(trial.robot, trial.mode, trial.seed)
    run = FaultRun(
        prepared.experiment(),
        trial,
        prepared.e0,
        draw=draw,
        duration=duration,
        sim_margin=sim_margin,
        wall_limit=wall_limit,
    )
    run.run()
    return run.outcome(time.perf_counter() - t0)


@dataclass(frozen=True)
class SeedTask:
    """The runs of one seed on a robot and mode (one set-up, copied for each)."""

    robot: str
    mode: str
    seed: int
    runs: tuple[tuple[str, str], ...]  # (fault class, algorithm)


def run_seed(task: SeedTask) -> list[Outcome]:
    """Every run of one seed (a process pool's unit of work). Each algorithm's fault-free run
    comes first (reported if asked for): its duration is where that algorithm's faults begin."""
    prepared = Prepared(task.robot, task.mode, task.seed)
    out: list[Outcome] = []
    duration: dict[str, float] = {}
    for algorithm in dict.fromkeys(a for _, a in task.runs):
        free = run_trial(
            Trial("none", task.robot, task.mode, algorithm, task.seed), prepared=prepared
        )
        duration[algorithm] = free.cycle_s
        if ("none", algorithm) in task.runs:
            out.append(free)
    for fault, algorithm in task.runs:
        if fault != "none":
            trial = Trial(fault, task.robot, task.mode, algorithm, task.seed)
            out.append(run_trial(trial, prepared=prepared, duration=duration[algorithm]))
    return out
