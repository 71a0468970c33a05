"""The tracker's server against its own client on loopback: every client gets every frame,
whole and in order; a client that goes away or never reads holds up neither the others nor
the publisher."""

from __future__ import annotations

import socket
import threading
import time

import pytest
from waiting import until

from engine.errors import TrackerTimeout
from engine.sim.cell import SimCell
from engine.sim.links import SimTrackerStream
from engine.wire.tracker_server import CLIENT_QUEUE, TrackerServer
from engine.wire.tracker_stream import TcpTrackerStream


def test_every_client_gets_every_frame_in_order_and_a_dead_one_is_dropped() -> None:
    source = SimTrackerStream(SimCell("m20ia", seed=1))
    server = TrackerServer()
    try:
        a = TcpTrackerStream("127.0.0.1", server.port, rate=29.0, latency=0.03)
        b = TcpTrackerStream("127.0.0.1", server.port, rate=29.0, latency=0.03)
        gone = socket.create_connection(("127.0.0.1", server.port))
        until(lambda: server.clients == 3, 5.0)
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
        until(lambda: server.clients == 2, 5.0)  # the one that went away is dropped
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
        until(lambda: server.clients == 2, 5.0)
        # Far more than the idle one's buffers hold: a publish that waited for it would never
        # return (the thread would still be alive).
        flood = threading.Thread(
            target=lambda: [server.publish(frame) for _ in range(20 * CLIENT_QUEUE)], daemon=True
        )
        flood.start()
        flood.join(timeout=30.0)
        assert not flood.is_alive()
        until(lambda: reader.latest() is not None, 5.0)
        reader.drain()
        server.publish(frame)
        assert reader.next_frame(timeout=5.0).index == frame.index
        idle.close()
        reader.close()
    finally:
        server.close()
    with pytest.raises(TrackerTimeout, match="ended"):
        reader.next_frame(timeout=5.0)
