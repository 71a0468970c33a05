"""The one runner every correction cycle goes through: frames, guards, verdict, actuation,
ending.

A cycle (`engine.dpc.strategy.Cycle`) supplies its estimate and its decision; the runner owns
everything a verdict and the robot's safety rest on, once for every cycle and every transport:

- every frame passes the guards of `engine.dpc.guards` (liveness, freshness, finiteness,
  frozen content, outliers); a stream that goes bad ends the cycle by name;
- every wait has a deadline on the stream's clock, which advances whatever the link does; a
  stream silent for `SILENCE_LIMIT` ends the cycle;
- a correction is sent only on frames exposed after the last one was executed, and
  "converged" is given only on an estimate that rests on such frames, with nothing in flight;
- the total correction stays inside the envelope (the first estimate's size plus the cell's
  margin, never beyond DPM's per-path limit), and the cycle ends before it would leave it;
- any alarm ends the cycle "alarm CODE: text"; any failure of the link ends it in the safe
  state (`engine.dpc.actuation.safe_end`), the original error kept as the cause.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from engine.dpc.actuation import Actuator, GuardedLink, LinkFault, safe_end
from engine.dpc.error import TaughtPose, catch_up, cycle_error
from engine.dpc.guards import Check, FrameGuard, StreamEnded
from engine.dpc.loop import CycleLog, CycleStopped, Observer, StopRequest
from engine.dpc.rest_estimate import CONFIDENCE
from engine.dpc.result import CycleResult
from engine.dpc.settings import DpcSettings
from engine.dpc.strategy import Cycle, Estimate, Execution, Observation
from engine.errors import ControllerAlarm, DpcError, InputError, RobotError, TrackerTimeout
from engine.geometry import apply_pose_error
from engine.interfaces import RobotLink, TrackerStream
from engine.tracker.frame import TrackerFrame

MODELS = ("tool", "workpiece")
# No frame at all for this long and the tracker's stream is down (a lost model still comes
# in frames, flagged): the cycle ends rather than wait out its timeout blind [s].
SILENCE_LIMIT = 1.0
# A call that takes this many times the link's usual time, and at least a frame period
# longer, stalled: when the controller acted on it is unknown within its duration.
STALL_FACTOR = 4.0
# After a correction is executed the arm still lags its command through the servo; frames
# may move by up to the correction for this many servo time constants more (e^-10 of the
# lag is left after them).
SETTLE_TAUS = 10.0


@dataclass(frozen=True)
class RunnerFacts:
    """What the runner needs of the cell (SI units).

    Attributes:
        rate: The tracker's frame rate [Hz].
        call_time: What one call to the controller takes [s].
        per_path: DPM's largest offset per path, per axis: no cycle's total goes beyond.
        margin: The envelope's margin over the first estimate's size, per axis.
        servo_tau: The arm's servo time constant [s].
        motion_rate: The fastest a correction moves the tool, per axis [m/s, rad/s] (DPM's
            per-period limits, or a corrective move's speeds).
    """

    rate: float
    call_time: float
    per_path: NDArray[np.float64]
    margin: NDArray[np.float64]
    servo_tau: float
    motion_rate: NDArray[np.float64]


class Judge:
    """The verdict on a cycle's estimates: converged once every axis is inside its tolerance
    (with the estimate's confidence bound, where it has one) for the dwell; diverged once the
    error has grown to ``divergence`` times its first size (in tolerances)."""

    def __init__(self, settings: DpcSettings) -> None:
        self.tol = settings.tolerance
        self.dwell = settings.dwell
        self.divergence = settings.divergence
        self.e0: float | None = None
        self.t_in_tol: float | None = None  # since when the estimates are inside

    def reset(self) -> None:
        """A lost model, a correction sent: the dwell starts again."""
        self.t_in_tol = None

    @staticmethod
    def bound(est: Estimate) -> NDArray[np.float64]:
        return np.zeros(6) if est.sigma is None else CONFIDENCE * est.sigma

    def __call__(self, t: float, est: Estimate, fresh: bool) -> tuple[str | None, bool]:
        """The verdict on ``est`` at ``t`` (None to go on) and whether it is inside; only an
        estimate on ``fresh`` frames may converge."""
        scaled = float((np.abs(est.mean) / self.tol).max())
        self.e0 = scaled if self.e0 is None else self.e0
        inside = bool(np.all(np.abs(est.mean) + self.bound(est) <= self.tol))
        ok = inside and fresh
        self.t_in_tol = (t if self.t_in_tol is None else self.t_in_tol) if ok else None
        if self.t_in_tol is not None and t - self.t_in_tol >= self.dwell - 1e-9:
            return "converged", inside
        if scaled > self.divergence * max(self.e0, 1.0):
            return f"diverged: error grew to {scaled:.1f} tolerances", inside
        return None, inside


class Envelope:
    """The bound on a cycle's total correction: per axis the first estimate's size plus the
    margin, never beyond the per-path limit."""

    def __init__(self, facts: RunnerFacts) -> None:
        self.facts = facts
        self.bound: NDArray[np.float64] | None = None
        self.total = np.zeros(6)

    def first(self, error: NDArray[np.float64]) -> None:
        if self.bound is None:
            self.bound = np.minimum(np.abs(error) + self.facts.margin, self.facts.per_path)

    def check(self, u: NDArray[np.float64]) -> None:
        """Refuse ``u`` if the total would leave the envelope.

        Raises:
            EnvelopeExceeded: Naming the axis, the total and the bound (mm or degrees).
        """
        assert self.bound is not None  # first() ran on the estimate that led to u
        after = np.abs(self.total + u)
        if np.all(after <= self.bound + 1e-12):
            return
        i = int(np.argmax(after - self.bound))
        unit, scale = ("mm", 1e3) if i < 3 else ("deg", 180 / np.pi)
        raise EnvelopeExceeded(
            f"envelope: the corrections would total {after[i] * scale:.3f} {unit} on "
            f"{'XYZWPR'[i]}, beyond the cycle's bound of {self.bound[i] * scale:.3f} {unit} "
            f"(the first error plus the margin, at most the per-path limit); nothing more sent"
        )

    def add(self, u: NDArray[np.float64]) -> None:
        self.total = self.total + u


class EnvelopeExceeded(DpcError):
    """A correction would take the total beyond the envelope."""


class PoseUnreachable(InputError):
    """The pose the first correction leads to is out of the robot's reach; nothing was sent."""


class CycleRunner:
    """Runs one cycle on a link and a stream.

    Args:
        link, stream: The robot and the tracker.
        taught, R_C_U: The desired relation, and the user frame's orientation in C.
        settings: Tolerances, dwell, timeout, divergence.
        facts: What the runner needs of the cell.
        observer, stop: As `engine.dpc.cycles.run_cycle`.
    """

    def __init__(
        self,
        link: RobotLink,
        stream: TrackerStream,
        taught: TaughtPose,
        R_C_U: NDArray[np.float64],
        settings: DpcSettings,
        facts: RunnerFacts,
        *,
        observer: Observer | None = None,
        stop: StopRequest | None = None,
    ) -> None:
        self.raw_link, self.link, self.stream = link, GuardedLink(link), stream
        self.taught, self.R_C_U, self.settings, self.facts = taught, R_C_U, settings, facts
        self.log = CycleLog(observer, stop)
        self.guard = FrameGuard(facts.rate)
        self.judge = Judge(settings)
        self.envelope = Envelope(facts)
        self.cycle: Cycle | None = None
        self.in_flight: Execution | None = None
        # Frames exposed before this cannot reflect the last correction: its send, plus the
        # call's time to reach the controller; after a stalled send, when it was seen done.
        self.t_fresh = -np.inf
        # The last correction while the arm may still move by it (until t_still).
        self.moving_u: NDArray[np.float64] | None = None
        self.t_still = -np.inf
        self.estimate: Estimate | None = None
        self.t_start = 0.0
        self.deadline = np.inf

    def run(self, cycle: Cycle, actuator: Actuator) -> CycleResult:
        """Run ``cycle`` through ``actuator`` to its end, and leave the robot safe.

        Raises:
            InputError: A correction the robot cannot take (a desired pose out of reach),
                refused before it was sent; the robot is left as after any end.
        """
        reason, cause, abnormal, refused = "timeout", None, False, None
        self.cycle = cycle
        try:
            actuator.begin()
            reason = self._loop(cycle, actuator)
        except CycleStopped as stopped:
            reason = str(stopped)
        except ControllerAlarm as alarm:
            reason, abnormal = f"alarm {alarm.code}: {alarm.message}", True
        except (StreamEnded, EnvelopeExceeded) as ended:
            reason, abnormal = str(ended), True
        except PoseUnreachable as exc:  # refused before anything was sent
            reason, refused = f"refused: {exc}", exc
        except LinkFault as fault:
            reason, abnormal, cause = f"link fault: {fault}", True, _cause(fault)
        except RobotError as no:  # the controller refused, without an alarm
            reason, abnormal, cause = f"controller: {no}", True, _cause(no)
        except Exception as exc:  # any other failure: still a named end, never a traceback
            reason, abnormal, cause = f"fault: {type(exc).__name__}: {exc}", True, _cause(exc)
        behind = self._alarm_behind(reason)
        if behind is not None:  # what stopped the arm is the cause, whatever the cycle saw next
            reason, abnormal = f"alarm {behind.code}: {behind.message}", True
        state, reason = self._end(actuator, reason, abnormal)
        if refused is not None:
            raise refused
        return self._result(reason, state, cause)

    def _alarm_behind(self, reason: str) -> ControllerAlarm | None:
        """An alarm the controller is in at an end that did not name one (the arm stopped by
        it, the cycle saw only the error it left, or an envelope); best effort: a link that is
        down answers nothing."""
        if reason.startswith(("alarm ", "link fault", "refused", "stopped")):
            return None
        return self.link.alarm_now()

    def _end(self, actuator: Actuator, reason: str, abnormal: bool) -> tuple[str, str]:
        """Leave the robot at rest (an orderly end) or held (any other); (state, reason)."""
        if not abnormal:
            try:
                actuator.finish(self.in_flight is not None)
                return "at rest", reason
            except ControllerAlarm as alarm:
                if reason == "converged":
                    reason = f"alarm {alarm.code}: {alarm.message}"
            except Exception as exc:  # the orderly end failed: hold
                reason = f"{reason}; ending failed: {exc}"
        return safe_end(self.raw_link, actuator.handshake(), self.stream), reason

    def _loop(self, cycle: Cycle, actuator: Actuator) -> str:
        """Frames until a verdict or an end; returns the reason."""
        self._start(cycle)
        while True:
            obs = self._next()
            if obs is None:
                return self._timed_out()
            actuator.heartbeat()
            if self.in_flight is not None:
                self._poll(actuator)
            est = cycle.step(obs, self.in_flight)
            if self.in_flight is not None:
                if self.in_flight.done:
                    self.in_flight = None
                elif est is None:
                    continue
            if not obs.tracked:
                self.judge.reset()
            if est is None or self.in_flight is not None:
                continue
            reason = self._judged(obs, est, cycle, actuator)
            if reason is not None:
                return reason

    def _timed_out(self) -> str:
        """The timeout, with what kept the verdict from being reached: the axis whose bound
        was furthest outside its tolerance (a model lost at the end says so instead)."""
        est = self.estimate
        if self.log.lost is not None or est is None or est.sigma is None:
            return "timeout"
        tol = self.settings.tolerance
        reach = np.abs(est.mean) + Judge.bound(est)
        i = int(np.argmax(reach / tol))
        if reach[i] <= tol[i]:
            return "timeout"
        unit, scale = ("mm", 1e3) if i < 3 else ("deg", 180 / np.pi)
        return (
            f"timeout: not confirmed inside the tolerance: on {'XYZWPR'[i]}, |error| + "
            f"{CONFIDENCE:g}σ = {reach[i] * scale:.3f} {unit} > {tol[i] * scale:.3f} {unit}"
        )

    def _start(self, cycle: Cycle) -> None:
        """The frames queued before the start go to the cycle as its backlog; the clock starts
        at the first frame after them."""
        stream = self.stream
        newest = stream.latest()
        backlog: list[TrackerFrame] = []
        # The queue is read within a second of the clock, whatever the stream returns (a
        # stream stuck on an old frame would never reach the newest).
        deadline = stream.now() + SILENCE_LIMIT
        if newest is None:
            catch_up(stream)
        else:
            while stream.now() < deadline:
                try:
                    frame = stream.next_frame(timeout=SILENCE_LIMIT)
                except TrackerTimeout:
                    raise StreamEnded(self._silent()) from None
                if self.guard.content(frame, MODELS) is Check.ACCEPT:
                    backlog.append(frame)
                if frame.index >= newest.index:
                    break
        cycle.begin(backlog)
        self.t_start = stream.now()
        self.deadline = self.t_start + self.settings.timeout

    def _next(self) -> Observation | None:
        """The next frame that passes the guards, or None at the cycle's timeout.

        Raises:
            StreamEnded: The stream went bad, or silent for `SILENCE_LIMIT`.
            CycleStopped: The operator's Stop.
        """
        while True:
            frame = self._read()
            if frame is None:
                return None
            self.log.stopped()
            check = self.guard.live(frame, self.stream.now())
            if check is Check.STALE:
                self.stream.drain()  # the whole queue waited with it
            if check is not Check.ACCEPT or self.guard.content(frame, MODELS) is not Check.ACCEPT:
                continue
            T_C_T, T_C_W = frame.pose("tool"), frame.pose("workpiece")
            self.log.seen(frame)
            if T_C_T is not None and T_C_W is not None:
                e = cycle_error(T_C_T, T_C_W, self.taught, self.R_C_U)
                motion = self._motion(frame)
                expected = None
                if motion is not None:
                    assert self.cycle is not None  # set by run()
                    expected = self.cycle.expected(frame.t_exposure)
                check = self.guard.consistent(e, frame.t_exposure, motion, expected)
                if check is Check.REJECT:
                    continue
                if check is Check.JUMP:
                    self._restart()
            return Observation(frame.t_delivery - self.t_start, frame, T_C_T, T_C_W)

    def _motion(self, frame: TrackerFrame) -> NDArray[np.float64] | None:
        """How the error can have moved since the last accepted frame, per axis: against the
        last correction, at its fastest rate, at most all of it (None at rest)."""
        resting = self.in_flight is None and frame.t_exposure >= self.t_still
        if self.moving_u is None or resting:
            return None
        dt = max(self.guard.since(frame.t_exposure), 0.0)
        u = self.moving_u
        return -np.sign(u) * np.minimum(np.abs(u), self.facts.motion_rate * dt)

    def _restart(self) -> None:
        """A jump the frames confirmed: the verdict and the cycle's estimates start again."""
        self.judge.reset()
        assert self.cycle is not None  # set by run()
        self.cycle.restart()

    def _read(self) -> TrackerFrame | None:
        left = self.deadline - self.stream.now()
        if left <= 0:
            return None
        try:
            return self.stream.next_frame(timeout=min(left, SILENCE_LIMIT))
        except TrackerTimeout:
            if self.stream.now() >= self.deadline:
                return None
            raise StreamEnded(self._silent()) from None

    @staticmethod
    def _silent() -> str:
        return f"tracker stream silent: no frame for {SILENCE_LIMIT:g} s"

    def _poll(self, actuator: Actuator) -> None:
        """Once a frame while a correction is in flight: is it executed?"""
        assert self.in_flight is not None
        if actuator.done():
            now = self.stream.now()
            if not self.in_flight.timed:
                self.t_fresh = now
            self.t_still = now + SETTLE_TAUS * self.facts.servo_tau
            self.in_flight = replace(self.in_flight, t_done=now)

    def _judged(
        self, obs: Observation, est: Estimate, cycle: Cycle, actuator: Actuator
    ) -> str | None:
        """The verdict on an estimate, and the correction it leads to; the reason to end, or
        None to go on."""
        self.estimate = est
        self.envelope.first(est.mean)
        fresh = est.newest >= self.t_fresh
        verdict, inside = self.judge(obs.t, est, fresh)
        if verdict == "converged":
            alarm = self.link.alarm()  # an alarm at rest is no convergence
            if alarm is not None:
                raise alarm
        if verdict is not None:
            self.log.estimate(obs.t, est.mean, np.zeros(6))
            return verdict
        u = cycle.decide(est, inside) if fresh else None
        self.log.estimate(obs.t, est.mean, np.zeros(6) if u is None else u)
        if u is not None:
            self._send(u, est, cycle, actuator)
        return None

    def _send(
        self, u: NDArray[np.float64], est: Estimate, cycle: Cycle, actuator: Actuator
    ) -> None:
        if not self.log.corrections:
            self._refuse_unreachable(est.mean)
        self.envelope.check(u)
        t0 = self.stream.now()
        actuator.send(u)
        took = self.stream.now() - t0
        call = self.facts.call_time
        timed = took <= max(STALL_FACTOR * call, call + 1 / self.facts.rate)
        self.t_fresh = t0 + call if timed else np.inf
        self.envelope.add(u)
        self.log.correction(u)
        self.judge.reset()
        self.in_flight = Execution(np.asarray(u, dtype=np.float64), t0, timed)
        self.moving_u = self.in_flight.u
        cycle.sent(self.in_flight)

    def _refuse_unreachable(self, error: NDArray[np.float64]) -> None:
        """Before the first correction: the pose that corrects ``error`` must be one the arm
        can stand at (the workpiece may have moved out of reach since it was taught).

        Raises:
            InputError: Naming why not; nothing has been sent.
        """
        link = self.link
        here = link.call("read pose", link.link.read_pose)
        target = apply_pose_error(here, error, np.eye(3))
        why = link.call("check reach", lambda: link.link.check_reach(target))
        if why is not None:
            raise PoseUnreachable(
                f"the desired pose is out of the robot's reach ({why}); nothing was sent: "
                f"move the workpiece back into the work envelope or teach the pose again"
            )

    def _result(self, reason: str, state: str, cause: str | None) -> CycleResult:
        est = self.estimate
        mean = np.full(6, np.nan) if est is None else est.mean
        return replace(
            self.log.result(reason, self.judge.t_in_tol, mean),
            bound=None if est is None or est.sigma is None else Judge.bound(est),
            basis="" if est is None else est.basis,
            safe_state=state,
            frames=self.guard.counts.as_record(),
            envelope=self.envelope.bound,
            cause=cause,
        )


def _cause(exc: BaseException) -> str:
    """The original error behind ``exc`` (its cause, if it has one), as type: message."""
    root = exc.__cause__ or exc
    return f"{type(root).__name__}: {root}"
