"""A tracker stream with faults: any `TrackerStream` wrapped, its frames dropped, occluded,
corrupted, frozen, repeated or stamped backwards.

Outside a fault's window every frame is delivered unchanged. Windows are on the PC's clock: a
frame is in a window when its ``t_delivery`` is. One-shot faults (a NaN pose, an outlier
burst) hit the frames the reader is given, from the first at or after their start; `latest`
shows the others but never consumes those.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from engine.cell.description import MIN_MODEL_SPREAD
from engine.errors import InputError, TrackerTimeout
from engine.faults.plan import (
    Backwards,
    Corrupt,
    Dropout,
    Fault,
    FaultSchedule,
    Frozen,
    Occlusion,
    Outlier,
    Rewrite,
    Stuck,
)
from engine.geometry import exp_so3, register
from engine.interfaces import TrackerStream
from engine.tracker.frame import MIN_TARGETS, ModelMeasurement, TrackerFrame
from engine.tracker.visibility import TargetState

_Hit = Callable[[Fault, float, str], None]  # records what a fault did to a frame


def _spread(points: NDArray[np.float64]) -> float:
    """RMS distance of the points from their best-fit line [m] (0 when collinear)."""
    q = points - points.mean(axis=0)
    return float(np.sqrt(max(np.linalg.eigvalsh(q.T @ q)[1], 0.0) / len(points)))


def occluded(
    m: ModelMeasurement, points_model: NDArray[np.float64], f: Occlusion
) -> ModelMeasurement:
    """``m`` with only ``f.visible`` of its visible targets left (the first in ``f.order``),
    registered again from them; lost below `MIN_TARGETS` or on a line."""
    n = len(m.states)
    order = (*f.order, *(i for i in range(n) if i not in f.order))  # the rest after
    seen = [i for i in order if m.states[i] == TargetState.VISIBLE]
    keep, hide = seen[: f.visible], seen[f.visible :]
    if not hide:
        return m
    states = m.states.copy()
    states[hide] = TargetState.OCCLUDED
    points = m.points_C.copy()
    points[hide] = np.nan
    reason = m.lost_reason
    if len(keep) < MIN_TARGETS:
        reason = (
            f"{len(keep)} of {n} targets visible, {MIN_TARGETS} needed "
            f"({len(hide)} occluded by the fault)"
        )
    elif reason is None and _spread(points_model[keep]) < MIN_MODEL_SPREAD:
        reason = f"the {len(keep)} visible targets lie near a line: rotation undetermined"
    if reason is not None:
        return ModelMeasurement(m.name, None, math.nan, states, points, reason)
    fit = register(points_model[keep], points[keep])
    return ModelMeasurement(
        m.name, np.array(fit.T_meas_model), fit.rms_residual, states, points, None
    )


def displaced(m: ModelMeasurement, offset: NDArray[np.float64]) -> ModelMeasurement:
    """``m`` moved in C by ``offset`` (x, y, z [m], rotation vector [rad] about its origin)."""
    if m.T_C_M is None:
        return m
    R = exp_so3(offset[3:])
    o = m.T_C_M[:3, 3]
    T = m.T_C_M.copy()
    T[:3, :3] = R @ T[:3, :3]
    T[:3, 3] = o + offset[:3]
    return replace(m, T_C_M=T, points_C=(m.points_C - o) @ R.T + o + offset[:3])


class FaultyStream:
    """`engine.interfaces.TrackerStream` around ``stream``, injecting the stream faults of
    ``faults``.

    Args:
        stream: The stream under test.
        faults: The run's schedule (shared with the `FaultyLink`).
        models: Each model's target points in its own frame [m] (N, 3), in the tracker's
            order (the cell file's): an `Occlusion` registers the model again from them.
    """

    def __init__(
        self,
        stream: TrackerStream,
        faults: FaultSchedule,
        *,
        models: Mapping[str, ArrayLike] | None = None,
    ) -> None:
        self.stream = stream
        self.faults = faults
        self.models = {k: np.asarray(v, dtype=np.float64) for k, v in (models or {}).items()}
        for f in faults.of(Occlusion):
            if f.model not in self.models:
                raise InputError(
                    f"occlusion of model {f.model!r} needs its target points; given: "
                    f"{', '.join(self.models) or 'none'}"
                )
        self.discarded = 0  # frames read and not delivered (dropouts)
        self._last: TrackerFrame | None = None  # the last frame returned
        self._prev: TrackerFrame | None = None  # the last inner frame read
        self._frozen: dict[int, dict[str, ModelMeasurement]] = {}  # by fault: the models held
        self._stuck: dict[int, TrackerFrame] = {}  # by fault: the frame repeated
        self._burst: dict[int, int] = {}  # by fault: outlier frames still to come

    @property
    def rate(self) -> float:
        return self.stream.rate

    def now(self) -> float:
        return self.stream.now()

    def next_frame(self, timeout: float | None = None) -> TrackerFrame:
        """The next frame through the faults; ``timeout`` is honoured on `now` whatever the
        faults discard.

        Raises:
            TrackerTimeout: No frame was delivered within ``timeout`` seconds.
        """
        deadline = None if timeout is None else self.stream.now() + timeout
        while True:
            self.faults.tick()
            remaining = None if deadline is None else max(deadline - self.stream.now(), 0.0)
            frame = self.stream.next_frame(remaining)
            out = self._deliver(frame, read=True)
            self._prev = frame
            if out is not None:
                self._last = out
                return out
            if deadline is not None and self.stream.now() >= deadline:
                raise TrackerTimeout(f"no tracker frame within {timeout:g} s")

    def latest(self) -> TrackerFrame | None:
        """The newest frame as the faults would show it (one-shot faults not consumed); the
        last one delivered while the newest is discarded."""
        self.faults.tick()
        frame = self.stream.latest()
        out = None if frame is None else self._deliver(frame, read=False)
        return self._last if out is None else out

    def drain(self) -> None:
        self.faults.tick()
        self.stream.drain()

    # -- the faults -------------------------------------------------------------------------

    def _deliver(self, frame: TrackerFrame, *, read: bool) -> TrackerFrame | None:
        """``frame`` as the faults make it, or None if it is discarded. ``read``: the reader
        is given it (one-shot faults hit it, hits are counted)."""
        t = frame.t_delivery
        faults = self.faults
        hit = faults.hit if read else _no_hit
        dropout = next((f for f in faults.of(Dropout) if f.active(t)), None)
        if dropout is not None:
            hit(dropout, t, f"frame {frame.index} discarded")
            self.discarded += read
            return None
        stuck = next((f for f in faults.of(Stuck) if f.active(t)), None)
        if stuck is not None:
            held = self._stuck.setdefault(id(stuck), self._last or frame)
            hit(stuck, t, f"frame {held.index} returned again")
            return held
        out = self._content(frame, read, hit)
        for back in faults.of(Backwards):
            if back.active(t):
                shift = 2.0 * (t - back.start)  # back at the rate the stamps should advance
                out = replace(out, t_exposure=out.t_exposure - shift, t_delivery=t - shift)
                hit(back, t, f"frame {frame.index} stamped {shift:.3f} s back")
        return out

    def _content(self, frame: TrackerFrame, read: bool, hit: _Hit) -> TrackerFrame:
        """The frame's models through the content faults (timestamps untouched)."""
        t, out = frame.t_delivery, frame
        for frozen in self.faults.of(Frozen):
            if frozen.active(t):
                source = self._prev or frame
                out = replace(out, models=self._frozen.setdefault(id(frozen), source.models))
                hit(frozen, t, f"frame {frame.index} with the models of frame {source.index}")
        models = dict(out.models)
        for occ in self.faults.of(Occlusion):
            if occ.active(t) and occ.model in models:
                models[occ.model] = occluded(models[occ.model], self.models[occ.model], occ)
                hit(occ, t, f"{occ.model} down to {models[occ.model].n_visible} targets")
        if read:
            self._one_shot(t, models)
        if any(models[k] is not out.models.get(k) for k in models):
            out = replace(out, models=models)
        for rewrite in self.faults.of(Rewrite):
            if rewrite.active(t):
                out = rewrite.rewrite(out)
                hit(rewrite, t, f"frame {frame.index} rewritten")
        return out

    def _one_shot(self, t: float, models: dict[str, ModelMeasurement]) -> None:
        """The NaN pose and the outlier bursts, on the frames the reader is given."""
        for bad in self.faults.of(Corrupt):
            m = models.get(bad.model)
            if m is not None and m.T_C_M is not None and self.faults.take(bad, t):
                T = m.T_C_M.copy()
                T[bad.element] = bad.value
                models[bad.model] = replace(m, T_C_M=T)
                self.faults.hit(bad, t, f"{bad.model} pose{list(bad.element)} = {bad.value}")
        for burst in self.faults.of(Outlier):
            if self.faults.take(burst, t):
                self._burst[id(burst)] = burst.frames
            left = self._burst.get(id(burst), 0)
            if left > 0 and burst.model in models:
                self._burst[id(burst)] = left - 1
                models[burst.model] = displaced(models[burst.model], burst.offset)
                self.faults.hit(burst, t, f"{burst.model} displaced for {burst.frames} frames")


def _no_hit(fault: Fault, t: float, what: str) -> None:
    """`FaultSchedule.hit` for a frame the reader is not given (`FaultyStream.latest`)."""
