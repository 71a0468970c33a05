"""The suite's fault classes: seeded, inside their window, of the sizes the issue names."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.faults import (
    FAULT_CLASSES,
    Drop,
    Dropout,
    Event,
    Hooks,
    Occlusion,
    Outlier,
    Stall,
    Window,
)
from engine.geometry import log_so3

WINDOW = Window(10.0, 11.5)


class Cell:
    """What the hooks act on, recorded."""

    def __init__(self) -> None:
        self.calls: list[tuple] = []
        self.hooks = Hooks(
            alarm=lambda code, text: self.calls.append(("alarm", code, text)),
            estop=lambda: self.calls.append(("estop",)),
            bump=lambda T: self.calls.append(("bump", T)),
            targets={"tool": 8, "workpiece": 8},
        )


def draws(name: str, n: int = 200) -> list[list]:
    cell = Cell()
    return [
        FAULT_CLASSES[name](WINDOW, np.random.default_rng([k, 5]), cell.hooks) for k in range(n)
    ]


def test_window_of_a_cycle_is_inside_its_first_two_seconds() -> None:
    assert Window.of(4.0, 1.0) == Window(4.1, 4.9)
    assert Window.of(4.0, 30.0) == Window(4.2, 5.8)  # a long cycle: its first 2 s
    assert Window.of(4.0) == Window(4.2, 5.8)


@pytest.mark.parametrize("name", [n for n in FAULT_CLASSES if n != "none"])
def test_every_class_is_seeded_and_begins_inside_its_window(name: str) -> None:
    rng = [np.random.default_rng(3), np.random.default_rng(3)]
    a, b = (FAULT_CLASSES[name](WINDOW, r, Cell().hooks) for r in rng)
    assert [f.describe() for f in a] == [f.describe() for f in b]
    starts = [f.start for fs in draws(name, 50) for f in fs]
    assert starts and all(WINDOW.begin <= s <= WINDOW.end for s in starts)


def test_none_draws_no_fault() -> None:
    assert all(fs == [] for fs in draws("none", 5))


def test_stall_and_delay_hold_one_call_for_their_ranges() -> None:
    stalls = [f for fs in draws("stall") for f in fs]
    assert all(isinstance(f, Stall) and 1.0 <= f.seconds <= 3.0 for f in stalls)
    assert {f.after for f in stalls} == {False, True}
    delays = [f for fs in draws("delay") for f in fs]
    assert all(isinstance(f, Stall) and f.after and 0.5 <= f.seconds <= 2.0 for f in delays)


def test_drops_are_transient_or_for_good() -> None:
    assert all(isinstance(f, Drop) and 0.2 <= f.duration <= 5 for fs in draws("drop") for f in fs)
    assert all(f.duration == math.inf for fs in draws("drop_for_good") for f in fs)


def test_dropouts_span_a_tenth_of_a_second_to_ten_seconds() -> None:
    d = np.array([f.duration for fs in draws("dropout", 500) for f in fs])
    assert all(isinstance(f, Dropout) for fs in draws("dropout", 5) for f in fs)
    assert d.min() >= 0.1 and d.max() <= 10.0
    assert np.sum(d < 1.0) > 150 and np.sum(d > 1.0) > 150  # log-uniform: as many below 1 s


def test_occlusion_at_and_below_the_minimum() -> None:
    at = [f for fs in draws("occlusion_min") for f in fs]
    below = [f for fs in draws("occlusion_below") for f in fs]
    assert all(isinstance(f, Occlusion) and f.visible == 4 and f.duration == math.inf for f in at)
    assert all(f.visible == 3 and 1.0 <= f.duration <= 10.0 for f in below)
    assert all(sorted(f.order) == list(range(8)) for f in at + below)


@pytest.mark.parametrize(
    ("name", "size", "part"), [("outlier_mm", 5e-3, 0), ("outlier_deg", 0.0873, 3)]
)
def test_outlier_bursts_are_5_mm_or_5_degrees_over_1_to_5_frames(
    name: str, size: float, part: int
) -> None:
    bursts = [f for fs in draws(name) for f in fs]
    assert all(isinstance(f, Outlier) and 1 <= f.frames <= 5 for f in bursts)
    assert {f.frames for f in bursts} == {1, 2, 3, 4, 5} and {f.model for f in bursts} == {
        "tool",
        "workpiece",
    }
    for f in bursts:
        assert np.linalg.norm(f.offset[part : part + 3]) == pytest.approx(size, rel=1e-3)
        assert not f.offset[3 - part : 6 - part].any()


def test_the_alarm_class_raises_a_controller_alarm_or_the_estop() -> None:
    cell = Cell()
    for k in range(40):
        (event,) = FAULT_CLASSES["alarm"](WINDOW, np.random.default_rng(k), cell.hooks)
        assert isinstance(event, Event)
        event.action()
    kinds = {c[0] for c in cell.calls}
    assert kinds == {"alarm", "estop"}
    assert all(c[1] == "SRVO-050" for c in cell.calls if c[0] == "alarm")


@pytest.mark.parametrize(
    ("name", "mm", "deg"), [("bump_small", 1.0, 1.0), ("bump_large", 20.0, 0.0)]
)
def test_the_workpiece_is_bumped_by_the_named_amount(name: str, mm: float, deg: float) -> None:
    cell = Cell()
    for k in range(20):
        (event,) = FAULT_CLASSES[name](WINDOW, np.random.default_rng(k), cell.hooks)
        event.action()
    for _, T in cell.calls:
        assert np.linalg.norm(T[:3, 3]) * 1e3 == pytest.approx(mm)
        assert np.degrees(np.linalg.norm(log_so3(T[:3, :3]))) == pytest.approx(deg, abs=1e-9)


def test_stuck_and_backwards_last_for_good_and_frozen_one_second() -> None:
    assert all(
        f.duration == math.inf for n in ("stuck", "backwards") for fs in draws(n, 5) for f in fs
    )
    assert all(f.duration == 1.0 for fs in draws("frozen", 5) for f in fs)


def test_nan_inf_puts_nan_or_an_infinity_in_one_element_of_one_pose() -> None:
    corrupt = [f for fs in draws("nan_inf") for f in fs]
    values = {"nan" if math.isnan(f.value) else f.value for f in corrupt}
    assert values == {"nan", math.inf, -math.inf}
    assert all(0 <= f.element[0] < 3 and 0 <= f.element[1] < 4 for f in corrupt)
