"""The paper's *C-Track data analysis*: noise of a fixed model, raw and after equation 5.

The paper took 100 frames of the tool model in a fixed configuration (its Figure 3, "the
position of a fixed model") and the RMS value of each block of 10 (Figure 4), and read the
peak-to-peak spread of each per axis of the tracker. The model's position is taken at the
centroid of its targets, where the C-Track software puts a model's frame; the same record at
the TCP, which is what the correction loop feeds back, is reported beside it. One record is a
random sample, so the experiment is repeated and the mean of each figure is reported with its
5–95 % range.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from engine.errors import TrackerError
from engine.filters import rms_value
from engine.geometry import xyzwpr_from_pose
from engine.sim.cell import SimCell
from engine.sim.links import SimTrackerStream

PAPER_RAW_MM = (0.060, 0.050, 0.120)  # peak-to-peak of 100 frames, X, Y, Z
PAPER_RMS_MM = (0.015, 0.020, 0.030)  # peak-to-peak of the 10 block RMS values
N_FRAMES = 100
BLOCK = 10
MAX_FRAMES = 20 * N_FRAMES  # give up on a model that is lost this long


def record(
    stream: SimTrackerStream, n: int, points_M: NDArray[np.float64], model: str = "tool"
) -> NDArray[np.float64]:
    """(n, K, 6) pose vectors X, Y, Z [m], W, P, R [rad] in C of the model frame moved to
    each of the K points ``points_M`` (model coordinates), from n frames where it is tracked.

    Raises:
        TrackerError: The model was lost for ``MAX_FRAMES`` frames (the reason is given).
    """
    rows = []
    for _ in range(MAX_FRAMES):
        frame = stream.next_frame()
        T = frame.pose(model)
        if T is None:
            continue
        v = np.tile(xyzwpr_from_pose(T), (len(points_M), 1))
        v[:, :3] = points_M @ T[:3, :3].T + T[:3, 3]
        rows.append(v)
        if len(rows) == n:
            return np.array(rows)
    raise TrackerError(
        f"model {model!r} tracked in {len(rows)} of {MAX_FRAMES} frames, "
        f"{n} needed: {frame.models[model].lost_reason}"
    )


def peak_to_peak(V: NDArray[np.float64]) -> NDArray[np.float64]:
    return V.max(axis=0) - V.min(axis=0)


def block_rms(V: NDArray[np.float64], block: int = BLOCK) -> NDArray[np.float64]:
    """Equation 5 on consecutive blocks: (len(V) // block, ...)."""
    return np.array([rms_value(V[i : i + block]) for i in range(0, len(V) - block + 1, block)])


def _row(quantity: str, unit: str, paper: float | None, data: NDArray[np.float64]) -> dict:
    return {
        "quantity": quantity,
        "unit": unit,
        "paper": paper,
        "sim": round(float(data.mean()), 4),
        "sim_p05": round(float(np.percentile(data, 5)), 4),
        "sim_p95": round(float(np.percentile(data, 95)), 4),
    }


def reproduce_noise(robot: str = "lrmate200ic", *, repeats: int = 100, seed: int = 0) -> dict:
    """Run the experiment ``repeats`` times (independent seeds) and compare with the paper."""
    raw, filt, tcp_raw, tcp_filt = [], [], [], []
    for k in range(repeats):
        cell = SimCell(robot, seed=seed + k)
        points = cell.spec.model("tool").points
        V = record(SimTrackerStream(cell), N_FRAMES, np.array([points.mean(axis=0), np.zeros(3)]))
        blocks = block_rms(V.reshape(N_FRAMES, -1)).reshape(-1, 2, 6)
        raw.append(peak_to_peak(V[:, 0, :3]))
        filt.append(peak_to_peak(blocks[:, 0, :3]))
        tcp_raw.append(peak_to_peak(V[:, 1]))
        tcp_filt.append(peak_to_peak(blocks[:, 1]))
    raw_mm, filt_mm = np.array(raw) * 1e3, np.array(filt) * 1e3
    rows = [
        _row(f"peak-to-peak, 100 frames, {'XYZ'[a]}", "mm", PAPER_RAW_MM[a], raw_mm[:, a])
        for a in range(3)
    ]
    rows += [
        _row(f"peak-to-peak, RMS of 10, {'XYZ'[a]}", "mm", PAPER_RMS_MM[a], filt_mm[:, a])
        for a in range(3)
    ]
    tr, tf = np.array(tcp_raw), np.array(tcp_filt)
    scale = np.array([1e3] * 3 + [np.degrees(1.0)] * 3)
    tcp = [
        _row(f"TCP, peak-to-peak, {label}, {axis}", unit, None, data[:, i] * scale[i])
        for label, data in (("100 frames", tr), ("RMS of 10", tf))
        for i, (axis, unit) in enumerate(zip("XYZWPR", ["mm"] * 3 + ["deg"] * 3, strict=True))
    ]
    return {
        "item": "noise",
        "robot": robot,
        "repeats": repeats,
        "seed": seed,
        "rows": rows,
        "tcp": tcp,
    }
