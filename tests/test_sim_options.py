"""Simulation options: factors on the cell file's noise and errors, latencies; the defaults
leave the cell exactly as its file describes it, bad values are refused naming the field."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from engine.cell.description import CellSpec
from engine.errors import InputError
from engine.sim.cell import SimCell
from engine.sim.options import (
    ERROR_SCALE_MAX,
    NOISE_SCALE_MAX,
    PC_LATENCY_MAX,
    PC_LATENCY_MIN,
    TRACKER_LATENCY_MAX,
    TRACKER_LATENCY_MIN,
    SimOptions,
)

ERROR_FIELDS = (
    "joint_origin",
    "joint_axis",
    "joint_offset",
    "compliance",
    "tool_frame_pos",
    "tool_frame_rot",
    "user_frame_pos",
    "user_frame_rot",
)


def _same(a: object, b: object) -> bool:
    """Equal values, dataclasses compared field by field and arrays element by element."""
    if dataclasses.is_dataclass(a) and dataclasses.is_dataclass(b):
        return type(a) is type(b) and all(
            _same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
        )
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(a, b))
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    return bool(a == b)


def test_defaults_leave_the_spec_itself(lrmate_spec: CellSpec) -> None:
    """Default options (or options equal to them) return the very spec they are given."""
    assert SimOptions().apply(lrmate_spec) is lrmate_spec
    assert SimOptions(noise_scale=1, error_scale=1.0).apply(lrmate_spec) is lrmate_spec


def test_noise_scale_multiplies_every_noise_magnitude(lrmate_spec: CellSpec) -> None:
    """noise_scale 2 doubles the white noise, drift and systematic field; time constants,
    wavelength, seed and everything else stay; the input spec is not changed."""
    before = dataclasses.replace(lrmate_spec.tracker.noise)
    spec = SimOptions(noise_scale=2.0).apply(lrmate_spec)
    new, old = spec.tracker.noise, lrmate_spec.tracker.noise
    np.testing.assert_array_equal(new.sigma_lateral, 2 * old.sigma_lateral)
    assert new.sigma_depth == 2 * old.sigma_depth
    np.testing.assert_array_equal(new.drift_sigma, 2 * old.drift_sigma)
    assert new.systematic == 2 * old.systematic
    assert new.drift_tau == old.drift_tau
    assert new.systematic_wavelength == old.systematic_wavelength
    assert new.reference_distance == old.reference_distance and new.seed == old.seed
    assert _same(spec.errors, lrmate_spec.errors)  # error_scale 1: the same values
    assert spec.tracker.latency == lrmate_spec.tracker.latency
    assert _same(spec.controller, lrmate_spec.controller)
    assert _same(spec.models, lrmate_spec.models) and _same(spec.workpiece, lrmate_spec.workpiece)
    np.testing.assert_array_equal(old.sigma_lateral, before.sigma_lateral)
    assert old.sigma_depth == before.sigma_depth


def test_error_scale_multiplies_every_robot_error(lrmate_spec: CellSpec) -> None:
    """error_scale 3 triples each kinematic, compliance and frame error; the seed stays."""
    spec = SimOptions(error_scale=3.0).apply(lrmate_spec)
    for name in ERROR_FIELDS:
        np.testing.assert_allclose(
            getattr(spec.errors, name), 3 * np.asarray(getattr(lrmate_spec.errors, name))
        )
    assert spec.errors.seed == lrmate_spec.errors.seed
    assert _same(spec.tracker.noise, lrmate_spec.tracker.noise)


def test_error_scale_zero_makes_the_robot_its_nominal_model(lrmate_spec: CellSpec) -> None:
    """With error_scale 0 every error is zero: the controller's frames are the true ones and
    the true tool stands where the controller believes it is."""
    spec = SimOptions(error_scale=0).apply(lrmate_spec)
    for name in ERROR_FIELDS:
        assert not np.any(getattr(spec.errors, name)), name
    cell = SimCell(spec, seed=3)
    ctl = cell.controller
    np.testing.assert_allclose(ctl.utools[1], cell.T_F_T_true, atol=1e-15)
    np.testing.assert_allclose(ctl.uframes[1], cell.T_B_U_true, atol=1e-15)
    np.testing.assert_allclose(
        cell.true_tool_pose(), ctl.uframes[1] @ ctl.current_pose(), atol=1e-12
    )
    # ... whereas the cell file's errors put it a fraction of a millimetre elsewhere.
    real = SimCell(lrmate_spec, seed=3)
    offset = (
        real.true_tool_pose()[:3, 3]
        - (real.controller.uframes[1] @ real.controller.current_pose())[:3, 3]
    )
    assert 1e-5 < np.linalg.norm(offset) < 5e-3


def test_latencies_replace_the_cell_files(lrmate_spec: CellSpec) -> None:
    """Latencies given replace the cell file's; None keeps them."""
    spec = SimOptions(tracker_latency=0.05, pc_latency=0.01).apply(lrmate_spec)
    assert spec.tracker.latency == 0.05 and spec.controller.pc_latency == 0.01
    assert _same(spec.controller.dpm, lrmate_spec.controller.dpm)
    kept = SimOptions(noise_scale=0.5).apply(lrmate_spec)
    assert kept.tracker.latency == lrmate_spec.tracker.latency
    assert kept.controller.pc_latency == lrmate_spec.controller.pc_latency
    assert SimCell(spec, seed=0).spec.tracker.latency == 0.05


