"""Settings of a correction cycle, validated before anything moves."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal, cast

import numpy as np
from numpy.typing import NDArray

from engine.control import PidGains, closed_loop_radius
from engine.control.pid import DERIVATIVE_TAU
from engine.errors import InputError
from engine.filters import BlockRms, PoseFilter, SlidingAverage

if TYPE_CHECKING:
    from engine.cell.description import CellSpec

Mode = Literal["dpm", "pr"]
FilterKind = Literal["block_rms", "sliding", "stepwise"]
MODES = ("dpm", "pr")
FILTERS = ("block_rms", "sliding", "stepwise")
DEG = math.pi / 180
# The settings' limits, named once (SI): the HMI's fields and the records take them from here.
FILTER_LENGTH_MAX = 1000  # [frames] 34 s at 29 Hz
TOLERANCE_POS = (1e-6, 10e-3)  # [m] a micrometre (below any tracker) to 10 mm
TOLERANCE_ROT = (1e-6, 5 * DEG)  # [rad]
DWELL = (0.0, 10.0)  # [s]
TIMEOUT = (0.1, 600.0)  # [s]
DIVERGENCE = (1.0, 100.0)  # [-] times the first error
PR_SPEED = (1e-4, 2.0)  # [m/s] the corrective move's speed
PR_SETTLE = (0.0, 10.0)  # [s]

# The cycle every entry point starts with: the project's, whose "converged" rests on a bound
# per axis on fresh frames (`engine.dpc.rest_estimate.CONFIDENCE` standard errors); the
# paper's stops on the first block of frames inside.
DEFAULT_ALGORITHM = "best"


@dataclass(frozen=True)
class DpcSettings:
    """Everything that shapes one correction cycle.

    Attributes:
        mode: ``dpm`` streams offsets; ``pr`` corrects a position register and moves again.
        filter: ``block_rms`` (the paper, equation 5 per block), ``sliding`` (the average of
            the last ``filter_length`` frames, every frame), or ``stepwise`` (the project's
            cycle: average at rest until the error is known well enough, then correct it all;
            ``filter_length`` is then the most frames averaged before correcting anyway).
        filter_length: Frames per estimate.
        gains: PID gains per axis.
        tolerance_pos: Every position axis within ± this [m].
        tolerance_rot: Every orientation axis within ± this [rad].
        dwell: The error must stay in tolerance this long [s] (0: one estimate is enough).
        timeout: Give up after this long [s].
        divergence: Abort when the error grows to this many times its initial size.
        pr_speed: Speed of the corrective moves in ``pr`` mode [m/s].
        pr_settle: Wait after each corrective move before measuring again [s].
    """

    mode: Mode = "dpm"
    filter: FilterKind = "block_rms"
    filter_length: int = 10
    gains: PidGains = field(default_factory=lambda: PidGains(kp=0.6))
    tolerance_pos: float = 0.050e-3
    tolerance_rot: float = 0.050 * DEG
    dwell: float = 0.0
    timeout: float = 20.0
    divergence: float = 3.0
    pr_speed: float = 0.05
    pr_settle: float = 0.0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InputError(f"mode {self.mode!r} invalid; allowed: {', '.join(MODES)}")
        if self.filter not in FILTERS:
            raise InputError(f"filter {self.filter!r} invalid; allowed: {', '.join(FILTERS)}")
        if (
            isinstance(self.filter_length, bool)
            or not isinstance(self.filter_length, int)
            or not 1 <= self.filter_length <= FILTER_LENGTH_MAX
        ):
            raise InputError(
                f"filter length {self.filter_length!r} invalid; allowed 1..{FILTER_LENGTH_MAX}"
            )
        for name, value, (lo, hi) in (
            ("tolerance_pos [m]", self.tolerance_pos, TOLERANCE_POS),
            ("tolerance_rot [rad]", self.tolerance_rot, TOLERANCE_ROT),
            ("dwell [s]", self.dwell, DWELL),
            ("timeout [s]", self.timeout, TIMEOUT),
            ("divergence", self.divergence, DIVERGENCE),
            ("pr_speed [m/s]", self.pr_speed, PR_SPEED),
            ("pr_settle [s]", self.pr_settle, PR_SETTLE),
        ):
            if (
                not isinstance(value, int | float)
                or not math.isfinite(value)
                or not lo <= value <= hi
            ):
                raise InputError(f"{name} = {value!r} out of range; allowed {lo} to {hi}")
        if not isinstance(self.gains, PidGains):
            raise InputError("gains must be PidGains")
        if self.filter == "sliding" and self.mode == "dpm":
            raise InputError(
                "filter 'sliding' with DPM is refused: a window of frames taken while "
                "the offsets are executed lags the motion and the loop oscillates; "
                "use 'block_rms' or 'stepwise'"
            )

    def as_record(self) -> dict:
        """The settings as a run record keeps them (JSON; mm, degrees, seconds)."""
        kp, ki, kd = self.gains.arrays()
        gains = (
            {"kp": kp.tolist(), "ki_per_s": ki.tolist(), "kd_s": kd.tolist()}
            if self.uses_gains
            else {"gains": "none: the stepwise cycle corrects the whole estimated error"}
        )
        return {
            "mode": self.mode,
            "filter": self.filter,
            "filter_length": self.filter_length,
            **gains,
            "tolerance_mm": self.tolerance_pos * 1e3,
            "tolerance_deg": math.degrees(self.tolerance_rot),
            "dwell_s": self.dwell,
            "timeout_s": self.timeout,
            "divergence": self.divergence,
            "pr_speed_mm_s": self.pr_speed * 1e3,
            "pr_settle_s": self.pr_settle,
        }

    def estimate_period(self, rate: float) -> float:
        """Time between two estimates of the block-wise cycles [s] (their correction period)."""
        return (self.filter_length if self.filter == "block_rms" else 1) / rate

    def correction_periods(self, rate: float, u_max: NDArray[np.float64]) -> tuple[float, float]:
        """The shortest and the longest time between two corrections of the block-wise
        cycles [s] (the PID's dt): a block of frames, and with DPM the execution of an offset
        within its per-block limit (at most one more block, and a frame each to see it done
        and to start afresh); without DPM the corrective move (at most twice its length over
        the speed, accelerations included) and the settling."""
        block = self.estimate_period(rate)
        if self.mode == "dpm":
            return block, 2 * block + 2 / rate
        move = 2 * float(np.max(u_max[:3])) / self.pr_speed
        return block + self.pr_settle, block + self.pr_settle + move

    def check_loop(self, u_max: NDArray[np.float64], rate: float) -> None:
        """Refuse gains the correction loop cannot run with, before anything moves: gains
        that make it unstable at one correction per estimate (`closed_loop_radius` of 1 or
        more at any time between corrections the cycle can take), or so large that an error
        the size of the tolerance already asks for more than the DPM limits allow between two
        estimates (``u_max``): such a loop saturates at every step near convergence and
        oscillates about the desired pose. The stepwise cycle uses no gains.

        Raises:
            InputError: Naming the axis, the figure, and what is allowed.
        """
        if self.filter == "stepwise":
            return
        lo, hi = self.correction_periods(rate, u_max)
        kp, ki, kd = self.gains.arrays()
        for dt in np.linspace(lo, hi, 9):
            radius = closed_loop_radius(self.gains, float(dt))
            for i, axis in enumerate("XYZWPR"):
                if radius[i] >= 1.0:
                    raise InputError(
                        f"gains on {axis} (Kp {kp[i]:g}, Ki {ki[i]:g} 1/s, Kd {kd[i]:g} s) "
                        f"make the correction loop unstable with {dt:.3f} s between "
                        f"corrections (closed-loop spectral radius {radius[i]:.2f}; this "
                        f"cycle takes {lo:.2f} to {hi:.2f} s); allowed: a radius below 1 "
                        f"throughout, e.g. 0 < Kp < 2 with Ki = Kd = 0"
                    )
        dt = lo
        alpha = dt / (DERIVATIVE_TAU + dt)  # the derivative's low-pass, as in Pid
        step = (kp + ki * dt + kd * alpha / dt) * self.tolerance
        unit = np.array([1e3] * 3 + [180 / np.pi] * 3)
        for i, axis in enumerate("XYZWPR"):
            if step[i] > u_max[i]:
                what = "mm" if i < 3 else "deg"
                raise InputError(
                    f"gains on {axis} ask for {step[i] * unit[i]:.4g} {what} for an error "
                    f"of one tolerance, more than the {u_max[i] * unit[i]:.4g} {what} DPM "
                    f"allows between two estimates: the loop would saturate and oscillate; "
                    f"allowed: Kp + Ki·Δt + Kd·α/Δt <= {u_max[i] / self.tolerance[i]:.3g}"
                )

    @property
    def uses_gains(self) -> bool:
        """Whether the cycle applies the PID gains: the block-wise cycles do; the stepwise
        cycle corrects the whole estimated error at once and uses none."""
        return self.filter != "stepwise"

    @property
    def tolerance(self) -> NDArray[np.float64]:
        """Per-axis tolerance (x, y, z [m], w, p, r [rad])."""
        return np.array([self.tolerance_pos] * 3 + [self.tolerance_rot] * 3)

    def make_filter(self) -> PoseFilter:
        """The pose filter of the block-wise cycles (``stepwise`` has its own estimator)."""
        if self.filter == "block_rms":
            return BlockRms(self.filter_length)
        if self.filter == "sliding":
            return SlidingAverage(self.filter_length)
        raise InputError(
            f"filter {self.filter!r} is not a pose filter: run it with "
            f"engine.dpc.cycle_stepwise.StepwiseCycle"
        )


def preset(cell: CellSpec, algorithm: str, mode: Mode) -> DpcSettings:
    """The settings of an algorithm from the cell file's ``[dpc.<algorithm>]`` preset (in
    ``mode``: the PR mode takes its own proportional gain)."""
    p = cell.dpc.get(algorithm)
    if p is None:
        raise InputError(
            f"algorithm {algorithm!r} unknown for {cell.name}; allowed: {', '.join(cell.dpc)}"
        )
    gains = PidGains(kp=p.kp if mode == "dpm" else p.kp_pr, ki=p.ki, kd=p.kd)
    return DpcSettings(
        mode=mode,
        filter=cast(FilterKind, p.filter),
        filter_length=p.filter_length,
        gains=gains,
        dwell=p.dwell,
        pr_speed=p.pr_speed,
        pr_settle=p.pr_settle,
    )
