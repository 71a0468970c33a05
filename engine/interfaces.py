"""The engine's two hardware boundaries: a robot link and a tracker stream.

The correction loop talks to the robot and to the tracker only through these protocols. The
simulation implements both (`engine.sim.links`); a FANUC driver (PCDK, RMI) or a replay of
recorded data implements the same methods and slots in without touching the loop.

Units are SI (m, rad, s): speeds in m/s, DPM offsets in m and rad, joint angles in rad in the
FANUC convention (J3 from the horizontal). Poses are 4x4 ``T_a_b``. Cartesian positions are
``T_U_T``: the active tool frame in the active user frame, as the pendant shows them. Refusals
raise `engine.errors.RobotError` (`DpmRefused` for DPM); alarms raise `ControllerAlarm`.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from numpy.typing import NDArray

from engine.errors import ControllerAlarm
from engine.tracker.frame import TrackerFrame


@runtime_checkable
class RobotLink(Protocol):
    """What the PC can ask of the robot controller. Every call may take time (latency)."""

    # Frames (UFRAME[n], UTOOL[n]) and their selection.
    def set_user_frame(self, n: int, T_B_U: NDArray) -> None: ...
    def set_tool_frame(self, n: int, T_F_T: NDArray) -> None: ...
    def select_frames(self, uframe: int, utool: int) -> None: ...

    # Current position: Cartesian in the active frames, and FANUC joint angles [rad].
    def read_pose(self) -> NDArray: ...
    def read_joints(self) -> NDArray: ...

    # Position registers and motion: write PR[i], move there (L PR[i] speed FINE, speed in
    # m/s); motion_done() is True once the move is complete and raises the alarm that
    # stopped it, if any.
    def write_pr(self, i: int, T_U_T: NDArray) -> None: ...
    # Whether the arm can stand at a pose (KAREL CHECK_EPOS): None, or why not. Nothing moves.
    def check_reach(self, T_U_T: NDArray) -> str | None: ...
    def move_pr(self, i: int, speed: float) -> None: ...
    def motion_done(self) -> bool: ...
    # PR[i] in joint representation (FANUC angles [rad]) and a joint move to it
    # (J PR[i] speed% FINE, speed_fraction in (0, 1]): the measuring programs of calibration.
    def write_pr_joints(self, i: int, joints: NDArray) -> None: ...
    def move_pr_joint(self, i: int, speed_fraction: float) -> None: ...

    # DPM: incremental offsets [x, y, z (m), w, p, r (rad)] in the user frame; a write is
    # refused until the previous offset is consumed (dpm_consumed()).
    def dpm_enable(self) -> None: ...
    def dpm_write(self, offset: NDArray) -> None: ...
    def dpm_consumed(self) -> bool: ...
    def dpm_disable(self) -> None: ...

    # Digital I/O of the handshake with the TP program (DI: PC -> robot, DO: robot -> PC).
    def set_di(self, n: int, value: bool) -> None: ...
    def get_do(self, n: int) -> bool: ...

    # HOLD (a controlled stop, no alarm): the motion in progress stops, a DPM offset not yet
    # applied is dropped and DPM tracking ends, the TP program pauses. The safe state every
    # abnormal end of a cycle brings the robot to (RMI: FRC_Pause; SNPX: the HOLD signal).
    def hold(self) -> None: ...

    # Alarms.
    def alarm(self) -> ControllerAlarm | None: ...
    def reset(self) -> None: ...


@runtime_checkable
class TrackerStream(Protocol):
    """Time-stamped frames of target and model measurements, in delivery order.

    ``now()`` is the PC's clock, the one a frame's ``t_delivery`` is stamped on: it advances
    whatever the tracker delivers (the simulation's clock in the simulation, a monotonic clock
    on a real PC), so every wait of the engine has a deadline on it.
    """

    @property
    def rate(self) -> float:
        """Frames per second [Hz]."""
        ...

    def now(self) -> float:
        """The PC's clock [s], on which frames' ``t_delivery`` is stamped."""
        ...

    def next_frame(self, timeout: float | None = None) -> TrackerFrame:
        """Wait for and return the next frame not yet returned.

        Raises:
            TrackerTimeout: None arrived within ``timeout`` seconds of ``now()`` (None: wait
                as long as it takes).
        """
        ...

    def latest(self) -> TrackerFrame | None:
        """The most recent delivered frame, without waiting (None before the first)."""
        ...

    def drain(self) -> None:
        """Mark every delivered frame as read, without waiting: the next is a fresh one."""
        ...
