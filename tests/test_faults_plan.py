"""The faults' windows, the schedule that fires events once, and the watchdog."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.errors import InputError
from engine.faults import Drop, Event, FaultSchedule, Hang, Outlier, Stall, Watchdog


class Clock:
    """A hand-driven clock [s]."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def test_a_window_holds_from_its_start_for_its_duration() -> None:
    drop = Drop(2.0, 0.5)
    assert [drop.active(t) for t in (1.999, 2.0, 2.499, 2.5)] == [False, True, True, False]
    assert Drop(2.0, math.inf).active(1e9)
    assert not Stall(2.0).active(2.0)  # a one-shot fault has no window


@pytest.mark.parametrize(
    ("start", "duration"), [(math.nan, 1.0), (math.inf, 1.0), (0.0, -1.0), (0.0, math.nan)]
)
def test_a_fault_refuses_a_start_or_duration_no_clock_has(start: float, duration: float) -> None:
    with pytest.raises(InputError, match="start"):
        Drop(start, duration)


def test_an_event_fires_once_at_the_first_call_at_or_after_its_start() -> None:
    clock, fired = Clock(), []
    event = Event(1.0, action=lambda: fired.append(clock.t), name="bump")
    schedule = FaultSchedule([event], clock)
    for t in (0.0, 0.5, 1.2, 1.3, 5.0):
        clock.t = t
        schedule.tick()
    assert fired == [1.2]
    assert schedule.hits == [(1.2, "Event: bump")]


def test_a_one_shot_fault_is_taken_once() -> None:
    stall = Stall(1.0, seconds=2.0)
    schedule = FaultSchedule([stall], Clock())
    assert [schedule.take(stall, t) for t in (0.5, 1.0, 1.5)] == [False, True, False]


def test_the_schedule_sorts_faults_by_kind() -> None:
    a, b, c = Drop(0.0, 1.0), Stall(0.0), Drop(3.0, 1.0)
    schedule = FaultSchedule([a, b, c], Clock())
    assert schedule.of(Drop) == [a, c] and schedule.of(Stall) == [b]


def test_describe_names_the_fault_its_start_and_its_parameters() -> None:
    burst = Outlier(12.5, model="workpiece", frames=3, offset=np.array([5e-3, 0, 0, 0, 0, 0]))
    assert burst.describe(t0=12.0) == (
        "Outlier(+0.50 s, model=workpiece, frames=3, offset=[0.005, 0.0, 0.0, 0.0, 0.0, 0.0])"
    )
    assert Drop(3.0, math.inf).describe() == "Drop(+3.00 s, for inf s)"


def test_the_watchdog_raises_hang_past_its_deadline_on_the_stream_clock() -> None:
    clock = Clock()
    schedule = FaultSchedule([], clock, watchdog=Watchdog(10.0, wall=lambda: 0.0))
    clock.t = 10.0
    schedule.tick()  # at the deadline: still running
    clock.t = 10.001
    with pytest.raises(Hang, match=r"deadline 10\.0 s"):
        schedule.tick()
    clock.t = 0.0  # once fired it stays fired: a cycle's clean-up cannot go on
    with pytest.raises(Hang):
        schedule.tick()


def test_the_watchdog_raises_hang_on_a_loop_whose_clock_never_advances() -> None:
    wall = Clock()
    watchdog = Watchdog(math.inf, wall_limit=120.0, wall=wall)
    schedule = FaultSchedule([], Clock(), watchdog=watchdog)
    calls = 0
    with pytest.raises(Hang, match="120 s of wall clock"):
        while True:  # the loop under test: it never ends by itself
            schedule.tick()
            calls += 1
            wall.t += 1.0  # each call costs a second of wall clock, none of the stream's
    assert calls == 121  # the calls at 0, 1, … 120 s of wall clock; the next one hangs


def test_hang_is_not_an_exception_a_cycle_would_catch() -> None:
    assert not issubclass(Hang, Exception) and issubclass(Hang, BaseException)


def test_the_watchdog_refuses_a_deadline_that_is_not_a_number() -> None:
    with pytest.raises(InputError, match="deadline"):
        Watchdog(math.nan)
    with pytest.raises(InputError, match="wall limit"):
        Watchdog(1.0, wall_limit=0.0)
