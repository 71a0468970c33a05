"""The simulation clock: as fast as possible, or paced to the wall clock, through one code path."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

from engine.errors import SimError


class SimClock:
    """Simulation time [s]. With ``realtime`` the clock never runs ahead of the wall clock
    (times ``speed``); without it, time jumps as fast as the simulation computes.
    """

    def __init__(
        self,
        *,
        realtime: bool = False,
        speed: float = 1.0,
        wall: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not speed > 0:
            raise SimError(f"clock speed must be > 0, got {speed}")
        self.realtime = realtime
        self.speed = speed
        self.now = 0.0
        self._wall = wall
        self._sleep = sleep
        self._wall0 = wall()
        self._sim0 = 0.0
        # Called with the new time at every advance (a live session publishes its state and
        # takes the operator's E-STOP here, on the simulation's own thread).
        self.on_advance: Callable[[float], None] | None = None

    def set_realtime(self, realtime: bool, speed: float = 1.0) -> None:
        """Switch pacing; the current instant becomes the new reference."""
        if not speed > 0:
            raise SimError(f"clock speed must be > 0, got {speed}")
        self.realtime, self.speed = realtime, speed
        self._wall0, self._sim0 = self._wall(), self.now

    def pace(self, t: float) -> None:
        """When paced, wait until the wall clock reaches simulation time ``t``."""
        if self.realtime:
            delay = self._wall0 + (t - self._sim0) / self.speed - self._wall()
            if delay > 0:
                self._sleep(delay)

    def advance_to(self, t: float) -> None:
        """Move the clock to ``t`` (never backwards), waiting for the wall clock if paced."""
        if not math.isfinite(t):
            raise SimError(f"simulation time must be finite, got {t}")
        if t < self.now:
            return
        self.pace(t)
        self.now = t
        if self.on_advance is not None:
            self.on_advance(t)
