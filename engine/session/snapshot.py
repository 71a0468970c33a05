"""What a live session shows at one instant: an immutable copy of the cell's state, built on the
simulation's thread and read by any display without locks."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import CellSpec
from engine.dpc.error import TaughtPose
from engine.dpc.settings import DpcSettings
from engine.geometry import xyzwpr_mmdeg_from_pose
from engine.session.live import WINDOW, LiveTrace
from engine.sim.cell import SimCell
from engine.sim.options import SimOptions
from engine.tracker.frame import TrackerFrame
from engine.tracker.visibility import TargetState


@dataclass(frozen=True)
class ModelView:
    """One target set: where its targets truly are and where the tracker measured them.

    Attributes:
        name: The model's name (``tool``, ``workpiece``, ...).
        points_B: (N, 3) the targets' true positions in World [m].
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
class Snapshot:
    """The session's state: the cell (truth and measurements), the operator's data, the loop.

    Poses are ``T_B_x`` in World B [m]; errors (x, y, z [m], w, p, r [rad]) in the user frame.
    """

    number: int  # increases with every snapshot published
    t: float  # simulation time [s]
    robot: str  # the cell's name
    robot_model: str
    seed: int
    options: SimOptions
    spec: CellSpec  # the cell as simulated (the options applied)
    joint_names: tuple[str, ...]  # the URDF joints in the order of ``q``
    T_B_root: NDArray[np.float64]  # the URDF root link in World
    q: NDArray[np.float64]  # URDF joint values the links truly take, pinocchio's order
    T_B_T: NDArray[np.float64]  # the true tool
    T_B_T_desired: NDArray[np.float64] | None  # the taught pose where the tracker puts it now
    T_B_W: NDArray[np.float64]  # the true workpiece
    T_B_U: NDArray[np.float64]  # the true user frame
    T_B_C: NDArray[np.float64]  # the tracker
    models: tuple[ModelView, ...]
    pendant_mmdeg: NDArray[np.float64]  # the controller's position in its UF/UT (mm, deg)
    error: NDArray[np.float64] | None  # the last frame's error to the selected taught pose
    busy: str | None  # what the cell is doing, if anything
    alarm: str | None  # the controller's alarm, if any
    taught: tuple[TaughtView, ...]
    selected: int | None  # index into ``taught`` of the pose cycles correct onto
    settings: DpcSettings
    algorithm: str  # the preset the settings came from (``custom`` once edited)
    insert: bool  # insert into the hole after a converged cycle
    user_frame: str  # how the cycles' user frame was obtained
    frames_report: dict[str, dict]  # the latest probing results by name (mm, deg)
    runs: tuple[dict, ...]  # summaries of the runs, oldest first
    last_run: dict | None  # the last run's report (``dpc run``'s fields, without its record)
    events: tuple[Event, ...]  # the most recent messages, oldest first
    progress: tuple[str, int, int] | None  # a long command's (what, done, of)
    metrology: dict  # repeatability and calibration results (`Metrology.record`)
    plots: Plots
    trail: NDArray[np.float64]  # (K, 3) the true TCP over the last seconds [m]


@dataclass(frozen=True)
class Operator:
    """What the operator has set up on the session, as a snapshot shows it."""

    seed: int
    options: SimOptions
    taught: tuple[tuple[str, TaughtPose], ...]
    selected: int | None
    settings: DpcSettings
    algorithm: str
    insert: bool
    user_frame: str
    frames_report: dict[str, dict]
    runs: tuple[dict, ...]
    last_run: dict | None
    events: tuple[Event, ...]
    progress: tuple[str, int, int] | None = None
    metrology: dict | None = None


def _models(cell: SimCell, T_B_T: NDArray[np.float64], frame: TrackerFrame | None) -> list:
    T_B_C = cell.tracker.T_B_C
    poses = cell.true_model_poses(T_B_T)
    models = []
    lost: str | None
    for m in cell.spec.models:
        T = poses[m.name]
        pts = m.points @ T[:3, :3].T + T[:3, 3]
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
    cell: SimCell,
    frame: TrackerFrame | None,
    error: NDArray[np.float64] | None,
    live: LiveTrace,
    busy: str | None,
    op: Operator,
) -> Snapshot:
    """The cell's state now (call on the thread that advances ``cell``)."""
    T_B_T = cell.true_tool_pose()
    T_B_C = cell.tracker.T_B_C
    desired = None
    if op.selected is not None and frame is not None:
        T_C_W = frame.pose("workpiece")
        if T_C_W is not None:
            desired = T_B_C @ T_C_W @ op.taught[op.selected][1].T_W_Tdes
    t_lo = cell.now - WINDOW
    tf, ef = live.frames.arrays(t_lo)
    te, ee = live.estimates.arrays(t_lo)
    _, trail = live.trail.arrays()
    alarm = cell.controller.alarm
    return Snapshot(
        number=number,
        t=cell.now,
        robot=cell.spec.path.stem,
        robot_model=cell.spec.robot_model,
        seed=op.seed,
        options=op.options,
        spec=cell.spec,
        joint_names=tuple(str(n) for n in cell.nominal.model.names[1:]),
        T_B_root=np.asarray(cell.nominal.T_B_root, dtype=np.float64),
        q=cell.true_joint_values(),
        T_B_T=T_B_T,
        T_B_T_desired=desired,
        T_B_W=cell.T_B_W.copy(),
        T_B_U=cell.T_B_U_true.copy(),
        T_B_C=T_B_C.copy(),
        models=tuple(_models(cell, T_B_T, frame)),
        pendant_mmdeg=xyzwpr_mmdeg_from_pose(cell.controller.current_pose()),
        error=None if error is None else error.copy(),
        busy=busy,
        alarm=None if alarm is None else str(alarm),
        taught=tuple(_taught_view(name, pose) for name, pose in op.taught),
        selected=op.selected,
        settings=op.settings,
        algorithm=op.algorithm,
        insert=op.insert,
        user_frame=op.user_frame,
        frames_report=op.frames_report,
        runs=op.runs,
        last_run=op.last_run,
        events=op.events,
        progress=op.progress,
        metrology=op.metrology or {},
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