@pytest.mark.parametrize(
    ("field", "lo", "hi"),
    [
        ("noise_scale", 0.0, NOISE_SCALE_MAX),
        ("error_scale", 0.0, ERROR_SCALE_MAX),
        ("tracker_latency", TRACKER_LATENCY_MIN, TRACKER_LATENCY_MAX),
        ("pc_latency", PC_LATENCY_MIN, PC_LATENCY_MAX),
    ],
)
def test_range_limits_are_inclusive(field: str, lo: float, hi: float) -> None:
    """The least and the largest value are accepted for every option."""
    assert getattr(SimOptions(**{field: lo}), field) == lo
    assert getattr(SimOptions(**{field: hi}), field) == hi


@pytest.mark.parametrize("field", ["tracker_latency", "pc_latency"])
def test_a_latency_of_zero_is_refused(field: str) -> None:
    """A latency of zero never advances the simulated clock: a wait on the link would hang."""
    with pytest.raises(InputError, match=f"^{field} \\[s\\] = 0.0 out of range"):
        SimOptions(**{field: 0.0})


@pytest.mark.parametrize("field", ["noise_scale", "error_scale", "tracker_latency", "pc_latency"])
@pytest.mark.parametrize("value", [-0.01, 5.01, math.nan, math.inf, True, "1"])
def test_bad_values_raise_naming_the_field(field: str, value: object) -> None:
    """Negative, too large, NaN, infinite, boolean or text values raise InputError naming the
    option."""
    with pytest.raises(InputError, match=f"^{field}"):
        SimOptions(**{field: value})


@pytest.mark.parametrize(("field", "value"), [("tracker_latency", 0.51), ("pc_latency", 0.11)])
def test_latency_limits(field: str, value: float) -> None:
    """Latencies beyond 0.5 s (tracker) and 0.1 s (PC link) are refused."""
    with pytest.raises(InputError, match=f"^{field} \\[s\\]"):
        SimOptions(**{field: value})


@pytest.mark.parametrize("field", ["noise_scale", "error_scale"])
def test_scales_may_not_be_none(field: str) -> None:
    """Only the latencies may be None (keep the cell file's); a scale may not."""
    with pytest.raises(InputError, match=field):
        SimOptions(**{field: None})


def test_options_are_immutable() -> None:
    """Options are frozen: a field cannot be changed after construction."""
    options = SimOptions(noise_scale=2.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        options.noise_scale = 3.0  # type: ignore[misc]
