"""The tracker's server against its own client on loopback: every client gets every frame,
whole and in order; a client that goes away or never reads holds up neither the others nor
the publisher."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from engine.errors import TrackerTimeout
from engine.sim.cell import SimCell
from engine.sim.links import SimTrackerStream
from engine.wire.tracker_server import CLIENT_QUEUE, TrackerServer
from engine.wire.tracker_stream import TcpTrackerStream


def _wait(condition, timeout: float = 5.0) -> None:  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, "condition not reached"
        time.sleep(0.01)


def test_every_client_gets_every_frame_in_order_and_a_dead_one_is_dropped() -> None:
    source = SimTrackerStream(SimCell("m20ia", seed=1))
    server = TrackerServer()
    try:
        a = TcpTrackerStream("127.0.0.1", server.port, rate=29.0, latency=0.03)
        b = TcpTrackerStream("127.0.0.1", server.port, rate=29.0, latency=0.03)
        gone = socket.create_connection(("127.0.0.1", server.port))
        _wait(lambda: server.clients == 3)
        gone.close()
        sent = [source.next_frame() for _ in range(30)]
        for frame in sent:
            server.publish(frame)
            time.sleep(0.002)
        for client in (a, b):
            got = [client.next_frame(timeout=5.0) for _ in sent]
            assert [f.index for f in got] == [f.index for f in sent]
            assert all(
                g.pose("tool").tobytes() == s.pose("tool").tobytes()
                for g, s in zip(got, sent, strict=True)
            )
        _wait(lambda: server.clients == 2)  # the one that went away is dropped
        a.close()
        b.close()
    finally:
        server.close()


def test_a_client_that_never_reads_holds_nobody_up() -> None:
    source = SimTrackerStream(SimCell("lrmate200ic", seed=1))
    frame = source.next_frame()
    server = TrackerServer()
    try:
        idle = socket.create_connection(("127.0.0.1", server.port))
        idle.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        reader = TcpTrackerStream("127.0.0.1", server.port, rate=29.0, latency=0.03)
        _wait(lambda: server.clients == 2)
        # Far more than the idle one's buffers hold: a publish that waited for it would never
        # return (the thread would still be alive).
        flood = threading.Thread(
            target=lambda: [server.publish(frame) for _ in range(20 * CLIENT_QUEUE)], daemon=True
        )
        flood.start()
        flood.join(timeout=30.0)
        assert not flood.is_alive()
        _wait(lambda: reader.latest() is not None)
        reader.drain()
        server.publish(frame)
        assert reader.next_frame(timeout=5.0).index == frame.index
        idle.close()
        reader.close()
    finally:
        server.close()
    with pytest.raises(TrackerTimeout, match="ended"):
        reader.next_frame(timeout=5.0)
