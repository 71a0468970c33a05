"""The faults one run injects, when, and the watchdog that ends a run that never ends.

Every fault has a start on the stream's clock (`TrackerStream.now`, the PC's clock frames are
stamped on) and, where it lasts, a duration [s] (``math.inf``: for good). A `FaultSchedule`
holds one run's faults for both wrappers (`FaultyLink`, `FaultyStream`): it reads the clock,
fires the events that are due and checks the watchdog at every call either wrapper forwards.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from engine.errors import InputError
from engine.tracker.frame import TrackerFrame


class Hang(BaseException):
    """A run went past its deadline: the loop under test never ended.

    A `BaseException`, not an `engine.errors.DpcError`: no cycle's ``except Exception`` may
    swallow it, so the run ends here and the bench counts a hang and goes on.
    """


@dataclass(frozen=True, eq=False)
class Fault:
    """A fault's window on the stream's clock: from ``start`` for ``duration`` [s]."""

    start: float
    duration: float = 0.0

    def __post_init__(self) -> None:
        if not math.isfinite(self.start) or not self.duration >= 0:
            raise InputError(
                f"{type(self).__name__}: start {self.start!r} s must be finite and duration "
                f"{self.duration!r} s >= 0 (inf: for good)"
            )

    def active(self, t: float) -> bool:
        """Whether ``t`` [s] is inside the window."""
        return self.start <= t < self.start + self.duration

    def describe(self, t0: float = 0.0) -> str:
        """The fault for a reader, its start from ``t0`` [s]."""
        parts = [f"+{self.start - t0:.2f} s"] + (
            [f"for {self.duration:g} s"] if self.duration else []
        )
        for f in fields(self)[2:]:
            value = getattr(self, f.name)
            if isinstance(value, np.ndarray):
                value = np.round(value, 5).tolist()
            if not callable(value):
                parts.append(f"{f.name}={value}")
        return f"{type(self).__name__}({', '.join(parts)})"


# -- the link's faults ----------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Stall(Fault):
    """The first call at or after ``start`` is held ``seconds``: before it reaches the
    controller, or (``after``) after, before its reply comes back (a PC stall, a late reply)."""

    seconds: float = 2.0
    after: bool = False


@dataclass(frozen=True, eq=False)
class Drop(Fault):
    """Every call inside the window raises `ConnectionResetError` and reaches nothing."""


@dataclass(frozen=True, eq=False)
class LinkTimeout(Fault):
    """The first call at or after ``start`` raises `TimeoutError` after ``seconds``; with
    ``reached`` the request was executed and only its reply was lost."""

    seconds: float = 0.5
    reached: bool = False


@dataclass(frozen=True, eq=False)
class Event(Fault):
    """``action`` runs once, at the first call of either wrapper at or after ``start``: an
    alarm, an E-STOP, the workpiece bumped (the bench gives the callback; the wrappers stay
    generic)."""

    action: Callable[[], None] = field(default=lambda: None)
    name: str = "event"


# -- the stream's faults --------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Dropout(Fault):
    """No frame delivered inside the window: the inner frames are read and discarded."""


@dataclass(frozen=True, eq=False)
class Occlusion(Fault):
    """Only ``visible`` of a model's visible targets stay visible inside the window (the first
    in ``order``, then in index order); the model is registered again from them, lost below
    the minimum."""

    model: str = "tool"
    visible: int = 4
    order: tuple[int, ...] = ()


@dataclass(frozen=True, eq=False)
class Corrupt(Fault):
    """One frame (the first delivered at or after ``start``): one element of a model's pose,
    ``element`` (row, column of the 3x4 part), becomes ``value`` (NaN or ±inf)."""

    model: str = "tool"
    value: float = math.nan
    element: tuple[int, int] = (0, 3)


@dataclass(frozen=True, eq=False)
class Outlier(Fault):
    """``frames`` frames from ``start``: a model displaced by ``offset`` in C (x, y, z [m],
    then a rotation vector [rad] about the model's origin), its targets with it."""

    model: str = "tool"
    frames: int = 1
    offset: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))


