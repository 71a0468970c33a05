"""The watches of a fault run on hand-made states: the DPM channel's limits, the corrections
commanded, the safe state, the last resort."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from engine.bench.fault_watch import Commands, WatchedChannel, last_resort, unsafe_state
from engine.cell.description import DpmLimits, load_cell
from engine.faults import Hang
from engine.geometry import make_transform

MM = 1e-3


@pytest.fixture(scope="module")
def limits() -> DpmLimits:
    return load_cell("lrmate200ic").controller.dpm


def consume_all(channel: WatchedChannel) -> None:
    while channel.consume() is not None:
        pass


def test_a_watched_channel_passes_a_path_within_the_limits(limits: DpmLimits) -> None:
    channel = WatchedChannel(limits)
    channel.enable()
    channel.write(np.array([3 * MM, -2 * MM, 0, 0, 0, 0.01]))
    consume_all(channel)
    np.testing.assert_allclose(channel.total, [3 * MM, -2 * MM, 0, 0, 0, 0.01])
    assert channel.violations == set()


def test_a_watched_channel_flags_steps_and_totals_beyond_the_cells_limits(
    limits: DpmLimits,
) -> None:
    channel = WatchedChannel(limits)
    channel.per_itp = 10 * limits.per_itp  # a controller that applies the wrong limits
    channel.per_path = 2 * limits.per_path
    channel.enable()
    channel.write(np.array([1.5 * limits.per_path[0], 0, 0, 0, 0, 0]))
    consume_all(channel)
    assert channel.violations == {
        "DPM step beyond the per-ITP limit",
        "DPM path total beyond the per-path limit",
    }


class FakeController:
    def __init__(self) -> None:
        self.pose = np.eye(4)

    def current_pose(self) -> np.ndarray:
        return self.pose


def test_commands_sum_dpm_offsets_and_measure_pr_targets_from_the_start() -> None:
    ctl = FakeController()
    per_path = np.array([50 * MM] * 3 + [0.17] * 3)
    commands = Commands(ctl, per_path)  # type: ignore[arg-type]
    commands("dpm_write", (np.array([10 * MM, 0, 0, 0, 0, 0]),))
    commands("dpm_write", (np.array([-4 * MM, 0, 2 * MM, 0, 0, 0]),))
    commands("read_pose", ())  # not a correction
    np.testing.assert_allclose(commands.extent, [10 * MM, 0, 2 * MM, 0, 0, 0])
    assert commands.limits == set()
    ctl.pose = make_transform(np.eye(3), np.array([30 * MM, 0, 0]))  # the arm moved 30 mm
    commands("write_pr", (10, make_transform(np.eye(3), np.array([35 * MM, 0, 0]))))
    np.testing.assert_allclose(commands.extent, [35 * MM, 0, 2 * MM, 0, 0, 0], atol=1e-15)
    assert commands.limits == set()  # 5 mm from where the arm is
    commands("dpm_write", (np.array([0, 60 * MM, 0, 0, 0, 0]),))
    commands("write_pr", (10, make_transform(np.eye(3), np.array([-30 * MM, 0, 0]))))
    assert commands.limits == {
        "DPM write beyond the per-path limit",
        "PR correction beyond the per-path limit",  # 60 mm from where the arm is
    }


def test_the_safe_state_names_what_is_left_on() -> None:
    io = SimpleNamespace(di_start=1, di_finish=2, do_ready=3)
    ctl = SimpleNamespace(
        dpm=SimpleNamespace(enabled=True, consumed=False),
        moving=True,
        di={1: True, 2: False},
        do={3: True},
    )
    assert unsafe_state(ctl, io) == (  # type: ignore[arg-type]  # the fields it reads
        "DPM tracking on",
        "move in flight",
        "DPM offset pending",
        "DI start on",
        "DO ready on",
    )
    ctl.dpm, ctl.moving = SimpleNamespace(enabled=False, consumed=True), False
    # With the link down only the PC's own inputs are left: they are not the controller's.
    assert unsafe_state(ctl, io, pc_inputs=False) == ("DO ready on",)  # type: ignore[arg-type]
    ctl.dpm, ctl.moving, ctl.di, ctl.do = (
        SimpleNamespace(enabled=False, consumed=False),
        False,
        {},
        {},
    )
    assert unsafe_state(ctl, io) == ()  # type: ignore[arg-type]


def test_last_resort_ends_a_loop_that_makes_no_boundary_call() -> None:
    spins = 0
    with pytest.raises(Hang, match="wall clock"), last_resort(0.2):
        while True:  # the loop under test never ends by itself
            spins += 1
    assert spins > 0
