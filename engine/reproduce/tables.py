"""The paper's Tables 1 and 3: time to tolerance of its algorithm on the simulated cell.

Table 1 (LR Mate 200iC, initial error 10.5, 17.5, −5.5 mm, −0.9, −0.6, −2.0°): 2.3 s with DPM,
3.9 s without. Table 3 (M-20iA, 7.5, 17.5, −28.0 mm, 6.0, 8.0, −2.5°): 3.6 s with DPM. Each
figure of the paper is one run; the simulation reports the median over seeded runs (robot
stop errors and tracker noise drawn anew) with its 5–95 % range.
"""

from __future__ import annotations

import numpy as np

from engine.sim.experiment import run_experiment

TABLE_1 = (10.5, 17.5, -5.5, -0.9, -0.6, -2.0)  # mm, deg
TABLE_3 = (7.5, 17.5, -28.0, 6.0, 8.0, -2.5)
ITEMS = {
    "table1": ("lrmate200ic", TABLE_1, (("dpm", 2.3), ("pr", 3.9))),
    "table3": ("m20ia", TABLE_3, (("dpm", 3.6),)),
}
MODE_WORDS = {"dpm": "DPC with DPM", "pr": "DPC without DPM"}


def reproduce_table(item: str, *, runs: int = 20, seed: int = 0) -> dict:
    """Run the paper's algorithm ``runs`` times per mode and compare with the paper."""
    robot, e0, modes = ITEMS[item]
    rows = []
    for mode, paper in modes:
        results = [
            run_experiment(
                robot, mode=mode, algorithm="paper", initial_error_mmdeg=e0, seed=seed + k
            )
            for k in range(runs)
        ]
        times = np.array([r["time_to_tolerance_s"] for r in results if r["converged"]])
        rows.append(
            {
                "quantity": f"response time, {MODE_WORDS[mode]}",
                "unit": "s",
                "paper": paper,
                "sim": round(float(np.median(times)), 3) if len(times) else None,
                "sim_p05": round(float(np.percentile(times, 5)), 3) if len(times) else None,
                "sim_p95": round(float(np.percentile(times, 95)), 3) if len(times) else None,
                "converged": f"{len(times)}/{runs}",
                "true_error_in_tolerance": f"{sum(_in_tol(r) for r in results)}/{runs}",
            }
        )
    return {
        "item": item,
        "robot": robot,
        "initial_error": list(e0),
        "runs": runs,
        "seed": seed,
        "rows": rows,
    }


def _in_tol(result: dict) -> bool:
    e = np.abs(result["final_error_true"])
    return bool(np.all(e[:3] <= 0.050) and np.all(e[3:] <= 0.050))
