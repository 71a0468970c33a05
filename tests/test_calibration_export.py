"""A calibration in the controller: the pinocchio arm built from the identified chain puts the
point exactly where the chain does, and the controller moves with it."""

from __future__ import annotations

import numpy as np
import pytest

from engine.calibration.chain import Chain, chain_geometry, position_only
from engine.calibration.export import controller_model
from engine.calibration.identify import Calibrated
from engine.errors import RobotError
from engine.geometry import make_transform
from engine.robot.accuracy import random_configurations
from engine.robot.model import ArmModel
from engine.sim.cell import SimCell

P_F = np.array([0.03, 0.01, 0.08])


def _calibrated(arm: ArmModel, seed: int = 0) -> tuple:
    g = chain_geometry(arm, P_F)
    rng = np.random.default_rng(seed)
    x = g.params.copy()
    free = list(position_only().indices)
    x[free] += rng.normal(0.0, 1e-3, len(free))  # 1 mm, 1 mrad: a well-calibrated arm's size
    T_C_1 = make_transform(np.eye(3), [0.2, 1.8, 0.4]) @ g.T_B_1
    return g, Calibrated(Chain(T_C_1), x)


@pytest.mark.parametrize("robot", ["lrmate", "m20ia"])
def test_the_controller_arm_puts_the_point_where_the_chain_does(robot, request) -> None:
    arm = request.getfixturevalue(robot)
    g, cal = _calibrated(arm)
    cm = controller_model(arm, g, cal)
    q = random_configurations(arm, 30, np.random.default_rng(1))
    chain = cal.chain.points(cal.params, q, np.zeros_like(q))
    pin = np.array([(cm.T_C_B @ cm.arm.fk(qi) @ np.append(cm.p_F, 1.0))[:3] for qi in q])
    assert np.abs(chain - pin).max() < 1e-12


def test_the_nominal_chain_gives_back_the_nominal_arm(lrmate: ArmModel) -> None:
    g = chain_geometry(lrmate, P_F)
    cm = controller_model(lrmate, g, Calibrated(Chain(g.T_B_1), g.params))
    np.testing.assert_allclose(cm.T_C_B, np.eye(4), atol=1e-15)
    np.testing.assert_allclose(cm.p_F, P_F, atol=1e-15)
    q = random_configurations(lrmate, 10, np.random.default_rng(2))
    for qi in q:
        np.testing.assert_allclose(cm.arm.fk(qi), lrmate.fk(qi), atol=1e-14)


def test_the_controller_moves_with_the_model_it_is_given() -> None:
    """Same joints, another model: the pose it reports changes by the models' difference,
    and a move to a reported pose lands on those joints."""
    cell = SimCell("lrmate200ic", seed=0)
    ctl = cell.controller
    g, cal = _calibrated(cell.nominal)
    cm = controller_model(cell.nominal, g, cal)
    q = ctl.q_cmd.copy()
    ctl.select_frames(0, 0)
    ctl.load_model(cm.arm)
    np.testing.assert_allclose(ctl.current_pose(), cm.arm.fk(q), atol=1e-12)
    ctl.move_joint(q + 0.05)
    with pytest.raises(RobotError, match="at rest"):
        ctl.load_model(cell.nominal)
