"""The paper's comparison of its correction cycles with a static calibration: the final true
error over one set of desired poses, open loop uncalibrated, open loop calibrated (the paper:
0.092 mm mean, 0.240 mm max) and with DPC (0.050 mm at most). See `engine.sim.comparison`."""

from __future__ import annotations

from engine.sim.comparison import POSES, compare

PAPER = {  # [mm]
    ("calibrated", "mean_mm"): 0.092,
    ("calibrated", "max_mm"): 0.240,
    ("dpc", "max_mm"): 0.050,
}


def reproduce_comparison(robot: str = "lrmate200ic", *, seed: int = 0, poses: int = POSES) -> dict:
    """Calibrate the simulated cell as the paper did, then compare the three on ``poses``."""
    result = compare(robot, seed=seed, poses=poses)
    rows = []
    for m in result["methods"]:
        for stat in ("mean_mm", "max_mm"):
            paper = PAPER.get((m["method"], stat))
            row: dict = {
                "quantity": f"{m['method']}: {stat[:-3]} true position error",
                "unit": "mm",
                "paper": paper,
                "sim": round(m[stat], 4),
            }
            if m["method"].startswith("dpc") and stat == "max_mm":
                row["within_paper_bound"] = bool(m[stat] <= 0.050)
            rows.append(row)
    return {"item": "comparison", "robot": robot, "seed": seed, "rows": rows, **result}
