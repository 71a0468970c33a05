"""The 3-D scene of the cell: robot, tool and its targets, workpiece, tracker and its field of
view, the frames C, U, W, the actual and the desired tool, the TCP's trail.

Presentation only: every value shown comes from an engine `Snapshot`; nothing here computes
physics. World B (robot World) is the scene's root frame ``/cell``.
"""

from __future__ import annotations

import numpy as np
import viser
import yourdfpy
from numpy.typing import NDArray
from viser.extras import ViserUrdf
from viser.transforms import SO3

from engine.cell.description import CellSpec
from engine.session import Snapshot
from engine.tracker.visibility import TargetState

STATE_COLOURS = {  # RGB per target state
    TargetState.VISIBLE: (40, 200, 60),
    TargetState.OUT_OF_VIEW: (150, 150, 150),
    TargetState.BAD_INCIDENCE: (240, 160, 0),
    TargetState.OCCLUDED: (220, 30, 30),
}
_COLOURS = np.array([STATE_COLOURS[TargetState(k)] for k in range(4)], dtype=np.uint8)
TRAIL_COLOUR = (250, 120, 20)
LOST_COLOUR = (230, 20, 20)


def wxyz(R: NDArray[np.floating]) -> NDArray[np.float64]:
    """Unit quaternion (w, x, y, z) of a rotation matrix, as viser wants it."""
    return np.asarray(SO3.from_matrix(R).wxyz, dtype=np.float64)


def _place(handle: viser.SceneNodeHandle, T: NDArray[np.float64]) -> None:
    handle.position = T[:3, 3]
    handle.wxyz = wxyz(T[:3, :3])


def frustum_segments(spec: CellSpec) -> NDArray[np.float64]:
    """(N, 2, 3) edges of the tracker's measuring volume in C [m]: the rays from C to the far
    corners and the rectangles at the near and far range."""
    t = spec.tracker
    tx, ty = np.tan(t.half_angle_x), np.tan(t.half_angle_y)
    signs = [(-1, -1), (1, -1), (1, 1), (-1, 1)]

    def corners(z: float) -> NDArray[np.float64]:
        return np.array([[sx * tx * z, sy * ty * z, z] for sx, sy in signs])

    near, far = corners(t.range_min), corners(t.range_max)
    segs = [(np.zeros(3), c) for c in far]
    for rect in (near, far):
        segs += [(rect[i], rect[(i + 1) % 4]) for i in range(4)]
    return np.array(segs)


