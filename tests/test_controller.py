"""The simulated FANUC controller: motion, FINE stops, position registers, DPM, alarms."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from engine.cell.description import RP_PER_SIGMA
from engine.errors import ControllerAlarm, DpmRefused, RobotError
from engine.geometry import invert_transform, pose_from_xyzwpr_mmdeg
from engine.robot.controller import SimController, apply_offset
from engine.robot.joints import fanuc_to_urdf, urdf_to_fanuc
from engine.sim.cell import SimCell


def _cell(robot: str = "lrmate200ic", seed: int = 1) -> SimCell:
    cell = SimCell(robot, seed=seed)
    cell.set_tracking(False)  # controller-only tests
    return cell


def _wait_done(cell: SimCell, timeout: float = 10.0) -> float:
    t0 = cell.now
    while cell.controller.moving:
        cell.advance(cell.spec.controller.itp)
        assert cell.now - t0 < timeout, "move did not finish"
    return cell.now - t0


def _iso_rp(points: np.ndarray) -> float:
    """ISO 9283 RP: mean + 3 sd of the distances to the barycentre."""
    d = np.linalg.norm(points - points.mean(axis=0), axis=1)
    return float(d.mean() + 3 * d.std(ddof=1))


def test_rp_per_sigma_is_maxwell() -> None:
    rng = np.random.default_rng(0)
    d = np.linalg.norm(rng.normal(size=(400_000, 3)), axis=1)
    assert RP_PER_SIGMA == pytest.approx(d.mean() + 3 * d.std(), rel=2e-3)


def test_read_pose_is_nominal_fk_in_active_frames() -> None:
    cell = _cell()
    ctl = cell.controller
    expected = invert_transform(ctl.uframes[1]) @ ctl.arm.fk(ctl.q_servo) @ ctl.utools[1]
    np.testing.assert_allclose(ctl.current_pose(), expected, atol=1e-15)
    np.testing.assert_allclose(ctl.joints_fanuc(), cell.spec.home_joints, atol=1e-12)


@pytest.mark.parametrize("robot", ["lrmate200ic", "m20ia"])
def test_pr_moves_end_within_repeatability(robot: str) -> None:
    cell = _cell(robot, seed=3)
    ctl = cell.controller
    start = ctl.current_pose()
    target = start @ pose_from_xyzwpr_mmdeg([30, -20, 25, 2, -3, 5])
    ctl.write_register(1, target)
    ctl.write_register(2, start)
    arrivals_nominal, arrivals_true = [], []
    for _ in range(40):
        ctl.move_to_register(1, 0.25)
        _wait_done(cell)
        assert ctl.do[cell.spec.controller.io.do_done]
        # The encoders read the target: the stop error is on the load side.
        np.testing.assert_allclose(ctl.current_pose()[:3, 3], target[:3, 3], atol=2e-6)
        q_load = ctl.q_servo + ctl.stop_error
        arrivals_nominal.append((ctl.arm.fk(q_load) @ ctl.utools[1])[:3, 3])
        arrivals_true.append(cell.true_tool_pose()[:3, 3])
        ctl.move_to_register(2, 0.25)
        _wait_done(cell)
    rp = cell.spec.repeatability
    nominal = np.array(arrivals_nominal)
    # Every stop lands within a few σ of the nominal target, and the ISO figure is the datasheet's.
    target_B = (ctl.uframes[1] @ target)[:3, 3]
    assert np.max(np.linalg.norm(nominal - target_B, axis=1)) < 1.6 * rp
    assert _iso_rp(nominal) == pytest.approx(rp, rel=0.25)
    # The true arm is inaccurate but just as repeatable.
    assert _iso_rp(np.array(arrivals_true)) == pytest.approx(rp, rel=0.25)


def test_linear_move_timing_by_hand() -> None:
    cell = _cell()
    ctl, spec = cell.controller, cell.spec.controller
    start = ctl.current_pose()
    ctl.move_linear(start @ pose_from_xyzwpr_mmdeg([0, 0, -100, 0, 0, 0]), 0.1)
    duration = _wait_done(cell)
    # 100 mm at 100 mm/s, 4000 mm/s²: 1.025 s of interpolation, then servo lag to the in-position
    # band (a few time constants) and the settling time.
    t_interp = 0.1 / 0.1 + 0.1 / spec.linear_accel
    assert (
        t_interp + spec.settle_time < duration < t_interp + spec.settle_time + 10 * spec.servo_tau
    )
    np.testing.assert_allclose(ctl.current_pose()[2, 3], start[2, 3] + 0.1, atol=2e-6)


def test_servo_lag_is_speed_times_tau() -> None:
    cell = _cell()
    ctl, spec = cell.controller, cell.spec.controller
    start = ctl.current_pose()
    ctl.move_linear(start @ pose_from_xyzwpr_mmdeg([0, 250, 0, 0, 0, 0]), 0.2)
    cell.advance(1.0)  # cruising at 200 mm/s
    cmd = ctl.arm.fk(ctl.q_cmd)[:3, 3]
    act = ctl.arm.fk(ctl.q_servo)[:3, 3]
    # A first-order servo follows a ramp with a lag of v·τ (discretised: v·(τ − itp/2) to v·τ).
    lag = np.linalg.norm(cmd - act)
    assert 0.2 * (spec.servo_tau - spec.itp) < lag < 0.2 * spec.servo_tau * 1.05


def test_joint_speed_limit_slows_the_move(lrmate_spec) -> None:
    # Joints at a tenth of their rated speed: J6 (72°/s) cannot follow a 360°/s tool rotation.
    spec = replace(
        lrmate_spec, controller=replace(lrmate_spec.controller, joint_speed_fraction=0.1)
    )
    cell = SimCell(spec, seed=1)
    cell.set_tracking(False)
    ctl = cell.controller
    start = ctl.current_pose()
    ctl.move_linear(start @ pose_from_xyzwpr_mmdeg([0, 0, 0, 0, 0, 170]), 2.0)  # J6 turns 170°
    q_prev, peak = ctl.q_cmd.copy(), np.zeros(6)
    while ctl.moving:
        cell.advance(cell.spec.controller.itp)
        dj = urdf_to_fanuc(ctl.q_cmd - q_prev)  # the FANUC axes' speeds are limited
        peak = np.maximum(peak, np.abs(dj) / cell.spec.controller.itp)
        q_prev = ctl.q_cmd.copy()
    assert np.all(peak <= ctl.v_joint * 1.02)
    assert peak[5] > 0.9 * ctl.v_joint[5]  # J6 leads, at its limit


def test_out_of_reach_alarm_and_no_motion() -> None:
    cell = _cell()
    ctl = cell.controller
    q0 = ctl.q_servo.copy()
    far = ctl.current_pose() @ pose_from_xyzwpr_mmdeg([0, 0, -900, 0, 0, 0])
    with pytest.raises(ControllerAlarm) as err:
        ctl.move_linear(far, 0.1)
    assert err.value.code == "MOTN-018"
    cell.advance(0.2)
    np.testing.assert_array_equal(ctl.q_servo, q0)
    with pytest.raises(ControllerAlarm, match="reset"):  # alarm holds until RESET
        ctl.move_linear(ctl.current_pose(), 0.1)
    ctl.reset()
    ctl.move_linear(ctl.current_pose() @ pose_from_xyzwpr_mmdeg([0, 0, -5, 0, 0, 0]), 0.1)


def test_joint_limit_alarm() -> None:
    ctl = _cell().controller
    q = ctl.q_cmd.copy()
    q[0] = np.radians(175)  # J1 limit is ±170°
    with pytest.raises(ControllerAlarm) as err:
        ctl.move_joint(q)
    assert err.value.code == "MOTN-017" and "J1" in err.value.message
    assert "allowed -170.000 to 170.000 deg" in err.value.message


def test_joint_limits_are_checked_in_the_fanuc_axes() -> None:
    """Every axis at each end of its range: inside by 1e-9 rad passes, outside by as much
    raises MOTN-017 naming that axis; J3 is the FANUC angle (J3 − J2 of the URDF)."""
    ctl = _cell().controller
    home = urdf_to_fanuc(ctl.q_cmd)
    for k in range(6):
        for limit, sign in ((ctl.arm.lower[k], -1.0), (ctl.arm.upper[k], 1.0)):
            j = home.copy()
            j[k] = limit - sign * 1e-9
            ctl._check_limits(fanuc_to_urdf(j))
            j[k] = limit + sign * 1e-9
            with pytest.raises(ControllerAlarm) as err:
                ctl._check_limits(fanuc_to_urdf(j))
            assert err.value.code == "MOTN-017" and f"J{k + 1} = " in err.value.message
            ctl.reset()


def test_singularity_alarm() -> None:
    cell = _cell()
    ctl = cell.controller
    # Straighten the wrist to J5 = -0.05° along a linear path: reachable, but the path ends
    # next to the wrist singularity.
    q_sing = fanuc_to_urdf(np.radians([0, 10, -20, 0, -0.05, 0]))
    T_U_T = invert_transform(ctl.uframes[1]) @ ctl.arm.fk(q_sing) @ ctl.utools[1]
    q0 = ctl.q_servo.copy()
    with pytest.raises(ControllerAlarm) as err:
        ctl.move_linear(T_U_T, 0.1)
    assert err.value.code == "MOTN-023"
    cell.advance(0.1)
    np.testing.assert_array_equal(ctl.q_servo, q0)  # refused before moving


def test_estop_stops_at_once() -> None:
    cell = _cell()
    ctl = cell.controller
    ctl.move_linear(ctl.current_pose() @ pose_from_xyzwpr_mmdeg([0, 200, 0, 0, 0, 0]), 0.2)
    cell.advance(0.5)
    ctl.estop()
    assert ctl.alarm is not None and ctl.alarm.code == "SRVO-001"
    q_at_stop = ctl.q_cmd.copy()
    cell.advance(0.5)
    np.testing.assert_array_equal(ctl.q_cmd, q_at_stop)
    assert not ctl.moving


def test_dpm_offset_moves_the_tool_in_the_user_frame() -> None:
    cell = _cell()
    ctl = cell.controller
    before = ctl.current_pose()
    ctl.dpm_enable()
    offset = np.array([1e-3, -0.5e-3, 0.2e-3, np.radians(0.05), 0.0, np.radians(-0.1)])
    ctl.dpm_write(offset)
    cmd_prev = (ctl.arm.fk(ctl.q_cmd) @ ctl.utools[1])[:3, 3]
    for _ in range(100):
        cell.advance(cell.spec.controller.itp)
        cmd = (ctl.arm.fk(ctl.q_cmd) @ ctl.utools[1])[:3, 3]
        # The command never moves more than the per-period limit on an axis (in UF = World here).
        per_axis = np.abs(ctl.uframes[1][:3, :3].T @ (cmd - cmd_prev))
        assert np.all(per_axis <= ctl.dpm.per_itp[:3] * 1.001 + 1e-6)
        cmd_prev = cmd
    assert ctl.dpm.consumed
    np.testing.assert_allclose(ctl.current_pose(), apply_offset(before, offset), atol=2e-7)
    ctl.dpm_disable()
    cell.advance(0.2)  # the robot stays where the offsets took it
    np.testing.assert_allclose(ctl.current_pose(), apply_offset(before, offset), atol=2e-7)


def test_bad_input_refused() -> None:
    ctl = _cell().controller
    with pytest.raises(RobotError, match="finite"):
        ctl.write_register(1, np.full((4, 4), np.nan))
    with pytest.raises(RobotError, match="not written"):
        ctl.move_to_register(7, 0.1)
    with pytest.raises(RobotError, match="speed"):
        ctl.move_linear(ctl.current_pose(), 0.0)
    with pytest.raises(RobotError, match="speed"):
        ctl.move_linear(ctl.current_pose(), float("nan"))
    with pytest.raises(RobotError, match="user frame number"):
        ctl.set_user_frame(12, np.eye(4))
    with pytest.raises(RobotError, match=r"UFRAME\[2\].*finite"):
        ctl.set_user_frame(2, np.full((4, 4), np.nan))
    with pytest.raises(RobotError, match="orthonormal"):
        ctl.set_tool_frame(2, np.diag([2.0, 1.0, 1.0, 1.0]))
    with pytest.raises(RobotError, match=r"linear move target.*finite"):
        ctl.move_linear(np.full((4, 4), np.inf), 0.1)
    with pytest.raises(RobotError, match="finite"):
        ctl.move_joint(np.full(6, np.nan))
    assert not ctl.moving and ctl.alarm is None


def test_controller_is_independent_of_the_cell(lrmate, lrmate_spec) -> None:
    ctl = SimController(
        lrmate_spec.controller,
        lrmate,
        fanuc_to_urdf(lrmate_spec.home_joints),
        0.0,
        np.random.default_rng(0),
    )
    ctl.move_joint(fanuc_to_urdf(np.radians([10, 10, -20, 0, -70, 0])))
    while ctl.moving:
        ctl.step()
    np.testing.assert_allclose(
        ctl.joints_fanuc(),
        np.radians([10, 10, -20, 0, -70, 0]),
        atol=lrmate_spec.controller.inpos_tolerance,
    )


# -- DPM state and its invariant: no jump beyond the per-period limit, whatever the sequence ----


def _max_tcp_step(cell: SimCell, ticks: int) -> float:
    """Largest move of the commanded TCP in one interpolation period over ``ticks`` periods."""
    ctl = cell.controller
    prev = ctl._tool_in_world(ctl.q_cmd)[:3, 3]
    worst = 0.0
    for _ in range(ticks):
        cell.advance(cell.spec.controller.itp)
        now = ctl._tool_in_world(ctl.q_cmd)[:3, 3]
        worst = max(worst, float(np.linalg.norm(now - prev)))
        prev = now
    return worst


def _offset_5mm(cell: SimCell) -> None:
    ctl = cell.controller
    ctl.dpm_enable()
    ctl.dpm_write(np.array([5e-3, 0, 0, 0, 0, 0]))
    cell.advance(0.5)
    assert ctl.dpm.consumed


def test_alarm_ends_tracking_without_a_jump() -> None:
    cell = _cell()
    ctl = cell.controller
    _offset_5mm(cell)
    held = ctl.current_pose()
    ctl.estop()
    assert not ctl.dpm.enabled
    with pytest.raises(DpmRefused, match="alarm"):
        ctl.dpm_write(np.zeros(6))
    ctl.reset()
    ctl.dpm_enable()
    ctl.dpm_write(np.array([0.1e-3, 0, 0, 0, 0, 0]))
    limit = np.linalg.norm(ctl.dpm.per_itp[:3])
    assert _max_tcp_step(cell, 60) <= limit * 1.01
    moved = ctl.current_pose()[:3, 3] - held[:3, 3]
    np.testing.assert_allclose(np.linalg.norm(moved), 0.1e-3, atol=2e-6)


def test_refused_move_under_dpm_does_not_double_the_offset() -> None:
    cell = _cell()
    ctl = cell.controller
    _offset_5mm(cell)
    ctl.write_register(1, ctl.current_pose() @ pose_from_xyzwpr_mmdeg([0, 0, -2000, 0, 0, 0]))
    with pytest.raises(ControllerAlarm):
        ctl.move_to_register(1, 0.1)
    ctl.reset()
    ctl.dpm_enable()
    ctl.dpm_write(np.array([0.01e-3, 0, 0, 0, 0, 0]))
    assert _max_tcp_step(cell, 40) < 0.05e-3


def test_dpm_state_changes_refused_when_they_would_break_the_command() -> None:
    cell = _cell()
    ctl = cell.controller
    ctl.dpm_enable()
    with pytest.raises(DpmRefused, match="already active"):
        ctl.dpm_enable()
    with pytest.raises(RobotError, match="frames can only be changed"):
        ctl.select_frames(1, 1)
    with pytest.raises(RobotError, match="DPM tracking is active"):
        ctl.move_joint(ctl.q_cmd)
    ctl.move_linear(ctl.current_pose() @ pose_from_xyzwpr_mmdeg([0, 20, 0, 0, 0, 0]), 0.1)
    cell.advance(0.05)
    with pytest.raises(DpmRefused, match="during motion"):
        ctl.dpm_disable()
    _wait_done(cell)
    ctl.dpm_disable()
    ctl.move_joint(ctl.q_cmd + np.radians([5, 0, 0, 0, 0, 0]))
    with pytest.raises(DpmRefused, match="joint move"):
        ctl.dpm_enable()


def test_modal_dpm_offset_rides_along_a_linear_move() -> None:
    cell = _cell()
    ctl = cell.controller
    _offset_5mm(cell)
    start = ctl.current_pose()
    target = start @ pose_from_xyzwpr_mmdeg([0, 30, 0, 0, 0, 0])
    ctl.move_linear(target, 0.1)
    assert _max_tcp_step(cell, 200) < 0.1 * 0.008 * 1.05  # no jump at the start
    _wait_done(cell)
    # Modal DPM: the path's end is offset too.
    np.testing.assert_allclose(ctl.current_pose(), apply_offset(target, ctl.dpm.total), atol=2e-6)


def test_pr_frame_mismatch_refused() -> None:
    ctl = _cell().controller
    ctl.write_register(4, ctl.current_pose())
    ctl.set_user_frame(2, np.eye(4))
    ctl.select_frames(2, 1)
    with pytest.raises(RobotError, match="frame mismatch: written in UF1/UT1, active UF2/UT1"):
        ctl.move_to_register(4, 0.1)


def test_numbers_must_be_integers() -> None:
    ctl = _cell().controller
    with pytest.raises(RobotError, match=r"allowed integers 1\.\.9"):
        ctl.set_user_frame(1.5, np.eye(4))  # type: ignore[arg-type]
    with pytest.raises(RobotError, match=r"allowed integers 1\.\.100"):
        ctl.write_register(True, np.eye(4))  # type: ignore[arg-type]


def test_joint_move_then_cartesian_motion_does_not_jump() -> None:
    cell = _cell()
    ctl = cell.controller
    ctl.move_joint(fanuc_to_urdf(np.radians([20, 10, -20, 0, -60, 0])))
    _wait_done(cell)
    ctl.dpm_enable()
    ctl.dpm_write(np.array([1e-5, 0, 0, 0, 0, 0]))
    assert _max_tcp_step(cell, 20) < 0.05e-3
    ctl.dpm_disable()
    ctl.move_linear(ctl.current_pose(), 0.1)
    assert _max_tcp_step(cell, 40) < 1e-5


def test_fanuc_j3_speed_limited_in_a_joint_move() -> None:
    cell = _cell()
    ctl = cell.controller
    itp = cell.spec.controller.itp
    ctl.move_joint(fanuc_to_urdf(np.radians([0, 50, -100, 0, -70, 0])))
    q_prev, peak = ctl.q_cmd.copy(), np.zeros(6)
    while ctl.moving:
        cell.advance(itp)
        peak = np.maximum(peak, np.abs(urdf_to_fanuc(ctl.q_cmd - q_prev)) / itp)
        q_prev = ctl.q_cmd.copy()
    assert np.all(peak <= ctl.v_joint * 1.001)


def test_dpm_into_the_wrist_singularity_alarms() -> None:
    cell = _cell()
    ctl = cell.controller
    ctl.move_joint(fanuc_to_urdf(np.radians([0, 10, -20, 0.5, -3, 0])))
    _wait_done(cell)
    ctl.dpm_enable()
    itp = cell.spec.controller.itp
    q_prev = ctl.q_cmd.copy()
    for _ in range(2000):
        if ctl.alarm is not None:
            break
        if ctl.dpm.consumed:
            # Turn the tool about J5's axis, toward J5 = 0, in user-frame WPR increments.
            J = ctl.arm.jacobian(ctl.q_cmd)
            w = J[3:, 4] / np.linalg.norm(J[3:, 4])
            w_U = ctl.uframes[1][:3, :3].T @ w
            ctl.dpm_write(np.concatenate([np.zeros(3), np.radians(0.02) * w_U]))
        cell.advance(itp)
        dj = urdf_to_fanuc(ctl.q_cmd - q_prev)
        assert np.all(np.abs(dj) <= ctl.v_joint * itp * 1.06)  # never beyond the speed limits
        q_prev = ctl.q_cmd.copy()
    assert ctl.alarm is not None and ctl.alarm.code == "MOTN-023"


@pytest.mark.parametrize("speed", ["fast", None, True, -0.1])
def test_speed_must_be_a_number(speed: object) -> None:
    ctl = _cell().controller
    with pytest.raises(RobotError, match="speed"):
        ctl.move_linear(ctl.current_pose(), speed)  # type: ignore[arg-type]


def _tracking(cell: SimCell) -> bool:
    io = cell.spec.controller.io
    return cell.controller.dpm.enabled and bool(cell.controller.do.get(io.do_ready, False))


def test_the_tp_programs_watchdog_ends_tracking_when_the_pc_falls_silent() -> None:
    # The PC starts tracking and then dies (no heartbeat): after the cell's timeout (3 s) the
    # TP program ends tracking (DPM off, DO ready off) and does not start again while
    # DI[start] stays on; a toggled heartbeat keeps it tracking as long as it goes on.
    cell = SimCell("lrmate200ic", seed=0)
    ctl, io = cell.controller, cell.spec.controller.io
    timeout = cell.spec.controller.heartbeat_timeout
    assert timeout == pytest.approx(3.0)
    ctl.di[io.di_start] = True
    cell.advance(0.05)
    assert _tracking(cell)
    beat = False
    for _ in range(int(2 * timeout / 0.03)):  # 6 s of a PC alive: a toggle every 30 ms
        beat = not beat
        ctl.di[io.di_heartbeat] = beat
        cell.advance(0.03)
        assert _tracking(cell)
    cell.advance(timeout - 0.05)  # silent, just short of the timeout
    assert _tracking(cell)
    cell.advance(0.1)
    assert not ctl.dpm.enabled and not ctl.do.get(io.do_ready, False)
    cell.advance(5.0)  # DI[start] still on: the program waits for it to drop first
    assert not _tracking(cell)
    ctl.di[io.di_start] = False
    cell.advance(0.05)
    ctl.di[io.di_start] = True
    cell.advance(0.05)
    assert _tracking(cell)  # a fresh start is answered


def test_a_hold_while_tracking_waits_for_the_start_signal_to_drop() -> None:
    cell = SimCell("lrmate200ic", seed=0)
    ctl, io = cell.controller, cell.spec.controller.io
    ctl.di[io.di_start] = True
    cell.advance(0.05)
    assert _tracking(cell)
    ctl.hold()
    cell.advance(0.5)
    assert not _tracking(cell) and not ctl.moving
