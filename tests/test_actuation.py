"""The runner's link guard and safe end, against a link that fails on purpose."""

from __future__ import annotations

import pytest

from engine.dpc.actuation import RETRIES, RETRY_BUDGET, GuardedLink, LinkFault, safe_end
from engine.errors import ControllerAlarm, DpmRefused, RobotError


class Flaky:
    """Just the calls the tests make; each fails as told, counting its attempts."""

    def __init__(self, failures: list[BaseException | None], alarm: ControllerAlarm | None = None):
        self.failures, self.alarm_state, self.calls = failures, alarm, 0
        self.log: list[str] = []

    def read_pose(self) -> str:
        self.calls += 1
        failure = self.failures.pop(0) if self.failures else None
        if failure is not None:
            raise failure
        return "pose"

    def alarm(self) -> ControllerAlarm | None:
        return self.alarm_state

    def set_di(self, n: int, value: bool) -> None:
        self.log.append(f"DI[{n}]={value}")
        if n == 102:
            raise ConnectionResetError(104, "Connection reset by peer")

    def hold(self) -> None:
        self.log.append("hold")

    def dpm_disable(self) -> None:
        self.log.append("dpm off")


def test_a_transient_timeout_of_a_repeatable_call_is_retried() -> None:
    link = Flaky([TimeoutError("no answer"), None])
    guarded = GuardedLink(link)  # type: ignore[arg-type]
    assert guarded.call("read pose", link.read_pose) == "pose"
    assert link.calls == 2 and guarded.retries == 1


def test_retries_are_bounded_per_call_and_per_cycle() -> None:
    link = Flaky([TimeoutError("no answer")] * (RETRIES + 1))
    guarded = GuardedLink(link)  # type: ignore[arg-type]
    with pytest.raises(LinkFault, match="read pose: timed out") as info:
        guarded.call("read pose", link.read_pose)
    assert link.calls == RETRIES + 1 and isinstance(info.value.__cause__, TimeoutError)
    # The cycle's budget: once spent, the next timeout is not retried.
    guarded.retries = RETRY_BUDGET
    link.failures = [TimeoutError("no answer"), None]
    with pytest.raises(LinkFault):
        guarded.call("read pose", link.read_pose)


def test_a_call_that_must_not_repeat_is_never_retried() -> None:
    link = Flaky([TimeoutError("no answer"), None])
    guarded = GuardedLink(link)  # type: ignore[arg-type]
    with pytest.raises(LinkFault, match="DPM offset: timed out"):
        guarded.call("DPM offset", link.read_pose, repeatable=False)
    assert link.calls == 1


def test_the_oss_errors_become_a_link_fault_with_the_original_as_cause() -> None:
    reset = ConnectionResetError(104, "Connection reset by peer")
    link = Flaky([reset])
    with pytest.raises(LinkFault, match="ConnectionResetError") as info:
        GuardedLink(link).call("read pose", link.read_pose)  # type: ignore[arg-type]
    assert info.value.__cause__ is reset


def test_a_refusal_in_alarm_is_the_alarm() -> None:
    estop = ControllerAlarm("SRVO-001", "Operator panel E-stop")
    link = Flaky([DpmRefused("DPM offset refused: alarm SRVO-001 active")], alarm=estop)
    with pytest.raises(ControllerAlarm, match="SRVO-001"):
        GuardedLink(link).call("read pose", link.read_pose)  # type: ignore[arg-type]
    link = Flaky([RobotError("a motion is already in progress")])  # no alarm: the refusal
    with pytest.raises(RobotError, match="already in progress"):
        GuardedLink(link).call("read pose", link.read_pose)  # type: ignore[arg-type]


def test_the_safe_end_attempts_every_step_and_names_what_failed() -> None:
    link = Flaky([])
    state = safe_end(link, (101, 102))  # type: ignore[arg-type]
    # The handshake first, then HOLD and DPM off, each attempted although DI[102] failed.
    assert link.log == ["DI[101]=False", "DI[102]=False", "hold", "dpm off"]
    assert state.startswith("held: motion stopped, DPM off, handshake cleared NOT reached")
    assert "DI[102] off failed (ConnectionResetError" in state
    assert safe_end(link, (101,)) == "held: motion stopped, DPM off, handshake cleared"  # type: ignore[arg-type]
