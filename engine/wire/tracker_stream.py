"""A `TrackerStream` over TCP: the frames a bridge on the tracker's PC sends in the project's
format (`engine.wire.tracker_format`), read by a thread of their own and handed to the engine
in delivery order, on the PC's clock.

Two clocks meet here. A frame's exposure is stamped on the tracker's clock, its delivery on
the PC's (monotonic). The engine compares exposures with its own sends (freshness), so each
exposure is put on the PC's clock: t_exposure(PC) = t_exposure(tracker) + offset, the offset
the smallest delivery-minus-exposure seen so far less the tracker's known latency (the cell
file's). The smallest is the frame that waited least on the way; the offset only ever
decreases, so an exposure is never taken for later than the fastest frame says it was (a
frame looks, if anything, older than it is).

A connection that closes or a message that is not one ends the stream: the reader stops,
nothing after the fault is read as a frame, and `next_frame` raises `TrackerTimeout` naming
why; the runner then ends the cycle as it ends it for a silent tracker.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace

from engine.errors import TrackerTimeout
from engine.tracker.frame import TrackerFrame
from engine.wire import sockets
from engine.wire.tracker_format import HEADER, WireFormatError, decode_frame, read_header

# Frames kept for the engine to read: 10 s at 29 Hz; beyond it the oldest go (a reader that
# stalled that long finds the recent ones, and the runner drops the stale ones anyway).
QUEUE_LIMIT = 290


class TcpTrackerStream:
    """Frames from ``host:port``.

    Args:
        host, port: Where the bridge serves.
        rate: The tracker's frame rate [Hz] (the cell file's).
        latency: The tracker's own latency from exposure to sending [s] (the cell file's).
        connect_timeout: How long to try to connect [s].
        clock: The PC's clock [s] (monotonic).

    Raises:
        OSError: No connection within ``connect_timeout``.
    """

    def __init__(
        self,
        host: str,
        port: int,
        *,
        rate: float,
        latency: float,
        connect_timeout: float = 2.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._rate, self._latency, self._clock = rate, latency, clock
        self._sock = sockets.connect(host, port, connect_timeout)
        self._frames: deque[TrackerFrame] = deque(maxlen=QUEUE_LIMIT)
        self._latest: TrackerFrame | None = None
        self._offset: float | None = None
        self._ended: str | None = None
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, name="tracker-stream", daemon=True)
        self._reader.start()

    @property
    def rate(self) -> float:
        return self._rate

    def now(self) -> float:
        return self._clock()

    def next_frame(self, timeout: float | None = None) -> TrackerFrame:
        deadline = None if timeout is None else self._clock() + timeout
        with self._cond:
            while not self._frames:
                if self._ended is not None:
                    raise TrackerTimeout(f"tracker stream ended: {self._ended}")
                left = None if deadline is None else deadline - self._clock()
                if left is not None and left <= 0:
                    raise TrackerTimeout(f"no tracker frame within {timeout:g} s")
                self._cond.wait(left)
            return self._frames.popleft()

    def latest(self) -> TrackerFrame | None:
        with self._cond:
            return self._latest

    def drain(self) -> None:
        with self._cond:
            self._frames.clear()

    def close(self) -> None:
        """Close the connection; the reader stops, and nothing more is read from the stream."""
        with self._cond:
            self._ended = "closed by the PC"
            self._frames.clear()
            self._cond.notify_all()
        sockets.close(self._sock)
        self._reader.join(timeout=2.0)

    # -- the reader's thread ---------------------------------------------------------------

    def _read(self) -> None:
        try:
            while True:
                length = read_header(self._exactly(HEADER.size))
                payload = self._exactly(length)
                frame = decode_frame(payload, self._clock())
                self._deliver(frame)
        except (OSError, EOFError, WireFormatError) as exc:
            why = str(exc) or type(exc).__name__
            with self._cond:
                self._ended = self._ended or why
                self._cond.notify_all()

    def _exactly(self, n: int) -> bytes:
        chunks, got = [], 0
        while got < n:
            chunk = self._sock.recv(n - got)
            if not chunk:
                raise EOFError("the bridge closed the connection")
            chunks.append(chunk)
            got += len(chunk)
        return b"".join(chunks)

    def _deliver(self, frame: TrackerFrame) -> None:
        """The frame's exposure on the PC's clock (the module's docstring), queued."""
        seen = frame.t_delivery - frame.t_exposure - self._latency
        with self._cond:
            if self._ended is not None:  # closed by the PC: nothing more is read
                return
            self._offset = seen if self._offset is None else min(self._offset, seen)
            frame = replace(frame, t_exposure=frame.t_exposure + self._offset)
            self._frames.append(frame)
            self._latest = frame
            self._cond.notify_all()
