"""The calibration's chain against pinocchio: the same points, the exact Jacobian, the counts."""

from __future__ import annotations

import numpy as np
import pytest

from engine.calibration.chain import (
    N_PARAMS,
    NAMES,
    Chain,
    chain_geometry,
    every_geometric,
    kind,
    position_only,
)
from engine.errors import CalibrationError
from engine.robot.accuracy import random_configurations
from engine.robot.model import ArmModel
from engine.robot.truth import TrueArm

P_F = np.array([0.030, 0.012, 0.080])  # [m] a point off the J6 axis


def _h(p: np.ndarray) -> np.ndarray:
    return np.append(p, 1.0)


@pytest.mark.parametrize("robot", ["lrmate", "m20ia"])
def test_the_nominal_chain_puts_the_point_where_pinocchio_does(robot, request) -> None:
    arm: ArmModel = request.getfixturevalue(robot)
    g = chain_geometry(arm, P_F)
    q = random_configurations(arm, 50, np.random.default_rng(0))
    P = Chain(g.T_B_1).points(g.params, q, np.zeros_like(q))
    ref = np.array([(arm.fk(qi) @ _h(P_F))[:3] for qi in q])
    assert np.abs(P - ref).max() < 1e-12


@pytest.mark.parametrize("robot", ["lrmate", "m20ia"])
def test_a_perturbed_arm_with_offsets_and_compliance_is_represented_exactly(robot, request) -> None:
    """Every joint placement moved and tilted, mastering offsets, gravity sag (not the gears'
    transmission errors): the chain with Hayati's β at J3 represents it (to 1e-12 m)."""
    arm: ArmModel = request.getfixturevalue(robot)
    spec = request.getfixturevalue(f"{robot}_spec")
    truth = TrueArm(arm, spec.errors, spec.payload_mass, spec.payload_com_F)
    truth.compliance = np.array([0.0, 2e-5, 3e-5, 0.0, 0.0, 0.0])
    truth.transmission_amplitude = np.zeros(6)  # a function of q: not in the chain
    g = chain_geometry(
        truth.arm, P_F, q0=truth.joint_offsets, compliance=truth.compliance, like=None
    )
    q = random_configurations(arm, 50, np.random.default_rng(1))
    tau = np.array([truth.arm.gravity(qi + truth.joint_offsets) for qi in q])
    P = Chain(g.T_B_1).points(g.params, q, tau)
    ref = np.array([(truth.fk(qi) @ _h(P_F))[:3] for qi in q])
    assert np.abs(P - ref).max() < 1e-12


def test_the_jacobian_is_the_derivative_of_every_parameter(lrmate: ArmModel) -> None:
    g = chain_geometry(lrmate, P_F)
    rng = np.random.default_rng(2)
    x = g.params + rng.normal(0.0, 1e-2, N_PARAMS)  # away from the nominal values
    q = random_configurations(lrmate, 8, rng)
    tau = rng.uniform(-40.0, 40.0, q.shape)
    chain = Chain(g.T_B_1)
    J = chain.jacobian(x, q, tau, tuple(range(N_PARAMS)))
    for k, name in enumerate(NAMES):
        h = 1e-9 if kind(name) == "compliance" else 1e-6
        xp, xm = x.copy(), x.copy()
        xp[k] += h
        xm[k] -= h
        numeric = (chain.points(xp, q, tau) - chain.points(xm, q, tau)) / (2 * h)
        assert np.abs(J[:, :, k] - numeric).max() < 1e-7 * max(1.0, np.abs(numeric).max()), name


def test_the_parameter_sets_have_the_published_counts() -> None:
    """45 values in all, 39 geometric, 27 position-only identifiable (4R + 2P + 6 − 3)."""
    assert N_PARAMS == 45 and len(NAMES) == len(set(NAMES)) == 45
    assert len(every_geometric()) == 39
    free = position_only()
    assert len(free) == 27
    assert "J3.beta" in free.names and "J3.d" not in free.names and "J2.d" in free.names
    assert not any(n.startswith("J1.") for n in free.names)
    assert {"J6.alpha", "J6.a"} <= set(free.names) and "J6.theta" not in free.names
    assert len(position_only(compliance=True)) == 29


def test_parallel_axes_need_hayatis_parameter(lrmate: ArmModel) -> None:
    with pytest.raises(CalibrationError, match="J2 and J3 are parallel"):
        chain_geometry(lrmate, P_F, hayati=())
