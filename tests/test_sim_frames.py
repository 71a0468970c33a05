"""The hand probe and the frames defined with it on the simulated cell: probed points carry the
tracker's noise only, three-point frames match the truth, pivoting finds the controller's TCP."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from engine.cell.description import CellSpec
from engine.errors import TrackerError
from engine.geometry import invert_transform, make_transform, tre_factor, xyzwpr_from_pose
from engine.sim.cell import SimCell
from engine.sim.frames import (
    EDGE_FRACTION,
    PIVOT_ANGLE,
    USER_FRAME_ARM,
    pivot_tcp,
    probe_user_frame,
    probe_workpiece_321,
    probe_workpiece_frame,
)
from engine.sim.links import SimRobotLink, SimTrackerStream
from engine.sim.options import SimOptions
from engine.sim.probe import SimProbe, probe_body

MM, DEG = 1e-3, math.pi / 180


def _noise_free(spec: CellSpec) -> SimCell:
    return SimCell(SimOptions(noise_scale=0).apply(spec), seed=0)


def _in_C(cell: SimCell, p_B: np.ndarray) -> np.ndarray:
    T = cell.tracker.T_C_B
    return T[:3, :3] @ p_B + T[:3, 3]


# -- the probe ------------------------------------------------------------------------


@pytest.mark.parametrize("frames", [0, 1001, True, 2.0])
def test_probe_frames_must_be_a_count(lrmate_spec: CellSpec, frames: object) -> None:
    """A probe averages 1 to 1000 frames; anything else raises TrackerError."""
    cell = SimCell(lrmate_spec, seed=0)
    with pytest.raises(TrackerError, match="probe frames"):
        SimProbe(cell, frames=frames)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "p_B",
    [
        [2.3, 0.4, 1.2],  # at the tracker itself: depth 0
        [-3.0, 0.4, 1.2],  # beyond the far range limit
        [0.45, 3.0, -0.06],  # far outside the field of view
    ],
)
def test_point_outside_the_volume_raises(lrmate_spec: CellSpec, p_B: list[float]) -> None:
    """Probing a point outside the measuring volume raises TrackerError; no time passes."""
    cell = SimCell(lrmate_spec, seed=0)
    t0 = cell.now
    with pytest.raises(TrackerError, match="outside the tracker's volume"):
        SimProbe(cell).measure(p_B)
    assert cell.now == t0


def test_noise_free_probe_measures_the_point_exactly(lrmate_spec: CellSpec) -> None:
    """Without noise a probed point is the true point in C; probing takes its frames' time."""
    cell = _noise_free(lrmate_spec)
    p_B = cell.T_B_W[:3, 3] + np.array([0.01, 0.02, 0.0])
    t0 = cell.now
    measured = SimProbe(cell, frames=7).measure(p_B)
    np.testing.assert_allclose(measured, _in_C(cell, p_B), atol=1e-12)
    assert cell.now == pytest.approx(t0 + 7 * cell.tracker.period, abs=1e-12)


def test_probe_tip_scatter_follows_fitzpatricks_tre(lrmate_spec: CellSpec) -> None:
    """With isotropic white noise only, one frame's tip scatters as the target registration
    error of the probe's body predicts (Fitzpatrick, West & Maurer 1998): RMS = σ·√(3/N) ·
    tre_factor(tip), the stylus a lever on the body's rotation; and it is unbiased."""
    p_B = lrmate_spec.workpiece.T_B_W[:3, 3]
    sigma = 0.02e-3  # [m] per axis, at the point's range
    depth = float(_in_C(SimCell(lrmate_spec, seed=0), p_B)[2])
    noise = dataclasses.replace(
        lrmate_spec.tracker.noise,
        reference_distance=depth,
        sigma_lateral=np.array([sigma, sigma]),
        sigma_depth=sigma,
        drift_sigma=np.zeros(3),
        systematic=0.0,
    )
    spec = dataclasses.replace(
        lrmate_spec, tracker=dataclasses.replace(lrmate_spec.tracker, noise=noise)
    )
    errors = []
    for seed in range(150):
        cell = SimCell(spec, seed=seed)
        errors.append(SimProbe(cell, frames=1).measure(p_B) - _in_C(cell, p_B))
    e = np.array(errors)
    body = probe_body()
    expected = sigma * math.sqrt(3 / len(body)) * tre_factor(body, np.zeros(3))
    rms = math.sqrt(float((e**2).sum(axis=1).mean()))
    # 150 draws know the RMS to about 3 %; the targets lie within ±6 % of the point's range,
    # where the noise scales with it.
    assert rms == pytest.approx(expected, rel=0.1)
    assert np.all(np.abs(e.mean(axis=0)) < 3 * e.std(axis=0, ddof=1) / math.sqrt(len(e)))


