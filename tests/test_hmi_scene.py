"""The HMI's 3-D scene, in process on a server at a free port (no browser)."""

from __future__ import annotations

import numpy as np
import pytest
import viser
from scipy.spatial.transform import Rotation

from engine import SimCell, SimTrackerStream
from hmi.scene import STATE_COLOURS, CellScene, wxyz


@pytest.fixture
def server():
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield srv
    srv.stop()


def test_quaternions_agree_with_scipy() -> None:
    mats = [
        *Rotation.random(20, random_state=1).as_matrix(),
        Rotation.from_rotvec(np.pi * np.array([1.0, -1.0, 0.0]) / np.sqrt(2)).as_matrix(),
    ]
    for R in mats:
        q = wxyz(R)
        x, y, z, w = Rotation.from_matrix(R).as_quat()
        assert np.allclose(q, [w, x, y, z]) or np.allclose(q, [-w, -x, -y, -z])


def test_scene_follows_the_cell(server: viser.ViserServer) -> None:
    cell = SimCell("lrmate200ic", seed=0)
    stream = SimTrackerStream(cell)
    scene = CellScene(server, cell)
    frame = stream.next_frame()
    scene.update(frame)
    T_B_T = cell.true_tool_pose()
    np.testing.assert_allclose(scene.tool.position, T_B_T[:3, 3], atol=1e-6)
    n_targets = sum(len(m.points) for m in cell.spec.models)
    assert scene.targets.points.shape == (n_targets, 3)
    visible = np.array(STATE_COLOURS[0], dtype=np.uint8)
    assert np.all(scene.targets.colors == visible)  # every target seen at the start
    # Positions at full precision (viser's default float16 would be ~1 mm off at 1 m).
    assert scene.targets.points.dtype == np.float32
