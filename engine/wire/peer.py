"""The simulated cell as a network peer: one thread runs it in real time, the protocol servers
act on it between periods.

`CellPeer` advances a `SimCell` to the wall clock once an interpolation period (the
controller's 8 ms), runs the protocol servers' per-period work (an RMI program's next
instruction, a reply on completion, Stream Motion's status) under the same lock as their
requests, and hands each newly delivered tracker frame to its subscribers outside the lock.
Every request a server handles takes `lock` for as long as it reads or changes the cell, so
the cell is never seen half-advanced.

The cell's clock is the peer's: simulation time 0 is the instant `start` was called, and it
follows `time.monotonic` from there. If a period takes longer than it lasts (the machine is
busy), the next advance catches up to the wall clock at once: the cell never runs ahead of
real time and never drifts behind it.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from engine.sim.cell import SimCell
from engine.tracker.frame import TrackerFrame

Tick = Callable[[float], None]  # called under the lock with the cell's time after each advance
FrameSink = Callable[[TrackerFrame], None]  # called outside the lock, in delivery order


class CellPeer:
    """Runs ``cell`` in real time on a thread of its own once `start` is called.

    Args:
        cell: The simulated cell; nothing else may advance it once started.
        period: How often it is advanced [s] (default: the controller's interpolation period).
        clock: The wall clock (monotonic, seconds).
    """

    def __init__(
        self,
        cell: SimCell,
        *,
        period: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.cell = cell
        self.period = cell.spec.controller.itp if period is None else period
        self.lock = threading.RLock()
        self._clock = clock
        self._wall0 = 0.0
        self._ticks: list[Tick] = []
        self._sinks: list[FrameSink] = []
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._seen = cell.n_delivered
        self.lag = 0.0  # the largest delay of an advance behind the wall clock so far [s]
        # The exception that ended the thread, if one did (a defect: the servers then answer
        # nothing more that needs the cell to move, and `dpc sim serve` exits non-zero).
        self.failure: BaseException | None = None

    def on_tick(self, fn: Tick) -> None:
        """Run ``fn(now)`` under the lock after every advance."""
        with self.lock:
            self._ticks.append(fn)

    def remove_tick(self, fn: Tick) -> None:
        """Stop running ``fn`` (a server that closed)."""
        with self.lock:
            if fn in self._ticks:
                self._ticks.remove(fn)

    def on_frame(self, fn: FrameSink) -> None:
        """Give ``fn`` every tracker frame delivered from now on."""
        with self.lock:
            self._sinks.append(fn)

    def now(self) -> float:
        """The cell's time [s]."""
        with self.lock:
            return self.cell.now

    def start(self) -> None:
        """Start running the cell from its current time, paced to the wall clock."""
        if self._thread is not None:
            return
        self._wall0 = self._clock() - self.cell.now
        self._thread = threading.Thread(target=self._run, name="cell-peer", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop the thread (the cell stays where it is)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    @property
    def alive(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                frames = self.step()
                for frame in frames:
                    for sink in list(self._sinks):
                        sink(frame)
                behind = self._wall0 + self.cell.now + self.period - self._clock()
                if behind > 0:
                    self._stop.wait(behind)
        except BaseException as exc:  # recorded for the server's owner, who reports it
            self.failure = exc
            raise

    def step(self) -> list[TrackerFrame]:
        """Advance the cell to the wall clock and run the per-period work; returns the frames
        delivered since the last step (a test may call this instead of `start`)."""
        with self.lock:
            cell = self.cell
            target = self._clock() - self._wall0
            self.lag = max(self.lag, target - cell.now - self.period)
            cell.advance_to(max(target, cell.now))
            for fn in self._ticks:
                fn(cell.now)
            new = cell.n_delivered - self._seen
            self._seen = cell.n_delivered
            return list(cell.frames)[-new:] if new > 0 else []
