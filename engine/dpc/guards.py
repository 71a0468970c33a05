"""The runner's guards on the tracker's frames: liveness, freshness, finiteness, frozen
content and outliers, the same for every cycle and every transport.

A frame reaches a cycle only if it passes them; a guard that sees the stream itself go bad
ends the cycle by name (`StreamEnded`). Each is a fact of a real tracker, not a tuning:

- *liveness*: frames come with increasing indices and exposure times; a repeated frame or a
  time going backwards is not a new measurement;
- *freshness*: a frame that waited in the PC's queue longer than a frame period and a half (the
  reader stalled) no longer says where the arm is: it and the rest of the queue are dropped;
- *finiteness*: NaN or inf in a pose is no measurement;
- *frozen content*: a tracker never measures the same noisy pose twice: a pose repeated bit for
  bit is a stream re-sending its last frame;
- *outliers*: between two frames the error moves by its noise, plus at most what the
  correction in flight can move the arm in the time between them; a frame beyond that is
  rejected and counted, and only a jump that the following
  frames confirm (a workpiece bumped) is accepted, as a discontinuity the estimates restart at.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from enum import Enum

import numpy as np
from numpy.typing import NDArray

from engine.errors import DpcError
from engine.tracker.frame import TrackerFrame

# A frame read more than this many frame periods after it was delivered waited behind a
# stalled reader (a frame is normally read within a link call's latency of its delivery).
STALE_PERIODS = 1.5
NOT_LIVE_LIMIT = 3  # consecutive repeated or time-reversed frames: the stream is stale
FROZEN_LIMIT = 3  # consecutive frames whose poses repeat the last bit for bit
INVALID_LIMIT = 10  # consecutive frames with NaN or inf in a pose (0.34 s at 29 Hz)
# Outliers: the gate on the change of the error between two frames, in units of one frame's
# noise, per axis (the difference of two frames has √2 times a frame's σ; 6 of those is a
# chance of 2e-9 per axis and frame for Gaussian noise).
OUTLIER_SIGMAS = 6.0 * np.sqrt(2.0)
# A jump is believed (a workpiece bumped) once this many frames in a row agree with it and
# not with what came before: longer than an outlier burst of the tracker (a reflection, a
# target half hidden: a few frames); a run of this many that never agree ends the cycle.
JUMP_CONFIRM = 10
OUTLIER_LIMIT = 20
# One frame's noise of the error until the stream has shown its own (its raw, unaveraged
# error: 0.02–0.14 mm and 0.02–0.04° per axis on the two cells): generous, so that the
# first frames are never taken for outliers.
INITIAL_NOISE = np.array([0.3e-3] * 3 + [np.radians(0.1)] * 3)
# The noise is the median of the last NOISE_WINDOW frame-to-frame differences at rest (3 s),
# once there are MIN_NOISE_SAMPLES of them (1 s; INITIAL_NOISE before): the median of 29 is
# within ±20 % of the truth (one standard deviation), of 87 within ±12 %, so the gate is
# rarely below 4.5 σ of a difference (4e-6 per axis and frame for Gaussian noise).
NOISE_WINDOW = 87
MIN_NOISE_SAMPLES = 29
NOISE_REFRESH = 8
# median |d| of a normal difference d of two frames, in units of one frame's σ: 0.6745·√2
MEDIAN_ABS_DIFF = 0.6745 * np.sqrt(2.0)


class StreamEnded(DpcError):
    """The tracker's stream cannot be trusted any more; the message is the cycle's reason."""


class Check(Enum):
    """What the guard makes of one frame."""

    ACCEPT = "accept"
    REJECT = "reject"  # not used; counted
    JUMP = "jump"  # accepted, after a confirmed jump: what came before no longer counts
    STALE = "stale"  # it and the frames queued with it dropped


@dataclass
class FrameCounts:
    """Frames the guards kept from the cycle, by why (the result reports them)."""

    stale: int = 0
    not_live: int = 0
    invalid: int = 0
    frozen: int = 0
    outliers: int = 0
    jumps: int = 0

    def as_record(self) -> dict[str, int]:
        return dict(self.__dict__)


@dataclass
class _Run:
    """Consecutive frames of one kind of fault."""

    n: int = 0

    def hit(self, limit: int, why: str) -> None:
        self.n += 1
        if self.n >= limit:
            raise StreamEnded(why)


@dataclass
class FrameGuard:
    """The guards, applied to each frame in the order read.

    Args:
        rate: The tracker's frame rate [Hz].
    """

    rate: float
    counts: FrameCounts = field(default_factory=FrameCounts)
    _last: TrackerFrame | None = None
    _not_live: _Run = field(default_factory=_Run)
    _frozen: _Run = field(default_factory=_Run)
    _invalid: _Run = field(default_factory=_Run)
    _poses: tuple[NDArray[np.float64] | None, ...] = ()
    _ref: NDArray[np.float64] | None = None  # the last accepted error
    _t_ref: float = 0.0  # its exposure [s]
    _rejected: list[NDArray[np.float64]] = field(default_factory=list)
    _diffs: deque[NDArray[np.float64]] = field(default_factory=lambda: deque(maxlen=NOISE_WINDOW))
    _noise: NDArray[np.float64] | None = None
    _fresh: int = 0  # differences since the noise was taken

    def live(self, frame: TrackerFrame, now: float) -> Check:
        """Liveness and freshness of a frame just read at ``now`` [s].

        Raises:
            StreamEnded: The stream repeats itself or runs backwards.
        """
        last = self._last
        if last is not None and (
            frame.index <= last.index
            or frame.t_exposure <= last.t_exposure
            or frame.t_delivery < last.t_delivery
        ):
            self.counts.not_live += 1
            what = "repeats a frame" if frame.index == last.index else "runs backwards"
            self._not_live.hit(
                NOT_LIVE_LIMIT,
                f"tracker stream stale: it {what} (frame {frame.index} at "
                f"{frame.t_exposure:.3f} s after frame {last.index} at {last.t_exposure:.3f} s)",
            )
            return Check.REJECT
        self._not_live.n = 0
        self._last = frame
        if now - frame.t_delivery > STALE_PERIODS / self.rate:
            self.counts.stale += 1
            return Check.STALE
        return Check.ACCEPT

    def content(self, frame: TrackerFrame, names: tuple[str, ...]) -> Check:
        """Finiteness and frozen content of the poses ``names`` (those not lost).

        Raises:
            StreamEnded: Invalid or frozen poses for too many frames in a row.
        """
        poses = tuple(frame.pose(n) for n in names)
        if any(T is not None and not np.isfinite(T).all() for T in poses):
            self.counts.invalid += 1
            self._invalid.hit(
                INVALID_LIMIT,
                f"tracker stream invalid: {self._invalid.n + 1} frames in a row with NaN or inf "
                f"in a pose",
            )
            return Check.REJECT
        self._invalid.n = 0
        previous, self._poses = self._poses, poses
        if any(
            T is not None and P is not None and np.array_equal(T, P)
            for T, P in zip(poses, previous, strict=False)
        ):
            self.counts.frozen += 1
            self._frozen.hit(
                FROZEN_LIMIT,
                f"tracker stream stale: poses repeated bit for bit over {FROZEN_LIMIT} frames "
                f"(a tracker never measures the same noisy pose twice)",
            )
            return Check.REJECT
        self._frozen.n = 0
        return Check.ACCEPT

    def noise(self) -> NDArray[np.float64]:
        """One frame's noise of the raw error per axis, as the stream has shown it at rest
        (taken afresh every `NOISE_REFRESH` differences: a median is the guard's costliest
        step, and the noise does not change from frame to frame)."""
        if len(self._diffs) < MIN_NOISE_SAMPLES:
            return INITIAL_NOISE
        if self._noise is None or self._fresh >= NOISE_REFRESH:
            median = np.median(np.abs(np.array(self._diffs)), axis=0)
            self._noise, self._fresh = median / MEDIAN_ABS_DIFF, 0
        return self._noise

    def consistent(
        self,
        e: NDArray[np.float64],
        t: float,
        motion: NDArray[np.float64] | None = None,
        expected: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None,
    ) -> Check:
        """Whether the raw error ``e`` of a frame exposed at ``t`` [s] is consistent with the
        last accepted one: within the noise gate, plus what the arm can have moved since
        (``motion``: per axis, signed as the error moves under the correction in flight, the
        most it can have moved over that time [m, rad]; None when it is at rest). A
        correction moves each axis one way only (DPM's ramps and the servo's first-order lag
        never overshoot; a linear move neither), so the gate widens on that side only. With
        the cycle's model of the motion (``expected``: a center and a width per axis), the
        frame is judged against it instead.

        Raises:
            StreamEnded: `OUTLIER_LIMIT` frames in a row rejected without agreeing on a jump.
        """
        if self._ref is None:
            self._ref, self._t_ref = e, t
            return Check.ACCEPT
        gate = OUTLIER_SIGMAS * self.noise()
        d = e - self._ref
        lo, hi = -gate, gate.copy()
        if expected is not None:
            center, width = expected
            lo, hi = center - self._ref - gate - width, center - self._ref + gate + width
        elif motion is not None:
            lo, hi = lo + np.minimum(motion, 0.0), hi + np.maximum(motion, 0.0)
        if np.all((lo <= d) & (d <= hi)):
            if motion is None and expected is None:
                self._diffs.append(d)
                self._fresh += 1
            self._ref, self._t_ref, self._rejected = e, t, []
            return Check.ACCEPT
        self.counts.outliers += 1
        self._rejected.append(e)
        tail = np.array(self._rejected[-JUMP_CONFIRM:])
        if len(tail) == JUMP_CONFIRM and np.all(np.abs(tail - np.median(tail, axis=0)) <= gate):
            self.counts.jumps += 1
            self.counts.outliers -= JUMP_CONFIRM
            self._ref, self._t_ref, self._rejected = e, t, []
            return Check.JUMP
        if len(self._rejected) >= OUTLIER_LIMIT:
            worst = np.maximum(d / hi, d / lo)
            axis = "XYZWPR"[int(np.argmax(worst))]
            raise StreamEnded(
                f"tracker outliers: {len(self._rejected)} frames in a row inconsistent with "
                f"the estimate and the noise (axis {axis} off by {worst.max():.0f} times the gate)"
            )
        return Check.REJECT

    def since(self, t: float) -> float:
        """Time from the last accepted frame's exposure to ``t`` [s]."""
        return t - self._t_ref
