"""The thread that owns a session's cell: commands one at a time, E-STOP first, and the
snapshots it publishes.

Any thread submits commands (checked by the caller first: bad input never reaches the queue)
and reads the published snapshot; only the worker's thread runs commands, touches the links
and builds snapshots. The queue is ordered by priority: an E-STOP submitted while another
command waits runs before it. While a command runs, the E-STOP is applied at its next instant
(`apply_estop`, which the session calls at each step of the simulation and each frame read
over the network).
"""

from __future__ import annotations

import itertools
import logging
import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable

from engine.errors import DpcError, InputError
from engine.session.snapshot import Event

log = logging.getLogger(__name__)

PUBLISH_PERIOD = 1 / 30  # [s] of wall time between snapshots while the cell works
EVENTS_KEPT = 50
URGENT, NORMAL, LAST = 0, 1, 2  # queue priorities: E-STOP, a command, the end

Job = Callable[[], "str | None"]


class SessionBusy(InputError):
    """A command was refused because another one is running."""


class CommandWorker:
    """The session's worker thread and its accounting.

    Args:
        publish: Builds and publishes a snapshot (called on the worker's thread).
        refresh: Called when idle, about every `PUBLISH_PERIOD` (a live backend reads its
            frames there); True if the cell is live while idle: the worker then publishes a
            snapshot every period. None, or False: an idle worker publishes what is asked.
        estop: Applies an E-STOP to the cell (on the worker's thread); returns what it did.
        stoppable: Names of commands the operator's Stop ends (for the busy message).
    """

    def __init__(
        self,
        publish: Callable[[], None],
        estop: Callable[[], str],
        *,
        refresh: Callable[[], bool] | None = None,
        stoppable: tuple[str, ...] = (),
    ) -> None:
        self._publish_fn, self._estop_fn, self._refresh = publish, estop, refresh
        self._stoppable = stoppable
        self._queue: queue.PriorityQueue[tuple[int, int, str, Job | None]] = queue.PriorityQueue()
        self._order = itertools.count()
        self.lock = threading.Lock()  # the state other threads read or request
        self.busy: str | None = None
        self._pending = 0
        self._submitted = self._finished = 0  # commands accepted, and done and published
        self.stop_event = threading.Event()  # the operator's Stop, for the running command
        self._estop = threading.Event()  # E-STOP requested, applied at the next instant
        self.estopped = False  # an E-STOP came during the running command
        self._requested = self._answered = 0  # publications asked for, and made after
        self._events: deque[Event] = deque(maxlen=EVENTS_KEPT)
        self._n_events = 0
        self._wall_published = -math.inf
        self._closed = False
        self._thread = threading.Thread(target=self._work, name="session", daemon=True)

    def start(self) -> None:
        self._thread.start()

    # -- the worker's thread --------------------------------------------------------------

    def _work(self) -> None:
        while True:
            try:
                _, _, name, fn = self._queue.get(timeout=PUBLISH_PERIOD)
            except queue.Empty:
                self._idle()
                continue
            if fn is None:
                return
            with self.lock:
                self._pending -= 1
                self.busy = name
            self._run(name, fn)

    def _idle(self) -> None:
        live = False
        if self._refresh is not None:
            try:
                live = self._refresh()
            except Exception:  # a bug in reading: keep the worker
                log.exception("idle refresh failed")
        if self._requested != self._answered:
            self.publish()
        elif live:
            self.publish_if_due()

    def _run(self, name: str, fn: Job) -> None:
        try:
            done = fn()
            if done:
                self.event("done", name, done)
        except DpcError as e:
            self.event("error", f"{name} failed", str(e))
        except Exception as e:  # a bug: report it, keep the session alive
            log.exception("%s failed", name)
            self.event("error", f"{name} failed (internal error)", repr(e))
        finally:
            self.apply_estop()  # pressed after the last instant of the command
            with self.lock:
                self.busy = None
            self.publish()
            with self.lock:
                self._finished += 1  # after the snapshot that shows it done

    def publish_if_due(self) -> None:
        """A snapshot, if the last is `PUBLISH_PERIOD` old (on the worker's thread)."""
        if time.monotonic() - self._wall_published >= PUBLISH_PERIOD:
            self.publish()

    def apply_estop(self) -> None:
        if self._estop.is_set():
            self._estop.clear()
            text = self._estop_fn()
            self.event("error", "E-STOP", text)

    def publish(self) -> None:
        """Build and publish a snapshot (on the worker's thread only)."""
        self._wall_published = time.monotonic()
        with self.lock:
            asked = self._requested
        try:
            self._publish_fn()
        except Exception:  # a bug in presenting: keep the worker and the last snapshot
            log.exception("snapshot failed")
        with self.lock:
            self._answered = max(self._answered, asked)

    # -- other threads ------------------------------------------------------------------

    def submit(self, name: str, fn: Job, *, urgent: bool = False) -> None:
        """Queue ``fn`` as the command ``name``; refused while another runs or waits, unless
        ``urgent`` (the E-STOP: it goes first)."""
        with self.lock:
            if self._closed:
                raise InputError("the session is closed")
            if not urgent:
                self.refuse_if_busy(name)
                self.stop_event.clear()  # a Stop or E-STOP pressed before belongs to before
                self.estopped = False
            self._pending += 1
            self._submitted += 1
            self._queue.put((URGENT if urgent else NORMAL, next(self._order), name, fn))

    def refuse_if_busy(self, name: str) -> None:
        """(Holding `lock`.) Refuse ``name`` while a command runs or is queued."""
        if self.busy is not None or self._pending:
            ends = "Stop ends it, E-STOP any motion" if self.busy in self._stoppable else "E-STOP"
            raise SessionBusy(
                f"{name} refused: the cell is busy ({self.busy or 'a command is queued'}); "
                f"wait for it to finish ({ends})"
            )

    def stop(self) -> None:
        self.stop_event.set()

    def estop(self) -> None:
        """E-STOP: applied at the running command's next instant, or at once when idle."""
        self._estop.set()
        self.stop_event.set()
        with self.lock:
            self.estopped = True
            idle = self.busy is None and not self._pending
        if idle:
            self.submit("E-STOP", lambda: None, urgent=True)  # applied at its end

    def event(self, level: str, title: str, text: str) -> None:
        with self.lock:
            self._n_events += 1
            self._events.append(Event(self._n_events, level, title, text))
            self._requested += 1

    def events(self) -> tuple[Event, ...]:
        """(Holding `lock`.)"""
        return tuple(self._events)

    def request_publish(self) -> None:
        """(Holding `lock`.) Ask for a snapshot showing a change made outside a command."""
        self._requested += 1

    def cpu_time(self) -> float:
        ident = self._thread.ident
        assert ident is not None
        return time.clock_gettime(time.pthread_getcpuclockid(ident))

    def wait_idle(self, timeout: float = 60.0) -> bool:
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            with self.lock:
                if self._finished == self._submitted and self._answered == self._requested:
                    return True
            time.sleep(0.005)
        return False

    def close(self, timeout: float = 5.0) -> bool:
        """Stop the running command and the thread; False if already closed."""
        with self.lock:
            if self._closed:
                return False
            self._closed = True
        self.stop_event.set()
        self._queue.put((LAST, next(self._order), "", None))
        self._thread.join(timeout)
        return True
