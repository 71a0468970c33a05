"""FaultyLink: every call forwarded unchanged outside a fault, stalled, dropped or timed out
inside one, on a recording link with a hand-driven clock and on the simulated link."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from engine.faults import (
    Drop,
    Event,
    FaultSchedule,
    FaultyLink,
    Hang,
    LinkTimeout,
    Stall,
    Watchdog,
)
from engine.interfaces import RobotLink
from engine.sim.cell import SimCell
from engine.sim.links import SimRobotLink

LATENCY = 0.004  # [s] a call of the recording link


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t

    def advance(self, dt: float) -> None:
        self.t += dt


class RecordingLink:
    """A link that logs what reached it, and when, each call taking LATENCY."""

    def __init__(self, clock: Clock, latency: float = LATENCY) -> None:
        self.clock, self.latency = clock, latency
        self.log: list[tuple[float, str, tuple[Any, ...]]] = []
        self.pose = np.eye(4)

    def _reached(self, name: str, *args: Any) -> None:
        self.log.append((self.clock.t, name, args))
        self.clock.advance(self.latency)

    def read_pose(self) -> np.ndarray:
        self._reached("read_pose")
        return self.pose

    def dpm_write(self, offset: np.ndarray) -> None:
        self._reached("dpm_write", offset)

    def motion_done(self) -> bool:
        self._reached("motion_done")
        return False  # a move that never ends

    def extra(self, x: int) -> int:  # a method the protocol does not have (yet)
        self._reached("extra", x)
        return 2 * x


def faulty(faults: list, clock: Clock, **kw: Any) -> tuple[FaultyLink, RecordingLink]:
    inner = RecordingLink(clock)
    schedule = FaultSchedule(faults, clock, watchdog=kw.pop("watchdog", None))
    return FaultyLink(inner, schedule, wait=clock.advance, **kw), inner  # type: ignore[arg-type]


def test_outside_a_fault_every_call_is_forwarded_unchanged() -> None:
    clock = Clock()
    link, inner = faulty([Drop(10.0, 1.0)], clock)
    u = np.arange(6.0)
    assert link.read_pose() is inner.pose
    link.dpm_write(u)
    assert [(name, args) for _, name, args in inner.log] == [("read_pose", ()), ("dpm_write", (u,))]
    assert clock.t == pytest.approx(2 * LATENCY)


@pytest.mark.parametrize("after", [False, True])
def test_a_stall_holds_one_call_for_its_seconds(after: bool) -> None:
    clock = Clock()
    clock.t = 1.0
    link, inner = faulty([Stall(1.0, seconds=2.0, after=after)], clock)
    link.read_pose()
    reached = inner.log[0][0]
    assert reached == pytest.approx(1.0 if after else 3.0)  # before: it reaches the controller late
    assert clock.t == pytest.approx(3.0 + LATENCY)  # either way the PC waits S more for its reply
    link.read_pose()  # the next call is not held
    assert clock.t == pytest.approx(3.0 + 2 * LATENCY)


def test_a_stall_waits_for_its_start() -> None:
    clock = Clock()
    link, _ = faulty([Stall(0.5, seconds=2.0)], clock)
    for _ in range(3):
        link.read_pose()
    assert clock.t == pytest.approx(3 * LATENCY)  # every call before 0.5 s goes through


def test_a_drop_raises_connection_reset_inside_its_window_only() -> None:
    clock = Clock()
    link, inner = faulty([Drop(1.0, 0.5)], clock, fail_time=0.01)
    outcomes = []
    while clock.t < 2.0:
        t = clock.t
        try:
            link.read_pose()
            outcomes.append((t, "ok"))
        except ConnectionResetError:
            outcomes.append((t, "reset"))
    resets = [t for t, what in outcomes if what == "reset"]
    assert resets and min(resets) >= 1.0 and max(resets) < 1.5
    assert all(what == "ok" for t, what in outcomes if t < 1.0 or t >= 1.5)
    assert all(not 1.0 <= t < 1.5 for t, _, _ in inner.log)  # nothing reached the controller
    assert clock.t < 2.0 + 0.01 + LATENCY


def test_a_dropped_call_costs_its_fail_time() -> None:
    clock = Clock()
    link, _ = faulty([Drop(0.0, math.inf)], clock, fail_time=0.01)
    for _ in range(100):  # a retry loop advances the clock: the watchdog can end it
        with pytest.raises(ConnectionResetError):
            link.read_pose()
    assert clock.t == pytest.approx(1.0)


@pytest.mark.parametrize("reached", [False, True])
def test_a_timeout_raises_once_after_its_seconds(reached: bool) -> None:
    clock = Clock()
    link, inner = faulty([LinkTimeout(0.0, seconds=0.5, reached=reached)], clock)
    with pytest.raises(TimeoutError, match=r"dpm_write within 0\.5 s"):
        link.dpm_write(np.ones(6))
    assert [name for _, name, _ in inner.log] == (["dpm_write"] if reached else [])
    assert clock.t == pytest.approx(0.5 + (LATENCY if reached else 0.0))
    link.dpm_write(np.ones(6))  # transient: the next call goes through
    assert inner.log[-1][1] == "dpm_write"


def test_the_observer_sees_only_the_calls_the_link_executed() -> None:
    clock, seen = Clock(), []
    link, _ = faulty(
        [Drop(0.0, 0.1)], clock, fail_time=0.05, observer=lambda n, a: seen.append((n, a))
    )
    for k in range(4):
        try:
            link.dpm_write(np.full(6, k))
        except ConnectionResetError:
            pass
    assert [int(a[0][0]) for _, a in seen] == [2, 3]  # 0 and 1 fell in the drop


def test_events_fire_from_link_calls() -> None:
    clock, fired = Clock(), []
    link, _ = faulty([Event(0.01, action=lambda: fired.append(clock.t))], clock)
    for _ in range(5):
        link.read_pose()
    assert fired == [pytest.approx(3 * LATENCY)]  # the first call at or after 0.01 s


def test_a_method_the_protocol_gains_goes_through_the_same_faults() -> None:
    clock = Clock()
    link, _ = faulty([Drop(0.0, 1.0)], clock)
    with pytest.raises(ConnectionResetError, match="extra"):
        link.extra(3)
    clock.t = 2.0
    assert link.extra(3) == 6


def test_the_watchdog_ends_a_poll_loop_that_never_advances_the_clock() -> None:
    clock, wall = Clock(), Clock()
    inner = RecordingLink(clock, latency=0.0)  # a cell with no latency: time never passes
    inner.motion_done = lambda: wall.advance(1.0) or False  # type: ignore[method-assign]
    watchdog = Watchdog(math.inf, wall_limit=120.0, wall=wall)
    link = FaultyLink(inner, FaultSchedule([], clock, watchdog=watchdog), wait=clock.advance)  # type: ignore[arg-type]
    with pytest.raises(Hang):
        while not link.motion_done():
            pass
    assert clock.t == 0.0 and wall.t == pytest.approx(121.0)


def test_on_the_simulated_link_a_stall_passes_on_the_cell_clock() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    latency = cell.spec.controller.pc_latency
    schedule = FaultSchedule([Stall(0.0, seconds=1.5)], lambda: cell.now)
    link = FaultyLink(SimRobotLink(cell), schedule, wait=cell.advance)
    assert isinstance(link, RobotLink)
    t0 = cell.now
    T = link.read_pose()
    assert cell.now - t0 == pytest.approx(1.5 + latency)
    np.testing.assert_allclose(T, cell.controller.current_pose(), atol=1e-12)  # the arm at rest
    link.read_pose()
    assert cell.now - t0 == pytest.approx(1.5 + 2 * latency)
