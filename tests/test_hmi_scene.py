"""The HMI's 3-D scene, in process on a server at a free port (no browser)."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest
import viser
from scipy.spatial.transform import Rotation

from engine.session import Session
from engine.tracker.visibility import TargetState
from hmi.scene import STATE_COLOURS, CellScene, frustum_segments, wxyz


@pytest.fixture
def server() -> Iterator[viser.ViserServer]:
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield srv
    srv.stop()


@pytest.fixture
def session() -> Iterator[Session]:
    s = Session(seed=0, realtime=False)
    yield s
    s.close()


def _scene(server: viser.ViserServer, session: Session) -> CellScene:
    cell = session.exp.cell
    names = [str(n) for n in cell.nominal.model.names[1:]]
    return CellScene(server, cell.spec, names, cell.nominal.T_B_root)


def test_quaternions_agree_with_scipy() -> None:
    """wxyz() is scipy's quaternion (w first), up to sign, also at a 180° turn."""
    mats = [
        *Rotation.random(20, random_state=1).as_matrix(),
        Rotation.from_rotvec(np.pi * np.array([1.0, -1.0, 0.0]) / np.sqrt(2)).as_matrix(),
    ]
    for R in mats:
        q = wxyz(R)
        x, y, z, w = Rotation.from_matrix(R).as_quat()
        assert np.allclose(q, [w, x, y, z]) or np.allclose(q, [-w, -x, -y, -z])


def test_scene_follows_the_snapshot(server: viser.ViserServer, session: Session) -> None:
    """The tool, the workpiece and the desired pose are where the snapshot puts them; the
    targets are all shown, in float32 (float16 is ~1 mm off at 1 m), coloured by state."""
    scene = _scene(server, session)
    snap = session.snapshot()
    scene.update(snap)
    np.testing.assert_allclose(scene.tool.position, snap.T_B_T[:3, 3], atol=1e-9)
    np.testing.assert_allclose(scene.workpiece.position, snap.T_B_W[:3, 3], atol=1e-9)
    assert snap.T_B_T_desired is not None and scene.desired.visible
    np.testing.assert_allclose(scene.desired.position, snap.T_B_T_desired[:3, 3], atol=1e-9)
    n_targets = sum(len(m.points_B) for m in snap.models)
    assert scene.targets.points.shape == (n_targets, 3)
    assert scene.targets.points.dtype == np.float32
    visible = np.array(STATE_COLOURS[TargetState.VISIBLE], dtype=np.uint8)
    assert np.all(scene.targets.colors == visible)  # every target seen at the start
    # A seen target is drawn where it was measured: within the tracker's noise of the truth.
    gap = np.linalg.norm(
        scene.targets.points - np.vstack([m.points_B for m in snap.models]), axis=1
    )
    assert gap.max() < 0.5e-3


def test_a_lost_model_is_labelled(server: viser.ViserServer, session: Session) -> None:
    """A model lost in the frame gets a visible label with the reason; its targets take their
    states' colours and are drawn where they truly are."""
    scene = _scene(server, session)
    snap = session.snapshot()
    tool = snap.models[0]
    occluded = np.full_like(tool.states, int(TargetState.OCCLUDED))
    lost = replace(
        tool, states=occluded, measured_B=np.full_like(tool.points_B, np.nan), lost="occluded"
    )
    scene.update(replace(snap, models=(lost, *snap.models[1:])))
    label = scene.lost[tool.name]
    assert label.visible and "occluded" in label.text
    mark = scene.lost_marks[tool.name]  # ringed in red around its targets
    assert mark.visible
    np.testing.assert_allclose(mark.position, tool.points_B.mean(axis=0), atol=1e-9)
    n = len(tool.points_B)
    red = np.array(STATE_COLOURS[TargetState.OCCLUDED], dtype=np.uint8)
    assert np.all(scene.targets.colors[:n] == red)
    np.testing.assert_allclose(scene.targets.points[:n], tool.points_B, atol=1e-6)
    assert not scene.lost[snap.models[1].name].visible
    assert not scene.lost_marks[snap.models[1].name].visible


def test_field_of_view_edges(session: Session) -> None:
    """The frustum's rays end at the far range on the field's half angles; its rectangles
    lie at the near and far range."""
    spec = session.exp.cell.spec
    t = spec.tracker
    segs = frustum_segments(spec)
    rays, rects = segs[:4], segs[4:]
    assert np.allclose(rays[:, 0], 0.0)
    far = rays[:, 1]
    assert np.allclose(far[:, 2], t.range_max)
    assert np.allclose(np.abs(np.arctan2(far[:, 0], far[:, 2])), t.half_angle_x)
    assert np.allclose(np.abs(np.arctan2(far[:, 1], far[:, 2])), t.half_angle_y)
    z = rects[:, :, 2].ravel()
    assert np.all(np.isclose(z, t.range_min) | np.isclose(z, t.range_max))
    assert np.isclose(z, t.range_min).sum() == np.isclose(z, t.range_max).sum() == 8


def test_joint_frames_match_viser_urdf(server: viser.ViserServer, session: Session) -> None:
    """The scene's own posing of the joint frames equals ViserUrdf.update_cfg's, for random
    joint values (seeded)."""
    scene = _scene(server, session)
    rng = np.random.default_rng(4)
    q = session.snapshot().q
    for _ in range(5):
        qk = q + rng.uniform(-1.0, 1.0, q.shape)
        scene.urdf.update_cfg(qk[scene._joint_order])
        expected = [(f.position.copy(), f.wxyz.copy()) for f in scene._joints.frames]
        scene._joints.update(qk + 0.0)
        for f, (p, w) in zip(scene._joints.frames, expected, strict=True):
            np.testing.assert_allclose(f.position, p, atol=1e-12)
            assert np.allclose(f.wxyz, w, atol=1e-9) or np.allclose(f.wxyz, -w, atol=1e-9)
