"""The paper's task on the simulated cell: the pin above the hole, taught, and inserted.

`jog_to_hole` plays the operator who jogs the pin over the hole by eye before teaching (it
uses the simulation's ground truth, as the operator's eyes would, to a jogging accuracy);
`insertion_fit` tells whether the pin, where it really is after a correction cycle, goes into
the hole: the lateral offset of the pin's axis from the hole's axis, over the inserted length,
must stay within the radial clearance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.dpc.loop import wait_motion
from engine.geometry import apply_pose_error, invert_transform, make_transform, pose_error, rot_x
from engine.sim.cell import SimCell
from engine.sim.links import SimRobotLink

JOG_ACCURACY = 0.2e-3  # [m] how close an operator brings the pin over the hole by eye
APPROACH = 5e-3  # [m] the taught pose: the pin's tip this far above the hole's mouth


def hole_approach_pose(cell: SimCell, approach: float = APPROACH) -> NDArray[np.float64]:
    """``T_B_T`` with the tip ``approach`` above the true hole, the pin along its axis."""
    wp = cell.spec.workpiece
    T_W_T = make_transform(rot_x(np.pi), wp.hole_W + np.array([0.0, 0.0, approach]))
    return cell.T_B_W @ T_W_T  # tool z = −z_W: into the hole


def jog_to(
    cell: SimCell,
    link: SimRobotLink,
    T_B_T: NDArray[np.float64],
    *,
    speed: float = 0.05,
    max_moves: int = 6,
    accuracy: float = JOG_ACCURACY,
) -> float:
    """Move the true tool to ``T_B_T`` by relative jogs from what is seen (the operator's
    eyes: the simulation's truth) to ``accuracy`` [m] and 0.05°; returns the distance left."""
    R_U = cell.T_B_U_true[:3, :3]
    for _ in range(max_moves):
        e = pose_error(cell.true_tool_pose(), T_B_T, R_U)
        if np.linalg.norm(e[:3]) < accuracy and np.abs(e[3:]).max() < np.radians(0.05):
            break
        link.write_pr(2, apply_pose_error(link.read_pose(), e, np.eye(3)))
        link.move_pr(2, speed)
        wait_motion(link, lambda: cell.now)
    e = pose_error(cell.true_tool_pose(), T_B_T, R_U)
    return float(np.linalg.norm(e[:3]))


def jog_to_hole(
    cell: SimCell, link: SimRobotLink, *, speed: float = 0.05, max_moves: int = 6
) -> float:
    """Move the pin over the hole by relative jogs from what is seen; returns the distance
    left [m]."""
    return jog_to(cell, link, hole_approach_pose(cell), speed=speed, max_moves=max_moves)


@dataclass(frozen=True)
class InsertionFit:
    """Would the pin go in, from where it really is."""

    fits: bool
    max_offset: float  # [m] largest offset of the pin's axis from the hole's over the length
    clearance: float  # [m] radial clearance
    tilt: float  # [rad] angle between the pin's axis and the hole's


def insertion_fit(cell: SimCell, depth: float | None = None) -> InsertionFit:
    """Check the true pin against the true hole for an insertion of ``depth`` (default: the
    pin's length or the hole's depth, whichever is shorter)."""
    wp, tool = cell.spec.workpiece, cell.spec.tool
    depth = min(tool.pin_length, wp.hole_depth) if depth is None else depth
    T_W_T = invert_transform(cell.T_B_W) @ cell.true_tool_pose()
    axis = T_W_T[:3, 2]  # the pin's axis in W (toward the tip)
    tip = T_W_T[:3, 3]
    # Travel along the pin's axis until the tip is ``depth`` below the mouth: the points of
    # the axis inside the hole then run from the tip up to the mouth.
    travel = (tip[2] - (wp.hole_W[2] - depth)) / max(-axis[2], 1e-9)
    tip_in = tip + travel * axis
    at_mouth = tip_in - depth / max(-axis[2], 1e-9) * axis
    offsets = [np.linalg.norm((p - wp.hole_W)[:2]) for p in (tip_in, at_mouth)]
    clearance = (wp.hole_diameter - tool.pin_diameter) / 2
    tilt = float(np.arccos(np.clip(-axis[2], -1.0, 1.0)))
    return InsertionFit(bool(max(offsets) <= clearance), float(max(offsets)), clearance, tilt)


def insert_and_extract(cell: SimCell, link: SimRobotLink, *, speed: float = 0.01) -> InsertionFit:
    """Insert the pin (straight along its axis, by the approach and the depth) and pull it
    out; returns the fit as it was at the start. A pin that would not fit is not driven into
    the cube (it would jam): the fit says why."""
    fit = insertion_fit(cell)
    if not fit.fits:
        return fit
    depth = min(cell.spec.tool.pin_length, cell.spec.workpiece.hole_depth)
    down = make_transform(np.eye(3), [0.0, 0.0, APPROACH + depth])  # along the tool's z
    start = link.read_pose()
    for target in (start @ down, start):
        link.write_pr(3, target)
        link.move_pr(3, speed)
        wait_motion(link, lambda: cell.now)
    return fit
