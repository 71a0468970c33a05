"""Validation of a robot URDF before it is loaded: clear errors naming the file and the field."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from engine.errors import ConfigError
from engine.geometry import wpr_to_matrix

REQUIRED_LINKS = (
    "base_link",
    "link_1",
    "link_2",
    "link_3",
    "link_4",
    "link_5",
    "link_6",
    "flange",
    "tool0",
    "base",
)
ARM_JOINTS = tuple(f"joint_{i}" for i in range(1, 7))

# Numeric attributes read from a URDF, by element tag.
_NUMERIC = {
    "origin": ("xyz", "rpy"),
    "axis": ("xyz",),
    "limit": ("lower", "upper", "velocity", "effort"),
    "mass": ("value",),
    "inertia": ("ixx", "ixy", "ixz", "iyy", "iyz", "izz"),
    "box": ("size",),
    "cylinder": ("radius", "length"),
    "sphere": ("radius",),
}
_COUNTS = {"xyz": 3, "rpy": 3, "size": 3}  # attributes with three numbers; the others one


@dataclass(frozen=True)
class Primitive:
    """A collision primitive of a link, in the link's frame.

    Attributes:
        link: Name of the link it belongs to.
        kind: ``"box"``, ``"cylinder"`` or ``"sphere"``.
        T_link_geom: Pose of the primitive's centre in the link frame (cylinder axis = local z).
        size: Box half-extents (3,), or (radius, half_length, 0) for a cylinder, or (radius, 0, 0).
    """

    link: str
    kind: str
    T_link_geom: NDArray[np.float64]
    size: NDArray[np.float64]


def _floats(path: Path, where: str, text: str | None, count: int | None = None) -> list[float]:
    if text is None:
        raise ConfigError(f"{path}: {where} is missing")
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        raise ConfigError(f"{path}: {where} = {text!r} is not a list of numbers") from None
    if count is not None and len(values) != count:
        raise ConfigError(
            f"{path}: {where} = {text!r} must have {count} numbers, got {len(values)}"
        )
    if not all(math.isfinite(v) for v in values):
        raise ConfigError(f"{path}: {where} = {text!r} must be finite (no NaN or inf)")
    return values


def _origin(path: Path, where: str, elem: ET.Element | None) -> NDArray[np.float64]:
    T = np.eye(4)
    if elem is None:
        return T
    xyz = _floats(path, f"{where} origin xyz", elem.get("xyz", "0 0 0"), 3)
    rpy = _floats(path, f"{where} origin rpy", elem.get("rpy", "0 0 0"), 3)
    T[:3, :3] = wpr_to_matrix(*rpy)  # URDF rpy is R = Rz(y)·Ry(p)·Rx(r): FANUC's WPR order
    T[:3, 3] = xyz
    return T


def _check_numbers(path: Path, owner: str, elem: ET.Element) -> None:
    """Every numeric attribute below ``elem``: the right count, finite; named by its owner."""
    for sub in elem.iter():
        for attr in _NUMERIC.get(sub.tag, ()):
            if attr in sub.attrib:
                _floats(path, f"{owner} <{sub.tag} {attr}>", sub.get(attr), _COUNTS.get(attr, 1))


def _check_inertial(path: Path, name: str, link: ET.Element) -> None:
    inertial = link.find("inertial")
    if inertial is None:
        return
    mass_elem = inertial.find("mass")
    text = None if mass_elem is None else mass_elem.get("value")
    mass = _floats(path, f"link {name!r} <mass value>", text, 1)[0]
    if mass <= 0:
        raise ConfigError(f"{path}: link {name!r} <mass value> = {mass} must be > 0")
    inertia = inertial.find("inertia")
    if inertia is None:
        raise ConfigError(f"{path}: link {name!r} <inertial> has no <inertia>")
    ixx, ixy, ixz, iyy, iyz, izz = (
        _floats(path, f"link {name!r} <inertia {k}>", inertia.get(k), 1)[0]
        for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
    )
    eig = np.linalg.eigvalsh(np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]]))
    if eig[0] <= 0 or eig[2] > eig[0] + eig[1] + 1e-12 * eig[2]:
        raise ConfigError(
            f"{path}: link {name!r} <inertia> must be positive definite with principal "
            f"moments obeying the triangle inequality, got {eig.tolist()}"
        )


def check_urdf(path: Path) -> tuple[ET.Element, list[Primitive]]:
    """Parse and validate a URDF; return its root element and its collision primitives.

    Raises:
        ConfigError: The file is missing, not XML, lacks a required link or joint, or holds a
            malformed value (a count, a NaN, a zero axis, a non-positive mass or inertia); the
            message names the file, the link or joint, and the field.
    """
    if not path.is_file():
        raise ConfigError(f"{path}: URDF file not found")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ConfigError(f"{path}: not well-formed XML ({exc})") from None
    if root.tag != "robot":
        raise ConfigError(f"{path}: root element is <{root.tag}>, expected <robot>")
    for tag in ("link", "joint"):
        names = [e.get("name") for e in root.findall(tag)]
        dups = sorted({str(n) for n in names if names.count(n) > 1})
        if dups:
            raise ConfigError(f"{path}: {tag} name(s) {dups} appear more than once")
    links = {link.get("name"): link for link in root.findall("link")}
    for name, link in links.items():
        _check_numbers(path, f"link {name!r}", link)
        _check_inertial(path, str(name), link)
    missing = [name for name in REQUIRED_LINKS if name not in links]
    if missing:
        raise ConfigError(f"{path}: missing link(s) {missing}; required: {list(REQUIRED_LINKS)}")
    joints = {j.get("name"): j for j in root.findall("joint")}
    for name, joint in joints.items():
        _check_numbers(path, f"joint {name!r}", joint)
        for end in ("parent", "child"):
            elem = joint.find(end)
            target = None if elem is None else elem.get("link")
            if target not in links:
                raise ConfigError(
                    f"{path}: joint {name!r} <{end} link={target!r}> names no link of the file"
                )
    for name in ARM_JOINTS:
        arm_joint = joints.get(name)
        if arm_joint is None:
            raise ConfigError(f"{path}: missing joint {name!r}; required: {list(ARM_JOINTS)}")
        if arm_joint.get("type") != "revolute":
            raise ConfigError(
                f"{path}: joint {name!r} type={arm_joint.get('type')!r}, expected 'revolute'"
            )
        axis_elem = arm_joint.find("axis")
        text = None if axis_elem is None else axis_elem.get("xyz")
        axis = np.array(_floats(path, f"joint {name!r} <axis xyz>", text, 3))
        if abs(np.linalg.norm(axis) - 1.0) > 1e-6:
            raise ConfigError(
                f"{path}: joint {name!r} <axis xyz> = {axis.tolist()} must be a unit vector"
            )
        limit = arm_joint.find("limit")
        if limit is None or not {"lower", "upper", "velocity"} <= set(limit.attrib):
            raise ConfigError(f"{path}: joint {name!r} needs <limit lower upper velocity>")
        lo, hi = float(limit.get("lower", 0)), float(limit.get("upper", 0))
        if not lo < hi:
            raise ConfigError(f"{path}: joint {name!r} limit lower={lo} must be < upper={hi}")
        if float(limit.get("velocity", 0)) <= 0:
            raise ConfigError(f"{path}: joint {name!r} limit velocity must be > 0")
    return root, _collision_primitives(path, root)


def _collision_primitives(path: Path, root: ET.Element) -> list[Primitive]:
    prims: list[Primitive] = []
    for link in root.findall("link"):
        name = link.get("name", "")
        for col in link.findall("collision"):
            where = f"link {name!r} <collision>"
            T = _origin(path, where, col.find("origin"))
            geom = col.find("geometry")
            shape = None if geom is None else next(iter(geom), None)
            if shape is None:
                raise ConfigError(f"{path}: {where} has no geometry")
            if shape.tag == "box":
                size = np.array(_floats(path, f"{where} box size", shape.get("size"), 3)) / 2
                if np.any(size <= 0):
                    raise ConfigError(f"{path}: {where} box size must be 3 positive numbers")
            elif shape.tag == "cylinder":
                r = _floats(path, f"{where} cylinder radius", shape.get("radius"), 1)[0]
                h = _floats(path, f"{where} cylinder length", shape.get("length"), 1)[0]
                if r <= 0 or h <= 0:
                    raise ConfigError(f"{path}: {where} cylinder radius and length must be > 0")
                size = np.array([r, h / 2, 0.0])
            elif shape.tag == "sphere":
                r = _floats(path, f"{where} sphere radius", shape.get("radius"), 1)[0]
                if r <= 0:
                    raise ConfigError(f"{path}: {where} sphere radius must be > 0")
                size = np.array([r, 0.0, 0.0])
            else:
                continue  # meshes are not used as occluders
            prims.append(Primitive(name, shape.tag, T, size))
    return prims
