"""Defining the cell's frames on the simulated cell, as an operator does with the tracker: the
user frame and the workpiece frame by probing three points, the TCP by pivoting the tool.

The probe's tip is put where the operator would put it (the marks of the user frame on the
table, the cube's corner and edges: the simulation's truth); what the tracker measures there,
and the frames computed from it, carry the instrument's errors.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from engine.dpc.loop import pause, wait_motion
from engine.errors import TrackerError
from engine.filters.average import average_poses
from engine.geometry import (
    fit_321,
    frame_from_three_points,
    invert_transform,
    make_transform,
    rot_x,
    rot_y,
    tcp_from_pivot,
    xyzwpr_from_pose,
)
from engine.interfaces import RobotLink, TrackerStream
from engine.sim.cell import SimCell
from engine.sim.probe import SimProbe

USER_FRAME_ARM = 0.2  # [m] from the origin mark to the x and y marks of the user frame
EDGE_FRACTION = 0.8  # the probed points on the cube's edges, this far along them
PIVOT_ANGLE = np.radians(8.0)  # [rad] each pivot pose tilts the tool this far (±x, ±y)
PIVOT_FRAMES = 10  # tool frames averaged at each pivot pose
PIVOT_SPEED = 0.05  # [m/s] of the pivoting moves
PIVOT_SETTLE = 0.3  # [s] after each pivoting move, before measuring


@dataclass(frozen=True)
class ProbedFrame:
    """A frame defined by three probed points (origin, on +x, in the xy plane).

    Attributes:
        name: ``user`` or ``workpiece``.
        T_C_X: The frame as probed, in C.
        points_C: (3, 3) the probed points, in C [m].
        squareness: How far the probed x and y directions are from 90° [rad].
        deviation: The probed frame against ``reference`` (x, y, z [m], w, p, r [rad]).
        reference: What ``deviation`` is measured against.
    """

    name: str
    T_C_X: NDArray[np.float64]
    points_C: NDArray[np.float64]
    squareness: float
    deviation: NDArray[np.float64]
    reference: str
    method: str = "three-point"
    residuals: dict[str, float] = field(default_factory=dict)  # [m] of a least-squares fit


def _three_points(
    probe: SimProbe, T_B_X: NDArray[np.float64], arm: float, name: str
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    marks = [T_B_X[:3, 3], T_B_X[:3, 3] + arm * T_B_X[:3, 0], T_B_X[:3, 3] + arm * T_B_X[:3, 1]]
    pts = np.array(
        [
            probe.measure(p, f"{name} frame's {what}")
            for p, what in zip(marks, ("origin", "x point", "y point"), strict=True)
        ]
    )
    x, y = pts[1] - pts[0], pts[2] - pts[0]
    cos = float(x @ y / (np.linalg.norm(x) * np.linalg.norm(y)))
    return frame_from_three_points(*pts), pts, abs(np.pi / 2 - float(np.arccos(cos)))


def probe_user_frame(cell: SimCell, probe: SimProbe) -> ProbedFrame:
    """The user frame U from its three marks on the table; its deviation is against the
    simulation's truth (what the real cell cannot know)."""
    T_C_U, pts, squareness = _three_points(probe, cell.T_B_U_true, USER_FRAME_ARM, "user")
    T_C_U_true = cell.tracker.T_C_B @ cell.T_B_U_true
    deviation = xyzwpr_from_pose(invert_transform(T_C_U_true) @ T_C_U)
    return ProbedFrame("user", T_C_U, pts, squareness, deviation, "the true user frame")


def probe_workpiece_frame(cell: SimCell, probe: SimProbe, stream: TrackerStream) -> ProbedFrame:
    """The workpiece frame W from the cube's corner and two edges; its deviation is against
    the pose of the workpiece's targets measured meanwhile (the target model is defined in
    W, so the two agree to the probing's and the registration's errors)."""
    size = cell.spec.workpiece.size
    T_C_W, pts, squareness = _three_points(probe, cell.T_B_W, EDGE_FRACTION * size, "workpiece")
    T_C_W_targets = average_tracked(stream, "workpiece", PIVOT_FRAMES)
    deviation = xyzwpr_from_pose(invert_transform(T_C_W_targets) @ T_C_W)
    return ProbedFrame(
        "workpiece", T_C_W, pts, squareness, deviation, "the workpiece's targets as measured"
    )


def _side_faces(cell: SimCell) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """The cube's four side faces as (outward normal, centre) in W, the one facing the
    tracker most first."""
    size = cell.spec.workpiece.size
    to_tracker = (invert_transform(cell.T_B_W) @ cell.tracker.T_B_C)[:3, 3]
    faces = []
    for n in ([1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, -1.0, 0.0]):
        normal = np.array(n)
        centre = np.array([size / 2, size / 2, -size / 2]) + normal * size / 2
        faces.append((normal, centre))
    faces.sort(key=lambda f: -float(f[0] @ (to_tracker - f[1]) / np.linalg.norm(to_tracker - f[1])))
    return faces


