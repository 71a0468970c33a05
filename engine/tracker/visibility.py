"""Geometric visibility of retro-reflective targets from the tracker's two cameras.

A target is measured only if it lies in the measuring volume, faces both cameras within the
targets' acceptance angle, and both lines of sight are clear of the robot's links. Everything
is vectorised over targets, cameras and occluders: it runs for every tracker frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import NDArray


class TargetState(IntEnum):
    """Why a target is or is not measured in a frame."""

    VISIBLE = 0
    OUT_OF_VIEW = 1  # outside the measuring volume (field of view or range)
    BAD_INCIDENCE = 2  # faces away from a camera beyond the acceptance angle
    OCCLUDED = 3  # a line of sight is blocked


@dataclass(frozen=True)
class Volume:
    """The tracker's measuring volume and target acceptance, in its own frame C (z = depth)."""

    range_min: float  # [m]
    range_max: float  # [m]
    tan_half_x: float
    tan_half_y: float
    cos_max_incidence: float
    cameras_C: NDArray[np.float64]  # (2, 3) camera centres [m]


@dataclass(frozen=True)
class Occluders:
    """Collision primitives posed in C, grouped by kind for vectorised tests.

    Boxes and cylinders are given by ``R`` (K,3,3) and ``c`` (K,3) of their local frames and
    their sizes: box half-extents (K,3); cylinder (radius, half-length) (K,2).
    """

    names: tuple[str, ...]  # link names, boxes first then cylinders then spheres
    box_R: NDArray[np.float64]
    box_c: NDArray[np.float64]
    box_h: NDArray[np.float64]
    cyl_R: NDArray[np.float64]
    cyl_c: NDArray[np.float64]
    cyl_rh: NDArray[np.float64]
    sph_c: NDArray[np.float64]
    sph_r: NDArray[np.float64]
    bound_c: NDArray[np.float64]  # (K, 3) centres of spheres enclosing each primitive
    bound_r2: NDArray[np.float64]  # (K,) their squared radii

    def subset(self, keep: NDArray[np.bool_]) -> Occluders:
        """Only the primitives flagged in ``keep`` (ordered boxes, cylinders, spheres)."""
        nb, nc = len(self.box_c), len(self.cyl_c)
        kb, kc, ks = keep[:nb], keep[nb : nb + nc], keep[nb + nc :]
        names = tuple(n for n, k in zip(self.names, keep, strict=True) if k)
        return Occluders(
            names,
            self.box_R[kb],
            self.box_c[kb],
            self.box_h[kb],
            self.cyl_R[kc],
            self.cyl_c[kc],
            self.cyl_rh[kc],
            self.sph_c[ks],
            self.sph_r[ks],
            self.bound_c[keep],
            self.bound_r2[keep],
        )


T_EPS = 1e-9  # segments start just off the target
SIGHT_SAFETY = 1e-6  # [m] taken off a remembered clearance, far above its rounding error
_ONES3 = np.ones(3)
_VISIBLE8, _OUT_OF_VIEW8, _BAD_INCIDENCE8 = (
    np.int8(TargetState.VISIBLE),
    np.int8(TargetState.OUT_OF_VIEW),
    np.int8(TargetState.BAD_INCIDENCE),
)


