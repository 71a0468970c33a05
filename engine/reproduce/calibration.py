"""The paper's static calibration (*Accuracy enhancement, Static calibration*) on the simulated
LR Mate 200iC: 800 configurations measured by the tracker (RMS of 80 frames each), 100 chosen
by observability (O1), the position residuals minimised, the other 700 validated against the
tracker: the paper reads 0.092 mm mean and 0.266 mm max after calibration.

The simulated arm carries what no kinematic model holds (the joints' sag under gravity, the
gears' transmission errors, the stops' scatter, the tracker's noise and systematic field), so
the comparison is with those switched on, as on the real robot. The same run also reports the
error against the simulation's truth and the fit with the J2, J3 compliances.
"""

from __future__ import annotations

from engine.calibration.chain import position_only
from engine.calibration.measure import FILTERS, MeasureSettings
from engine.errors import InputError
from engine.sim.calibration import CANDIDATES, SELECTED, calibrate, measure_cell
from engine.sim.cell import SimCell

PAPER_MEAN_MM = 0.092  # after calibration, 700 validation configurations
PAPER_MAX_MM = 0.266
BAND = 0.35  # the issue's ±35 %


def _row(quantity: str, paper: float | None, sim: float) -> dict:
    row: dict = {"quantity": quantity, "unit": "mm", "paper": paper, "sim": round(sim, 4)}
    if paper is not None:
        row["within_35pct"] = bool(abs(sim / paper - 1.0) <= BAND)
    return row


def reproduce_calibration(
    robot: str = "lrmate200ic",
    *,
    seed: int = 0,
    candidates: int = CANDIDATES,
    selected: int = SELECTED,
    filter: str = "rms",
) -> dict:
    """Measure, select, identify and validate as the paper did; figures in mm."""
    if filter not in FILTERS:
        raise InputError(f"filter {filter!r} unknown; allowed {', '.join(FILTERS)}")
    cell = SimCell(robot, seed=seed)
    measurement = measure_cell(cell, candidates, settings=MeasureSettings(filter=filter), seed=seed)
    kin = calibrate(cell, measurement, selected=selected, seed=seed)
    comp = calibrate(cell, measurement, selected=selected, free=position_only(compliance=True))
    rec = kin.as_record()
    rows = [
        _row("mean error after calibration", PAPER_MEAN_MM, kin.calibrated.measured.mean() * 1e3),
        _row("max error after calibration", PAPER_MAX_MM, kin.calibrated.measured.max() * 1e3),
    ]
    extra = [
        _row("mean error before calibration", None, kin.uncalibrated.measured.mean() * 1e3),
        _row("max error before calibration", None, kin.uncalibrated.measured.max() * 1e3),
        _row("mean error after, against the truth", None, kin.calibrated.truth.mean() * 1e3),
        _row("max error after, against the truth", None, kin.calibrated.truth.max() * 1e3),
        _row("mean error after, with c2 c3", None, comp.calibrated.measured.mean() * 1e3),
        _row("max error after, with c2 c3", None, comp.calibrated.measured.max() * 1e3),
    ]
    return {
        "item": "calibration",
        "robot": robot,
        "seed": seed,
        "filter": filter,
        "frames": MeasureSettings().frames,
        "rows": rows,
        "tcp": extra,
        "within_35pct": all(r["within_35pct"] for r in rows),
        "poses_measured": len(measurement),
        "poses_skipped": len(measurement.skipped),
        "calibration": rec,
        "with_compliance": {
            "sigma_mm": comp.identification.sigma * 1e3,
            "condition": comp.identification.condition,
            "calibrated": comp.calibrated.as_record(),
            "compliance": {
                k: v for k, v in comp.identification.estimates().items() if k.endswith(".c")
            },
        },
        "simulated_time_s": round(cell.now, 1),
    }
