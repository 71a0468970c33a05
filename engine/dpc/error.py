"""The pose error of a cycle: the desired tool pose follows the measured workpiece (eq. 6)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.errors import InputError, TrackerError
from engine.filters import average_poses
from engine.geometry import desired_tool_pose, invert_transform, pose_error
from engine.interfaces import RobotLink, TrackerStream


@dataclass(frozen=True)
class TaughtPose:
    """A desired pose taught at the cell: the tool in the workpiece frame, ``T_W_Tdes``, and
    where the robot stood when it was taught (``T_U_T`` from the controller, if recorded):
    the place a program moves to before correcting."""

    T_W_Tdes: NDArray[np.float64]
    frames: int  # how many tracker frames were averaged
    T_U_T_robot: NDArray[np.float64] | None = None


def catch_up(stream: TrackerStream) -> None:
    """Read and drop every frame already delivered, so that the next one is fresh (a loop
    that was busy must not act on measurements from before it was ready)."""
    stream.drain()


def teach(
    stream: TrackerStream,
    frames: int = 100,
    *,
    max_frames: int = 1000,
    link: RobotLink | None = None,
) -> TaughtPose:
    """Record the tool-to-workpiece relation from ``frames`` averaged measurements (and, with
    a ``link``, the robot's position, for programs).

    The relation's error goes straight into every later correction, so it is averaged long:
    100 frames (3.4 s) bring it to about 0.01 mm at the TCP; 30 leave up to 0.05 mm.

    Raises:
        InputError: ``frames`` is not an integer from 1 to ``max_frames``.
        TrackerError: The tool or the workpiece is lost too often to collect them.
    """
    if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= max_frames:
        raise InputError(f"teach frames {frames!r} invalid; allowed an integer 1..{max_frames}")
    catch_up(stream)
    relations = []
    last = None
    for _ in range(max_frames):
        last = stream.next_frame()
        T_C_T, T_C_W = last.pose("tool"), last.pose("workpiece")
        if T_C_T is not None and T_C_W is not None:
            relations.append(invert_transform(T_C_W) @ T_C_T)
            if len(relations) == frames:
                robot = None if link is None else link.read_pose()
                return TaughtPose(average_poses(np.array(relations)), frames, robot)
    reason = ""
    if last is not None:
        tool, work = last.models["tool"].lost_reason, last.models["workpiece"].lost_reason
        reason = f"tool: {tool}; workpiece: {work}"
    raise TrackerError(
        f"teaching needs {frames} frames with tool and workpiece tracked, got "
        f"{len(relations)} of {max_frames}: {reason}"
    )


def cycle_error(
    T_C_T: NDArray[np.float64],
    T_C_W: NDArray[np.float64],
    taught: TaughtPose,
    R_C_U: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Equations 6–14: the error in the user frame [m, rad] from the measured tool and workpiece."""
    return pose_error(T_C_T, desired_tool_pose(T_C_W, taught.T_W_Tdes), R_C_U)
