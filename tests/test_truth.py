"""The true arm: error-free equals nominal; errors of the cell's order; compliance sags."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from engine.cell.description import CellSpec
from engine.robot.joints import fanuc_to_urdf
from engine.robot.model import ArmModel
from engine.robot.truth import TrueArm


def _zero(spec: CellSpec):
    e = spec.errors
    return replace(
        e,
        joint_origin=0.0,
        joint_axis=0.0,
        joint_offset=0.0,
        compliance=np.zeros(6),
        transmission=np.zeros(6),
    )


def test_error_free_is_nominal(lrmate: ArmModel, lrmate_spec: CellSpec) -> None:
    true = TrueArm(lrmate, _zero(lrmate_spec))
    q = fanuc_to_urdf(np.radians([10, 20, -5, 30, -40, 50]))
    np.testing.assert_allclose(true.fk(q), lrmate.fk(q), atol=1e-15)


def test_seeded_and_distinct(lrmate: ArmModel, lrmate_spec: CellSpec) -> None:
    q = fanuc_to_urdf(np.radians([10, 20, -5, 30, -40, 50]))
    a = TrueArm(lrmate, lrmate_spec.errors).fk(q)
    b = TrueArm(lrmate, lrmate_spec.errors).fk(q)
    c = TrueArm(lrmate, replace(lrmate_spec.errors, seed=99)).fk(q)
    np.testing.assert_array_equal(a, b)
    assert np.linalg.norm(a[:3, 3] - c[:3, 3]) > 1e-5


def test_mastering_offset_moves_the_flange_by_its_lever(
    lrmate: ArmModel, lrmate_spec: CellSpec
) -> None:
    errors = replace(_zero(lrmate_spec), joint_offset=1e-3)
    true = TrueArm(lrmate, errors)
    q = fanuc_to_urdf(np.radians([0, 0, 0, 0, -90, 0]))
    # J1's offset alone swings the flange (395 mm from the J1 axis) by 395 mm × offset.
    only_j1 = true.joint_offsets * np.array([1, 0, 0, 0, 0, 0])
    moved = lrmate.fk(q + only_j1)[:3, 3] - lrmate.fk(q)[:3, 3]
    np.testing.assert_allclose(np.linalg.norm(moved), 0.395 * abs(only_j1[0]), rtol=1e-6)


def test_compliance_sags_the_arm_down(lrmate: ArmModel, lrmate_spec: CellSpec) -> None:
    soft = replace(_zero(lrmate_spec), compliance=np.array([0, 3e-6, 4e-6, 0, 0, 0]))
    true = TrueArm(lrmate, soft, payload_mass=1.0)
    q = fanuc_to_urdf(np.radians([0, 45, 0, 0, -45, 0]))  # arm reaching forward
    sag = true.fk(q)[:3, 3] - lrmate.fk(q)[:3, 3]
    assert sag[2] < -20e-6  # tens of micrometres down, under gravity
    assert abs(sag[1]) < 1e-9  # no sideways component in the arm's plane


def test_payload_increases_the_sag(lrmate: ArmModel, lrmate_spec: CellSpec) -> None:
    soft = replace(_zero(lrmate_spec), compliance=np.array([0, 3e-6, 4e-6, 0, 0, 0]))
    q = fanuc_to_urdf(np.radians([0, 45, 0, 0, -45, 0]))
    light = TrueArm(lrmate, soft, payload_mass=0.0).fk(q)[2, 3]
    heavy = TrueArm(lrmate, soft, payload_mass=5.0).fk(q)[2, 3]
    assert heavy < light


def test_the_transmission_error_stays_within_the_catalogue_figure(
    lrmate: ArmModel, lrmate_spec: CellSpec
) -> None:
    """Each gear's error over a full turn of its joint: peak-to-peak within the cell file's
    figure, and not a constant (a mastering offset would absorb a constant)."""
    errors = replace(_zero(lrmate_spec), transmission=lrmate_spec.errors.transmission)
    true = TrueArm(lrmate, errors)
    angles = np.linspace(-np.pi, np.pi, 721)
    for i in range(6):
        q = np.zeros((721, 6))
        q[:, i] = angles
        e = np.array([true.transmission_error(qk)[i] for qk in q])
        p2p = e.max() - e.min()
        assert 0.3 * errors.transmission[i] < p2p <= errors.transmission[i] + 1e-15
    q = fanuc_to_urdf(np.radians([10, 20, -5, 30, -40, 50]))
    assert not np.allclose(true.fk(q), lrmate.fk(q), atol=1e-7)  # it moves the flange
