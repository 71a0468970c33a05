"""One correction cycle on the simulated cell, with the ground truth the real cell lacks.

The desired pose is taught where the robot stands (averaged tracker frames, and the TriCal
zeroed there), the robot is moved away by a given initial error, and the cycle brings it
back; the result carries the measured and the true final error and the TriCal reading.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from dataclasses import replace
from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from engine.cell.description import CellSpec
from engine.dpc.cycles import CellFacts, run_cycle
from engine.dpc.error import TaughtPose, cycle_error, teach
from engine.dpc.loop import Observer, StopRequest, wait_motion
from engine.dpc.program import run_program
from engine.dpc.records import TO_MM_DEG
from engine.dpc.result import CycleResult
from engine.dpc.settings import DEFAULT_ALGORITHM, MODES, DpcSettings, Mode, preset
from engine.errors import ControllerAlarm, InputError, RobotError
from engine.filters.static_model import StaticModelFilter
from engine.geometry import (
    invert_transform,
    pose_error,
    pose_from_xyzwpr_mmdeg,
    wpr_to_matrix,
    xyzwpr_from_pose,
)
from engine.interfaces import RobotLink, TrackerStream
from engine.sim.cell import SimCell
from engine.sim.links import SimRobotLink, SimTrackerStream
from engine.sim.task import insert_and_extract, jog_to_hole
from engine.sim.truth_source import CellTruth, TruthSource

MM, DEG = 1e-3, np.pi / 180


def workpiece_centroid(spec: CellSpec) -> NDArray[np.float64]:
    """The centroid of the workpiece model's targets in W (where its position is taken)."""
    return spec.model("workpiece").points.mean(axis=0)


def frame_noise(robot: str | CellSpec, frames: int = 300, seed: int = 0) -> NDArray[np.float64]:
    """One frame's scatter of a cycle's error at rest where the pose was taught, per axis
    (x, y, z [m], w, p, r [rad]): the workpiece as the stepwise cycle estimates it, so the
    tool's noise (and the workpiece's position at its centroid) is what is left. The cell
    files' ``frame_sigma`` floors come from this (the tracker's noise is not isotropic: its
    depth axis is the noisiest, and the user frame's axes see it in different shares)."""
    cell = SimCell(robot, seed=seed)
    stream = SimTrackerStream(cell)
    taught = teach(stream, workpiece_centroid=workpiece_centroid(cell.spec))
    assert taught.workpiece_centroid is not None
    workpiece = StaticModelFilter(taught.workpiece_centroid, reference=taught.workpiece)
    R_C_U = (cell.tracker.T_C_B @ cell.T_B_U_true)[:3, :3]
    errors: list[NDArray[np.float64]] = []
    while len(errors) < frames:
        frame = stream.next_frame()
        T_C_T, T_C_W = frame.pose("tool"), frame.pose("workpiece")
        if T_C_T is not None and T_C_W is not None:
            errors.append(cycle_error(T_C_T, workpiece.update(T_C_W), taught, R_C_U))
    sd: NDArray[np.float64] = np.array(errors).std(axis=0, ddof=1)
    return sd


def displaced(T_U_des: NDArray[np.float64], error: NDArray[np.float64]) -> NDArray[np.float64]:
    """The pose whose error to ``T_U_des`` is ``error`` (x, y, z [m], w, p, r [rad]) in U."""
    out = T_U_des.copy()
    out[:3, 3] -= error[:3]
    out[:3, :3] = wpr_to_matrix(*error[3:]).T @ T_U_des[:3, :3]
    return out


def per_correction_limit(cell: SimCell, settings: DpcSettings) -> NDArray[np.float64]:
    """The largest offset the DPM schedule can apply between two estimates, per axis."""
    return CellFacts.of(cell.spec).per_correction_limit(settings)


