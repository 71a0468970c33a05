"""Absolute accuracy of the true arm against its nominal model, as a calibration would see it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.geometry import register
from engine.robot.joints import fanuc_to_urdf
from engine.robot.model import ArmModel
from engine.robot.truth import TrueArm


@dataclass(frozen=True)
class AccuracyStats:
    """Position errors [m] over a set of configurations, after a best-fit base frame."""

    mean: float
    max: float
    errors: NDArray[np.float64]


def random_configurations(
    arm: ArmModel, n: int, rng: np.random.Generator, span: float = 0.6
) -> NDArray[np.float64]:
    """``n`` URDF joint vectors inside ``span`` of each joint range, with FANUC J3 within
    ±57° (the forearm roughly level: the part of the workspace a cell uses)."""
    out: list[NDArray[np.float64]] = []
    while len(out) < n:
        j = arm.lower * span + (arm.upper - arm.lower) * span * rng.random(6)  # FANUC angles
        j[2] = rng.uniform(-1.0, 1.0)
        if np.all(j >= arm.lower) and np.all(j <= arm.upper):
            out.append(fanuc_to_urdf(j))
    return np.array(out)


def absolute_accuracy(
    nominal: ArmModel,
    true_arm: TrueArm,
    T_F_T_nominal: NDArray[np.float64],
    T_F_T_true: NDArray[np.float64],
    qs: NDArray[np.float64],
) -> AccuracyStats:
    """Distance between where the controller believes the TCP is and where it is, after the
    rigid fit of the robot base that every measurement of accuracy starts with."""
    p_nom = np.array([(nominal.fk(q) @ T_F_T_nominal)[:3, 3] for q in qs])
    p_true = np.array([(true_arm.fk(q) @ T_F_T_true)[:3, 3] for q in qs])
    errors = np.asarray(register(p_nom, p_true).residuals)
    return AccuracyStats(float(errors.mean()), float(errors.max()), errors)