# -- three-point frames -----------------------------------------------------------------


def test_noise_free_user_frame_is_the_true_one(lrmate_spec: CellSpec) -> None:
    """Without noise the user frame probed at its three marks is the true user frame: zero
    deviation and squareness, the marks 0.2 m along its x and y."""
    cell = _noise_free(lrmate_spec)
    result = probe_user_frame(cell, SimProbe(cell))
    T_B_U = cell.T_B_U_true
    assert result.name == "user" and result.reference == "the true user frame"
    np.testing.assert_allclose(result.T_C_X, cell.tracker.T_C_B @ T_B_U, atol=1e-9)
    assert np.all(np.abs(result.deviation) < 1e-9)
    assert result.squareness < 1e-9
    marks_B = [
        T_B_U[:3, 3],
        T_B_U[:3, 3] + USER_FRAME_ARM * T_B_U[:3, 0],
        T_B_U[:3, 3] + USER_FRAME_ARM * T_B_U[:3, 1],
    ]
    np.testing.assert_allclose(result.points_C, [_in_C(cell, p) for p in marks_B], atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_probed_user_frame_is_within_the_trackers_errors(lrmate_spec: CellSpec, seed: int) -> None:
    """With the tracker's noise the probed user frame deviates by hundredths of a millimetre:
    each point is good to about 0.03 mm (1 sigma), over a 0.2 m arm about 0.01 deg."""
    cell = SimCell(lrmate_spec, seed=seed)
    result = probe_user_frame(cell, SimProbe(cell))
    expected = xyzwpr_from_pose(
        invert_transform(cell.tracker.T_C_B @ cell.T_B_U_true) @ result.T_C_X
    )
    np.testing.assert_allclose(result.deviation, expected, atol=1e-12)
    assert np.all(np.abs(result.deviation[:3]) < 0.12 * MM)
    assert np.all(np.abs(result.deviation[3:]) < 0.05 * DEG)
    assert result.squareness < 0.05 * DEG


@pytest.mark.parametrize(
    "move", [np.eye(4), make_transform(np.eye(3), np.array([0.02, -0.01, 0.0]))]
)
def test_noise_free_workpiece_frame_is_the_cube(lrmate_spec: CellSpec, move: np.ndarray) -> None:
    """Without noise the workpiece frame probed at the cube's corner and edges is the cube's
    frame (wherever it stands) and agrees with its targets."""
    cell = _noise_free(lrmate_spec)
    cell.move_workpiece(cell.T_B_W @ move)
    result = probe_workpiece_frame(cell, SimProbe(cell), SimTrackerStream(cell))
    np.testing.assert_allclose(result.T_C_X, cell.tracker.T_C_B @ cell.T_B_W, atol=1e-9)
    assert np.all(np.abs(result.deviation) < 1e-9) and result.squareness < 1e-9
    edge = EDGE_FRACTION * lrmate_spec.workpiece.size
    np.testing.assert_allclose(
        result.points_C[1], _in_C(cell, cell.T_B_W[:3, 3] + edge * cell.T_B_W[:3, 0]), atol=1e-12
    )


@pytest.mark.parametrize("seed", [0, 1])
def test_probed_workpiece_frame_agrees_with_its_targets(lrmate_spec: CellSpec, seed: int) -> None:
    """With noise the probed cube frame and its targets' pose agree within the probing's
    errors (an 80 mm arm: some hundredths of a degree)."""
    cell = SimCell(lrmate_spec, seed=seed)
    result = probe_workpiece_frame(cell, SimProbe(cell), SimTrackerStream(cell))
    assert np.all(np.abs(result.deviation[:3]) < 0.15 * MM)
    assert np.all(np.abs(result.deviation[3:]) < 0.1 * DEG)
    assert result.squareness < 0.1 * DEG


def test_noise_free_321_is_the_cube_and_its_faces_are_flat(lrmate_spec: CellSpec) -> None:
    cell = _noise_free(lrmate_spec)
    cell.move_workpiece(cell.T_B_W @ make_transform(np.eye(3), np.array([0.01, 0.02, 0.0])))
    result = probe_workpiece_321(cell, SimProbe(cell), SimTrackerStream(cell))
    np.testing.assert_allclose(result.T_C_X, cell.tracker.T_C_B @ cell.T_B_W, atol=1e-9)
    assert result.method == "3-2-1" and result.points_C.shape == (8, 3)
    assert max(result.residuals.values()) < 1e-9 and result.squareness < 1e-9


@pytest.mark.parametrize("seed", [0, 1])
def test_321_on_the_cube_agrees_with_its_targets(lrmate_spec: CellSpec, seed: int) -> None:
    """With noise: within the probing's errors (60 mm between the plane's points: a tenth of
    a degree, carried 70 mm to the corner where the origin is: 0.1-0.2 mm), the faces'
    residuals of the order of the probe's noise (0.01-0.05 mm)."""
    cell = SimCell(lrmate_spec, seed=seed)
    result = probe_workpiece_321(cell, SimProbe(cell), SimTrackerStream(cell))
    assert np.all(np.abs(result.deviation[:3]) < 0.25 * MM)
    assert np.all(np.abs(result.deviation[3:]) < 0.15 * DEG)
    assert 0 < result.residuals["line_rms"] < 0.08 * MM
    assert result.residuals["plane_rms"] < 0.08 * MM


# -- pivoting -------------------------------------------------------------------------


def _ideal(spec: CellSpec) -> CellSpec:
    """No tracker noise, no robot errors, no stop scatter: the controller's motion is exact."""
    return dataclasses.replace(
        SimOptions(noise_scale=0, error_scale=0).apply(spec), repeatability=0.0
    )


def test_pivot_finds_a_known_tool_frame_error(lrmate_spec: CellSpec) -> None:
    """On an ideal cell whose controller holds the TCP 1, -2, 0.5 mm off the true one (in T),
    pivoting finds that point in T; the largest rotation is the ±8° tilts' 16°."""
    cell = SimCell(_ideal(lrmate_spec), seed=0)
    d = np.array([1.0, -2.0, 0.5]) * MM
    cell.controller.set_tool_frame(1, cell.T_F_T_true @ make_transform(np.eye(3), d))
    link, stream = SimRobotLink(cell), SimTrackerStream(cell)
    T0 = link.read_pose()
    fit = pivot_tcp(link, stream)
    np.testing.assert_allclose(fit.tcp_T, d, atol=1e-6)
    assert fit.rms_residual < 1e-6
    assert fit.poses == 5
    assert fit.max_rotation == pytest.approx(2 * PIVOT_ANGLE, abs=0.01 * DEG)
    np.testing.assert_allclose(link.read_pose(), T0, atol=1e-5)  # back where it started


def test_pivot_on_an_exact_tool_frame_finds_the_origin(lrmate_spec: CellSpec) -> None:
    """On an ideal cell the controller's TCP is the true one: the point found is T's origin."""
    cell = SimCell(_ideal(lrmate_spec), seed=1)
    fit = pivot_tcp(SimRobotLink(cell), SimTrackerStream(cell))
    assert np.linalg.norm(fit.tcp_T) < 1e-6 and fit.rms_residual < 1e-6


@pytest.mark.parametrize("seed", [0, 1])
def test_pivot_on_the_cell_finds_the_controllers_tool_frame_error(
    lrmate_spec: CellSpec, seed: int
) -> None:
    """On the cell as its file describes it the point found is the controller's TCP seen in
    the true tool frame T, to the tracker's noise and the arm's kinematic errors (0.3 mm);
    the robot returns to its start."""
    cell = SimCell(lrmate_spec, seed=seed)
    link, stream = SimRobotLink(cell), SimTrackerStream(cell)
    T0 = link.read_pose()
    true0 = cell.true_tool_pose()
    fit = pivot_tcp(link, stream)
    tcp_ctl_F = np.append(cell.controller.utools[1][:3, 3], 1.0)
    truth = (invert_transform(cell.T_F_T_true) @ tcp_ctl_F)[:3]
    assert np.linalg.norm(truth) > 0.1 * MM  # the cell's tool frame error is real
    assert np.linalg.norm(fit.tcp_T - truth) < 0.3 * MM
    assert fit.rms_residual < 0.1 * MM
    np.testing.assert_allclose(link.read_pose()[:3, 3], T0[:3, 3], atol=0.01 * MM)
    np.testing.assert_allclose(link.read_pose()[:3, :3], T0[:3, :3], atol=1e-5)
    np.testing.assert_allclose(cell.true_tool_pose()[:3, 3], true0[:3, 3], atol=0.05 * MM)


def test_a_face_turned_away_from_the_tracker_cannot_be_probed(lrmate_spec: CellSpec) -> None:
    """The cube's face x = 0 looks away from the tracker: the probe, which must be seen,
    cannot touch it from outside the part."""
    cell = SimCell(lrmate_spec, seed=0)
    s = lrmate_spec.workpiece.size
    T = cell.T_B_W
    p_B = T[:3, :3] @ np.array([0.0, s / 2, -s / 2]) + T[:3, 3]
    with pytest.raises(TrackerError, match="faces away from the tracker"):
        SimProbe(cell).measure(p_B, "back face", normal_B=-T[:3, 0])
