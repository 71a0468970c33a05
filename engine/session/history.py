"""The runs of a session, kept with their records: what an operator looks back on and downloads."""

from __future__ import annotations

import io
import threading
import time
import zipfile
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.dpc.records import TO_MM_DEG, run_files
from engine.dpc.settings import DpcSettings
from engine.errors import InputError


@dataclass(frozen=True)
class RunEntry:
    """One run: its number in the session, when it started (UTC), its report and series.

    ``report`` has ``dpc run``'s fields (JSON); ``series`` the time series in SI (``t``
    [s], then (N, 6) arrays in m and rad).
    """

    number: int
    started: str
    report: dict
    series: dict[str, NDArray[np.float64]]

    def summary(self) -> dict:
        """The row a history table shows (mm, degrees, seconds)."""
        r = self.report
        true = np.abs(np.asarray(r["final_error_true"], dtype=np.float64))
        return {
            "number": self.number,
            "started": self.started,
            "mode": r["mode"],
            "algorithm": r["algorithm"],
            "converged": r["converged"],
            "reason": r["reason"],
            "time_to_tolerance_s": r["time_to_tolerance_s"],
            "true_pos_mm": float(true[:3].max()),
            "true_rot_deg": float(true[3:].max()),
            "passed": r.get("passed"),
        }

    def filename(self) -> str:
        stamp = self.started.replace("-", "").replace(":", "")
        return f"run{self.number:03d}-{stamp}-{self.report['robot']}-{self.report['mode']}.zip"

    def archive(self) -> bytes:
        """The run as a zip of its record folder (``run.json``, ``series.csv``)."""
        buf = io.BytesIO()
        folder = self.filename().removesuffix(".zip")
        with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
            for name, text in run_files(self.report, self.series).items():
                z.writestr(f"{folder}/{name}", text)
        return buf.getvalue()


class RunHistory:
    """The session's runs in order; safe to read from any thread while one is added."""

    def __init__(self) -> None:
        self._runs: list[RunEntry] = []
        self._lock = threading.Lock()

    def add(self, report: dict, series: dict[str, NDArray[np.float64]]) -> RunEntry:
        with self._lock:
            stamp = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
            entry = RunEntry(len(self._runs) + 1, stamp, report, series)
            self._runs.append(entry)
            return entry

    def __len__(self) -> int:
        with self._lock:
            return len(self._runs)

    def entries(self) -> tuple[RunEntry, ...]:
        with self._lock:
            return tuple(self._runs)

    def get(self, number: int) -> RunEntry:
        """The run numbered ``number`` (1 = the first)."""
        with self._lock:
            if isinstance(number, bool) or not isinstance(number, int):
                raise InputError(f"run number must be an integer, got {number!r}")
            if not 1 <= number <= len(self._runs):
                allowed = f"1..{len(self._runs)}" if self._runs else "none yet"
                raise InputError(f"no run {number}; runs recorded: {allowed}")
            return self._runs[number - 1]


def verdict(report: dict, settings: DpcSettings) -> dict:
    """What a session adds to a run's report: PASS (converged, and the TriCal, the cell's
    independent instrument, reading every axis within the position tolerance) and whether the
    true final error (the simulation's) is within the tolerance."""
    tol = settings.tolerance * TO_MM_DEG
    trical = report["trical_mm"]
    return {
        "true_in_tolerance": bool(np.all(np.abs(report["final_error_true"]) <= tol)),
        "passed": bool(
            report["converged"]
            and trical is not None
            and np.all(np.abs(trical) <= settings.tolerance_pos * 1e3 + 1e-9)
        ),
    }
