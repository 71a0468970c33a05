"""The tracker's stream over TCP, against a bridge on loopback: the frames arrive in order and
whole, their exposures on the PC's clock never later than the fastest frame allows, and a
closed connection or a message that is not one ends the stream by name, never as a frame."""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest

from engine.errors import TrackerTimeout
from engine.sim.cell import SimCell
from engine.sim.links import SimTrackerStream
from engine.tracker.frame import TrackerFrame
from engine.wire.tracker_format import encode_frame
from engine.wire.tracker_stream import TcpTrackerStream

LATENCY = 0.030


def _frames(n: int) -> list[TrackerFrame]:
    stream = SimTrackerStream(SimCell("lrmate200ic", seed=2))
    return [stream.next_frame() for _ in range(n)]


@contextmanager
def _bridge(messages: list[bytes], pause: float = 0.0, close: bool = True) -> Iterator[int]:
    """A bridge on a free loopback port that sends ``messages`` to its one client."""
    server = socket.create_server(("127.0.0.1", 0))
    port = server.getsockname()[1]
    done = threading.Event()

    def serve() -> None:
        conn, _ = server.accept()
        with conn:
            for m in messages:
                conn.sendall(m)
                time.sleep(pause)
            if not close:
                done.wait(5.0)

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    try:
        yield port
    finally:
        done.set()
        thread.join(timeout=5.0)
        server.close()


def _stream(port: int) -> TcpTrackerStream:
    return TcpTrackerStream("127.0.0.1", port, rate=29.0, latency=LATENCY)


def test_frames_arrive_whole_in_order_on_the_pcs_clock() -> None:
    sent = _frames(12)
    with _bridge([encode_frame(f) for f in sent], pause=0.005) as port:
        stream = _stream(port)
        got = [stream.next_frame(timeout=5.0) for _ in sent]
        stream.close()
    assert [f.index for f in got] == [f.index for f in sent]
    for a, b in zip(sent, got, strict=True):
        assert a.pose("tool").tobytes() == b.pose("tool").tobytes()
        # On the PC's clock: delivered at most now, exposed at least the tracker's latency
        # before its delivery (the fastest frame exactly that).
        assert b.t_delivery <= stream.now() and b.t_delivery - b.t_exposure >= LATENCY - 1e-9
    exposures = np.array([f.t_exposure for f in got])
    # The tracker's frame spacing is kept, up to the offset's updates (it only decreases).
    spacing = np.diff(np.array([f.t_exposure for f in sent]))
    assert np.all(np.diff(exposures) <= spacing + 1e-9)
    assert min(f.t_delivery - f.t_exposure for f in got) == pytest.approx(LATENCY)


def test_a_silent_bridge_times_out_and_a_closed_one_ends_the_stream_by_name() -> None:
    with _bridge([encode_frame(_frames(1)[0])], close=False) as port:
        stream = _stream(port)
        stream.next_frame(timeout=5.0)
        t0 = stream.now()
        with pytest.raises(TrackerTimeout, match=r"no tracker frame within 0\.2 s"):
            stream.next_frame(timeout=0.2)
        assert stream.now() - t0 >= 0.2
        assert stream.latest() is not None
    with pytest.raises(TrackerTimeout, match="ended: the bridge closed the connection"):
        stream.next_frame(timeout=5.0)
    stream.close()


@pytest.mark.parametrize(
    ("garbage", "why"),
    [
        (b"HELLO WORLD!", "magic"),
        (b"DPCT\x01\x00\x01\x00\x05\x00\x00\x00abcde", "frame header: cut short"),
    ],
)
def test_bytes_that_are_no_frame_end_the_stream_never_read_as_one(garbage: bytes, why: str) -> None:
    good = encode_frame(_frames(1)[0])
    with _bridge([good, garbage, good]) as port:
        stream = _stream(port)
        first = stream.next_frame(timeout=5.0)
        with pytest.raises(TrackerTimeout, match=why):
            stream.next_frame(timeout=5.0)  # the good frame after the garbage is never read
        assert stream.latest() is first
        stream.close()


def test_drain_marks_every_delivered_frame_read() -> None:
    sent = _frames(5)
    with _bridge([encode_frame(f) for f in sent], close=False) as port:
        stream = _stream(port)
        deadline = time.monotonic() + 5.0
        while (latest := stream.latest()) is None or latest.index != sent[-1].index:
            assert time.monotonic() < deadline
            time.sleep(0.01)
        stream.drain()
        with pytest.raises(TrackerTimeout):
            stream.next_frame(timeout=0.1)
        stream.close()
