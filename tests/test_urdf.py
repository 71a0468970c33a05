"""Tests of the robot descriptions robots/lrmate200ic.urdf and robots/m20ia.urdf.

The reference values are typed in from the project's robot notes (ROS-Industrial kinematics, the
FANUC forward-kinematics test vectors) and checked against the XML itself, pinocchio and yourdfpy.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yourdfpy
from scipy.spatial.transform import Rotation

ROBOTS_DIR = Path(__file__).resolve().parent.parent / "robots"
URDF_PATHS = {
    "lrmate200ic": ROBOTS_DIR / "lrmate200ic.urdf",
    "m20ia": ROBOTS_DIR / "m20ia.urdf",
}
ROBOTS = tuple(URDF_PATHS)

MOVABLE_LINKS = ("link_1", "link_2", "link_3", "link_4", "link_5", "link_6")
LINK_NAMES = {"base_link", *MOVABLE_LINKS, "flange", "tool0", "base"}
MASSLESS_FRAMES = ("base", "flange", "tool0")
GRAVITY = 9.81  # [m/s^2]

# Per joint: parent, child, origin xyz [m], axis, lower [deg], upper [deg], max speed [deg/s].
JOINT_TABLE = {
    "lrmate200ic": {
        "joint_1": ("base_link", "link_1", (0, 0, 0.330), (0, 0, 1), -170, 170, 350),
        "joint_2": ("link_1", "link_2", (0.075, 0, 0), (0, 1, 0), -60, 140, 350),
        "joint_3": ("link_2", "link_3", (0, 0, 0.300), (0, -1, 0), -142, 230, 400),
        "joint_4": ("link_3", "link_4", (0, 0, 0.075), (-1, 0, 0), -190, 190, 450),
        "joint_5": ("link_4", "link_5", (0.320, 0, 0), (0, -1, 0), -120, 120, 450),
        "joint_6": ("link_5", "link_6", (0.080, 0, 0), (-1, 0, 0), -360, 360, 720),
    },
    "m20ia": {
        "joint_1": ("base_link", "link_1", (0, 0, 0.525), (0, 0, 1), -170, 170, 195),
        "joint_2": ("link_1", "link_2", (0.150, 0, 0), (0, 1, 0), -100, 160, 175),
        "joint_3": ("link_2", "link_3", (0, 0, 0.790), (0, -1, 0), -185, 273.12, 180),
        "joint_4": ("link_3", "link_4", (0, 0, 0.250), (-1, 0, 0), -200, 200, 360),
        "joint_5": ("link_4", "link_5", (0.835, 0, 0), (0, -1, 0), -140, 140, 360),
        "joint_6": ("link_5", "link_6", (0.100, 0, 0), (-1, 0, 0), -270, 270, 550),
    },
}
J2_HEIGHT_M = {"lrmate200ic": 0.330, "m20ia": 0.525}

# Faceplate tool0 in FANUC World `base`: FANUC J1..J6 [deg], X Y Z [mm], W P R [deg].
FK_VECTORS = [
    ("lrmate200ic", (0, 0, 0, 0, 0, 0), (475, 0, 375), (180, -90, 0)),
    ("lrmate200ic", (0, 0, 0, 0, -90, 0), (395, 0, 295), (180, 0, 0)),
    (
        "lrmate200ic",
        (30, 20, -10, 40, -50, 60),
        (494.501, 240.014, 245.039),
        (137.981, 21.855, 99.615),
    ),
    ("m20ia", (0, 0, 0, 0, 0, 0), (1085, 0, 1040), (180, -90, 0)),
    ("m20ia", (0, 0, 0, 0, -90, 0), (985, 0, 940), (180, 0, 0)),
]

# FANUC J2 = 90 deg, J3 = 0 deg: upper arm and forearm both horizontal, pointing forward.
STRETCHED_FANUC_DEG = (0, 90, 0, 0, 0, 0)
J2_GRAVITY_TORQUE_RANGE_NM = {"lrmate200ic": (20.0, 200.0), "m20ia": (500.0, 5000.0)}
# tool0 in `base` at that pose: (a1 + a2 + d4 + d6, 0, a3) [m].
STRETCHED_TOOL0_M = {"lrmate200ic": (0.775, 0, 0.075), "m20ia": (1.875, 0, 0.250)}

# A point 2 m in front of the robot and 1 m above the floor, in base_link [m].
EYE_POINT_M = np.array([2.0, 0.0, 1.0])


def fanuc_to_urdf_rad(joints_fanuc_deg: tuple[float, ...]) -> np.ndarray:
    """FANUC J1..J6 [deg] to URDF joint values [rad]: j3_urdf = J3_fanuc + J2_fanuc."""
    q = np.radians(np.asarray(joints_fanuc_deg, dtype=float))
    q[2] += q[1]
    return q


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def wpr_matrix(wpr_deg: tuple[float, float, float]) -> np.ndarray:
    """FANUC W P R [deg] to a rotation matrix, R = Rz(R) Ry(P) Rx(W), written out by hand."""
    w, p, r = np.radians(wpr_deg)
    return rot_z(r) @ rot_y(p) @ rot_x(w)


def floats(text: str | None) -> np.ndarray:
    assert text is not None
    return np.array([float(v) for v in text.split()])


def xml_joints(robot: str) -> dict[str, ET.Element]:
    root = ET.parse(URDF_PATHS[robot]).getroot()
    return {j.get("name"): j for j in root.iter("joint")}


def load_pinocchio(robot: str) -> pin.Model:
    return pin.buildModelFromUrdf(str(URDF_PATHS[robot]))


def q_index(model: pin.Model, joint_name: str) -> int:
    return model.joints[model.getJointId(joint_name)].idx_q


def urdf_q(model: pin.Model, joints_fanuc_deg: tuple[float, ...]) -> np.ndarray:
    """Pinocchio configuration for FANUC joint angles, placed by joint name."""
    q = pin.neutral(model)
    for i, value in enumerate(fanuc_to_urdf_rad(joints_fanuc_deg)):
        q[q_index(model, f"joint_{i + 1}")] = value
    return q


def fk_base_tool0(model: pin.Model, q: np.ndarray) -> pin.SE3:
    """Pose of tool0 in the FANUC World frame `base` (not base_link)."""
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    T_bl_base = data.oMf[model.getFrameId("base")]
    T_bl_tool0 = data.oMf[model.getFrameId("tool0")]
    return T_bl_base.actInv(T_bl_tool0)


def primitive_x_extent(geometry: yourdfpy.Geometry, T: np.ndarray) -> float:
    """Largest x reached by a primitive placed at pose T (4x4)."""
    R, centre = T[:3, :3], T[:3, 3]
    if geometry.box is not None:
        half = np.asarray(geometry.box.size) / 2
        return float(centre[0] + np.abs(R[0]) @ half)
    if geometry.cylinder is not None:
        axis_x = abs(R[0, 2])
        radial = math.sqrt(max(0.0, 1.0 - axis_x**2))
        cyl = geometry.cylinder
        return float(centre[0] + axis_x * cyl.length / 2 + radial * cyl.radius)
    assert geometry.sphere is not None
    return float(centre[0] + geometry.sphere.radius)


def primitive_contains(geometry: yourdfpy.Geometry, T: np.ndarray, point: np.ndarray) -> bool:
    """Whether a point (in the frame of T) lies inside the primitive placed at pose T."""
    p = T[:3, :3].T @ (point - T[:3, 3])
    if geometry.box is not None:
        return bool(np.all(np.abs(p) <= np.asarray(geometry.box.size) / 2 + 1e-9))
    if geometry.cylinder is not None:
        cyl = geometry.cylinder
        return bool(abs(p[2]) <= cyl.length / 2 + 1e-9 and math.hypot(p[0], p[1]) <= cyl.radius)
    assert geometry.sphere is not None
    return bool(np.linalg.norm(p) <= geometry.sphere.radius + 1e-9)


def primitive_signature(element: yourdfpy.Visual | yourdfpy.Collision) -> tuple:
    g = element.geometry
    if g.box is not None:
        dims = tuple(np.round(g.box.size, 9))
    elif g.cylinder is not None:
        dims = (round(g.cylinder.radius, 9), round(g.cylinder.length, 9))
    else:
        dims = (round(g.sphere.radius, 9),)
    origin = np.eye(4) if element.origin is None else element.origin
    return (element.name, dims, tuple(np.round(origin, 9).ravel()))


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request: pytest.FixtureRequest) -> str:
    return request.param


@pytest.fixture(scope="module")
def urdf(robot: str) -> yourdfpy.URDF:
    return yourdfpy.URDF.load(str(URDF_PATHS[robot]), load_meshes=False, build_scene_graph=True)


# ---------------------------------------------------------------- XML against the table


def test_revolute_joints_match_table(robot: str) -> None:
    joints = xml_joints(robot)
    for name, (parent, child, xyz, axis, lower, upper, speed) in JOINT_TABLE[robot].items():
        joint = joints[name]
        assert joint.get("type") == "revolute", name
        assert joint.find("parent").get("link") == parent, name
        assert joint.find("child").get("link") == child, name
        origin = joint.find("origin")
        np.testing.assert_allclose(floats(origin.get("xyz")), xyz, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(floats(origin.get("rpy")), 0.0, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(floats(joint.find("axis").get("xyz")), axis, err_msg=name)
        limit = joint.find("limit")
        assert math.degrees(float(limit.get("lower"))) == pytest.approx(lower, abs=1e-6), name
        assert math.degrees(float(limit.get("upper"))) == pytest.approx(upper, abs=1e-6), name
        assert math.degrees(float(limit.get("velocity"))) == pytest.approx(speed, abs=1e-6), name
        assert float(limit.get("effort")) > 0, name


def test_fixed_frames_match_table(robot: str) -> None:
    joints = xml_joints(robot)
    revolute = {n for n, j in joints.items() if j.get("type") == "revolute"}
    assert revolute == set(JOINT_TABLE[robot])
    expected = {
        "base_link-base": ("base_link", "base", (0, 0, J2_HEIGHT_M[robot]), (0, 0, 0)),
        "joint_6-flange": ("link_6", "flange", (0, 0, 0), (0, 0, 0)),
        "flange-tool0": ("flange", "tool0", (0, 0, 0), (math.pi, -math.pi / 2, 0)),
    }
    assert set(joints) == revolute | set(expected)
    for name, (parent, child, xyz, rpy) in expected.items():
        joint = joints[name]
        assert joint.get("type") == "fixed", name
        assert joint.find("parent").get("link") == parent, name
        assert joint.find("child").get("link") == child, name
        origin = joint.find("origin")
        np.testing.assert_allclose(floats(origin.get("xyz")), xyz, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(floats(origin.get("rpy")), rpy, atol=1e-9, err_msg=name)


# ---------------------------------------------------------------- loading


def test_loads_in_pinocchio(robot: str) -> None:
    model = load_pinocchio(robot)
    assert model.nq == 6
    assert [model.names[i] for i in range(1, model.njoints)] == [f"joint_{i}" for i in range(1, 7)]
    body_frames = {f.name for f in model.frames if f.type == pin.FrameType.BODY}
    assert body_frames == LINK_NAMES
    for name, (*_, lower, upper, speed) in JOINT_TABLE[robot].items():
        i = q_index(model, name)
        assert math.degrees(model.lowerPositionLimit[i]) == pytest.approx(lower, abs=1e-6)
        assert math.degrees(model.upperPositionLimit[i]) == pytest.approx(upper, abs=1e-6)
        assert math.degrees(model.velocityLimit[i]) == pytest.approx(speed, abs=1e-6)
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    T_bl_base = data.oMf[model.getFrameId("base")]
    np.testing.assert_allclose(T_bl_base.translation, [0, 0, J2_HEIGHT_M[robot]], atol=1e-12)
    np.testing.assert_allclose(T_bl_base.rotation, np.eye(3), atol=1e-12)


def test_loads_in_yourdfpy(robot: str, urdf: yourdfpy.URDF) -> None:
    default = yourdfpy.URDF.load(str(URDF_PATHS[robot]))
    for loaded in (urdf, default):
        assert loaded.validate()
        assert set(loaded.link_map) == LINK_NAMES
        assert loaded.base_link == "base_link"
        assert loaded.actuated_joint_names == [f"joint_{i}" for i in range(1, 7)]
        T_bl_base = loaded.get_transform("base", "base_link")
        np.testing.assert_allclose(T_bl_base[:3, 3], [0, 0, J2_HEIGHT_M[robot]], atol=1e-12)
        np.testing.assert_allclose(T_bl_base[:3, :3], np.eye(3), atol=1e-12)


def test_pinocchio_and_yourdfpy_agree(robot: str, urdf: yourdfpy.URDF) -> None:
    model = load_pinocchio(robot)
    data = model.createData()
    rng = np.random.default_rng(20240601)
    for _ in range(5):
        q = rng.uniform(model.lowerPositionLimit, model.upperPositionLimit)
        pin.framesForwardKinematics(model, data, q)
        urdf.update_cfg({name: q[q_index(model, name)] for name in urdf.actuated_joint_names})
        for frame in ("link_3", "link_5", "tool0"):
            T_pin = data.oMf[model.getFrameId(frame)].homogeneous
            np.testing.assert_allclose(urdf.get_transform(frame, "base_link"), T_pin, atol=1e-9)
    urdf.update_cfg(np.zeros(6))


# ---------------------------------------------------------------- forward kinematics


def test_fanuc_to_urdf_couples_j3_with_j2() -> None:
    q = fanuc_to_urdf_rad((10, 20, -30, 40, 50, 60))
    np.testing.assert_allclose(np.degrees(q), [10, 20, -10, 40, 50, 60])


def test_scipy_extrinsic_xyz_is_fanuc_wpr() -> None:
    rng = np.random.default_rng(7)
    for wpr in rng.uniform(-180, 180, size=(20, 3)):
        wpr[1] /= 2  # P in (-90, 90): away from the singularity
        rot = Rotation.from_euler("xyz", wpr, degrees=True)
        np.testing.assert_allclose(rot.as_matrix(), wpr_matrix(tuple(wpr)), atol=1e-12)
        np.testing.assert_allclose(rot.as_euler("xyz", degrees=True), wpr, atol=1e-9)


def angle_error_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs((np.asarray(a) - np.asarray(b) + 180.0) % 360.0 - 180.0)


@pytest.mark.parametrize(("robot", "joints_deg", "xyz_mm", "wpr_deg"), FK_VECTORS)
def test_forward_kinematics_vectors(
    robot: str,
    joints_deg: tuple[float, ...],
    xyz_mm: tuple[float, float, float],
    wpr_deg: tuple[float, float, float],
) -> None:
    model = load_pinocchio(robot)
    T_base_tool0 = fk_base_tool0(model, urdf_q(model, joints_deg))
    np.testing.assert_allclose(T_base_tool0.translation * 1000.0, xyz_mm, atol=1e-3)
    if abs(abs(wpr_deg[1]) - 90.0) < 1e-9:
        # On the WPR singularity only W - R (or W + R) is defined: compare matrices.
        np.testing.assert_allclose(T_base_tool0.rotation, wpr_matrix(wpr_deg), atol=1e-8)
    else:
        wpr = Rotation.from_matrix(T_base_tool0.rotation).as_euler("xyz", degrees=True)
        assert np.all(angle_error_deg(wpr, wpr_deg) < 1e-3), wpr


# ---------------------------------------------------------------- mass and inertia


def xml_link_masses(robot: str) -> dict[str, float]:
    root = ET.parse(URDF_PATHS[robot]).getroot()
    masses = {}
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is not None:
            masses[link.get("name")] = float(inertial.find("mass").get("value"))
    return masses


def test_total_masses() -> None:
    totals = {robot: sum(xml_link_masses(robot).values()) for robot in ROBOTS}
    assert 20.0 <= totals["lrmate200ic"] <= 35.0
    assert 7.0 <= totals["m20ia"] / totals["lrmate200ic"] <= 13.0


def test_mass_decreases_towards_the_wrist(robot: str) -> None:
    masses = xml_link_masses(robot)
    assert set(masses) == {"base_link", *MOVABLE_LINKS}
    chain = [masses[name] for name in ("base_link", *MOVABLE_LINKS)]
    assert all(m > 0 for m in chain)
    assert chain == sorted(chain, reverse=True)
    # pinocchio carries base_link on the universe and every moving link on its joint.
    model = load_pinocchio(robot)
    assert model.inertias[0].mass == pytest.approx(masses["base_link"])
    assert pin.computeTotalMass(model) == pytest.approx(sum(chain) - masses["base_link"])


def test_massless_frames(urdf: yourdfpy.URDF) -> None:
    for name in MASSLESS_FRAMES:
        link = urdf.link_map[name]
        assert link.inertial is None or link.inertial.mass < 1e-6, name
        assert not link.visuals and not link.collisions, name


def test_inertias_are_physical(urdf: yourdfpy.URDF) -> None:
    for name in ("base_link", *MOVABLE_LINKS):
        inertia = urdf.link_map[name].inertial.inertia
        np.testing.assert_allclose(inertia, inertia.T, err_msg=name)
        i1, i2, i3 = np.linalg.eigvalsh(inertia)
        assert i1 > 0, name
        assert i1 + i2 >= i3, name


def test_centres_of_mass_inside_link_geometry(urdf: yourdfpy.URDF) -> None:
    for name in ("base_link", *MOVABLE_LINKS):
        link = urdf.link_map[name]
        com = link.inertial.origin[:3, 3]
        assert any(primitive_contains(c.geometry, c.origin, com) for c in link.collisions), name


def test_gravity_torque_at_j2_when_stretched(robot: str) -> None:
    model = load_pinocchio(robot)
    model.gravity.linear = np.array([0.0, 0.0, -GRAVITY])
    q = urdf_q(model, STRETCHED_FANUC_DEG)
    T_base_tool0 = fk_base_tool0(model, q)
    np.testing.assert_allclose(T_base_tool0.translation, STRETCHED_TOOL0_M[robot], atol=1e-12)
    tau = pin.computeGeneralizedGravity(model, model.createData(), q)
    low, high = J2_GRAVITY_TORQUE_RANGE_NM[robot]
    assert low <= abs(tau[q_index(model, "joint_2")]) <= high


# ---------------------------------------------------------------- visual and collision geometry


def test_links_are_built_from_positive_primitives(urdf: yourdfpy.URDF) -> None:
    for name in ("base_link", *MOVABLE_LINKS):
        link = urdf.link_map[name]
        assert link.visuals and link.collisions, name
        for element in [*link.visuals, *link.collisions]:
            g = element.geometry
            assert g.mesh is None, name
            if g.box is not None:
                assert np.all(np.asarray(g.box.size) > 0), name
            elif g.cylinder is not None:
                assert g.cylinder.radius > 0 and g.cylinder.length > 0, name
            else:
                assert g.sphere is not None and g.sphere.radius > 0, name
        visuals = sorted(primitive_signature(v) for v in link.visuals)
        assert visuals == sorted(primitive_signature(c) for c in link.collisions), name


def test_nothing_in_front_of_the_flange_face_at_zero_pose(urdf: yourdfpy.URDF) -> None:
    """At the zero pose no collision primitive hides the flange face from the eye point.

    The face lies in the plane x = x_face of base_link and the eye point is in front of it, so
    every sight line from the face runs through x > x_face: no primitive may reach past x_face.
    """
    urdf.update_cfg(np.zeros(6))
    T_bl_flange = urdf.get_transform("flange", "base_link")
    x_face = T_bl_flange[0, 3]
    np.testing.assert_allclose(T_bl_flange[:3, 0], [1, 0, 0], atol=1e-12)
    assert EYE_POINT_M[0] > x_face
    for name in ("base_link", *MOVABLE_LINKS):
        T_bl_link = urdf.get_transform(name, "base_link")
        for c in urdf.link_map[name].collisions:
            assert primitive_x_extent(c.geometry, T_bl_link @ c.origin) <= x_face + 1e-9, name
    # The flange disc itself ends flush with the face.
    disc = urdf.link_map["link_6"].collisions[0]
    T_bl_disc = urdf.get_transform("link_6", "base_link") @ disc.origin
    assert primitive_x_extent(disc.geometry, T_bl_disc) == pytest.approx(x_face, abs=1e-9)


def test_geometry_names_differ_from_link_names(robot: str) -> None:
    # Viewers (viser's ViserUrdf) name a geometry's scene node after it: a visual called like
    # a link would replace that link's frame in the scene.
    root = ET.parse(URDF_PATHS[robot]).getroot()
    links = {link.get("name") for link in root.findall("link")}
    for tag in ("visual", "collision"):
        names = [e.get("name") for e in root.iter(tag)]
        assert not links & set(names), f"{tag} named like a link: {links & set(names)}"
