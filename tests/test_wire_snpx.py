"""SNPX (SRTP) on the wire against the project's reference (§2): the init image, the header's
bytes, $SNPX_ASG on %R, the signal bits, DPM's offsets consumed by the controller each
period, the UOP hold, fanuc_ucl 2.0.2 against the server, FanucLink, and bad messages."""

from __future__ import annotations

import random
import socket
import struct
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest
from waiting import until

from engine.errors import DpmRefused
from engine.sim.cell import SimCell
from engine.wire import snpx_protocol as s
from engine.wire.peer import CellPeer
from engine.wire.snpx_client import SnpxClient, SnpxRefused
from engine.wire.snpx_server import SnpxServer


@contextmanager
def snpx_cell(port: int = 0) -> Iterator[tuple[SimCell, CellPeer, SnpxServer]]:
    cell = SimCell("lrmate200ic", seed=2)
    peer = CellPeer(cell)
    server = SnpxServer(peer, "127.0.0.1", port)
    peer.start()
    try:
        yield cell, peer, server
    finally:
        peer.stop()
        server.close()


class Raw:
    """A PC writing SRTP by hand."""

    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5.0)
        self.sock.sendall(s.INIT_REQUEST)
        self.init = self.recv(56)

    def recv(self, n: int) -> bytes:
        data = b""
        while len(data) < n:
            chunk = self.sock.recv(n - len(data))
            if not chunk:
                raise EOFError
            data += chunk
        return data

    def ask(self, message: bytes) -> tuple[bytes, bytes]:
        self.sock.sendall(message)
        header = self.recv(56)
        length = struct.unpack_from("<H", header, 4)[0]
        return header, self.recv(length) if length else b""


def test_the_session_opens_as_a_controller_answers_it() -> None:
    with snpx_cell() as (_, _, server):
        pc = Raw(server.port)
        assert pc.init == bytes([1, 0, 0, 0, 0, 0, 0, 0, 1]) + bytes(47)  # all 56 compared
        header, _ = pc.ask(s.session_request(1))
        assert header[0] == 0x03 and header[2:4] == b"\x01\x00" and header[30] == 1
        assert header[31] == 0xD4 and header[9] == header[17] == 1
        assert header[32:42] == b"\x10\x0e\x00\x00\x30\x3a\x00\x00\x01\x01"
        assert header[48:56] == b"\x01\x01\xff\x04\x00\x00\x7c\x21"  # privilege 04 after it


def test_asg_maps_registers_and_dpm_offsets_onto_r_words() -> None:
    with snpx_cell() as (cell, peer, server):
        pc = Raw(server.port)
        pc.ask(s.session_request(1))

        def command(seq: int, text: str) -> bytes:
            data = text.encode()
            return pc.ask(s.request(seq, s.WRITE, s.G_BYTES, 0, len(data), data))[0]

        assert command(2, "CLRASG")[31] == 0xD4
        assert command(3, "SETASG 1 2 R[5] 0")[31] == 0xD4
        assert command(4, "SETASG 3 2 $DPM_SCH[1].$GRP[1].$OFS[2].$INI_OFS 0")[31] == 0xD4
        # R[5] = 3.5 written as the capture shows it: 00 00 60 40, low word first.
        header, _ = pc.ask(s.request(5, s.WRITE, s.R_WORDS, 0, 2, b"\x00\x00\x60\x40"))
        assert header[31] == 0xD4 and cell.controller.numeric_registers[5] == 3.5
        header, _ = pc.ask(s.request(6, s.READ, s.R_WORDS, 0, 2))
        assert header[31] == 0xD4 and header[44:48] == b"\x00\x00\x60\x40"  # inline
        with peer.lock:
            cell.controller.dpm_enable()
        pc.ask(s.request(7, s.WRITE, s.R_WORDS, 2, 2, struct.pack("<f", 0.2)))  # Y 0.2 mm
        until(lambda: cell.controller.dpm.consumed, 1.0)
        assert cell.controller.dpm.total[1] == pytest.approx(0.2e-3, abs=1e-9)
        header, _ = pc.ask(s.request(8, s.READ, s.R_WORDS, 2, 2))
        assert header[44:48] == struct.pack("<f", 0.0)  # the controller zeroed it
        header, payload = pc.ask(s.request(9, s.READ, s.R_WORDS, 0, 10))  # 20 bytes: 0x94
        assert header[31] == 0x94 and len(payload) == 20 and payload[:4] == b"\x00\x00\x60\x40"
        assert command(10, "SETASG 5 2 NOSUCH[1] 0")[31] == 0xD1


def test_signal_bits_are_byte_aligned_with_n_at_index_n_minus_1() -> None:
    with snpx_cell() as (cell, _, server):
        client = SnpxClient("127.0.0.1", server.port)
        client.connect()
        cell.controller.do[10] = True
        assert client.read_bit(s.I_BITS, 10) and not client.read_bit(s.I_BITS, 9)
        data = client.request(s.READ, s.I_BITS, 8, 1)  # DO[9..16] in one byte
        assert data[:1] == b"\x02"  # DO[10] at bit 1, as captured
        client.write_bit(s.Q_BITS, 3, True)
        assert cell.controller.di == {3: True}
        client.write_bit(s.Q_BITS, 3, False)
        assert cell.controller.di[3] is False
        with pytest.raises(SnpxRefused):
            client.write_bit(s.I_BITS, 1, True)  # a robot output: not writable
        client.close()


