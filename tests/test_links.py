"""The simulated robot link and tracker stream: latency on the clock, frames in order."""

from __future__ import annotations

import numpy as np
import pytest

from engine.errors import ControllerAlarm, DpmRefused, RobotError, TrackerError
from engine.geometry import pose_from_xyzwpr_mmdeg
from engine.interfaces import RobotLink, TrackerStream
from engine.sim.cell import SimCell
from engine.sim.links import SimRobotLink, SimTrackerStream


def test_implements_the_interfaces() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    assert isinstance(SimRobotLink(cell), RobotLink)
    assert isinstance(SimTrackerStream(cell), TrackerStream)


def test_every_call_takes_the_latency() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    link = SimRobotLink(cell)
    latency = cell.spec.controller.pc_latency
    for call in (
        link.read_pose,
        link.read_joints,
        lambda: link.get_do(101),
        lambda: link.set_di(7, True),
        link.dpm_enable,
        link.dpm_consumed,
    ):
        t0 = cell.now
        call()
        assert cell.now - t0 == pytest.approx(latency)


def test_pr_move_and_done_signal() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    link = SimRobotLink(cell)
    target = link.read_pose() @ pose_from_xyzwpr_mmdeg([10, 0, 0, 0, 0, 0])
    link.write_pr(3, target)
    link.move_pr(3, 0.1)
    done_signal = cell.spec.controller.io.do_done
    assert not link.motion_done() and not link.get_do(done_signal)
    while not link.motion_done():
        pass  # each poll takes the link latency on the simulation clock
    assert link.get_do(done_signal)
    np.testing.assert_allclose(link.read_pose()[:3, 3], target[:3, 3], atol=2e-6)


def test_errors_pass_through() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    link = SimRobotLink(cell)
    with pytest.raises(DpmRefused):
        link.dpm_write(np.zeros(6))
    with pytest.raises(RobotError, match="DI"):
        link.set_di(0, True)
    far = link.read_pose() @ pose_from_xyzwpr_mmdeg([0, 0, -2000, 0, 0, 0])
    link.write_pr(1, far)
    with pytest.raises(ControllerAlarm):
        link.move_pr(1, 0.1)
    assert link.alarm() is not None
    with pytest.raises(ControllerAlarm, match="MOTN-018"):  # a poll never hangs on an alarm
        link.motion_done()
    link.reset()
    assert link.alarm() is None and link.motion_done()
    with pytest.raises(RobotError, match="DI"):
        link.set_di(101, "no")  # type: ignore[arg-type]
    with pytest.raises(RobotError, match="DO"):
        link.get_do(99999)


def test_frames_in_order_with_latency() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    stream = SimTrackerStream(cell)
    assert stream.latest() is None
    latency = cell.spec.tracker.latency
    frames = [stream.next_frame() for _ in range(10)]
    assert [f.index for f in frames] == list(range(10))
    for f in frames:
        assert f.t_exposure == pytest.approx(f.index / 29.0)
        assert f.t_delivery - f.t_exposure == pytest.approx(latency)
    assert cell.now >= frames[-1].t_delivery
    assert cell.now - frames[-1].t_delivery < 1e-6  # delivered the moment it arrived


def test_slow_reader_gets_the_frames_it_missed() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    stream = SimTrackerStream(cell)
    stream.next_frame()
    cell.advance(1.0)  # the reader was busy for 1 s: 29 frames are waiting
    indices = [stream.next_frame().index for _ in range(30)]
    assert indices == list(range(1, 31))
    assert stream.latest().index >= 29


def test_a_reader_too_far_behind_is_told_what_it_lost() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    stream = SimTrackerStream(cell)
    stream.next_frame()
    cell.advance(12.0)  # 348 frames: more than the queue keeps
    first = stream.next_frame()
    assert first.index > 1
    assert stream.dropped == first.index - 1


def test_frames_delivered_before_the_tracker_went_off_are_still_read() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    stream = SimTrackerStream(cell)
    cell.advance(0.2)
    cell.set_tracking(False)
    indices = []
    with pytest.raises(TrackerError, match="tracker is off"):
        while True:
            indices.append(stream.next_frame().index)
    assert indices == list(range(len(indices))) and len(indices) >= 5


def test_tracking_off_and_on_resumes_on_the_grid() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    stream = SimTrackerStream(cell)
    cell.set_tracking(False)
    with pytest.raises(TrackerError, match="tracker is off"):
        stream.next_frame()  # nothing was delivered before it went off
    cell.advance(0.5)
    cell.set_tracking(True)
    f = stream.next_frame()
    assert f.t_exposure >= 0.5 - 1e-9
    assert f.t_exposure * 29.0 == pytest.approx(round(f.t_exposure * 29.0))


def test_frames_never_exposed_are_not_counted_as_dropped() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    stream = SimTrackerStream(cell)
    stream.next_frame()
    cell.set_tracking(False)
    cell.advance(10.0)  # no exposures: nothing to lose
    cell.set_tracking(True)
    cell.advance(1.0)
    stream.next_frame()
    assert stream.dropped == 0


def test_tracking_toggle_never_repeats_an_index() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    stream = SimTrackerStream(cell)
    cell.advance_to(29 * cell.tracker.period)
    cell.set_tracking(False)
    cell.set_tracking(True)
    cell.advance(0.5)
    indices = [f.index for f in cell.frames]
    assert len(indices) == len(set(indices))
    del stream


def test_drain_skips_to_a_fresh_frame_without_losing_one() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    stream = SimTrackerStream(cell)
    cell.advance(0.5)
    newest = cell.frames[-1].index
    stream.drain()
    assert stream.next_frame().index == newest + 1 and stream.dropped == 0
    stream.drain()  # nothing pending: the next frame is still the very next one
    assert stream.next_frame().index == newest + 2
