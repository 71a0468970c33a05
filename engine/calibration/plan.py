"""Planning the calibration's measurements: random configurations in which the tracker will see
the tool's targets, predicted with what the cell knows before calibrating (the nominal arm and
tool, the tracker's placement, the targets' acceptance), in a short visiting order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import CellSpec, ModelSpec
from engine.errors import CalibrationError
from engine.geometry import invert_transform
from engine.robot.joints import fanuc_to_urdf
from engine.robot.model import ArmModel
from engine.tracker.ctrack import OccluderGeometry, volume_of
from engine.tracker.frame import MIN_TARGETS
from engine.tracker.visibility import TargetState, classify

Array = NDArray[np.float64]

# The predicted view must keep two targets more than the tracker needs: the true arm stands
# up to a millimetre or two from where the nominal model puts it.
VISIBILITY_MARGIN = 2
SPAN = 0.6  # of each joint's range (the part of the workspace a cell uses; accuracy.py)
J3_SPAN = 1.0  # [rad] FANUC J3 (from the horizontal) within ±57°: the forearm roughly level
FLOOR_CLEARANCE = 0.05  # [m] the tool's targets this far above the workpiece's top face


@dataclass(frozen=True)
class Plan:
    """Configurations to measure, in visiting order.

    Attributes:
        joints: (n, 6) FANUC joint angles [rad].
        tried: Random configurations drawn to find them.
    """

    joints: Array
    tried: int

    @property
    def q(self) -> Array:
        """(n, 6) the same as URDF joint values [rad]."""
        return fanuc_to_urdf(self.joints)


def tool_model(spec: CellSpec) -> ModelSpec:
    """The target model on the cell's tool: what the calibration measures."""
    tool = next((m for m in spec.models if m.attached_to == "tool"), None)
    if tool is None:
        raise CalibrationError("the cell has no target model on the tool to measure")
    return tool


def measured_point(spec: CellSpec) -> tuple[Array, Array]:
    """The calibration's point, in T and in F as the designed tool puts it: the centroid of
    the tool's targets, where the C-Track puts a model's frame. It is 38 mm off the J6 axis on
    the LR Mate's tool; on the axis two parameters would be lost (rank 25)."""
    p_T = np.asarray(tool_model(spec).points.mean(axis=0))
    return p_T, np.asarray((spec.tool.T_F_T @ np.append(p_T, 1.0))[:3])


class ViewPredictor:
    """Whether the tracker will see the tool's targets with the arm at given joint values,
    from the nominal arm and tool and the tracker's placement (no truth)."""

    def __init__(self, spec: CellSpec, arm: ArmModel) -> None:
        tool = tool_model(spec)
        t = spec.tracker
        self.arm = arm
        self.spec = spec
        self.points_T = tool.points
        self.normals_T = tool.normals
        self.T_F_T = spec.tool.T_F_T
        self.T_C_B = invert_transform(t.T_B_C)
        self.volume = volume_of(t)
        self.occluders = OccluderGeometry(arm.primitives, arm.link_index)
        self.floor = float(spec.workpiece.T_B_W[2, 3]) + FLOOR_CLEARANCE

    def visible(self, q: Array) -> int:
        """How many of the tool's targets the tracker will see at URDF values ``q``; zero for
        a configuration that puts them below the workpiece's top face."""
        poses = self.arm.link_poses(q)
        T_B_T = poses[-1] @ self.T_F_T
        pts_B = self.points_T @ T_B_T[:3, :3].T + T_B_T[:3, 3]
        if pts_B[:, 2].min() < self.floor:
            return 0
        T_C_T = self.T_C_B @ T_B_T
        pts = self.points_T @ T_C_T[:3, :3].T + T_C_T[:3, 3]
        nrm = self.normals_T @ T_C_T[:3, :3].T
        states, _ = classify(pts, nrm, self.volume, self.occluders.posed(poses, self.T_C_B))
        return int((states == TargetState.VISIBLE).sum())


def plan_configurations(
    spec: CellSpec,
    arm: ArmModel,
    n: int,
    rng: np.random.Generator,
    *,
    max_tries: int | None = None,
) -> Plan:
    """``n`` random configurations the tracker will see (`ViewPredictor`), ordered by nearest
    neighbour in joint space from the cell's home position.

    Raises:
        CalibrationError: ``n`` not a positive integer, or too few found in ``max_tries``
            draws (default 50 n).
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise CalibrationError(f"number of configurations {n!r} invalid; allowed 1 or more")
    view = ViewPredictor(spec, arm)
    need = MIN_TARGETS + VISIBILITY_MARGIN
    tries = 50 * n if max_tries is None else max_tries
    found: list[Array] = []
    tried = 0
    lo, hi = arm.lower * SPAN, arm.upper * SPAN
    while len(found) < n and tried < tries:
        tried += 1
        j = lo + (hi - lo) * rng.random(6)
        j[2] = rng.uniform(-J3_SPAN, J3_SPAN)
        if view.visible(fanuc_to_urdf(j)) >= need:
            found.append(j)
    if len(found) < n:
        raise CalibrationError(
            f"only {len(found)} of {n} configurations with the tool's targets in view were "
            f"found in {tried} draws; move the tracker or ask for fewer"
        )
    return Plan(_visiting_order(np.array(found), spec.home_joints), tried)


def _visiting_order(joints: Array, start: Array) -> Array:
    """Nearest neighbour first (largest joint travel, the time of a joint move), from
    ``start``."""
    left = list(range(len(joints)))
    order = []
    here = np.asarray(start, dtype=np.float64)
    while left:
        d = np.abs(joints[left] - here).max(axis=1)
        k = left.pop(int(np.argmin(d)))
        order.append(k)
        here = joints[k]
    return joints[order]
