"""Where a session's cell is: the simulation in this process, or a cell over the network.

A backend gives the session its `CellRun` (the robot link, the tracker stream, the truth if
any), calls the session back at every instant the cell moves on (``hook``), hands it the
tracker frames read since the last call, and reads what a display shows of the cell
(`CellState`). The session's commands and its worker are the same on every backend.

- `SimBackend`: the simulated cell in this process. Its clock runs only while a command runs
  (a session is a function of its seed and its commands); it knows the truth.
- `NetworkBackend`: a controller and a tracker over the network (`engine.wire.connect`). Its
  clock is the PC's: frames arrive whether or not a command runs, so the worker reads them
  while idle too; the controller's position and alarm are read over the link, a few times a
  second, on the worker's thread (the links are not shared between threads).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from engine.dpc.settings import MODES
from engine.errors import ControllerAlarm, DpcError, RobotError, TrackerTimeout
from engine.geometry import xyzwpr_mmdeg_from_pose
from engine.interfaces import TrackerStream
from engine.robot.joints import fanuc_to_urdf
from engine.robot.model import ArmModel
from engine.session.snapshot import BackendView, CellState, CellStatics, TruthView
from engine.sim.experiment import CellRun, Experiment
from engine.tracker.frame import TrackerFrame

CONTROLLER_PERIOD = 0.1  # [s] between reads of the controller's position and alarm (network)
IDLE_WAIT = 1 / 30  # [s] an idle worker waits this long for a frame (network)


class Backend(Protocol):
    """What a session needs of its cell (see the module's docstring)."""

    @property
    def run(self) -> CellRun: ...

    view: BackendView
    statics: CellStatics
    live_when_idle: bool  # frames arrive while no command runs: the worker reads them

    def hook(self, on_instant: Callable[[], None]) -> None: ...
    def pace(self, realtime: bool, speed: float) -> None: ...
    def refresh(self) -> None: ...
    def new_frames(self) -> list[TrackerFrame]: ...
    def state(self) -> CellState: ...
    def alarm(self) -> str | None: ...
    def estop(self) -> str: ...
    def close(self) -> None: ...


def _truth_view(run: CellRun) -> TruthView | None:
    if run.truth is None:
        return None
    now = run.truth.sample()
    return TruthView(now.T_B_T, now.T_B_W, now.T_B_U)


class SimBackend:
    """The simulated cell in this process (`Experiment`)."""

    live_when_idle = False

    def __init__(self, exp: Experiment) -> None:
        self.run = self.exp = exp
        cell = self.cell = exp.cell
        self.view = BackendView(
            kind="simulation",
            simulated=True,
            truth=True,
            description="the simulated cell in this process",
            estop="motion stops at the next interpolation period, the controller in alarm "
            "(SRVO-001) until Reset",
            modes=MODES,
        )
        names = tuple(str(n) for n in cell.nominal.model.names[1:])
        T_B_root = np.asarray(cell.nominal.T_B_root, dtype=np.float64)
        self.statics = CellStatics(cell.spec, names, T_B_root)
        self._seen = cell.n_delivered - 1

    def hook(self, on_instant: Callable[[], None]) -> None:
        self.cell.clock.on_advance = lambda _t: on_instant()

    def pace(self, realtime: bool, speed: float) -> None:
        self.cell.clock.set_realtime(realtime, speed)

    def refresh(self) -> None:
        """Idle: the simulation's time stands still; nothing to read."""

    def new_frames(self) -> list[TrackerFrame]:
        cell = self.cell
        new = min(cell.n_delivered - self._seen, len(cell.frames))
        self._seen = cell.n_delivered
        return list(cell.frames)[-new:] if new > 0 else []

    def state(self) -> CellState:
        cell = self.cell
        alarm = cell.controller.alarm
        return CellState(
            t=cell.now,
            q=cell.true_joint_values(),
            pendant_mmdeg=xyzwpr_mmdeg_from_pose(cell.controller.current_pose()),
            alarm=None if alarm is None else str(alarm),
            link_fault=None,
            T_B_C=cell.tracker.T_B_C,
            truth=_truth_view(self.exp),
        )

    def alarm(self) -> str | None:
        alarm = self.cell.controller.alarm
        return None if alarm is None else str(alarm)

    def estop(self) -> str:
        self.cell.controller.estop()
        return "motion stopped (SRVO-001): Reset to continue"

    def close(self) -> None:
        self.cell.clock.on_advance = None


class WatchedStream:
    """A tracker stream that tells its watcher of every frame the engine reads from it."""

    def __init__(self, inner: TrackerStream, seen: Callable[[TrackerFrame], None]) -> None:
        self.inner, self._seen = inner, seen

    @property
    def rate(self) -> float:
        return self.inner.rate

    def now(self) -> float:
        return self.inner.now()

    def next_frame(self, timeout: float | None = None) -> TrackerFrame:
        frame = self.inner.next_frame(timeout)
        self._seen(frame)
        return frame

    def latest(self) -> TrackerFrame | None:
        return self.inner.latest()

    def drain(self) -> None:
        self.inner.drain()

    def __getattr__(self, name: str) -> Any:  # the inner stream's own (close, counters)
        return getattr(self.inner, name)


class NetworkBackend:
    """A cell reached over the network (`engine.wire.connect.open_run`).

    Args:
        run: The run's links; its tracker stream is watched from here on.
        description: Where the cell is (the addresses), for a status line.
        modes: The cycle's modes the links can run.
    """

    live_when_idle = True

    def __init__(self, run: CellRun, description: str, modes: tuple[str, ...]) -> None:
        self.run = run
        arm = ArmModel(run.spec.urdf)
        names = tuple(str(n) for n in arm.model.names[1:])
        self.statics = CellStatics(run.spec, names, np.asarray(arm.T_B_root, dtype=np.float64))
        self.view = BackendView(
            kind="network",
            simulated=False,
            truth=run.truth is not None,
            description=description,
            estop="HOLD sent to the controller at the next frame (its motion stops, DPM ends); "
            "a PC cannot cut servo power: the cell's hardwired E-stop is the safety function",
            modes=modes,
        )
        self._frames: list[TrackerFrame] = []
        self._on_instant: Callable[[], None] | None = None
        run.stream = WatchedStream(run.stream, self._arrived)
        self._read_at = -np.inf
        self._q: NDArray[np.float64] | None = None
        self._pendant: NDArray[np.float64] | None = None
        self._alarm: str | None = None
        self._fault: str | None = None

    def _arrived(self, frame: TrackerFrame) -> None:
        self._frames.append(frame)
        if self._on_instant is not None:
            self._on_instant()

    def hook(self, on_instant: Callable[[], None]) -> None:
        self._on_instant = on_instant

    def pace(self, realtime: bool, speed: float) -> None:
        """A real cell runs at its own pace."""

    def refresh(self) -> None:
        """Idle: read every frame that has come (the display stays live, never behind),
        waiting a short while for the first; twice that at most in all."""
        stream = self.run.stream
        deadline = stream.now() + 2 * IDLE_WAIT
        wait = IDLE_WAIT
        try:
            while stream.now() < deadline:
                stream.next_frame(timeout=wait)
                wait = 0.0
        except TrackerTimeout:
            pass

    def new_frames(self) -> list[TrackerFrame]:
        frames, self._frames = self._frames, []
        return frames

    def state(self) -> CellState:
        now = time.monotonic()
        if now - self._read_at >= CONTROLLER_PERIOD:
            self._read_at = now
            self._read_controller()
        truth = None
        if self.run.truth is not None:
            try:
                truth = _truth_view(self.run)
            except RobotError:  # the truth port is gone: show what is measured
                truth = None
        return CellState(
            t=self.run.stream.now(),
            q=self._q,
            pendant_mmdeg=self._pendant,
            alarm=self._alarm,
            link_fault=self._fault,
            T_B_C=self.run.spec.tracker.T_B_C,
            truth=truth,
        )

    def _read_controller(self) -> None:
        link = self.run.link
        try:
            self._q = fanuc_to_urdf(link.read_joints())
            self._pendant = xyzwpr_mmdeg_from_pose(link.read_pose())
            alarm = link.alarm()
            self._alarm = None if alarm is None else str(alarm)
            self._fault = None
        except ControllerAlarm as alarm:
            self._alarm, self._fault = str(alarm), None
        except (DpcError, OSError) as exc:
            self._fault = f"{type(exc).__name__}: {exc}"

    def alarm(self) -> str | None:
        """The controller's alarm as last read (a command's own link calls are the check)."""
        return self._alarm

    def estop(self) -> str:
        try:
            self.run.link.hold()
        except (DpcError, OSError) as exc:
            return f"HOLD could not be sent ({type(exc).__name__}: {exc}): use the cell's E-stop"
        return "HOLD sent: the controller's motion stopped; the cell's E-stop is the safety stop"

    def close(self) -> None:
        self._on_instant = None
        self.run.close()
