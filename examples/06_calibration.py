"""06 — A static calibration scripted, and the calibrated model put in the controller.

Measure configurations the tracker sees (the RMS of 80 frames each), choose half of them by
observability, identify the 27 position-only parameters, validate on the rest, then let the
controller move with the calibrated model and see how close it gets to a point known in the
tracker's frame, against the nominal model.

Run: python examples/06_calibration.py [configurations]   (800 as the paper: about a minute)
"""

from __future__ import annotations

import sys

import numpy as np

from engine.geometry import invert_transform
from engine.sim.calibration import calibrate, measure_cell
from engine.sim.cell import SimCell
from engine.sim.comparison import open_loop_models, point_frame
from engine.sim.links import SimRobotLink


def main(configurations: int = 120, seed: int = 0) -> dict:
    cell = SimCell("lrmate200ic", seed=seed)
    measurement = measure_cell(cell, configurations, seed=seed)
    run = calibrate(cell, measurement, selected=configurations // 2)
    ident = run.identification

    # A pose known in the tracker's frame for the calibration's point (the centroid of the
    # tool's targets): where it truly is now, 30 mm to one side.
    link = SimRobotLink(cell)
    T_C_B, T_T_P = cell.tracker.T_C_B, point_frame(cell)
    target_C = T_C_B @ cell.true_tool_pose() @ T_T_P
    target_C[:3, 3] += [0.03, 0.0, 0.0]
    errors = {}
    for name, (model, T_F_P) in open_loop_models(cell, run).items():
        cell.controller.load_model(model.arm)  # its kinematics, and its World in C
        link.set_tool_frame(2, T_F_P)  # a tool frame at the point
        link.select_frames(0, 2)
        link.write_pr(5, invert_transform(model.T_C_B) @ target_C)
        link.move_pr(5, 0.1)
        while not link.motion_done():
            pass
        miss = (T_C_B @ cell.true_tool_pose() @ T_T_P)[:3, 3] - target_C[:3, 3]
        errors[name] = float(np.linalg.norm(miss) * 1e3)
    return {
        "measured": len(measurement),
        "rank": ident.rank,
        "sigma_mm": ident.sigma * 1e3,
        "held_out_before_mm": float(run.uncalibrated.measured.mean() * 1e3),
        "held_out_after_mm": float(run.calibrated.measured.mean() * 1e3),
        "open_loop_mm": errors,
    }


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 120
    for key, value in main(n).items():
        print(f"{key:>20}: {value}")
