"""The calibration's measuring program: move to each planned configuration, let the arm settle,
measure the tool's point over a number of tracker frames, keep the filtered value and the
joint angles the controller reports. Only the robot link and the tracker stream are used, so
the same program runs on a real cell.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from engine.dpc.loop import StopRequest, pause, wait_until
from engine.errors import CalibrationError, TrackerError
from engine.filters.rms import rms_value
from engine.interfaces import RobotLink, TrackerStream
from engine.robot.joints import fanuc_to_urdf

Array = NDArray[np.float64]

FILTERS = ("rms", "mean", "median")
MAX_FRAMES = 1000  # tracker frames a pose, at most (34 s at 29 Hz)


@dataclass(frozen=True)
class MeasureSettings:
    """How each configuration is measured.

    Attributes:
        frames: Tracker frames per configuration: the paper's 80 (under 3 s at 29 Hz).
        filter: ``rms`` (the paper's equation 5 on each coordinate), ``mean`` or ``median``.
        speed_fraction: Of the joints' speed, for the moves between configurations.
        settle: [s] at rest after each move before measuring (vibration dies out).
        register: The PR the program moves through.
        model: The tracked model whose point is measured.
    """

    frames: int = 80
    filter: str = "rms"
    speed_fraction: float = 0.5
    settle: float = 0.5
    register: int = 20
    model: str = "tool"

    def check(self) -> MeasureSettings:
        if isinstance(self.frames, bool) or not isinstance(self.frames, int):
            raise CalibrationError(
                f"frames {self.frames!r} invalid; allowed an integer 1..{MAX_FRAMES}"
            )
        if not 1 <= self.frames <= MAX_FRAMES:
            raise CalibrationError(f"frames {self.frames} invalid; allowed 1..{MAX_FRAMES}")
        if self.filter not in FILTERS:
            raise CalibrationError(f"filter {self.filter!r} unknown; allowed {', '.join(FILTERS)}")
        if not 0.0 < self.speed_fraction <= 1.0:
            raise CalibrationError(
                f"speed fraction {self.speed_fraction!r} invalid; allowed (0, 1]"
            )
        if not 0.0 <= self.settle <= 10.0:
            raise CalibrationError(f"settle time {self.settle!r} s invalid; allowed 0..10 s")
        return self


def filtered(samples: Array, how: str) -> Array:
    """(N, 3) frames of a point → one point by ``how`` (`FILTERS`)."""
    if how == "rms":
        return rms_value(samples)
    if how == "mean":
        return np.asarray(samples.mean(axis=0))
    return np.asarray(np.median(samples, axis=0))


@dataclass
class Measurement:
    """What the program measured so far; kept whole when it is stopped.

    Attributes:
        joints: FANUC joint angles [rad] the controller reported at each measured pose.
        points: The filtered point in C [m] at each.
        scatter: The standard deviation of each coordinate over the frames [m].
        planned: The index in the plan of each measured pose.
        truth: The true point in C at each (simulation only; empty otherwise).
        skipped: (plan index, reason) of the configurations that could not be measured.
    """

    joints: list[Array] = field(default_factory=list)
    points: list[Array] = field(default_factory=list)
    scatter: list[Array] = field(default_factory=list)
    planned: list[int] = field(default_factory=list)
    truth: list[Array] = field(default_factory=list)
    skipped: list[tuple[int, str]] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.points)

    @property
    def q(self) -> Array:
        """(m, 6) URDF joint values [rad] (the FANUC J2/J3 coupling undone)."""
        return fanuc_to_urdf(np.array(self.joints).reshape(-1, 6))

    def point_array(self) -> Array:
        return np.array(self.points).reshape(-1, 3)

    def truth_array(self) -> Array:
        return np.array(self.truth).reshape(-1, 3)


def measure_poses(
    link: RobotLink,
    stream: TrackerStream,
    joints: Array,
    point_M: Array,
    settings: MeasureSettings | None = None,
    *,
    into: Measurement | None = None,
    progress: Callable[[int, int], None] | None = None,
    stop: StopRequest | None = None,
    truth: Callable[[], Array] | None = None,
    first: int = 0,
) -> Measurement:
    """Measure the point ``point_M`` (in the model's frame [m]) at each configuration of
    ``joints`` ((n, 6) FANUC angles [rad]), in order. A configuration where the model is lost
    in more than half of the frames is skipped (with the reason). ``stop`` ends the program
    after the pose being measured; everything measured is in the result (``into``, if given,
    is appended to, so that a caller holds it throughout; ``first`` continues a plan from that
    index). ``truth`` is called at each pose for the simulation's true point.

    Raises:
        ControllerAlarm: The controller stopped (what was measured stays in ``into``).
    """
    settings = (settings or MeasureSettings()).check()
    out = Measurement() if into is None else into
    p_h = np.append(np.asarray(point_M, dtype=np.float64), 1.0)
    n = len(joints)
    for k in range(first, n):
        if stop is not None and stop.is_set():
            break
        link.write_pr_joints(settings.register, joints[k])
        link.move_pr_joint(settings.register, settings.speed_fraction)
        wait_until(stream, link.motion_done)
        pause(stream, settings.settle)
        try:
            samples = _frames(stream, settings.model, settings.frames) @ p_h
        except TrackerError as exc:
            out.skipped.append((k, str(exc)))
        else:
            pts = samples[:, :3]
            out.joints.append(np.asarray(link.read_joints(), dtype=np.float64))
            out.points.append(filtered(pts, settings.filter))
            out.scatter.append(pts.std(axis=0, ddof=1) if len(pts) > 1 else np.zeros(3))
            out.planned.append(k)
            if truth is not None:
                out.truth.append(np.asarray(truth(), dtype=np.float64))
        if progress is not None:
            progress(k + 1, n)
    return out


def _frames(stream: TrackerStream, model: str, frames: int) -> Array:
    """(frames, 4, 4) the model's poses in the next frames that track it.

    Raises:
        TrackerError: The model is lost in more than half of the frames read.
    """
    poses: list[Array] = []
    lost = 0
    reason = None
    while len(poses) < frames:
        frame = stream.next_frame()
        T = frame.pose(model)
        if T is None:
            lost += 1
            reason = frame.models[model].lost_reason
            if lost > frames:
                raise TrackerError(f"the {model} model is lost ({reason})")
        else:
            poses.append(T)
    return np.array(poses)