@dataclass(frozen=True, eq=False)
class Frozen(Fault):
    """Inside the window every frame carries the models of the frame before it: the content
    repeats, index and timestamps are fresh."""


@dataclass(frozen=True, eq=False)
class Stuck(Fault):
    """Inside the window every read returns the frame returned before it again (same index,
    same timestamps), while the inner stream is still read and time passes."""


@dataclass(frozen=True, eq=False)
class Backwards(Fault):
    """Inside the window the timestamps run backwards from ``start`` at the rate they should
    advance (the latency kept, the index fresh)."""


@dataclass(frozen=True, eq=False)
class Rewrite(Fault):
    """Inside the window every frame is replaced by ``rewrite(frame)``: any other content
    fault (a test's stream that reports the desired pose while the arm is elsewhere)."""

    rewrite: Callable[[TrackerFrame], TrackerFrame] = field(default=lambda frame: frame)


# -- the schedule and its watchdog ----------------------------------------------------------


F = TypeVar("F", bound=Fault)
WALL_LIMIT = 120.0  # [s] of wall clock any one run may take before it counts as a hang


class Watchdog:
    """Ends a run that goes past ``sim_deadline`` on the stream's clock or ``wall_limit``
    seconds of wall clock from now (a loop whose clock never advances)."""

    def __init__(
        self,
        sim_deadline: float,
        *,
        wall_limit: float = WALL_LIMIT,
        wall: Callable[[], float] = time.monotonic,
    ) -> None:
        if math.isnan(sim_deadline) or not wall_limit > 0:
            raise InputError(
                f"watchdog deadline {sim_deadline!r} s must be a number and wall limit "
                f"{wall_limit!r} s > 0"
            )
        self.sim_deadline = sim_deadline
        self.wall_limit = wall_limit
        self._wall = wall
        self._wall_deadline = wall() + wall_limit
        self.tripped: str | None = None  # why it fired, once it has

    def past(self, t: float) -> bool:
        """Whether ``t`` [s] is past the deadline on the stream's clock."""
        return t > self.sim_deadline

    def check(self, t: float) -> None:
        """Raise `Hang` if the run is past either deadline (and at every call after)."""
        if self.tripped is None:
            if self.past(t):
                self.tripped = f"still running at {t:.1f} s, deadline {self.sim_deadline:.1f} s"
            elif self._wall() > self._wall_deadline:
                self.tripped = f"still running after {self.wall_limit:g} s of wall clock"
        if self.tripped is not None:
            raise Hang(self.tripped)


class FaultSchedule:
    """One run's faults, on the stream's clock ``now``, with its watchdog (None: none).

    Args:
        faults: The faults to inject (each wrapper takes the kinds it injects).
        now: The stream's clock [s].
        watchdog: Checked at every call of either wrapper.
    """

    def __init__(
        self,
        faults: Sequence[Fault],
        now: Callable[[], float],
        *,
        watchdog: Watchdog | None = None,
    ) -> None:
        self.faults = tuple(faults)
        self.now = now
        self.watchdog = watchdog
        self._used: set[int] = set()  # one-shot faults already injected (by id)
        self.hits: list[tuple[float, str]] = []  # when [s] and what a fault first did
        self._hit: set[int] = set()

    def of(self, kind: type[F]) -> list[F]:
        """The faults of one kind."""
        return [f for f in self.faults if isinstance(f, kind)]

    def take(self, fault: Fault, t: float) -> bool:
        """True once, at the first ``t`` at or after a one-shot fault's start."""
        if t < fault.start or id(fault) in self._used:
            return False
        self._used.add(id(fault))
        return True

    def hit(self, fault: Fault, t: float, what: str) -> None:
        """A wrapper injected ``fault`` at ``t`` [s]: the first time is kept (``hits``)."""
        if id(fault) not in self._hit:
            self._hit.add(id(fault))
            self.hits.append((t, f"{type(fault).__name__}: {what}"))

    def tick(self) -> float:
        """A wrapper's call begins: check the watchdog, fire the events due; the time [s]."""
        t = self.now()
        if self.watchdog is not None:
            self.watchdog.check(t)
        for event in self.of(Event):
            if self.take(event, t):
                self.hit(event, t, event.name)
                event.action()
        return t
