"""Run records: every cycle's parameters and time series in a folder of its own, written so
that a crash never leaves a half-written run.

The folder is assembled under a hidden temporary name in the same directory and renamed into
place in one step (``os.replace`` of a directory is atomic on POSIX file systems); a reader
either finds the whole run or none of it.

Layout of ``<root>/<YYYYmmdd-HHMMSS>-<robot>-<mode>-<algorithm>-s<seed>/``:

- ``run.json``: the parameters and the result (one JSON object);
- ``series.csv``: one row per estimate: ``t_s`` then the named columns (mm and degrees).
"""

from __future__ import annotations

import csv
import io
import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from engine.errors import InputError

AXES = ("x_mm", "y_mm", "z_mm", "w_deg", "p_deg", "r_deg")
TO_MM_DEG = np.array([1e3] * 3 + [180 / np.pi] * 3)


def _columns(series: dict[str, NDArray[np.float64]]) -> tuple[list[str], NDArray[np.float64]]:
    t = np.asarray(series["t"], dtype=np.float64)
    names, cols = ["t_s"], [t[:, None]]
    for key, values in series.items():
        if key == "t":
            continue
        v = np.asarray(values, dtype=np.float64).reshape(len(t), -1)
        if v.shape[1] != 6:
            raise InputError(f"series {key!r} must have 6 columns, got {v.shape[1]}")
        names += [f"{key}_{a}" for a in AXES]
        cols.append(v * TO_MM_DEG)
    return names, np.hstack(cols)


def run_files(run: dict, series: dict[str, NDArray[np.float64]]) -> dict[str, str]:
    """A run's files by name: ``run.json`` (``run``) and ``series.csv`` (``series`` in mm and
    degrees, one column per axis) — what `write_run` writes and an HMI offers to download."""
    names, table = _columns(series)
    out = io.StringIO(newline="")
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(names)
    writer.writerows(np.round(table, 6).tolist())
    return {"run.json": json.dumps(run, indent=2) + "\n", "series.csv": out.getvalue()}


def write_run(root: str | Path, run: dict, series: dict[str, NDArray[np.float64]]) -> Path:
    """Write one run's folder atomically; returns its path.

    Args:
        root: Directory of the runs (created if needed).
        run: Parameters and result, JSON-serialisable (``robot``, ``mode``, ``algorithm``,
            ``seed`` name the folder).
        series: ``t`` [s] and arrays (N, 6) in SI: metres and radians.
    """
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    files = run_files(run, series)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    name = f"{stamp}-{run.get('robot')}-{run.get('mode')}-{run.get('algorithm')}-s{run.get('seed')}"
    tmp = Path(tempfile.mkdtemp(dir=root, prefix=".writing-"))
    try:
        for file, text in files.items():
            (tmp / file).write_text(text)
        final, k = root / name, 1
        while final.exists():
            k += 1
            final = root / f"{name}-{k}"
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final


def read_run(folder: str | Path) -> tuple[dict, dict[str, NDArray[np.float64]]]:
    """Read a run folder back: its parameters and its columns (as written: mm, degrees)."""
    folder = Path(folder)
    run = json.loads((folder / "run.json").read_text())
    with (folder / "series.csv").open() as f:
        rows = list(csv.reader(f))
    data = np.array(rows[1:], dtype=np.float64).reshape(-1, len(rows[0]))
    return run, {name: data[:, i] for i, name in enumerate(rows[0])}
