"""A live session on the simulated cell: what an operator's HMI (or a script) drives.

One thread owns the cell: it runs one command at a time, each paced to the wall clock, and it
alone advances the cell and builds the `Snapshot`s it publishes (about 30 a second while it
works, and on request when idle). Any other thread submits commands, which are checked in the
caller (bad input raises `InputError` there and never reaches the cell), and reads snapshots.

Determinism: the simulation's time runs only while a command runs; between commands the cell
is at rest and its clock stands still. A session is thus a function of its seed and the
commands it was given, and a cycle started on a fresh session gives exactly what ``dpc run``
gives with the same seed and settings (`engine.sim.experiment`: one set-up path for both).
"""

from __future__ import annotations

import logging
import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from engine.calibration.measure import MeasureSettings
from engine.cell.description import CellSpec, load_cell
from engine.dpc.cycles import CellFacts
from engine.dpc.error import TaughtPose, cycle_error
from engine.dpc.loop import move_pr_and_wait, pause
from engine.dpc.records import TO_MM_DEG, write_run
from engine.dpc.settings import DEFAULT_ALGORITHM, MODES, DpcSettings, preset
from engine.errors import DpcError, InputError
from engine.geometry import pose_from_xyzwpr_mmdeg
from engine.session.history import RunHistory, verdict
from engine.session.live import LiveTrace
from engine.session.metrology import (
    MAX_VISITS,
    MIN_VISITS,
    REPEATABILITY_KINDS,
    Metrology,
    check_calibration_request,
)
from engine.session.snapshot import Event, Operator, Snapshot, take_snapshot
from engine.sim.experiment import TABLE1_INITIAL_ERROR, Experiment, check_initial_error
from engine.sim.frames import (
    ProbedFrame,
    pivot_tcp,
    probe_user_frame,
    probe_workpiece_321,
    probe_workpiece_frame,
)
from engine.sim.options import SimOptions
from engine.sim.probe import SimProbe
from engine.sim.task import jog_to_hole
from engine.tracker.frame import TrackerFrame

log = logging.getLogger(__name__)

PUBLISH_PERIOD = 1 / 30  # [s] of wall time between snapshots while the cell works
EVENTS_KEPT = 50
JOG_REGISTER = 8  # PR[8] carries a jog's target (PR[1] the set-up move, PR[9] pivoting)
JOG_SPEED = 0.05  # [m/s] a jog's linear speed, as a pendant's medium override
JOG_STEP_MAX_MM = 50.0  # [mm] one jog step at most (a pendant's incremental jog is smaller)
JOG_STEP_MAX_DEG = 10.0  # [deg]
MOVE_SPEED = 0.1  # [m/s] a move to a taught pose
WORKPIECE_MOVE_MAX_MM = 300.0  # [mm] the cube moved from its place in the cell file, at most
WORKPIECE_MOVE_MAX_DEG = 45.0  # [deg]
AXES = ("X", "Y", "Z", "W", "P", "R")
JOG_FRAMES = ("user", "tool")
CYCLE = "Correction cycle"  # the name a running cycle has in `Snapshot.busy`
REPEATABILITY = "Repeatability test"
CALIBRATION = "Calibration"
STOPPABLE = (CYCLE, REPEATABILITY, CALIBRATION)  # what the operator's Stop ends
WORKPIECE_METHODS = ("three-point", "3-2-1")


class SessionBusy(InputError):
    """A command was refused because another one is running."""


@dataclass
class _Taught:
    name: str
    pose: TaughtPose
    T_W_T_true: NDArray[np.float64]  # where the tool truly was, in W (the run's truth)


