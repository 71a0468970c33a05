"""The paper's *Repeatability determination* on the simulated cells: 30 visits of one pose, the
TriCal zeroed at the first, equations 1–4 (the paper: 0.021 mm for the LR Mate 200iC, 0.08 mm
for the M-20iA); and beside it the ISO 9283 test of the five poses of the test cube, measured
by the tracker.
"""

from __future__ import annotations

from engine.sim.cell import SimCell
from engine.sim.repeatability import iso_test, paper_test

PAPER_RP_MM = {"lrmate200ic": 0.021, "m20ia": 0.08}
BAND = 0.25  # the issue's ±25 %


def reproduce_repeatability(
    robots: tuple[str, ...] = ("lrmate200ic", "m20ia"), *, seed: int = 0, iso: bool = True
) -> dict:
    """Both tests on each robot's cell (seeded); figures in mm and degrees."""
    rows, details = [], {}
    for robot in robots:
        cell = SimCell(robot, seed=seed)
        paper = paper_test(cell)
        rp = paper.result.rp * 1e3
        ref = PAPER_RP_MM.get(robot)
        row: dict = {
            "quantity": f"RP, 30 visits, TriCal ({robot})",
            "unit": "mm",
            "paper": ref,
            "sim": round(rp, 4),
        }
        if ref is not None:
            row["within_25pct"] = bool(abs(rp / ref - 1.0) <= BAND)
        rows.append(row)
        details[robot] = {"paper_test": paper.as_record()}
        if iso:
            details[robot]["iso9283"] = iso_test(cell).as_record()
    return {
        "item": "repeatability",
        "robot": ", ".join(robots),
        "seed": seed,
        "rows": rows,
        "within_25pct": all(r.get("within_25pct", True) for r in rows),
        "robots": details,
    }
