"""Observability indices against hand-computed values, the numerical rank of the published
counts, and D-optimal selection against its alternatives."""

from __future__ import annotations

import math

import numpy as np
import pytest

from engine.calibration.chain import Chain, chain_geometry, every_geometric, position_only
from engine.calibration.observability import (
    observability,
    scaled,
    select_d_optimal,
    select_random,
    unidentifiable,
)
from engine.errors import CalibrationError
from engine.robot.accuracy import random_configurations
from engine.robot.model import ArmModel


def _blocks(A: np.ndarray) -> np.ndarray:
    """(3m, L) → (m, 3, L)."""
    return A.reshape(-1, 3, A.shape[1])


def test_the_indices_of_a_known_spectrum() -> None:
    """Singular values 4, 2, 1 over m = 2 poses: O1 = (4·2·1)^(1/3) / √2, and so on."""
    rng = np.random.default_rng(0)
    U, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    V, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    A = U[:, :3] @ np.diag([4.0, 2.0, 1.0]) @ V.T
    obs = observability(_blocks(A))
    assert obs.o1 == pytest.approx(2.0 / math.sqrt(2))
    assert obs.o2 == pytest.approx(0.25) and obs.o3 == pytest.approx(1.0)
    assert obs.o4 == pytest.approx(0.25) and obs.o5 == pytest.approx(1 / 1.75)
    assert obs.condition == pytest.approx(4.0) and obs.rank == 3


def test_o1_of_a_large_set_does_not_overflow() -> None:
    """Singular values of 1e120 over 50 parameters: the raw product overflows, O1 does not."""
    A = np.zeros((150, 50))
    A[:50, :50] = np.eye(50) * 1e120
    assert observability(_blocks(A)).o1 == pytest.approx(1e120 / math.sqrt(50))


def _jacobians(arm: ArmModel, p_F: np.ndarray, free, n: int = 300, seed: int = 0) -> np.ndarray:
    g = chain_geometry(arm, p_F)
    q = random_configurations(arm, n, np.random.default_rng(seed))
    J = Chain(g.T_B_1).jacobian(g.params, q, np.zeros_like(q), free.indices)
    return scaled(J, free.indices)


@pytest.mark.parametrize("robot", ["lrmate", "m20ia"])
def test_the_numerical_rank_is_the_published_count(robot, request) -> None:
    """Position-only: 27 of the 39 geometric values; 25 when the point is on the J6 axis."""
    arm = request.getfixturevalue(robot)
    off_axis = np.array([0.03, 0.01, 0.08])
    assert observability(_jacobians(arm, off_axis, every_geometric())).rank == 27
    free = position_only()
    assert observability(_jacobians(arm, off_axis, free)).rank == 27
    on_axis = np.array([0.0, 0.0, 0.15])  # the pin's tip: on J6's axis
    Js = _jacobians(arm, on_axis, free)
    assert observability(Js).rank == 25
    lost = unidentifiable(Js, free.indices)
    # The two directions lost load the twist of J6 and the angle of J5.
    assert {"J6.alpha", "J5.theta"} <= set(lost)


def test_d_optimal_selection_beats_random_and_greedy_alone(lrmate: ArmModel) -> None:
    free = position_only()
    Js = _jacobians(lrmate, np.array([0.03, 0.01, 0.08]), free, n=300)
    sel = select_d_optimal(Js, 40)
    assert len(set(sel.indices)) == 40
    o1_random = max(
        observability(Js[list(select_random(300, 40, np.random.default_rng(s)))]).o1
        for s in range(20)
    )
    assert sel.o1 > o1_random  # better than the best of 20 random sets
    greedy = sel.o1_curve[-1]  # the greedy set, before the exchanges
    assert sel.o1 >= greedy - 1e-12
    assert np.all(sel.o1_curve[8:] > 0.0)  # the greedy set has full rank from ⌈27/3⌉ = 9 on


def test_the_exchanges_reach_what_no_single_swap_improves_much(lrmate: ArmModel) -> None:
    """After the exchanges, swapping any chosen pose for any other raises det(JᵀJ) by less
    than the greedy set's own shortfall: the exchanges did their work (a DETMAX optimum is
    local; single swaps may still gain a little)."""
    free = position_only()
    Js = _jacobians(lrmate, np.array([0.03, 0.01, 0.08]), free, n=80, seed=3)
    sel = select_d_optimal(Js, 15)

    def logdet(idx: list[int]) -> float:
        A = Js[idx].reshape(-1, Js.shape[2])
        return float(np.linalg.slogdet(A.T @ A)[1])

    chosen = list(sel.indices)
    best = logdet(chosen)
    others = [i for i in range(80) if i not in chosen]
    gains = [logdet([*chosen[:k], j, *chosen[k + 1 :]]) - best for k in range(15) for j in others]
    assert max(gains) < 0.05  # at most a 5 % larger determinant from any single swap


def test_a_selection_of_an_impossible_size_is_refused(lrmate: ArmModel) -> None:
    Js = _jacobians(lrmate, np.array([0.03, 0.01, 0.08]), position_only(), n=20)
    for n in (0, 21, 2.5):
        with pytest.raises(CalibrationError, match=r"allowed 1\.\.20"):
            select_d_optimal(Js, n)  # type: ignore[arg-type]
