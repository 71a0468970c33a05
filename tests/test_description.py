"""Cell files: both load, values arrive in SI, and bad input names the file and the field."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from engine.cell.description import ROBOTS_DIR, CellSpec, load_cell, parse_cell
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
            r"'models\[0\].targets_mm\[0\]\[1\]' must be finite, got inf; allowed: -2000 <= value",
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
            r"'robot.home_joints_deg\[1\]' = 150.000 deg is outside J2's limits; allowed -60.000",
        ),
        (
            "max_offset_per_path_deg = 10.0",
            "max_offset_per_path_deg = 0.02",
            r"'controller.dpm.max_offset_per_itp_deg' = 0.03 deg exceeds max_offset_per_path_deg"
            r" = 0.02 deg; allowed: at most the per-path limit",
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


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        # The hang: a link call of zero latency never advances the simulated clock.
        (
            "pc_latency_s = 0.004",
            "pc_latency_s = 0",
            r"'controller.pc_latency_s' = 0.0 s is out of range; "
            r"allowed: 0.0001 <= value <= 2 s",
        ),
        (
            "latency_s = 0.030",
            "latency_s = 0.0",
            r"'tracker.latency_s' = 0.0 s is out of range; allowed: 0.001 <= value <= 2 s",
        ),
        (
            "repeatability_mm = 0.02",
            "repeatability_mm = 1e300",
            r"'robot.repeatability_mm' = 1e\+300 mm is out of range; "
            r"allowed: 0.001 <= value <= 1 mm",
        ),
        (
            "max_offset_per_path_mm = 50.0",
            "max_offset_per_path_mm = 1e300",
            r"'controller.dpm.max_offset_per_path_mm' = 1e\+300 mm is out of range; "
            r"allowed: 0 < value <= 500 mm",
        ),
        (
            "xyz_mm = [380.0, -50.0, -120.0]",
            "xyz_mm = [380.0, 1e300, -120.0]",
            r"'workpiece.xyz_mm\[1\]' = 1e\+300 mm is out of range; "
            r"allowed: -10000 <= value <= 10000 mm",
        ),
        (
            "home_joints_deg = [0.0, 10.0, -20.0, 0.0, -70.0, 0.0]",
            "home_joints_deg = [0.0, 10.0, -20.0, 0.0, nan, 0.0]",
            r"'robot.home_joints_deg\[4\]' must be finite, got nan; allowed: -720 <= value",
        ),
        (
            "kp = [0.8, 0.8, 0.8, 0.8, 0.8, 0.8]",
            "kp = [0.8, 0.8, 0.8, true, 0.8, 0.8]",
            r"'dpc.paper.kp\[3\]' must be a number, got True; allowed: 0 <= value <= 1.9$",
        ),
        ("seed = 7", "seed = 7.0", r"'robot.errors.seed' must be an integer, got 7.0; allowed: 0"),
        (
            "do_done = 102",
            "do_done = true",
            r"'controller.io.do_done' must be an integer, got True",
        ),
        ("di_start = 101", "di_start = 1025", r"'controller.io.di_start' = 1025 .* 1 to 1024"),
        ("di_finish = 102", "di_finish = 101", r"'controller.io.di_finish' = 101 is the same"),
        (
            "hole_depth_mm = 40.0",
            "hole_depth_mm = 140.0",
            r"'workpiece.hole_depth_mm' = 140 mm is larger than the cube \(size_mm = 100 mm\)",
        ),
        (
            "normal = [0.6, 0.0, 0.8]",
            "normal = [0.0, 0.0, 0.0]",
            r"'models\[2\].normal' must be non-zero vectors",
        ),
    ],
)
def test_impossible_value_named_with_its_range(
    tmp_path: Path, old: str, new: str, message: str
) -> None:
    path = _variant(tmp_path, old, new)
    with pytest.raises(ConfigError, match=message) as err:
        load_cell(path)
    assert str(err.value).startswith(f"{path}: field '")


@pytest.mark.parametrize(
    ("old", "new"),
    [
        # The bounds themselves are allowed: the smallest ITP and PC latency, the largest ITP.
        ("interpolation_period_s = 0.008", "interpolation_period_s = 0.001"),
        ("interpolation_period_s = 0.008", "interpolation_period_s = 0.032"),
        ("pc_latency_s = 0.004", "pc_latency_s = 0.0001"),
        # An integer may be written for a number; an error magnitude of 0 turns it off.
        ("rate_hz = 29.0", "rate_hz = 29"),
        ("joint_origin_mm = 0.10", "joint_origin_mm = 0"),
    ],
)
def test_possible_values_load(tmp_path: Path, old: str, new: str) -> None:
    load_cell(_variant(tmp_path, old, new))


# ---- Every number of the shipped files, mutated in turn to values no cell can have ----------

# Impossible in any field: a number no physical quantity of a cell reaches, NaN and the
# infinities, a string and a boolean.
ALWAYS: tuple[object, ...] = (1e300, -1e300, math.nan, math.inf, -math.inf, "x", True)
# Per field, what is impossible besides (a list index is written [], a preset's name *). Zero
# and negatives where the quantity cannot be; magnitudes orders beyond any cell; a float or a
# wrong number for an integer. Pairs that are only wrong together (per-ITP above per-path,
# a signal equal to its pair, a hole deeper than the cube) are tested above.
ANGLE_DEG = (1000.0, -1000.0)  # beyond two turns
POSITION_MM = (1e5, -1e5)  # 100 m
ERROR_MM, ERROR_DEG = (-0.01, 100.0), (-0.01, 45.0)  # σ of an arm's or a frame's errors
NOISE_MM = (-0.01, 10.0)  # σ of a CMM's noise
SIGNAL = (0, -1, 1025, 101.0, 101.5)
SEED = (-1, 7.0, 1.5)
IMPOSSIBLE: dict[str, tuple[object, ...]] = {
    "robot.repeatability_mm": (0.0, -0.02, 5.0),
    "robot.home_joints_deg[]": ANGLE_DEG,
    "robot.payload_kg": (0.0, -1.0, 1e5),
    "robot.payload_com_mm[]": POSITION_MM,
    "robot.errors.seed": SEED,
    "robot.errors.joint_origin_mm": ERROR_MM,
    "robot.errors.joint_axis_deg": ERROR_DEG,
    "robot.errors.joint_offset_deg": ERROR_DEG,
    "robot.errors.compliance_rad_per_Nm[]": (-1e-6, 0.1),
    "robot.errors.transmission_error_arcmin[]": (-1.0, 600.0),
    "robot.errors.tool_frame_mm": ERROR_MM,
    "robot.errors.tool_frame_deg": ERROR_DEG,
    "robot.errors.user_frame_mm": ERROR_MM,
    "robot.errors.user_frame_deg": ERROR_DEG,
    "controller.interpolation_period_s": (0.0, -0.008, 1e-5, 0.5),
    "controller.linear_speed_mm_s": (0.0, -2000.0, 1e6),
    "controller.linear_accel_mm_s2": (0.0, -4000.0, 1e7),
    "controller.rotation_speed_deg_s": (0.0, -360.0, 1e6),
    "controller.rotation_accel_deg_s2": (0.0, -720.0, 1e7),
    "controller.servo_time_constant_s": (0.0, -0.03, 100.0),
    "controller.inpos_tolerance_deg": (0.0, -0.0005, 10.0),
    "controller.settle_time_s": (-0.04, 1000.0),
    "controller.pc_latency_s": (0.0, -0.004, 1e-300, 3600.0),
    "controller.pc_heartbeat_timeout_s": (0.0, -3.0, 0.01, 3600.0),
    "controller.max_joint_speed_fraction": (0.0, -0.5, 1.5),
    "controller.dpm.max_offset_per_path_mm": (0.0, -50.0, 1e5),
    "controller.dpm.max_offset_per_path_deg": (0.0, -10.0, 720.0),
    "controller.dpm.max_offset_per_itp_mm": (0.0, -0.35, 100.0),
    "controller.dpm.max_offset_per_itp_deg": (0.0, -0.03, 360.0),
    "controller.io.di_start": SIGNAL,
    "controller.io.di_finish": SIGNAL,
    "controller.io.do_ready": SIGNAL,
    "controller.io.do_done": SIGNAL,
    "controller.io.di_heartbeat": SIGNAL,
    "user_frame.xyz_mm[]": POSITION_MM,
    "user_frame.wpr_deg[]": ANGLE_DEG,
    "tool.xyz_mm[]": POSITION_MM,
    "tool.wpr_deg[]": ANGLE_DEG,
    "tool.pin_diameter_mm": (0.0, -10.0, 1e4),
    "tool.pin_length_mm": (0.0, -60.0, 1e5),
    "models[].targets_mm[][]": POSITION_MM,
    "models[].normal[]": (),
    "models[].normals[][]": (),
    "workpiece.xyz_mm[]": POSITION_MM,
    "workpiece.wpr_deg[]": ANGLE_DEG,
    "workpiece.size_mm": (0.0, -100.0, 1e5),
    "workpiece.hole_xyz_mm[]": POSITION_MM,
    "workpiece.hole_diameter_mm": (0.0, -10.0, 1e4),
    "workpiece.hole_depth_mm": (0.0, -40.0, 1e5),
    "tracker.position_mm[]": POSITION_MM,
    "tracker.look_at_mm[]": POSITION_MM,
    "tracker.rate_hz": (0.0, -29.0, 1e5),
    "tracker.latency_s": (0.0, -0.03, 1e-300, 3600.0),
    "tracker.camera_baseline_mm": (0.0, -900.0, 1e5),
    "tracker.range_mm[]": (0.0, -1700.0, 1e6),
    "tracker.half_angle_x_deg": (0.0, -28.0, 90.0, 180.0),
    "tracker.half_angle_y_deg": (0.0, -24.0, 90.0, 180.0),
    "tracker.max_incidence_deg": (0.0, -60.0, 91.0),
    "tracker.noise.reference_distance_mm": (0.0, -2000.0, 1e6),
    "tracker.noise.sigma_lateral_mm[]": NOISE_MM,
    "tracker.noise.sigma_depth_mm": NOISE_MM,
    "tracker.noise.drift_sigma_mm[]": NOISE_MM,
    "tracker.noise.drift_time_constant_s": (0.0, -0.5),
    "tracker.noise.systematic_mm": NOISE_MM,
    "tracker.noise.systematic_wavelength_mm": (0.0, -1500.0),
    "tracker.noise.seed": SEED,
    "dpc.*.filter_length": (0, -10, 10.0, 1.5, 100_000),
    "dpc.*.kp[]": (-0.8, 2.0),
    "dpc.*.ki[]": (-1.0,),
    "dpc.*.kd[]": (-1.0,),
    "dpc.*.kp_pr[]": (-1.0, 2.0),
    "dpc.*.dwell_s": (-1.0,),
    "dpc.*.pr_speed_mm_s": (0.0, -20.0, 1e5),
    "dpc.*.pr_settle_s": (-0.5,),
    "dpc.*.frame_sigma_mm[]": (0.0, -0.03, 10.0),
    "dpc.*.frame_sigma_deg[]": (0.0, -0.01, 45.0),
    "dpc.*.lever_mm": (0.0, -700.0, 1e6),
}

Leaf = tuple[str | int, ...]


def _numeric_leaves(node: object, at: Leaf = ()) -> list[Leaf]:
    """The path of every number (not a boolean) in a parsed TOML document."""
    if isinstance(node, dict):
        return [leaf for k, v in node.items() for leaf in _numeric_leaves(v, (*at, k))]
    if isinstance(node, list):
        return [leaf for i, v in enumerate(node) for leaf in _numeric_leaves(v, (*at, i))]
    return [at] if isinstance(node, int | float) and not isinstance(node, bool) else []


def _field_name(leaf: Leaf) -> str:
    """The field as an error must name it: ``models[0].targets_mm[3][1]``."""
    name = ""
    for part in leaf:
        name += f"[{part}]" if isinstance(part, int) else f".{part}" if name else part
    return name


def _field_kind(leaf: Leaf) -> str:
    """The key of IMPOSSIBLE: indices as [], a preset's name as *."""
    parts = ["*" if leaf[0] == "dpc" and i == 1 else p for i, p in enumerate(leaf)]
    return _field_name(tuple(-1 if isinstance(p, int) else p for p in parts)).replace("-1", "")


