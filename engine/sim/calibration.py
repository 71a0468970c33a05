"""The paper's static calibration on the simulated cell: plan and measure the configurations
with the tracker, choose the poses by observability, identify, validate on the others, and
compare with the truth that only the simulation knows.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.calibration.chain import ChainGeometry, FreeSet, chain_geometry, position_only
from engine.calibration.identify import (
    Calibrated,
    Identification,
    PoseSet,
    closed_form_start,
    select_and_identify,
)
from engine.calibration.measure import Measurement, MeasureSettings, measure_poses
from engine.calibration.observability import (
    Observability,
    observability,
)
from engine.calibration.plan import measured_point, plan_configurations
from engine.calibration.study import gravity_arm
from engine.dpc.loop import StopRequest, wait_until
from engine.errors import CalibrationError
from engine.sim.cell import SimCell
from engine.sim.links import SimRobotLink, SimTrackerStream

Array = NDArray[np.float64]

HOME_REGISTER = 21
CANDIDATES = 800  # the paper's configurations ...
SELECTED = 100  # ... and those chosen by observability; the rest validate
HISTOGRAM_BIN = 0.02e-3  # [m] 0.02 mm bins, as fine as the paper's Figure 6 reads


def measure_cell(
    cell: SimCell,
    n: int = CANDIDATES,
    *,
    settings: MeasureSettings | None = None,
    seed: int = 0,
    into: Measurement | None = None,
    progress: Callable[[int, int], None] | None = None,
    stop: StopRequest | None = None,
    first: int = 0,
) -> Measurement:
    """Plan ``n`` configurations the tracker sees and measure them on the cell (from the
    plan's index ``first``), with the simulation's true point recorded beside each."""
    plan = plan_configurations(cell.spec, cell.nominal, n, np.random.default_rng(seed))
    p_M, _ = measured_point(cell.spec)
    p_h = np.append(p_M, 1.0)
    T_C_B = cell.tracker.T_C_B

    def truth() -> Array:
        return np.asarray((T_C_B @ cell.true_tool_pose() @ p_h)[:3])

    link, stream = SimRobotLink(cell), SimTrackerStream(cell)
    try:
        return measure_poses(
            link,
            stream,
            plan.joints,
            p_M,
            settings,
            into=into,
            progress=progress,
            stop=stop,
            truth=truth,
            first=first,
        )
    finally:  # the program ends at home, as the cell's programs start there
        if link.alarm() is None:
            link.write_pr_joints(HOME_REGISTER, cell.spec.home_joints)
            link.move_pr_joint(HOME_REGISTER, 0.5)
            wait_until(stream, link.motion_done)


@dataclass(frozen=True)
class Validation:
    """Errors of a model on the held-out poses [m]: against the measurement (what a real
    cell sees) and against the truth (simulation)."""

    measured: Array
    truth: Array

    def as_record(self) -> dict:
        def stats(e: Array) -> dict:
            return {"mean_mm": float(e.mean() * 1e3), "max_mm": float(e.max() * 1e3)}

        return {"against_measurement": stats(self.measured), "against_truth": stats(self.truth)}


@dataclass(frozen=True)
class CalibrationRun:
    """Everything of one calibration."""

    nominal: ChainGeometry
    poses: PoseSet
    truth: Array  # (m, 3) true points (simulation)
    selected: tuple[int, ...]
    held_out: NDArray[np.intp]
    o1_curve: Array
    o1_random: float
    observability_selected: Observability
    observability_all: Observability
    identification: Identification
    calibrated: Validation
    uncalibrated: Validation

    def histogram(self, against: str = "measured") -> tuple[Array, Array]:
        """Counts and bin edges [m] of the held-out errors after calibration (Figure 6)."""
        e = self.calibrated.measured if against == "measured" else self.calibrated.truth
        edges = np.arange(0.0, e.max() + HISTOGRAM_BIN, HISTOGRAM_BIN)
        counts, edges = np.histogram(e, bins=edges)
        return counts, edges

    def as_record(self) -> dict:
        ident = self.identification
        counts, edges = self.histogram()
        return {
            "poses_measured": len(self.poses),
            "poses_identified": len(self.selected),
            "poses_validated": len(self.held_out),
            "model": ident.free.name,
            "parameters": len(ident.free),
            "rank": ident.rank,
            "condition": ident.condition,
            "sigma_mm": ident.sigma * 1e3,
            "observability_selected": self.observability_selected.as_record(),
            "observability_all": self.observability_all.as_record(),
            "o1_random": self.o1_random,
            "o1_curve": [round(float(v), 6) for v in self.o1_curve],
            "uncalibrated": self.uncalibrated.as_record(),
            "calibrated": self.calibrated.as_record(),
            "histogram_mm": {
                "edges": [round(float(v) * 1e3, 4) for v in edges],
                "counts": [int(c) for c in counts],
            },
            "estimates": {
                name: {"value": v, "std_error": s} for name, (v, s) in ident.estimates().items()
            },
            "identify_s": ident.seconds,
        }


def pose_set(cell: SimCell, measurement: Measurement) -> PoseSet:
    """The measured poses with their gravity torques (nominal arm with the payload)."""
    q = measurement.q
    loaded = gravity_arm(cell.spec, cell.nominal)
    tau = np.array([loaded.gravity(qi) for qi in q]).reshape(-1, 6)
    return PoseSet(q, tau, measurement.point_array())


def calibrate(
    cell: SimCell,
    measurement: Measurement,
    *,
    selected: int = SELECTED,
    free: FreeSet | None = None,
    seed: int = 0,
) -> CalibrationRun:
    """Choose ``selected`` of the measured poses by D-optimality (O1), identify ``free``
    (default: the 27 position-only parameters), validate on the others.

    Raises:
        CalibrationError: Too few poses measured to select from and validate on.
    """
    m = len(measurement)
    if m <= selected:
        raise CalibrationError(
            f"{m} poses measured; more than the {selected} to identify are needed, the rest "
            "validate"
        )
    free = free if free is not None else position_only()
    _, p_F = measured_point(cell.spec)
    nominal = chain_geometry(cell.nominal, p_F)
    poses = pose_set(cell, measurement)
    fit = select_and_identify(nominal, poses, selected, free, np.random.default_rng(seed))
    ident, sel, held, Js = fit.identification, fit.selection, fit.held_out, fit.jacobians
    truth = measurement.truth_array()
    held_poses = poses.subset(held)

    def validation(model: Calibrated) -> Validation:
        return Validation(model.errors(held_poses), model.errors(held_poses, truth[held]))

    # Uncalibrated: the nominal model with its base fitted to the same identification poses.
    uncal = closed_form_start(nominal, poses.subset(sel.indices))
    return CalibrationRun(
        nominal=nominal,
        poses=poses,
        truth=truth,
        selected=sel.indices,
        held_out=held,
        o1_curve=sel.o1_curve,
        o1_random=fit.o1_random,
        observability_selected=observability(Js[list(sel.indices)]),
        observability_all=observability(Js),
        identification=ident,
        calibrated=validation(ident.model),
        uncalibrated=validation(uncal),
    )
