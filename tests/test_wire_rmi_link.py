"""`RmiLink`, the PR mode's RobotLink over RMI, against the simulated controller on loopback:
what it reads is what the controller holds (as 32-bit REALs), its moves end where they were
sent, alarms, holds and a lost session come back as the runner knows them, and every wait
has a deadline."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest
from rmi_peer import rmi_cell
from waiting import until

from engine.errors import ControllerAlarm, DpmRefused, RobotError
from engine.geometry import make_transform
from engine.interfaces import RobotLink
from engine.wire.rmi_link import RmiLink

# [m] where a FINE move is done: the servo inside its in-position band (the sim's settling)
FINE = 1e-5


def _link(server, cell) -> RmiLink:
    link = RmiLink("127.0.0.1", server.port, arm=cell.nominal, timeout=2.0)
    link.connect()
    return link


def _wait(link: RmiLink, timeout: float = 10.0) -> None:
    t_end = time.monotonic() + timeout
    while not link.motion_done():
        assert time.monotonic() < t_end, "the move did not complete"


def test_reads_are_what_the_controller_holds() -> None:
    with rmi_cell() as (cell, _, server):
        link = _link(server, cell)
        assert isinstance(link, RobotLink)
        np.testing.assert_allclose(link.read_pose(), cell.controller.current_pose(), atol=1e-6)
        np.testing.assert_allclose(link.read_joints(), cell.controller.joints_fanuc(), atol=1e-7)
        assert link.alarm() is None
        link.close()


def test_a_position_register_move_ends_where_it_was_sent() -> None:
    with rmi_cell() as (cell, _, server):
        link = _link(server, cell)
        here = link.read_pose()
        target = here @ make_transform(np.eye(3), np.array([0.004, -0.012, 0.006]))
        link.write_pr(10, target)
        assert cell.controller.registers[10].T_U_T == pytest.approx(target, abs=1e-6)
        link.move_pr(10, 0.1)
        assert link.motion_done() is False  # 15 mm at 100 mm/s: it takes a while
        _wait(link)
        np.testing.assert_allclose(cell.controller.current_pose(), target, atol=FINE)
        joints = cell.controller.joints_fanuc() + np.radians([2.0, -1.0, 1.0, 0.0, 1.0, -2.0])
        link.write_pr_joints(11, joints)
        link.move_pr_joint(11, 0.25)
        _wait(link)
        np.testing.assert_allclose(cell.controller.joints_fanuc(), joints, atol=FINE)
        link.close()


def test_reach_is_checked_on_the_pc_as_the_controller_would() -> None:
    with rmi_cell() as (cell, _, server):
        link = _link(server, cell)
        here = link.read_pose()
        near = here @ make_transform(np.eye(3), np.array([0.01, 0.0, 0.0]))
        far = here.copy()
        far[:3, 3] += [3.0, 0.0, 0.0]
        for T in (near, far):
            assert (link.check_reach(T) is None) == (cell.controller.check_reach(T) is None)
        assert link.check_reach(near) is None and "not reachable" in str(link.check_reach(far))
        link.close()


def test_an_alarm_during_a_move_is_raised_and_the_next_move_starts_afresh() -> None:
    with rmi_cell() as (cell, peer, server):
        link = _link(server, cell)
        here = link.read_pose()
        away = here @ make_transform(np.eye(3), np.array([0.0, 0.05, 0.0]))
        link.write_pr(10, away)
        link.move_pr(10, 0.05)
        until(lambda: cell.controller.moving, 2.0)
        with peer.lock:
            cell.controller.estop()
        with pytest.raises(ControllerAlarm) as alarm:
            _wait(link)
        assert alarm.value.code == "SRVO-001"
        assert link.alarm() is not None
        link.reset()
        assert link.alarm() is None
        link.write_pr(10, here)
        link.move_pr(10, 0.1)
        _wait(link)
        np.testing.assert_allclose(cell.controller.current_pose(), here, atol=FINE)
        link.close()


def test_hold_stops_the_move_and_the_next_one_runs() -> None:
    with rmi_cell() as (cell, _, server):
        link = _link(server, cell)
        here = link.read_pose()
        link.write_pr(10, here @ make_transform(np.eye(3), np.array([0.0, 0.0, 0.04])))
        link.move_pr(10, 0.05)
        until(lambda: cell.controller.moving, 2.0)
        link.hold()
        until(lambda: not cell.controller.moving, 1.0)
        link.hold()  # again: nothing of RMI's running, held already
        link.write_pr(10, here)
        link.move_pr(10, 0.1)
        _wait(link)
        np.testing.assert_allclose(cell.controller.current_pose(), here, atol=FINE)
        link.close()


def test_what_rmi_cannot_carry_is_refused_before_anything_is_sent() -> None:
    with rmi_cell() as (cell, _, server):
        link = _link(server, cell)
        link.write_pr(10, link.read_pose())
        with pytest.raises(RobotError, match="whole numbers"):
            link.move_pr(10, 0.0205)  # 20.5 mm/s: RMI's Speed is an integer
        with pytest.raises(RobotError, match="whole numbers"):
            link.move_pr_joint(10, 0.255)
        assert not cell.controller.moving
        with pytest.raises(RobotError, match="SNPX"):
            link.set_di(3, True)
        with pytest.raises(DpmRefused):
            link.dpm_write(np.zeros(6))
        cell.controller.do[4] = True
        assert link.get_do(4) is True and link.get_do(5) is False
        link.close()


def test_a_dropped_session_is_a_connection_error_then_a_reconnect() -> None:
    with rmi_cell() as (cell, _, server):
        link = _link(server, cell)
        here = link.read_pose()
        link.write_pr(10, here @ make_transform(np.eye(3), np.array([0.05, 0.0, 0.0])))
        link.move_pr(10, 0.05)
        until(lambda: cell.controller.moving, 2.0)
        server.session.end()  # the controller drops the session mid-move
        with pytest.raises(ConnectionError):
            _wait(link)
        until(lambda: not cell.controller.moving and server.session is None, 2.0)
        np.testing.assert_allclose(link.read_pose(), cell.controller.current_pose(), atol=1e-6)
        assert link.rmi.connections == 2
        link.write_pr(10, here)
        link.move_pr(10, 0.1)
        _wait(link)
        link.close()


def test_a_controller_that_never_answers_times_out() -> None:
    session = socket.create_server(("127.0.0.1", 0))
    connect = socket.create_server(("127.0.0.1", 0))
    held: list[socket.socket] = []

    def grant() -> None:
        conn, _ = connect.accept()
        conn.recv(1024)
        port = session.getsockname()[1]
        conn.sendall(b'{"Communication":"FRC_Connect","ErrorID":0,"PortNumber":%d}\r\n' % port)
        conn.close()
        held.append(session.accept()[0])  # accepted, and never a word

    threading.Thread(target=grant, daemon=True).start()
    link = RmiLink("127.0.0.1", connect.getsockname()[1], arm=None, timeout=0.3)  # type: ignore[arg-type]
    link.connect()
    t0 = time.monotonic()
    with pytest.raises(TimeoutError, match=r"no reply within 0\.3 s"):
        link.read_pose()
    assert 0.3 <= time.monotonic() - t0 < 2.0
    link.rmi.close()
    for s in (*held, session, connect):
        s.close()
