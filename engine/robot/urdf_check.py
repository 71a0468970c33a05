"""Validation of a robot URDF before it is loaded: clear errors naming the file and the field."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from engine.errors import ConfigError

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


def _floats(path: Path, where: str, text: str | None) -> list[float]:
    if text is None:
        raise ConfigError(f"{path}: {where} is missing")
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        raise ConfigError(f"{path}: {where} = {text!r} is not a list of numbers") from None
    if not all(math.isfinite(v) for v in values):
        raise ConfigError(f"{path}: {where} = {text!r} must be finite (no NaN or inf)")
    return values


def _rpy_matrix(r: float, p: float, y: float) -> NDArray[np.float64]:
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _origin(path: Path, where: str, elem: ET.Element | None) -> NDArray[np.float64]:
    T = np.eye(4)
    if elem is None:
        return T
    xyz = _floats(path, f"{where} origin xyz", elem.get("xyz", "0 0 0"))
    rpy = _floats(path, f"{where} origin rpy", elem.get("rpy", "0 0 0"))
    T[:3, :3] = _rpy_matrix(*rpy)
    T[:3, 3] = xyz
    return T


def check_urdf(path: Path) -> tuple[ET.Element, list[Primitive]]:
    """Parse and validate a URDF; return its root element and its collision primitives.

    Raises:
        ConfigError: The file is missing, not XML, lacks a required link or joint, or holds a
            number that is not finite; the message names the file and the field.
    """
    if not path.is_file():
        raise ConfigError(f"{path}: URDF file not found")
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        raise ConfigError(f"{path}: not well-formed XML ({exc})") from None
    if root.tag != "robot":
        raise ConfigError(f"{path}: root element is <{root.tag}>, expected <robot>")
    for elem in root.iter():
        for attr in _NUMERIC.get(elem.tag, ()):
            if attr in elem.attrib:
                _floats(path, f"<{elem.tag} {attr}>", elem.get(attr))
    links = {link.get("name") for link in root.findall("link")}
    missing = [name for name in REQUIRED_LINKS if name not in links]
    if missing:
        raise ConfigError(f"{path}: missing link(s) {missing}; required: {list(REQUIRED_LINKS)}")
    joints = {j.get("name"): j for j in root.findall("joint")}
    for name in ARM_JOINTS:
        joint = joints.get(name)
        if joint is None:
            raise ConfigError(f"{path}: missing joint {name!r}; required: {list(ARM_JOINTS)}")
        if joint.get("type") != "revolute":
            raise ConfigError(
                f"{path}: joint {name!r} type={joint.get('type')!r}, expected 'revolute'"
            )
        limit = joint.find("limit")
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
                size = np.array(_floats(path, f"{where} box size", shape.get("size"))) / 2
                if size.shape != (3,) or np.any(size <= 0):
                    raise ConfigError(f"{path}: {where} box size must be 3 positive numbers")
            elif shape.tag == "cylinder":
                r = _floats(path, f"{where} cylinder radius", shape.get("radius"))[0]
                h = _floats(path, f"{where} cylinder length", shape.get("length"))[0]
                if r <= 0 or h <= 0:
                    raise ConfigError(f"{path}: {where} cylinder radius and length must be > 0")
                size = np.array([r, h / 2, 0.0])
            elif shape.tag == "sphere":
                r = _floats(path, f"{where} sphere radius", shape.get("radius"))[0]
                if r <= 0:
                    raise ConfigError(f"{path}: {where} sphere radius must be > 0")
                size = np.array([r, 0.0, 0.0])
            else:
                continue  # meshes are not used as occluders
            prims.append(Primitive(name, shape.tag, T, size))
    return prims