def _finite(values: ArrayLike, n: int, what: str) -> NDArray[np.float64]:
    try:
        arr = np.asarray(values, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise InputError(f"{what} must be {n} numbers, got {values!r}") from None
    if arr.shape != (n,) or not np.isfinite(arr).all():
        raise InputError(f"{what} must be {n} finite numbers, got {arr.tolist()}")
    return arr


def facts_for(spec: CellSpec, algorithm: str, settings: DpcSettings) -> CellFacts:
    """The cell's facts for ``settings``: those of the preset ``algorithm`` names, else of a
    preset with the same filter (the stepwise cycle needs its preset's noise floor)."""
    if algorithm not in spec.dpc:
        same = [name for name, p in spec.dpc.items() if p.filter == settings.filter]
        algorithm = same[0] if same else next(iter(spec.dpc))
    return CellFacts.of(spec, algorithm)


def _check_set_up(
    spec: CellSpec, seed: object, options: object, algorithm: object, mode: object
) -> None:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    if not isinstance(options, SimOptions):
        raise InputError(f"options must be SimOptions, got {type(options).__name__}")
    if algorithm not in spec.dpc:
        raise InputError(f"algorithm {algorithm!r} unknown; allowed: {', '.join(spec.dpc)}")
    if mode not in MODES:
        raise InputError(f"mode {mode!r} invalid; allowed: {', '.join(MODES)}")


class Session:
    """The live cell and everything an operator does to it.

    Args:
        robot: Cell name or file path (or description).
        seed: The run's seed (`SimCell`).
        options: Simulation settings (noise, latencies, robot error level).
        algorithm: The preset the control settings start from (``paper`` or ``best``, the
            default: `DEFAULT_ALGORITHM`).
        mode: ``dpm`` or ``pr``.
        initial_error_mmdeg: Where the robot is left from the pose taught at set-up (the
            paper's Table 1 by default), so that the first cycle has a real error to correct.
        over_hole: Set up for the insertion task: the pin jogged over the hole before the pose
            is taught (``dpc run --insert``'s set-up).
        realtime: Pace the cell to the wall clock (``speed`` times); off, commands run as fast
            as the simulation computes (tests, scripts).
        record_dir: Where runs are written (`write_run`); None keeps them in memory only.
    """

    def __init__(
        self,
        robot: str | Path | CellSpec = "lrmate200ic",
        *,
        seed: int = 0,
        options: SimOptions | None = None,
        algorithm: str = DEFAULT_ALGORITHM,
        mode: str = "dpm",
        initial_error_mmdeg: ArrayLike = TABLE1_INITIAL_ERROR,
        over_hole: bool = False,
        realtime: bool = True,
        speed: float = 1.0,
        record_dir: str | Path | None = None,
    ) -> None:
        if not (isinstance(speed, int | float) and math.isfinite(speed) and 0.1 <= speed <= 100):
            raise InputError(f"speed = {speed!r} out of range; allowed 0.1 to 100")
        self.realtime, self.speed = realtime, float(speed)
        self.record_dir = None if record_dir is None else Path(record_dir)
        self.history = RunHistory()
        self._queue: queue.Queue[tuple[str, Callable[[], str | None]] | None] = queue.Queue()
        self._lock = threading.Lock()  # the state other threads read or request
        self._busy: str | None = None
        self._pending = 0
        self._submitted = self._finished = 0  # commands accepted, and done and published
        self._stop = threading.Event()  # the operator's Stop, for the running cycle
        self._estop = threading.Event()  # E-STOP requested, applied at the next instant
        self._estopped = False  # an E-STOP came during the running command
        self._requested = self._answered = 0  # publications asked for, and made after
        self._events: deque[Event] = deque(maxlen=EVENTS_KEPT)
        self._n_events = 0
        self._n_snapshots = 0
        self._wall_published = -math.inf
        self._last_run: dict | None = None
        self._snapshot: Snapshot | None = None
        self._closed = False
        options = SimOptions() if options is None else options
        spec = robot if isinstance(robot, CellSpec) else load_cell(robot)
        _check_set_up(spec, seed, options, algorithm, mode)
        self._install(spec, seed, options, algorithm, mode, initial_error_mmdeg, over_hole)
        self._publish()
        self._thread = threading.Thread(target=self._work, name="session", daemon=True)
        self._thread.start()

    # -- set-up -------------------------------------------------------------------------

    def _install(
        self,
        spec: CellSpec,
        seed: int,
        options: SimOptions,
        algorithm: str,
        mode: str,
        initial_error_mmdeg: ArrayLike,
        over_hole: bool,
    ) -> None:
        """A new cell as ``dpc run`` sets it up: (over the hole,) a pose taught where the
        robot stands, the robot moved away from it by the initial error; at full speed: this
        is the cell as the operator finds it."""
        spec = options.apply(spec)
        settings = preset(spec, algorithm, mode)  # type: ignore[arg-type]
        facts_for(spec, algorithm, settings).check(settings)
        e0 = check_initial_error(spec, initial_error_mmdeg)
        exp = Experiment(spec, seed=seed)
        if over_hole:
            jog_to_hole(exp.cell, exp.link)
        exp.teach()
        exp.move_away(e0)
        assert exp.taught is not None and exp.T_W_T_true is not None
        with self._lock:
            self.exp = exp
            self.options = options
            self._seed = seed
            self._initial_error = e0
            self._algorithm = algorithm
            self._settings = settings
            self._insert = over_hole
            self._taught = [_Taught("P1", exp.taught, exp.T_W_T_true)]
            self._selected: int | None = 0
            self._R_C_U = exp.T_C_U[:3, :3]
            self._user_frame = "the cell file's, exact"
            self._frames_report: dict[str, dict] = {}
            self.metrology = Metrology()
            self._progress: tuple[str, int, int] | None = None
        self._live = LiveTrace(exp.cell.spec.tracker.rate)
        self._frame: TrackerFrame | None = None
        self._error: NDArray[np.float64] | None = None
        self._seen = exp.cell.n_delivered - 1
        self._take_frames()  # the error as the robot was left: shown before anything runs
        exp.cell.clock.set_realtime(self.realtime, self.speed)
        exp.cell.clock.on_advance = self._on_advance

    # -- the cell's thread --------------------------------------------------------------

    def _work(self) -> None:
        while True:
            try:
                job = self._queue.get(timeout=PUBLISH_PERIOD)
            except queue.Empty:
                if self._requested != self._answered:
                    self._publish()
                continue
            if job is None:
                return
            name, fn = job
            with self._lock:
                self._pending -= 1
                self._busy = name
            self.exp.cell.clock.set_realtime(self.realtime, self.speed)  # idle time is not
            try:
                done = fn()
                if done:
                    self._event("done", name, done)
            except DpcError as e:
                self._event("error", f"{name} failed", str(e))
            except Exception as e:  # a bug: report it, keep the session alive
                log.exception("%s failed", name)
                self._event("error", f"{name} failed (internal error)", repr(e))
            finally:
                if self._estop.is_set():  # pressed after the last instant of the command
                    self._estop.clear()
                    self.exp.cell.controller.estop()
                with self._lock:
                    self._busy = None
                    self._progress = None
                self._publish()
                with self._lock:
                    self._finished += 1  # after the snapshot that shows it done

    def _on_advance(self, _t: float) -> None:
        """At every instant of the simulation (on the cell's thread)."""
        if self._estop.is_set():
            self._estop.clear()
            self.exp.cell.controller.estop()
        cell = self.exp.cell
        if cell.n_delivered != self._seen:
            self._take_frames()
        if time.monotonic() - self._wall_published >= PUBLISH_PERIOD:
            self._publish()

    def _take_frames(self) -> None:
        cell = self.exp.cell
        new = min(cell.n_delivered - self._seen, len(cell.frames))
        self._seen = cell.n_delivered
        if new <= 0:
            return
        entry = self._current()
        for frame in list(cell.frames)[-new:]:
            T_C_T, T_C_W = frame.pose("tool"), frame.pose("workpiece")
            if entry is not None and T_C_T is not None and T_C_W is not None:
                self._error = cycle_error(T_C_T, T_C_W, entry.pose, self._R_C_U)
                self._live.frames.append(frame.t_exposure, self._error)
            else:
                self._error = None
            self._frame = frame
        self._live.trail.append(cell.now, cell.true_tool_pose()[:3, 3])

    def _on_estimate(
        self, _t: float, error: NDArray[np.float64], offset: NDArray[np.float64]
    ) -> dict[str, NDArray[np.float64]]:
        self._live.estimates.append(self.exp.cell.now, np.concatenate([error, offset]))
        return {}

    def _current(self) -> _Taught | None:
        return None if self._selected is None else self._taught[self._selected]

    def _event(self, level: str, title: str, text: str) -> None:
        with self._lock:
            self._n_events += 1
            self._events.append(Event(self._n_events, level, title, text))
            self._requested += 1

    def _publish(self) -> None:
        """Build and publish a snapshot (on the cell's thread only: it reads the cell)."""
        self._wall_published = time.monotonic()
        with self._lock:
            asked = self._requested
            self._n_snapshots += 1
            number, busy = self._n_snapshots, self._busy
            op = Operator(
                seed=self._seed,
                options=self.options,
                taught=tuple((t.name, t.pose) for t in self._taught),
                selected=self._selected,
                settings=self._settings,
                algorithm=self._algorithm,
                insert=self._insert,
                user_frame=self._user_frame,
                frames_report=dict(self._frames_report),
                runs=tuple(r.summary() for r in self.history.entries()),
                last_run=self._last_run,
                events=tuple(self._events),
                progress=self._progress,
                metrology=self.metrology.record(),
            )
        try:
            self._snapshot = take_snapshot(
                number, self.exp.cell, self._frame, self._error, self._live, busy, op
            )
        except Exception:  # a bug in presenting: keep the cell's thread and the last snapshot
            log.exception("snapshot %d failed", number)
        with self._lock:
            self._answered = max(self._answered, asked)

    # -- commands -----------------------------------------------------------------------

    def _submit(self, name: str, fn: Callable[[], str | None], *, urgent: bool = False) -> None:
        with self._lock:
            if self._closed:
                raise InputError("the session is closed")
            if not urgent:
                self._refuse_if_busy(name)
                self._stop.clear()  # a Stop or E-STOP pressed before belongs to what came before
                self._estopped = False
            self._pending += 1
            self._submitted += 1
            self._queue.put((name, fn))

    def _refuse_if_busy(self, name: str) -> None:
        """(Holding the lock.) Refuse ``name`` while a command runs or is queued."""
        if self._busy is not None or self._pending:
            ends = "Stop ends it, E-STOP any motion" if self._busy in STOPPABLE else "E-STOP"
            raise SessionBusy(
                f"{name} refused: the cell is busy ({self._busy or 'a command is queued'}); "
                f"wait for it to finish ({ends})"
            )

    def _check_no_alarm(self, what: str) -> None:
        alarm = self.exp.cell.controller.alarm
        if alarm is not None:
            raise InputError(f"{what} refused: alarm {alarm} on the controller; Reset it first")

    def reset(
        self,
        robot: str | Path | CellSpec | None = None,
        *,
        seed: int | None = None,
        options: SimOptions | None = None,
        algorithm: str | None = None,
        mode: str | None = None,
        initial_error_mmdeg: ArrayLike | None = None,
        over_hole: bool = False,
    ) -> None:
        """A new cell (by default the same robot, seed, options, preset, mode and initial
        error), set up as at the start; the runs recorded so far are kept."""
        robot = self.exp.cell.spec.path if robot is None else robot  # its file, re-read
        seed = self._seed if seed is None else seed
        options = self.options if options is None else options
        algorithm = self._algorithm if algorithm is None else algorithm
        if algorithm == "custom":  # an edit of a preset: the set-up starts from that preset
            same = [
                n for n, p in self.exp.cell.spec.dpc.items() if p.filter == self._settings.filter
            ]
            algorithm = same[0] if same else DEFAULT_ALGORITHM
        mode = self._settings.mode if mode is None else mode
        e0 = self._initial_error if initial_error_mmdeg is None else initial_error_mmdeg
        spec = robot if isinstance(robot, CellSpec) else load_cell(robot)  # raises ConfigError
        _check_set_up(spec, seed, options, algorithm, mode)
        check_initial_error(options.apply(spec), e0)
        if not isinstance(over_hole, bool):
            raise InputError(f"over_hole must be true or false, got {over_hole!r}")

        def job() -> str:
            self._install(spec, seed, options, str(algorithm), str(mode), e0, over_hole)
            where = " over the hole" if over_hole else ""
            return f"{spec.robot_model}, seed {seed}: P1 taught{where}, robot moved away from it"

        self._submit("Reset", job)

    def configure(
        self,
        settings: DpcSettings | None = None,
        *,
        algorithm: str | None = None,
        insert: bool | None = None,
    ) -> None:
        """Set the control settings (and the preset they came from, ``custom`` if edited), and
        whether a converged cycle is followed by the insertion; for the next start. Checked
        against the cell; refused while a command runs."""
        spec = self.exp.cell.spec
        settings = self._settings if settings is None else settings
        if not isinstance(settings, DpcSettings):
            raise InputError(f"settings must be DpcSettings, got {type(settings).__name__}")
        algorithm = self._algorithm if algorithm is None else algorithm
        if algorithm != "custom" and algorithm not in spec.dpc:
            allowed = ", ".join([*spec.dpc, "custom"])
            raise InputError(f"algorithm {algorithm!r} unknown; allowed: {allowed}")
        facts_for(spec, algorithm, settings).check(settings)
        if insert is not None and not isinstance(insert, bool):
            raise InputError(f"insert must be true or false, got {insert!r}")
        with self._lock:
            self._refuse_if_busy("Settings")
            self._settings, self._algorithm = settings, algorithm
            if insert is not None:
                self._insert = insert
            self._requested += 1

    def load_preset(self, algorithm: str, mode: str | None = None) -> DpcSettings:
        """Configure from the cell file's preset ``algorithm`` (``paper``, ``best``) in
        ``mode`` (by default the current one); returns the settings."""
        mode = self._settings.mode if mode is None else mode
        if mode not in MODES:
            raise InputError(f"mode {mode!r} invalid; allowed: {', '.join(MODES)}")
        settings = preset(self.exp.cell.spec, algorithm, mode)  # type: ignore[arg-type]
        self.configure(settings, algorithm=algorithm)
        return settings

    def start_cycle(self) -> None:
        """Correct onto the selected taught pose from where the robot stands."""
        if self._selected is None:
            raise InputError("Start refused: no taught pose selected; teach one first")
        self._check_no_alarm("Start")
        settings, algorithm, insert = self._settings, self._algorithm, self._insert
        entry = self._taught[self._selected]
        facts = facts_for(self.exp.cell.spec, algorithm, settings)
        self._submit(CYCLE, lambda: self._cycle(entry, settings, facts, algorithm, insert))

    def _cycle(
        self,
        entry: _Taught,
        settings: DpcSettings,
        facts: CellFacts,
        algorithm: str,
        insert: bool,
    ) -> str:
        exp = self.exp
        exp.taught, exp.T_W_T_true = entry.pose, entry.T_W_T_true
        exp.cell.trical.zero((exp.cell.T_B_W @ entry.T_W_T_true)[:3, 3])
        result = exp.correct(
            settings, facts, R_C_U=self._R_C_U, observer=self._on_estimate, stop=self._stop
        )
        report = exp.report(result, settings, algorithm=algorithm, insert=insert)
        record = report.pop("record")
        if self._estopped:
            report["reason"] = f"E-STOP (SRVO-001): {report['reason']}"
        report |= verdict(report, settings)
        report["taught"] = entry.name
        report["user_frame"] = self._user_frame
        o = self.options
        report["options"] = {
            "noise_scale": o.noise_scale,
            "error_scale": o.error_scale,
            "tracker_latency_s": o.tracker_latency,
            "pc_latency_s": o.pc_latency,
        }
        series = record.arrays()
        run = self.history.add(report, series)  # kept first: a failing disk loses nothing
        if self.record_dir is not None:
            try:
                report["run_folder"] = str(write_run(self.record_dir, report, series))
            except OSError as e:
                self._event("warning", f"Run {run.number} not written", str(e))
        with self._lock:
            self._last_run = report | {"number": run.number}
        if result.converged:
            t = result.time_to_tolerance
            grade = "PASS" if report["passed"] else "FAIL"
            self._event("done", f"Run {run.number}: Converged", f"in {t:.2f} s, {grade}")
        else:
            self._event("warning", f"Run {run.number}: not converged", report["reason"])
        return ""

    def stop(self) -> None:
        """The operator's Stop: the running cycle ends at the next frame (a move already sent
        completes); a repeatability test or a calibration after the pose it is at, keeping
        what it measured."""
        self._stop.set()

    def estop(self) -> None:
        """E-STOP: motion stops at the next interpolation period, the controller in alarm
        (SRVO-001) until Reset; the running command ends."""
        self._estop.set()
        self._stop.set()
        with self._lock:
            self._estopped = True
            idle = self._busy is None and not self._pending
        if idle:

            def job() -> str:
                return "SRVO-001 Operator panel E-stop: Reset to continue"  # applied at the end

            self._submit("E-STOP", job, urgent=True)
        else:
            self._event("error", "E-STOP", "motion stopped (SRVO-001): Reset to continue")

    def reset_alarm(self) -> None:
        """RESET on the controller: clears the alarm."""

        def job() -> str:
            self.exp.link.reset()
            return "alarm cleared"

        self._submit("Alarm reset", job)

    def move_workpiece(self, move_mmdeg: ArrayLike) -> None:
        """Put the cube in a new configuration: ``move_mmdeg`` (x, y, z [mm], w, p, r [deg])
        from its place in the cell file, in that frame. Taught poses, defined on it, follow."""
        move = _finite(move_mmdeg, 6, "workpiece move (x, y, z mm, w, p, r deg)")
        if np.any(np.abs(move[:3]) > WORKPIECE_MOVE_MAX_MM) or np.any(
            np.abs(move[3:]) > WORKPIECE_MOVE_MAX_DEG
        ):
            raise InputError(
                f"workpiece move {move.tolist()} out of range; allowed |x, y, z| <= "
                f"{WORKPIECE_MOVE_MAX_MM:g} mm, |w, p, r| <= {WORKPIECE_MOVE_MAX_DEG:g} deg"
            )
        T = self.exp.cell.spec.workpiece.T_B_W @ pose_from_xyzwpr_mmdeg(move)

        def job() -> str:
            self.exp.cell.move_workpiece(T)
            self.exp.stream.drain()  # frames from before the move are no news
            pause(self.exp.stream, 0.1)  # the tracker sees it there
            return f"cube at {np.round(move, 2).tolist()} (mm, deg) from its place"

        self._submit("Move workpiece", job)

    def jog(self, frame: str, axis: str, step: float) -> None:
        """One incremental jog: ``step`` [mm or deg] along or about ``axis`` (X … R) of the
        user frame (rotations about the TCP) or of the tool frame."""
        if frame not in JOG_FRAMES:
            raise InputError(f"jog frame {frame!r} invalid; allowed: {', '.join(JOG_FRAMES)}")
        if axis not in AXES:
            raise InputError(f"jog axis {axis!r} invalid; allowed: {', '.join(AXES)}")
        k = AXES.index(axis)
        limit = JOG_STEP_MAX_MM if k < 3 else JOG_STEP_MAX_DEG
        unit = "mm" if k < 3 else "deg"
        if (
            isinstance(step, bool)
            or not isinstance(step, int | float)
            or not math.isfinite(step)
            or not 0 < abs(step) <= limit
        ):
            raise InputError(
                f"jog step {step!r} {unit} invalid; allowed 0 < |step| <= {limit:g} {unit}"
            )
        self._check_no_alarm("Jog")
        v = np.zeros(6)
        v[k] = step
        delta = pose_from_xyzwpr_mmdeg(v)

        def job() -> str:
            link = self.exp.link
            T = link.read_pose()
            if frame == "tool":
                target = T @ delta
            else:  # user frame: translate along its axes, rotate about them at the TCP
                target = T.copy()
                target[:3, :3] = delta[:3, :3] @ T[:3, :3]
                target[:3, 3] = T[:3, 3] + delta[:3, 3]
            why = link.check_reach(target)
            if why is not None:
                raise InputError(f"jog {axis}{step:+g} {unit} refused: {why}")
            move_pr_and_wait(link, self.exp.stream, JOG_REGISTER, target, JOG_SPEED)
            return ""

        self._submit(f"Jog {frame} {axis}{step:+g} {unit}", job)

    def jog_over_hole(self) -> None:
        """Bring the pin over the hole, as an operator jogs it there by eye (the insertion
        task's start)."""
        self._check_no_alarm("Jog over hole")

        def job() -> str:
            left = jog_to_hole(self.exp.cell, self.exp.link)
            return f"pin over the hole, {left * 1e3:.3f} mm from its axis"

        self._submit("Jog over hole", job)

    def teach(self, name: str | None = None) -> None:
        """Teach the desired pose where the tool stands (averaged frames, the robot's position
        recorded); the new pose is selected."""
        names = {t.name for t in self._taught}
        if name is None:
            k = len(self._taught) + 1
            while f"P{k}" in names:
                k += 1
            name = f"P{k}"
        if not isinstance(name, str) or not 1 <= len(name.strip()) <= 32:
            raise InputError(f"pose name {name!r} invalid; allowed 1 to 32 characters")
        name = name.strip()
        if name in names:
            raise InputError(f"a pose named {name!r} is already taught; choose another name")
        self._check_no_alarm("Teach")

        def job() -> str:
            exp = self.exp
            taught = exp.teach(with_robot=True)
            assert exp.T_W_T_true is not None
            with self._lock:
                self._taught.append(_Taught(name, taught, exp.T_W_T_true))
                self._selected = len(self._taught) - 1
            se = taught.standard_error[0] * 1e3
            return f"{name} taught from {taught.frames} frames (±{se:.4f} mm)"

        self._submit(f"Teach {name}", job)

    def select(self, index: int) -> None:
        """Select the taught pose cycles correct onto (0 = the first); refused while a
        command runs (the live error is to the selected pose)."""
        if isinstance(index, bool) or not isinstance(index, int):
            raise InputError(f"taught pose index must be an integer, got {index!r}")
        if not 0 <= index < len(self._taught):
            raise InputError(f"no taught pose {index}; allowed 0..{len(self._taught) - 1}")
        with self._lock:
            self._refuse_if_busy("Select")
            self._selected = index
            self._requested += 1

    def move_to_taught(self, index: int | None = None) -> None:
        """Move (linear, PR[8]) to where the robot stood when a pose was taught."""
        index = self._selected if index is None else index
        if index is None or not 0 <= index < len(self._taught):
            raise InputError("no taught pose to move to")
        entry = self._taught[index]
        if entry.pose.T_U_T_robot is None:
            raise InputError(f"{entry.name} has no robot position (taught at set-up); jog instead")
        self._check_no_alarm("Move")
        target = entry.pose.T_U_T_robot

        def job() -> str:
            move_pr_and_wait(self.exp.link, self.exp.stream, JOG_REGISTER, target, MOVE_SPEED)
            return f"at {entry.name}"

        self._submit(f"Move to {entry.name}", job)

    def probe_user_frame(self) -> None:
        """Probe the user frame's three marks; the cycles then use the frame as probed."""

        def job() -> str:
            result = probe_user_frame(self.exp.cell, SimProbe(self.exp.cell))
            with self._lock:
                self._R_C_U = result.T_C_X[:3, :3]
                self._user_frame = "probed"
                self._frames_report["user"] = _probed_report(result)
            return "the cycles now use the user frame as probed"

        self._submit("Probe user frame", job)

    def probe_workpiece_frame(self, method: str = "three-point") -> None:
        """Probe the workpiece frame, against its targets: the cube's corner and two edges
        (``three-point``) or its faces (``3-2-1``: the top, a side, an end)."""
        if method not in WORKPIECE_METHODS:
            raise InputError(
                f"probing method {method!r} unknown; allowed: {', '.join(WORKPIECE_METHODS)}"
            )

        def job() -> str:
            cell = self.exp.cell
            how = probe_workpiece_321 if method == "3-2-1" else probe_workpiece_frame
            result = how(cell, SimProbe(cell), self.exp.stream)
            with self._lock:
                self._frames_report["workpiece"] = _probed_report(result)
            return ""

        self._submit("Probe workpiece frame", job)

    def pivot_tcp(self) -> None:
        """Pivot the tool about its TCP and find the point that stayed fixed."""
        self._check_no_alarm("Pivot")

        def job() -> str:
            fit = pivot_tcp(self.exp.link, self.exp.stream)
            with self._lock:
                self._frames_report["tcp"] = {
                    "tcp_in_T_mm": np.round(fit.tcp_T * 1e3, 4).tolist(),
                    "rms_residual_mm": round(fit.rms_residual * 1e3, 4),
                    "max_rotation_deg": round(math.degrees(fit.max_rotation), 2),
                    "poses": fit.poses,
                }
            return ""

        self._submit("Pivot TCP", job)

    # -- metrology --------------------------------------------------------------------

    def _progress_of(self, what: str) -> Callable[[int, int], None]:
        def report(done: int, total: int) -> None:
            with self._lock:
                self._progress = (what, done, total)

        return report

    def _pace(self, full_speed: bool) -> None:
        if full_speed:  # a long measurement, simulated as fast as it computes
            self.exp.cell.clock.set_realtime(False)

    def run_repeatability(
        self, kind: str = "paper", count: int = 30, *, full_speed: bool = False
    ) -> None:
        """The paper's test (``paper``: ``count`` visits of the pose where the robot stands,
        the TriCal zeroed at a first) or ISO 9283's (``iso``: ``count`` cycles of the test
        cube's five poses). Stop ends it after the visit it is at, keeping what it read."""
        if kind not in REPEATABILITY_KINDS:
            raise InputError(
                f"repeatability test {kind!r} unknown; allowed: {', '.join(REPEATABILITY_KINDS)}"
            )
        if (
            isinstance(count, bool)
            or not isinstance(count, int)
            or not MIN_VISITS <= count <= MAX_VISITS
        ):
            raise InputError(
                f"visits or cycles {count!r} invalid; allowed an integer {MIN_VISITS}..{MAX_VISITS}"
            )
        self._check_no_alarm("Repeatability test")

        def job() -> str:
            self._pace(full_speed)
            what = "visits" if kind == "paper" else "cycles"
            return self.metrology.repeatability_test(
                self.exp, kind, count, self._progress_of(f"{kind} test, {what}"), self._stop
            )

        self._submit(REPEATABILITY, job)

    def run_calibration(
        self,
        candidates: int = 800,
        selected: int = 100,
        *,
        filter: str = "rms",
        frames: int = 80,
        compliance: bool = False,
        full_speed: bool = False,
    ) -> None:
        """Measure ``candidates`` configurations the tracker sees (each the ``filter`` of
        ``frames`` frames), choose ``selected`` by observability, identify (with the J2, J3
        compliances if ``compliance``), validate on the others. Stop ends the measurement after
        the pose it is at: what was measured is kept, and the same request continues it."""
        check_calibration_request(candidates, selected, filter)
        settings = MeasureSettings(frames=frames, filter=filter).check()
        self._check_no_alarm("Calibration")
        if self.metrology.model_in_use != "nominal":
            raise InputError(
                "Calibration refused: the controller uses the calibrated model; "
                "switch back to the nominal model first"
            )

        def job() -> str:
            self._pace(full_speed)
            m = self.metrology.measure(
                self.exp,
                candidates,
                settings,
                self._seed,
                self._progress_of("calibration, configurations"),
                self._stop,
            )
            if self.metrology.discarded:
                self._event(
                    "warning",
                    "Calibration started over",
                    f"another request: the {self.metrology.discarded} poses measured for the "
                    "previous one were set aside",
                )
            if self._stop.is_set():
                return (
                    f"stopped: {len(m)} of {candidates} configurations measured and kept; "
                    "start again with the same settings to continue, or identify from them"
                )
            return self.metrology.identify(self.exp, selected, compliance, self._seed)

        self._submit(CALIBRATION, job)

    def identify_calibration(self, selected: int = 100, *, compliance: bool = False) -> None:
        """Identify from what has been measured so far (a stopped measurement too)."""
        if isinstance(selected, bool) or not isinstance(selected, int) or selected < 10:
            raise InputError(f"poses to identify from {selected!r} invalid; allowed 10 or more")
        if self.metrology.model_in_use != "nominal":
            raise InputError(
                "Identify refused: the controller uses the calibrated model; switch back to "
                "the nominal model first"
            )

        def job() -> str:
            return self.metrology.identify(self.exp, selected, compliance, self._seed)

        self._submit("Identify", job)

    def use_calibrated_model(self, on: bool) -> None:
        """Let the controller move with the calibrated model (``on``) or the nominal one."""
        if not isinstance(on, bool):
            raise InputError(f"use the calibrated model: {on!r} invalid; allowed True or False")

        def job() -> str:
            return self.metrology.use_model(self.exp, on)

        self._submit("Controller model", job)

    # -- reading ------------------------------------------------------------------------

    def snapshot(self) -> Snapshot:
        """The latest state (published by the cell's thread; never blocks on it)."""
        snap = self._snapshot
        assert snap is not None
        return snap

    @property
    def busy(self) -> str | None:
        return self._busy

    def cpu_time(self) -> float:
        """CPU time [s] the cell's thread has used (the engine's share of its process)."""
        ident = self._thread.ident
        assert ident is not None
        return time.clock_gettime(time.pthread_getcpuclockid(ident))

    def wait_idle(self, timeout: float = 60.0) -> bool:
        """Wait until every command accepted is done and its last snapshot published (and any
        change made outside a command, `configure` or `select`, shown); False on timeout."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            with self._lock:
                if self._finished == self._submitted and self._answered == self._requested:
                    return True
            time.sleep(0.005)
        return False

    def close(self, timeout: float = 5.0) -> None:
        """Stop the running cycle (a move already sent completes) and the cell's thread."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._stop.set()
        self._queue.put(None)
        self._thread.join(timeout)


def _probed_report(result: ProbedFrame) -> dict:
    return {
        "points_C_mm": np.round(result.points_C * 1e3, 3).tolist(),
        "squareness_deg": round(math.degrees(result.squareness), 4),
        "deviation_mmdeg": np.round(result.deviation * TO_MM_DEG, 4).tolist(),
        "against": result.reference,
        "method": result.method,
        "residuals_mm": {k: round(v * 1e3, 5) for k, v in result.residuals.items()},
    }
