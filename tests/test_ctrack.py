"""Tests of engine.tracker.ctrack (`SimTracker`) and of how `SimCell` feeds it.

Hand-placed target plates face the cameras at z ≈ 2.4 m in C; their true poses are known, so a
noise-free frame must return them exactly, and a target can be made to face away or be hidden
behind a hand-placed occluder. The cell tests run the default LR Mate 200iC cell at rest.
"""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from engine.cell.description import ModelSpec, TrackerSpec, load_cell
from engine.geometry import make_transform
from engine.robot.urdf_check import Primitive
from engine.sim.cell import SimCell
from engine.sim.links import SimTrackerStream
from engine.tracker.ctrack import OccluderGeometry, SimTracker
from engine.tracker.frame import TrackerFrame
from engine.tracker.visibility import Occluders, TargetState

SPEC = load_cell("lrmate200ic")

# A plate of six targets in its own frame M [m]: three at x < 0, three at x > 0, not symmetric.
PLATE = np.array(
    [
        [-0.08, -0.05, 0.0],
        [-0.06, 0.06, 0.01],
        [-0.07, 0.0, -0.005],
        [0.05, -0.06, 0.0],
        [0.07, 0.05, 0.008],
        [0.03, 0.01, 0.0],
    ]
)
UP = np.array([0.0, 0.0, 1.0])  # the plate's normals: +z of M
FACE_C = np.diag([1.0, -1.0, -1.0])  # M's +z onto C's -z: the plate faces the camera bar


def zero_noise(tracker: TrackerSpec) -> TrackerSpec:
    noise = replace(
        tracker.noise,
        sigma_lateral=np.zeros(2),
        sigma_depth=0.0,
        drift_sigma=np.zeros(3),
        systematic=0.0,
    )
    return replace(tracker, noise=noise)


def plate(name: str, n: int = 6, away: tuple[int, ...] = ()) -> ModelSpec:
    """The first ``n`` plate targets; those in ``away`` have their normal reversed."""
    normals = np.tile(UP, (n, 1))
    normals[list(away)] = -UP
    return ModelSpec(name, "world", PLATE[:n].copy(), normals)


def tracker_for(models: tuple[ModelSpec, ...], *, noisy: bool = False, seed: int = 0) -> SimTracker:
    spec = SPEC.tracker if noisy else zero_noise(SPEC.tracker)
    return SimTracker(spec, models, np.random.default_rng(seed))


def in_B(tracker: SimTracker, T_C_M: NDArray[np.float64]) -> NDArray[np.float64]:
    return tracker.T_B_C @ T_C_M


def facing_pose(x: float = 0.0, y: float = 0.0, z: float = 2.4) -> NDArray[np.float64]:
    return make_transform(FACE_C, (x, y, z))


def points_in_C(model: ModelSpec, T_C_M: NDArray[np.float64]) -> NDArray[np.float64]:
    return model.points @ T_C_M[:3, :3].T + T_C_M[:3, 3]


def occluders_in_C(*prims: Primitive) -> Occluders:
    """Primitives given directly in C (every link at the identity, T_C_B = I)."""
    links = sorted({p.link for p in prims})
    return OccluderGeometry(list(prims), {name: k for k, name in enumerate(links)}).posed(
        np.tile(np.eye(4), (len(links), 1, 1)), np.eye(4)
    )


def box(
    link: str, centre: tuple[float, float, float], half: tuple[float, float, float]
) -> Primitive:
    return Primitive(link, "box", make_transform(np.eye(3), centre), np.array(half))


def sphere(link: str, centre: NDArray[np.float64], radius: float) -> Primitive:
    return Primitive(link, "sphere", make_transform(np.eye(3), centre), np.array([radius, 0, 0]))


# -- registration ----------------------------------------------------------------------------


def test_noise_free_frame_returns_the_true_poses_of_the_cell_models() -> None:
    cell = SimCell(SPEC, seed=0)
    tracker = tracker_for(SPEC.models)
    T_B_M = cell.true_model_poses()
    frame = tracker.measure(0, 0.0, T_B_M, None)
    assert set(frame.models) == {m.name for m in SPEC.models}
    for model in SPEC.models:
        m = frame.models[model.name]
        T_true = tracker.T_C_B @ T_B_M[model.name]
        assert not m.lost and m.lost_reason is None
        assert m.n_visible == len(model.points)
        np.testing.assert_allclose(m.T_C_M, T_true, rtol=0, atol=1e-9)
        np.testing.assert_allclose(frame.pose(model.name), T_true, rtol=0, atol=1e-9)
        np.testing.assert_allclose(m.points_C, points_in_C(model, T_true), rtol=0, atol=1e-12)
        assert m.rms_residual < 1e-9


