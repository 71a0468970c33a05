"""Operator input turned into engine values, checked before anything reaches the engine.

Everything here is plain Python (no viser): the panels hand it what the widgets hold, and a
malformed value raises `InputError` with a message naming what is allowed, which the HMI
shows as a notification.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from typing import cast

from engine.control import PidGains
from engine.control.pid import KD_MAX, KI_MAX, KP_MAX
from engine.dpc.settings import FILTERS, MODES, DpcSettings, FilterKind, Mode
from engine.errors import InputError
from engine.session.session import AXES, WORKPIECE_MOVE_MAX_DEG, WORKPIECE_MOVE_MAX_MM
from engine.sim.options import (
    ERROR_SCALE_MAX,
    NOISE_SCALE_MAX,
    PC_LATENCY_MAX,
    TRACKER_LATENCY_MAX,
    SimOptions,
)

MODE_LABELS = {"dpm": "With DPM", "pr": "Without DPM (PR)"}
TOLERANCE_MM = (0.001, 10.0)  # [mm] as DpcSettings allows (1e-6 to 10e-3 m)
TOLERANCE_DEG = (0.001, 5.0)  # [deg] as DpcSettings allows


def number(value: object, what: str, lo: float, hi: float, unit: str = "") -> float:
    """``value`` as a finite float within ``lo``..``hi``."""
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        x = math.nan
    suffix = f" {unit}" if unit else ""
    if isinstance(value, bool) or not math.isfinite(x) or not lo <= x <= hi:
        raise InputError(f"{what} = {value!r} invalid; allowed {lo:g} to {hi:g}{suffix}")
    return x


def whole(value: object, what: str, lo: int, hi: int) -> int:
    """``value`` as a whole number within ``lo``..``hi`` (10.0 is 10; 10.5 is refused)."""
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        x = math.nan
    if isinstance(value, bool) or not math.isfinite(x) or not x.is_integer():
        raise InputError(f"{what} = {value!r} invalid; allowed a whole number {lo} to {hi}")
    return int(number(x, what, lo, hi))


def axes(text: str, what: str, lo: float, hi: float) -> list[float]:
    """Six numbers (X, Y, Z, W, P, R) from ``text``: one number for all six, or six
    separated by commas or spaces."""
    parts = [p for p in re.split(r"[,\s;]+", str(text).strip()) if p]
    if len(parts) not in (1, 6):
        raise InputError(
            f"{what}: {text!r} has {len(parts)} values; give one for all axes or six "
            "(X, Y, Z, W, P, R)"
        )
    values = [
        number(p, f"{what} {AXES[k] if len(parts) == 6 else ''}".strip(), lo, hi)
        for k, p in enumerate(parts)
    ]
    return values * 6 if len(values) == 1 else values


def format_axes(values: object) -> str:
    """Six gains as the form shows them (12 significant digits: read back, the same gains)."""
    return ", ".join(f"{float(v):.12g}" for v in values)  # type: ignore[attr-defined]


@dataclass(frozen=True)
class ControlForm:
    """What the Control panel's widgets hold."""

    mode_label: str
    filter: str
    filter_length: object
    kp: str
    ki: str
    kd: str
    tolerance_mm: object
    tolerance_deg: object


def settings_from_form(form: ControlForm, base: DpcSettings) -> DpcSettings:
    """The settings the form describes (the rest from ``base``)."""
    modes = {label: mode for mode, label in MODE_LABELS.items()}
    if form.mode_label not in modes:
        raise InputError(f"mode {form.mode_label!r} invalid; allowed: {', '.join(modes)}")
    mode = modes[form.mode_label]
    assert mode in MODES
    if form.filter not in FILTERS:
        raise InputError(f"filter {form.filter!r} invalid; allowed: {', '.join(FILTERS)}")
    length = whole(form.filter_length, "filter length [frames]", 1, 1000)
    gains = PidGains(
        kp=axes(form.kp, "Kp", 0.0, KP_MAX),
        ki=axes(form.ki, "Ki [1/s]", 0.0, KI_MAX),
        kd=axes(form.kd, "Kd [s]", 0.0, KD_MAX),
    )
    tol_mm = number(form.tolerance_mm, "position tolerance", *TOLERANCE_MM, "mm")
    tol_deg = number(form.tolerance_deg, "orientation tolerance", *TOLERANCE_DEG, "deg")
    return replace(
        base,
        mode=cast(Mode, mode),
        filter=cast(FilterKind, form.filter),
        filter_length=int(length),
        gains=gains,
        tolerance_pos=tol_mm * 1e-3,
        tolerance_rot=math.radians(tol_deg),
    )


def options_from_form(
    noise_scale: object, error_scale: object, tracker_latency_ms: object, pc_latency_ms: object
) -> SimOptions:
    """Simulation settings from the Cell panel (latencies in ms)."""
    return SimOptions(
        noise_scale=number(noise_scale, "noise", 0.0, NOISE_SCALE_MAX, "× the cell file's"),
        error_scale=number(error_scale, "robot error", 0.0, ERROR_SCALE_MAX, "× the cell file's"),
        tracker_latency=number(
            tracker_latency_ms, "tracker latency", 0.0, TRACKER_LATENCY_MAX * 1e3, "ms"
        )
        / 1e3,
        pc_latency=number(pc_latency_ms, "PC link latency", 0.0, PC_LATENCY_MAX * 1e3, "ms") / 1e3,
    )


def seed_from(value: object) -> int:
    """A run seed: a whole number 0 .. 2**31 - 1."""
    return whole(value, "seed", 0, 2**31 - 1)


def move_from(xyz_mm: object, wpr_deg: object) -> list[float]:
    """A workpiece move (x, y, z [mm], w, p, r [deg]) from two vectors."""
    out = []
    limits = (
        (xyz_mm, "XYZ", WORKPIECE_MOVE_MAX_MM, "mm"),
        (wpr_deg, "WPR", WORKPIECE_MOVE_MAX_DEG, "deg"),
    )
    for vec, names, hi, unit in limits:
        values = list(vec)  # type: ignore[call-overload]
        if len(values) != 3:
            raise InputError(f"cube move {names} needs 3 values, got {values!r}")
        for name, v in zip(names, values, strict=True):
            out.append(number(v, f"cube move {name}", -hi, hi, unit))
    return out


def initial_error_from(text: str) -> list[float]:
    """Where a reset leaves the robot from the taught pose: six numbers (x, y, z [mm], w, p,
    r [deg]); the engine checks them against what one DPM path may correct."""
    parts = [p for p in re.split(r"[,\s;]+", str(text).strip()) if p]
    if len(parts) != 6:
        raise InputError(f"initial error: {text!r} must be six numbers (x, y, z mm, w, p, r deg)")
    return [number(v, f"initial error {AXES[k]}", -1e3, 1e3) for k, v in enumerate(parts)]
