"""The DPM channel (Dynamic Path Modification, option R739) of the simulated controller.

The PC writes an incremental offset (X, Y, Z [m], W, P, R [rad], in the user frame) into the
schedule's ``$INI_OFS``; the controller consumes it over the next interpolation periods, never
more than *max offset per interpolation period* on an axis in one period, keeps the sum within
*max offset per path*, and resets ``$INI_OFS`` to zero when it is consumed. A new offset
written before that is refused, as the paper requires ("make sure the corrections are executed
by the robot before sending a new correction command").
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from engine.cell.description import DpmLimits
from engine.errors import DpmRefused


class DpmChannel:
    """One DPM schedule with orientation control enabled."""

    def __init__(self, limits: DpmLimits) -> None:
        self.limits = limits
        self.per_itp = limits.per_itp
        self.per_path = limits.per_path
        self.enabled = False
        self.pending = np.zeros(6)  # $INI_OFS not yet consumed
        self._busy = False  # pending is non-zero (a flag: checked every period)
        self.total = np.zeros(6)  # offset applied on this path so far
        self.clamped = False  # an offset was cut at the per-path limit

    def enable(self) -> None:
        """Start tracking (``Track DPM[n]``): the path's total offset starts at zero."""
        self.enabled = True
        self.pending[:] = 0.0
        self._busy = False
        self.total[:] = 0.0
        self.clamped = False

    def disable(self) -> NDArray[np.float64]:
        """End tracking (``Track End``); returns the total offset applied on this path."""
        self.enabled = False
        self.pending[:] = 0.0
        self._busy = False
        total = self.total.copy()
        self.total[:] = 0.0
        return total

    @property
    def consumed(self) -> bool:
        """True when ``$INI_OFS`` reads zero again (the last offset was applied)."""
        return not self._busy

    def write(self, offset: ArrayLike) -> None:
        """Write an incremental offset.

        Raises:
            DpmRefused: DPM is not enabled, the previous offset is not consumed yet, or the
                offset is not six finite numbers.
        """
        try:
            d = np.asarray(offset, dtype=np.float64)
        except (TypeError, ValueError):
            d = np.full(1, np.nan)
        if d.shape != (6,) or not np.isfinite(d).all():
            raise DpmRefused(
                f"DPM offset must be 6 finite numbers (x, y, z, w, p, r), got {offset!r}"
            )
        if not self.enabled:
            raise DpmRefused("DPM offset refused: tracking is not enabled (no Track DPM active)")
        if not self.consumed:
            raise DpmRefused(
                "DPM offset refused: the previous offset is not consumed yet "
                f"({self.pending.tolist()} remaining)"
            )
        # Never beyond the per-path limit: cut what would exceed it.
        room_hi = self.per_path - self.total
        room_lo = -self.per_path - self.total
        cut = np.clip(d, room_lo, room_hi)
        self.clamped |= bool((cut != d).any())
        self.pending = cut
        self._busy = bool(cut.any())

    def set_channel(self, c: int, value: float) -> None:
        """``$INI_OFS`` of channel ``c`` (0..5: x, y, z [m], w, p, r [rad]) written, as a PC
        writes the system variable (SNPX, KAREL): the channel's pending offset becomes
        ``value`` (not added: the variable is overwritten), cut at the per-path limit. Written
        while tracking is off, it is dropped when tracking starts (`enable`)."""
        room_hi = self.per_path[c] - self.total[c]
        room_lo = -self.per_path[c] - self.total[c]
        cut = min(max(float(value), room_lo), room_hi)
        self.clamped |= cut != value
        pending = self.pending.copy()
        pending[c] = cut
        self.pending = pending
        self._busy = any(pending.tolist())

    def give_back(self, part: NDArray[np.float64]) -> None:
        """Return part of the last consumed step to ``$INI_OFS`` (the controller could not
        apply it in this period: a joint would exceed its speed)."""
        self.pending = self.pending + part
        self.total = self.total - part
        self._busy = bool(self.pending.any())

    def consume(self) -> NDArray[np.float64] | None:
        """Apply one interpolation period's share; returns it, or None when nothing is pending."""
        if not self.enabled or not self._busy:
            return None
        # np.clip, written as its two ufuncs: clip's Python wrapper costs more than both.
        step = np.minimum(np.maximum(self.pending, -self.per_itp), self.per_itp)
        pending = self.pending - step
        pending[np.abs(pending) < 1e-15] = 0.0
        self.pending = pending
        self._busy = any(pending.tolist())  # floats: ndarray.any's wrapper costs more
        self.total = self.total + step
        return step