def _hits_boxes(
    a: NDArray[np.float64], d: NDArray[np.float64], occ: Occluders
) -> NDArray[np.bool_]:
    """(K, S): segment s (a + t·d, t ∈ [0, 1]) crosses box k (slab test)."""
    if not len(occ.box_c):
        return np.zeros((0, len(a)), dtype=bool)
    o = (a[None] - occ.box_c[:, None]) @ occ.box_R  # local coordinates: Rᵀ (a − c)
    dl = d @ occ.box_R
    h = occ.box_h[:, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / np.where(np.abs(dl) < 1e-300, 1e-300, dl)
        t1 = (-h - o) * inv
        t2 = (h - o) * inv
    t_near = np.minimum(t1, t2).max(axis=2)
    t_far = np.maximum(t1, t2).min(axis=2)
    return (t_far >= np.maximum(t_near, T_EPS)) & (t_near <= 1.0)


def _hits_cylinders(
    a: NDArray[np.float64], d: NDArray[np.float64], occ: Occluders
) -> NDArray[np.bool_]:
    """(K, S): segment s crosses the capped cylinder k (axis = local z)."""
    if not len(occ.cyl_c):
        return np.zeros((0, len(a)), dtype=bool)
    o = (a[None] - occ.cyl_c[:, None]) @ occ.cyl_R
    dl = d @ occ.cyl_R
    r = occ.cyl_rh[:, 0:1]
    h = occ.cyl_rh[:, 1:2]
    # Slab in z.
    with np.errstate(divide="ignore", invalid="ignore"):
        dz = np.where(np.abs(dl[..., 2]) < 1e-300, 1e-300, dl[..., 2])
        tz1 = (-h - o[..., 2]) / dz
        tz2 = (h - o[..., 2]) / dz
    t_lo = np.maximum(np.minimum(tz1, tz2), T_EPS)
    t_hi = np.minimum(np.maximum(tz1, tz2), 1.0)
    # Infinite cylinder in xy: |o_xy + t d_xy|² <= r².
    qa = dl[..., 0] ** 2 + dl[..., 1] ** 2
    qb = 2.0 * (o[..., 0] * dl[..., 0] + o[..., 1] * dl[..., 1])
    qc = o[..., 0] ** 2 + o[..., 1] ** 2 - r * r
    disc = qb * qb - 4.0 * qa * qc
    parallel = qa < 1e-18
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(np.maximum(disc, 0.0))
        tc1 = np.where(parallel, -np.inf, (-qb - sq) / (2.0 * qa))
        tc2 = np.where(parallel, np.inf, (-qb + sq) / (2.0 * qa))
    inside_xy = np.where(parallel, qc <= 0.0, disc >= 0.0)
    lo = np.maximum(t_lo, tc1)
    hi = np.minimum(t_hi, tc2)
    return inside_xy & (hi >= lo)


def _hits_spheres(
    a: NDArray[np.float64], d: NDArray[np.float64], occ: Occluders
) -> NDArray[np.bool_]:
    if not len(occ.sph_c):
        return np.zeros((0, len(a)), dtype=bool)
    w = occ.sph_c[:, None, :] - a[None]
    dd = np.maximum((d * d).sum(axis=1), 1e-300)
    t = np.clip((w * d).sum(axis=2) / dd, T_EPS, 1.0)
    closest = a[None] + t[..., None] * d[None]
    dist2 = np.sum((closest - occ.sph_c[:, None, :]) ** 2, axis=2)
    return dist2 <= occ.sph_r[:, None] ** 2


class SightMemory:
    """What the last occlusion test of a tracker found, so that the next frames skip it while
    nothing has moved far: the candidates' lines of sight then passed every primitive's
    bounding sphere by ``margin`` at least. Moving the targets by δa and the spheres by δc
    brings a sphere at most δa + δc nearer to a line of sight (the distance from a point to a
    segment is 1-Lipschitz in the point and in the segment's ends; the cameras stay put), so
    while δa + δc < margin none can reach one and no target is occluded."""

    def __init__(self) -> None:
        self.margin = 0.0  # [m]; 0: nothing remembered
        self._points_C = np.zeros((0, 3))
        self._centres_C = np.zeros((0, 3))
        self._candidates = b""
        self._volume: Volume | None = None
        self._occluders: Occluders | None = None  # of the test (its geometry: names, radii)

    def clear(
        self,
        points_C: NDArray[np.float64],
        candidates: NDArray[np.bool_],
        volume: Volume,
        occluders: Occluders,
    ) -> bool:
        """Whether no primitive can reach a candidate's line of sight since the last test."""
        last = self._occluders
        if (
            self.margin <= 0.0
            or last is None
            or volume is not self._volume
            or occluders.names is not last.names
            or occluders.bound_r2 is not last.bound_r2
            or candidates.tobytes() != self._candidates
        ):
            return False
        da = points_C - self._points_C
        dc = occluders.bound_c - self._centres_C
        moved = math.sqrt(np.maximum.reduce((da * da) @ _ONES3))
        moved += math.sqrt(np.maximum.reduce((dc * dc) @ _ONES3))
        return moved < self.margin

    def remember(
        self,
        points_C: NDArray[np.float64],
        candidates: NDArray[np.bool_],
        volume: Volume,
        occluders: Occluders,
        gap2: NDArray[np.float64],
    ) -> None:
        """Keep the smallest clearance of the test just made: ``gap2`` (K, S) holds the squared
        distances of the primitives' centres from the candidates' lines of sight [m²] (from
        their rays, which are no farther than the segments)."""
        r = np.sqrt(occluders.bound_r2)
        gap = (np.sqrt(np.maximum(gap2, 0.0)) - r[:, None]).min()
        self.margin = float(gap) - SIGHT_SAFETY
        self._points_C = points_C.copy()
        self._centres_C = occluders.bound_c.copy()
        self._candidates = candidates.tobytes()
        self._volume, self._occluders = volume, occluders


def classify(
    points_C: NDArray[np.float64],
    normals_C: NDArray[np.float64],
    volume: Volume,
    occluders: Occluders | None,
    memory: SightMemory | None = None,
) -> tuple[NDArray[np.int8], list[str | None]]:
    """State of every target, and for an occluded one the name of the link in the way.

    Args:
        points_C: (N, 3) target positions in C [m].
        normals_C: (N, 3) unit normals of the targets in C.
        volume: Measuring volume and cameras.
        occluders: Link geometry in C, or None for a clear view.
        memory: The caller's last occlusion test (`SightMemory`), kept up to date here: the
            test is skipped while it proves every line of sight clear.
    """
    n = len(points_C)
    z = points_C[:, 2]
    in_view = (z >= volume.range_min) & (z <= volume.range_max)
    in_view &= np.abs(points_C[:, 0]) <= volume.tan_half_x * z
    in_view &= np.abs(points_C[:, 1]) <= volume.tan_half_y * z
    # Lines of sight target -> camera, (N, 2, 3). Sums over the 3 coordinates are written as
    # products with a ones vector: numpy reduces a length-3 axis slowly.
    d = volume.cameras_C[None] - points_C[:, None]
    dist2 = (d * d) @ _ONES3
    cos_inc = (normals_C[:, None] * d) @ _ONES3
    # Reductions by their ufuncs: ndarray.all's Python wrapper costs more than the test.
    facing = np.logical_and.reduce(cos_inc >= volume.cos_max_incidence * np.sqrt(dist2), axis=1)
    state = np.where(in_view, np.where(facing, _VISIBLE8, _BAD_INCIDENCE8), _OUT_OF_VIEW8)
    blocker: list[str | None] = [None] * n
    candidates = in_view & facing
    if occluders is None or not np.logical_or.reduce(candidates):
        return state, blocker
    if memory is not None and memory.clear(points_C, candidates, volume, occluders):
        return state, blocker
    # Only the candidates' lines of sight are tested from here on: (M, 2, 3), M <= N.
    idx = np.flatnonzero(candidates)
    p = points_C[idx]
    d_flat = d[idx].reshape(-1, 3)  # (2M, 3)
    a = np.repeat(p, 2, axis=0)  # (2M, 3) segment starts
    # Cull: a primitive matters only if some line of sight passes through its bounding
    # sphere. With w = c − a: distance² from the ray = |w|² − max(w·d, 0)² / |d|², and both
    # dot products expand into matrix products (no (K, M, 2, 3) temporaries).
    c = occluders.bound_c  # (K, 3)
    ad = (a * d_flat) @ _ONES3  # (2M,)
    wd = np.maximum(c @ d_flat.T - ad, 0.0)  # (K, 2M)
    w2 = ((c * c) @ _ONES3)[:, None] - 2.0 * (c @ a.T) + ((a * a) @ _ONES3)  # (K, 2M)
    gap2 = w2 - wd * wd / dist2[idx].reshape(-1)
    if memory is not None:
        memory.remember(points_C, candidates, volume, occluders, gap2)
    keep: NDArray[np.bool_] = np.asarray((gap2 <= occluders.bound_r2[:, None]).any(axis=1))
    if not keep.any():
        return state, blocker
    occ = occluders.subset(keep)
    hits = np.vstack(
        [
            _hits_boxes(a, d_flat, occ),
            _hits_cylinders(a, d_flat, occ),
            _hits_spheres(a, d_flat, occ),
        ]
    )  # (K', 2M)
    per_target = np.asarray(hits.reshape(len(hits), len(idx), 2).any(axis=2))  # (K', M)
    blocked = per_target.any(axis=0)
    state[idx[blocked]] = TargetState.OCCLUDED
    for j in np.flatnonzero(blocked):
        blocker[idx[j]] = occ.names[int(np.argmax(per_target[:, j]))]
    return state, blocker