class CellRun:
    """A cell made ready for correction cycles, reached through ``link`` and ``stream``: one
    set-up path for ``dpc run``, scripts and the HMI's session, in process or over the
    network. What the PC knows of the cell (the user frame in the tracker's frame, the
    models) is the cell file's; with a truth source (a simulated cell's) the run also knows
    where the tool truly is, and reports it.
    """

    def __init__(
        self,
        spec: CellSpec,
        link: RobotLink,
        stream: TrackerStream,
        truth: TruthSource | None = None,
        *,
        seed: int | None = None,
        robot_seed: int | None = None,
    ) -> None:
        self.spec = spec
        self.link, self.stream, self.truth = link, stream, truth
        self.seed, self.robot_seed = seed, robot_seed
        self.T_C_U = invert_transform(spec.tracker.T_B_C) @ spec.T_B_U  # the probed user frame
        self.taught: TaughtPose | None = None
        self.T_W_T_true: NDArray[np.float64] | None = None  # the true tool where taught
        self.closers: list[Callable[[], None]] = []

    def teach(self, *, with_robot: bool = False) -> TaughtPose:
        """Teach where the tool stands (with ``with_robot``, the robot's position too, for
        programs); with a truth source, remember where it truly is and zero the TriCal."""
        self.taught = teach(
            self.stream,
            link=self.link if with_robot else None,
            workpiece_centroid=workpiece_centroid(self.spec),
        )
        if self.truth is not None:
            now = self.truth.sample()
            self.T_W_T_true = invert_transform(now.T_B_W) @ now.T_B_T
            self.truth.trical_zero()
        return self.taught

    def true_error(self) -> NDArray[np.float64]:
        """The true tool's error to where it truly was when taught, on the workpiece as it
        now is (x, y, z [m], w, p, r [rad] in the true user frame)."""
        if self.T_W_T_true is None or self.truth is None:
            raise InputError("no pose taught with a truth source: no true error to give")
        now = self.truth.sample()
        return pose_error(now.T_B_T, now.T_B_W @ self.T_W_T_true, now.T_B_U[:3, :3])

    def observe(self, *_: object) -> dict[str, NDArray[np.float64]]:
        """What a cycle records beside its estimates (an `Observer`): the truth, if known."""
        if self.truth is None or self.T_W_T_true is None:
            return {}
        now = self.truth.sample()
        error = pose_error(now.T_B_T, now.T_B_W @ self.T_W_T_true, now.T_B_U[:3, :3])
        return {"truth": error, "pose": xyzwpr_from_pose(now.T_B_T)}

    def move_away(self, error_mmdeg: NDArray[np.float64], speed: float = 0.1) -> None:
        """Move the robot (PR[1], ``speed`` [m/s]) to where its error is ``error_mmdeg``."""
        link = self.link
        start = displaced(link.read_pose(), error_mmdeg * np.array([MM] * 3 + [DEG] * 3))
        link.write_pr(1, start)
        link.move_pr(1, speed)
        wait_motion(link, self.stream.now)

    def correct(
        self,
        settings: DpcSettings,
        facts: CellFacts,
        *,
        R_C_U: NDArray[np.float64] | None = None,
        observer: Observer | None = None,
        stop: StopRequest | None = None,
    ) -> CycleResult:
        """Run a cycle onto the taught pose (in the user frame ``R_C_U``, by default the true
        one); ``observer`` is called after `observe` at every estimate."""
        if self.taught is None:
            raise InputError("no pose taught yet: teach before starting a cycle")

        def observe(
            t: float, e: NDArray[np.float64], u: NDArray[np.float64]
        ) -> dict[str, NDArray[np.float64]]:
            values = self.observe()
            if observer is not None:
                values |= observer(t, e, u)
            return values

        R = self.T_C_U[:3, :3] if R_C_U is None else R_C_U
        # A link that shapes DPM's offsets before the controller applies them (Stream
        # Motion's) says how late they start and how it smooths them; the cycle's model of
        # the motion follows.
        delay = getattr(self.link, "dpm_delay", None)
        if delay is not None:
            smoothing = tuple(getattr(self.link, "dpm_smoothing", ()))
            facts = replace(facts, dpm_delay=float(delay), dpm_smoothing=smoothing)
        return run_cycle(
            self.link, self.stream, self.taught, R, settings, facts, observer=observe, stop=stop
        )

    def run(
        self,
        initial_error_mmdeg: NDArray[np.float64],
        settings: DpcSettings,
        facts: CellFacts,
        *,
        algorithm: str,
        insert: bool = False,
        stop: StopRequest | None = None,
    ) -> dict:
        """Teach where the robot stands, move away by the initial error (checked with
        `check_initial_error`), correct; the report (``dpc run``'s fields)."""
        self.teach()
        self.move_away(initial_error_mmdeg)
        result = self.correct(settings, facts, stop=stop)
        return self.report(
            result,
            settings,
            algorithm=algorithm,
            initial_error_mmdeg=initial_error_mmdeg,
            insert=insert,
        )

    def close(self) -> None:
        """Close what the run opened (network links); each is attempted."""
        for close in self.closers:
            with contextlib.suppress(Exception):
                close()
        self.closers = []

    def _insertion(self, result: CycleResult, insert: bool) -> dict | None:
        """The pin inserted and extracted after a converged cycle: a simulated cell's task
        (over the network, nothing to insert into)."""
        return None

    def report(
        self,
        result: CycleResult,
        settings: DpcSettings,
        *,
        algorithm: str,
        initial_error_mmdeg: NDArray[np.float64] | None = None,
        insert: bool = False,
    ) -> dict:
        """The run's report (``dpc run``'s fields); with ``insert`` and a converged cycle,
        the pin is inserted into the hole and extracted first."""
        trical: list[float] | None = None
        if self.truth is not None:
            try:
                trical = (self.truth.trical_read() * 1e3).round(3).tolist()
            except RobotError:  # beyond the indicators' travel: no reading
                trical = None
        insertion = self._insertion(result, insert)
        truth = {}
        if self.truth is not None:
            truth["final_error_true"] = (self.true_error() * TO_MM_DEG).round(4).tolist()
        assert self.taught is not None  # correct() ran
        return {
            "robot": self.spec.path.stem,
            "mode": settings.mode,
            "algorithm": algorithm,
            "seed": self.seed,
            "converged": result.converged,
            "reason": result.reason,
            "time_to_tolerance_s": result.time_to_tolerance,
            "corrections": result.corrections,
            "initial_error": None if initial_error_mmdeg is None else initial_error_mmdeg.tolist(),
            "final_error_measured": (result.final_error * TO_MM_DEG).round(4).tolist(),
            **truth,
            "trical_mm": trical,
            "max_offset": (result.max_offset * TO_MM_DEG).round(4).tolist(),
            **verdict_record(result),
            "insertion": insertion,
            "robot_seed": self.robot_seed,
            "teach_frames": self.taught.frames,
            "settings": settings.as_record(),
            "record": result.record,
        }


