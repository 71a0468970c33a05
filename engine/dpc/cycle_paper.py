"""The paper's correction cycle (its Figures 11 and 12) as a strategy of the runner.

At rest, the tool's and the workpiece's poses are each filtered (the RMS of each block of 10
frames, equation 5), the error computed from them (equations 6–14), and unless every axis is
inside its tolerance the PID correction (equation 15) is sent: with DPM as an offset, without
as a corrected position register and ``L PR[i] FINE``. Once the correction is executed (the
offset consumed; the move done and, without DPM, the settling waited out) the blocks start
afresh, so no estimate blends frames taken while the arm moved. A lost model holds the robot:
the filters start again and nothing is sent.

Its verdict is the paper's: the RMS of one block inside the tolerance, with no confidence
bound (`Estimate.sigma` None): on a cell whose noise is a good part of the tolerance it can
stop on a lucky block, and the result says so (`CycleResult.basis`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from engine.control import Pid
from engine.dpc.error import TaughtPose, cycle_error
from engine.dpc.settings import DpcSettings
from engine.dpc.strategy import Cycle, Estimate, Execution, Observation


class PairEstimate:
    """The filtered error from the tool and the workpiece, each through its own filter."""

    def __init__(
        self, settings: DpcSettings, taught: TaughtPose, R_C_U: NDArray[np.float64]
    ) -> None:
        self.tool, self.work = settings.make_filter(), settings.make_filter()
        self.taught, self.R_C_U = taught, R_C_U

    def reset(self) -> None:
        self.tool.reset()
        self.work.reset()

    def update(
        self, T_C_T: NDArray[np.float64], T_C_W: NDArray[np.float64]
    ) -> NDArray[np.float64] | None:
        """The error once both filters have an estimate (None before)."""
        est_T, est_W = self.tool.update(T_C_T), self.work.update(T_C_W)
        if est_T is None or est_W is None:
            return None
        return cycle_error(est_T, est_W, self.taught, self.R_C_U)


class PaperCycle(Cycle):
    """The paper's cycle, with DPM or without (``settings.mode``).

    Args:
        settings: Filter, gains, tolerances, the settling after a PR move.
        taught, R_C_U: The desired relation and the user frame's orientation in C.
        u_max: Largest correction per axis (the DPM schedule's limits, or the per-path one).
        rate: The tracker's frame rate [Hz].
    """

    def __init__(
        self,
        settings: DpcSettings,
        taught: TaughtPose,
        R_C_U: NDArray[np.float64],
        u_max: NDArray[np.float64],
        rate: float,
    ) -> None:
        self.pair = PairEstimate(settings, taught, R_C_U)
        self.pid = Pid(settings.gains, u_max)
        self.dpm = settings.mode == "dpm"
        self.settle = 0.0 if self.dpm else settings.pr_settle  # [s] after the FINE stop
        self.first_dt = 1.0 / rate if self.dpm else 1.0  # [s] the PID's first step
        self.t = 0.0  # [s] the last estimate's
        self.t_prev: float | None = None
        self.fresh_from = -np.inf  # frames exposed before this, and at it, see the arm moving
        self.basis = (
            f"the RMS of {settings.filter_length} frames inside the tolerance "
            f"(the paper's verdict: no confidence bound)"
        )

    def restart(self) -> None:
        self.pair.reset()

    def step(self, obs: Observation, execution: Execution | None) -> Estimate | None:
        if execution is not None:
            if not execution.done:
                return None
            self.restart()  # the next block starts on the arm at rest
            self.fresh_from = obs.frame.t_exposure + self.settle
        if obs.T_C_T is None or obs.T_C_W is None:
            self.restart()  # hold: no decision on a lost model
            return None
        if obs.frame.t_exposure <= self.fresh_from:
            return None
        e = self.pair.update(obs.T_C_T, obs.T_C_W)
        if e is None:
            return None
        self.t = obs.t
        return Estimate(e, None, obs.frame.t_exposure, self.basis)

    def decide(self, estimate: Estimate, inside: bool) -> NDArray[np.float64] | None:
        """The PID's correction; with DPM the PID runs at every estimate and nothing is sent
        inside the tolerance, without DPM it runs only when a move follows."""
        if inside and not self.dpm:
            return None
        dt = self.t - self.t_prev if self.t_prev is not None else self.first_dt
        u = self.pid.update(estimate.mean, max(dt, 1e-3))
        self.t_prev = self.t
        return None if inside else u

    def sent(self, execution: Execution) -> None:
        self.restart()
