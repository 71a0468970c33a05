"""The fault classes of the suite (issue 11): each a seeded draw of one run's faults.

A class draws its faults from a `Window` on the stream's clock (where they begin: a seeded
time in it), a random generator and the `Hooks` the bench gives (the events that act on the
cell beyond the two boundaries: an alarm, an E-STOP, the workpiece bumped).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.faults.plan import (
    Backwards,
    Corrupt,
    Drop,
    Dropout,
    Event,
    Fault,
    Frozen,
    LinkTimeout,
    Occlusion,
    Outlier,
    Stall,
    Stuck,
)
from engine.geometry import exp_so3, make_transform
from engine.tracker.frame import MIN_TARGETS

MM, DEG = 1e-3, math.pi / 180
START = 2.0  # [s] a fault begins within the cycle's first seconds (`Window.of`)
COLLISION = ("SRVO-050", "Collision Detect alarm (G:1 A:3)")  # the alarm class's controller alarm


@dataclass(frozen=True)
class Hooks:
    """What a fault class may do to the cell beyond the two boundaries (the bench's callbacks).

    Attributes:
        alarm: Raise a controller alarm (code, text) from outside the PC's requests.
        estop: Press the E-STOP.
        bump: Move the workpiece by a 4x4 displacement in its own frame.
        targets: How many targets each model has.
    """

    alarm: Callable[[str, str], None]
    estop: Callable[[], None]
    bump: Callable[[NDArray[np.float64]], None]
    targets: Mapping[str, int]


@dataclass(frozen=True)
class Window:
    """Where faults begin: from ``begin`` to ``end`` [s] on the stream's clock."""

    begin: float
    end: float

    @classmethod
    def of(cls, t0: float, duration: float = START) -> Window:
        """Inside a cycle that starts at ``t0`` and lasts ``duration`` [s] (as it does without
        faults; at most its first `START` seconds): from a tenth of that to nine tenths, so
        that a fault lands while the cycle runs, the verdict included."""
        d = min(max(duration, 0.0), START)
        return cls(t0 + 0.1 * d, t0 + 0.9 * d)


Draw = Callable[[Window, np.random.Generator, Hooks], list[Fault]]


def _start(window: Window, rng: np.random.Generator) -> float:
    return float(rng.uniform(window.begin, window.end))


def _direction(rng: np.random.Generator) -> NDArray[np.float64]:
    v = rng.normal(size=3)
    return np.asarray(v / np.linalg.norm(v), dtype=np.float64)


def _model(rng: np.random.Generator) -> str:
    return "tool" if rng.random() < 0.5 else "workpiece"


def stall(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """One call held 1–3 s (a PC stall), before it reaches the controller or after."""
    return [
        Stall(_start(window, rng), seconds=float(rng.uniform(1.0, 3.0)), after=rng.random() < 0.5)
    ]


def delay(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """One call's reply 0.5–2 s late."""
    return [Stall(_start(window, rng), seconds=float(rng.uniform(0.5, 2.0)), after=True)]


def drop(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """The link down for 0.2–5 s: every call raises ConnectionResetError."""
    return [Drop(_start(window, rng), float(rng.uniform(0.2, 5.0)))]


def drop_for_good(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """The link down for good."""
    return [Drop(_start(window, rng), math.inf)]


def timeout(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """One call's TimeoutError after 0.1–1 s, the request executed or not (transient)."""
    seconds = float(rng.uniform(0.1, 1.0))
    return [LinkTimeout(_start(window, rng), seconds=seconds, reached=rng.random() < 0.5)]


def alarm(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """A controller alarm (collision detected) or the E-STOP, at a time."""
    if rng.random() < 0.5:
        return [Event(_start(window, rng), action=hooks.estop, name="E-STOP")]
    code, text = COLLISION
    return [Event(_start(window, rng), action=lambda: hooks.alarm(code, text), name=code)]


def dropout(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """No frame for 0.1–10 s (log-uniform)."""
    return [Dropout(_start(window, rng), float(np.exp(rng.uniform(np.log(0.1), np.log(10.0)))))]


def _occlusion(
    window: Window, rng: np.random.Generator, hooks: Hooks, visible: int, duration: float
) -> list[Fault]:
    order = tuple(int(i) for i in rng.permutation(hooks.targets["tool"]))
    return [Occlusion(_start(window, rng), duration, model="tool", visible=visible, order=order)]


def occlusion_min(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """Tool targets hidden, the minimum of 4 left, for the rest of the run."""
    return _occlusion(window, rng, hooks, MIN_TARGETS, math.inf)


def occlusion_below(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """Tool targets hidden, 3 left (the model lost), for 1–10 s."""
    return _occlusion(window, rng, hooks, MIN_TARGETS - 1, float(rng.uniform(1.0, 10.0)))


def nan_inf(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """NaN, +inf or -inf in one element of one pose of one frame."""
    value = float(rng.choice([math.nan, math.inf, -math.inf]))
    element = (int(rng.integers(3)), int(rng.integers(4)))
    return [Corrupt(_start(window, rng), model=_model(rng), value=value, element=element)]


def _outlier(window: Window, rng: np.random.Generator, offset: NDArray[np.float64]) -> list[Fault]:
    frames = int(rng.integers(1, 6))
    return [Outlier(_start(window, rng), model=_model(rng), frames=frames, offset=offset)]


def outlier_mm(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """A burst of 1–5 frames with the tool or the workpiece 5 mm off."""
    return _outlier(window, rng, np.concatenate([5 * MM * _direction(rng), np.zeros(3)]))


def outlier_deg(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """A burst of 1–5 frames with the tool or the workpiece turned 5°."""
    return _outlier(window, rng, np.concatenate([np.zeros(3), 5 * DEG * _direction(rng)]))


def frozen(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """The poses of one frame repeated for 1 s, timestamps fresh."""
    return [Frozen(_start(window, rng), 1.0)]


def stuck(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """The same frame (index, timestamps) returned for good, time passing."""
    return [Stuck(_start(window, rng), math.inf)]


def backwards(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """Timestamps running backwards for good."""
    return [Backwards(_start(window, rng), math.inf)]


def _bump(
    window: Window, rng: np.random.Generator, hooks: Hooks, T: NDArray[np.float64]
) -> list[Fault]:
    return [Event(_start(window, rng), action=lambda: hooks.bump(T), name="workpiece bumped")]


def bump_small(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """The workpiece bumped 1 mm and 1° (random directions, in its own frame)."""
    T = make_transform(exp_so3(1 * DEG * _direction(rng)), 1 * MM * _direction(rng))
    return _bump(window, rng, hooks, T)


def bump_large(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """The workpiece bumped 20 mm (a random direction)."""
    return _bump(window, rng, hooks, make_transform(np.eye(3), 20 * MM * _direction(rng)))


def none(window: Window, rng: np.random.Generator, hooks: Hooks) -> list[Fault]:
    """No fault: the baseline row."""
    return []


FAULT_CLASSES: dict[str, Draw] = {
    "none": none,
    "stall": stall,
    "delay": delay,
    "drop": drop,
    "drop_for_good": drop_for_good,
    "timeout": timeout,
    "alarm": alarm,
    "dropout": dropout,
    "occlusion_min": occlusion_min,
    "occlusion_below": occlusion_below,
    "nan_inf": nan_inf,
    "outlier_mm": outlier_mm,
    "outlier_deg": outlier_deg,
    "frozen": frozen,
    "stuck": stuck,
    "backwards": backwards,
    "bump_small": bump_small,
    "bump_large": bump_large,
}
