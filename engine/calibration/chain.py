"""The calibration's kinematic model: modified DH with Hayati's parameter at J2–J3, a base
frame and a tool point; the position of the point and its exact Jacobian for many poses.

The chain, for joint i = 1 … 6 (Craig's modified DH, the link parameters named after the
joint they lead into)::

    X_0 = B
    X_i = X_{i-1} · Rx(α_i) · Tx(a_i) · Ry(β_i) · Rz(q_i + θ_i − c_i·τ_i(q)) · Tz(d_i)
    P   = X_6 · p_tool

``B`` is the pose of joint 1's frame in the measuring frame (C for the tracker), ``β`` is
Hayati's rotation (nominally zero; free where consecutive axes are parallel, where ``d`` is not
defined), ``c_i`` the joint's compliance under the gravity torque ``τ_i``. Of the 45 values
(base 6, six joints × α a β θ d c, tool 3) a subset is identified (`FreeSet`); the others
stay at their values (nominal, or absorbed: joint 1's link is the base, J6's θ and d are the
tool point).

The base is ``B = (exp(r) · R_ref, p_ref + t)`` with ``(t, r)`` its six parameters about a
reference pose, so that the parameters stay small.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from engine.errors import CalibrationError
from engine.geometry import exp_so3, invert_transform, log_so3, make_transform, rot_x, rot_y
from engine.robot.model import ArmModel

Array = NDArray[np.float64]

N_JOINTS = 6
JOINT_FIELDS = ("alpha", "a", "beta", "theta", "d", "c")
BASE_FIELDS = ("x", "y", "z", "rx", "ry", "rz")
TOOL_FIELDS = ("x", "y", "z")
N_PARAMS = len(BASE_FIELDS) + N_JOINTS * len(JOINT_FIELDS) + len(TOOL_FIELDS)  # 45
_J0 = len(BASE_FIELDS)
_T0 = _J0 + N_JOINTS * len(JOINT_FIELDS)
HAYATI_JOINTS = (3,)  # J2 ∥ J3 on both arms: J3's link takes β instead of d


def param_names() -> tuple[str, ...]:
    """The 45 names, in the order of the parameter vector (``base.x`` … ``J6.c``, ``tool.z``)."""
    names = [f"base.{f}" for f in BASE_FIELDS]
    names += [f"J{i}.{f}" for i in range(1, N_JOINTS + 1) for f in JOINT_FIELDS]
    names += [f"tool.{f}" for f in TOOL_FIELDS]
    return tuple(names)


NAMES = param_names()
INDEX = {name: k for k, name in enumerate(NAMES)}


def kind(name: str) -> str:
    """``length`` [m], ``angle`` [rad] or ``compliance`` [rad/(N·m)]."""
    field = name.split(".")[1]
    if field in ("alpha", "beta", "theta", "rx", "ry", "rz"):
        return "angle"
    return "compliance" if field == "c" else "length"


# The unit each parameter is expressed in for scaling (observability, identification): mm,
# mrad and 1e-5 rad/(N·m), against residuals in mm. A 1 mrad angle at a 0.5 m lever and a
# 1 mm length then weigh alike; 1e-5 rad/(N·m) is the size of a joint's compliance (a
# strain-wave gear's, robots/lrmate200ic.toml), 0.2 mrad under 20 N·m. (With µrad/(N·m) the
# condition number of a fit with c2, c3 is ten times larger, 1600 against 165.)
UNIT = {"length": 1e-3, "angle": 1e-3, "compliance": 1e-5}
RESIDUAL_UNIT = 1e-3  # [m]


def scales(free: tuple[int, ...]) -> Array:
    """The unit of each free parameter (`UNIT`), in SI."""
    return np.array([UNIT[kind(NAMES[k])] for k in free])


@dataclass(frozen=True)
class FreeSet:
    """Which of the 45 parameters a fit identifies."""

    name: str
    indices: tuple[int, ...]

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(NAMES[k] for k in self.indices)

    def __len__(self) -> int:
        return len(self.indices)


def _select(names: list[str], label: str) -> FreeSet:
    return FreeSet(label, tuple(INDEX[n] for n in names))


def position_only(*, compliance: bool = False, hayati: tuple[int, ...] = HAYATI_JOINTS) -> FreeSet:
    """The 27 identifiable with position measurements (reference: calibration.md): base 6;
    J2, J4, J5 α a θ d; J3 α a θ β; J6 α a; tool point 3. With ``compliance``, c2 and c3."""
    names = [f"base.{f}" for f in BASE_FIELDS]
    for i in range(2, N_JOINTS):
        last = "beta" if i in hayati else "d"
        names += [f"J{i}.alpha", f"J{i}.a", f"J{i}.theta", f"J{i}.{last}"]
    names += ["J6.alpha", "J6.a"]
    names += [f"tool.{f}" for f in TOOL_FIELDS]
    if compliance:
        names += ["J2.c", "J3.c"]
    return _select(names, "position-only" + (" + compliance J2, J3" if compliance else ""))


def every_geometric() -> FreeSet:
    """All 39 geometric values (not the compliances): more than can be identified, for the
    numerical rank test."""
    names = [n for n in NAMES if kind(n) != "compliance"]
    return _select(names, "every geometric parameter")


# -- the chain from a pinocchio arm --------------------------------------------------------


def _axes_B(arm: ArmModel, q0: Array) -> tuple[Array, Array]:
    """(6, 3) direction and (6, 3) point of each joint axis in B at the joint values ``q0``."""
    model, data = arm.model, arm.data
    pin.computeJointJacobians(model, data, q0)
    dirs, points = np.empty((N_JOINTS, 3)), np.empty((N_JOINTS, 3))
    for j in range(1, N_JOINTS + 1):
        J = pin.getJointJacobian(model, data, j, pin.ReferenceFrame.LOCAL)
        M = data.oMi[j]
        T = arm.T_B_root @ M.homogeneous
        dirs[j - 1] = T[:3, :3] @ J[3:, j - 1]
        points[j - 1] = T[:3, 3]
    return dirs / np.linalg.norm(dirs, axis=1, keepdims=True), points


def _common_normal(z0: Array, p0: Array, z1: Array, p1: Array) -> tuple[Array, Array]:
    """Feet of the common normal of two non-parallel lines: on line 0, on line 1."""
    w = p0 - p1
    b = float(z0 @ z1)
    d, e = float(z0 @ w), float(z1 @ w)
    den = 1.0 - b * b
    s = (b * e - d) / den
    t = (e - b * d) / den
    return p0 + s * z0, p1 + t * z1


def _frame(x: Array, z: Array, o: Array) -> Array:
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, o
    return T


def _perpendicular(z: Array, hint: Array) -> Array:
    x = hint - (hint @ z) * z
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    return x / np.linalg.norm(x)


def dh_frames(
    arm: ArmModel,
    q0: Array,
    hayati: tuple[int, ...] = HAYATI_JOINTS,
    like: Array | None = None,
) -> Array:
    """The chain's joint frames in B with the joints at ``q0`` (the values that read zero):
    (6, 4, 4) ``X_i``, z along joint i's axis, x along the common normal to the next axis,
    frame 6's x along J5's common normal (``θ_6 = d_6 = 0``).

    Where axis i is parallel to axis i−1 (``i in hayati``), frame i's origin is the foot of
    the common normal to axis i+1 and frame i−1's origin the projection of it on axis i−1
    (so that ``d_i = 0``). A common normal's sense is free (``a`` then changes sign): it is
    taken along the x axes of ``like`` (frames of the same arm, nominal), if given, so that
    a perturbed arm's values are comparable with the nominal's."""
    z, p = _axes_B(arm, q0)
    origins = np.empty((N_JOINTS, 3))
    xs = np.empty((N_JOINTS, 3))

    def sense(i: int, u: Array) -> Array:
        u = u / np.linalg.norm(u)
        return -u if like is not None and float(u @ like[i, :3, 0]) < 0.0 else u

    for i in range(N_JOINTS - 1):  # frame i (0-based) looks at axis i + 1
        if i + 2 in hayati:
            continue  # set with the next axis, below
        if abs(abs(float(z[i] @ z[i + 1])) - 1.0) < 1e-9:
            raise CalibrationError(
                f"axes J{i + 1} and J{i + 2} are parallel: list J{i + 2} in the Hayati joints"
            )
        f0, f1 = _common_normal(z[i], p[i], z[i + 1], p[i + 1])
        origins[i] = f0
        crossing = np.linalg.norm(f1 - f0) < 1e-9  # intersecting axes
        xs[i] = sense(i, np.cross(z[i], z[i + 1]) if crossing else f1 - f0)
    for h in hayati:
        i = h - 1  # 0-based index of the Hayati joint; frame i − 1 looks at it
        o_h = origins[i]
        origins[i - 1] = p[i - 1] + float((o_h - p[i - 1]) @ z[i - 1]) * z[i - 1]
        xs[i - 1] = sense(i - 1, _perpendicular(z[i - 1], o_h - origins[i - 1]))
    # Frame 6: where J5's common normal meets axis 6, x along that normal (θ_6 = 0).
    origins[5] = origins[4] + float((p[5] - origins[4]) @ xs[4]) * xs[4]
    xs[5] = _perpendicular(z[5], xs[4])
    return np.stack([_frame(xs[i], z[i], origins[i]) for i in range(N_JOINTS)])


def _link_params(X_prev: Array, X: Array, hayati: bool) -> tuple[float, float, float, float, float]:
    """α, a, β, θ, d with ``X = X_prev · Rx(α) Tx(a) Ry(β) Rz(θ) Tz(d)`` (β = 0 or d = 0)."""
    M = invert_transform(X_prev) @ X
    R, o = M[:3, :3], M[:3, 3]
    zi = R[:, 2]
    alpha = float(np.arctan2(-zi[1], zi[2]))
    if hayati:
        # R = Rx(α) Ry(β) Rz(θ): z column = (sin β, −sin α cos β, cos α cos β).
        beta = float(np.arcsin(np.clip(zi[0], -1.0, 1.0)))
        Rz = (rot_x(alpha) @ rot_y(beta)).T @ R
        return alpha, float(o[0]), beta, float(np.arctan2(Rz[1, 0], Rz[0, 0])), 0.0
    Rz = rot_x(alpha).T @ R
    d = float((rot_x(alpha).T @ o)[2])
    return alpha, float(o[0]), 0.0, float(np.arctan2(Rz[1, 0], Rz[0, 0])), d


@dataclass(frozen=True)
class ChainGeometry:
    """An arm as the chain sees it: its joint frames in B at zero (``X[0]`` is joint 1's, the
    base) and the 45 values (base part zero)."""

    X: Array
    params: Array

    @property
    def T_B_1(self) -> Array:
        return self.X[0]


def chain_geometry(
    arm: ArmModel,
    p_F: Array,
    *,
    q0: Array | None = None,
    compliance: Array | None = None,
    hayati: tuple[int, ...] = HAYATI_JOINTS,
    like: ChainGeometry | None = None,
) -> ChainGeometry:
    """The chain's values for a pinocchio arm carrying the point ``p_F`` (in its faceplate F),
    whose joints read zero at URDF values ``q0`` (mastering offsets; default zero); the
    common normals' senses as in ``like`` (`dh_frames`)."""
    q0 = np.zeros(N_JOINTS) if q0 is None else np.asarray(q0, dtype=np.float64)
    X = dh_frames(arm, q0, hayati, None if like is None else like.X)
    X6 = X[5]
    x = np.zeros(N_PARAMS)
    for i in range(1, N_JOINTS):  # links 2 … 6 (joint 1's is the base)
        alpha, a, beta, theta, d = _link_params(X[i - 1], X[i], i + 1 in hayati)
        k = _J0 + i * len(JOINT_FIELDS)
        x[k : k + 5] = alpha, a, beta, theta, d
    P_B = arm.fk(q0) @ np.append(p_F, 1.0)
    x[_T0:] = (invert_transform(X6) @ P_B)[:3]
    if compliance is not None:
        x[_J0 + 5 : _T0 : len(JOINT_FIELDS)] = compliance
    return ChainGeometry(X, x)


