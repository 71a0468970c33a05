"""Repeatability tests on the simulated cell against what the simulation knows: a robot that
repeats perfectly reads zero, the paper's test reads the cell's repeatability, and the ISO
test's accuracy is the arm's true error at the five poses."""

from __future__ import annotations

import threading
from dataclasses import replace

import numpy as np
import pytest

from engine.cell.description import CellSpec
from engine.geometry import invert_transform
from engine.metrology import ISO_CYCLE_ORDER
from engine.sim.cell import SimCell
from engine.sim.links import SimRobotLink
from engine.sim.options import SimOptions
from engine.sim.repeatability import iso_cube, iso_test, paper_test


def test_a_robot_that_repeats_perfectly_reads_zero(lrmate_spec: CellSpec) -> None:
    cell = SimCell(replace(lrmate_spec, repeatability=0.0), seed=0)
    test = paper_test(cell, visits=5)
    assert test.readings.shape == (5, 3)
    assert np.abs(test.readings).max() < 1e-6  # the FINE stop's in-position band only


@pytest.mark.parametrize("robot", ["lrmate200ic", "m20ia"])
def test_the_paper_test_reads_the_cells_repeatability(robot: str) -> None:
    """30 visits: RP by equations 1–4 within 25 % of the datasheet figure the stops are drawn
    from (RP of 30 draws scatters by about 10 %), and the result is the equations applied to
    the readings."""
    cell = SimCell(robot, seed=0)
    test = paper_test(cell)
    assert test.result.n == 30
    assert test.result.rp == pytest.approx(cell.spec.repeatability, rel=0.25)
    L = np.linalg.norm(test.readings, axis=1)  # equations 1-4 by hand
    assert test.result.rp == pytest.approx(L.mean() + 3 * L.std(ddof=1), rel=1e-12)


def test_stopping_keeps_the_visits_made() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    stop = threading.Event()

    def progress(k: int, n: int) -> None:
        if k == 4:
            stop.set()

    assert paper_test(cell, progress=progress, stop=stop).result.n == 4


def test_the_iso_cube_is_centred_where_the_robot_stands_and_reachable() -> None:
    """P1 where the robot stands; P2…P5 on one plane through it, in opposite pairs, each
    0.1 of the diagonal (√3 side) from a corner, i.e. 0.8 of the way from the centre to it;
    all five reachable from above, with the tool's orientation kept."""
    cell = SimCell("lrmate200ic", seed=0)
    link = SimRobotLink(cell)
    here = link.read_pose()
    T_U_cube, side, poses = iso_cube(cell)
    assert 0.1 <= side <= 0.4
    np.testing.assert_allclose(T_U_cube[:3, :3], np.eye(3))  # edges along U's axes
    np.testing.assert_allclose(poses[0], here, atol=1e-12)
    p = poses[:, :3, 3] - here[:3, 3]
    np.testing.assert_allclose(p[1] + p[3], 0.0, atol=1e-12)
    np.testing.assert_allclose(p[2] + p[4], 0.0, atol=1e-12)
    n = np.cross(p[1], p[2])
    assert np.abs(p[1:] @ n).max() < 1e-12  # coplanar
    np.testing.assert_allclose(np.linalg.norm(p[1:], axis=1), 0.8 * np.sqrt(3) / 2 * side)
    for T in poses:
        np.testing.assert_allclose(T[:3, :3], here[:3, :3], atol=1e-12)
        assert link.check_reach(T) is None


def test_iso_accuracy_is_the_arms_true_error_and_repeatability_vanishes(
    lrmate_spec: CellSpec,
) -> None:
    """No stop scatter, no tracker noise: RP is zero and AP is where the true tool stands
    against the commanded pose (the truth, taken at the last cycle)."""
    spec = SimOptions(noise_scale=0.0).apply(replace(lrmate_spec, repeatability=0.0))
    cell = SimCell(spec, seed=0)
    test = iso_test(cell, cycles=3)
    for p in test.poses:
        assert p.rp_l < 1e-6
    ctl = cell.controller
    T_U_B = invert_transform(ctl.uframes[ctl.uframe])
    last = ISO_CYCLE_ORDER[-1]  # the robot stands at the last pose of the cycle
    true = T_U_B @ cell.true_tool_pose()
    ap = np.linalg.norm(true[:3, 3] - test.commanded[last][:3, 3])
    assert test.poses[last].ap_p == pytest.approx(ap, abs=1e-6)
    assert ap > 0.1e-3  # the uncalibrated arm, its frames as taught: tenths of a millimetre
