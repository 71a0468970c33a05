"""What a live session shows at one instant: an immutable, typed copy of the cell's state,
built on the session's worker thread and read by any display without locks.

What is known depends on the backend (`BackendView`): a simulated cell knows where everything
truly is (`TruthView`) and has its knobs (`SimView`); a cell over the network knows what its
controller reports and its tracker measures, and the truth only where a truth port serves it.
The poses a display draws (``T_B_T``, ``T_B_W``, ``T_B_U``, the targets) are the truth where it
is known, else the measurement, else the cell file's.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import CellSpec
from engine.dpc.error import TaughtPose
from engine.dpc.settings import DpcSettings
from engine.geometry import xyzwpr_mmdeg_from_pose
from engine.session.history import RunView
from engine.session.live import WINDOW, LiveTrace
from engine.sim.options import SimOptions
from engine.tracker.frame import TrackerFrame
from engine.tracker.visibility import TargetState


@dataclass(frozen=True)
class ModelView:
    """One target set: where its targets truly are and where the tracker measured them.

    Attributes:
        name: The model's name (``tool``, ``workpiece``, ...).
        points_B: (N, 3) the targets in World [m]: where they truly are if the truth is known,
            else where the last frame's model pose puts them (NaN while the model is lost).
        measured_B: (N, 3) as measured in the last frame, in World [m]; NaN where not seen.
        states: (N,) `TargetState` of each target in the last frame.
        lost: Why the model is lost in the last frame; None while it is tracked.
    """

    name: str
    points_B: NDArray[np.float64]
    measured_B: NDArray[np.float64]
    states: NDArray[np.int8]
    lost: str | None


@dataclass(frozen=True)
class TaughtView:
    """A taught pose as a list shows it."""

    name: str
    xyzwpr_W: tuple[float, ...]  # the desired tool in W (mm, deg)
    frames: int
    standard_error_mm: float
    has_robot_position: bool


@dataclass(frozen=True)
class Event:
    """A message for the operator: ``level`` is ``info``, ``done``, ``warning`` or ``error``."""

    number: int
    level: str
    title: str
    text: str


@dataclass(frozen=True)
class Plots:
    """The live plots' windows, in simulation time [s] (SI values, as the engine keeps them)."""

    t_frames: NDArray[np.float64]
    error_frames: NDArray[np.float64]  # (N, 6) each frame's error
    t_estimates: NDArray[np.float64]
    error_estimates: NDArray[np.float64]  # (M, 6) the loop's estimates
    offsets: NDArray[np.float64]  # (M, 6) the correction each estimate led to


@dataclass(frozen=True)
class BackendView:
    """What the session runs on, and so what it can do and show.

    Attributes:
        kind: ``simulation`` (the cell in this process) or ``network`` (a controller and a
            tracker reached over the network).
        simulated: The simulation's own commands exist: its knobs, probing with the simulated
            probe, moving the cube, the insertion, the metrology, a new cell.
        truth: A truth source exists: the true error and the TriCal are known.
        description: Where the cell is, for a status line.
        estop: What the session's E-STOP does on this backend.
        modes: The cycle's modes its links can run (``pr`` alone over RMI alone).
    """

    kind: str
    simulated: bool
    truth: bool
    description: str
    estop: str
    modes: tuple[str, ...]


@dataclass(frozen=True)
class SimView:
    """The simulation's set-up (a simulated backend only)."""

    seed: int
    options: SimOptions


@dataclass(frozen=True)
class TruthView:
    """Where the cell truly is (a truth source only), World [m]."""

    T_B_T: NDArray[np.float64]
    T_B_W: NDArray[np.float64]
    T_B_U: NDArray[np.float64]


@dataclass(frozen=True)
class ProbedView:
    """A frame probed from its marks, against the frame it should be (mm, degrees)."""

    method: str
    points_C_mm: tuple[tuple[float, ...], ...]
    squareness_deg: float
    deviation_mmdeg: tuple[float, ...]
    against: str
    residuals_mm: Mapping[str, float]


@dataclass(frozen=True)
class PivotView:
    """The TCP found by pivoting (mm, degrees)."""

    tcp_in_T_mm: tuple[float, ...]
    rms_residual_mm: float
    max_rotation_deg: float
    poses: int


@dataclass(frozen=True)
class FramesView:
    """The frames the cycles use and the latest probing results."""

    user_frame: str  # how the cycles' user frame was obtained
    user: ProbedView | None = None
    workpiece: ProbedView | None = None
    tcp: PivotView | None = None


