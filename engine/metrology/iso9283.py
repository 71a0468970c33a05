"""ISO 9283 pose accuracy and repeatability, the paper's repeatability (eqs. 1-4), the test cube."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from engine.errors import InputError
from engine.geometry import check_transform, matrix_to_wpr

Array = NDArray[np.float64]

ISO_CYCLES = 30  # cycles per pose for AP and RP  [-]
ISO_CYCLE_ORDER = (0, 4, 3, 2, 1)  # P1 → P5 → P4 → P3 → P2, indices into cube_positions()
MIN_CYCLES = 2  # fewest cycles for a sample standard deviation (N − 1)  [-]
DIAGONAL_FRACTION = 0.1  # P2…P5 lie this fraction of the diagonal from its ends  [-]

# Corners of the diagonal plane of a unit cube centred at the origin, in the cube frame: the
# plane through the edge y = z = -1/2 and the opposite edge y = z = +1/2 (both along x). Row k
# is the corner next to P(k + 2); consecutive rows go round the rectangle.
_PLANE_CORNERS = 0.5 * np.array(
    [[-1.0, -1.0, -1.0], [1.0, -1.0, -1.0], [1.0, 1.0, 1.0], [-1.0, 1.0, 1.0]]
)


@dataclass(frozen=True)
class PaperRepeatability:
    """Repeatability by the paper's equations 1-4; its array is read-only.

    Attributes:
        rp: RP = L̄ + 3 S_L [m] (eq. 4).
        l_mean: L̄, mean of the distances [m] (eq. 2).
        s_l: S_L, sample standard deviation of the distances, N − 1 [m] (eq. 3).
        n: Number of readings N.
        distances: L_i = |E_i| [m] (eq. 1), (N,).
    """

    rp: float
    l_mean: float
    s_l: float
    n: int
    distances: Array


@dataclass(frozen=True)
class PoseCharacteristics:
    """ISO 9283 pose accuracy and repeatability of one commanded pose; its arrays are read-only.

    Orientation angles a, b, c are FANUC W, P, R (about the fixed x, y, z axes), see
    ``pose_characteristics``.

    Attributes:
        ap_p: Position accuracy AP_p = |barycentre − commanded position| [m].
        ap_xyz: AP_x, AP_y, AP_z = barycentre − commanded position [m], (3,).
        rp_l: Position repeatability RP_l = l̄ + 3 S_l [m].
        l_mean: l̄, mean distance of the attained positions from the barycentre [m].
        s_l: S_l, sample standard deviation of those distances, n − 1 [m].
        ap_abc: Orientation accuracy AP_a, AP_b, AP_c [rad], (3,).
        rp_abc: Orientation repeatability: RP_a, RP_b, RP_c = 3 S_a, … (read as ±) [rad], (3,).
        n: Number of cycles n.
        barycentre: Mean attained position [m], (3,).
    """

    ap_p: float
    ap_xyz: Array
    rp_l: float
    l_mean: float
    s_l: float
    ap_abc: Array
    rp_abc: Array
    n: int
    barycentre: Array


def _as_cycles(x: ArrayLike, tail: tuple[int, ...], name: str) -> Array:
    """``x`` as a float64 array of shape ``(N, *tail)`` with N ≥ 2 finite entries."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != len(tail) + 1 or a.shape[1:] != tail:
        expected = ", ".join(["N", *map(str, tail)])
        raise InputError(f"{name} must have shape ({expected}), got shape {a.shape}")
    if a.shape[0] < MIN_CYCLES:
        raise InputError(
            f"{name}: at least {MIN_CYCLES} cycles are required (the standard deviation "
            f"divides by N − 1), got {a.shape[0]}"
        )
    bad = ~np.isfinite(a.reshape(a.shape[0], -1)).all(axis=1)
    if bad.any():
        j = int(np.argmax(bad))
        raise InputError(
            f"{name} must be finite, got {a[j].tolist()} at cycle {j} (NaN or inf not allowed)"
        )
    return a


def _wrap(d: Array) -> Array:
    """Angles [rad] mapped to (-π, π]."""
    return np.pi - np.mod(np.pi - d, 2.0 * np.pi)


def _read_only(a: Array) -> Array:
    a.flags.writeable = False
    return a


def paper_repeatability(readings: ArrayLike) -> PaperRepeatability:
    """Repeatability from dial-indicator readings, the paper's equations 1-4.

    ``L_i = |E_i|``, ``L̄ = mean L_i``, ``S_L = std(L_i, N − 1)``, ``RP = L̄ + 3 S_L``. The
    indicators are zeroed at the first visit, so the distances are taken from that visit, not
    from the barycentre as ISO 9283 does (see ``pose_characteristics``). Every row given counts:
    pass the readings of the visits after the zeroing one (as `engine.sim.repeatability` does),
    or include the zeroing visit's zero row if it is to count.

    Args:
        readings: Indicator readings E_x, E_y, E_z [m] of each visit, (N, 3), N ≥ 2.

    Raises:
        InputError: A shape other than (N, 3), fewer than 2 readings, or NaN/inf.
    """
    E = _as_cycles(readings, (3,), "readings")
    L = np.linalg.norm(E, axis=1)
    l_mean = float(L.mean())
    s_l = float(L.std(ddof=1))
    return PaperRepeatability(
        rp=l_mean + 3.0 * s_l, l_mean=l_mean, s_l=s_l, n=len(L), distances=_read_only(L)
    )


