"""The simulated controller's RMI server, packet by packet against RMI-MAN as the project's
reference restates it (§1, §5.1): a raw client on loopback writes the packets by hand."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from rmi_peer import Raw, motion, rmi_cell
from waiting import until

from engine.wire import rmi_protocol as p


def _initialized(port: int) -> Raw:
    pc = Raw(port)
    assert pc.ask({"Command": "FRC_Initialize"}) == {"Command": "FRC_Initialize", "ErrorID": 0}
    return pc


def _here(pc: Raw) -> dict[str, float]:
    return pc.ask({"Command": "FRC_ReadCartesianPosition"})["Position"]


def test_connect_names_the_session_port_in_one_line_and_closes() -> None:
    with rmi_cell() as (_, _, server):
        for name in ("FRC_Connect", "FRC_Connect_STMO"):
            pc = Raw(server.port, connect=False)
            pc.send(b'{"Communication": "' + name.encode() + b'"}\r\n')  # json.dumps spacing
            line = pc.line()
            assert json.loads(line) == {
                "Communication": name,
                "ErrorID": 0,
                "PortNumber": server.session_port,
                "MajorVersion": 9,
                "MinorVersion": 0,
            }
            assert pc.buffer == b"" and pc.closed()  # one line, then the controller closes


def test_one_remote_device_at_a_time_and_no_session_without_a_connect() -> None:
    with rmi_cell() as (_, _, server):
        intruder = Raw(server.session_port, connect=False)  # no FRC_Connect granted this
        assert intruder.closed()
        pc = Raw(server.port)
        assert pc.ask({"Command": "FRC_GetStatus"})["ErrorID"] == 0
        second = Raw(server.port, connect=False)
        reply = second.ask({"Communication": "FRC_Connect"})
        assert reply["ErrorID"] == p.ALREADY_CONNECTED == 2556954
        pc.ask({"Communication": "FRC_Disconnect"})
        assert pc.closed()
        until(lambda: server.session is None, 3.0)
        assert Raw(server.port).ask({"Command": "FRC_GetStatus"})["ErrorID"] == 0


def test_status_and_replies_carry_error_id_and_echo_what_clients_match_on() -> None:
    with rmi_cell() as (_, _, server):
        pc = Raw(server.port)
        status = pc.ask({"Command": "FRC_GetStatus"})
        assert status == {
            "Command": "FRC_GetStatus",
            "ErrorID": 0,
            "ServoReady": 1,
            "TPMode": 0,
            "RMIMotionStatus": 0,
            "ProgramStatus": 0,
            "SingleStepMode": 0,
            "NumberUTool": 10,
            "NextSequenceID": 1,
            "NumberUFrame": 9,
            "Override": 100,
        }
        unwritten = pc.ask({"Command": "FRC_ReadPositionRegister", "RegisterNumber": 7})
        assert unwritten["ErrorID"] == p.INVALID_PR and unwritten["RegisterNumber"] == 7
        assert set(unwritten["Position"]) >= set(p.XYZWPR)  # the fields kept, zero
        errors = pc.ask({"Command": "FRC_ReadError", "Count": 3})
        assert errors["Count"] == 3 and errors["ErrorData3"] == "No Error"
        assert pc.ask({"Command": "FRC_ReadError", "Count": 6})["ErrorID"] == p.INVALID_VALUE
        tool = pc.ask({"Command": "FRC_ReadUToolData", "FrameNumber": 1})  # fanuc_ucl's key
        assert tool["UToolNumber"] == tool["ToolNumber"] == 1
        assert tool["Frame"]["x"] == tool["Frame"]["X"]
        din = pc.ask({"Command": "FRC_ReadDIN", "PortNumber": 12})
        assert din == {"Command": "FRC_ReadDIN", "ErrorID": 0, "PortNumber": 12, "PortValue": 0}
        assert pc.ask({"Command": "FRC_Fly"})["ErrorID"] == p.INVALID_COMMAND
        assert pc.ask({"Command": "FRC_SetOverRide", "Value": 0})["ErrorID"] == 2556933


def test_positions_are_held_as_32_bit_reals() -> None:
    with rmi_cell() as (cell, _, server):
        pc = Raw(server.port)
        x = 123.456789012345
        here = _here(pc) | {"X": x}
        config = {"UToolNumber": 1, "UFrameNumber": 1}
        written = pc.ask(
            {
                "Command": "FRC_WritePositionRegister",
                "RegisterNumber": 3,
                "Configuration": config,
                "Position": here,
            }
        )
        assert written == {
            "Command": "FRC_WritePositionRegister",
            "ErrorID": 0,
            "RegisterNumber": 3,
        }
        back = pc.ask({"Command": "FRC_ReadPositionRegister", "RegisterNumber": 3})
        assert back["Position"]["X"] == float(np.float32(x)) != x
        assert cell.controller.registers[3].T_U_T[0, 3] == pytest.approx(x * 1e-3, abs=1e-7)


def test_an_instruction_is_answered_once_it_has_executed_and_commands_meanwhile() -> None:
    with rmi_cell() as (cell, _, server):
        pc = _initialized(server.port)
        target = _here(pc)
        target["X"] += 20.0
        t0 = time.monotonic()
        pc.send(motion(1, target, speed=100.0))  # 20 mm at 100 mm/s: 0.2 s and more
        status = pc.read()  # nothing else was asked: the motion's reply is all that can come
        assert status == {"Instruction": "FRC_LinearMotion", "ErrorID": 0, "SequenceID": 1}
        assert time.monotonic() - t0 >= 0.2
        assert not cell.controller.moving
        assert _here(pc)["X"] == pytest.approx(target["X"], abs=2e-3)
        pc.send(motion(2, target | {"X": target["X"] - 20.0}, speed=50.0))
        assert pc.ask({"Command": "FRC_GetStatus"})["Command"] == "FRC_GetStatus"  # first
        assert pc.read(timeout=3.0)["SequenceID"] == 2


def test_a_wrong_sequence_id_puts_rmi_in_hold_until_reset() -> None:
    with rmi_cell() as (_, _, server):
        pc = _initialized(server.port)
        wait = {"Instruction": "FRC_WaitTime", "Time": 0.0}
        assert pc.ask(wait | {"SID": 1}) == {
            "Instruction": "FRC_WaitTime",
            "ErrorID": 0,
            "SequenceID": 1,
        }
        assert pc.ask(wait | {"SequenceID": 5})["ErrorID"] == p.BAD_SEQUENCE == 2556957
        assert pc.ask(wait | {"SequenceID": 2})["ErrorID"] == p.IN_HOLD == 2556952
        assert pc.ask({"Command": "FRC_Reset"})["ErrorID"] == 0
        assert pc.ask(wait | {"SequenceID": 2})["ErrorID"] == 0
        assert pc.ask({"Command": "FRC_GetStatus"})["NextSequenceID"] == 3
        pc.ask({"Command": "FRC_Abort"})
        pc.ask({"Command": "FRC_Initialize"})  # a new RMI_MOVE: 1 again, or carrying on
        assert pc.ask({"Command": "FRC_GetStatus"})["NextSequenceID"] == 1
        assert pc.ask(wait | {"SequenceID": 3})["ErrorID"] == 0  # fanuc_ucl carries on
        assert pc.ask(wait | {"SequenceID": 1})["ErrorID"] == p.BAD_SEQUENCE


def test_at_most_eight_instructions_in_flight() -> None:
    with rmi_cell() as (_, _, server):
        pc = _initialized(server.port)
        for sid in range(1, 9):
            pc.send({"Instruction": "FRC_WaitTime", "SequenceID": sid, "Time": 0.05})
        ninth = pc.ask({"Instruction": "FRC_WaitTime", "SequenceID": 9, "Time": 0.05})
        # Either the 9th was refused while eight were queued, or the first had executed.
        if ninth.get("SequenceID") == 9:
            assert ninth["ErrorID"] == p.BUFFER_FULL == 2556956
            replies = [pc.read()["SequenceID"] for _ in range(8)]
        else:
            pytest.fail(f"a reply before the 9th's: {ninth}")
        assert replies == list(range(1, 9))
        assert pc.ask({"Instruction": "FRC_WaitTime", "SequenceID": 9, "Time": 0.0})["ErrorID"] == 0


def test_an_alarm_pushes_system_fault_and_pauses_until_reset_and_continue() -> None:
    with rmi_cell() as (cell, peer, server):
        pc = _initialized(server.port)
        target = _here(pc)
        target["Y"] += 60.0
        pc.send(motion(1, target, speed=100.0))
        until(lambda: cell.controller.moving, 2.0)
        with peer.lock:
            cell.controller.estop()
        assert pc.read() == {"Communication": "FRC_SystemFault", "SequenceID": 1}
        status = pc.ask({"Command": "FRC_GetStatus"})
        assert status["ServoReady"] == 0 and status["ProgramStatus"] == 1
        assert pc.ask({"Command": "FRC_ReadError"})["ErrorData"] == "SRVO-001 Operator panel E-stop"
        assert pc.ask({"Command": "FRC_Continue"})["ErrorID"] == p.CANNOT_RESUME
        assert pc.ask({"Command": "FRC_Reset"})["ErrorID"] == 0
        assert pc.ask({"Command": "FRC_Continue"})["ErrorID"] == 0
        assert pc.read(timeout=5.0) == {
            "Instruction": "FRC_LinearMotion",
            "ErrorID": 0,
            "SequenceID": 1,
        }
        assert _here(pc)["Y"] == pytest.approx(target["Y"], abs=2e-3)  # resumed to its end


def test_abort_stops_the_motion_and_drops_what_is_queued_unanswered() -> None:
    with rmi_cell() as (cell, _, server):
        pc = _initialized(server.port)
        target = _here(pc)
        target["Z"] += 50.0
        pc.send(motion(1, target, speed=50.0))
        pc.send({"Instruction": "FRC_WaitTime", "SequenceID": 2, "Time": 0.1})
        until(lambda: cell.controller.moving, 2.0)
        assert pc.ask({"Command": "FRC_Abort"}) == {"Command": "FRC_Abort", "ErrorID": 0}
        until(lambda: not cell.controller.moving, 1.0)
        with pytest.raises(TimeoutError):
            pc.read(timeout=0.5)  # no reply for either instruction
        status = pc.ask({"Command": "FRC_GetStatus"})
        assert (status["RMIMotionStatus"], status["ProgramStatus"]) == (0, 2)
        assert pc.ask({"Command": "FRC_Abort"})["ErrorID"] == p.COMMAND_FAIL == 2556942
        refused = pc.ask({"Instruction": "FRC_WaitTime", "SequenceID": 3, "Time": 0.0})
        assert refused["ErrorID"] == p.NOT_RUNNING  # instructions need FRC_Initialize


def test_pause_holds_and_continue_resumes_to_the_same_end() -> None:
    with rmi_cell() as (cell, _, server):
        pc = _initialized(server.port)
        start = _here(pc)
        target = start | {"X": start["X"] - 40.0}
        pc.send(motion(1, target, speed=80.0))
        until(lambda: cell.controller.moving, 2.0)
        assert pc.ask({"Command": "FRC_Pause"})["ErrorID"] == 0
        until(lambda: not cell.controller.moving, 1.0)
        held = _here(pc)["X"]
        time.sleep(0.2)
        assert _here(pc)["X"] == held and target["X"] < held < start["X"]
        assert pc.ask({"Command": "FRC_Continue"})["ErrorID"] == 0
        assert pc.read(timeout=5.0)["SequenceID"] == 1
        assert _here(pc)["X"] == pytest.approx(target["X"], abs=2e-3)
        assert pc.ask({"Command": "FRC_Continue"})["ErrorID"] == p.NOT_PAUSED


def test_a_lost_session_aborts_rmi_move_and_says_so() -> None:
    with rmi_cell() as (cell, _, server):
        pc = _initialized(server.port)
        target = _here(pc)
        target["Y"] -= 50.0
        pc.send(motion(1, target, speed=50.0))
        until(lambda: cell.controller.moving, 2.0)
        pc.close()  # the PC dies mid-move
        until(lambda: not cell.controller.moving and server.session is None, 2.0)
        again = Raw(server.port)
        assert again.ask({"Command": "FRC_GetStatus"})["RMIMotionStatus"] == 0
        assert again.ask({"Command": "FRC_ReadError"})["ErrorData"].startswith("RMIT-025")
        assert again.ask({"Command": "FRC_Initialize"})["ErrorID"] == 0


def test_a_silent_session_is_terminated() -> None:
    with rmi_cell(idle_timeout=0.3) as (_, _, server):
        pc = Raw(server.port)
        assert pc.read(timeout=3.0) == {"Communication": "FRC_Terminate"}
        assert pc.closed()


def test_what_is_not_simulated_is_refused_by_an_error_id_and_holds() -> None:
    with rmi_cell() as (cell, _, server):
        pc = _initialized(server.port)
        call = pc.ask({"Instruction": "FRC_Call", "SequenceID": 1, "ProgramName": "X"})
        assert call["ErrorID"] == p.INVALID_PROGRAM  # only STREAM_MOTN can be called
        here = _here(pc)
        cr = motion(1, here) | {"TermType": "CR", "TermValue": 50}
        assert pc.ask({"Command": "FRC_Reset"})["ErrorID"] == 0
        assert pc.ask(cr)["ErrorID"] == p.INVALID_TERM_TYPE
        assert pc.ask({"Command": "FRC_Reset"})["ErrorID"] == 0
        offset = motion(1, here) | {"OffsetPRNumber": 2}
        assert pc.ask(offset)["ErrorID"] == p.INVALID_MOTION_OPTION
        assert not cell.controller.moving
