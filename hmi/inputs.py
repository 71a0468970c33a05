"""Operator input turned into engine values: one strict parser for every numeric field.

Everything here is plain Python (no viser). A field holds text; `parse` reads exactly that
text (Python's ``float()`` of it, after a grammar that lets nothing else through: no ``nan``,
``inf``, ``1_0``, hex or non-ASCII digits) and checks it against the field's `Spec`, whose
limits are the engine's own, imported. A refusal is an `InputError` naming the field, what
was typed and what is allowed, which the HMI shows as a notification.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from typing import cast

from engine.calibration.measure import MAX_FRAMES
from engine.control import PidGains
from engine.control.pid import KD_MAX, KI_MAX, KP_MAX
from engine.dpc.settings import (
    FILTER_LENGTH_MAX,
    FILTERS,
    MODES,
    TOLERANCE_POS,
    TOLERANCE_ROT,
    DpcSettings,
    FilterKind,
    Mode,
)
from engine.errors import InputError
from engine.session.metrology import MAX_CANDIDATES, MAX_VISITS, MIN_SELECTED, MIN_VISITS
from engine.session.session import (
    JOG_STEP_MAX_DEG,
    JOG_STEP_MAX_MM,
    WORKPIECE_MOVE_MAX_DEG,
    WORKPIECE_MOVE_MAX_MM,
)
from engine.sim.options import (
    ERROR_SCALE_MAX,
    NOISE_SCALE_MAX,
    PC_LATENCY_MAX,
    PC_LATENCY_MIN,
    TRACKER_LATENCY_MAX,
    TRACKER_LATENCY_MIN,
    SimOptions,
)

MODE_LABELS = {"dpm": "With DPM", "pr": "Without DPM (PR)"}
TEXT_MAX = 200  # characters a text field takes (the wire guard refuses longer text)
SEED_MAX = 2**31 - 1  # the HMI's seeds: any a script would type, none that overflow a record
_NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")
_INTEGER = re.compile(r"[+-]?[0-9]+")
_SEPARATOR = re.compile(r"\s*[,;]\s*|\s+")


@dataclass(frozen=True)
class Spec:
    """What a numeric field accepts.

    Attributes:
        label: The field's label (what a refusal names).
        lo, hi: The range (None: unbounded there; the engine checks it when applied).
        unit: Of the range, as the operator reads it (mm, deg, ms).
        whole: Whole numbers only ("2.5" is refused, "10" and "1e3" are whole).
        lo_open: ``lo`` itself is refused (a step must be more than 0).
        count: How many numbers the field holds (3: a vector; 6: six axes).
        per_axis: One number for all six axes, or six (X, Y, Z, W, P, R).
    """

    label: str
    lo: float | None = None
    hi: float | None = None
    unit: str = ""
    whole: bool = False
    lo_open: bool = False
    count: int = 1
    per_axis: bool = False

    def allowed(self) -> str:
        """What the field allows, in words."""
        kind = "a whole number" if self.whole else "a number"
        lo, hi = self._show(self.lo), self._show(self.hi)
        if self.lo is not None and self.hi is not None:
            kind += f" > {lo} and <= {hi}" if self.lo_open else f" {lo} to {hi}"
        elif self.lo is not None:
            kind += f" {'>' if self.lo_open else '>='} {lo}"
        kind += f" {self.unit}" if self.unit else ""
        if self.per_axis:
            return f"{kind} for all six axes, or six (X, Y, Z, W, P, R)"
        return kind if self.count == 1 else f"{self.count} values, each {kind}"

    def _show(self, bound: float | None) -> str:
        if bound is None:
            return ""
        return str(int(bound)) if self.whole else f"{bound:g}"


def _refuse(spec: Spec, text: str, reason: str) -> InputError:
    typed = text if len(text) <= 40 else text[:40] + "…"
    return InputError(f"{spec.label}: {typed!r} refused: {reason}; allowed {spec.allowed()}")


def _one(spec: Spec, part: str, text: str) -> float | int:
    if not _NUMBER.fullmatch(part):
        raise _refuse(spec, text, f"{part!r} is not a number")
    x = float(part)
    if not math.isfinite(x):
        raise _refuse(spec, text, f"{part} is beyond any range")
    if spec.whole and not x.is_integer():
        raise _refuse(spec, text, f"{part} is not a whole number")
    below = spec.lo is not None and (x <= spec.lo if spec.lo_open else x < spec.lo)
    if below or (spec.hi is not None and x > spec.hi):
        raise _refuse(spec, text, f"{x:g} is out of range")
    if spec.whole:
        return int(part) if _INTEGER.fullmatch(part) else int(x)  # exact, within range
    return x


def parse(spec: Spec, text: object) -> float | int | tuple[float, ...]:
    """The value ``text`` holds under ``spec``: a number, or a tuple of ``spec.count`` numbers
    (six for ``per_axis``, one typed for all six repeated).

    Raises:
        InputError: Naming the field, what was typed and what is allowed.
    """
    if not isinstance(text, str):
        raise _refuse(spec, repr(text), f"a {type(text).__name__} is not text")
    if len(text) > TEXT_MAX:
        raise _refuse(spec, text, f"longer than {TEXT_MAX} characters")
    body = text.strip()
    if not body:
        raise _refuse(spec, text, "empty")
    several = spec.count > 1 or spec.per_axis
    parts = _SEPARATOR.split(body) if several else [body]
    counts = (1, 6) if spec.per_axis else (spec.count,)
    if len(parts) not in counts:
        raise _refuse(spec, text, f"{len(parts)} values")
    values = [_one(spec, p, text) for p in parts]
    if not several:
        return values[0]
    return tuple(float(v) for v in (values * 6 if len(values) == 1 else values))


def format_value(value: object, *, per_axis: bool = False) -> str:
    """A value as its field shows it (12 significant digits; ``per_axis`` values typed once
    when all six are equal)."""
    if isinstance(value, tuple | list):
        items = list(value)
        if per_axis and len(items) == 6 and all(v == items[0] for v in items):
            items = items[:1]
        return ", ".join(format_value(v) for v in items)
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    return f"{float(value):.12g}"  # type: ignore[arg-type]


# The fields, with the engine's limits (in the operator's units). Where the limit depends on
# the cell (the start error's against its DPM path), the field takes any number of the right
# kind and the engine's check, run when the field is committed, is the refusal.
SEED = Spec("Seed", 0, SEED_MAX, whole=True)
NOISE = Spec("Noise ×", 0.0, NOISE_SCALE_MAX, "× the cell file's")
ERRORS = Spec("Robot error ×", 0.0, ERROR_SCALE_MAX, "× the cell file's")
TRACKER_LATENCY = Spec(
    "Tracker latency [ms]", TRACKER_LATENCY_MIN * 1e3, TRACKER_LATENCY_MAX * 1e3, "ms"
)
PC_LATENCY = Spec("PC link latency [ms]", PC_LATENCY_MIN * 1e3, PC_LATENCY_MAX * 1e3, "ms")
START_ERROR = Spec("Start error (mm, °)", count=6)
MOVE_MM = Spec("Move X, Y, Z [mm]", -WORKPIECE_MOVE_MAX_MM, WORKPIECE_MOVE_MAX_MM, "mm", count=3)
TURN_DEG = Spec(
    "Turn W, P, R [deg]", -WORKPIECE_MOVE_MAX_DEG, WORKPIECE_MOVE_MAX_DEG, "deg", count=3
)
STEP_MM = Spec("Step [mm]", 0.0, JOG_STEP_MAX_MM, "mm", lo_open=True)
STEP_DEG = Spec("Step [deg]", 0.0, JOG_STEP_MAX_DEG, "deg", lo_open=True)
FILTER_LENGTH = Spec("Filter length [frames]", 1, FILTER_LENGTH_MAX, whole=True)
KP = Spec("Kp (X…R)", 0.0, KP_MAX, per_axis=True)
KI = Spec("Ki [1/s] (X…R)", 0.0, KI_MAX, "1/s", per_axis=True)
KD = Spec("Kd [s] (X…R)", 0.0, KD_MAX, "s", per_axis=True)
TOLERANCE_MM = Spec("Tolerance [mm]", TOLERANCE_POS[0] * 1e3, TOLERANCE_POS[1] * 1e3, "mm")
TOLERANCE_DEG = Spec(
    "Tolerance [deg]", math.degrees(TOLERANCE_ROT[0]), math.degrees(TOLERANCE_ROT[1]), "deg"
)
RUN = Spec("Run #", 1, whole=True)
VISITS = Spec("Visits / cycles", MIN_VISITS, MAX_VISITS, whole=True)
CANDIDATES = Spec("Configurations", MIN_SELECTED + 1, MAX_CANDIDATES, whole=True)
SELECTED = Spec("Identify from", MIN_SELECTED, MAX_CANDIDATES, whole=True)
FRAMES = Spec("Frames per pose", 1, MAX_FRAMES, whole=True)


@dataclass(frozen=True)
class ControlForm:
    """What the Control panel's widgets hold, parsed (gains per axis; mm and degrees)."""

    mode_label: str
    filter: str
    filter_length: int
    kp: tuple[float, ...]
    ki: tuple[float, ...]
    kd: tuple[float, ...]
    tolerance_mm: float
    tolerance_deg: float


