"""The simulation clock: free-running or paced to a (fake) wall clock through one code path."""

from __future__ import annotations

import pytest

from engine.errors import SimError
from engine.sim.clock import SimClock


class FakeWall:
    def __init__(self) -> None:
        self.t = 100.0
        self.sleeps: list[float] = []

    def __call__(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.sleeps.append(dt)
        self.t += dt


def test_free_running_never_sleeps() -> None:
    wall = FakeWall()
    clock = SimClock(wall=wall, sleep=wall.sleep)
    clock.advance_to(5.0)
    assert clock.now == 5.0 and wall.sleeps == []


def test_paced_waits_for_the_wall_clock() -> None:
    wall = FakeWall()
    clock = SimClock(realtime=True, wall=wall, sleep=wall.sleep)
    clock.advance_to(0.5)
    assert sum(wall.sleeps) == pytest.approx(0.5)
    wall.t += 1.0  # the computation took longer than real time: no sleep, no catch-up sleep
    clock.advance_to(1.0)
    assert sum(wall.sleeps) == pytest.approx(0.5)


def test_speed_factor() -> None:
    wall = FakeWall()
    clock = SimClock(realtime=True, speed=4.0, wall=wall, sleep=wall.sleep)
    clock.advance_to(2.0)
    assert sum(wall.sleeps) == pytest.approx(0.5)


def test_never_backwards_and_bad_speed() -> None:
    clock = SimClock()
    clock.advance_to(2.0)
    clock.advance_to(1.0)
    assert clock.now == 2.0
    with pytest.raises(ValueError, match="speed"):
        SimClock(speed=0.0)


def test_pace_waits_without_moving_time() -> None:
    wall = FakeWall()
    clock = SimClock(realtime=True, wall=wall, sleep=wall.sleep)
    clock.pace(0.25)
    assert clock.now == 0.0 and sum(wall.sleeps) == pytest.approx(0.25)
    clock.advance_to(0.25)  # already due: no further wait
    assert sum(wall.sleeps) == pytest.approx(0.25)


def test_time_must_be_finite() -> None:
    with pytest.raises(SimError, match="finite"):
        SimClock().advance_to(float("nan"))
