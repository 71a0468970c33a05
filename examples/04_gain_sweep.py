"""04 — The paper's gain, swept: how its response time and its accuracy trade.

The paper does not give its gain; the cell files take the one that reproduces the paper's
reported times. This runs the paper's algorithm (DPC with DPM) at several proportional gains,
from the paper's own initial error (Table 1 or 3) and from random errors of that size, and
prints the median time and how often the true final error was inside the tolerance. It is
what the sweeps quoted in the cell files and in BENCHMARKS.md come from.

Run: python examples/04_gain_sweep.py [lrmate200ic|m20ia]   (a few minutes at full size)
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np

from engine.bench.dpc import ROBOTS, TOLERANCE, initial_error
from engine.cell.description import load_cell
from engine.control import PidGains
from engine.dpc.settings import preset
from engine.sim.experiment import run_experiment


def main(
    robot: str = "lrmate200ic",
    kps: tuple[float, ...] = (0.5, 0.6, 0.75, 0.8, 0.85, 0.9, 1.0),
    runs: int = 20,
    trials: int = 40,
) -> dict:
    base = preset(load_cell(robot), "paper", "dpm")
    rows = []
    for kp in kps:
        settings = replace(base, gains=PidGains(kp=kp))
        table = [
            run_experiment(robot, initial_error_mmdeg=ROBOTS[robot], seed=k, settings=settings)
            for k in range(runs)
        ]
        drawn = []
        for k in range(trials):
            e0 = initial_error(ROBOTS[robot], np.random.default_rng([k, 17]))
            drawn.append(
                run_experiment(
                    robot, initial_error_mmdeg=e0, seed=k, robot_seed=1000 + k, settings=settings
                )
            )

        def median(results: list[dict]) -> float:
            times = [r["time_to_tolerance_s"] for r in results if r["converged"]]
            return float(np.median(times)) if times else float("nan")

        inside = np.mean(
            [r["converged"] and np.all(np.abs(r["final_error_true"]) <= TOLERANCE) for r in drawn]
        )
        rows.append(
            {"kp": kp, "table_s": median(table), "drawn_s": median(drawn), "success": inside}
        )
        print(
            f"Kp {kp:4.2f}: paper's error {rows[-1]['table_s']:.2f} s; random errors "
            f"{rows[-1]['drawn_s']:.2f} s, {100 * inside:.0f} % truly inside"
        )
    return {"robot": robot, "rows": rows}


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "lrmate200ic")