class Experiment(CellRun):
    """A simulated cell in this process made ready for correction cycles, with the ground
    truth the real cell lacks (`CellTruth`).

    Args:
        robot: Cell name, file path or description.
        seed: Seeds the run (`SimCell`).
        robot_seed: Seeds the robot's errors (default: the cell file's).
        realtime: Pace the simulation to the wall clock.
    """

    link: SimRobotLink
    stream: SimTrackerStream

    def __init__(
        self,
        robot: str | CellSpec,
        *,
        seed: int = 0,
        robot_seed: int | None = None,
        realtime: bool = False,
    ) -> None:
        self.cell = cell = SimCell(robot, seed=seed, robot_seed=robot_seed, realtime=realtime)
        super().__init__(
            cell.spec,
            SimRobotLink(cell),
            SimTrackerStream(cell),
            CellTruth(cell),
            seed=seed,
            robot_seed=robot_seed,
        )

    def _insertion(self, result: CycleResult, insert: bool) -> dict | None:
        if not (insert and result.converged):
            return None
        try:
            fit = insert_and_extract(self.cell, self.link)
        except ControllerAlarm as alarm:  # an E-STOP, say: the cycle's result stands
            return {"fits": False, "alarm": str(alarm)}
        return {
            "fits": fit.fits,
            "max_offset_mm": round(fit.max_offset * 1e3, 4),
            "clearance_mm": round(fit.clearance * 1e3, 4),
            "tilt_deg": round(float(np.degrees(fit.tilt)), 4),
        }


def verdict_record(result: CycleResult) -> dict:
    """What a verdict rests on and how the cycle ended, as a report keeps it (mm, degrees)."""

    def mm_deg(v: NDArray[np.float64] | None) -> list[float] | None:
        return None if v is None else (v * TO_MM_DEG).round(4).tolist()

    return {
        "verdict_bound": mm_deg(result.bound),
        "verdict_basis": result.basis,
        "safe_state": result.safe_state,
        "frames_kept_out": result.frames,
        "envelope": mm_deg(result.envelope),
        "cause": result.cause,
    }


def check_initial_error(spec: CellSpec, initial_error_mmdeg: ArrayLike) -> NDArray[np.float64]:
    """The initial error (x, y, z [mm], w, p, r [deg]) checked: six finite numbers within
    what one DPM path may correct."""
    e0 = np.asarray(initial_error_mmdeg, dtype=np.float64)
    if e0.shape != (6,) or not np.isfinite(e0).all():
        raise InputError(f"initial error must be 6 finite numbers (mm, deg), got {e0.tolist()}")
    path_limit = spec.controller.dpm.per_path * TO_MM_DEG
    if np.any(np.abs(e0) > path_limit):
        raise InputError(
            f"initial error {e0.tolist()} (mm, deg) beyond what one DPM path may "
            f"correct: allowed |x, y, z| <= {path_limit[0]:g} mm, |w, p, r| <= "
            f"{path_limit[3]:g} deg (the cell's max offset per path)"
        )
    return e0