# -- evaluation ------------------------------------------------------------------------------


def _skew_batch(v: Array) -> Array:
    S = np.zeros((*v.shape[:-1], 3, 3))
    S[..., 0, 1], S[..., 0, 2] = -v[..., 2], v[..., 1]
    S[..., 1, 0], S[..., 1, 2] = v[..., 2], -v[..., 0]
    S[..., 2, 0], S[..., 2, 1] = -v[..., 1], v[..., 0]
    return S


def _left_jacobian(r: Array) -> Array:
    """SO(3)'s left Jacobian: ``exp(r + δ) ≈ exp(J_l(r) δ) exp(r)``."""
    th = float(np.linalg.norm(r))
    K = _skew_batch(r)
    if th < 1e-8:
        return np.eye(3) + 0.5 * K
    return np.eye(3) + (1.0 - np.cos(th)) / th**2 * K + (th - np.sin(th)) / th**3 * (K @ K)


class Chain:
    """The point's position in the measuring frame for joint values and parameters.

    Args:
        T_ref_1: Reference pose of joint 1's frame in the measuring frame (the base's six
            parameters are about it).
    """

    def __init__(self, T_ref_1: Array) -> None:
        self.T_ref_1 = np.asarray(T_ref_1, dtype=np.float64).copy()

    def base(self, x: Array) -> Array:
        """``B`` for the parameter vector ``x``."""
        R = exp_so3(x[3:6]) @ self.T_ref_1[:3, :3]
        return make_transform(R, self.T_ref_1[:3, 3] + x[:3])

    def rebased(self, x: Array, T_ref_1: Array) -> Array:
        """The same chain's values with the base's six about another reference pose."""
        B = self.base(x)
        out = x.copy()
        out[0:3] = B[:3, 3] - T_ref_1[:3, 3]
        out[3:6] = log_so3(B[:3, :3] @ T_ref_1[:3, :3].T)
        return out

    def frames(
        self, x: Array, q: Array, tau: Array
    ) -> tuple[Array, list[tuple[Array, Array, Array]]]:
        """(m, 4, 4) frame 6 and, per joint, the frames its parameters act in."""
        m = q.shape[0]
        X = np.broadcast_to(self.base(x), (m, 4, 4))
        per_joint = []
        for i in range(N_JOINTS):
            alpha, a, beta, theta, d, c = x[_J0 + 6 * i : _J0 + 6 * i + 6]
            Y = X @ make_transform(rot_x(alpha), [a, 0.0, 0.0])  # Rx(α) Tx(a): β about its y
            Z = Y @ make_transform(rot_y(beta), np.zeros(3))  # θ acts about its z
            ang = q[:, i] + theta - c * tau[:, i]
            ca, sa = np.cos(ang), np.sin(ang)
            Rz = np.zeros((m, 4, 4))
            Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1] = ca, -sa, sa, ca
            Rz[:, 2, 2] = Rz[:, 3, 3] = 1.0
            Rz[:, 2, 3] = d
            per_joint.append((X, Y, Z))
            X = Z @ Rz
        return X, per_joint

    def points(self, x: Array, q: Array, tau: Array) -> Array:
        """(m, 3) the point for (m, 6) URDF joint values and their (m, 6) gravity torques."""
        X6, _ = self.frames(x, q, tau)
        return X6[:, :3, :3] @ x[_T0:] + X6[:, :3, 3]

    def jacobian(self, x: Array, q: Array, tau: Array, free: tuple[int, ...]) -> Array:
        """(m, 3, k) exact derivative of the points by the ``free`` parameters [SI]."""
        X6, per_joint = self.frames(x, q, tau)
        P = X6[:, :3, :3] @ x[_T0:] + X6[:, :3, 3]
        m = q.shape[0]
        cols = np.empty((m, 3, N_PARAMS))
        cols[:, :, 0:3] = np.eye(3)
        B = self.base(x)
        w = P - B[:3, 3]  # exp(r)·(R_ref y): the point about the base origin
        cols[:, :, 3:6] = -_skew_batch(w) @ _left_jacobian(x[3:6])
        for i, (X, Y, Z) in enumerate(per_joint):
            k = _J0 + 6 * i
            ux, ox = X[:, :3, 0], X[:, :3, 3]
            uy, oy = Y[:, :3, 1], Y[:, :3, 3]
            uz, oz = Z[:, :3, 2], Z[:, :3, 3]
            cols[:, :, k] = np.cross(ux, P - ox)  # α
            cols[:, :, k + 1] = ux  # a
            cols[:, :, k + 2] = np.cross(uy, P - oy)  # β
            cols[:, :, k + 3] = np.cross(uz, P - oz)  # θ
            cols[:, :, k + 4] = uz  # d
            cols[:, :, k + 5] = -tau[:, i : i + 1] * cols[:, :, k + 3]  # c
        cols[:, :, _T0:] = X6[:, :3, :3]
        return cols[:, :, list(free)]
