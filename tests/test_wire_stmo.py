"""Stream Motion (J519) against the project's reference (§3): packet sizes and fields, a
status every period with its sequence, motion only while STREAM_MOTN waits, the limits the
controller enforces, a starved stream coasting then stopping without an alarm, HOST-380 for
what a controller refuses, and the link's corrections streamed within the thresholds."""

from __future__ import annotations

import json
import socket
import struct
import time
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest
from waiting import until

from engine.sim.cell import SimCell
from engine.wire import stmo_protocol as sm
from engine.wire.serve import CellServer, Ports


@contextmanager
def served() -> Iterator[CellServer]:
    server = CellServer(SimCell("lrmate200ic", seed=5), ports=Ports(0, 0, 0, 0, 0, 0))
    try:
        yield server
    finally:
        server.close()


class Pc:
    """A Stream Motion peer written by hand over UDP."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.connect(("127.0.0.1", port))
        self.sock.settimeout(1.0)

    def ask(self, data: bytes) -> bytes:
        self.sock.send(data)
        return self.sock.recv(2048)

    def latest(self) -> sm.Status:
        """The newest status (those queued before it skipped)."""
        status = self.status()
        self.sock.setblocking(False)
        try:
            while True:
                data = self.sock.recv(2048)
                if sm.head(data)[0] in (sm.STATUS, sm.STATUS_V3):
                    status = sm.parse_status(data)
        except BlockingIOError:
            pass
        finally:
            self.sock.settimeout(1.0)
        return status

    def status(self) -> sm.Status:
        while True:
            data = self.sock.recv(2048)
            if sm.head(data)[0] in (sm.STATUS, sm.STATUS_V3):
                return sm.parse_status(data)


def _call_stream_motn(server: CellServer) -> None:
    with server.peer.lock:
        server.rmi.program.initialize()
        server.rmi.program.accept(
            {"Instruction": "FRC_Call", "SequenceID": 1, "ProgramName": "STREAM_MOTN"}
        )


def test_packet_layouts_are_the_references() -> None:
    st = sm.Status(7, sm.READY | sm.SYSRDY, 0, 1234, (1.0,) * 9, (2.0,) * 9)
    classic, v3 = sm.status_classic(1, st), sm.status_v3(3, st)
    assert len(classic) == 132 and len(v3) == 388
    assert struct.unpack_from(">IIIB", classic) == (0, 1, 7, 5)
    assert struct.unpack_from(">IIIBB", v3) == (202, 3, 7, 5, 0)
    assert sm.parse_status(classic) == st == sm.parse_status(v3)
    cmd = sm.Command(9, True, tuple(float(k) for k in range(9)))
    assert len(sm.command_v3(3, cmd)) == 344 and len(sm.command_classic(1, cmd)) == 64
    assert struct.unpack_from(">H", sm.command_v3(3, cmd), 14) == (0xFFFF,)  # joint data
    assert (
        sm.parse_command(sm.command_v3(3, cmd))
        == cmd
        == sm.parse_command(sm.command_classic(1, cmd))
    )
    assert len(sm.capability(3, 2)) == 28 and len(sm.threshold(3, 1, 0, 2000, 5.0)) == 184
    with pytest.raises(sm.StmoError):
        sm.parse_command(sm.command_v3(3, cmd)[:-1])


def test_statuses_come_every_period_and_motion_needs_stream_motn() -> None:
    with served() as server:
        pc = Pc(server.stmo.port)
        cap = sm.parse_capability(pc.ask(sm.capability_request()))
        assert (cap["sampling_rate"], cap["available_version"]) == (8, 3)
        setting = struct.pack(">IIIIIII", sm.SET_CAPABILITY, 3, 1, 0, 4, 0, 0)
        assert sm.parse_capability(pc.ask(setting))["start_move"] == 4 == server.stmo.start_move
        axis, kind, vmax = sm.parse_threshold(pc.ask(sm.threshold_request(2, 0)))
        assert (axis, kind) == (2, 0) and vmax > 0
        pc.sock.send(sm.simple(sm.START_V3))
        first = pc.status()
        t0 = time.monotonic()
        statuses = [pc.status() for _ in range(50)]
        rate = 50 / (time.monotonic() - t0)
        assert [s.sequence for s in statuses] == list(
            range(first.sequence + 1, first.sequence + 51)
        )
        assert 80 < rate < 200  # 125 Hz, as the wall clock paces it
        assert not statuses[-1].motion_possible  # STREAM_MOTN not called
        _call_stream_motn(server)
        until(lambda: pc.latest().motion_possible, 2.0)
        pc.sock.send(sm.simple(sm.STOP))


def test_a_velocity_beyond_the_threshold_is_an_alarm_and_nothing_more_moves() -> None:
    with served() as server:
        pc = Pc(server.stmo.port)
        pc.sock.send(sm.simple(sm.START_V3))
        _call_stream_motn(server)
        until(lambda: pc.latest().motion_possible, 2.0)
        q = np.degrees(server.cell.controller.q_cmd)
        for k in range(6):
            st = pc.status()
            jump = q + (np.array([5.0, 0, 0, 0, 0, 0]) if k >= 3 else 0)  # 5° in 8 ms
            pc.sock.send(sm.command_v3(3, sm.Command(st.sequence, False, (*jump, 0.0, 0.0, 0.0))))
        until(lambda: server.cell.controller.alarm is not None, 2.0)
        assert server.cell.controller.alarm.code == "MOTN-609"
        assert not pc.latest().motion_possible
        assert np.degrees(server.cell.controller.q_cmd)[0] == pytest.approx(q[0], abs=1e-9)


def test_a_starved_stream_coasts_then_stops_without_an_alarm() -> None:
    with served() as server:
        pc = Pc(server.stmo.port)
        pc.sock.send(sm.simple(sm.START_V3))
        _call_stream_motn(server)
        until(lambda: pc.latest().motion_possible, 2.0)
        q = np.degrees(server.cell.controller.q_cmd)
        for k in range(1, 8):  # a slow ramp on J1, then silence
            st = pc.status()
            target = q + np.array([0.002 * k * k, 0, 0, 0, 0, 0])
            pc.sock.send(sm.command_v3(3, sm.Command(st.sequence, False, (*target, 0.0, 0.0, 0.0))))
        until(lambda: not server.cell.controller.streaming, 2.0)
        ctl = server.cell.controller
        assert ctl.alarm is None and not pc.latest().motion_possible
        assert server.rmi.program.errors[0].startswith("MOTN-603")
        assert np.degrees(ctl.q_cmd)[0] > q[0] + 0.098  # it coasted past the last command


def test_an_unknown_packet_and_a_foreign_start_raise_host_380() -> None:
    with served() as server:
        pc, other = Pc(server.stmo.port), Pc(server.stmo.port)
        pc.sock.send(sm.simple(sm.START_V3))
        pc.status()
        other.sock.send(sm.simple(sm.START_V3))
        until(lambda: server.cell.controller.alarm is not None, 2.0)
        assert str(server.cell.controller.alarm) == "HOST-380 System error 0x30,0x0"
        with server.peer.lock:
            server.cell.controller.reset()
        pc.sock.send(struct.pack(">II", 205, 3))  # force-sensor config at v3
        until(lambda: server.cell.controller.alarm is not None, 2.0)
        assert "0x19" in str(server.cell.controller.alarm)
        before = server.stmo.dropped
        pc.sock.send(sm.simple(sm.START_V3)[:5])  # not a packet: dropped, counted
        until(lambda: server.stmo.dropped == before + 1, 2.0)


def test_the_link_streams_a_correction_within_the_thresholds() -> None:
    from engine.wire.stmo_link import StreamMotionLink

    with served() as server:
        spec = server.cell.spec
        link = StreamMotionLink(
            "127.0.0.1", server.rmi.port, "127.0.0.1", server.stmo.port,
            arm=server.cell.nominal, io=spec.controller.io, dpm=spec.controller.dpm,
        )  # fmt: skip
        link.connect()
        io = spec.controller.io
        link.set_di(io.di_start, True)
        until(lambda: link.get_do(io.do_ready), 2.0)
        with server.peer.lock:
            p0 = server.cell.controller.current_pose()[:3, 3].copy()
        link.dpm_write(np.array([2e-3, -1e-3, 0.5e-3, 0.0, 0.0, 0.0]))
        until(link.dpm_consumed, 5.0)
        link.set_di(io.di_finish, True)
        until(lambda: not link.get_do(io.do_ready), 2.0)  # the last command ended STREAM_MOTN
        link.set_di(io.di_start, False)
        ctl = server.cell.controller
        assert ctl.alarm is None and not ctl.stream_program
        until(lambda: not ctl._servo_busy, 2.0)
        with server.peer.lock:
            moved = ctl.current_pose()[:3, 3] - p0
        np.testing.assert_allclose(moved, [2e-3, -1e-3, 0.5e-3], atol=1e-5)
        link.close()


def test_random_datagrams_move_nothing_and_the_next_peer_is_served() -> None:
    import random

    rng = random.Random(11)
    with served() as server:
        ctl = server.cell.controller
        q0 = ctl.q_cmd.copy()
        pc = Pc(server.stmo.port)
        for _ in range(300):
            kind = rng.choice([0, 1, 2, 3, 4, 5, 6, 7, 8, 200, 201, 202, 999])
            length = rng.choice([0, 3, 8, 16, 28, 64, 104, 132, 344, 388, 1200])
            body = struct.pack(">II", kind, 3) + bytes(rng.randrange(256) for _ in range(length))
            pc.sock.send(body[: max(length, 1)])
        time.sleep(0.3)
        # Whatever alarms the storm raised (HOST-380 for unknown types), nothing moved, and
        # the server still answers.
        assert np.array_equal(ctl.q_cmd, q0) and not ctl.streaming
        with server.peer.lock:
            ctl.reset()
        fresh = Pc(server.stmo.port)
        cap = sm.parse_capability(fresh.ask(sm.capability_request()))
        assert cap["sampling_rate"] == 8
        assert server.stmo.dropped > 0 and server.peer.alive


def test_fanuc_ucl_streams_through_the_server() -> None:
    """fanuc_ucl 2.0.2's classic-family driver (it dials 60015 only). Its joints go on the
    wire as given, so they are given in Stream Motion's convention (J3 = RMI's J3 + J2, the
    reference's, measured on a controller and FANUC's own client's): fanuc_ucl's 'Fanuc'
    format does not convert J3 (a disagreement among the sources, kept in the README)."""
    stmo = pytest.importorskip("fanuc_ucl.stmo")
    from fanuc_ucl import JointFormat, JointTemplate

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind(("127.0.0.1", sm.PORT))
        except OSError:
            pytest.skip("fanuc_ucl dials port 60015, in use here")
    server = CellServer(SimCell("lrmate200ic", seed=5), ports=Ports(0, 0, 0, sm.PORT, 0, 0))
    try:
        driver = stmo.StreamMotionDriver("127.0.0.1", 2)  # $STMO.$START_MOVE = 2
        driver.connect()
        driver.start(2.0)
        _call_stream_motn(server)
        until(lambda: any(s.status_bits().ready_for_commands() for s in driver.pull_states()), 2.0)
        limits = json.loads(driver.fetch_movement_limits().as_json())
        assert limits["vmax"] == round(server.cell.spec.controller.linear_speed * 1e3)
        v1 = np.degrees(server.stmo.v_limit[0])
        assert limits["joints"][0]["velocity"]["no_payload"][0] == pytest.approx(v1, rel=1e-6)
        q0 = np.degrees(server.cell.controller.q_cmd)
        tau = np.linspace(0, 1, 80)
        path = 0.5 * (10 * tau**3 - 15 * tau**4 + 6 * tau**5)  # 0.5° on J1, at rest at both ends
        packets = [
            stmo.MotionCommandPacket.try_from_joints(
                JointFormat.FanucDeg, JointTemplate.SIX, list(q0 + np.array([s, 0, 0, 0, 0, 0]))
            )
            for s in path
        ]
        driver.command_motion(packets).wait_timeout(5.0)
        ctl = server.cell.controller
        until(lambda: abs(np.degrees(ctl.q_cmd)[0] - q0[0] - 0.5) < 1e-6 or ctl.alarm, 3.0)
        assert ctl.alarm is None
        moved = np.degrees(server.cell.controller.q_cmd) - q0
        np.testing.assert_allclose(moved, [0.5, 0, 0, 0, 0, 0], atol=1e-6)
        driver.stop()
        driver.disconnect()
    finally:
        server.close()


def test_airo_fanuc_streams_a_servo_move_through_the_server() -> None:
    """airo_fanuc 0.1.0's real-time core, the 200-series family (Stop, GetCapability, Start,
    201 commands), with the thresholds the server publishes as its envelope."""
    core = pytest.importorskip("airo_fanuc._core")
    with served() as server:
        config = core.RtCoreConfig()
        stream = server.stmo
        config.velocity_limits = list(stream.v_limit)
        config.acceleration_limits = list(stream.a_limit)
        config.jerk_limits = list(stream.j_limit)
        config.itp_s = server.cell.spec.controller.itp
        config.sched_fifo, config.mlock, config.rt_priority = False, False, 0
        _call_stream_motn(server)
        client = core.StreamCore("127.0.0.1", stream.port, config)
        assert client.start()
        assert client.wait_ready(3.0)
        assert (client.sm_negotiated_version, client.sm_sampling_rate_ms) == (3, 8)
        ctl = server.cell.controller
        q0 = ctl.q_cmd.copy()
        client.submit_servo(list(q0 + np.radians([0.5, 0, 0, 0, 0, 0])), 1.0)
        until(lambda: abs(np.degrees(ctl.q_cmd[0] - q0[0]) - 0.5) < 1e-6 or ctl.alarm, 4.0)
        assert ctl.alarm is None
        np.testing.assert_allclose(np.degrees(ctl.q_cmd - q0), [0.5, 0, 0, 0, 0, 0], atol=1e-6)
        client.stop()