def target_plate(spec: CellSpec) -> tuple[NDArray[np.float64], float] | None:
    """The tool's target plate, for drawing: its pose in T (centred on the targets, z along
    their mean normal) and its radius [m]; None if the cell has no tool model."""
    tool = next((m for m in spec.models if m.attached_to == "tool"), None)
    if tool is None:
        return None
    centre = tool.points.mean(axis=0)
    z = tool.normals.mean(axis=0)
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 1.0, 0.0], z)
    if np.linalg.norm(x) < 1e-6:
        x = np.cross([1.0, 0.0, 0.0], z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = centre
    d = tool.points - centre
    radius = float(np.linalg.norm(d - np.outer(d @ z, z), axis=1).max()) + 0.01
    return T, radius


class _JointFrames:
    """Poses the URDF's joint frames from joint values, as `ViserUrdf.update_cfg` does, without
    its scene-graph query per joint (2 ms a call, most of the scene's update): each frame is
    the joint's origin times its rotation about its axis. Revolute and fixed joints only (the
    arms' URDFs are checked to have no others, `engine.robot.urdf_check`). Reads ViserUrdf's
    joint frames (viser 1.1.1, pinned); `tests/test_hmi_scene.py` checks both agree."""

    def __init__(self, urdf: ViserUrdf, joint_names: list[str]) -> None:
        joints = urdf._joint_map_values[: len(urdf._joint_frames)]
        self.frames = urdf._joint_frames
        self.origins = [np.asarray(j.origin, dtype=np.float64) for j in joints]
        self.axes = [
            None if j.type == "fixed" else np.asarray(j.axis, dtype=np.float64) for j in joints
        ]
        self.index = [joint_names.index(j.name) if j.type != "fixed" else -1 for j in joints]
        self._q: NDArray[np.float64] | None = None

    def update(self, q: NDArray[np.float64]) -> None:
        """Pose every joint frame for ``q`` (the snapshot's order); nothing if unchanged."""
        if self._q is not None and np.array_equal(q, self._q):
            return
        self._q = q.copy()
        for frame, T0, axis, k in zip(
            self.frames, self.origins, self.axes, self.index, strict=True
        ):
            if axis is None:
                T = T0
            else:
                T = T0.copy()
                T[:3, :3] = T0[:3, :3] @ SO3.exp(axis * q[k]).as_matrix()
            frame.wxyz = wxyz(T[:3, :3])
            frame.position = T[:3, 3]


class CellScene:
    """Scene nodes of one cell, updated from the session's snapshots.

    Args:
        server: The viser server (or a client, for a scene of its own).
        spec: The cell description (its URDF, tool, workpiece, tracker).
        joint_names: The URDF joints in the order of the snapshot's ``q``.
        T_B_root: The URDF root link's pose in World B.
    """

    def __init__(
        self,
        server: viser.ViserServer,
        spec: CellSpec,
        joint_names: list[str],
        T_B_root: NDArray[np.float64],
    ) -> None:
        self.server = server
        scene = server.scene
        self.root_frame = scene.add_frame("/cell", show_axes=False)
        self.robot_root = scene.add_frame(
            "/cell/robot", show_axes=False, position=T_B_root[:3, 3], wxyz=wxyz(T_B_root[:3, :3])
        )
        self.urdf = ViserUrdf(
            server,
            yourdfpy.URDF.load(str(spec.urdf), load_meshes=False),
            root_node_name="/cell/robot",
        )
        self._joint_order = [joint_names.index(n) for n in self.urdf.get_actuated_joint_names()]
        self._joints = _JointFrames(self.urdf, joint_names)
        self.floor = scene.add_grid(
            "/cell/floor",
            width=4.0,
            height=4.0,
            cell_size=0.25,
            position=(0.0, 0.0, T_B_root[2, 3]),
        )  # the floor: base_link's plane
        scene.add_label("/cell/B", "B (World)", position=(0.0, 0.0, 0.02))
        wp = spec.workpiece
        self.workpiece = scene.add_frame("/cell/workpiece", axes_length=0.05, axes_radius=0.002)
        scene.add_label("/cell/workpiece/label", "W", position=(0.0, 0.0, 0.01))
        scene.add_box(
            "/cell/workpiece/cube",
            dimensions=(wp.size,) * 3,
            color=(120, 140, 170),
            position=(wp.size / 2, wp.size / 2, -wp.size / 2),
        )
        scene.add_cylinder(
            "/cell/workpiece/hole",
            radius=wp.hole_diameter / 2,
            height=wp.hole_depth,
            color=(20, 20, 20),
            position=wp.hole_W - (0, 0, wp.hole_depth / 2 - 0.0005),
        )
        self.user_frame = scene.add_frame("/cell/user", axes_length=0.08, axes_radius=0.002)
        scene.add_label("/cell/user/label", "U", position=(0.0, 0.0, 0.01))
        self.tool = scene.add_frame("/cell/tool", axes_length=0.04, axes_radius=0.0015)
        scene.add_label("/cell/tool/label", "T actual", position=(0.0, 0.0, 0.03))
        scene.add_cylinder(
            "/cell/tool/pin",
            radius=spec.tool.pin_diameter / 2,
            height=spec.tool.pin_length,
            color=(180, 180, 190),
            position=(0.0, 0.0, -spec.tool.pin_length / 2),
        )
        plate = target_plate(spec)
        if plate is not None:
            T_T_plate, radius = plate
            scene.add_cylinder(
                "/cell/tool/plate",
                radius=radius,
                height=0.004,
                color=(60, 60, 70),
                opacity=0.6,
                position=T_T_plate[:3, 3],
                wxyz=wxyz(T_T_plate[:3, :3]),
            )
        self.desired = scene.add_frame(
            "/cell/desired", axes_length=0.03, axes_radius=0.0025, origin_color=(255, 0, 255)
        )
        self.desired_label = scene.add_label(
            "/cell/desired/label", "T desired", position=(0.0, 0.0, -0.03)
        )
        T_B_C = spec.tracker.T_B_C
        self.tracker = scene.add_frame(
            "/cell/tracker",
            axes_length=0.15,
            axes_radius=0.005,
            position=T_B_C[:3, 3],
            wxyz=wxyz(T_B_C[:3, :3]),
        )
        scene.add_box(
            "/cell/tracker/bar",
            dimensions=(spec.tracker.baseline + 0.1, 0.08, 0.08),
            color=(40, 40, 40),
        )
        scene.add_label("/cell/tracker/label", "C (C-Track)", position=(0.0, -0.08, 0.0))
        self.fov = scene.add_line_segments(
            "/cell/tracker/fov",
            frustum_segments(spec),
            colors=(150, 185, 235),
            thickness=1.0,
            thickness_units="screen",
        )
        n = sum(len(m.points) for m in spec.models)
        self.targets = scene.add_point_cloud(
            "/cell/targets",
            np.zeros((n, 3), dtype=np.float32),
            np.zeros((n, 3), dtype=np.uint8),
            point_size=0.008,
            point_shape="circle",
            precision="float32",  # float16 is ~1-2 mm off at 1-2 m: not enough for targets
        )
        self._centres: dict[str, NDArray[np.float64]] = {}  # each model's last known centre
        self.lost = {
            m.name: scene.add_label(
                f"/cell/lost_{m.name}", f"{m.name.upper()} LOST", visible=False, anchor="top-center"
            )
            for m in spec.models
        }
        # A lost model is also ringed in red: a wire sphere around its targets.
        self.lost_marks = {
            m.name: scene.add_icosphere(
                f"/cell/lost_mark_{m.name}",
                radius=float(np.linalg.norm(m.points - m.points.mean(axis=0), axis=1).max()) + 0.02,
                color=LOST_COLOUR,
                subdivisions=2,
                wireframe=True,
                visible=False,
            )
            for m in spec.models
        }
        self.trail = scene.add_line_segments(
            "/cell/trail",
            np.zeros((1, 2, 3), dtype=np.float32),
            colors=TRAIL_COLOUR,
            thickness=2.0,
            thickness_units="screen",
        )
        self.updates = 0  # snapshots shown

    def remove(self) -> None:
        """Take every node of this cell out of the scene (before another cell's): the robot's
        with the rest, all under ``/cell``."""
        self.root_frame.remove()

    def update(self, snap: Snapshot) -> None:
        """Show ``snap``: the robot and bodies where they are known to be (truly, else as
        measured), the targets where they were measured (where they are known to be if not
        seen), coloured by state."""
        pts, states, lost = [], [], []
        for m in snap.models:
            seen = m.states == TargetState.VISIBLE
            pts.append(np.where(seen[:, None], m.measured_B, m.points_B))
            states.append(m.states)
            lost.append((m, m.lost))
        trail = snap.trail
        with self.server.atomic():
            if snap.q is not None:
                self._joints.update(snap.q)
            if snap.T_B_T is not None:
                _place(self.tool, snap.T_B_T)
            _place(self.workpiece, snap.T_B_W)
            _place(self.user_frame, snap.T_B_U)
            if snap.T_B_T_desired is not None:
                _place(self.desired, snap.T_B_T_desired)
            self.desired.visible = snap.T_B_T_desired is not None
            points, colours = np.vstack(pts), _COLOURS[np.concatenate(states)]
            known = np.isfinite(points).all(axis=1)  # a lost model's, unknown: not drawn
            self.targets.points = points[known].astype(np.float32)
            self.targets.colors = colours[known]
            for m, why in lost:
                label, mark = self.lost[m.name], self.lost_marks[m.name]
                centre = m.points_B.mean(axis=0)
                if np.isfinite(centre).all():
                    self._centres[m.name] = centre
                centre = self._centres.get(m.name, centre)  # lost, unknown: where last known
                shown = why is not None and bool(np.isfinite(centre).all())
                if shown:
                    label.position = centre + np.array([0.0, 0.0, 0.06])
                    label.text = f"{m.name.upper()} LOST: {why}"
                    mark.position = centre
                label.visible = mark.visible = shown
            if len(trail) >= 2:
                self.trail.points = np.stack([trail[:-1], trail[1:]], axis=1).astype(np.float32)
        self.updates += 1