def test_noise_free_frame_returns_tilted_poses() -> None:
    """Plates turned by up to 25° about random axes (incidence stays under 60°)."""
    rng = np.random.default_rng(40)
    models = (plate("a"), plate("b", 5), plate("c", 4))
    tracker = tracker_for(models)
    for _ in range(10):
        T_C = {}
        for m, x in zip(models, (-0.5, 0.0, 0.5), strict=True):
            axis = rng.normal(size=3)
            angle = np.radians(rng.uniform(0.0, 25.0))
            tilt = Rotation.from_rotvec(angle * axis / np.linalg.norm(axis)).as_matrix()
            position = (x, rng.uniform(-0.3, 0.3), rng.uniform(2.0, 3.0))
            T_C[m.name] = make_transform(FACE_C @ tilt, position)
        frame = tracker.measure(0, 0.0, {k: in_B(tracker, T) for k, T in T_C.items()}, None)
        for name, T in T_C.items():
            m = frame.models[name]
            np.testing.assert_array_equal(m.states, TargetState.VISIBLE)
            np.testing.assert_allclose(m.T_C_M, T, rtol=0, atol=1e-9)


def test_noisy_residual_matches_the_linearised_expectation() -> None:
    """Residuals r = (I − P) e, P the projector onto the 6 rigid motions of the target set:
    E[N · rms²] = tr((I − P) Σ) with Σ the per-target, per-axis white variances. The drift is
    a rigid translation and drops out; the systematic field is nearly rigid over 0.25 m."""
    tool = SPEC.model("tool")  # eight targets on a ring around the pin
    cell = SimCell("lrmate200ic", seed=0)
    T_C_M = cell.tracker.T_C_B @ cell.true_tool_pose()  # the home pose: every target faces C
    tracker = tracker_for((tool,), noisy=True, seed=41)
    p = points_in_C(tool, T_C_M)
    n = len(p)
    q = p - p.mean(axis=0)
    J = np.zeros((3 * n, 6))
    for i in range(n):
        J[3 * i : 3 * i + 3, :3] = np.eye(3)
        J[3 * i : 3 * i + 3, 3:] = -np.array(
            [[0, -q[i, 2], q[i, 1]], [q[i, 2], 0, -q[i, 0]], [-q[i, 1], q[i, 0], 0]]
        )
    P = J @ np.linalg.pinv(J)
    var = tracker.noise.sigma(p).reshape(-1) ** 2
    expected_rms2 = np.trace((np.eye(3 * n) - P) @ np.diag(var)) / n

    T_B_M = {"tool": in_B(tracker, T_C_M)}
    frames = [tracker.measure(k, k / SPEC.tracker.rate, T_B_M, None) for k in range(400)]
    rms = np.array([f.models["tool"].rms_residual for f in frames])
    # One frame's rms² has a relative sd of about √(2 / 18) = 0.33: over 400 frames, 1.7 %.
    assert np.mean(rms**2) == pytest.approx(expected_rms2, rel=0.08)
    sigma = np.sqrt(var.reshape(n, 3).sum(axis=1).mean())
    assert 0.3 * sigma < np.median(rms) < sigma  # of the order of the per-target σ
    pos_err = np.array([np.linalg.norm(f.pose("tool")[:3, 3] - T_C_M[:3, 3]) for f in frames])
    assert np.max(pos_err) < 1e-3  # [m] within a millimetre of the truth


# -- lost models and the reasons -------------------------------------------------------------


