"""How the runner's corrections reach the robot, and how a cycle leaves it safe.

`GuardedLink` is every call the runner makes to the controller: a transient timeout of a call
that can be repeated is retried within a budget, any other failure of the link (the OS's
included) becomes a `LinkFault` with the original as its cause, and a refusal while the
controller is in alarm becomes that alarm. `DpmActuator` (offsets through the TP program's
DPM tracking) and `PrActuator` (a position register and ``L PR[i] FINE``) send corrections;
`safe_end` brings the robot to the named safe state after any abnormal end: motion held, DPM
off, the handshake cleared, each step attempted even when the link is down.
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import IoMap
from engine.errors import ControllerAlarm, DpcError, RobotError, TrackerTimeout
from engine.geometry import apply_pose_error
from engine.interfaces import RobotLink, TrackerStream

R = TypeVar("R")

PR_INDEX = 10  # the position register the TP program moves to
# The TP program answers a handshake signal within a few interpolation periods; 2 s is far
# beyond that and still short enough for an operator waiting on it.
HANDSHAKE_TIMEOUT = 2.0
# A transient timeout of a call that can be repeated is retried this many times, and no more
# than RETRY_BUDGET times in one cycle: a link that keeps timing out is down.
RETRIES = 2
RETRY_BUDGET = 5
# After an orderly end, a move already sent completes within its planned time; past this the
# robot is held [s].
FINISH_TIMEOUT = 10.0
# How long a safe end keeps trying the steps that failed (a link that drops comes back within
# seconds or not at all: the fault suite's drops last 0.2-5 s) [s].
SAFE_END_TIMEOUT = 10.0


class LinkFault(DpcError):
    """The link to the controller failed (dropped, timed out, or answered nonsense)."""


class GuardedLink:
    """The runner's calls to a `RobotLink`: retried, mapped to named faults, alarms first.

    Args:
        link: The robot link.
    """

    def __init__(self, link: RobotLink) -> None:
        self.link = link
        self.retries = 0  # transient timeouts retried in this cycle

    def call(self, what: str, fn: Callable[[], R], *, repeatable: bool = True) -> R:
        """``fn()`` (a call named ``what``); a call that is not ``repeatable`` (a DPM offset
        is incremental, a move starts once) is never retried.

        Raises:
            ControllerAlarm: The controller is in alarm (raised by the call, or found after it
                refused).
            RobotError: The controller refused, without an alarm.
            LinkFault: The link failed; the original error is the cause.
        """
        attempt = 0
        while True:
            try:
                return fn()
            except ControllerAlarm:
                raise
            except RobotError as refused:
                alarm = self.alarm_now()
                if alarm is not None:
                    raise alarm from refused
                raise
            except TimeoutError as exc:
                attempt += 1
                if repeatable and attempt <= RETRIES and self.retries < RETRY_BUDGET:
                    self.retries += 1
                    continue
                raise LinkFault(f"{what}: timed out ({exc or 'no answer'})") from exc
            except DpcError:
                raise
            except Exception as exc:  # the OS's (connection reset, broken pipe) or a driver's
                raise LinkFault(f"{what}: {type(exc).__name__}: {exc}") from exc

    def alarm_now(self) -> ControllerAlarm | None:
        """The alarm the controller is in, if any, best effort: a link that is down answers
        nothing (None), and the failure that brought the caller here stands."""
        try:
            return self.link.alarm()
        except Exception:  # the link is down too: what the caller saw stands
            return None

    def alarm(self) -> ControllerAlarm | None:
        return self.call("alarm", self.link.alarm)


def wait_signal(
    link: GuardedLink, stream: TrackerStream, n: int, value: bool, timeout: float
) -> None:
    """Poll DO[n] once per tracker frame until it reads ``value``, ``timeout`` seconds at
    most on the stream's clock.

    Raises:
        ControllerAlarm: It did not, and the controller is in alarm (which stops its program).
        RobotError: It did not within ``timeout`` seconds.
    """
    deadline = stream.now() + timeout
    while link.call(f"DO[{n}]", lambda: link.link.get_do(n)) != value:
        left = deadline - stream.now()
        if left <= 0:
            alarm = link.alarm()
            if alarm is not None:  # an E-STOP, say: the TP program will never answer
                raise alarm
            raise RobotError(f"DO[{n}] did not become {value} within {timeout} s")
        try:
            stream.next_frame(timeout=left)
        except TrackerTimeout:
            pass  # the deadline is the handshake's: checked above


class Actuator:
    """How corrections reach the robot: `begin` before the first, `send` each, `done` polled
    once a frame while one is in flight, `finish` at an orderly end."""

    mode = ""

    def __init__(self, link: GuardedLink, stream: TrackerStream) -> None:
        self.link, self.stream = link, stream

    def begin(self) -> None:
        """Make the robot ready for corrections."""

    def send(self, u: NDArray[np.float64]) -> None:
        raise NotImplementedError

    def done(self) -> bool:
        raise NotImplementedError

    def finish(self, in_flight: bool) -> None:
        """An orderly end: let what was sent complete (``in_flight``), leave the robot at rest."""

    def handshake(self) -> tuple[int, ...]:
        """The DIs a safe end clears."""
        return ()

    def heartbeat(self) -> None:
        """Once a frame: tell the robot the PC is alive (where its program watches)."""


class DpmActuator(Actuator):
    """Offsets through DPM, inside the TP program's tracking (DI start / DO ready, DI finish)."""

    mode = "dpm"

    def __init__(self, link: GuardedLink, stream: TrackerStream, io: IoMap) -> None:
        super().__init__(link, stream)
        self.io = io
        self.beat = False

    def heartbeat(self) -> None:
        """Toggle DI[heartbeat]: the TP program ends tracking if it stops (its watchdog)."""
        self.beat = not self.beat
        n, beat = self.io.di_heartbeat, self.beat
        self.link.call(f"DI[{n}]", lambda: self.link.link.set_di(n, beat))

    def begin(self) -> None:
        link, io = self.link, self.io
        link.call(f"DI[{io.di_finish}]", lambda: link.link.set_di(io.di_finish, False))
        link.call(f"DI[{io.di_start}]", lambda: link.link.set_di(io.di_start, True))
        wait_signal(link, self.stream, io.do_ready, True, HANDSHAKE_TIMEOUT)

    def send(self, u: NDArray[np.float64]) -> None:
        self.link.call("DPM offset", lambda: self.link.link.dpm_write(u), repeatable=False)

    def done(self) -> bool:
        return self.link.call("DPM consumed", self.link.link.dpm_consumed)

    def finish(self, in_flight: bool) -> None:
        """DI finish: the TP program ends tracking once the offsets are consumed and the arm
        is at rest (DO ready off); then both DIs cleared."""
        link, io = self.link, self.io
        link.call(f"DI[{io.di_finish}]", lambda: link.link.set_di(io.di_finish, True))
        wait_signal(link, self.stream, io.do_ready, False, HANDSHAKE_TIMEOUT)
        for n in (io.di_start, io.di_finish):
            link.call(f"DI[{n}]", lambda n=n: link.link.set_di(n, False))  # type: ignore[misc]

    def handshake(self) -> tuple[int, ...]:
        return (self.io.di_start, self.io.di_finish, self.io.di_heartbeat)


