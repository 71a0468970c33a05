"""The paper's *C-Track data analysis*: noise of a fixed model, raw and after equation 5.

The paper took 100 frames of the tool model in a fixed configuration (its Figure 3) and the
RMS value of each block of 10 (Figure 4), and read the peak-to-peak spread of each. One such
record is a random sample, so the simulation repeats the experiment and reports the mean of
each figure with its 5–95 % range.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from engine.filters import rms_value
from engine.geometry import xyzwpr_from_pose
from engine.sim.cell import SimCell
from engine.sim.links import SimTrackerStream

PAPER_RAW_MM = (0.060, 0.050, 0.120)  # peak-to-peak of 100 frames, X, Y, Z
PAPER_RMS_MM = (0.015, 0.020, 0.030)  # peak-to-peak of the 10 block RMS values
N_FRAMES = 100
BLOCK = 10


def record(
    stream: SimTrackerStream, n: int, origin_M: NDArray[np.float64], model: str = "tool"
) -> NDArray[np.float64]:
    """(n, 6) pose vectors X, Y, Z [m], W, P, R [rad] in C of a model frame placed at
    ``origin_M`` (model coordinates), one per frame in which the model is tracked."""
    rows = []
    while len(rows) < n:
        T = stream.next_frame().pose(model)
        if T is not None:
            v = xyzwpr_from_pose(T)
            v[:3] = T[:3, :3] @ origin_M + T[:3, 3]
            rows.append(v)
    return np.array(rows)


def peak_to_peak(V: NDArray[np.float64]) -> NDArray[np.float64]:
    return V.max(axis=0) - V.min(axis=0)


def block_rms(V: NDArray[np.float64], block: int = BLOCK) -> NDArray[np.float64]:
    """Equation 5 on consecutive blocks: (len(V) // block, 6)."""
    return np.array([rms_value(V[i : i + block]) for i in range(0, len(V) - block + 1, block)])


def reproduce_noise(robot: str = "lrmate200ic", *, repeats: int = 100, seed: int = 0) -> dict:
    """Run the experiment ``repeats`` times (independent seeds) and compare with the paper."""
    raw, filt = [], []
    for k in range(repeats):
        cell = SimCell(robot, seed=seed + k)
        stream = SimTrackerStream(cell)
        # The C-Track assigns a model's frame at the centroid of its targets.
        V = record(stream, N_FRAMES, cell.spec.model("tool").points.mean(axis=0))
        raw.append(peak_to_peak(V[:, :3]))
        filt.append(peak_to_peak(block_rms(V)[:, :3]))
    raw_mm, filt_mm = np.array(raw) * 1e3, np.array(filt) * 1e3
    rows = []
    for label, data, paper in (
        ("peak-to-peak, 100 frames", raw_mm, PAPER_RAW_MM),
        ("peak-to-peak, RMS of 10", filt_mm, PAPER_RMS_MM),
    ):
        for axis in range(3):
            col = data[:, axis]
            rows.append(
                {
                    "quantity": f"{label}, {'XYZ'[axis]}",
                    "unit": "mm",
                    "paper": paper[axis],
                    "sim": round(float(col.mean()), 4),
                    "sim_p05": round(float(np.percentile(col, 5)), 4),
                    "sim_p95": round(float(np.percentile(col, 95)), 4),
                }
            )
    return {"item": "noise", "robot": robot, "repeats": repeats, "seed": seed, "rows": rows}