def test_ui_hold_going_off_holds_the_robot() -> None:
    with snpx_cell() as (cell, peer, server):
        held: list[bool] = []
        server.on_hold = lambda: held.append(True)
        client = SnpxClient("127.0.0.1", server.port)
        client.connect()
        with peer.lock:
            T = cell.controller.current_pose().copy()
            T[2, 3] += 0.03
            cell.controller.move_linear(T, 0.05)
        client.write_bit(s.Q_BITS, s.UI_OFFSET + 2, False)
        assert not cell.controller.moving and held == [True]
        client.write_bit(s.Q_BITS, s.UI_OFFSET + 2, True)
        assert held == [True]  # the edge acts, not the level
        client.close()


def test_fanuc_ucl_maps_and_feeds_dpm_through_the_server() -> None:
    hmi = pytest.importorskip("fanuc_ucl.hmi")
    with socket.socket() as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind(("127.0.0.1", s.PORT))
        except OSError:
            pytest.skip("fanuc_ucl dials port 60008, in use here")
    with snpx_cell(port=s.PORT) as (cell, peer, _):
        driver = hmi.HmiDriver("127.0.0.1")
        driver.connect()
        offset = driver.register_sysvar_asg(float, name="$DPM_SCH[1].$GRP[1].$OFS[1].$INI_OFS")
        with peer.lock:
            cell.controller.dpm_enable()
        offset.write(driver, 0.25).wait_timeout(2.0)
        until(lambda: cell.controller.dpm.consumed, 1.0)
        assert cell.controller.dpm.total[0] == pytest.approx(0.25e-3, abs=1e-9)
        assert offset.read(driver).wait_timeout(2.0) == 0.0
        r5 = driver.register_asg(float, index=5)
        r5.write(driver, 3.5).wait_timeout(2.0)
        assert cell.controller.numeric_registers[5] == 3.5 == r5.read(driver).wait_timeout(2.0)
        cell.controller.do[3] = True
        outputs = driver.read(hmi.DigitalOutput, 1, 8).wait_timeout(2.0)
        assert outputs == [False, False, True, False, False, False, False, False]
        with peer.lock:
            cell.controller.write_register(1, cell.controller.current_pose())
        pr = driver.register_asg(hmi.PositionData, False, index=1)
        assert pr.read(driver).wait_timeout(2.0) is not None
        driver.clear_alarms().wait_timeout(2.0)
        driver.disconnect()


def test_fanuc_link_feeds_dpm_inside_the_tp_programs_tracking() -> None:
    from rmi_peer import rmi_cell

    from engine.wire.fanuc_link import FanucLink

    with rmi_cell() as (cell, peer, rmi):
        snpx = SnpxServer(peer, "127.0.0.1", 0)
        try:
            io = cell.spec.controller.io
            link = FanucLink("127.0.0.1", rmi.port, "127.0.0.1", snpx.port, arm=cell.nominal, io=io)
            link.connect()
            with pytest.raises(DpmRefused, match="tracking is not active"):
                link.dpm_write(np.full(6, 1e-4))
            link.set_di(io.di_start, True)
            until(lambda: link.get_do(io.do_ready), 2.0)
            p0 = cell.controller.current_pose()[:3, 3].copy()
            link.dpm_write(np.array([0.3e-3, -0.2e-3, 0.1e-3, 0.0, 0.0, 0.0]))
            until(link.dpm_consumed, 2.0)
            sent = [0.3e-3, -0.2e-3, 0.1e-3]
            np.testing.assert_allclose(cell.controller.dpm.total[:3], sent, atol=1e-10)

            def arrived() -> bool:  # the servo follows its command within a few periods
                moved = cell.controller.current_pose()[:3, 3] - p0
                return bool(np.allclose(moved, sent, atol=2e-6))

            until(arrived, 2.0)
            link.hold()
            until(lambda: not link.get_do(io.do_ready), 2.0)  # tracking ended
            link.dpm_disable()
            assert link.dpm_consumed()
            link.close()
        finally:
            snpx.close()


def test_bad_messages_are_refused_or_end_the_connection_and_the_next_is_served() -> None:
    rng = random.Random(7)
    with snpx_cell() as (cell, _, server):
        q0 = cell.controller.q_cmd.copy()
        for _ in range(150):
            with socket.create_connection(("127.0.0.1", server.port), timeout=3) as sock:
                sock.sendall(s.INIT_REQUEST)
                sock.recv(56)
                header = bytearray(s.request(rng.randrange(256), s.WRITE, s.Q_BITS, 0, 1, b"\x01"))
                for _ in range(rng.randrange(1, 6)):
                    header[rng.randrange(56)] = rng.randrange(256)
                junk = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 80)))
                sock.sendall(bytes(header) + junk)
                sock.settimeout(0.5)
                try:
                    reply = sock.recv(56)
                except TimeoutError:
                    reply = b""  # waiting for a payload that never comes: the PC's fault
                except ConnectionResetError:
                    reply = b""  # ended by the server, bytes unread
                assert reply == b"" or reply[0] == 0x03
        assert np.array_equal(cell.controller.q_cmd, q0) and not cell.controller.moving
        assert server.internal_errors == []
        client = SnpxClient("127.0.0.1", server.port)
        client.connect()
        cell.controller.do[2] = True
        assert client.read_bit(s.I_BITS, 2)
        client.close()