def probe_workpiece_321(cell: SimCell, probe: SimProbe, stream: TrackerStream) -> ProbedFrame:
    """The workpiece frame W by 3-2-1 on the cube's faces that face the tracker (the probe's
    body must see it): four points on the top face (the plane), three along the side face that
    faces the tracker most (the line), one on the next side face that faces it (the point).
    The 3-2-1 frame those faces define is taken to W by the cube's drawing (the same fit of
    the nominal points), as a CMM alignment is taken to the part's frame; its deviation is
    against the workpiece's targets as measured meanwhile."""
    s = cell.spec.workpiece.size
    lo, hi = 0.2 * s, 0.8 * s
    plane_W = np.array([(lo, lo, 0.0), (hi, lo, 0.0), (hi, hi, 0.0), (lo, hi, 0.0)])
    faces = _side_faces(cell)
    n_line, c_line = faces[0]
    # The point face: the best of the rest that is adjacent (not opposite) to the line's face.
    n_point, c_point = next(f for f in faces[1:] if abs(f[0] @ n_line) < 0.5)
    along = np.cross([0.0, 0.0, 1.0], n_line)  # the line runs along the face, level
    line_W = np.array([c_line + f * s * along for f in (-0.3, 0.0, 0.3)])
    point_W = c_point
    T_B_W = cell.T_B_W
    T_W_A = fit_321(plane_W, line_W, point_W).T  # the 3-2-1 frame in W, from the drawing

    def probed(
        p_W: NDArray[np.float64], n_W: NDArray[np.float64], what: str
    ) -> NDArray[np.float64]:
        p_B = T_B_W[:3, :3] @ p_W + T_B_W[:3, 3]
        return probe.measure(p_B, what, normal_B=T_B_W[:3, :3] @ n_W)

    up = np.array([0.0, 0.0, 1.0])
    P = np.array([probed(p, up, f"top face point {k + 1}") for k, p in enumerate(plane_W)])
    L = np.array([probed(p, n_line, f"side face point {k + 1}") for k, p in enumerate(line_W)])
    q = probed(point_W, n_point, "end face point")
    fit = fit_321(P, L, q)
    T_C_W = fit.T @ invert_transform(T_W_A)
    d = L[-1] - L[0]
    tilt = abs(float(np.arcsin(np.clip(d @ fit.T[:3, 2] / np.linalg.norm(d), -1.0, 1.0))))
    T_C_W_targets = average_tracked(stream, "workpiece", PIVOT_FRAMES)
    deviation = xyzwpr_from_pose(invert_transform(T_C_W_targets) @ T_C_W)
    return ProbedFrame(
        "workpiece",
        T_C_W,
        np.vstack([P, L, q]),
        tilt,
        deviation,
        "the workpiece's targets as measured",
        "3-2-1",
        {"plane_rms": fit.plane_rms, "line_rms": fit.line_rms},
    )


def average_tracked(stream: TrackerStream, model: str, frames: int) -> NDArray[np.float64]:
    """The average pose in C of ``model`` over the next ``frames`` frames that track it.

    Raises:
        TrackerError: The model is lost in more than half of twice that many frames.
    """
    poses: list[NDArray[np.float64]] = []
    reason = None
    for _ in range(2 * frames):
        frame = stream.next_frame()
        T = frame.pose(model)
        if T is None:
            reason = frame.models[model].lost_reason
        else:
            poses.append(T)
            if len(poses) == frames:
                return average_poses(np.array(poses))
    raise TrackerError(f"the {model} model is lost ({reason}): it cannot be measured here")


@dataclass(frozen=True)
class PivotTcp:
    """The TCP found by pivoting the tool about the controller's TCP.

    Attributes:
        tcp_T: The point that stayed fixed (the controller's TCP) in the tool's target frame
            T [m]: the controller's tool frame error as the tracker sees it.
        rms_residual: RMS distance of each pose's point from the pivot point [m].
        max_rotation: Largest relative rotation between two poses [rad].
        poses: How many poses were measured.
    """

    tcp_T: NDArray[np.float64]
    rms_residual: float
    max_rotation: float
    poses: int


def pivot_tcp(link: RobotLink, stream: TrackerStream, *, register: int = 9) -> PivotTcp:
    """Tilt the tool about its TCP (±x, ±y of the tool by `PIVOT_ANGLE`), measure the tool's
    targets at rest at each pose, and find the point that stayed fixed; the robot returns to
    where it started.

    Raises:
        TrackerError: The tool's targets are lost at a pose.
        GeometryError: The poses do not determine the point (`tcp_from_pivot`).
    """
    T0 = link.read_pose()
    tilts = [np.eye(3), rot_x(PIVOT_ANGLE), rot_x(-PIVOT_ANGLE), rot_y(PIVOT_ANGLE)]
    tilts.append(rot_y(-PIVOT_ANGLE))
    measured = []
    try:
        for R in tilts:
            link.write_pr(register, T0 @ make_transform(R, np.zeros(3)))
            link.move_pr(register, PIVOT_SPEED)
            wait_motion(link, stream.now)
            pause(stream, PIVOT_SETTLE)
            measured.append(average_tracked(stream, "tool", PIVOT_FRAMES))
    finally:
        if link.alarm() is None:
            link.write_pr(register, T0)
            link.move_pr(register, PIVOT_SPEED)
            wait_motion(link, stream.now)
    fit = tcp_from_pivot(measured)
    return PivotTcp(
        fit.t_flange_tip, fit.rms_residual, float(np.radians(fit.max_rotation_deg)), len(tilts)
    )
