"""What a live session shows at one instant: an immutable copy of the cell's state, built on the
simulation's thread and read by any display without locks."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from engine.dpc.settings import DpcSettings
from engine.sim.options import SimOptions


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
    plots: Plots
    trail: NDArray[np.float64]  # (K, 3) the true TCP over the last seconds [m]
    extras: dict = field(default_factory=dict)