def settings_from_form(form: ControlForm, base: DpcSettings) -> DpcSettings:
    """The settings the form describes (the rest from ``base``); the engine checks them."""
    modes = {label: mode for mode, label in MODE_LABELS.items()}
    if form.mode_label not in modes:
        raise InputError(f"mode {form.mode_label!r} invalid; allowed: {', '.join(modes)}")
    mode = modes[form.mode_label]
    assert mode in MODES
    if form.filter not in FILTERS:
        raise InputError(f"filter {form.filter!r} invalid; allowed: {', '.join(FILTERS)}")
    return replace(
        base,
        mode=cast(Mode, mode),
        filter=cast(FilterKind, form.filter),
        filter_length=form.filter_length,
        gains=PidGains(kp=list(form.kp), ki=list(form.ki), kd=list(form.kd)),
        tolerance_pos=form.tolerance_mm * 1e-3,
        tolerance_rot=math.radians(form.tolerance_deg),
    )


def options_from_form(
    noise_scale: float, error_scale: float, tracker_latency_ms: float, pc_latency_ms: float
) -> SimOptions:
    """Simulation settings from the Cell panel's fields (latencies in ms)."""
    return SimOptions(
        noise_scale=noise_scale,
        error_scale=error_scale,
        tracker_latency=tracker_latency_ms / 1e3,
        pc_latency=pc_latency_ms / 1e3,
    )