@dataclass(frozen=True)
class MeasurementView:
    """A calibration's measurement so far."""

    planned: int
    measured: int
    skipped: int
    filter: str
    frames: int
    complete: bool


@dataclass(frozen=True)
class MetrologyView:
    """The metrology's state. The test and calibration results are their records, as written
    to files (plain values, mm and degrees), read-only."""

    repeatability: Mapping[str, Mapping[str, Any]]  # by kind: ``paper``, ``iso``
    measurement: MeasurementView | None
    calibration: Mapping[str, Any] | None
    model_in_use: str  # ``nominal`` or ``calibrated``


NO_METROLOGY = MetrologyView({}, None, None, "nominal")


@dataclass(frozen=True)
class CellState:
    """What a backend reads of its cell at one instant (`take_snapshot`'s input).

    Attributes:
        t: The backend's clock [s] (the simulation's, or the PC's).
        q: URDF joint values as drawn (pinocchio's order): the true ones in the simulation,
            the controller's report over the network; None before the first read.
        pendant_mmdeg: The controller's position in its active UF/UT (mm, deg).
        alarm: The controller's alarm, if any.
        link_fault: Why the controller could not be read, if it could not.
        T_B_C: The tracker's placement in World.
        truth: Where the cell truly is, if known.
    """

    t: float
    q: NDArray[np.float64] | None
    pendant_mmdeg: NDArray[np.float64] | None
    alarm: str | None
    link_fault: str | None
    T_B_C: NDArray[np.float64]
    truth: TruthView | None


@dataclass(frozen=True)
class Snapshot:
    """The session's state: the cell (measurements, and the truth where known), the operator's
    data, the loop.

    Poses are ``T_B_x`` in World B [m]; errors (x, y, z [m], w, p, r [rad]) in the user frame.
    """

    number: int  # increases with every snapshot published
    t: float  # the backend's clock [s]
    backend: BackendView
    sim: SimView | None  # the simulation's set-up; None over the network
    robot: str  # the cell's name
    robot_model: str
    spec: CellSpec  # the cell file as the PC knows it (the simulation's options applied)
    joint_names: tuple[str, ...]  # the URDF joints in the order of ``q``
    T_B_root: NDArray[np.float64]  # the URDF root link in World
    q: NDArray[np.float64] | None  # URDF joint values as drawn (`CellState.q`)
    T_B_T: NDArray[np.float64] | None  # the tool: true, else measured; None if neither
    T_B_T_desired: NDArray[np.float64] | None  # the taught pose where the tracker puts it now
    T_B_W: NDArray[np.float64]  # the workpiece: true, else measured, else the cell file's
    T_B_U: NDArray[np.float64]  # the user frame: true, else the cell file's
    T_B_C: NDArray[np.float64]  # the tracker
    truth: TruthView | None
    models: tuple[ModelView, ...]
    pendant_mmdeg: NDArray[np.float64] | None  # the controller's position in its UF/UT
    link_fault: str | None  # why the controller could not be read, if it could not
    error: NDArray[np.float64] | None  # the last frame's error to the selected taught pose
    busy: str | None  # what the cell is doing, if anything
    alarm: str | None  # the controller's alarm, if any
    taught: tuple[TaughtView, ...]
    selected: int | None  # index into ``taught`` of the pose cycles correct onto
    settings: DpcSettings
    algorithm: str  # the preset the settings came from (``custom`` once edited)
    insert: bool  # insert into the hole after a converged cycle
    frames: FramesView
    runs: tuple[RunView, ...]  # the runs, oldest first
    events: tuple[Event, ...]  # the most recent messages, oldest first
    progress: tuple[str, int, int] | None  # a long command's (what, done, of)
    metrology: MetrologyView
    plots: Plots
    trail: NDArray[np.float64]  # (K, 3) the TCP as drawn (true, else measured) [m]

    @property
    def last_run(self) -> RunView | None:
        """The latest run, if any."""
        return self.runs[-1] if self.runs else None


@dataclass(frozen=True)
class Operator:
    """What the operator has set up on the session, as a snapshot shows it."""

    backend: BackendView
    sim: SimView | None
    taught: tuple[tuple[str, TaughtPose], ...]
    selected: int | None
    settings: DpcSettings
    algorithm: str
    insert: bool
    frames: FramesView
    runs: tuple[RunView, ...]
    events: tuple[Event, ...]
    progress: tuple[str, int, int] | None = None
    metrology: MetrologyView = NO_METROLOGY


