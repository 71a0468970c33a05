"""Programs of taught poses, and the paper's cube test: the desired pose follows the cube."""

from __future__ import annotations

import numpy as np
import pytest

from engine.dpc.cycles import CellFacts
from engine.dpc.error import TaughtPose, teach
from engine.dpc.loop import move_pr_and_wait
from engine.dpc.program import check_program, run_program
from engine.dpc.settings import preset
from engine.errors import InputError
from engine.geometry import pose_from_xyzwpr_mmdeg
from engine.sim.cell import SimCell
from engine.sim.experiment import run_cube_test
from engine.sim.links import SimRobotLink, SimTrackerStream


def test_untaught_programs_refused() -> None:
    with pytest.raises(InputError, match="empty"):
        check_program([])
    with pytest.raises(InputError, match="pose 0 was taught without the robot's position"):
        check_program([TaughtPose(np.eye(4), 30)])


def test_desired_pose_follows_the_cube() -> None:
    moves = [[0, 0, 0, 0, 0, 0], [20, -15, 0, 0, 0, 5]]
    result = run_cube_test("lrmate200ic", moves, seed=2)
    first, moved = result["rows"]
    assert first["converged"] and moved["converged"]
    # The cube moved by 20, -15 mm and turned 5° about its corner, so the hole at (50, 50) mm
    # from the corner moved by (20, -15) + R(5°)(50, 50) - (50, 50): the first estimate after
    # the move shows it (in the user frame, parallel to the cube's here).
    c, s_ = np.cos(np.radians(5)), np.sin(np.radians(5))
    hole = np.array([50.0, 50.0])
    expected = np.array([20.0, -15.0]) + np.array([[c, -s_], [s_, c]]) @ hole - hole
    np.testing.assert_allclose(moved["initial_error"][:2], expected, atol=0.2)
    assert moved["initial_error"][5] == pytest.approx(5.0, abs=0.1)
    assert moved["insertion"] is not None


@pytest.mark.parametrize("algorithm", ["paper", "best"])
def test_a_program_visits_every_pose_in_order(algorithm: str) -> None:
    cell = SimCell("lrmate200ic", seed=3)
    link, stream = SimRobotLink(cell), SimTrackerStream(cell)
    poses = []
    for offset in ([0, 0, 0, 0, 0, 0], [25, 10, -5, 0, 0, 10]):
        move_pr_and_wait(link, stream, 5, link.read_pose() @ pose_from_xyzwpr_mmdeg(offset), 0.1)
        poses.append(teach(stream, link=link))
    settings = preset(cell.spec, algorithm, "dpm")
    visited: list[int] = []
    result = run_program(
        link,
        stream,
        poses,
        (cell.tracker.T_C_B @ cell.T_B_U_true)[:3, :3],
        settings,
        CellFacts.of(cell.spec, algorithm),
        at_pose=lambda i, r: visited.append(i),
    )
    assert visited == [0, 1] and result.converged
    assert result.cycle_time > sum(c.time_to_tolerance or 0.0 for c in result.cycles)