def resolved_settings(
    spec: CellSpec, mode: str, algorithm: str, settings: DpcSettings | None
) -> tuple[DpcSettings, CellFacts]:
    """The settings of a run (``settings``, or the algorithm's preset, in ``mode``) and the
    cell's facts, checked before anything moves."""
    if mode not in MODES:
        raise InputError(f"mode {mode!r} invalid; allowed: {', '.join(MODES)}")
    mode_ = cast(Mode, mode)
    settings = replace(settings or preset(spec, algorithm, mode_), mode=mode_)
    facts = CellFacts.of(spec, algorithm)
    facts.check(settings)
    return settings, facts


TABLE1_INITIAL_ERROR = (10.5, 17.5, -5.5, -0.9, -0.6, -2.0)  # [mm, deg] the paper's Table 1


def run_experiment(
    robot: str | CellSpec,
    *,
    mode: str = "dpm",
    algorithm: str = DEFAULT_ALGORITHM,
    initial_error_mmdeg: ArrayLike = TABLE1_INITIAL_ERROR,
    seed: int = 0,
    robot_seed: int | None = None,
    settings: DpcSettings | None = None,
    insert: bool = False,
    stop: StopRequest | None = None,
) -> dict:
    """Teach at the start pose, move away by the initial error, correct; report.

    With ``insert``, the paper's task: the pin is first jogged over the hole and taught there,
    and after the cycle it is inserted into the hole and extracted (the report says whether
    the true pose fitted the 0.1 mm clearance).
    """
    if mode not in MODES:
        raise InputError(f"mode {mode!r} invalid; allowed: {', '.join(MODES)}")
    exp = Experiment(robot, seed=seed, robot_seed=robot_seed)
    e0 = check_initial_error(exp.spec, initial_error_mmdeg)
    settings, facts = resolved_settings(exp.spec, mode, algorithm, settings)
    if insert:
        jog_to_hole(exp.cell, exp.link)
    return exp.run(e0, settings, facts, algorithm=algorithm, insert=insert, stop=stop)


def run_cube_test(
    robot: str | CellSpec,
    cube_moves_mmdeg: ArrayLike,
    *,
    mode: str = "dpm",
    algorithm: str = DEFAULT_ALGORITHM,
    seed: int = 0,
) -> dict:
    """The paper's M-20iA test: teach the pin over the hole, then for each configuration of
    the cube (moves relative to its first place, x, y, z [mm], w, p, r [deg], in its own
    frame) go to the taught position, correct onto the hole where it now is, insert, extract.
    """
    moves = np.asarray(cube_moves_mmdeg, dtype=np.float64).reshape(-1, 6)
    if not np.isfinite(moves).all():
        raise InputError("cube moves must be finite numbers")
    if mode not in MODES:
        raise InputError(f"mode {mode!r} invalid; allowed: {', '.join(MODES)}")
    cell = SimCell(robot, seed=seed)
    link, stream = SimRobotLink(cell), SimTrackerStream(cell)
    settings = preset(cell.spec, algorithm, cast(Mode, mode))
    jog_to_hole(cell, link)
    taught = teach(stream, link=link, workpiece_centroid=workpiece_centroid(cell.spec))
    T_C_U = cell.tracker.T_C_B @ cell.T_B_U_true
    facts = CellFacts.of(cell.spec, algorithm)
    facts.check(settings)
    T_B_W0 = cell.T_B_W.copy()
    rows = []
    for move in moves:
        cell.move_workpiece(T_B_W0 @ pose_from_xyzwpr_mmdeg(move))
        fits: list[dict] = []

        def insert(_: int, result: CycleResult, fits: list[dict] = fits) -> None:
            if result.converged:
                fit = insert_and_extract(cell, link)
                fits.append({"fits": fit.fits, "max_offset_mm": round(fit.max_offset * 1e3, 4)})

        program = run_program(
            link,
            stream,
            [taught],
            T_C_U[:3, :3],
            settings,
            facts,
            at_pose=insert,
        )
        cycle = program.cycles[0]
        first = cycle.record.error[0] if cycle.record.error else np.full(6, np.nan)
        rows.append(
            {
                "cube_move": move.tolist(),
                "initial_error": (first * TO_MM_DEG).round(3).tolist(),
                "converged": cycle.converged,
                "reason": cycle.reason,
                "time_to_tolerance_s": cycle.time_to_tolerance,
                "insertion": fits[0] if fits else None,
            }
        )
    return {
        "robot": cell.spec.path.stem,
        "mode": mode,
        "algorithm": algorithm,
        "seed": seed,
        "rows": rows,
    }
