"""A live session on the simulated cell: what an operator's HMI (or a script) drives.

One thread owns the cell and runs one command at a time, each paced to the wall clock; any
other thread submits commands, which are checked before they are queued (bad input raises
`InputError` in the caller and never reaches the cell), and reads `Snapshot`s, which the cell's
thread publishes about 30 times a second while it works.

Determinism: the simulation's time runs only while a command runs; between commands the cell
is at rest and its clock stands still. A session is thus a function of its seed and the
commands it was given, and a cycle started on a fresh session gives exactly what ``dpc run``
gives with the same seed and settings (`engine.sim.experiment`: one set-up path for both).
"""

from __future__ import annotations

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

from engine.cell.description import CellSpec, load_cell
from engine.dpc.cycles import CellFacts
from engine.dpc.error import TaughtPose, cycle_error
from engine.dpc.loop import pause
from engine.dpc.records import TO_MM_DEG, write_run
from engine.dpc.settings import DpcSettings
from engine.errors import DpcError, InputError
from engine.geometry import (
    pose_from_xyzwpr_mmdeg,
    xyzwpr_mmdeg_from_pose,
)
from engine.session.history import RunHistory
from engine.session.live import WINDOW, LiveTrace
from engine.session.snapshot import Event, ModelView, Plots, Snapshot, TaughtView
from engine.sim.experiment import (
    TABLE1_INITIAL_ERROR,
    Experiment,
    check_initial_error,
    preset,
)
from engine.sim.frames import ProbedFrame, pivot_tcp, probe_user_frame, probe_workpiece_frame
from engine.sim.options import SimOptions
from engine.sim.probe import SimProbe
from engine.sim.task import jog_to_hole
from engine.tracker.frame import TrackerFrame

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


class SessionBusy(InputError):
    """A command was refused because another one is running (Stop or E-STOP end it)."""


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


