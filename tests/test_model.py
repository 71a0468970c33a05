"""The arm model: loading and validation of a URDF, FK/IK, Jacobian, gravity."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from engine.errors import ConfigError
from engine.robot.joints import fanuc_to_urdf
from engine.robot.model import ArmModel, IkFailure


def _broken(tmp_path: Path, source: Path, old: str, new: str) -> Path:
    text = source.read_text()
    assert old in text, old
    path = tmp_path / "broken.urdf"
    path.write_text(text.replace(old, new, 1))
    return path


def test_loads_both(lrmate: ArmModel, m20ia: ArmModel) -> None:
    for arm in (lrmate, m20ia):
        assert arm.model.nq == 6
        assert len(arm.primitives) >= 7
        assert np.all(arm.lower < arm.upper)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="not found"):
        ArmModel(tmp_path / "none.urdf")


def test_not_xml(tmp_path: Path) -> None:
    path = tmp_path / "bad.urdf"
    path.write_text("<robot name='x'><link name='a'></robot>")
    with pytest.raises(ConfigError, match=r"bad\.urdf.*not well-formed XML"):
        ArmModel(path)


def test_nan_origin_names_joint_and_field(tmp_path: Path, lrmate: ArmModel) -> None:
    path = _broken(tmp_path, lrmate.urdf_path, 'xyz="0.075 0 0"', 'xyz="0.075 nan 0"')
    with pytest.raises(ConfigError, match=r"broken\.urdf: joint 'joint_2' <origin xyz>.*finite"):
        ArmModel(path)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('xyz="0.075 0 0"', 'xyz="0.075 0"', r"joint 'joint_2' <origin xyz>.*must have 3 numbers"),
        ('rpy="0 0 0"', 'rpy="0 0"', r"<origin rpy>.*must have 3 numbers"),
        ('<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>', r"joint 'joint_2' <axis xyz>.*unit vector"),
        (
            '<mass value="5"/>',
            '<mass value="-5"/>',
            r"link 'link_2' <mass value> = -5.0 must be > 0",
        ),
    ],
)
def test_malformed_values_named(
    tmp_path: Path, lrmate: ArmModel, old: str, new: str, message: str
) -> None:
    path = _broken(tmp_path, lrmate.urdf_path, old, new)
    with pytest.raises(ConfigError, match=message):
        ArmModel(path)


def test_names_and_links_checked(tmp_path: Path, lrmate: ArmModel) -> None:
    path = _broken(tmp_path, lrmate.urdf_path, '<child link="link_3"/>', '<child link="link_9"/>')
    with pytest.raises(ConfigError, match=r"joint 'joint_3' <child link='link_9'> names no link"):
        ArmModel(path)
    path = _broken(tmp_path, lrmate.urdf_path, 'name="joint_3"', 'name="joint_2"')
    with pytest.raises(ConfigError, match=r"joint name\(s\) \['joint_2'\] appear more than once"):
        ArmModel(path)


def test_inertia_must_be_positive_definite(tmp_path: Path, lrmate: ArmModel) -> None:
    text = lrmate.urdf_path.read_text()
    start = text.index('<link name="link_2"')
    i = text.index('ixx="', start) + len('ixx="')
    path = tmp_path / "inertia.urdf"
    path.write_text(text[:i] + "-" + text[i:])
    with pytest.raises(ConfigError, match=r"link 'link_2' <inertia> must be positive definite"):
        ArmModel(path)


def test_text_in_number(tmp_path: Path, lrmate: ArmModel) -> None:
    path = _broken(tmp_path, lrmate.urdf_path, 'xyz="0.075 0 0"', 'xyz="0.075 zero 0"')
    with pytest.raises(ConfigError, match="not a list of numbers"):
        ArmModel(path)


def test_missing_joint(tmp_path: Path, lrmate: ArmModel) -> None:
    path = _broken(tmp_path, lrmate.urdf_path, 'name="joint_4"', 'name="joint_four"')
    with pytest.raises(ConfigError, match="joint_4"):
        ArmModel(path)


def test_inverted_limits(tmp_path: Path, lrmate: ArmModel) -> None:
    text = lrmate.urdf_path.read_text()
    start = text.index('<joint name="joint_2"')
    lower = text.index('lower="', start)
    path = tmp_path / "limits.urdf"
    path.write_text(text[:lower] + 'lower="5.0" upper="-5.0" ' + text[lower:].split('" ', 2)[2])
    with pytest.raises(ConfigError, match=r"joint_2.*lower"):
        ArmModel(path)


def test_ik_round_trip(lrmate: ArmModel, m20ia: ArmModel) -> None:
    rng = np.random.default_rng(5)
    for arm in (lrmate, m20ia):
        for _ in range(20):
            q = fanuc_to_urdf(
                np.radians(
                    rng.uniform([-90, -20, -40, -90, -100, -180], [90, 60, 40, 90, -20, 180])
                )
            )
            T = arm.fk(q)
            q_ik = arm.ik(T, q + rng.normal(0, 0.05, 6))
            np.testing.assert_allclose(arm.fk(q_ik), T, atol=1e-8)


def test_ik_out_of_reach(lrmate: ArmModel) -> None:
    q = fanuc_to_urdf(np.radians([0, 10, -20, 0, -70, 0]))
    T = lrmate.fk(q)
    T[0, 3] += 1.0  # 1 m further than the 0.7 m reach
    with pytest.raises(IkFailure):
        lrmate.ik(T, q)


def test_jacobian_matches_finite_differences(lrmate: ArmModel) -> None:
    q = fanuc_to_urdf(np.radians([20, 15, -10, 30, -60, 45]))
    J = lrmate.jacobian(q).copy()
    T0 = lrmate.fk(q)
    h = 1e-7
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        T1 = lrmate.fk(q + dq)
        np.testing.assert_allclose((T1[:3, 3] - T0[:3, 3]) / h, J[:3, i], atol=1e-5)
        dR = T1[:3, :3] @ T0[:3, :3].T
        w = np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]) / (2 * h)
        np.testing.assert_allclose(w, J[3:, i], atol=1e-5)


def test_singularity_measure(lrmate: ArmModel) -> None:
    stretched_wrist = fanuc_to_urdf(np.radians([0, 10, -20, 0, 0, 0]))  # J5 = 0: wrist singular
    bent = fanuc_to_urdf(np.radians([0, 10, -20, 0, -70, 0]))
    assert lrmate.singularity_measure(stretched_wrist) < 1e-9
    assert lrmate.singularity_measure(bent) > 1e-2
    rng = np.random.default_rng(3)
    for q in rng.uniform(-2.0, 2.0, (20, 6)):
        smallest = np.linalg.svd(lrmate.jacobian(q), compute_uv=False)[-1]
        assert lrmate.singularity_measure(q) == pytest.approx(smallest, rel=1e-12, abs=1e-15)


def test_gravity_holds_the_arm_up(lrmate: ArmModel) -> None:
    # J2 forward (positive) tips the arm forward: gravity torque resists it (negative sign).
    tau = lrmate.gravity(fanuc_to_urdf(np.radians([0, 45, 0, 0, 0, 0])))
    assert tau[1] < 0
    assert abs(tau[0]) < 1e-9  # J1 is vertical: gravity has no moment about it