@dataclass(frozen=True)
class CellStatics:
    """What does not change while a cell is installed: its file and its arm's drawing."""

    spec: CellSpec
    joint_names: tuple[str, ...]
    T_B_root: NDArray[np.float64]


def _measured_poses(
    spec: CellSpec, T_B_C: NDArray[np.float64], frame: TrackerFrame | None
) -> dict[str, NDArray[np.float64] | None]:
    out: dict[str, NDArray[np.float64] | None] = {}
    for m in spec.models:
        T_C_m = None if frame is None else frame.pose(m.name)
        out[m.name] = None if T_C_m is None else T_B_C @ T_C_m
    return out


def _models(
    spec: CellSpec,
    T_B_C: NDArray[np.float64],
    frame: TrackerFrame | None,
    truth: TruthView | None,
) -> list[ModelView]:
    poses = (
        _measured_poses(spec, T_B_C, frame)
        if truth is None
        else dict(spec.model_poses(truth.T_B_T, truth.T_B_W))
    )
    models = []
    lost: str | None
    for m in spec.models:
        T = poses[m.name]
        pts = np.full_like(m.points, np.nan) if T is None else m.points @ T[:3, :3].T + T[:3, 3]
        mm = None if frame is None else frame.models.get(m.name)
        if mm is None:
            states = np.full(len(pts), int(TargetState.OUT_OF_VIEW), dtype=np.int8)
            measured = np.full_like(pts, np.nan)
            lost = "no frame yet"
        else:
            states = mm.states
            measured = mm.points_C @ T_B_C[:3, :3].T + T_B_C[:3, 3]
            lost = mm.lost_reason
        models.append(ModelView(m.name, pts, measured, states, lost))
    return models


def take_snapshot(
    number: int,
    statics: CellStatics,
    state: CellState,
    frame: TrackerFrame | None,
    error: NDArray[np.float64] | None,
    live: LiveTrace,
    busy: str | None,
    op: Operator,
) -> Snapshot:
    """The session's state now (call on the session's worker thread)."""
    spec, T_B_C, truth = statics.spec, state.T_B_C, state.truth
    measured = _measured_poses(spec, T_B_C, frame)
    desired = None
    if op.selected is not None and measured.get("workpiece") is not None:
        T_B_W_meas = measured["workpiece"]
        assert T_B_W_meas is not None
        desired = T_B_W_meas @ op.taught[op.selected][1].T_W_Tdes
    T_B_T: NDArray[np.float64] | None
    if truth is not None:
        T_B_T, T_B_W, T_B_U = truth.T_B_T, truth.T_B_W, truth.T_B_U
    else:
        T_B_T, seen = measured.get("tool"), measured.get("workpiece")
        T_B_W = spec.workpiece.T_B_W if seen is None else seen
        T_B_U = spec.T_B_U
    t_lo = state.t - WINDOW
    tf, ef = live.frames.arrays(t_lo)
    te, ee = live.estimates.arrays(t_lo)
    _, trail = live.trail.arrays()
    return Snapshot(
        number=number,
        t=state.t,
        backend=op.backend,
        sim=op.sim,
        robot=spec.path.stem,
        robot_model=spec.robot_model,
        spec=spec,
        joint_names=statics.joint_names,
        T_B_root=statics.T_B_root,
        q=state.q,
        T_B_T=None if T_B_T is None else T_B_T.copy(),
        T_B_T_desired=desired,
        T_B_W=T_B_W.copy(),
        T_B_U=T_B_U.copy(),
        T_B_C=T_B_C.copy(),
        truth=truth,
        models=tuple(_models(spec, T_B_C, frame, truth)),
        pendant_mmdeg=state.pendant_mmdeg,
        link_fault=state.link_fault,
        error=None if error is None else error.copy(),
        busy=busy,
        alarm=state.alarm,
        taught=tuple(_taught_view(name, pose) for name, pose in op.taught),
        selected=op.selected,
        settings=op.settings,
        algorithm=op.algorithm,
        insert=op.insert,
        frames=op.frames,
        runs=op.runs,
        events=op.events,
        progress=op.progress,
        metrology=op.metrology,
        plots=Plots(tf, ef, te, ee[:, :6], ee[:, 6:]),
        trail=trail,
    )


def _taught_view(name: str, pose: TaughtPose) -> TaughtView:
    return TaughtView(
        name,
        tuple(float(v) for v in np.round(xyzwpr_mmdeg_from_pose(pose.T_W_Tdes), 3)),
        pose.frames,
        float(pose.standard_error[0] * 1e3),
        pose.T_U_T_robot is not None,
    )
