"""A robot link with faults: any `RobotLink` wrapped, its calls stalled, dropped, timed out.

Outside a fault's window every call is forwarded unchanged. Time passes during a fault only
through ``wait(seconds)`` (the simulation's ``cell.advance``, a real link's ``time.sleep``):
the wrapper never imports the simulation, so a network transport is tested by the same suite.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable
from typing import Any

from numpy.typing import NDArray

from engine.errors import ControllerAlarm
from engine.faults.plan import Drop, FaultSchedule, LinkTimeout, Stall
from engine.interfaces import RobotLink

# A call refused by a dropped connection still costs the PC a round trip [s] (a retry loop
# advances the clock, so a loop that retries for ever ends on the watchdog, not in a spin).
FAIL_TIME = 0.01

# Called with a call's name and arguments once the wrapped link has executed it (the bench
# watches the DPM writes and the PR targets here).
LinkObserver = Callable[[str, tuple[Any, ...]], None]


class FaultyLink:
    """`engine.interfaces.RobotLink` around ``link``, injecting the link faults of ``faults``
    (`Stall`, `Drop`, `LinkTimeout`; its `Event` s fire at any call).

    Args:
        link: The link under test.
        faults: The run's schedule (shared with the `FaultyStream`, whose clock it reads).
        wait: How ``seconds`` pass during a stall or a timeout.
        fail_time: What a dropped call costs [s].
        observer: Told of every call the wrapped link executed.
    """

    def __init__(
        self,
        link: RobotLink,
        faults: FaultSchedule,
        *,
        wait: Callable[[float], None],
        fail_time: float = FAIL_TIME,
        observer: LinkObserver | None = None,
    ) -> None:
        self.link = link
        self.faults = faults
        self.wait = wait
        self.fail_time = fail_time
        self.observer = observer

    def _forward(self, name: str, args: tuple[Any, ...]) -> Any:
        result = getattr(self.link, name)(*args)
        if self.observer is not None:
            self.observer(name, args)
        return result

    def _call(self, name: str, *args: Any) -> Any:
        """One call through the faults due at its time."""
        t = self.faults.tick()
        drop = next((f for f in self.faults.of(Drop) if f.active(t)), None)
        if drop is not None:
            self.faults.hit(drop, t, f"{name} dropped")
            self.wait(self.fail_time)
            raise ConnectionResetError(f"link down: {name} not sent (connection reset)")
        timeout = next((f for f in self.faults.of(LinkTimeout) if self.faults.take(f, t)), None)
        if timeout is not None:
            self.faults.hit(timeout, t, f"{name} timed out" + " (executed)" * timeout.reached)
            if timeout.reached:  # the request was executed; only its reply is lost
                with contextlib.suppress(Exception):
                    self._forward(name, args)
            self.wait(timeout.seconds)
            raise TimeoutError(f"link: no reply to {name} within {timeout.seconds:g} s")
        stall = next((f for f in self.faults.of(Stall) if self.faults.take(f, t)), None)
        if stall is None:
            return self._forward(name, args)
        where = "after" if stall.after else "before"
        self.faults.hit(stall, t, f"{name} held {stall.seconds:.3g} s {where} the controller")
        if not stall.after:
            self.wait(stall.seconds)
        try:
            return self._forward(name, args)
        finally:
            if stall.after:
                self.wait(stall.seconds)

    def __getattr__(self, name: str) -> Any:
        """A method the protocol gains later goes through the same faults."""
        if name.startswith("_") or name in ("link", "faults"):
            raise AttributeError(name)
        attr = getattr(self.link, name)
        return (lambda *args: self._call(name, *args)) if callable(attr) else attr

    # -- the protocol, forwarded ----------------------------------------------------------

    def set_user_frame(self, n: int, T_B_U: NDArray) -> None:
        self._call("set_user_frame", n, T_B_U)

    def set_tool_frame(self, n: int, T_F_T: NDArray) -> None:
        self._call("set_tool_frame", n, T_F_T)

    def select_frames(self, uframe: int, utool: int) -> None:
        self._call("select_frames", uframe, utool)

    def read_pose(self) -> NDArray:
        return self._call("read_pose")

    def read_joints(self) -> NDArray:
        return self._call("read_joints")

    def write_pr(self, i: int, T_U_T: NDArray) -> None:
        self._call("write_pr", i, T_U_T)

    def check_reach(self, T_U_T: NDArray) -> str | None:
        return self._call("check_reach", T_U_T)

    def move_pr(self, i: int, speed: float) -> None:
        self._call("move_pr", i, speed)

    def motion_done(self) -> bool:
        return self._call("motion_done")

    def write_pr_joints(self, i: int, joints: NDArray) -> None:
        self._call("write_pr_joints", i, joints)

    def move_pr_joint(self, i: int, speed_fraction: float) -> None:
        self._call("move_pr_joint", i, speed_fraction)

    def dpm_enable(self) -> None:
        self._call("dpm_enable")

    def dpm_write(self, offset: NDArray) -> None:
        self._call("dpm_write", offset)

    def dpm_consumed(self) -> bool:
        return self._call("dpm_consumed")

    def dpm_disable(self) -> None:
        self._call("dpm_disable")

    def set_di(self, n: int, value: bool) -> None:
        self._call("set_di", n, value)

    def get_do(self, n: int) -> bool:
        return self._call("get_do", n)

    def hold(self) -> None:
        self._call("hold")

    def alarm(self) -> ControllerAlarm | None:
        return self._call("alarm")

    def reset(self) -> None:
        self._call("reset")
