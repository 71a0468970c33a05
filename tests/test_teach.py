"""Teaching: the tool-to-workpiece relation, averaged, with an honest standard error."""

from __future__ import annotations

import numpy as np
import pytest

from engine.dpc.error import cycle_error, teach
from engine.errors import InputError, TrackerError
from engine.geometry import pose_error, pose_from_xyzwpr_mmdeg
from engine.sim.cell import SimCell
from engine.sim.experiment import workpiece_centroid
from engine.sim.links import SimTrackerStream


def test_two_teachings_agree_within_their_standard_errors() -> None:
    # Independent of the simulation's truth: the same pose taught twice in a row; the
    # difference of the two relations, over their combined standard error, must look like
    # noise of at most unit variance on every axis (the error is a worst-direction bound).
    # Each has its own average of the workpiece's rotation: its error counts (held False).
    z = []
    for seed in range(12):
        cell = SimCell("lrmate200ic", seed=seed)
        stream = SimTrackerStream(cell)
        c = workpiece_centroid(cell.spec)
        a = teach(stream, 100, workpiece_centroid=c)
        b = teach(stream, 100, workpiece_centroid=c)
        T_C_W = cell.tracker.T_C_B @ cell.T_B_W
        d = pose_error(T_C_W @ a.T_W_Tdes, T_C_W @ b.T_W_Tdes, np.eye(3))
        z.append(d / np.hypot(a.sigma(False), b.sigma(False)))
    rms = np.sqrt(np.mean(np.square(z), axis=0))
    assert np.all(rms < 1.3), rms  # 12 samples: a unit RMS reads up to about 1.25
    assert np.all(rms > 0.2), rms  # and the error is not wildly overstated


def test_the_taught_workpiece_rotation_cancels_in_the_desired_pose() -> None:
    # The desired pose from the workpiece's rotation as averaged while teaching (and each
    # frame's centroid) against the one from each frame's own workpiece pose, both with the
    # tool where it truly is: the first leaves the centroid's noise (0.02-0.03 mm), the
    # second adds the workpiece's rotation noise through the 180 mm lever (about 0.1 mm).
    from engine.filters.static_model import StaticModelFilter

    cell = SimCell("lrmate200ic", seed=3)
    stream = SimTrackerStream(cell)
    taught = teach(stream, workpiece_centroid=workpiece_centroid(cell.spec))
    assert taught.workpiece is not None and taught.workpiece_centroid is not None
    assert taught.workpiece.frames == 300
    held = StaticModelFilter(taught.workpiece_centroid, reference=taught.workpiece)
    true = cell.tracker.T_C_B @ cell.true_tool_pose()
    with_held, with_raw = [], []
    for _ in range(60):
        W = stream.next_frame().pose("workpiece")
        assert W is not None
        with_held.append(cycle_error(true, held.update(W), taught, np.eye(3))[:3])
        with_raw.append(cycle_error(true, W, taught, np.eye(3))[:3])
    assert held.holds_reference
    rms_held = np.sqrt(np.mean(np.square(with_held)))
    rms_raw = np.sqrt(np.mean(np.square(with_raw)))
    assert rms_held < 0.4 * rms_raw and rms_held < 0.03e-3, (rms_held, rms_raw)
    # And the standard error it states without the held rotation is the larger one.
    assert np.all(taught.sigma(False) > taught.sigma(True))


def test_a_workpiece_moved_while_teaching_is_refused() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    stream = SimTrackerStream(cell)
    for _ in range(50):
        stream.next_frame()
    T0 = cell.T_B_W.copy()

    class Nudging(SimTrackerStream):
        calls = 0

        def next_frame(self, timeout=None):  # type: ignore[override]
            Nudging.calls += 1
            if Nudging.calls == 60:
                cell.move_workpiece(T0 @ pose_from_xyzwpr_mmdeg([2, 0, 0, 0, 0, 1]))
            return super().next_frame(timeout)

    with pytest.raises(TrackerError, match="moved while teaching"):
        teach(Nudging(cell), workpiece_centroid=workpiece_centroid(cell.spec))


@pytest.mark.parametrize("frames", [0, -1, 1001, 2.5, True])
def test_bad_frame_counts_are_refused(frames: object) -> None:
    cell = SimCell("lrmate200ic", seed=0)
    with pytest.raises(InputError, match="teach frames"):
        teach(SimTrackerStream(cell), frames)  # type: ignore[arg-type]
