"""A live session on a cell: what an operator's HMI (or a script) drives.

The operator's commands are this module's: each is checked in the caller (bad input raises
`InputError` there and never reaches the cell) and handed to the session's `CommandWorker`,
the one thread that runs commands, touches the links and publishes `Snapshot`s (about 30 a
second while it works, and on request when idle). The cell is a backend
(`engine.session.backend`): the simulation in this process, or a controller and a tracker over
the network; the commands that only a simulated cell has (its knobs, the simulated probe, the
cube's move, the insertion, the metrology, a new cell) are refused elsewhere, by name.

Determinism: the simulation's time runs only while a command runs; between commands the cell
is at rest and its clock stands still. A simulated session is thus a function of its seed and
the commands it was given, and a cycle started on a fresh session gives exactly what
``dpc run`` gives with the same seed and settings (`engine.sim.experiment`: one set-up path).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from engine.calibration.measure import MeasureSettings
from engine.cell.description import CellSpec, load_cell
from engine.dpc.cycles import CellFacts
from engine.dpc.error import TaughtPose, cycle_error
from engine.dpc.loop import move_pr_and_wait, pause
from engine.dpc.records import TO_MM_DEG, write_run
from engine.dpc.settings import DEFAULT_ALGORITHM, MODES, DpcSettings, preset
from engine.errors import InputError
from engine.geometry import pose_from_xyzwpr_mmdeg
from engine.session.backend import Backend, NetworkBackend, SimBackend
from engine.session.history import RunHistory, verdict
from engine.session.live import LiveTrace
from engine.session.metrology import (
    MAX_VISITS,
    MIN_VISITS,
    REPEATABILITY_KINDS,
    Metrology,
    check_calibration_request,
)
from engine.session.snapshot import (
    FramesView,
    Operator,
    PivotView,
    ProbedView,
    SimView,
    Snapshot,
    take_snapshot,
)
from engine.session.worker import CommandWorker, SessionBusy
from engine.sim.experiment import TABLE1_INITIAL_ERROR, CellRun, Experiment, check_initial_error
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


__all__ = ["Session", "SessionBusy"]


@dataclass
class _Taught:
    name: str
    pose: TaughtPose
    T_W_T_true: NDArray[np.float64] | None  # where the tool truly was, in W (with a truth)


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


def _check_preset(
    spec: CellSpec, algorithm: object, mode: object, modes: tuple[str, ...] = MODES
) -> None:
    """Refuse a preset the cell file lacks, or a mode its links cannot run."""
    if algorithm not in spec.dpc:
        raise InputError(f"algorithm {algorithm!r} unknown; allowed: {', '.join(spec.dpc)}")
    if mode not in modes:
        raise InputError(f"mode {mode!r} invalid; allowed: {', '.join(modes)}")


def _check_set_up(
    spec: CellSpec, seed: object, options: object, algorithm: object, mode: object
) -> None:
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"seed must be a non-negative integer, got {seed!r}")
    if not isinstance(options, SimOptions):
        raise InputError(f"options must be SimOptions, got {type(options).__name__}")
    _check_preset(spec, algorithm, mode)


class Session:
    """A live cell and everything an operator does to it.

    The constructor makes a session on the simulated cell in this process; `over_network`
    makes one on a cell reached over the network.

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
        self._begin(realtime, speed, record_dir)
        options = SimOptions() if options is None else options
        spec = robot if isinstance(robot, CellSpec) else load_cell(robot)
        _check_set_up(spec, seed, options, algorithm, mode)
        self._install(spec, seed, options, algorithm, mode, initial_error_mmdeg, over_hole)
        self._start()

    @classmethod
    def connect(
        cls,
        robot: str | Path | CellSpec,
        *,
        controller: str,
        tracker: str,
        dpm: str | None = None,
        truth: str | None = None,
        algorithm: str = DEFAULT_ALGORITHM,
        record_dir: str | Path | None = None,
    ) -> Session:
        """A session on a cell over the network: RMI at ``controller`` (``rmi://HOST[:PORT]``),
        the tracker's frames at ``tracker`` (``tcp://HOST:PORT``), DPM's link at ``dpm``
        (``snpx://`` or ``stream-motion://``; without it the cycles run in the PR mode) and a
        simulated cell's truth at ``truth``. What the PC knows of the cell is ``robot``'s
        cell file. Nothing moves at the start and nothing is taught.

        Raises:
            InputError: An address is malformed, or the preset unknown.
            RobotError: A connection could not be made (which, and why).
        """
        from engine.wire.connect import open_run  # the wire's modules: only when asked for

        spec = robot if isinstance(robot, CellSpec) else load_cell(robot)
        mode = "pr" if dpm is None else "dpm"
        modes = ("pr",) if dpm is None else ("dpm", "pr")
        _check_preset(spec, algorithm, mode, modes)  # before anything connects
        run = open_run(spec, controller=controller, tracker=tracker, dpm=dpm, truth=truth)
        where = " · ".join(str(a) for a in (controller, dpm, tracker, truth) if a is not None)
        try:
            return cls.over_network(
                run, description=where, modes=modes, algorithm=algorithm, mode=mode,
                record_dir=record_dir,
            )  # fmt: skip
        except BaseException:
            run.close()
            raise

    @classmethod
    def over_network(
        cls,
        run: CellRun,
        *,
        description: str,
        modes: tuple[str, ...] = ("pr",),
        algorithm: str = DEFAULT_ALGORITHM,
        mode: str = "pr",
        record_dir: str | Path | None = None,
    ) -> Session:
        """A session on ``run``'s links (which it closes with itself): the cycles in the
        ``modes`` they can run. Nothing moves at the start and nothing is taught: the
        operator teaches where the robot stands, as on a real cell."""
        _check_preset(run.spec, algorithm, mode, modes)
        self = cls.__new__(cls)
        self._begin(True, 1.0, record_dir)
        settings = preset(run.spec, algorithm, mode)  # type: ignore[arg-type]
        facts_for(run.spec, algorithm, settings).check(settings)
        backend = NetworkBackend(run, description, modes)
        self._adopt(backend, algorithm, settings, "the cell file's", None)
        self._start()
        return self

    def _begin(self, realtime: bool, speed: float, record_dir: str | Path | None) -> None:
        if not (isinstance(speed, int | float) and math.isfinite(speed) and 0.1 <= speed <= 100):
            raise InputError(f"speed = {speed!r} out of range; allowed 0.1 to 100")
        self.realtime, self.speed = realtime, float(speed)
        self.record_dir = None if record_dir is None else Path(record_dir)
        self.history = RunHistory()
        self._lock = threading.Lock()  # the operator's state (outer to the worker's lock)
        self._snapshot: Snapshot | None = None
        self._n_snapshots = 0
        self.worker = CommandWorker(
            self._publish, self._apply_estop, refresh=self._idle, stoppable=STOPPABLE
        )

    def _start(self) -> None:
        self._publish()
        self.worker.start()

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
        """A new simulated cell as ``dpc run`` sets it up: (over the hole,) a pose taught
        where the robot stands, the robot moved away from it by the initial error; at full
        speed: this is the cell as the operator finds it."""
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
            self.options = options
            self._seed = seed
            self._initial_error = e0
        first = _Taught("P1", exp.taught, exp.T_W_T_true)
        self._adopt(SimBackend(exp), algorithm, settings, "the cell file's, exact", first)
        self._insert = over_hole

    def _adopt(
        self,
        backend: Backend,
        algorithm: str,
        settings: DpcSettings,
        user_frame: str,
        first: _Taught | None,
    ) -> None:
        """Make ``backend`` the session's cell, with the operator's state new."""
        old = getattr(self, "backend", None)
        with self._lock:
            self.backend = backend
            self._algorithm = algorithm
            self._settings = settings
            self._insert = False
            self._taught = [] if first is None else [first]
            self._selected: int | None = None if first is None else 0
            self._R_C_U = backend.run.T_C_U[:3, :3]
            self._frames = FramesView(user_frame)
            self.metrology = Metrology()
            self._progress: tuple[str, int, int] | None = None
        if old is not None:
            old.close()
        self._live = LiveTrace(backend.run.spec.tracker.rate)
        self._frame: TrackerFrame | None = None
        self._error: NDArray[np.float64] | None = None
        self._take_frames()  # the error as the robot was left: shown before anything runs
        backend.pace(self.realtime, self.speed)
        backend.hook(self._on_instant)

    @property
    def exp(self) -> CellRun:
        """The cell's run: its links, its tracker stream, its truth if any (an `Experiment`
        on the simulated cell)."""
        return self.backend.run

    def _sim(self, what: str) -> Experiment:
        """The simulated cell, for a command only it has; refused over the network."""
        backend = self.backend
        if not isinstance(backend, SimBackend):
            raise InputError(
                f"{what} refused: it needs the simulated cell, and this session is on "
                f"{backend.view.description}"
            )
        return backend.exp

    # -- the worker's thread ------------------------------------------------------------

    def _on_instant(self) -> None:
        """At every instant of the cell (on the worker's thread): the E-STOP first."""
        self.worker.apply_estop()
        self._take_frames()
        self.worker.publish_if_due()

    def _idle(self) -> bool:
        if not self.backend.live_when_idle:
            return False
        self.backend.refresh()  # reads a frame: `_on_instant` shows it
        return True

    def _apply_estop(self) -> str:
        return self.backend.estop()

    def _take_frames(self) -> None:
        frames = self.backend.new_frames()
        if not frames:
            return
        entry = self._current()
        for frame in frames:
            T_C_T, T_C_W = frame.pose("tool"), frame.pose("workpiece")
            if entry is not None and T_C_T is not None and T_C_W is not None:
                self._error = cycle_error(T_C_T, T_C_W, entry.pose, self._R_C_U)
                self._live.frames.append(frame.t_exposure, self._error)
            else:
                self._error = None
            self._frame = frame
        tcp = self._tcp(frames[-1])
        if tcp is not None:
            self._live.trail.append(self.exp.stream.now(), tcp)

    def _tcp(self, frame: TrackerFrame) -> NDArray[np.float64] | None:
        """The TCP as the scene draws it: true where known, else as the frame measured it."""
        run = self.exp
        if run.truth is not None:
            return run.truth.sample().T_B_T[:3, 3]
        T_C_T = frame.pose("tool")
        return None if T_C_T is None else (run.spec.tracker.T_B_C @ T_C_T)[:3, 3]

    def _on_estimate(
        self, _t: float, error: NDArray[np.float64], offset: NDArray[np.float64]
    ) -> dict[str, NDArray[np.float64]]:
        self._live.estimates.append(self.exp.stream.now(), np.concatenate([error, offset]))
        return {}

    def _current(self) -> _Taught | None:
        return None if self._selected is None else self._taught[self._selected]

    def _event(self, level: str, title: str, text: str) -> None:
        self.worker.event(level, title, text)

    def _publish(self) -> None:
        """Build and publish a snapshot (on the worker's thread only: it reads the cell)."""
        backend = self.backend
        sim = None
        if isinstance(backend, SimBackend):
            sim = SimView(self._seed, self.options)
        with self._lock, self.worker.lock:
            self._n_snapshots += 1
            number, busy = self._n_snapshots, self.worker.busy
            op = Operator(
                backend=backend.view,
                sim=sim,
                taught=tuple((t.name, t.pose) for t in self._taught),
                selected=self._selected,
                settings=self._settings,
                algorithm=self._algorithm,
                insert=self._insert,
                frames=self._frames,
                runs=tuple(r.view() for r in self.history.entries()),
                events=self.worker.events(),
                progress=self._progress,
                metrology=self.metrology.view(),
            )
        self._snapshot = take_snapshot(
            number, backend.statics, backend.state(), self._frame, self._error, self._live, busy, op
        )

    # -- commands -----------------------------------------------------------------------

    def _submit(self, name: str, fn: Callable[[], str | None], *, urgent: bool = False) -> None:
        def job() -> str | None:
            self.backend.pace(self.realtime, self.speed)  # idle time is not paced
            try:
                return fn()
            finally:
                with self._lock:
                    self._progress = None

        self.worker.submit(name, job, urgent=urgent)

    def _check_no_alarm(self, what: str) -> None:
        alarm = self.backend.alarm()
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
        """A new simulated cell (by default the same robot, seed, options, preset, mode and
        initial error), set up as at the start; the runs recorded so far are kept."""
        self._sim("Reset")
        robot = self.exp.spec.path if robot is None else robot  # its file, re-read
        seed = self._seed if seed is None else seed
        options = self.options if options is None else options
        algorithm = self._algorithm if algorithm is None else algorithm
        if algorithm == "custom":  # an edit of a preset: the set-up starts from that preset
            same = [n for n, p in self.exp.spec.dpc.items() if p.filter == self._settings.filter]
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
        spec = self.exp.spec
        settings = self._settings if settings is None else settings
        if not isinstance(settings, DpcSettings):
            raise InputError(f"settings must be DpcSettings, got {type(settings).__name__}")
        algorithm = self._algorithm if algorithm is None else algorithm
        if algorithm != "custom" and algorithm not in spec.dpc:
            allowed = ", ".join([*spec.dpc, "custom"])
            raise InputError(f"algorithm {algorithm!r} unknown; allowed: {allowed}")
        facts_for(spec, algorithm, settings).check(settings)
        modes = self.backend.view.modes
        if settings.mode not in modes:
            raise InputError(
                f"mode {settings.mode!r} refused: the links of this session run "
                f"{', '.join(modes)} only (the DPM mode needs --dpm snpx:// or stream-motion://)"
            )
        if insert is not None and not isinstance(insert, bool):
            raise InputError(f"insert must be true or false, got {insert!r}")
        if insert:
            self._sim("Insertion")
        with self._lock, self.worker.lock:
            self.worker.refuse_if_busy("Settings")
            self._settings, self._algorithm = settings, algorithm
            if insert is not None:
                self._insert = insert
            self.worker.request_publish()

    def load_preset(self, algorithm: str, mode: str | None = None) -> DpcSettings:
        """Configure from the cell file's preset ``algorithm`` (``paper``, ``best``) in
        ``mode`` (by default the current one); returns the settings."""
        mode = self._settings.mode if mode is None else mode
        if mode not in MODES:
            raise InputError(f"mode {mode!r} invalid; allowed: {', '.join(MODES)}")
        settings = preset(self.exp.spec, algorithm, mode)  # type: ignore[arg-type]
        self.configure(settings, algorithm=algorithm)
        return settings

    def start_cycle(self) -> None:
        """Correct onto the selected taught pose from where the robot stands."""
        if self._selected is None:
            raise InputError("Start refused: no taught pose selected; teach one first")
        self._check_no_alarm("Start")
        settings, algorithm, insert = self._settings, self._algorithm, self._insert
        entry = self._taught[self._selected]
        facts = facts_for(self.exp.spec, algorithm, settings)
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
        if exp.truth is not None and entry.T_W_T_true is not None:
            exp.truth.trical_zero((exp.truth.sample().T_B_W @ entry.T_W_T_true)[:3, 3])
        stop = self.worker.stop_event
        result = exp.correct(
            settings, facts, R_C_U=self._R_C_U, observer=self._on_estimate, stop=stop
        )
        report = exp.report(result, settings, algorithm=algorithm, insert=insert)
        record = report.pop("record")
        if self.worker.estopped:
            report["reason"] = f"E-STOP ({self._estop_name()}): {report['reason']}"
        report |= verdict(report, settings)
        report["taught"] = entry.name
        report["user_frame"] = self._frames.user_frame
        report["backend"] = self.backend.view.description
        if isinstance(self.backend, SimBackend):
            o = self.options
            report["options"] = {
                "noise_scale": o.noise_scale,
                "error_scale": o.error_scale,
                "tracker_latency_s": o.tracker_latency,
                "pc_latency_s": o.pc_latency,
            }
        self._record(report, record.arrays(), result.converged)
        return ""

    def _estop_name(self) -> str:
        return "SRVO-001" if isinstance(self.backend, SimBackend) else "HOLD"

    def _record(self, report: dict, series: dict, converged: bool) -> None:
        """Keep a run (in memory first: a failing disk loses nothing), write it, say it."""
        run = self.history.add(report, series)
        if self.record_dir is not None:
            try:
                report["run_folder"] = str(write_run(self.record_dir, report, series))
            except OSError as e:
                self._event("warning", f"Run {run.number} not written", str(e))
        if converged:
            t = report["time_to_tolerance_s"]
            passed = report["passed"]
            grade = "no independent check" if passed is None else "PASS" if passed else "FAIL"
            self._event("done", f"Run {run.number}: Converged", f"in {t:.2f} s, {grade}")
        else:
            self._event("warning", f"Run {run.number}: not converged", report["reason"])

    def stop(self) -> None:
        """The operator's Stop: the running cycle ends at the next frame (a move already sent
        completes); a repeatability test or a calibration after the pose it is at, keeping
        what it measured."""
        self.worker.stop()

    def estop(self) -> None:
        """E-STOP, first in line: at the running command's next instant (or at once when
        idle), and the command ends. On the simulated cell motion stops at the next
        interpolation period, the controller in alarm (SRVO-001) until Reset; over the
        network the controller is held (`Snapshot.backend` says which)."""
        self.worker.estop()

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
        exp = self._sim("Move workpiece")
        T = exp.spec.workpiece.T_B_W @ pose_from_xyzwpr_mmdeg(move)

        def job() -> str:
            exp.cell.move_workpiece(T)
            exp.stream.drain()  # frames from before the move are no news
            pause(exp.stream, 0.1)  # the tracker sees it there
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
        exp = self._sim("Jog over hole")
        self._check_no_alarm("Jog over hole")

        def job() -> str:
            left = jog_to_hole(exp.cell, exp.link)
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
            taught = exp.teach(with_robot=True)  # where it truly is too, with a truth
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
        with self._lock, self.worker.lock:
            self.worker.refuse_if_busy("Select")
            self._selected = index
            self.worker.request_publish()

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
        exp = self._sim("Probe user frame")  # the simulated probe: not in the tracker's stream

        def job() -> str:
            result = probe_user_frame(exp.cell, SimProbe(exp.cell))
            with self._lock:
                self._R_C_U = result.T_C_X[:3, :3]
                self._frames = replace(self._frames, user_frame="probed", user=_probed(result))
            return "the cycles now use the user frame as probed"

        self._submit("Probe user frame", job)

    def probe_workpiece_frame(self, method: str = "three-point") -> None:
        """Probe the workpiece frame, against its targets: the cube's corner and two edges
        (``three-point``) or its faces (``3-2-1``: the top, a side, an end)."""
        if method not in WORKPIECE_METHODS:
            raise InputError(
                f"probing method {method!r} unknown; allowed: {', '.join(WORKPIECE_METHODS)}"
            )
        exp = self._sim("Probe workpiece frame")

        def job() -> str:
            how = probe_workpiece_321 if method == "3-2-1" else probe_workpiece_frame
            result = how(exp.cell, SimProbe(exp.cell), exp.stream)
            with self._lock:
                self._frames = replace(self._frames, workpiece=_probed(result))
            return ""

        self._submit("Probe workpiece frame", job)

    def pivot_tcp(self) -> None:
        """Pivot the tool about its TCP and find the point that stayed fixed."""
        self._check_no_alarm("Pivot")

        def job() -> str:
            fit = pivot_tcp(self.exp.link, self.exp.stream)
            view = PivotView(
                tcp_in_T_mm=tuple(float(v) for v in np.round(fit.tcp_T * 1e3, 4)),
                rms_residual_mm=round(fit.rms_residual * 1e3, 4),
                max_rotation_deg=round(math.degrees(fit.max_rotation), 2),
                poses=fit.poses,
            )
            with self._lock:
                self._frames = replace(self._frames, tcp=view)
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
            self.backend.pace(False, self.speed)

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
        exp = self._sim("Repeatability test")
        self._check_no_alarm("Repeatability test")
        stop = self.worker.stop_event

        def job() -> str:
            self._pace(full_speed)
            what = "visits" if kind == "paper" else "cycles"
            return self.metrology.repeatability_test(
                exp, kind, count, self._progress_of(f"{kind} test, {what}"), stop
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
        exp = self._sim("Calibration")
        self._check_no_alarm("Calibration")
        stop = self.worker.stop_event
        if self.metrology.model_in_use != "nominal":
            raise InputError(
                "Calibration refused: the controller uses the calibrated model; "
                "switch back to the nominal model first"
            )

        def job() -> str:
            self._pace(full_speed)
            m = self.metrology.measure(
                exp,
                candidates,
                settings,
                self._seed,
                self._progress_of("calibration, configurations"),
                stop,
            )
            if self.metrology.discarded:
                self._event(
                    "warning",
                    "Calibration started over",
                    f"another request: the {self.metrology.discarded} poses measured for the "
                    "previous one were set aside",
                )
            if stop.is_set():
                return (
                    f"stopped: {len(m)} of {candidates} configurations measured and kept; "
                    "start again with the same settings to continue, or identify from them"
                )
            return self.metrology.identify(exp, selected, compliance, self._seed)

        self._submit(CALIBRATION, job)

    def identify_calibration(self, selected: int = 100, *, compliance: bool = False) -> None:
        """Identify from what has been measured so far (a stopped measurement too)."""
        if isinstance(selected, bool) or not isinstance(selected, int) or selected < 10:
            raise InputError(f"poses to identify from {selected!r} invalid; allowed 10 or more")
        exp = self._sim("Identify")
        if self.metrology.model_in_use != "nominal":
            raise InputError(
                "Identify refused: the controller uses the calibrated model; switch back to "
                "the nominal model first"
            )

        def job() -> str:
            return self.metrology.identify(exp, selected, compliance, self._seed)

        self._submit("Identify", job)

    def use_calibrated_model(self, on: bool) -> None:
        """Let the controller move with the calibrated model (``on``) or the nominal one."""
        if not isinstance(on, bool):
            raise InputError(f"use the calibrated model: {on!r} invalid; allowed True or False")
        exp = self._sim("Controller model")

        def job() -> str:
            return self.metrology.use_model(exp, on)

        self._submit("Controller model", job)

    # -- reading ------------------------------------------------------------------------

    def snapshot(self) -> Snapshot:
        """The latest state (published by the cell's thread; never blocks on it)."""
        snap = self._snapshot
        assert snap is not None
        return snap

    @property
    def busy(self) -> str | None:
        return self.worker.busy

    def cpu_time(self) -> float:
        """CPU time [s] the worker's thread has used (the engine's share of its process)."""
        return self.worker.cpu_time()

    def wait_idle(self, timeout: float = 60.0) -> bool:
        """Wait until every command accepted is done and its last snapshot published (and any
        change made outside a command, `configure` or `select`, shown); False on timeout."""
        return self.worker.wait_idle(timeout)

    def close(self, timeout: float = 5.0) -> None:
        """Stop the running cycle (a move already sent completes), the worker's thread, and
        the backend (a network cell's connections)."""
        if self.worker.close(timeout):
            self.backend.close()


def _probed(result: ProbedFrame) -> ProbedView:
    return ProbedView(
        method=result.method,
        points_C_mm=tuple(tuple(map(float, row)) for row in np.round(result.points_C * 1e3, 3)),
        squareness_deg=round(math.degrees(result.squareness), 4),
        deviation_mmdeg=tuple(float(v) for v in np.round(result.deviation * TO_MM_DEG, 4)),
        against=result.reference,
        residuals_mm=MappingProxyType({k: round(v * 1e3, 5) for k, v in result.residuals.items()}),
    )
