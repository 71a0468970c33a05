"""Programs: several taught poses visited in order, each corrected (the paper: "a program may
consist of hundreds of pose information ... one needs to follow the above-mentioned
procedures for each single pose").

For each pose the robot first moves to where it stood when the pose was taught (its
nominal position, ``L P[i] FINE``), then the correction cycle brings the tool onto the
desired pose relative to the workpiece as it is now; a callback may act at each converged
pose (insert, drill).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.dpc.cycles import CellFacts, run_cycle
from engine.dpc.error import TaughtPose
from engine.dpc.loop import Observer, move_pr_and_wait
from engine.dpc.result import CycleResult
from engine.dpc.settings import DpcSettings
from engine.errors import InputError
from engine.interfaces import RobotLink, TrackerStream

APPROACH_PR = 11  # the position register of the approach moves


@dataclass
class ProgramResult:
    """Per-pose results and the time of the whole program [s]."""

    cycles: list[CycleResult]
    cycle_time: float

    @property
    def converged(self) -> bool:
        return all(c.converged for c in self.cycles)


def check_program(program: Sequence[TaughtPose]) -> None:
    """Refuse a program that cannot run: empty, or a pose taught without the robot's position.

    Raises:
        InputError: Naming the first offending pose.
    """
    if not program:
        raise InputError("the program is empty: teach at least one pose")
    for i, pose in enumerate(program):
        if not isinstance(pose, TaughtPose):
            raise InputError(f"pose {i} is not a taught pose: {pose!r}")
        if pose.T_U_T_robot is None:
            raise InputError(
                f"pose {i} was taught without the robot's position (teach it with the robot link)"
            )


def run_program(
    link: RobotLink,
    stream: TrackerStream,
    program: Sequence[TaughtPose],
    R_C_U: NDArray[np.float64],
    settings: DpcSettings,
    facts: CellFacts,
    *,
    approach_speed: float = 0.1,
    observer: Observer | None = None,
    at_pose: Callable[[int, CycleResult], None] | None = None,
) -> ProgramResult:
    """Visit every pose of ``program`` in order and correct each; ``at_pose(i, result)`` runs
    after each cycle (even one that did not converge: it decides)."""
    check_program(program)
    facts.check(settings)  # before the first approach move
    t0 = stream.next_frame().t_delivery
    cycles = []
    for i, pose in enumerate(program):
        assert pose.T_U_T_robot is not None  # check_program
        move_pr_and_wait(link, stream, APPROACH_PR, pose.T_U_T_robot, approach_speed)
        result = run_cycle(link, stream, pose, R_C_U, settings, facts, observer=observer)
        cycles.append(result)
        if at_pose is not None:
            at_pose(i, result)
    return ProgramResult(cycles, stream.next_frame().t_delivery - t0)
