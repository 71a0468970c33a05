"""The simulated controller's RMI against clients others wrote: fanuc_rmi 0.3.1 (pure
Python, "tested on a CRX10i-A/L") and fanuc_ucl 2.0.2 (a Rust core; it dials 16001 only, so
its test needs that port free on this machine)."""

from __future__ import annotations

import socket
import time

import numpy as np
import pytest
from fanuc_rmi import RobotClient
from fanuc_ucl import rmi as ucl
from fanuc_ucl.rmi.proto import SpeedType, TermType
from rmi_peer import rmi_cell
from waiting import until


def test_fanuc_rmi_connects_initializes_moves_and_disconnects(tmp_path) -> None:
    with rmi_cell() as (cell, _, server):
        client = RobotClient(
            "127.0.0.1",
            startup_port=server.port,
            main_port=server.session_port,  # it reads "Port", not PortNumber: told here
            socket_timeout=5.0,
            reader_timeout=5.0,
            startup_pause=0.05,
        )
        client.connect()
        client.initialize(uframe=1, utool=1)
        assert client.get_uframe_utool()["UFrameNumber"] == 1
        frame = client.read_uframe_data(1)  # X..R, as it normalises the reply
        T_B_U = cell.controller.uframes[1]
        assert frame["X"] == pytest.approx(T_B_U[0, 3] * 1e3, abs=1e-3)
        p0 = cell.controller.current_pose()[:3, 3].copy()
        step = {"X": 12.0, "Y": -4.0, "Z": 3.0, "W": 0.0, "P": 0.0, "R": 0.0}
        client.linear_relative(step, speed=100, sequence_id=1, uframe=1, utool=1)  # blocks
        moved = (cell.controller.current_pose()[:3, 3] - p0) * 1e3
        np.testing.assert_allclose(moved, [12.0, -4.0, 3.0], atol=2e-3)
        client.wait_time(0.05, sequence_id=2)
        assert client.read_din(3)["PortValue"] == 0
        assert client.write_dout(7, "ON")["ErrorID"] == 0
        assert cell.controller.do[7] is True
        client.close()
        until(lambda: server.session is None, 3.0)
        assert server.internal_errors == []


def _free(port: int) -> bool:
    with socket.socket() as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server binds
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


@pytest.mark.skipif(not _free(16001), reason="fanuc_ucl dials port 16001, in use here")
def test_fanuc_ucl_brings_up_reads_moves_and_sees_a_system_fault() -> None:
    with rmi_cell(port=16001) as (cell, peer, server):
        driver = ucl.RmiDriver(ucl.RmiDriverConfig("127.0.0.1", timeout_secs=3.0))
        driver.connect()
        assert driver.version() == (9, 0)
        status = driver.send(ucl.FrcGetStatus()).wait_timeout(3.0)
        assert status.servo_ready == 1
        driver.send(ucl.FrcReset()).wait_timeout(3.0)
        driver.send(ucl.FrcInitialize()).wait_timeout(3.0)
        here = driver.send(ucl.FrcReadCartesianPosition()).wait_timeout(3.0)
        driver.send(ucl.FrcReadJointAngles()).wait_timeout(3.0)
        driver.send(ucl.FrcReadUFrameData(1)).wait_timeout(3.0)
        driver.send(ucl.FrcReadUToolData(1)).wait_timeout(3.0)
        driver.send(ucl.FrcGetUFrameUTool()).wait_timeout(3.0)
        driver.send(ucl.FrcSetOverRide(50)).wait_timeout(3.0)
        # An instruction built from what it read: its packet parsed, its reply matched.
        move = ucl.FrcLinearMotion(here.config, here.pos, SpeedType.MMSec, 50, TermType.FINE, 0)
        driver.send(move).wait_timeout(3.0)
        t0 = time.monotonic()
        driver.send(ucl.FrcWaitTime(0.3)).wait_timeout(3.0)
        assert time.monotonic() - t0 >= 0.28  # answered once it had executed
        waiting = driver.send(ucl.FrcWaitTime(2.0))
        time.sleep(0.1)
        with peer.lock:
            cell.controller.estop()
        with pytest.raises(Exception, match=r"(?i)fault|terminate"):
            waiting.wait_timeout(3.0)
        assert server.internal_errors == []
        driver.disconnect()


def test_airo_fanuc_brings_up_with_connect_stmo_and_calls_stream_motn() -> None:
    """airo_fanuc 0.1.0's RMI client (written against a real CRX): FRC_Connect_STMO, its
    Initialize ladder with the sequence ID re-read, reads, and FRC_Call of STREAM_MOTN."""
    rmi_client = pytest.importorskip("airo_fanuc.rmi_client")
    with rmi_cell() as (cell, _, server):
        client = rmi_client.RmiClient("127.0.0.1", server.port, request_timeout=2.0)
        client.start()
        assert client.get_status().servo_ready
        client.initialize()
        joints = client.read_joint_angles()
        np.testing.assert_allclose(
            joints[:6], np.degrees(cell.controller.joints_fanuc()), atol=1e-4
        )
        assert client.read_cartesian_position().uframe_number == 1
        assert client.read_error().messages[0] == "No Error"
        client.program_call("STREAM_MOTN")
        until(lambda: cell.controller.stream_program, 2.0)
        client.stop()
        assert server.internal_errors == []
