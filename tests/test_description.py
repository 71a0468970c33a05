"""Cell files: both load, values arrive in SI, and bad input names the file and the field."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from engine.cell.description import ROBOTS_DIR, CellSpec, load_cell
from engine.errors import ConfigError


def _variant(tmp_path: Path, old: str, new: str, cell: str = "lrmate200ic") -> Path:
    text = (ROBOTS_DIR / f"{cell}.toml").read_text()
    assert old in text, old
    path = tmp_path / f"{cell}.toml"
    path.write_text(text.replace(old, new, 1))
    (tmp_path / f"{cell}.urdf").write_text((ROBOTS_DIR / f"{cell}.urdf").read_text())
    return path


def test_both_cells_load(lrmate_spec: CellSpec, m20ia_spec: CellSpec) -> None:
    for spec in (lrmate_spec, m20ia_spec):
        assert spec.urdf.is_file()
        tool = spec.model("tool")
        assert len(tool.points) >= 6
        # The tool's targets are off the J6 axis (the TCP's z axis), or orientation is blind.
        assert np.min(np.linalg.norm(tool.points[:, :2], axis=1)) > 0.03
        np.testing.assert_allclose(np.linalg.norm(tool.normals, axis=1), 1.0)
        assert spec.workpiece.hole_diameter - spec.tool.pin_diameter == pytest.approx(0.1e-3)


def test_units_are_si(lrmate_spec: CellSpec) -> None:
    assert lrmate_spec.repeatability == pytest.approx(0.02e-3)
    assert lrmate_spec.controller.itp == pytest.approx(0.008)
    assert lrmate_spec.controller.dpm.max_per_itp_pos == pytest.approx(0.35e-3)
    assert lrmate_spec.tool.T_F_T[2, 3] == pytest.approx(0.150)
    assert lrmate_spec.tracker.rate == 29.0


def test_tracker_looks_at_its_target(lrmate_spec: CellSpec) -> None:
    T = lrmate_spec.tracker.T_B_C
    np.testing.assert_allclose(T[:3, :3].T @ T[:3, :3], np.eye(3), atol=1e-12)
    target = np.array([0.450, 0.0, -0.060])
    direction = (target - T[:3, 3]) / np.linalg.norm(target - T[:3, 3])
    np.testing.assert_allclose(T[:3, 2], direction, atol=1e-12)  # z = boresight
    assert abs(T[2, 0]) < 1e-12  # x horizontal


def test_unknown_cell() -> None:
    with pytest.raises(ConfigError, match=r"not found.*lrmate200ic, m20ia"):
        load_cell("no_such_cell.toml")


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            "repeatability_mm = 0.02",
            "repeatability_mm = nan",
            "'robot.repeatability_mm' must be finite",
        ),
        (
            "repeatability_mm = 0.02",
            "repeatability_mm = -0.02",
            "'robot.repeatability_mm'.*allowed",
        ),
        ("rate_hz = 29.0", 'rate_hz = "fast"', "'tracker.rate_hz' must be a number"),
        (
            "interpolation_period_s = 0.008",
            "interpolation_period_s = 0.0",
            "'controller.interpolation_period_s'.*out of range",
        ),
        (
            'attached_to = "tool"',
            'attached_to = "hand"',
            r"'models\[0\].attached_to'.*tool, workpiece, world",
        ),
        (
            "home_joints_deg = [0.0, 10.0, -20.0, 0.0, -70.0, 0.0]",
            "home_joints_deg = [0.0, 10.0]",
            "'robot.home_joints_deg' must have 6 numbers",
        ),
        ('urdf = "lrmate200ic.urdf"', 'urdf = "nothing.urdf"', "'robot.urdf'.*does not exist"),
        ("[controller.dpm]", "[controller.dpmx]", "'controller.dpm' is missing"),
        ("range_mm = [1700.0, 3800.0]", "range_mm = [3800.0, 1700.0]", "near < far"),
        (
            "[-49.9, -106.9, -62.0], ",
            "[-49.9, inf, -62.0], ",
            r"'models\[0\].targets_mm' must be finite",
        ),
    ],
)
def test_bad_field_named(tmp_path: Path, old: str, new: str, message: str) -> None:
    path = _variant(tmp_path, old, new)
    with pytest.raises(ConfigError, match=message) as err:
        load_cell(path)
    assert str(path) in str(err.value)


def test_collinear_model_refused(tmp_path: Path) -> None:
    path = _variant(
        tmp_path,
        """targets_mm = [
    [600.0, 250.0, -120.0], [620.0, 330.0, -120.0], [560.0, 320.0, -120.0], [650.0, 270.0, -120.0],
    [590.0, 290.0, -120.0],
]""",
        "targets_mm = [[600.0, 0.0, 0.0], [620.0, 0.0, 0.0], [640.0, 0.0, 0.0], [680.0, 0.1, 0.0]]",
    )
    with pytest.raises(ConfigError, match=r"models\[2\].targets_mm' are \(nearly\) collinear"):
        load_cell(path)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            "repeatability_mm = 0.02",
            "repeatability_mm = 0.02\nrepeatabilty_mm = 0.03",
            r"'robot.repeatabilty_mm' is not a known field here; known: \[.*'repeatability_mm'",
        ),
        (
            "home_joints_deg = [0.0, 10.0, -20.0, 0.0, -70.0, 0.0]",
            "home_joints_deg = [0.0, 150.0, -20.0, 0.0, -70.0, 0.0]",
            r"'robot.home_joints_deg' J2 = 150.000 is outside the joint limits; allowed -60.000",
        ),
        (
            "max_offset_per_itp_mm = 0.35",
            "max_offset_per_itp_mm = 100.0",
            "must not exceed the per-path limits",
        ),
    ],
)
def test_inconsistent_or_unknown_fields(tmp_path: Path, old: str, new: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_cell(_variant(tmp_path, old, new))


def test_not_toml(tmp_path: Path) -> None:
    path = tmp_path / "x.toml"
    path.write_text("name = \n")
    with pytest.raises(ConfigError, match=r"x\.toml: not valid TOML"):
        load_cell(path)


def test_too_few_targets(tmp_path: Path) -> None:
    path = _variant(
        tmp_path,
        """targets_mm = [
    [600.0, 250.0, -120.0], [620.0, 330.0, -120.0], [560.0, 320.0, -120.0], [650.0, 270.0, -120.0],
    [590.0, 290.0, -120.0],
]""",
        "targets_mm = [[600.0, 250.0, -120.0], [620.0, 330.0, -120.0], [560.0, 320.0, -120.0]]",
    )
    with pytest.raises(ConfigError, match="at least 4"):
        load_cell(path)


def test_dpc_presets(lrmate_spec: CellSpec) -> None:
    paper = lrmate_spec.dpc["paper"]
    assert paper.filter == "block_rms" and paper.filter_length == 10
    assert paper.kp.shape == (6,) and paper.pr_speed == pytest.approx(0.020)