class PrActuator(Actuator):
    """A corrected position register and ``L PR[i] speed FINE``."""

    mode = "pr"

    def __init__(self, link: GuardedLink, stream: TrackerStream, speed: float) -> None:
        super().__init__(link, stream)
        self.speed = speed  # [m/s]

    def send(self, u: NDArray[np.float64]) -> None:
        link = self.link
        here = link.call("read pose", link.link.read_pose)
        target = apply_pose_error(here, u, np.eye(3))
        link.call(f"PR[{PR_INDEX}]", lambda: link.link.write_pr(PR_INDEX, target))
        link.call(
            f"L PR[{PR_INDEX}]", lambda: link.link.move_pr(PR_INDEX, self.speed), repeatable=False
        )

    def done(self) -> bool:
        return self.link.call("motion done", self.link.link.motion_done)

    def finish(self, in_flight: bool) -> None:
        """A move already sent completes (within `FINISH_TIMEOUT`, else `RobotError`)."""
        if not in_flight:
            return
        deadline = self.stream.now() + FINISH_TIMEOUT
        while not self.done():
            left = deadline - self.stream.now()
            if left <= 0:
                raise RobotError(f"the corrective move did not complete within {FINISH_TIMEOUT} s")
            try:
                self.stream.next_frame(timeout=left)
            except TrackerTimeout:
                pass


def safe_end(
    link: RobotLink,
    handshake: tuple[int, ...],
    stream: TrackerStream | None = None,
    timeout: float = SAFE_END_TIMEOUT,
) -> str:
    """Bring the robot to the safe state after an abnormal end: the handshake's DIs cleared,
    motion held (HOLD), DPM tracking off — each step attempted whatever the others did, and
    the ones that failed (a link down for a while) tried again once a frame for ``timeout``
    seconds on the ``stream``'s clock. Returns the state reached, in words, naming any step
    that still failed (the TP program's watchdog then ends tracking on the robot's side)."""
    # The handshake first, so that the TP program cannot start tracking once the arm stops.
    steps: dict[str, Callable[[], None]] = {
        f"DI[{n}] off": functools.partial(link.set_di, n, False) for n in handshake
    }
    steps |= {"hold": link.hold, "DPM off": link.dpm_disable}
    failed = _attempt(steps)
    deadline = None if stream is None else stream.now() + timeout
    while failed and stream is not None and deadline is not None:
        left = deadline - stream.now()
        if left <= 0:
            break
        with contextlib.suppress(TrackerTimeout):
            stream.next_frame(timeout=left)
        failed = _attempt({what: steps[what] for what in failed})
    state = "held: motion stopped, DPM off" + (", handshake cleared" if handshake else "")
    if not failed:
        return state
    return f"{state} NOT reached: " + "; ".join(f"{w} failed ({e})" for w, e in failed.items())


def _attempt(steps: dict[str, Callable[[], None]]) -> dict[str, str]:
    """Each step tried once, in order; those that failed, with why."""
    failed: dict[str, str] = {}
    for what, fn in steps.items():
        try:
            fn()
        except Exception as exc:  # every step is attempted; the failure is named
            failed[what] = f"{type(exc).__name__}: {exc}"
    return failed


@contextmanager
def dpm_tracking(link: RobotLink, stream: TrackerStream, io: IoMap) -> Iterator[DpmActuator]:
    """DPM tracking for the duration of the block, for a script or a test that writes its own
    offsets: the handshake started, and at the end finished (or, if that fails, the safe
    end)."""
    actuator = DpmActuator(GuardedLink(link), stream, io)
    actuator.begin()
    try:
        yield actuator
    finally:
        try:
            actuator.finish(False)
        except Exception:
            safe_end(link, actuator.handshake(), stream)
            raise