def _set(data: dict, leaf: Leaf, value: object) -> object:
    """Set the leaf to value; return what it held."""
    node: Any = data
    for part in leaf[:-1]:
        node = node[part]
    old, node[leaf[-1]] = node[leaf[-1]], value
    return old


def _shown(value: object) -> tuple[str, ...]:
    """How an error message may show the value (a number read as a float, or as written)."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        return (repr(value), repr(float(value)))
    return (repr(value),)


@pytest.mark.parametrize("cell", ["lrmate200ic", "m20ia"])
def test_every_impossible_value_is_refused_with_its_field(cell: str) -> None:
    path = ROBOTS_DIR / f"{cell}.toml"
    data = tomllib.loads(path.read_text())
    parse_cell(data, path)  # the file as shipped loads
    leaves = _numeric_leaves(data)
    assert {_field_kind(leaf) for leaf in leaves} == set(IMPOSSIBLE)  # every number classified
    loaded, misnamed, tried = [], [], 0
    for leaf in leaves:
        name = _field_name(leaf)
        for value in ALWAYS + IMPOSSIBLE[_field_kind(leaf)]:
            tried += 1
            original = _set(data, leaf, value)
            try:
                parse_cell(data, path)
                loaded.append((name, value))
            except ConfigError as exc:
                msg = str(exc)
                if not (
                    msg.startswith(f"{path}: field '{name}' ")
                    and "allowed" in msg
                    and any(s in msg for s in _shown(value))
                ):
                    misnamed.append((name, value, msg))
            finally:
                _set(data, leaf, original)
    assert tried > 2000
    assert loaded == []
    assert misnamed == []
    parse_cell(data, path)  # restored
