"""The paper's task: the pin over the hole, and whether it fits, by hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest

from engine.geometry import make_transform, rot_y
from engine.sim.cell import SimCell
from engine.sim.links import SimRobotLink
from engine.sim.task import JOG_ACCURACY, hole_approach_pose, insertion_fit, jog_to_hole


@pytest.fixture(scope="module")
def over_hole() -> SimCell:
    cell = SimCell("lrmate200ic", seed=0)
    assert jog_to_hole(cell, SimRobotLink(cell)) < JOG_ACCURACY
    return cell


def _with_tool_at(cell: SimCell, T_B_T: np.ndarray) -> SimCell:
    """The cell, its true tool pose replaced (to test the fit geometry alone)."""
    cell.true_tool_pose = lambda: T_B_T  # type: ignore[method-assign]
    return cell


def test_aligned_pin_fits(over_hole: SimCell) -> None:
    cell = _with_tool_at(SimCell("lrmate200ic", seed=0), hole_approach_pose(over_hole))
    fit = insertion_fit(cell)
    assert fit.fits and fit.max_offset < 1e-9 and fit.clearance == pytest.approx(50e-6)


@pytest.mark.parametrize(("offset", "fits"), [(30e-6, True), (49e-6, True), (51e-6, False)])
def test_lateral_offset_against_the_clearance(
    over_hole: SimCell, offset: float, fits: bool
) -> None:
    T = hole_approach_pose(over_hole) @ make_transform(np.eye(3), [offset, 0.0, 0.0])
    fit = insertion_fit(_with_tool_at(SimCell("lrmate200ic", seed=0), T))
    assert fit.fits is fits
    assert fit.max_offset == pytest.approx(offset, rel=1e-6)


def test_tilt_opens_the_offset_over_the_depth(over_hole: SimCell) -> None:
    # Tilted by 0.05° about its tip, 5 mm above the mouth: 40 mm deep, the axis has moved
    # sideways by (40 + 5) mm × tan(0.05°) = 0.039 mm at the bottom and 5 mm × … at the mouth.
    angle = np.radians(0.05)
    T = hole_approach_pose(over_hole) @ make_transform(rot_y(angle), np.zeros(3))
    fit = insertion_fit(_with_tool_at(SimCell("lrmate200ic", seed=0), T))
    assert fit.tilt == pytest.approx(angle, rel=1e-6)
    assert fit.max_offset == pytest.approx(45e-3 * np.tan(angle), rel=1e-3)
    assert fit.fits
    T = hole_approach_pose(over_hole) @ make_transform(rot_y(2 * angle), np.zeros(3))
    assert not insertion_fit(_with_tool_at(SimCell("lrmate200ic", seed=0), T)).fits


def test_a_pin_that_would_not_fit_is_not_driven_in() -> None:
    from engine.sim.task import insert_and_extract

    cell = SimCell("lrmate200ic", seed=0)
    link = SimRobotLink(cell)
    jog_to_hole(cell, link)
    link.write_pr(9, link.read_pose() @ make_transform(np.eye(3), [0.2e-3, 0.0, 0.0]))
    link.move_pr(9, 0.01)
    while not link.motion_done():
        pass
    before = link.read_pose()
    fit = insert_and_extract(cell, link)
    assert not fit.fits
    np.testing.assert_allclose(link.read_pose(), before, atol=5e-6)  # not 45 mm down
