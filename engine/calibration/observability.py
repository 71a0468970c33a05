"""Observability of the calibration's parameters from a set of poses, and the choice of poses:
the indices O1–O5, the numerical rank, and greedy D-optimal selection with exchange passes.

Every figure is taken on the scaled identification Jacobian (`scaled`): residuals in mm and the
parameters in mm, mrad and µrad/(N·m) (`engine.calibration.chain.UNIT`). None of the indices is
invariant to that scaling (Joubair, Nubiola & Bonev 2013); this is the convention kept here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.calibration.chain import NAMES, RESIDUAL_UNIT, scales
from engine.errors import CalibrationError

Array = NDArray[np.float64]

RANK_RTOL = 1e-8  # singular values below this fraction of the largest count as zero


def scaled(J: Array, free: tuple[int, ...]) -> Array:
    """(m, 3, k) SI Jacobian → the same in residual mm per parameter unit."""
    return J * (scales(free) / RESIDUAL_UNIT)


@dataclass(frozen=True)
class Observability:
    """The indices of one pose set (σ: singular values of the scaled Jacobian, L of them).

    Attributes:
        o1: (σ_1 ⋯ σ_L)^(1/L) / √m, m poses (Borm & Menq 1991; D-optimality).
        o2: σ_L / σ_1, the inverse condition number.
        o3: σ_L (E-optimality).
        o4: σ_L² / σ_1 (noise amplification).
        o5: 1 / Σ 1/σ_i (A-optimality).
        condition: σ_1 / σ_L.
        rank: Singular values above `RANK_RTOL` · σ_1.
        singular_values: σ_1 ≥ … ≥ σ_L.
        poses: m.
    """

    o1: float
    o2: float
    o3: float
    o4: float
    o5: float
    condition: float
    rank: int
    singular_values: Array
    poses: int

    def as_record(self) -> dict[str, float | int]:
        return {
            "O1": self.o1,
            "O2": self.o2,
            "O3": self.o3,
            "O4": self.o4,
            "O5": self.o5,
            "condition": self.condition,
            "rank": self.rank,
            "poses": self.poses,
        }


def observability(Js: Array) -> Observability:
    """The indices of the poses whose scaled Jacobians are ``Js`` (m, 3, L)."""
    m, _, L = Js.shape
    s: Array = np.linalg.svd(Js.reshape(3 * m, L), compute_uv=False).astype(np.float64)
    rank = int((s > RANK_RTOL * s[0]).sum())
    if s[-1] <= 0.0:
        o1 = o2 = o3 = o4 = o5 = 0.0
        condition = math.inf
    else:
        o1 = math.exp(float(np.log(s).mean())) / math.sqrt(m)  # the mean of logs: no overflow
        o2, o3, o4 = float(s[-1] / s[0]), float(s[-1]), float(s[-1] ** 2 / s[0])
        o5 = float(1.0 / (1.0 / s).sum())
        condition = float(s[0] / s[-1])
    return Observability(o1, o2, o3, o4, o5, condition, rank, s, m)


def unidentifiable(Js: Array, free: tuple[int, ...]) -> list[str]:
    """Names of the parameters that load the null space of ``Js`` (empty if of full rank):
    for each singular vector below `RANK_RTOL`, the parameters that carry it."""
    m, _, L = Js.shape
    _, s, Vt = np.linalg.svd(Js.reshape(3 * m, L), full_matrices=False)
    out: list[str] = []
    for k in np.nonzero(s <= RANK_RTOL * s[0])[0]:
        v = np.abs(Vt[k])
        out += [NAMES[free[j]] for j in np.nonzero(v > 0.3 * v.max())[0]]
    return sorted(set(out), key=out.index)


def o1_of(Js: Array) -> float:
    return observability(Js).o1


@dataclass(frozen=True)
class Selection:
    """Poses chosen from candidates.

    Attributes:
        indices: The chosen candidates, in the order greedy addition took them (after the
            exchange passes, the swapped-in ones replace the ones taken out).
        o1_curve: O1 of the first n greedy picks, n = 1 … len(indices), before the exchange
            passes: the convergence plot; 0 for n < ⌈L/3⌉, where n poses give fewer residuals
            than the L parameters.
        o1: O1 of the final set.
        exchanges: Swaps made by the exchange passes.
    """

    indices: tuple[int, ...]
    o1_curve: Array
    o1: float
    exchanges: int


def _gains(Js: Array, Minv: Array, sign: float) -> Array:
    """log det(I₃ + sign · J_p M⁻¹ J_pᵀ) for every pose p: the change in log det M when p is
    added (sign +1) or removed (−1), by the matrix determinant lemma."""
    A = np.einsum("pik,kl,pjl->pij", Js, Minv, Js)
    D = np.eye(3) + sign * A
    det = np.linalg.det(D)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(det > 0.0, np.log(np.maximum(det, 1e-300)), -np.inf)


def select_d_optimal(Js: Array, n: int, *, max_exchanges: int | None = None) -> Selection:
    """Choose ``n`` of the candidate poses (scaled Jacobians ``Js``, (N, 3, L)) that maximise
    det(JᵀJ): greedy addition (each pick the pose that raises the determinant most, with a
    vanishing ridge while the set is rank-deficient), then exchange passes in the manner of
    Mitchell's DETMAX: add the best candidate, remove the pose whose loss is least, until
    the pose removed is the one just added.

    Raises:
        CalibrationError: ``n`` out of range, or fewer candidates than ``n``.
    """
    N, _, L = Js.shape
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= N:
        raise CalibrationError(f"number of poses to select {n!r} invalid; allowed 1..{N}")
    info = np.einsum("pik,pil->pkl", Js, Js)  # each pose's information JᵀJ, (N, L, L)
    ridge = 1e-9 * float(np.trace(info.sum(axis=0))) / (N * L)
    chosen: list[int] = []
    free = np.ones(N, dtype=bool)
    M = ridge * np.eye(L)
    curve = np.zeros(n)
    for k in range(n):
        g = _gains(Js, np.linalg.inv(M), 1.0)
        g[~free] = -np.inf
        best = int(np.argmax(g))
        chosen.append(best)
        free[best] = False
        M = M + info[best]
        if k + 1 >= math.ceil(L / 3):
            curve[k] = o1_of(Js[chosen])
    M = info[chosen].sum(axis=0) + ridge * np.eye(L)
    exchanges = 0
    limit = 10 * n if max_exchanges is None else max_exchanges
    while exchanges < limit:
        g = _gains(Js, np.linalg.inv(M), 1.0)
        g[~free] = -np.inf
        add = int(np.argmax(g))
        M_add = M + info[add]
        trial = [*chosen, add]
        loss = _gains(Js[trial], np.linalg.inv(M_add), -1.0)
        k_drop = int(np.argmax(loss))
        # Stop when taking the new pose out again loses as little as any (a tie gains nothing).
        if k_drop == len(chosen) or loss[k_drop] <= loss[-1] + 1e-12:
            break
        drop = trial[k_drop]
        chosen[chosen.index(drop)] = add
        free[add], free[drop] = False, True
        M = M_add - info[drop]
        exchanges += 1
    return Selection(tuple(chosen), curve, o1_of(Js[chosen]), exchanges)


def select_random(N: int, n: int, rng: np.random.Generator) -> tuple[int, ...]:
    """``n`` of ``N`` candidates drawn at random (the baseline of the selection)."""
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= N:
        raise CalibrationError(f"number of poses to select {n!r} invalid; allowed 1..{N}")
    return tuple(int(i) for i in rng.choice(N, size=n, replace=False))
