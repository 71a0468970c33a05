"""The wire's own faults: the proxy that injects them keeps the bytes in order and does what
it says, and cycles over the wire under a dropped connection, a restarted controller and an
E-STOP end by name with the arm left at rest, never a false pass."""

from __future__ import annotations

import socket
import threading
import time

import pytest

from engine.bench.wire_faults import wire_fault_trial
from engine.faults.wire_proxy import FaultProxy


def _echo_server() -> socket.socket:
    server = socket.create_server(("127.0.0.1", 0))

    def serve() -> None:
        while True:
            try:
                conn, _ = server.accept()
            except OSError:
                return
            threading.Thread(target=_echo, args=(conn,), daemon=True).start()

    threading.Thread(target=serve, daemon=True).start()
    return server


def _echo(conn: socket.socket) -> None:
    with conn:
        while data := conn.recv(4096):
            conn.sendall(data)


def test_the_proxy_delays_stalls_and_resets_in_order() -> None:
    server = _echo_server()
    proxy = FaultProxy(("127.0.0.1", server.getsockname()[1]))
    try:
        with socket.create_connection(("127.0.0.1", proxy.port), timeout=5) as c:
            c.sendall(b"a")
            assert c.recv(10) == b"a"
            proxy.delay = 0.1
            t0 = time.monotonic()
            c.sendall(b"b")
            assert c.recv(10) == b"b" and time.monotonic() - t0 >= 0.2  # both ways
            proxy.delay = 0.0
            proxy.stall(0.3)
            t0 = time.monotonic()
            for ch in b"cde":
                c.sendall(bytes([ch]))
            got = b""
            while len(got) < 3:
                got += c.recv(10)
            assert got == b"cde" and time.monotonic() - t0 >= 0.3  # held, then in order
            proxy.reset()
            c.settimeout(2)
            try:
                data = c.recv(10)
            except ConnectionResetError:
                data = b""
            assert data == b""  # closed or reset
        with socket.create_connection(("127.0.0.1", proxy.port), timeout=5) as c:
            c.sendall(b"f")
            assert c.recv(10) == b"f"  # a new connection is taken
    finally:
        proxy.close()
        server.close()


@pytest.mark.parametrize(
    ("fault", "via"),
    [
        ("reset", "rmi"),
        ("restart", "snpx"),
        ("alarm", "rmi"),
        ("stall", "snpx"),
        ("stall", "stream-motion"),
        ("late", "stream-motion"),
    ],
)
def test_a_cycle_over_the_wire_ends_by_name_and_safe_under_a_wire_fault(fault, via) -> None:
    out = wire_fault_trial(fault, "lrmate200ic", via, seed=2)
    assert "traceback" not in out and not out.get("hang"), out
    assert out["false_pass"] is False and out["recorded"] is True
    assert out["at_rest"] and out["dpm_off"], out
    if not out["converged"]:  # ended by the fault: named, and held
        assert out["reason"].startswith(("link fault", "alarm", "controller", "tracker")), out
        assert out["safe_state"].startswith("held"), out
