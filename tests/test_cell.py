"""The simulated cell: seeded reproducibility, ground truth, moving the workpiece, pacing."""

from __future__ import annotations

import numpy as np
import pytest

from engine.errors import GeometryError, SimError
from engine.geometry import pose_from_xyzwpr_mmdeg
from engine.sim.cell import SimCell
from engine.sim.clock import SimClock
from engine.sim.links import SimTrackerStream


def _poses(seed: int, n: int = 5) -> np.ndarray:
    cell = SimCell("lrmate200ic", seed=seed)
    stream = SimTrackerStream(cell)
    return np.array([stream.next_frame().pose("tool") for _ in range(n)])


def test_same_seed_same_run() -> None:
    np.testing.assert_array_equal(_poses(4), _poses(4))
    assert np.abs(_poses(4) - _poses(5)).max() > 1e-7


def test_controller_frames_differ_from_truth() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    ctl = cell.controller
    # The controller's tool and user frames are taught with errors: neither equals the truth.
    assert np.linalg.norm(ctl.utools[1][:3, 3] - cell.T_F_T_true[:3, 3]) > 1e-6
    assert np.linalg.norm(ctl.uframes[1][:3, 3] - cell.T_B_U_true[:3, 3]) > 1e-6
    believed = ctl.uframes[1] @ ctl.current_pose()
    # ... and where it believes the tool is differs from where it is by the order of a mm.
    gap = np.linalg.norm(believed[:3, 3] - cell.true_tool_pose()[:3, 3])
    assert 0.05e-3 < gap < 3e-3


def test_tracker_sees_the_true_tool() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    frame = SimTrackerStream(cell).next_frame()
    T_C_T = frame.pose("tool")
    truth = cell.tracker.T_C_B @ cell.true_tool_pose()
    assert np.linalg.norm(T_C_T[:3, 3] - truth[:3, 3]) < 0.3e-3  # noise, not model error


def test_moving_the_workpiece() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    stream = SimTrackerStream(cell)
    before = stream.next_frame().pose("workpiece")
    cell.move_workpiece(cell.T_B_W @ pose_from_xyzwpr_mmdeg([20, -10, 0, 0, 0, 15]))
    stream.next_frame()  # exposed before the move
    after = stream.next_frame().pose("workpiece")
    assert np.linalg.norm(after[:3, 3] - before[:3, 3]) == pytest.approx(
        np.hypot(20, 10) * 1e-3, abs=0.2e-3
    )
    with pytest.raises(GeometryError, match="finite"):
        cell.move_workpiece(np.full((4, 4), np.nan))
    with pytest.raises(GeometryError, match="orthonormal"):
        cell.move_workpiece(np.diag([1.0, 1.0, -1.0, 1.0]))


def test_trical_reads_the_truth() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    cell.trical_zero()
    ctl = cell.controller
    ctl.move_linear(ctl.current_pose() @ pose_from_xyzwpr_mmdeg([0, 0, -2, 0, 0, 0]), 0.05)
    cell.advance(1.0)
    reading = cell.trical_read()
    # 2 mm along the tool's -z (World +z when the tool points down), within the arm's errors.
    assert np.linalg.norm(reading) == pytest.approx(2e-3, rel=0.02)


def test_realtime_pacing_same_results() -> None:
    class Wall:
        t = 0.0
        slept = 0.0

        def __call__(self) -> float:
            return self.t

        def sleep(self, dt: float) -> None:
            self.slept += dt
            self.t += dt

    wall = Wall()
    paced = SimCell("lrmate200ic", seed=2)
    paced.clock = SimClock(realtime=True, wall=wall, sleep=wall.sleep)
    free = SimCell("lrmate200ic", seed=2)
    paced.advance_to(0.5)
    free.advance_to(0.5)
    assert wall.slept == pytest.approx(0.5, abs=0.01)
    np.testing.assert_array_equal(paced.frames[-1].pose("tool"), free.frames[-1].pose("tool"))


def test_bad_times_refused() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    for t in (float("nan"), float("inf")):
        with pytest.raises(SimError, match="finite"):
            cell.advance_to(t)
    assert cell.now == 0.0


@pytest.mark.parametrize("seed", [-1, 1.5, float("nan"), True])
def test_seeds_must_be_non_negative_integers(seed: object) -> None:
    with pytest.raises(SimError, match="seed"):
        SimCell("lrmate200ic", seed=seed)  # type: ignore[arg-type]