def test_three_visible_targets_lose_the_model_and_four_keep_it() -> None:
    """Lost model first, so the tracked ones after it must get their own fits."""
    models = (plate("three", 6, away=(0, 2, 4)), plate("four", 5, away=(1,)), plate("six"))
    tracker = tracker_for(models)
    T_C = {"three": facing_pose(-0.5), "four": facing_pose(0.0), "six": facing_pose(0.5)}
    frame = tracker.measure(3, 0.1, {k: in_B(tracker, T) for k, T in T_C.items()}, None)

    lost = frame.models["three"]
    assert lost.lost and lost.T_C_M is None and frame.pose("three") is None
    assert np.isnan(lost.rms_residual)
    assert lost.n_visible == 3
    assert "3 of 6 targets visible" in lost.lost_reason
    assert "3 facing away" in lost.lost_reason
    expected = [TargetState.BAD_INCIDENCE, TargetState.VISIBLE] * 3
    np.testing.assert_array_equal(lost.states, expected)
    truth = points_in_C(models[0], T_C["three"])
    np.testing.assert_allclose(lost.points_C[1::2], truth[1::2], rtol=0, atol=1e-12)
    assert np.all(np.isnan(lost.points_C[0::2]))

    four = frame.models["four"]
    assert four.n_visible == 4 and four.states.shape == (5,) and four.lost_reason is None
    np.testing.assert_allclose(four.T_C_M, T_C["four"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(frame.pose("six"), T_C["six"], rtol=0, atol=1e-9)


def test_a_lone_lost_model() -> None:
    models = (plate("only", away=(0, 1, 2, 3)),)
    tracker = tracker_for(models)
    frame = tracker.measure(0, 0.0, {"only": in_B(tracker, facing_pose())}, None)
    assert frame.models["only"].lost
    assert "2 of 6 targets visible" in frame.models["only"].lost_reason


def test_out_of_range_model_is_lost_out_of_view() -> None:
    models = (plate("far"), plate("near"))
    tracker = tracker_for(models)
    T_B_M = {
        "far": in_B(tracker, facing_pose(z=SPEC.tracker.range_max + 0.2)),
        "near": in_B(tracker, facing_pose()),
    }
    frame = tracker.measure(0, 0.0, T_B_M, None)
    far = frame.models["far"]
    assert far.lost
    np.testing.assert_array_equal(far.states, TargetState.OUT_OF_VIEW)
    assert "0 of 6 targets visible" in far.lost_reason and "6 out of view" in far.lost_reason
    assert not frame.models["near"].lost


# A box 0.1 m in front of the plate's three x < 0 targets: their lines of sight cross it at
# x ≤ -0.034 m, those of the three x > 0 targets at x ≥ +0.006 m, and the box ends at -0.01 m.
LEFT_BOX = box("link_3", (-0.11, 0.0, 2.3), (0.1, 0.15, 0.02))


def test_occluded_targets_lose_the_model_and_the_reason_names_the_link() -> None:
    """Model "p" comes second, after a tracked model with a target hidden by another link."""
    models = (plate("q"), plate("p"))
    tracker = tracker_for(models)
    T_C = {"q": facing_pose(0.5), "p": facing_pose()}
    q0 = points_in_C(models[0], T_C["q"])[0]
    ball = sphere("link_6", q0 + 0.05 * (np.array([SPEC.tracker.baseline / 2, 0, 0]) - q0), 0.01)
    occ = occluders_in_C(LEFT_BOX, ball)
    frame = tracker.measure(0, 0.0, {k: in_B(tracker, T) for k, T in T_C.items()}, occ)
    q = frame.models["q"]
    np.testing.assert_array_equal(q.states, [TargetState.OCCLUDED] + [TargetState.VISIBLE] * 5)
    assert not q.lost
    m = frame.models["p"]
    np.testing.assert_array_equal(m.states, [TargetState.OCCLUDED] * 3 + [TargetState.VISIBLE] * 3)
    assert m.lost
    assert "3 of 6 targets visible" in m.lost_reason
    assert "3 occluded by link_3)" in m.lost_reason  # and by no other link


def test_the_reason_counts_every_cause_and_names_every_link() -> None:
    models = (plate("p", away=(5,)),)
    tracker = tracker_for(models)
    T_C_M = facing_pose()
    p3 = points_in_C(models[0], T_C_M)[3]
    toward_right_camera = np.array([SPEC.tracker.baseline / 2, 0, 0]) - p3
    ball = sphere("link_5", p3 + 0.05 * toward_right_camera, 0.01)
    occ = occluders_in_C(LEFT_BOX, ball)
    frame = tracker.measure(0, 0.0, {"p": in_B(tracker, T_C_M)}, occ)
    m = frame.models["p"]
    expected = [TargetState.OCCLUDED] * 4 + [TargetState.VISIBLE, TargetState.BAD_INCIDENCE]
    np.testing.assert_array_equal(m.states, expected)
    assert "1 of 6 targets visible" in m.lost_reason
    assert "1 facing away" in m.lost_reason
    assert "4 occluded by link_3, link_5" in m.lost_reason


def test_one_occluded_target_is_flagged_and_the_rest_still_register() -> None:
    models = (plate("p"),)
    tracker = tracker_for(models)
    T_C_M = facing_pose()
    p0 = points_in_C(models[0], T_C_M)[0]
    toward_right_camera = np.array([SPEC.tracker.baseline / 2, 0, 0]) - p0
    occ = occluders_in_C(sphere("link_6", p0 + 0.05 * toward_right_camera, 0.01))
    frame = tracker.measure(0, 0.0, {"p": in_B(tracker, T_C_M)}, occ)
    m = frame.models["p"]
    np.testing.assert_array_equal(m.states, [TargetState.OCCLUDED] + [TargetState.VISIBLE] * 5)
    assert not m.lost and m.lost_reason is None
    assert np.all(np.isnan(m.points_C[0])) and np.all(np.isfinite(m.points_C[1:]))
    np.testing.assert_allclose(m.T_C_M, T_C_M, rtol=0, atol=1e-9)


# -- timestamps ------------------------------------------------------------------------------


@pytest.mark.parametrize("latency", [SPEC.tracker.latency, 0.1])
def test_frame_timestamps(latency: float) -> None:
    models = (plate("p"),)
    spec = replace(zero_noise(SPEC.tracker), latency=latency)
    tracker = SimTracker(spec, models, np.random.default_rng(0))
    frame = tracker.measure(7, 1.25, {"p": in_B(tracker, facing_pose())}, None)
    assert isinstance(frame, TrackerFrame)
    assert frame.index == 7
    assert frame.t_exposure == 1.25
    assert frame.t_delivery - frame.t_exposure == pytest.approx(latency, abs=1e-12)


# -- fed by the simulated cell ---------------------------------------------------------------

RATE = SPEC.tracker.rate
LATENCY = SPEC.tracker.latency


def _frames(seed: int, n: int) -> list[TrackerFrame]:
    stream = SimTrackerStream(SimCell("lrmate200ic", seed=seed))
    return [stream.next_frame() for _ in range(n)]


def test_cell_file_values_used_below() -> None:
    assert RATE == 29.0 and LATENCY == pytest.approx(0.030)


def test_stream_frames_on_the_29_hz_grid_in_order() -> None:
    cell = SimCell("lrmate200ic", seed=1)
    stream = SimTrackerStream(cell)
    assert stream.rate == 29.0
    for k in range(40):
        frame = stream.next_frame()
        assert frame.index == k
        assert frame.t_exposure == pytest.approx(k / 29.0, abs=1e-12)
        assert frame.t_delivery - frame.t_exposure == pytest.approx(LATENCY, abs=1e-12)
        assert frame.t_delivery <= cell.now < frame.t_delivery + 1 / 29.0


def test_cell_delivers_each_frame_at_exposure_plus_latency() -> None:
    cell = SimCell("lrmate200ic", seed=2)
    for k in (0, 1, 5, 17):
        t_delivery = k / 29.0 + LATENCY
        cell.advance_to(t_delivery - 1e-6)
        assert all(f.index < k for f in cell.frames)
        cell.advance_to(t_delivery + 1e-6)
        assert cell.frames[-1].index == k
        assert cell.frames[-1].t_exposure == pytest.approx(k / 29.0, abs=1e-12)
    indices = [f.index for f in cell.frames]
    assert indices == list(range(len(indices)))


def _same(a: TrackerFrame, b: TrackerFrame) -> bool:
    if (a.index, a.t_exposure, a.t_delivery) != (b.index, b.t_exposure, b.t_delivery):
        return False
    for name, ma in a.models.items():
        mb = b.models[name]
        if not np.array_equal(ma.points_C, mb.points_C, equal_nan=True):
            return False
        if not np.array_equal(ma.states, mb.states) or ma.lost_reason != mb.lost_reason:
            return False
        if (ma.T_C_M is None) != (mb.T_C_M is None):
            return False
        if ma.T_C_M is not None and not np.array_equal(ma.T_C_M, mb.T_C_M):
            return False
    return set(a.models) == set(b.models)


def test_same_seed_same_frames_other_seed_other_frames() -> None:
    a, b, c = _frames(5, 12), _frames(5, 12), _frames(6, 12)
    assert all(_same(fa, fb) for fa, fb in zip(a, b, strict=True))
    assert not any(_same(fa, fc) for fa, fc in zip(a, c, strict=True))


def test_default_cell_sees_every_tool_and_workpiece_target_at_the_start() -> None:
    frame = _frames(7, 1)[0]
    for name in ("tool", "workpiece"):
        m = frame.models[name]
        assert not m.lost
        assert m.n_visible == len(SPEC.model(name).points)
        np.testing.assert_array_equal(m.states, TargetState.VISIBLE)
        assert np.all(np.isfinite(m.points_C))


def test_cell_frames_carry_the_true_poses() -> None:
    """Noise free, the frame's poses are the cell's ground truth through T_C_B; with noise,
    within a millimetre of it."""
    quiet = SimCell(replace(SPEC, tracker=zero_noise(SPEC.tracker)), seed=8)
    stream = SimTrackerStream(quiet)
    frame = stream.next_frame()
    T_C_B = quiet.tracker.T_C_B
    np.testing.assert_allclose(frame.pose("tool"), T_C_B @ quiet.true_tool_pose(), atol=1e-9)
    np.testing.assert_allclose(frame.pose("workpiece"), T_C_B @ quiet.T_B_W, atol=1e-9)
    np.testing.assert_allclose(frame.pose("reference"), T_C_B, atol=1e-9)
    moved = quiet.T_B_W @ make_transform(np.eye(3), (0.02, -0.01, 0.0))
    quiet.move_workpiece(moved)
    frame = stream.next_frame()
    np.testing.assert_allclose(frame.pose("workpiece"), T_C_B @ moved, atol=1e-9)

    noisy = SimCell("lrmate200ic", seed=8)
    frame = SimTrackerStream(noisy).next_frame()
    err = frame.pose("tool")[:3, 3] - (noisy.tracker.T_C_B @ noisy.true_tool_pose())[:3, 3]
    assert 0 < np.linalg.norm(err) < 1e-3


def test_the_arm_occludes_a_workpiece_moved_behind_it() -> None:
    """The workpiece's face targets put 0.3 m behind the upper arm (link_2's box) on the line
    from the right camera: occluded by link_2, and visible once the links are taken away."""
    cell = SimCell("lrmate200ic", seed=9)
    (upper_arm,) = [p for p in cell.nominal.primitives if (p.link, p.kind) == ("link_2", "box")]
    T_B_link = cell.true_arm.link_poses(cell._q_true())[cell.nominal.link_index["link_2"]]
    arm_C = (cell.tracker.T_C_B @ T_B_link @ upper_arm.T_link_geom)[:3, 3]
    camera_C = np.array([SPEC.tracker.baseline / 2, 0.0, 0.0])
    goal_C = arm_C + 0.3 * (arm_C - camera_C) / np.linalg.norm(arm_C - camera_C)
    wp = SPEC.model("workpiece")
    face = np.flatnonzero(wp.normals[:, 0] > 0.5)  # the six targets on the x = 100 mm face
    T_C_W = cell.tracker.T_C_B @ cell.T_B_W
    shift_B = cell.tracker.T_B_C[:3, :3] @ (goal_C - points_in_C(wp, T_C_W)[face].mean(axis=0))
    T_B_W = cell.T_B_W.copy()
    T_B_W[:3, 3] += shift_B
    cell.move_workpiece(T_B_W)

    m = SimTrackerStream(cell).next_frame().models["workpiece"]
    np.testing.assert_array_equal(m.states[face], TargetState.OCCLUDED)
    assert m.lost
    assert f"{len(face)} occluded by link_2" in m.lost_reason

    clear = cell.tracker.measure(0, 10.0, cell.true_model_poses(), None).models["workpiece"]
    np.testing.assert_array_equal(clear.states[face], TargetState.VISIBLE)


def test_collinear_visible_targets_lose_the_model() -> None:
    # Six targets, four of them on one line and facing the cameras, two facing away: four
    # are visible, enough in number, but the rotation about their line is undetermined.
    pts = np.array(
        [
            [-0.09, 0.0, 0.0],
            [-0.03, 0.0, 0.0],
            [0.02, 0.0, 0.0],
            [0.08, 0.0, 0.0],
            [0.0, 0.06, 0.0],
            [0.0, -0.06, 0.0],
        ]
    )
    normals = np.tile(UP, (6, 1))
    normals[4:] = -UP
    model = ModelSpec("bar", "world", pts, normals)
    tracker = tracker_for((model, plate("six")))
    frame = tracker.measure(
        0,
        0.0,
        {"bar": in_B(tracker, facing_pose(-0.3)), "six": in_B(tracker, facing_pose(0.3))},
        None,
    )
    bar = frame.models["bar"]
    assert bar.lost and bar.n_visible == 4
    assert "within 0.0 mm of a line" in str(bar.lost_reason)
    assert not frame.models["six"].lost


# -- frames of a scene at rest -----------------------------------------------------------------


def _equal_frames(a: TrackerFrame, b: TrackerFrame) -> bool:
    """Every field of every model bit for bit (NaN where not measured on both)."""
    if set(a.models) != set(b.models):
        return False
    for name, ma in a.models.items():
        mb = b.models[name]
        same_pose = (ma.T_C_M is None and mb.T_C_M is None) or (
            ma.T_C_M is not None and mb.T_C_M is not None and np.array_equal(ma.T_C_M, mb.T_C_M)
        )
        if not (
            same_pose
            and np.array_equal(ma.states, mb.states)
            and np.array_equal(ma.points_C, mb.points_C, equal_nan=True)
            and (
                ma.rms_residual == mb.rms_residual
                or np.isnan([ma.rms_residual, mb.rms_residual]).all()
            )
            and ma.lost_reason == mb.lost_reason
        ):
            return False
    return True


def test_frames_of_a_scene_at_rest_equal_frames_computed_anew() -> None:
    """A tracker keeps what a frame's geometry decides while nothing moves (states, the noise's
    site, the fit's model side): its frames are those of a tracker that computes everything
    again (occluders posed anew every frame), poses moving or not; only the noise is new."""
    models = (plate("seen"), plate("hidden"), plate("away", away=(0, 1, 2)))
    hider = box("link_3", (0.15, 0.0, 1.2), (0.25, 0.1, 0.02))  # halfway to "hidden"
    kept = tracker_for(models, noisy=True, seed=11)
    anew = tracker_for(models, noisy=True, seed=11)
    occluders = occluders_in_C(hider)
    here = {
        "seen": facing_pose(-0.3, -0.3),
        "hidden": facing_pose(0.3),
        "away": facing_pose(0, 0.3),
    }
    there = {**here, "seen": facing_pose(-0.25, -0.28)}
    frames = []
    for k, poses in enumerate([here, here, here, there, there, here]):
        T_B_M = {name: in_B(kept, T) for name, T in poses.items()}
        frame = kept.measure(k, k / 29.0, T_B_M, occluders)
        assert _equal_frames(frame, anew.measure(k, k / 29.0, T_B_M, occluders_in_C(hider)))
        frames.append(frame)
    assert frames[0].models["hidden"].lost and "occluded by link_3" in str(
        frames[0].models["hidden"].lost_reason
    )
    assert frames[0].models["away"].n_visible == 3
    seen = [f.models["seen"] for f in frames[:3]]
    assert seen[0].states is seen[1].states and not seen[0].states.flags.writeable
    assert not np.array_equal(seen[0].points_C, seen[1].points_C)  # new noise at every frame


def test_the_cell_poses_the_arm_again_when_it_moves() -> None:
    """Noise free, every frame carries the tool where it truly was at its exposure, while the
    arm moves and once it stands still again (an arm at rest is posed once)."""
    cell = SimCell(replace(SPEC, tracker=zero_noise(SPEC.tracker)), seed=8)
    q0 = cell.controller.q_cmd.copy()
    cell.controller.move_joint(q0 + np.radians([3.0, -2.0, 2.0, 5.0, 4.0, -6.0]), 0.5)
    n = 45  # frames: about 1.5 s, the move and a rest after it
    truth = []
    for k in range(n):
        cell.advance_to(k * cell.tracker.period)  # frame k is exposed at this instant
        truth.append(cell.tracker.T_C_B @ cell.true_tool_pose())
    cell.advance_to(n * cell.tracker.period + SPEC.tracker.latency)
    frames = {f.index: f for f in cell.frames}
    for k, T in enumerate(truth):
        np.testing.assert_allclose(frames[k].pose("tool"), T, atol=1e-9)
    assert not cell.controller.moving
    steps = [np.abs(b - a).max() for a, b in itertools.pairwise(truth)]
    assert sum(s > 1e-6 for s in steps) > 5 and steps[-3:] == [0.0, 0.0, 0.0]
