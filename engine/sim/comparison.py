"""The paper's comparison (Table 1's closing lines): how close the tool gets to a set of desired
poses open loop with the nominal model, open loop with the calibrated model in the controller,
and with a correction cycle (DPC); the true error at the end of each, from the simulation.

Each desired pose lies around the cell's working pose (the pin above the hole: ±40 mm, up to
40 mm higher, ±3°) and is known in the tracker's frame, as a CAD pose of the workpiece would be.

- Open loop, the controller is sent there through the base frame its model was registered with
  (the nominal model: the rigid fit of its points to the calibration's measurements; the
  calibrated model: its own), with a tool frame at the calibration's point (the centroid of
  the tool's targets) in UT1's rotation as taught: the nominal one where UT1 as taught puts
  the point, the calibrated one where the calibration does. The error is the point's: what a
  position-only calibration knows and what the paper's validation measured.
- For DPC, the pose is taught where the operator put the tool (jogged to 0.02 mm of it), the
  cycle corrects from the nominal model's open-loop position (the paper's cycles need no
  calibration) in the true user frame, and the TCP's error is read against the desired pose
  and, as the paper's TriCal reads it, against the pose taught.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.calibration.export import ControllerModel, controller_model
from engine.calibration.identify import closed_form_start
from engine.calibration.plan import measured_point
from engine.dpc.loop import StopRequest, move_pr_and_wait
from engine.geometry import invert_transform, make_transform, pose_error
from engine.geometry.transforms import exp_so3
from engine.sim.calibration import CalibrationRun, calibrate, measure_cell
from engine.sim.cell import SimCell
from engine.sim.experiment import Experiment, resolved_settings
from engine.sim.task import hole_approach_pose, jog_to

Array = NDArray[np.float64]

POSES = 20
SPREAD = 0.040  # [m] of the desired poses about the working pose (x, y; z upwards only)
TILT = np.radians(3.0)  # [rad]
SPEED = 0.1  # [m/s] of the open-loop moves
JOG = 0.02e-3  # [m] the operator's jogging to the desired pose before teaching it
UF_WORLD, UT_NOMINAL, UT_CALIBRATED = 0, 2, 3


def desired_poses(exp: Experiment, n: int, rng: np.random.Generator) -> Array:
    """(n, 4, 4) true ``T_B_T`` around the working pose."""
    T0 = hole_approach_pose(exp.cell)
    out = []
    for _ in range(n):
        d = rng.uniform(-SPREAD, SPREAD, 3)
        d[2] = rng.uniform(0.0, SPREAD)
        R = exp_so3(rng.uniform(-TILT, TILT, 3))
        out.append(make_transform(R @ T0[:3, :3], T0[:3, 3] + d))
    return np.array(out)


@dataclass(frozen=True)
class Method:
    """Errors of one way of getting there, per pose: position [m] and rotation [rad]."""

    name: str
    position: Array
    rotation: Array

    def as_record(self) -> dict:
        return {
            "method": self.name,
            "mean_mm": float(self.position.mean() * 1e3),
            "max_mm": float(self.position.max() * 1e3),
            "max_deg": float(np.degrees(self.rotation.max())),
        }


def _errors(exp: Experiment, T_B_T: Array, T_T_P: Array | None = None) -> tuple[float, float]:
    """Position [m] and largest rotation [rad] error of the true tool (of its frame ``T_T_P``,
    if given) against the desired ``T_B_T``."""
    cell = exp.cell
    P = np.eye(4) if T_T_P is None else T_T_P
    e = pose_error(cell.true_tool_pose() @ P, T_B_T @ P, cell.T_B_U_true[:3, :3])
    return float(np.linalg.norm(e[:3])), float(np.abs(e[3:]).max())


def _open_loop(exp: Experiment, model: ControllerModel, utool: int, T_C_T: Array) -> None:
    """Send the controller (with ``model``, tool frame ``utool``) to the pose ``T_C_T``
    through its base frame."""
    exp.cell.controller.load_model(model.arm)
    exp.link.select_frames(UF_WORLD, utool)
    move_pr_and_wait(exp.link, exp.stream, 5, invert_transform(model.T_C_B) @ T_C_T, SPEED)


def open_loop_models(
    cell: SimCell, run: CalibrationRun
) -> dict[str, tuple[ControllerModel, Array]]:
    """The two models a controller can move with, each with a tool frame ``T_F_P`` at the
    calibration's point in UT1's rotation as taught: the nominal arm (its base fitted to the
    calibration's measurements) with the point where UT1 as taught puts it; the calibrated arm
    with the point where the calibration puts it."""
    T_C_B = closed_form_start(run.nominal, run.poses).chain.T_ref_1 @ invert_transform(
        run.nominal.T_B_1
    )
    T_F_P = cell.controller.utools[1] @ point_frame(cell)  # the point as UT1 puts it
    nominal = ControllerModel(cell.nominal, T_C_B, T_F_P[:3, 3])
    calibrated = controller_model(cell.nominal, run.nominal, run.identification.model)
    return {
        "nominal": (nominal, T_F_P),
        "calibrated": (calibrated, calibrated.tool_frame(T_F_P, np.zeros(3))),
    }


def point_frame(cell: SimCell) -> Array:
    """``T_T_P``: the calibration's point (the centroid of the tool's targets) in T, with T's
    rotation."""
    return make_transform(np.eye(3), measured_point(cell.spec)[0])


def compare(
    robot: str = "lrmate200ic",
    *,
    seed: int = 0,
    poses: int = POSES,
    candidates: int = 800,
    selected: int = 100,
    run: CalibrationRun | None = None,
    progress: Callable[[int, int], None] | None = None,
    stop: StopRequest | None = None,
) -> dict:
    """Calibrate the cell (or use ``run``), then reach each desired pose the three ways."""
    exp = Experiment(robot, seed=seed)
    cell, link = exp.cell, exp.link
    if run is None:
        measurement = measure_cell(cell, candidates, seed=seed)
        run = calibrate(cell, measurement, selected=selected, seed=seed)
    nominal_arm = cell.nominal
    models = open_loop_models(cell, run)
    for utool, (_, T_F_T) in zip((UT_NOMINAL, UT_CALIBRATED), models.values(), strict=True):
        link.set_tool_frame(utool, T_F_T)
    nominal, calibrated = models["nominal"][0], models["calibrated"][0]
    settings, facts = resolved_settings(cell.spec, "dpm", "paper", None)
    targets = desired_poses(exp, poses, np.random.default_rng([seed, 5]))
    T_C_B = cell.tracker.T_C_B
    errs: dict[str, list[tuple[float, float]]] = {
        "uncalibrated": [],
        "calibrated": [],
        "dpc": [],
        "dpc, against the pose taught": [],
    }
    T_T_P = point_frame(cell)
    converged = 0
    for k, T_B_Td in enumerate(targets):
        if stop is not None and stop.is_set():
            break
        cell.controller.load_model(nominal_arm)
        link.select_frames(1, 1)
        jog_to(cell, link, T_B_Td, accuracy=JOG)  # the operator puts the tool there ...
        exp.teach()  # ... and teaches it for DPC
        T_C_Pd = T_C_B @ T_B_Td @ T_T_P  # the point where the desired pose puts it
        _open_loop(exp, calibrated, UT_CALIBRATED, T_C_Pd)
        errs["calibrated"].append(_errors(exp, T_B_Td, T_T_P))
        _open_loop(exp, nominal, UT_NOMINAL, T_C_Pd)
        errs["uncalibrated"].append(_errors(exp, T_B_Td, T_T_P))
        cell.controller.load_model(nominal_arm)
        link.select_frames(1, 1)
        result = exp.correct(settings, facts)
        converged += bool(result.converged)
        errs["dpc"].append(_errors(exp, T_B_Td))
        e = exp.true_error()  # against the taught pose, as the paper's TriCal reads it
        errs["dpc, against the pose taught"].append(
            (float(np.linalg.norm(e[:3])), float(np.abs(e[3:]).max()))
        )
        if progress is not None:
            progress(k + 1, poses)
    methods = [
        Method(name, np.array([e[0] for e in v]), np.array([e[1] for e in v]))
        for name, v in errs.items()
    ]
    return {
        "poses": len(errs["dpc"]),
        "dpc_converged": converged,
        "methods": [m.as_record() for m in methods],
        "calibration": {
            "held_out_mean_mm": float(run.calibrated.measured.mean() * 1e3),
            "held_out_max_mm": float(run.calibrated.measured.max() * 1e3),
        },
    }
