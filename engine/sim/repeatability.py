"""Repeatability on the simulated cell: the paper's test (one pose visited 30 times, the TriCal
zeroed at the first, equations 1–4) and the ISO 9283 test (five poses of the test cube, 30
cycles P1 → P5 → P4 → P3 → P2, accuracy and repeatability of each, measured by the tracker).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.calibration.plan import VISIBILITY_MARGIN, ViewPredictor
from engine.dpc.loop import StopRequest, move_pr_and_wait, pause, wait_until
from engine.errors import CalibrationError
from engine.geometry import invert_transform, make_transform
from engine.metrology import (
    ISO_CYCLE_ORDER,
    ISO_CYCLES,
    PaperRepeatability,
    PoseCharacteristics,
    cube_positions,
    paper_repeatability,
    pose_characteristics,
)
from engine.robot.joints import urdf_to_fanuc
from engine.robot.model import IkFailure
from engine.sim.cell import SimCell
from engine.sim.frames import average_tracked
from engine.sim.links import SimRobotLink, SimTrackerStream
from engine.tracker.frame import MIN_TARGETS

Array = NDArray[np.float64]

VISITS = 30  # the paper's iterations (ISO 9283: 30 cycles)
AWAY = 0.050  # [m] each visit starts this far above the pose (same approach direction)
SPEED = 0.25  # [m/s] of the moves (the paper does not say)
SETTLE = 0.5  # [s] at the pose before reading
JOINT_SPEED = 0.5  # of the joints' speed, between the ISO poses
REGISTER = 30
ISO_FRAMES = 30  # tracker frames averaged per attained pose (1 s): 0.006 mm of noise
CUBE_SIDES = np.arange(0.40, 0.09, -0.02)  # [m] tried largest first


@dataclass(frozen=True)
class PaperTest:
    """The paper's repeatability test: the readings and equations 1–4."""

    readings: Array  # (N, 3) TriCal [m], zeroed at the first arrival
    result: PaperRepeatability

    def as_record(self) -> dict:
        r = self.result
        return {
            "rp_mm": r.rp * 1e3,
            "l_mean_mm": r.l_mean * 1e3,
            "s_l_mm": r.s_l * 1e3,
            "visits": r.n,
        }


def _above(T_U_T: Array, d: float) -> Array:
    return make_transform(np.eye(3), [0.0, 0.0, d]) @ T_U_T  # along the user frame's +z


def paper_test(
    cell: SimCell,
    *,
    visits: int = VISITS,
    progress: Callable[[int, int], None] | None = None,
    stop: StopRequest | None = None,
) -> PaperTest:
    """Visit the pose where the robot stands ``visits`` times after a first arrival at which
    the TriCal is zeroed, each time from ``AWAY`` above; read the TriCal at each.
    A stop returns what was read (at least two visits are needed for equations 1–4)."""
    link, stream = SimRobotLink(cell), SimTrackerStream(cell)
    P = link.read_pose()
    readings = []
    for k in range(visits + 1):
        if stop is not None and stop.is_set():
            break
        move_pr_and_wait(link, stream, REGISTER, _above(P, AWAY), SPEED)
        move_pr_and_wait(link, stream, REGISTER, P, SPEED)
        pause(stream, SETTLE)
        if k == 0:
            cell.trical_zero()
            continue
        readings.append(cell.trical_read())
        if progress is not None:
            progress(k, visits)
    E = np.array(readings).reshape(-1, 3)
    if len(E) < 2:
        raise CalibrationError(
            f"stopped after {len(E)} visit(s): equations 1-4 need at least 2 readings"
        )
    return PaperTest(E, paper_repeatability(E))


@dataclass(frozen=True)
class IsoTest:
    """The ISO 9283 test of pose accuracy and repeatability."""

    T_U_cube: Array  # the test cube's centre frame, in the user frame
    side: float  # [m]
    commanded: Array  # (5, 4, 4) P1 … P5, T_U_T
    attained: Array  # (cycles, 5, 4, 4) measured, T_U_T
    poses: tuple[PoseCharacteristics, ...]

    def as_record(self) -> dict:
        return {
            "cube_side_mm": self.side * 1e3,
            "cycles": int(self.attained.shape[0]),
            "poses": [
                {
                    "pose": f"P{k + 1}",
                    "AP_p_mm": p.ap_p * 1e3,
                    "RP_l_mm": p.rp_l * 1e3,
                    "AP_abc_deg": np.degrees(p.ap_abc).round(5).tolist(),
                    "RP_abc_deg": np.degrees(p.rp_abc).round(5).tolist(),
                }
                for k, p in enumerate(self.poses)
            ],
        }


