"""02 — One correction cycle, step by step through the engine API.

A cell is built, the desired pose taught where the robot stands, the robot moved away by the
paper's Table 1 error, and a correction cycle with DPM brings it back (the project's cycle by
default, the paper's with ``paper``); the TriCal reads the ground truth.

Run: python examples/02_correction_cycle.py [best|paper]
"""

from __future__ import annotations

import sys

import numpy as np

from engine import SimCell, SimRobotLink, SimTrackerStream
from engine.dpc.cycles import CellFacts, run_cycle
from engine.dpc.error import teach
from engine.dpc.loop import wait_motion
from engine.dpc.settings import DEFAULT_ALGORITHM, preset
from engine.sim.experiment import displaced

MM, DEG = 1e-3, np.pi / 180


def main(seed: int = 1, algorithm: str = DEFAULT_ALGORITHM) -> dict:
    cell = SimCell("lrmate200ic", seed=seed)
    robot, tracker = SimRobotLink(cell), SimTrackerStream(cell)
    taught = teach(tracker)  # the tool-to-workpiece relation, 300 frames averaged
    cell.trical_zero()  # the dial indicators touch the tool at the desired pose

    error = np.array([10.5, 17.5, -5.5, -0.9, -0.6, -2.0]) * np.array([MM] * 3 + [DEG] * 3)
    robot.write_pr(1, displaced(robot.read_pose(), error))
    robot.move_pr(1, speed=0.1)
    wait_motion(robot, tracker.now)  # each poll takes the link's latency; 300 s at most

    settings = preset(cell.spec, algorithm, "dpm")  # the cell file's [dpc.<algorithm>]
    R_C_U = (cell.tracker.T_C_B @ cell.T_B_U_true)[:3, :3]  # the user frame, probed in C
    facts = CellFacts.of(cell.spec, algorithm)  # DPM limits, signals, servo, noise floor
    result = run_cycle(robot, tracker, taught, R_C_U, settings, facts)
    print(
        f"{result.reason} after {result.time_to_tolerance:.2f} s, {result.corrections} corrections"
    )
    print("TriCal [mm]:", np.round(cell.trical_read() * 1e3, 3))
    return {"converged": result.converged, "time": result.time_to_tolerance}


if __name__ == "__main__":
    main(algorithm=sys.argv[1] if len(sys.argv) > 1 else DEFAULT_ALGORITHM)
