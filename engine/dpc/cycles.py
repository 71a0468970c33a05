"""One entry point to the correction cycles, with what they need to know of the cell.

A cycle needs more than its settings: the DPM schedule's limits, the TP program's signals,
the arm's servo time constant and repeatability, and, for the stepwise cycle, the tracker's
noise floor. `CellFacts` gathers them from a cell description (the simulated cell's file
today, a real cell's configuration tomorrow), and `run_cycle` runs the cycle the settings
name: scripts, programs, experiments and the HMI all go through it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import RP_PER_SIGMA, CellSpec, IoMap
from engine.dpc.actuation import Actuator, DpmActuator, PrActuator
from engine.dpc.cycle_paper import PaperCycle
from engine.dpc.cycle_stepwise import StepwiseCycle, StepwiseFacts
from engine.dpc.error import TaughtPose
from engine.dpc.loop import Observer, StopRequest
from engine.dpc.moving_estimate import smoothing_taps
from engine.dpc.result import CycleResult
from engine.dpc.runner import CycleRunner, RunnerFacts
from engine.dpc.settings import DpcSettings
from engine.dpc.strategy import Cycle
from engine.errors import InputError
from engine.interfaces import RobotLink, TrackerStream

# The envelope's margin over a cycle's first error, per axis: the corrections of a cycle
# total its first error give or take the noise; a workpiece nudged by 1 mm and 1° during the
# cycle moves the desired pose by up to 4 mm at the TCP of these cells (1° through a lever of
# 180 mm) and is followed; a larger move is the operator's to approve (teach again).
ENVELOPE_MARGIN = np.array([5e-3] * 3 + [np.radians(2.0)] * 3)  # [m, rad]


@dataclass(frozen=True)
class CellFacts:
    """What the cycles need to know of the cell (SI units).

    Attributes:
        io: The TP program's handshake signals.
        rate: The tracker's frame rate [Hz].
        itp: The controller's interpolation period [s].
        dpm_per_itp: DPM's largest offset per interpolation period, per axis.
        dpm_per_path: DPM's largest offset per path (and the limit of one corrective move).
        servo_tau: The arm's servo time constant [s].
        stop_sigma: Per-axis position scatter of a FINE stop [m] (the datasheet's RP / 3.62).
        frame_sigma: One frame's noise of the error at the TCP, per axis (stepwise only).
        lever: A rotation lag's second-order displacement of the TCP [m/rad²] (stepwise only).
        move_limits: The controller's linear acceleration, rotation speed and acceleration
            (a PR move's duration).
        fine_settle: The controller's settling at the end of a FINE move [s].
        call_time: What one call to the controller takes [s] (a call far longer stalled).
        envelope_margin: The envelope's margin over a cycle's first error, per axis.
        dpm_delay: How long after a DPM offset is sent the controller begins applying it
            [s] (None: a quarter period, the controller's own DPM; a link that shapes the
            offsets, Stream Motion's, is later).
        dpm_smoothing: The moving averages [periods each] a link sends DPM's ramp through
            before the controller follows it (Stream Motion's); none for DPM itself.
    """

    io: IoMap
    rate: float
    itp: float
    dpm_per_itp: NDArray[np.float64]
    dpm_per_path: NDArray[np.float64]
    servo_tau: float
    stop_sigma: float
    frame_sigma: NDArray[np.float64] | None = None
    lever: float | None = None
    move_limits: tuple[float, float, float] | None = None
    fine_settle: float = 0.0
    call_time: float = 0.0
    envelope_margin: NDArray[np.float64] = field(default_factory=lambda: ENVELOPE_MARGIN)
    dpm_delay: float | None = None
    dpm_smoothing: tuple[int, ...] = ()

    @property
    def dpm_start(self) -> float:
        """`dpm_delay`, or a quarter period: the write's transit and the period's phase, give
        or take one (a servo updated once a period leads a continuous one by up to one)."""
        return self.itp / 4 if self.dpm_delay is None else self.dpm_delay

    @classmethod
    def of(cls, spec: CellSpec, algorithm: str = "paper") -> CellFacts:
        """The facts of a cell description, with the noise floor of its ``algorithm`` preset."""
        ctl = spec.controller
        preset = spec.dpc.get(algorithm)
        return cls(
            io=ctl.io,
            rate=spec.tracker.rate,
            itp=ctl.itp,
            dpm_per_itp=ctl.dpm.per_itp,
            dpm_per_path=ctl.dpm.per_path,
            servo_tau=ctl.servo_tau,
            stop_sigma=spec.repeatability / RP_PER_SIGMA,
            frame_sigma=None if preset is None else preset.frame_sigma,
            lever=None if preset is None else preset.lever,
            move_limits=(ctl.linear_accel, ctl.rotation_speed, ctl.rotation_accel),
            fine_settle=ctl.settle_time,
            call_time=ctl.pc_latency,
        )

    def per_correction_limit(self, settings: DpcSettings) -> NDArray[np.float64]:
        """The largest offset the DPM schedule can apply between two estimates, per axis."""
        frames = settings.filter_length if settings.filter == "block_rms" else 1
        periods = frames / self.rate / self.itp
        return np.minimum(self.dpm_per_itp * periods, self.dpm_per_path)

    def motion_rate(self, settings: DpcSettings) -> NDArray[np.float64]:
        """The fastest a correction moves the tool, per axis [m/s, rad/s]: DPM's per-period
        limits over the period, or a corrective move's linear speed and the controller's
        rotation speed."""
        if settings.mode == "dpm":
            return np.asarray(self.dpm_per_itp / self.itp, dtype=np.float64)
        rot = np.inf if self.move_limits is None else self.move_limits[1]
        return np.array([settings.pr_speed] * 3 + [rot] * 3)

    def correction_limit(self, settings: DpcSettings) -> NDArray[np.float64]:
        """The largest single correction: for the block-wise cycles with DPM, what DPM applies
        between two estimates; otherwise (a PR move, the stepwise cycle's one full offset)
        the per-path limit."""
        if settings.mode == "dpm" and settings.filter != "stepwise":
            return self.per_correction_limit(settings)
        return self.dpm_per_path

    def check(self, settings: DpcSettings) -> None:
        """Refuse, before anything moves, settings this cell cannot run.

        Raises:
            InputError: Gains the loop cannot run with (`DpcSettings.check_loop`), or the
                stepwise cycle on a cell without its noise floor.
        """
        settings.check_loop(self.correction_limit(settings), self.rate)
        if self.frame_sigma is not None and not np.all(np.asarray(self.frame_sigma) > 0):
            raise InputError(f"frame_sigma must be > 0 on every axis, got {self.frame_sigma}")
        if settings.filter == "stepwise" and (self.frame_sigma is None or self.lever is None):
            raise InputError(
                "the stepwise cycle needs the tracker's noise floor (frame_sigma_mm, "
                "frame_sigma_deg, lever_mm) in the cell file's preset"
            )


def make_cycle(
    taught: TaughtPose, R_C_U: NDArray[np.float64], settings: DpcSettings, facts: CellFacts
) -> Cycle:
    """The cycle ``settings`` name: the paper's (block-wise) or the stepwise."""
    limit = facts.correction_limit(settings)
    if settings.filter != "stepwise":
        return PaperCycle(settings, taught, R_C_U, limit, facts.rate)
    assert facts.frame_sigma is not None and facts.lever is not None  # check()
    stepwise = StepwiseFacts(
        u_max=limit,
        sigma_frame=facts.frame_sigma,
        servo_tau=facts.servo_tau,
        lever=facts.lever,
        ramp_lag=facts.dpm_per_itp / facts.itp * facts.servo_tau,
        itp=facts.itp,
        stop_sigma=facts.stop_sigma,
        move_limits=facts.move_limits,
        fine_settle=facts.fine_settle,
        rate=facts.rate,
        call_time=facts.call_time,
        dpm_start=facts.dpm_start,
        dpm_taps=smoothing_taps(facts.dpm_smoothing),
    )
    return StepwiseCycle(settings, taught, R_C_U, stepwise)


def run_cycle(
    link: RobotLink,
    stream: TrackerStream,
    taught: TaughtPose,
    R_C_U: NDArray[np.float64],
    settings: DpcSettings,
    facts: CellFacts,
    *,
    observer: Observer | None = None,
    stop: StopRequest | None = None,
) -> CycleResult:
    """Run the cycle ``settings`` name (the paper's or the stepwise, with DPM or without)
    through the one runner (`engine.dpc.runner.CycleRunner`); ``stop``, once set, ends it at
    the next frame ("stopped by the operator"). Settings the cell cannot run are refused
    before anything moves.

    Raises:
        InputError: Settings the cell cannot run, or a desired pose out of the robot's reach
            (nothing sent).
    """
    facts.check(settings)
    cycle = make_cycle(taught, R_C_U, settings, facts)
    runner_facts = RunnerFacts(
        rate=facts.rate,
        call_time=facts.call_time,
        per_path=facts.dpm_per_path,
        margin=facts.envelope_margin,
        servo_tau=facts.servo_tau,
        motion_rate=facts.motion_rate(settings),
    )
    runner = CycleRunner(
        link, stream, taught, R_C_U, settings, runner_facts, observer=observer, stop=stop
    )
    actuator: Actuator
    if settings.mode == "dpm":
        actuator = DpmActuator(runner.link, stream, facts.io)
    else:
        actuator = PrActuator(runner.link, stream, settings.pr_speed)
    return runner.run(cycle, actuator)