def iso_cube(cell: SimCell) -> tuple[Array, float, Array]:
    """The largest cube (of `CUBE_SIDES`) centred where the robot stands, its edges along the
    user frame's axes, whose five poses (the tool's orientation as it stands) the arm reaches
    and the tracker sees: its frame in U, its side and the poses P1 … P5 (T_U_T)."""
    link = SimRobotLink(cell)
    P = link.read_pose()
    view = ViewPredictor(cell.spec, cell.nominal)
    ctl = cell.controller
    T_B_U, T_F_T = ctl.uframes[ctl.uframe], ctl.utools[ctl.utool]
    cube = make_transform(np.eye(3), P[:3, 3])  # edges along the user frame's axes
    for side in CUBE_SIDES:
        poses = [make_transform(P[:3, :3], p) for p in cube_positions(cube, float(side))]
        if any(link.check_reach(T) or link.check_reach(_above(T, AWAY)) for T in poses):
            continue
        try:
            q = [cell.nominal.ik(T_B_U @ T @ invert_transform(T_F_T), ctl.q_cmd) for T in poses]
        except IkFailure:
            continue
        if all(view.visible(qk) >= MIN_TARGETS + VISIBILITY_MARGIN for qk in q):
            return cube, float(side), np.array(poses)
    raise CalibrationError("no test cube of 0.1 m or more is reachable and in the tracker's view")


def iso_test(
    cell: SimCell,
    *,
    cycles: int = ISO_CYCLES,
    progress: Callable[[int, int], None] | None = None,
    stop: StopRequest | None = None,
) -> IsoTest:
    """Run ``cycles`` cycles P1 → P5 → P4 → P3 → P2, each pose approached from ``AWAY``
    above; measure the attained tool pose with the tracker (``ISO_FRAMES`` averaged) and
    express it in the user frame as the controller holds it."""
    T_U_cube, side, commanded = iso_cube(cell)
    link, stream = SimRobotLink(cell), SimTrackerStream(cell)
    ctl = cell.controller
    T_B_U, T_F_T = ctl.uframes[ctl.uframe], ctl.utools[ctl.utool]
    # The tool's pose in C taken to U as the controller holds it, through the tracker's
    # placement in B (the simulation's; a real cell registers it). Against the reference model
    # instead, the drift would cancel but the reference's rotation noise, over the lever from
    # the table to the tool, would add 0.1 mm.
    T_U_C = invert_transform(cell.tracker.T_C_B @ T_B_U)
    above_q = [
        cell.nominal.ik(T_B_U @ _above(T, AWAY) @ invert_transform(T_F_T), ctl.q_cmd)
        for T in commanded
    ]
    attained = []
    for c in range(cycles):
        if stop is not None and stop.is_set():
            break
        row = [np.eye(4)] * 5
        for k in ISO_CYCLE_ORDER:
            # A joint move to above the pose (any path between poses), then straight down.
            joints = urdf_to_fanuc(above_q[k])
            link.write_pr_joints(REGISTER, joints)
            link.move_pr_joint(REGISTER, JOINT_SPEED)
            wait_until(stream, link.motion_done)
            move_pr_and_wait(link, stream, REGISTER, commanded[k], SPEED)
            pause(stream, SETTLE)
            row[k] = T_U_C @ average_tracked(stream, "tool", ISO_FRAMES)
        attained.append(row)
        if progress is not None:
            progress(c + 1, cycles)
    A = np.array(attained).reshape(-1, 5, 4, 4)
    if len(A) < 2:
        raise CalibrationError(f"stopped after {len(A)} cycle(s): ISO 9283 needs at least 2")
    chars = tuple(pose_characteristics(A[:, k], commanded[k]) for k in range(5))
    return IsoTest(T_U_cube, side, commanded, A, chars)
