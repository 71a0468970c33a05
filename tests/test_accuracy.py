"""Absolute accuracy of the simulated arms: the order the paper reports for uncalibrated arms."""

from __future__ import annotations

import numpy as np

from engine.cell.description import CellSpec
from engine.robot.accuracy import absolute_accuracy, random_configurations
from engine.robot.model import ArmModel
from engine.robot.truth import TrueArm
from engine.sim.cell import perturb


def test_lrmate_uncalibrated_accuracy_is_of_the_published_order(
    lrmate: ArmModel, lrmate_spec: CellSpec
) -> None:
    # Joubair et al. (cited in the paper): LR Mate 200iC before calibration, mean 0.622 mm,
    # max 1.762 mm. Over several seeded robots the simulation must land in that order.
    means, maxes = [], []
    for seed in range(5):
        errors = lrmate_spec.errors.__class__(**{**lrmate_spec.errors.__dict__, "seed": seed})
        true = TrueArm(lrmate, errors, lrmate_spec.payload_mass, lrmate_spec.payload_com_F)
        rng = np.random.default_rng(seed)
        T_tool = lrmate_spec.tool.T_F_T
        T_tool_ctrl = perturb(T_tool, errors.tool_frame_pos, errors.tool_frame_rot, rng)
        stats = absolute_accuracy(
            lrmate, true, T_tool_ctrl, T_tool, random_configurations(lrmate, 200, rng)
        )
        means.append(stats.mean)
        maxes.append(stats.max)
    assert 0.3e-3 < np.mean(means) < 1.2e-3
    assert 0.8e-3 < np.mean(maxes) < 3.0e-3


def test_perfect_arm_has_zero_error(lrmate: ArmModel, lrmate_spec: CellSpec) -> None:
    errors = lrmate_spec.errors.__class__(
        **{
            **lrmate_spec.errors.__dict__,
            "joint_origin": 0.0,
            "joint_axis": 0.0,
            "joint_offset": 0.0,
            "compliance": np.zeros(6),
            "transmission": np.zeros(6),
        }
    )
    true = TrueArm(lrmate, errors)
    qs = random_configurations(lrmate, 50, np.random.default_rng(0))
    T = lrmate_spec.tool.T_F_T
    assert absolute_accuracy(lrmate, true, T, T, qs).max < 1e-12
