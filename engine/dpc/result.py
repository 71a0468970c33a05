"""What a correction cycle reports."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray


@dataclass
class CycleRecord:
    """Time series of a cycle, one row per error estimate."""

    t: list[float] = field(default_factory=list)  # [s] since the start of the cycle
    error: list[NDArray[np.float64]] = field(default_factory=list)  # measured [m, rad] in U
    offset: list[NDArray[np.float64]] = field(default_factory=list)  # correction sent
    observed: dict[str, list[NDArray[np.float64]]] = field(default_factory=dict)  # e.g. truth

    def observe(self, values: dict[str, NDArray[np.float64]]) -> None:
        for name, value in values.items():
            self.observed.setdefault(name, []).append(np.asarray(value, dtype=np.float64))

    def arrays(self) -> dict[str, NDArray[np.float64]]:
        out = {
            "t": np.array(self.t),
            "error": np.array(self.error).reshape(-1, 6),
            "offset": np.array(self.offset).reshape(-1, 6),
        }
        for name, values in self.observed.items():
            out[name] = np.array(values)
        return out


@dataclass
class CycleResult:
    """The outcome of one correction cycle.

    Attributes:
        converged: Every axis inside its tolerance, held for the dwell.
        reason: ``converged``, or why not (timeout, diverged, model lost, alarm).
        time_to_tolerance: From the start of correcting to the first estimate inside the
            tolerance that then held [s]; None if never.
        corrections: Offsets (or PR moves) sent.
        final_error: The last measured error (x, y, z [m], w, p, r [rad]) in U.
        max_offset: Largest correction sent per axis.
        record: The time series.
        bound: The confidence bound the verdict rests on, per axis (k·σ, in the units of
            ``final_error``): "converged" means |error| + bound <= tolerance on every axis;
            None where the cycle has none (the paper's: its estimate itself inside).
        basis: What the verdict rests on, in words.
        safe_state: Where the cycle left the robot ("at rest", or held after a fault, naming
            any step of the safe end that failed).
        frames: Frames the runner's guards kept from the cycle, by why (stale, not live,
            invalid, frozen, outliers, jumps).
        envelope: The bound on the total correction, per axis (None before the first
            estimate).
        cause: The error that ended the cycle, if one did (type and message).
    """

    converged: bool
    reason: str
    time_to_tolerance: float | None
    corrections: int
    final_error: NDArray[np.float64]
    max_offset: NDArray[np.float64]
    record: CycleRecord
    bound: NDArray[np.float64] | None = None
    basis: str = ""
    safe_state: str = "at rest"
    frames: dict[str, int] = field(default_factory=dict)
    envelope: NDArray[np.float64] | None = None
    cause: str | None = None
