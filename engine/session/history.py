"""The runs of a session, kept with their records: what an operator looks back on and downloads."""

from __future__ import annotations

import io
import threading
import time
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from engine.dpc.records import TO_MM_DEG, run_files
from engine.dpc.settings import DpcSettings
from engine.errors import InputError


def _values(v: Any) -> tuple[float, ...] | None:
    return None if v is None else tuple(float(x) for x in v)


@dataclass(frozen=True)
class RunView:
    """One run as the operator reads it (mm, degrees, seconds), from its report.

    ``final_error_true`` and ``passed`` are None without a truth source (a real cell): the
    verdict then rests on the measurement alone (``converged`` with ``verdict_bound``).
    ``report`` is the whole report as ``run.json`` records it, read-only.
    """

    number: int
    started: str
    robot: str
    mode: str
    algorithm: str
    taught: str | None
    converged: bool
    reason: str
    time_to_tolerance_s: float | None
    corrections: int
    final_error_measured: tuple[float, ...]
    final_error_true: tuple[float, ...] | None
    verdict_bound: tuple[float, ...] | None
    verdict_basis: str | None
    trical_mm: tuple[float, ...] | None
    passed: bool | None
    safe_state: str | None
    cause: str | None
    frames_kept_out: Mapping[str, int]
    insertion: Mapping[str, Any] | None
    report: Mapping[str, Any]

    @classmethod
    def of(cls, number: int, started: str, r: dict) -> RunView:
        insertion = r.get("insertion")
        return cls(
            number=number,
            started=started,
            robot=r["robot"],
            mode=r["mode"],
            algorithm=r["algorithm"],
            taught=r.get("taught"),
            converged=bool(r["converged"]),
            reason=r["reason"],
            time_to_tolerance_s=r["time_to_tolerance_s"],
            corrections=int(r["corrections"]),
            final_error_measured=tuple(float(x) for x in r["final_error_measured"]),
            final_error_true=_values(r.get("final_error_true")),
            verdict_bound=_values(r.get("verdict_bound")),
            verdict_basis=r.get("verdict_basis"),
            trical_mm=_values(r.get("trical_mm")),
            passed=r.get("passed"),
            safe_state=r.get("safe_state"),
            cause=r.get("cause"),
            frames_kept_out=MappingProxyType(dict(r.get("frames_kept_out") or {})),
            insertion=None if insertion is None else MappingProxyType(dict(insertion)),
            report=MappingProxyType(r),
        )

    @property
    def true_pos_mm(self) -> float | None:
        """The largest true position error [mm], where a truth source gave it."""
        e = self.final_error_true
        return None if e is None else float(np.max(np.abs(e[:3])))

    @property
    def true_rot_deg(self) -> float | None:
        e = self.final_error_true
        return None if e is None else float(np.max(np.abs(e[3:])))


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

    def view(self) -> RunView:
        """The run as a display shows it (`RunView`)."""
        return RunView.of(self.number, self.started, self.report)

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
    true final error (the simulation's) is within the tolerance. Without a truth source
    (a real cell) there is no independent check: both are None."""
    tol = settings.tolerance * TO_MM_DEG
    trical = report["trical_mm"]
    if "final_error_true" not in report:
        return {"true_in_tolerance": None, "passed": None}
    return {
        "true_in_tolerance": bool(np.all(np.abs(report["final_error_true"]) <= tol)),
        "passed": bool(
            report["converged"]
            and trical is not None
            and np.all(np.abs(trical) <= settings.tolerance_pos * 1e3 + 1e-9)
        ),
    }
