"""The 3-D scene of the cell: robot, tool targets, workpiece, tracker, frames.

Presentation only: every value shown comes from the engine (`engine.SimCell` and the frames
of its tracker); nothing here computes physics.
"""

from __future__ import annotations

import numpy as np
import viser
import yourdfpy
from numpy.typing import NDArray
from viser.extras import ViserUrdf
from viser.transforms import SO3

from engine import SimCell, TrackerFrame
from engine.tracker.visibility import TargetState

STATE_COLOURS = {  # RGB per target state
    TargetState.VISIBLE: (40, 200, 60),
    TargetState.OUT_OF_VIEW: (150, 150, 150),
    TargetState.BAD_INCIDENCE: (240, 160, 0),
    TargetState.OCCLUDED: (220, 30, 30),
}


def wxyz(R: NDArray[np.floating]) -> NDArray[np.float64]:
    """Unit quaternion (w, x, y, z) of a rotation matrix, as viser wants it."""
    return np.asarray(SO3.from_matrix(R).wxyz, dtype=np.float64)


class CellScene:
    """Scene nodes of one cell, updated from the cell's ground truth and tracker frames.

    World B (robot World) is the scene's root frame ``/cell``.
    """

    def __init__(self, server: viser.ViserServer, cell: SimCell) -> None:
        self.server = server
        self.cell = cell
        spec = cell.spec
        scene = server.scene
        # The URDF root is base_link, below World B by the J2 height.
        T_B_root = cell.nominal.T_B_root
        scene.add_frame("/cell", show_axes=False)
        self.root = scene.add_frame(
            "/cell/robot", show_axes=False, position=T_B_root[:3, 3], wxyz=wxyz(T_B_root[:3, :3])
        )
        self.urdf = ViserUrdf(
            server,
            yourdfpy.URDF.load(str(spec.urdf), load_meshes=False),
            root_node_name="/cell/robot",
        )
        self._joint_order = [
            cell.nominal.model.getJointId(n) - 1 for n in self.urdf.get_actuated_joint_names()
        ]
        scene.add_grid(
            "/cell/floor",
            width=4.0,
            height=4.0,
            cell_size=0.25,
            position=(0.0, 0.0, T_B_root[2, 3]),
        )  # the floor: base_link's plane
        wp = spec.workpiece
        self.workpiece = scene.add_frame("/cell/workpiece", axes_length=0.05, axes_radius=0.002)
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
        self.tool = scene.add_frame("/cell/tool", axes_length=0.04, axes_radius=0.0015)
        scene.add_cylinder(
            "/cell/tool/pin",
            radius=spec.tool.pin_diameter / 2,
            height=spec.tool.pin_length,
            color=(180, 180, 190),
            position=(0.0, 0.0, -spec.tool.pin_length / 2),
        )
        T_B_C = spec.tracker.T_B_C
        scene.add_frame(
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
        scene.add_label("/cell/tracker/label", "C-Track (C)")
        self.targets = scene.add_point_cloud(
            "/cell/targets",
            np.zeros((1, 3)),
            np.zeros((1, 3), dtype=np.uint8),
            point_size=0.008,
            point_shape="circle",
            precision="float32",
        )

    def update(self, frame: TrackerFrame | None) -> None:
        """Move the robot and the bodies to the truth, colour the targets from ``frame``."""
        cell = self.cell
        q = cell.true_joint_values()
        T_B_T = cell.true_tool_pose()
        with self.server.atomic():
            self.urdf.update_cfg(q[self._joint_order])
            self.tool.position, self.tool.wxyz = T_B_T[:3, 3], wxyz(T_B_T[:3, :3])
            self.workpiece.position = cell.T_B_W[:3, 3]
            self.workpiece.wxyz = wxyz(cell.T_B_W[:3, :3])
            if frame is not None:
                pts, cols = [], []
                poses = cell.true_model_poses(T_B_T)
                for model in cell.spec.models:
                    T = poses[model.name]
                    pts.append(model.points @ T[:3, :3].T + T[:3, 3])
                    states = frame.models[model.name].states
                    cols.append(np.array([STATE_COLOURS[TargetState(s)] for s in states]))
                self.targets.points = np.vstack(pts).astype(np.float32)
                self.targets.colors = np.vstack(cols).astype(np.uint8)
