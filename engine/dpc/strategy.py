"""What a correction cycle supplies to the runner: its estimate and its decision.

The runner (`engine.dpc.runner`) owns the frames and their guards, the verdict, the actuation
and the ending; a cycle is a strategy that turns each accepted frame into an estimate of the
error and decides the next correction from it. The paper's cycle and the project's stepwise
cycle are the two implementations.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.tracker.frame import TrackerFrame


@dataclass(frozen=True)
class Observation:
    """One frame that passed the runner's guards.

    Attributes:
        t: Its delivery since the cycle's start [s].
        frame: The frame.
        T_C_T, T_C_W: The tool's and the workpiece's poses in C (None where lost).
    """

    t: float
    frame: TrackerFrame
    T_C_T: NDArray[np.float64] | None
    T_C_W: NDArray[np.float64] | None

    @property
    def tracked(self) -> bool:
        """Both models measured."""
        return self.T_C_T is not None and self.T_C_W is not None


@dataclass(frozen=True)
class Execution:
    """A correction in flight, as the runner sees it.

    Attributes:
        u: The correction (x, y, z [m], w, p, r [rad] in U).
        t_sent: The PC's clock when the call that sent it began [s].
        timed: False when that call took far longer than a call takes (a stall): when the
            controller began executing it is unknown within the call's duration.
        t_done: The PC's clock when the runner saw it executed [s] (None while in flight):
            the controller finished it at the latest then (after a stall, perhaps long after
            the frame that poll came with).
    """

    u: NDArray[np.float64]
    t_sent: float
    timed: bool
    t_done: float | None = None

    @property
    def done(self) -> bool:
        """The controller has reported it executed."""
        return self.t_done is not None


@dataclass(frozen=True)
class Estimate:
    """A cycle's estimate of the error, for the runner's verdict.

    Attributes:
        mean: The error (x, y, z [m], w, p, r [rad] in U).
        sigma: Its standard error per axis, everything it rests on included (None: the
            paper's cycle, which judges the estimate itself with no confidence bound).
        newest: The exposure of the newest frame it rests on [s, the PC's clock].
        basis: What the verdict rests on, in words (the result and the HMI show it).
    """

    mean: NDArray[np.float64]
    sigma: NDArray[np.float64] | None
    newest: float
    basis: str


class Cycle(abc.ABC):
    """A correction cycle as a strategy: the runner calls `step` for every frame that passed
    its guards, judges the estimate it returns, and asks `decide` for a correction only when
    no verdict was reached and nothing is in flight."""

    def begin(self, backlog: list[TrackerFrame]) -> None:  # noqa: B027 (optional hook)
        """The frames delivered before the cycle's start (the approach, the handshake): old
        for the tool, still good for a workpiece at rest."""

    @abc.abstractmethod
    def step(self, obs: Observation, execution: Execution | None) -> Estimate | None:
        """One frame: with a correction in flight (``execution``, not done), take it in and
        return None; otherwise the error's estimate, or None while there is none."""

    @abc.abstractmethod
    def decide(self, estimate: Estimate, inside: bool) -> NDArray[np.float64] | None:
        """The correction to send now (x, y, z [m], w, p, r [rad] in U), or None to go on
        measuring. ``inside``: the runner found the estimate inside the tolerance (not yet
        for the dwell)."""

    @abc.abstractmethod
    def sent(self, execution: Execution) -> None:
        """The correction `decide` returned was sent (and is now in flight)."""

    def expected(self, t: float) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
        """Where the error should be at ``t`` [s] while a correction moves the arm, and how
        far from it a frame may honestly be beyond the tracker's noise, per axis (the
        runner's outlier gate); None where the cycle has no model of the motion (the gate is
        then what the fastest rate allows)."""
        return None

    def restart(self) -> None:  # noqa: B027 (optional hook)
        """A discontinuity (a jump the frames confirmed): what was measured before no longer
        counts."""