class Session:
    """The live cell and everything an operator does to it.

    Args:
        robot: Cell name or file path (or description).
        seed: The run's seed (`SimCell`).
        options: Simulation settings (noise, latencies, robot error level).
        algorithm: The preset the control settings start from (``paper`` or ``best``).
        mode: ``dpm`` or ``pr``.
        initial_error_mmdeg: Where the robot is left from the pose taught at set-up (the
            paper's Table 1 by default), so that the first cycle has a real error to correct.
        realtime: Pace the cell to the wall clock (``speed`` times); off, commands run as fast
            as the simulation computes (tests, scripts).
        record_dir: Where runs are written (`write_run`); None keeps them in memory only.
    """

    def __init__(
        self,
        robot: str | CellSpec = "lrmate200ic",
        *,
        seed: int = 0,
        options: SimOptions | None = None,
        algorithm: str = "paper",
        mode: str = "dpm",
        initial_error_mmdeg: ArrayLike = TABLE1_INITIAL_ERROR,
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
        self._submit_lock = threading.Lock()
        self._busy: str | None = None
        self._pending = 0
        self._submitted = self._finished = 0  # commands accepted, and done and published
        self._stop = threading.Event()  # the operator's Stop, for the running cycle
        self._estop = threading.Event()  # E-STOP requested, applied at the next instant
        self._events: deque[Event] = deque(maxlen=EVENTS_KEPT)
        self._n_events = 0
        self._n_snapshots = 0
        self._wall_published = -math.inf
        self._frames_report: dict[str, dict] = {}
        self._last_run: dict | None = None
        self._snapshot: Snapshot | None = None
        self._closed = False
        self._estopped = False  # an E-STOP came during the running command
        self._install(*self._set_up(robot, seed, options, algorithm, mode, initial_error_mmdeg))
        self._publish()
        self._thread = threading.Thread(target=self._work, name="session", daemon=True)
        self._thread.start()

    # -- set-up -------------------------------------------------------------------------

    def _set_up(
        self,
        robot: str | CellSpec,
        seed: int,
        options: SimOptions | None,
        algorithm: str,
        mode: str,
        initial_error_mmdeg: ArrayLike,
    ) -> tuple[Experiment, SimOptions, str, DpcSettings]:
        """A new cell as ``dpc run`` sets it up: a pose taught where the robot stands, the
        robot moved away from it by the initial error (at full speed: this is the cell as the
        operator finds it)."""
        options = SimOptions() if options is None else options
        if not isinstance(options, SimOptions):
            raise InputError(f"options must be SimOptions, got {type(options).__name__}")
        spec = robot if isinstance(robot, CellSpec) else load_cell(robot)
        spec = options.apply(spec)
        if mode not in ("dpm", "pr"):
            raise InputError(f"mode {mode!r} invalid; allowed: dpm, pr")
        settings = preset(spec, algorithm, mode)  # type: ignore[arg-type]
        facts_for(spec, algorithm, settings).check(settings)
        e0 = check_initial_error(spec, initial_error_mmdeg)
        exp = Experiment(spec, seed=seed)
        exp.teach()
        exp.move_away(e0)
        return exp, options, algorithm, settings

    def _install(
        self, exp: Experiment, options: SimOptions, algorithm: str, settings: DpcSettings
    ) -> None:
        assert exp.taught is not None and exp.T_W_T_true is not None
        self.exp = exp
        self.options = options
        self._algorithm = algorithm
        self._settings = settings
        self._insert = False
        self._taught = [_Taught("P1", exp.taught, exp.T_W_T_true)]
        self._selected: int | None = 0
        self._R_C_U = exp.T_C_U[:3, :3]
        self._user_frame = "the cell file's, exact"
        self._frames_report = {}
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
            job = self._queue.get()
            if job is None:
                return
            name, fn = job
            with self._submit_lock:
                self._pending -= 1
                self._busy = name
            cell = self.exp.cell
            cell.clock.set_realtime(self.realtime, self.speed)  # idle time does not count
            try:
                done = fn()
                if done:
                    self._event("done", name, done)
            except DpcError as e:
                self._event("error", f"{name} failed", str(e))
            except Exception as e:  # a bug: report it, keep the session alive
                self._event("error", f"{name} failed (internal error)", repr(e))
            finally:
                with self._submit_lock:
                    self._busy = None
                self._publish()
                with self._submit_lock:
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
        with self._submit_lock:
            self._n_events += 1
            self._events.append(Event(self._n_events, level, title, text))

    # -- commands -----------------------------------------------------------------------

    def _submit(self, name: str, fn: Callable[[], str | None], *, urgent: bool = False) -> None:
        with self._submit_lock:
            if self._closed:
                raise InputError("the session is closed")
            if not urgent and (self._busy is not None or self._pending):
                raise SessionBusy(
                    f"{name} refused: the cell is busy ({self._busy or 'a command is queued'}); "
                    "wait for it to finish, or Stop it"
                )
            if not urgent:  # a Stop or E-STOP pressed before belongs to what came before
                self._stop.clear()
                self._estopped = False
            self._pending += 1
            self._submitted += 1
            self._queue.put((name, fn))

    def _check_idle_alarm(self, what: str) -> None:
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
        initial_error_mmdeg: ArrayLike = TABLE1_INITIAL_ERROR,
    ) -> None:
        """A new cell (by default the same robot, seed and options), set up as at the start;
        the runs recorded so far are kept."""
        robot = self.exp.cell.spec.path if robot is None else robot  # its file, re-read
        seed = self.exp.seed if seed is None else seed
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise InputError(f"seed must be a non-negative integer, got {seed!r}")
        options = self.options if options is None else options
        algorithm = self._algorithm if algorithm is None else algorithm
        if algorithm not in ("paper", "best"):
            algorithm = "paper"
        mode = self._settings.mode if mode is None else mode
        spec = robot if isinstance(robot, CellSpec) else load_cell(robot)  # raises ConfigError
        check_initial_error(spec, initial_error_mmdeg)

        def job() -> str:
            self._install(*self._set_up(spec, seed, options, algorithm, mode, initial_error_mmdeg))
            return f"{spec.robot_model}, seed {seed}: taught P1, robot moved away from it"

        self._submit("Reset", job)

    def configure(
        self,
        settings: DpcSettings | None = None,
        *,
        algorithm: str | None = None,
        insert: bool | None = None,
    ) -> None:
        """Set the control settings (and the preset they came from, ``custom`` if edited), and
        whether a converged cycle is followed by the insertion; takes effect at the next
        start. Checked against the cell before it is accepted."""
        spec = self.exp.cell.spec
        settings = self._settings if settings is None else settings
        if not isinstance(settings, DpcSettings):
            raise InputError(f"settings must be DpcSettings, got {type(settings).__name__}")
        algorithm = self._algorithm if algorithm is None else algorithm
        if not isinstance(algorithm, str) or not algorithm:
            raise InputError(f"algorithm must be a preset name or 'custom', got {algorithm!r}")
        facts_for(spec, algorithm, settings).check(settings)
        if insert is not None and not isinstance(insert, bool):
            raise InputError(f"insert must be true or false, got {insert!r}")
        with self._submit_lock:
            self._settings, self._algorithm = settings, algorithm
            if insert is not None:
                self._insert = insert
        self._publish_soon()

    def load_preset(self, algorithm: str, mode: str | None = None) -> DpcSettings:
        """Configure from the cell file's preset ``algorithm`` (``paper``, ``best``); returns
        the settings."""
        mode = self._settings.mode if mode is None else mode
        if mode not in ("dpm", "pr"):
            raise InputError(f"mode {mode!r} invalid; allowed: dpm, pr")
        settings = preset(self.exp.cell.spec, algorithm, mode)  # type: ignore[arg-type]
        self.configure(settings, algorithm=algorithm)
        return settings

    def start_cycle(self) -> None:
        """Correct onto the selected taught pose from where the robot stands."""
        if self._selected is None:
            raise InputError("Start refused: no taught pose selected; teach one first")
        self._check_idle_alarm("Start")
        settings, algorithm, insert = self._settings, self._algorithm, self._insert
        entry = self._taught[self._selected]
        facts = facts_for(self.exp.cell.spec, algorithm, settings)

        def job() -> str:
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
            trical = report["trical_mm"]
            report["taught"] = entry.name
            report["user_frame"] = self._user_frame
            report["true_in_tolerance"] = bool(
                np.all(np.abs(report["final_error_true"]) <= settings.tolerance * TO_MM_DEG)
            )
            report["passed"] = bool(
                result.converged
                and trical is not None
                and np.all(np.abs(trical) <= settings.tolerance_pos * 1e3 + 1e-9)
            )
            report["options"] = {
                "noise_scale": self.options.noise_scale,
                "error_scale": self.options.error_scale,
                "tracker_latency_s": self.options.tracker_latency,
                "pc_latency_s": self.options.pc_latency,
            }
            series = record.arrays()
            if self.record_dir is not None:
                report["run_folder"] = str(write_run(self.record_dir, report, series))
            run = self.history.add(report, series)
            self._last_run = report | {"number": run.number}
            t = result.time_to_tolerance
            verdict = "PASS" if report["passed"] else "FAIL"
            if result.converged:
                self._event("done", f"Run {run.number}: Converged", f"in {t:.2f} s, {verdict}")
            else:
                self._event("warning", f"Run {run.number}: not converged", result.reason)
            return ""

        self._submit("Correction cycle", job)

    def stop(self) -> None:
        """The operator's Stop: the running cycle ends at the next frame (a move already sent
        completes)."""
        self._stop.set()

    def estop(self) -> None:
        """E-STOP: motion stops at the next interpolation period, the controller in alarm
        (SRVO-001) until Reset; the running command ends."""
        self._estop.set()
        self._estopped = True
        self._stop.set()

        def job() -> str:
            self._estop.clear()
            self.exp.cell.controller.estop()
            return "SRVO-001 Operator panel E-stop: Reset to continue"

        with self._submit_lock:
            idle = self._busy is None and not self._pending
        if idle:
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
        self._check_idle_alarm("Jog")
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
            link.write_pr(JOG_REGISTER, target)
            link.move_pr(JOG_REGISTER, JOG_SPEED)
            while not link.motion_done():
                pass
            return ""

        self._submit(f"Jog {frame} {axis}{step:+g} {unit}", job)

    def jog_over_hole(self) -> None:
        """Bring the pin over the hole, as an operator jogs it there by eye (the insertion
        task's start)."""
        self._check_idle_alarm("Jog over hole")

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
        self._check_idle_alarm("Teach")

        def job() -> str:
            exp = self.exp
            taught = exp.teach(with_robot=True)
            assert exp.T_W_T_true is not None
            self._taught.append(_Taught(name, taught, exp.T_W_T_true))
            self._selected = len(self._taught) - 1
            se = taught.standard_error[0] * 1e3
            return f"{name} taught from {taught.frames} frames (±{se:.4f} mm)"

        self._submit(f"Teach {name}", job)

    def select(self, index: int) -> None:
        """Select the taught pose cycles correct onto (0 = the first)."""
        if isinstance(index, bool) or not isinstance(index, int):
            raise InputError(f"taught pose index must be an integer, got {index!r}")
        if not 0 <= index < len(self._taught):
            raise InputError(f"no taught pose {index}; allowed 0..{len(self._taught) - 1}")
        with self._submit_lock:
            self._selected = index
        self._publish_soon()

    def move_to_taught(self, index: int | None = None) -> None:
        """Move (linear, PR[8]) to where the robot stood when a pose was taught."""
        index = self._selected if index is None else index
        if index is None or not 0 <= index < len(self._taught):
            raise InputError("no taught pose to move to")
        entry = self._taught[index]
        if entry.pose.T_U_T_robot is None:
            raise InputError(f"{entry.name} has no robot position (taught at set-up); jog instead")
        self._check_idle_alarm("Move")
        target = entry.pose.T_U_T_robot

        def job() -> str:
            link = self.exp.link
            link.write_pr(JOG_REGISTER, target)
            link.move_pr(JOG_REGISTER, MOVE_SPEED)
            while not link.motion_done():
                pass
            return f"at {entry.name}"

        self._submit(f"Move to {entry.name}", job)

    def probe_user_frame(self) -> None:
        """Probe the user frame's three marks; the cycles then use the frame as probed."""

        def job() -> str:
            result = probe_user_frame(self.exp.cell, SimProbe(self.exp.cell))
            self._R_C_U = result.T_C_X[:3, :3]
            self._user_frame = "probed"
            self._frames_report["user"] = _probed_report(result)
            return "the cycles now use the user frame as probed"

        self._submit("Probe user frame", job)

    def probe_workpiece_frame(self) -> None:
        """Probe the cube's corner and edges: the workpiece frame, against its targets."""

        def job() -> str:
            cell = self.exp.cell
            result = probe_workpiece_frame(cell, SimProbe(cell), self.exp.stream)
            self._frames_report["workpiece"] = _probed_report(result)
            return ""

        self._submit("Probe workpiece frame", job)

    def pivot_tcp(self) -> None:
        """Pivot the tool about its TCP and find the point that stayed fixed."""
        self._check_idle_alarm("Pivot")

        def job() -> str:
            fit = pivot_tcp(self.exp.link, self.exp.stream)
            self._frames_report["tcp"] = {
                "tcp_in_T_mm": np.round(fit.tcp_T * 1e3, 4).tolist(),
                "rms_residual_mm": round(fit.rms_residual * 1e3, 4),
                "max_rotation_deg": round(math.degrees(fit.max_rotation), 2),
                "poses": fit.poses,
            }
            return ""

        self._submit("Pivot TCP", job)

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
        """Wait until no command runs or is queued; False on timeout."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            with self._submit_lock:
                if self._finished == self._submitted:
                    return True
            time.sleep(0.005)
        return False

    def close(self, timeout: float = 5.0) -> None:
        """Stop the running command (E-STOP if it moves) and the cell's thread."""
        with self._submit_lock:
            if self._closed:
                return
            self._closed = True
        self._stop.set()
        self._queue.put(None)
        self._thread.join(timeout)

    def _publish_soon(self) -> None:
        """After a change made outside the cell's thread: publish now if it is idle."""
        if self._busy is None:
            self._publish()

    def _publish(self) -> None:
        self._wall_published = time.monotonic()
        with self._submit_lock:
            self._n_snapshots += 1
            number = self._n_snapshots
            busy = self._busy
            events = tuple(self._events)
        self._snapshot = self._build(number, busy, events)

    def _build(self, number: int, busy: str | None, events: tuple[Event, ...]) -> Snapshot:
        exp, cell = self.exp, self.exp.cell
        T_B_T = cell.true_tool_pose()
        T_B_C = cell.tracker.T_B_C
        poses = cell.true_model_poses(T_B_T)
        frame = self._frame
        models = []
        lost: str | None
        for m in cell.spec.models:
            T = poses[m.name]
            pts = m.points @ T[:3, :3].T + T[:3, 3]
            mm = None if frame is None else frame.models.get(m.name)
            if mm is None:
                states = np.full(len(pts), 1, dtype=np.int8)
                measured = np.full_like(pts, np.nan)
                lost = "no frame yet"
            else:
                states = mm.states
                measured = mm.points_C @ T_B_C[:3, :3].T + T_B_C[:3, 3]
                lost = mm.lost_reason
            models.append(ModelView(m.name, pts, measured, states, lost))
        entry = self._current()
        desired = None
        if entry is not None and frame is not None:
            T_C_W = frame.pose("workpiece")
            if T_C_W is not None:
                desired = T_B_C @ T_C_W @ entry.pose.T_W_Tdes
        t_lo = cell.now - WINDOW
        tf, ef = self._live.frames.arrays(t_lo)
        te, ee = self._live.estimates.arrays(t_lo)
        _, trail = self._live.trail.arrays()
        alarm = cell.controller.alarm
        return Snapshot(
            number=number,
            t=cell.now,
            robot=cell.spec.path.stem,
            robot_model=cell.spec.robot_model,
            seed=exp.seed,
            options=self.options,
            q=cell.true_joint_values(),
            T_B_T=T_B_T,
            T_B_T_desired=desired,
            T_B_W=cell.T_B_W.copy(),
            T_B_U=cell.T_B_U_true.copy(),
            T_B_C=T_B_C.copy(),
            models=tuple(models),
            pendant_mmdeg=xyzwpr_mmdeg_from_pose(cell.controller.current_pose()),
            error=None if self._error is None else self._error.copy(),
            busy=busy,
            alarm=None if alarm is None else str(alarm),
            taught=tuple(_taught_view(t) for t in self._taught),
            selected=self._selected,
            settings=self._settings,
            algorithm=self._algorithm,
            insert=self._insert,
            user_frame=self._user_frame,
            frames_report=dict(self._frames_report),
            runs=tuple(r.summary() for r in self.history.entries()),
            last_run=self._last_run,
            events=events,
            plots=Plots(tf, ef, te, ee[:, :6], ee[:, 6:]),
            trail=trail,
        )


def _taught_view(t: _Taught) -> TaughtView:
    return TaughtView(
        t.name,
        tuple(float(v) for v in np.round(xyzwpr_mmdeg_from_pose(t.pose.T_W_Tdes), 3)),
        t.pose.frames,
        float(t.pose.standard_error[0] * 1e3),
        t.pose.T_U_T_robot is not None,
    )


def _probed_report(result: ProbedFrame) -> dict:
    return {
        "points_C_mm": np.round(result.points_C * 1e3, 3).tolist(),
        "squareness_deg": round(math.degrees(result.squareness), 4),
        "deviation_mmdeg": np.round(result.deviation * TO_MM_DEG, 4).tolist(),
        "against": result.reference,
    }
