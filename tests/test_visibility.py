"""Tests of engine.tracker.visibility: hand-built lines of sight, and a brute-force reference.

The hand-built cases put one target at P = (0, 0, 2.5) m on the boresight of C, facing the
cameras, which sit at (±0.45, 0, 0) m. The line of sight to the right camera is
P + t·(C₊ − P) = (0.45 t, 0, 2.5 (1 − t)), t ∈ [0, 1]; its midpoint is M = (0.225, 0, 1.25).
Occluders are placed on, just off, or past the ends of that segment, so that the expected answer
follows from the construction alone.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from engine.geometry import invert_transform, make_transform
from engine.robot.urdf_check import Primitive
from engine.tracker.ctrack import OccluderGeometry
from engine.tracker.visibility import Occluders, SightMemory, TargetState, Volume, classify

HALF_BASELINE = 0.45  # [m]
RANGE = (1.7, 3.8)  # [m]
HALF_X = math.radians(28.0)
HALF_Y = math.radians(24.0)
MAX_INCIDENCE = math.radians(60.0)
CAMERAS_C = np.array([[-HALF_BASELINE, 0.0, 0.0], [HALF_BASELINE, 0.0, 0.0]])
VOLUME = Volume(
    RANGE[0],
    RANGE[1],
    math.tan(HALF_X),
    math.tan(HALF_Y),
    math.cos(MAX_INCIDENCE),
    CAMERAS_C,
)

P = np.array([0.0, 0.0, 2.5])  # [m] the target of the hand-built cases
FACING = np.array([0.0, 0.0, -1.0])  # its normal: straight at the camera bar
C_RIGHT = CAMERAS_C[1]
U = (C_RIGHT - P) / np.linalg.norm(C_RIGHT - P)  # unit direction target -> right camera
MID = (P + C_RIGHT) / 2  # (0.225, 0, 1.25)
N_XZ = np.array([-U[2], 0.0, U[0]])  # unit, perpendicular to U in the plane y = 0
R_AXIS_Y = Rotation.from_euler("x", 90, degrees=True).as_matrix()  # local z -> world -y


def v(x: float, y: float, z: float) -> NDArray[np.float64]:
    """A 3-vector (offsets from the reference points read as plain arithmetic)."""
    return np.array([x, y, z])


def _frame_with_z(z: NDArray[np.float64]) -> NDArray[np.float64]:
    """A rotation whose third column is the unit vector ``z``."""
    z = z / np.linalg.norm(z)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


R_AXIS_U = _frame_with_z(U)


def make_occluders(boxes: tuple = (), cylinders: tuple = (), spheres: tuple = ()) -> Occluders:
    """Occluders from (name, R, centre, half-extents), (name, R, centre, radius, half-length)
    and (name, centre, radius) tuples, with exact bounding spheres."""
    names = tuple(b[0] for b in boxes) + tuple(c[0] for c in cylinders)
    names += tuple(s[0] for s in spheres)
    box_R = np.array([b[1] for b in boxes], dtype=float).reshape(-1, 3, 3)
    box_c = np.array([b[2] for b in boxes], dtype=float).reshape(-1, 3)
    box_h = np.array([b[3] for b in boxes], dtype=float).reshape(-1, 3)
    cyl_R = np.array([c[1] for c in cylinders], dtype=float).reshape(-1, 3, 3)
    cyl_c = np.array([c[2] for c in cylinders], dtype=float).reshape(-1, 3)
    cyl_rh = np.array([(c[3], c[4]) for c in cylinders], dtype=float).reshape(-1, 2)
    sph_c = np.array([s[1] for s in spheres], dtype=float).reshape(-1, 3)
    sph_r = np.array([s[2] for s in spheres], dtype=float).reshape(-1)
    bound_r = np.concatenate(
        [np.linalg.norm(box_h, axis=1), np.hypot(cyl_rh[:, 0], cyl_rh[:, 1]), sph_r]
    )
    return Occluders(
        names,
        box_R,
        box_c,
        box_h,
        cyl_R,
        cyl_c,
        cyl_rh,
        sph_c,
        sph_r,
        np.concatenate([box_c, cyl_c, sph_c]),
        bound_r**2,
    )


def classify_one(
    point: NDArray[np.float64],
    normal: NDArray[np.float64] = FACING,
    occluders: Occluders | None = None,
) -> tuple[TargetState, str | None]:
    states, blockers = classify(point[None], normal[None], VOLUME, occluders)
    assert states.shape == (1,)
    return TargetState(int(states[0])), blockers[0]


# -- occlusion by one primitive --------------------------------------------------------------


BOX_CASES = {
    # name: (R, centre, half-extents, expected)
    "across both lines of sight": (np.eye(3), (0.0, 0.0, 1.25), (0.3, 0.05, 0.05), True),
    # The left line (x = -0.225 at mid-length) is clear: one blocked line is enough.
    "on the right line only": (np.eye(3), MID, (0.02, 0.02, 0.02), True),
    "beside, clear in y": (np.eye(3), MID + v(0.0, 0.03, 0.0), (0.02, 0.02, 0.02), False),
    "face just short of the line": (np.eye(3), MID + v(0, 0.02 + 1e-6, 0), (0.02,) * 3, False),
    "face just across the line": (np.eye(3), MID + v(0, 0.02 - 1e-6, 0), (0.02,) * 3, True),
    # A bar 0.6 m long in x at z = 1.25 spans both lines (x = ±0.225); turned 90° about z it
    # is 0.02 m wide in x and misses them.
    "bar across": (np.eye(3), (0.0, 0.0, 1.25), (0.3, 0.01, 0.01), True),
    "bar turned along y": (
        Rotation.from_euler("z", 90, degrees=True).as_matrix(),
        (0.0, 0.0, 1.25),
        (0.3, 0.01, 0.01),
        False,
    ),
    "behind the target": (np.eye(3), P + v(0.0, 0.0, 0.2), (0.1, 0.1, 0.05), False),
    "behind the camera": (np.eye(3), C_RIGHT + 0.2 * U, (0.05, 0.05, 0.05), False),
}


@pytest.mark.parametrize("case", list(BOX_CASES))
def test_box_occlusion(case: str) -> None:
    R, c, h, blocked = BOX_CASES[case]
    occ = make_occluders(boxes=(("link_3", R, c, h),))
    state, blocker = classify_one(P, occluders=occ)
    if blocked:
        assert (state, blocker) == (TargetState.OCCLUDED, "link_3")
    else:
        assert (state, blocker) == (TargetState.VISIBLE, None)


EPS = 1e-4  # [relative] how far off a boundary the just-in / just-out cases sit
CYL_R, CYL_HL = 0.02, 0.05  # [m] radius and half-length of the hand-built cylinder
CYLINDER_CASES = {
    # name: (R, centre, expected)
    "along the line of sight": (R_AXIS_U, MID, True),
    "along it, offset by half the radius": (R_AXIS_U, MID + v(0, 0.5 * CYL_R, 0), True),
    "along it, offset by 1.5 radius": (R_AXIS_U, MID + v(0, 1.5 * CYL_R, 0), False),
    "along it, starting 1 mm before the camera": (R_AXIS_U, C_RIGHT + U * (CYL_HL - 1e-3), True),
    "along it, beyond the camera": (R_AXIS_U, C_RIGHT + U * (CYL_HL + 1e-3), False),
    "along it, behind the target": (R_AXIS_U, P - U * (CYL_HL + 1e-3), False),
    "across it": (R_AXIS_Y, MID, True),
    "across, line just inside the radius": (R_AXIS_Y, MID + N_XZ * CYL_R * (1 - EPS), True),
    "across, line just outside the radius": (R_AXIS_Y, MID + N_XZ * CYL_R * (1 + EPS), False),
    "across, other side just outside": (R_AXIS_Y, MID - N_XZ * CYL_R * (1 + EPS), False),
    "across, line just inside a cap": (R_AXIS_Y, MID + v(0, CYL_HL * (1 - EPS), 0), True),
    "across, line just beyond a cap": (R_AXIS_Y, MID + v(0, CYL_HL * (1 + EPS), 0), False),
    "across, beyond the other cap": (R_AXIS_Y, MID - v(0, CYL_HL * (1 + EPS), 0), False),
    # Axis along C's z: the line (slope dx/dz = 0.18) enters and leaves through the caps.
    "axis along z, through both caps": (np.eye(3), MID, True),
    "axis along z, just outside": (np.eye(3), MID + v(0, CYL_R * (1 + EPS), 0), False),
}


@pytest.mark.parametrize("case", list(CYLINDER_CASES))
def test_cylinder_occlusion(case: str) -> None:
    R, c, blocked = CYLINDER_CASES[case]
    occ = make_occluders(cylinders=(("link_4", R, c, CYL_R, CYL_HL),))
    state, blocker = classify_one(P, occluders=occ)
    if blocked:
        assert (state, blocker) == (TargetState.OCCLUDED, "link_4")
    else:
        assert (state, blocker) == (TargetState.VISIBLE, None)


SPH_R = 0.03  # [m]
SPHERE_CASES = {
    "centred on the line": (MID, True),
    "line just inside the radius": (MID + N_XZ * SPH_R * (1 - EPS), True),
    "line just outside the radius": (MID + N_XZ * SPH_R * (1 + EPS), False),
    "just outside, in y": (MID + v(0, SPH_R * (1 + EPS), 0), False),
    "behind the target": (P - U * (SPH_R + 1e-3), False),
    "beyond the camera": (C_RIGHT + U * (SPH_R + 1e-3), False),
    "just covering the camera": (C_RIGHT + U * (SPH_R - 1e-3), True),
}


@pytest.mark.parametrize("case", list(SPHERE_CASES))
def test_sphere_occlusion(case: str) -> None:
    c, blocked = SPHERE_CASES[case]
    occ = make_occluders(spheres=(("link_6", c, SPH_R),))
    state, blocker = classify_one(P, occluders=occ)
    if blocked:
        assert (state, blocker) == (TargetState.OCCLUDED, "link_6")
    else:
        assert (state, blocker) == (TargetState.VISIBLE, None)


def test_the_blocker_named_is_the_primitive_in_the_way() -> None:
    """Primitives far from every line (culled) come first in each group: the name must still be
    the one of the primitive that blocks, target by target."""
    far = (5.0, 5.0, 1.0)
    occ = make_occluders(
        boxes=(("link_1", np.eye(3), far, (0.1,) * 3), ("link_2", np.eye(3), MID, (0.02,) * 3)),
        cylinders=(("link_3", np.eye(3), far, 0.1, 0.1), ("link_4", R_AXIS_Y, MID, 0.02, 0.05)),
        spheres=(("link_5", far, 0.1), ("link_6", (-0.225, 0.3, 1.25), 0.02)),
    )
    # Target 1 is P shifted by 0.6 m in y; its lines pass through (±0.225, 0.3, 1.25) at
    # mid-length, so the sphere of link_6 sits on its left line and clear of target 0's.
    points = np.array([P, P + v(0.0, 0.6, 0.0)])
    states, blockers = classify(points, np.tile(FACING, (2, 1)), VOLUME, occ)
    assert states[0] == TargetState.OCCLUDED
    assert blockers[0] in ("link_2", "link_4")  # both sit on the right line of target 0
    assert (states[1], blockers[1]) == (TargetState.OCCLUDED, "link_6")

    only_sphere = make_occluders(
        boxes=(("link_1", np.eye(3), far, (0.1,) * 3),),
        spheres=(("link_5", far, 0.1), ("link_6", (-0.225, 0.3, 1.25), 0.02)),
    )
    states, blockers = classify(points, np.tile(FACING, (2, 1)), VOLUME, only_sphere)
    assert list(states) == [TargetState.VISIBLE, TargetState.OCCLUDED]
    assert blockers == [None, "link_6"]


def test_no_occluders_and_empty_occluders_give_a_clear_view() -> None:
    assert classify_one(P) == (TargetState.VISIBLE, None)
    assert classify_one(P, occluders=make_occluders()) == (TargetState.VISIBLE, None)


# -- measuring volume ---------------------------------------------------------------------------

X_EDGE = math.tan(HALF_X) * 2.5  # [m] half-width of the field of view at z = 2.5 m
Y_EDGE = math.tan(HALF_Y) * 2.5
VOLUME_CASES = {
    "nearer than range_min": ((0.0, 0.0, RANGE[0] - 1e-4), TargetState.OUT_OF_VIEW),
    "just beyond range_min": ((0.0, 0.0, RANGE[0] + 1e-4), TargetState.VISIBLE),
    "just short of range_max": ((0.0, 0.0, RANGE[1] - 1e-4), TargetState.VISIBLE),
    "farther than range_max": ((0.0, 0.0, RANGE[1] + 1e-4), TargetState.OUT_OF_VIEW),
    "inside +x edge": ((X_EDGE - 1e-4, 0.0, 2.5), TargetState.VISIBLE),
    "outside +x edge": ((X_EDGE + 1e-4, 0.0, 2.5), TargetState.OUT_OF_VIEW),
    "inside -x edge": ((-X_EDGE + 1e-4, 0.0, 2.5), TargetState.VISIBLE),
    "outside -x edge": ((-X_EDGE - 1e-4, 0.0, 2.5), TargetState.OUT_OF_VIEW),
    "inside +y edge": ((0.0, Y_EDGE - 1e-4, 2.5), TargetState.VISIBLE),
    "outside +y edge": ((0.0, Y_EDGE + 1e-4, 2.5), TargetState.OUT_OF_VIEW),
    "outside -y edge": ((0.0, -Y_EDGE - 1e-4, 2.5), TargetState.OUT_OF_VIEW),
    "behind the tracker": ((0.0, 0.0, -2.5), TargetState.OUT_OF_VIEW),
}


@pytest.mark.parametrize("case", list(VOLUME_CASES))
def test_measuring_volume(case: str) -> None:
    point, expected = VOLUME_CASES[case]
    point = np.array(point)
    # A normal pointing at the camera bar's centre: facing both cameras (at most 15° off).
    normal = -point / np.linalg.norm(point)
    assert classify_one(point, normal) == (expected, None)


def test_out_of_view_wins_over_incidence_and_occlusion() -> None:
    point = np.array([0.0, 0.0, RANGE[1] + 0.1])
    occ = make_occluders(boxes=(("link_2", np.eye(3), (0.0, 0.0, 2.0), (0.5, 0.5, 0.1)),))
    assert classify_one(point, -FACING, occ) == (TargetState.OUT_OF_VIEW, None)
    assert classify_one(point, FACING, occ) == (TargetState.OUT_OF_VIEW, None)


# -- incidence -------------------------------------------------------------------------------

# From P the cameras are seen at β = atan(0.45 / 2.5) either side of -z in the xz plane.
BETA = math.atan(HALF_BASELINE / P[2])


def _tilted_x(alpha: float) -> NDArray[np.float64]:
    """The facing normal turned by ``alpha`` toward +x (toward the right camera)."""
    return np.array([math.sin(alpha), 0.0, -math.cos(alpha)])


def _tilted_y(alpha: float) -> NDArray[np.float64]:
    return np.array([0.0, math.sin(alpha), -math.cos(alpha)])


def test_incidence_boundary_in_the_baseline_plane() -> None:
    """Tilted by α toward one camera, the normal is α + β from the other: both within θ
    means α ≤ θ − β (49.80°), not θ (60°) as a single central camera would give."""
    alpha_max = MAX_INCIDENCE - BETA
    assert math.degrees(alpha_max) == pytest.approx(49.796, abs=1e-3)
    for sign in (1.0, -1.0):
        assert classify_one(P, _tilted_x(sign * (alpha_max - 1e-6)))[0] == TargetState.VISIBLE
        assert classify_one(P, _tilted_x(sign * (alpha_max + 1e-6)))[0] == TargetState.BAD_INCIDENCE
        # Within 60° of the bar's centre but not of the far camera.
        assert classify_one(P, _tilted_x(sign * math.radians(55)))[0] == (TargetState.BAD_INCIDENCE)


def test_incidence_boundary_across_the_baseline() -> None:
    """Tilted by α in y, the normal makes cos(inc) = cos α · cos β with both cameras."""
    alpha_max = math.acos(math.cos(MAX_INCIDENCE) / math.cos(BETA))
    assert math.degrees(alpha_max) == pytest.approx(59.47, abs=0.01)
    for sign in (1.0, -1.0):
        assert classify_one(P, _tilted_y(sign * (alpha_max - 1e-6)))[0] == TargetState.VISIBLE
        assert classify_one(P, _tilted_y(sign * (alpha_max + 1e-6)))[0] == TargetState.BAD_INCIDENCE


def test_facing_away_is_bad_incidence_even_when_occluded() -> None:
    occ = make_occluders(spheres=(("link_6", MID, SPH_R),))
    assert classify_one(P, -FACING) == (TargetState.BAD_INCIDENCE, None)
    assert classify_one(P, -FACING, occ) == (TargetState.BAD_INCIDENCE, None)
    assert classify_one(P, np.array([1.0, 0.0, 0.0]), occ) == (TargetState.BAD_INCIDENCE, None)
    assert classify_one(P, FACING, occ) == (TargetState.OCCLUDED, "link_6")


# -- the cull against a brute-force reference ------------------------------------------------

DELTA = 1e-3  # [m] growth of the primitives for the "no false hit" direction
N_SAMPLES = 6000  # along each line of sight: spacing ≤ 4.2 m / 6000 < DELTA


def _inside(
    points: NDArray[np.float64],
    kind: str,
    T_C_geom: NDArray[np.float64],
    size: NDArray,
    grow: float,
) -> NDArray[np.bool_]:
    """Point-in-primitive for (..., 3) points, the primitive grown by ``grow`` on every side."""
    local = (points - T_C_geom[:3, 3]) @ T_C_geom[:3, :3]
    if kind == "box":
        return np.all(np.abs(local) <= size + grow, axis=-1)
    if kind == "cylinder":
        radial = local[..., 0] ** 2 + local[..., 1] ** 2 <= (size[0] + grow) ** 2
        return radial & (np.abs(local[..., 2]) <= size[1] + grow)
    return np.sum(local**2, axis=-1) <= (size[0] + grow) ** 2


def _random_scene(
    rng: np.random.Generator, n_targets: int, n_prims: int
) -> tuple[NDArray, NDArray, list[Primitive], NDArray, NDArray, list[NDArray]]:
    """Targets in view facing the cameras, and primitives of 4 links strewn along their lines
    of sight (about half of them across one), on random link poses and a random T_C_B."""
    z = rng.uniform(1.8, 3.6, n_targets)
    x = rng.uniform(-0.9, 0.9, n_targets) * math.tan(HALF_X) * z
    y = rng.uniform(-0.9, 0.9, n_targets) * math.tan(HALF_Y) * z
    points = np.column_stack([x, y, z])
    normals = -points / np.linalg.norm(points, axis=1, keepdims=True)
    T_C_B = make_transform(Rotation.random(random_state=rng).as_matrix(), rng.normal(0, 1, 3))
    links = [f"link_{k}" for k in range(1, 5)]
    link_poses = np.array(
        [
            make_transform(Rotation.random(random_state=rng).as_matrix(), rng.normal(0, 1, 3))
            for _ in links
        ]
    )
    prims: list[Primitive] = []
    poses_C: list[NDArray] = []
    for _ in range(n_prims):
        kind = str(rng.choice(["box", "cylinder", "sphere"]))
        if kind == "box":
            size = rng.uniform(0.005, 0.1, 3)
        elif kind == "cylinder":
            size = np.array([rng.uniform(0.005, 0.08), rng.uniform(0.005, 0.2), 0.0])
        else:
            size = np.array([rng.uniform(0.005, 0.06), 0.0, 0.0])
        i, j = rng.integers(n_targets), rng.integers(2)
        on_line = points[i] + rng.uniform(0.05, 0.8) * (CAMERAS_C[j] - points[i])
        scale = min(size[0], 0.05) if kind != "box" else float(np.min(size))
        centre = on_line + rng.normal(0.0, 1.5 * scale, 3)
        T_C_geom = make_transform(Rotation.random(random_state=rng).as_matrix(), centre)
        link = int(rng.integers(len(links)))
        T_link_geom = invert_transform(T_C_B @ link_poses[link]) @ T_C_geom
        prims.append(Primitive(links[link], kind, T_link_geom, size))
        poses_C.append(T_C_geom)
    return points, normals, prims, link_poses, T_C_B, poses_C


@pytest.mark.parametrize("seed", [101, 102, 103, 104])
def test_classify_agrees_with_brute_force_sampling(seed: int) -> None:
    """Every line of sight that a dense sampling finds inside a primitive is OCCLUDED (the cull
    hides no hit), and every OCCLUDED target has a line within DELTA of the named link."""
    rng = np.random.default_rng(seed)
    n_targets, n_prims = 40, 16
    points, normals, prims, link_poses, T_C_B, poses_C = _random_scene(rng, n_targets, n_prims)
    link_index = {f"link_{k}": k - 1 for k in range(1, 5)}
    occ = OccluderGeometry(prims, link_index).posed(link_poses, T_C_B)
    states, blockers = classify(points, normals, VOLUME, occ)
    assert np.all(np.isin(states, [TargetState.VISIBLE, TargetState.OCCLUDED]))
    # Infinite bounding spheres switch the cull off: the answer must not change.
    no_cull = replace(occ, bound_r2=np.full_like(occ.bound_r2, np.inf))
    states_all, blockers_all = classify(points, normals, VOLUME, no_cull)
    np.testing.assert_array_equal(states, states_all)
    assert blockers == blockers_all

    t = np.linspace(1e-6, 1.0, N_SAMPLES)
    samples = points[:, None, None] + t[:, None] * (
        CAMERAS_C[None, :, None] - points[:, None, None]
    )
    hit = np.zeros((n_prims, n_targets), dtype=bool)  # some sample inside the primitive
    near = np.zeros((n_prims, n_targets), dtype=bool)  # some sample inside it grown by DELTA
    for k, (prim, T) in enumerate(zip(prims, poses_C, strict=True)):
        hit[k] = _inside(samples, prim.kind, T, prim.size, 0.0).any(axis=(1, 2))
        near[k] = _inside(samples, prim.kind, T, prim.size, DELTA).any(axis=(1, 2))

    occluded = states == TargetState.OCCLUDED
    assert 5 <= occluded.sum() <= n_targets - 5, "the scene must mix occluded and clear targets"
    np.testing.assert_array_equal(occluded[hit.any(axis=0)], True)
    np.testing.assert_array_equal(near.any(axis=0)[occluded], True)
    link_of = np.array([p.link for p in prims])
    for i in np.flatnonzero(occluded):
        assert blockers[i] in set(link_of[near[:, i]])
    for i in np.flatnonzero(~occluded):
        assert blockers[i] is None


_CENTRE_OFF = MID + v(0.45, 0.0, 0.0)  # 0.45 m off the right line, in x
_R_ALONG_X = Rotation.from_euler("y", 90, degrees=True).as_matrix()
FAR_CENTRED = {
    # A 1 m bar spanning x ∈ [0.175, 1.175] at z = 1.25, where the line is at x = 0.225.
    "long box": Primitive(
        "link_2", "box", make_transform(np.eye(3), _CENTRE_OFF), np.array([0.5, 0.01, 0.01])
    ),
    "long cylinder": Primitive(
        "link_3", "cylinder", make_transform(_R_ALONG_X, _CENTRE_OFF), np.array([0.01, 0.5, 0])
    ),
    # A disc 1 cm thick (axis along y) of radius 0.05 m, centred 0.04 m off the line in its
    # plane: only its rim is crossed, well outside a sphere of the half-length.
    "flat disc": Primitive(
        "link_4",
        "cylinder",
        make_transform(R_AXIS_Y, MID + 0.04 * N_XZ),
        np.array([0.05, 0.005, 0]),
    ),
}


@pytest.mark.parametrize("case", list(FAR_CENTRED))
def test_a_primitive_crossed_far_from_its_centre_still_blocks(case: str) -> None:
    """The bounding sphere OccluderGeometry gives each primitive must reach all of it."""
    prim = FAR_CENTRED[case]
    link_index = {prim.link: 0}
    occ = OccluderGeometry([prim], link_index).posed(np.eye(4)[None], np.eye(4))
    assert classify_one(P, occluders=occ) == (TargetState.OCCLUDED, prim.link)
    # Moved 0.1 m further out along its offset: the line now misses it by ≥ 0.05 m.
    offset = prim.T_link_geom[:3, 3] - MID
    shifted = make_transform(np.eye(3), 0.1 * offset / np.linalg.norm(offset))
    occ = OccluderGeometry([prim], link_index).posed(shifted[None], np.eye(4))
    assert classify_one(P, occluders=occ) == (TargetState.VISIBLE, None)


@pytest.mark.parametrize("seed", [201, 202])
def test_a_sight_memory_changes_no_answer(seed: int) -> None:
    """The links of a cluttered scene coming from 2 m aside in 5 mm steps, the targets
    trembling: classify with a `SightMemory` (which skips the occlusion test while nothing
    has moved far enough) gives at every step the states and blockers of a test made afresh;
    it skips tests while the links are away, and the occlusions appear as they arrive."""
    rng = np.random.default_rng(seed)
    points, normals, prims, link_poses, T_C_B, _ = _random_scene(rng, 30, 12)
    link_index = {f"link_{k}": k - 1 for k in range(1, 5)}
    geometry = OccluderGeometry(prims, link_index)
    memory = SightMemory()
    skipped, answers = 0, set()
    for k in range(420):
        aside_C = make_transform(np.eye(3), (0.0, 2.0 * max(1.0 - k / 400, 0.0), 0.0))
        occ = geometry.posed(link_poses, aside_C @ T_C_B)
        here = points + rng.normal(0.0, 1e-5, points.shape)
        skipped += memory.clear(here, np.ones(len(here), dtype=bool), VOLUME, occ)
        states, blockers = classify(here, normals, VOLUME, occ, memory)
        fresh_states, fresh_blockers = classify(here, normals, VOLUME, occ)
        np.testing.assert_array_equal(states, fresh_states)
        assert blockers == fresh_blockers
        answers.add(states.tobytes())
    assert skipped >= 50 and len(answers) >= 10