def pose_characteristics(attained: ArrayLike, commanded: ArrayLike) -> PoseCharacteristics:
    """ISO 9283 pose accuracy AP and pose repeatability RP of one commanded pose.

    Position: barycentre ``x̄ = mean x_j``; ``AP_p = |x̄ − x_c|``; ``l_j = |x_j − x̄|``;
    ``RP_l = l̄ + 3 S_l`` with the sample standard deviation (n − 1).

    Orientation: the angles a, b, c about x, y, z are the FANUC W, P, R of each pose in the
    frame both poses are given in (``R = Rz(c) · Ry(b) · Rx(a)``, as ``matrix_to_wpr``). The
    deviations ``d_j = a_j − a_c`` (and likewise b, c) are wrapped to (-π, π], so a pose with
    W = 180° (tool down) whose attained W flips to −179.99° counts as −0.01°, not 360°. Then
    ``AP_a = mean d_j`` (ISO's ``ā − a_c``) and ``RP_a = ±3 S_a`` with ``S_a = std(d_j, n − 1)``.
    Close to P = ±90° the W, P, R angles are singular and W, R deviations grow as
    ``1 / cos P``; choose a frame in which the commanded P stays well away from ±90°.

    Args:
        attained: Attained poses over the n cycles (n, 4, 4), n ≥ 2, each a rigid transform.
        commanded: Commanded pose (4, 4), in the same frame.

    Raises:
        InputError: A wrong shape, fewer than 2 cycles, or NaN/inf; its subclass GeometryError
            for a pose that is not a rigid transform.
    """
    T = _as_cycles(attained, (4, 4), "attained")
    T_c = check_transform(commanded, "commanded")
    for j, T_j in enumerate(T):
        check_transform(T_j, f"attained[{j}]")

    p = T[:, :3, 3]
    barycentre = p.mean(axis=0)
    ap_xyz = barycentre - T_c[:3, 3]
    l_j = np.linalg.norm(p - barycentre, axis=1)
    l_mean = float(l_j.mean())
    s_l = float(l_j.std(ddof=1))

    abc_c = np.array(matrix_to_wpr(T_c[:3, :3]))
    abc = np.array([matrix_to_wpr(T_j[:3, :3]) for T_j in T])
    d = _wrap(abc - abc_c)

    return PoseCharacteristics(
        ap_p=float(np.linalg.norm(ap_xyz)),
        ap_xyz=_read_only(ap_xyz),
        rp_l=l_mean + 3.0 * s_l,
        l_mean=l_mean,
        s_l=s_l,
        ap_abc=_read_only(d.mean(axis=0)),
        rp_abc=_read_only(3.0 * d.std(axis=0, ddof=1)),
        n=len(T),
        barycentre=_read_only(barycentre),
    )


def cube_positions(T_B_cube: ArrayLike, side: float) -> Array:
    """The five ISO 9283 test positions P1…P5 of a test cube, in the base frame B.

    P1 is the cube centre. P2…P5 lie on a diagonal plane, the plane through two opposite
    edges, on the plane's two diagonals at ``DIAGONAL_FRACTION`` (0.1) of the diagonal length
    (the cube's space diagonal, ``√3 · side``) from its ends. With h = side / 2, the plane is
    the one through the cube-frame edges y = z = −h and y = z = +h (normal (0, 1, −1) / √2),
    and the positions are next to the corners

    - P2: (−h, −h, −h)
    - P3: (+h, −h, −h)
    - P4: (+h, +h, +h), opposite P2 through P1
    - P5: (−h, +h, +h), opposite P3 through P1

    so P2, P3, P4, P5 go round the rectangle and ``P2 + P4 = P3 + P5 = 2 P1``. Another diagonal
    plane is chosen by rotating the cube frame. The orientation of the five poses is the
    tester's choice and is not returned; visit them in ``ISO_CYCLE_ORDER``.

    Args:
        T_B_cube: Pose of the cube frame in B (4x4): origin at the cube centre, axes along its
            edges.
        side: Edge length of the cube [m], > 0.

    Returns:
        Positions P1…P5 in B [m], (5, 3), row k is P(k + 1).

    Raises:
        InputError: ``side`` not a finite length > 0; its subclass GeometryError for a
            ``T_B_cube`` that is not a rigid transform.
    """
    T = check_transform(T_B_cube, "T_B_cube")
    s = float(side)
    if not (math.isfinite(s) and s > 0.0):
        raise InputError(f"side must be a finite length > 0 [m], got {s}")
    corners = s * _PLANE_CORNERS
    opposite = np.roll(corners, -2, axis=0)  # the far end of each corner's diagonal
    p_cube = np.vstack([np.zeros(3), corners + DIAGONAL_FRACTION * (opposite - corners)])
    return p_cube @ T[:3, :3].T + T[:3, 3]
