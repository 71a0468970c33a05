"""The pose error of a cycle: the desired tool pose follows the measured workpiece (eq. 6)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from engine.errors import InputError, TrackerError
from engine.filters import average_poses
from engine.filters.static_model import RotationAverage, StaticModelFilter
from engine.geometry import desired_tool_pose, invert_transform, log_so3, pose_error
from engine.interfaces import RobotLink, TrackerStream


@dataclass(frozen=True)
class TaughtPose:
    """A desired pose taught at the cell: the tool in the workpiece frame, ``T_W_Tdes``, and
    where the robot stood when it was taught (``T_U_T`` from the controller, if recorded):
    the place a program moves to before correcting.

    The relation is computed with the workpiece's rotation averaged over the teaching
    (``workpiece``): a cycle that still sees the workpiece there (`StaticModelFilter` holding
    that average) computes the desired pose with the same rotation, and the rotation's error
    cancels. ``standard_error`` is what is left, from the scatter of the frames: the worst
    direction's standard error of the TCP position [m] and of the rotation [rad], a bound on
    every axis of any frame of how far the desired pose may be from where the tool truly was
    (no cycle can see this error; it must leave room for it).
    """

    T_W_Tdes: NDArray[np.float64]
    frames: int  # how many tracker frames were averaged
    T_U_T_robot: NDArray[np.float64] | None = None
    standard_error: tuple[float, float] = (float("nan"), float("nan"))
    workpiece: RotationAverage | None = None  # the workpiece's rotation in C while taught
    workpiece_centroid: NDArray[np.float64] | None = None  # where its position is taken, in W

    def lever(self) -> float:
        """From the workpiece's centroid to the TCP [m]: turns its rotation error into the TCP's."""
        c = np.zeros(3) if self.workpiece_centroid is None else self.workpiece_centroid
        return float(np.linalg.norm(self.T_W_Tdes[:3, 3] - c))

    def sigma(self, workpiece_held: bool = True) -> NDArray[np.float64]:
        """The standard error as a 6-vector (x, y, z [m], w, p, r [rad]); infinite where
        unknown (a pose taught from one frame). Unless the cycle holds the taught workpiece
        rotation (``workpiece_held``), that rotation's own error adds in."""
        pos, rot = (v if np.isfinite(v) else np.inf for v in self.standard_error)
        if not workpiece_held:
            w = np.inf if self.workpiece is None else self.workpiece.sem
            pos, rot = float(np.hypot(pos, self.lever() * w)), float(np.hypot(rot, w))
        return np.array([pos] * 3 + [rot] * 3)


def catch_up(stream: TrackerStream) -> None:
    """Read and drop every frame already delivered, so that the next one is fresh (a loop
    that was busy must not act on measurements from before it was ready)."""
    stream.drain()


TEACH_FRAMES = 300


def _standard_error(
    relations: NDArray[np.float64], mean: NDArray[np.float64]
) -> tuple[float, float]:
    """Worst-direction standard error of the mean position and rotation of ``relations``."""
    n = len(relations)
    if n < 2:
        return float("nan"), float("nan")
    dp = relations[:, :3, 3] - mean[:3, 3]
    dr = np.array([log_so3(mean[:3, :3].T @ R) for R in relations[:, :3, :3]])
    worst = [float(np.linalg.eigvalsh(d.T @ d / (n - 1))[-1]) for d in (dp, dr)]
    return float(np.sqrt(worst[0] / n)), float(np.sqrt(worst[1] / n))


def teach(
    stream: TrackerStream,
    frames: int = TEACH_FRAMES,
    *,
    max_frames: int = 1000,
    link: RobotLink | None = None,
    workpiece_centroid: ArrayLike | None = None,
) -> TaughtPose:
    """Record the tool-to-workpiece relation from ``frames`` averaged measurements (and, with
    a ``link``, the robot's position, for programs).

    The relation's error goes straight into every later correction, and no cycle can see it,
    so it is averaged long. One frame's relation scatters 0.08 mm (LR Mate 200iC cell) to
    0.13 mm (M-20iA, 2.8 m from the tracker) at the TCP, mostly the workpiece's rotation noise
    through the lever to the TCP; 300 frames (10 s) bring the worst axis to 0.005–0.008 mm,
    a sixth of the tolerance or less; 100 frames leave 0.008–0.02 mm. The standard error is
    measured from the frames' scatter and kept with the pose.

    The workpiece's rotation is averaged over the frames (`StaticModelFilter`) and every
    frame's relation computed with that average and the frame's own position of the
    workpiece at ``workpiece_centroid`` (its targets' centroid in W, where the registration is
    most precise; the tracker's drift cancels frame by frame). By default the centroid of the
    targets measured in the first frame, brought into W by that frame's pose.

    Raises:
        InputError: ``frames`` is not an integer from 1 to ``max_frames``.
        TrackerError: The tool or the workpiece is lost too often to collect them, or the
            workpiece moved while teaching.
    """
    if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= max_frames:
        raise InputError(f"teach frames {frames!r} invalid; allowed an integer 1..{max_frames}")
    catch_up(stream)
    c_W = None if workpiece_centroid is None else np.asarray(workpiece_centroid, dtype=float)
    workpiece: StaticModelFilter | None = None
    pairs: list[tuple[NDArray[np.float64], NDArray[np.float64]]] = []
    last = None
    for _ in range(max_frames):
        last = stream.next_frame()
        T_C_T, T_C_W = last.pose("tool"), last.pose("workpiece")
        if T_C_T is None or T_C_W is None:
            continue
        if c_W is None:
            points = last.models["workpiece"].points_C
            seen = points[np.isfinite(points).all(axis=1)].mean(axis=0)
            c_W = invert_transform(T_C_W)[:3, :3] @ seen + invert_transform(T_C_W)[:3, 3]
        if workpiece is None:
            workpiece = StaticModelFilter(c_W)
        workpiece.update(T_C_W)
        if workpiece.epoch:  # the average restarted: a frame jumped beyond the noise
            raise TrackerError("the workpiece moved while teaching: teach it at rest")
        pairs.append((T_C_T, T_C_W[:3, :3] @ c_W + T_C_W[:3, 3]))
        if len(pairs) == frames:
            robot = None if link is None else link.read_pose()
            average = workpiece.average()
            W = np.eye(4)
            W[:3, :3] = average.R
            relations = []
            for T, c in pairs:
                W[:3, 3] = c - average.R @ c_W
                relations.append(invert_transform(W) @ T)
            stack = np.array(relations)
            mean = average_poses(stack)
            return TaughtPose(
                mean, frames, robot, _standard_error(stack, mean), average, c_W.copy()
            )
    reason = ""
    if last is not None:
        tool, work = last.models["tool"].lost_reason, last.models["workpiece"].lost_reason
        reason = f"tool: {tool}; workpiece: {work}"
    raise TrackerError(
        f"teaching needs {frames} frames with tool and workpiece tracked, got "
        f"{len(pairs)} of {max_frames}: {reason}"
    )


def cycle_error(
    T_C_T: NDArray[np.float64],
    T_C_W: NDArray[np.float64],
    taught: TaughtPose,
    R_C_U: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Equations 6–14: the error in the user frame [m, rad] from the measured tool and workpiece."""
    return pose_error(T_C_T, desired_tool_pose(T_C_W, taught.T_W_Tdes), R_C_U)
