"""Simulation settings an operator may change on a cell: the tracker's noise, the latencies, the
robot's error level. Each is a factor or a value applied to the cell file's own figures, which
stay the reference (the defaults leave the cell exactly as its file describes it)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from engine.cell import ranges
from engine.cell.description import CellSpec
from engine.errors import InputError

NOISE_SCALE_MAX = 5.0  # [-] a cap for what-if runs: 5× the tracker's noise, far beyond its spec
ERROR_SCALE_MAX = 5.0  # [-] a cap: 5× the cell file's errors, several millimetres at the TCP
TRACKER_LATENCY_MAX = 0.5  # [s] the C-Track delivers within tens of milliseconds
FLOOR_SCALE_MIN = 0.01  # [-] a noise-free tracker's floor: 1 % of the real one, 0.3 µm
PC_LATENCY_MAX = 0.1  # [s] a PC link call answered later than this is a broken network
# Latencies are never zero (a call or a frame that takes no time never advances the clock):
# the cell file's lower bounds [s].
PC_LATENCY_MIN = ranges.PC_LATENCY.lo
TRACKER_LATENCY_MIN = ranges.TRACKER_LATENCY.lo


@dataclass(frozen=True)
class SimOptions:
    """How the simulated cell departs from its cell file.

    Attributes:
        noise_scale: Factor on the tracker's noise: white noise, drift and systematic field.
        error_scale: Factor on the robot's errors against its nominal model: kinematic
            parameters, taught frames, and the joints' compliance (a sag the nominal model,
            rigid, lacks).
        tracker_latency: Exposure to delivery of a frame [s]; None keeps the cell file's.
        pc_latency: One robot-link call's round trip [s]; None keeps the cell file's.
    """

    noise_scale: float = 1.0
    error_scale: float = 1.0
    tracker_latency: float | None = None
    pc_latency: float | None = None

    def __post_init__(self) -> None:
        for name, value, lo, hi in (
            ("noise_scale", self.noise_scale, 0.0, NOISE_SCALE_MAX),
            ("error_scale", self.error_scale, 0.0, ERROR_SCALE_MAX),
            ("tracker_latency [s]", self.tracker_latency, TRACKER_LATENCY_MIN, TRACKER_LATENCY_MAX),
            ("pc_latency [s]", self.pc_latency, PC_LATENCY_MIN, PC_LATENCY_MAX),
        ):
            if value is None and "latency" in name:
                continue
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not math.isfinite(value)
                or not lo <= value <= hi
            ):
                raise InputError(f"{name} = {value!r} out of range; allowed {lo:g} to {hi:g}")

    def apply(self, spec: CellSpec) -> CellSpec:
        """The cell description with these settings applied."""
        if self == SimOptions():
            return spec
        noise = spec.tracker.noise
        k = self.noise_scale
        noise = replace(
            noise,
            sigma_lateral=noise.sigma_lateral * k,
            sigma_depth=noise.sigma_depth * k,
            drift_sigma=noise.drift_sigma * k,
            systematic=noise.systematic * k,
        )
        tracker = replace(spec.tracker, noise=noise)
        if self.tracker_latency is not None:
            tracker = replace(tracker, latency=float(self.tracker_latency))
        controller = spec.controller
        if self.pc_latency is not None:
            controller = replace(controller, pc_latency=float(self.pc_latency))
        e, s = spec.errors, self.error_scale
        errors = replace(
            e,
            joint_origin=e.joint_origin * s,
            joint_axis=e.joint_axis * s,
            joint_offset=e.joint_offset * s,
            compliance=e.compliance * s,
            transmission=e.transmission * s,
            tool_frame_pos=e.tool_frame_pos * s,
            tool_frame_rot=e.tool_frame_rot * s,
            user_frame_pos=e.user_frame_pos * s,
            user_frame_rot=e.user_frame_rot * s,
        )
        # The stepwise cycle's noise floor is the tracker's noise seen at the TCP: it scales
        # too, down to FLOOR_SCALE_MIN of it (the cycle weighs frames by 1/floor²).
        floor = max(k, FLOOR_SCALE_MIN)
        presets = {
            name: p if p.frame_sigma is None else replace(p, frame_sigma=p.frame_sigma * floor)
            for name, p in spec.dpc.items()
        }
        return replace(spec, tracker=tracker, controller=controller, errors=errors, dpc=presets)
