"""Bad input on the RMI wire: malformed, truncated, oversized and out-of-order packets are
answered with an error ID (or end the session), the robot never moves on one, the server
meets no defect and serves the next client."""

from __future__ import annotations

import json
import random
import socket

import numpy as np
import pytest
from rmi_peer import Raw, motion, rmi_cell

from engine.wire import rmi_protocol as p

SEED = 20261217


def _mutations(rng: random.Random, good: list[dict]) -> list[bytes]:
    """Packets broken in the ways a faulty client breaks them (seeded)."""
    out: list[bytes] = [
        b"\r\n",
        b"garbage\r\n",
        b"[1, 2, 3]\r\n",
        b'"FRC_GetStatus"\r\n',
        b"{}\r\n",
        b'{"Speed": 3, "Command": "FRC_GetStatus"}\r\n',  # the identifier not first
        b'{"Command": 7}\r\n',
        b'{"Command": "FRC_GetStatus"',  # truncated, then completed by the next line
        b"\r\n",
        b'{"Command": "FRC_SetOverRide", "Value": NaN}\r\n',
        b'{"Command": "FRC_SetOverRide", "Value": 1e999}\r\n',
        b'{"Command": "FRC_ReadDIN", "PortNumber": -1}\r\n',
        b'{"Command": "FRC_ReadDIN", "PortNumber": true}\r\n',
        b'{"Command": "FRC_ReadPositionRegister", "RegisterNumber": 1.5}\r\n',
        b'{"Command": "FRC_WriteUFrameData", "FrameNumber": 0, "Frame": {}}\r\n',
        b"\xff\xfe\x00\r\n",
        b"{" * 5000 + b"\r\n",
        b'{"Command": "' + b"A" * 10_000 + b'"}\r\n',  # beyond the line limit
        b'{"Instruction": "FRC_LinearMotion", "SequenceID": "one"}\r\n',
    ]
    for packet in good:
        text = json.dumps(packet).encode()
        cut = rng.randrange(1, len(text))
        out.append(text[:cut] + b"\r\n")  # truncated
        broken = dict(packet)
        key = rng.choice(list(broken)[1:]) if len(broken) > 1 else None
        if key is not None:
            broken[key] = rng.choice([None, "x", -1e300, [], {}, True, 1e308])
        out.append(json.dumps(broken).encode() + b"\r\n")
        del_key = dict(packet)
        if key is not None:
            del del_key[key]
        out.append(json.dumps(del_key).encode() + b"\r\n")
    for _ in range(200):
        out.append(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 60))) + b"\r\n")
    rng.shuffle(out)
    return out


def test_a_storm_of_bad_packets_moves_nothing_and_the_next_client_is_served() -> None:
    rng = random.Random(SEED)
    with rmi_cell() as (cell, peer, server):
        pc = Raw(server.port)
        here = pc.ask({"Command": "FRC_ReadCartesianPosition"})["Position"]
        away = here | {"X": here["X"] + 30.0}
        good = [
            motion(1, away),
            {"Instruction": "FRC_WaitTime", "SequenceID": 1, "Time": 0.1},
            {
                "Command": "FRC_WritePositionRegister",
                "RegisterNumber": 2,
                "Configuration": {"UToolNumber": 1, "UFrameNumber": 1},
                "Position": away,
            },
            {"Command": "FRC_SetUFrameUTool", "UFrameNumber": 1, "UToolNumber": 1},
            {"Command": "FRC_WriteUToolData", "ToolNumber": 2, "Frame": here},
        ]
        q0 = cell.controller.q_cmd.copy()
        sent = _mutations(rng, good)
        for data in sent:
            pc.send(data)
        # Instructions before FRC_Initialize are refused: nothing may have moved.
        pc.send({"Command": "FRC_GetStatus"})
        replies = []
        while True:
            reply = pc.read(timeout=5.0)
            replies.append(reply)
            if reply.get("Command") == "FRC_GetStatus" and "ServoReady" in reply:
                break
        assert all("ErrorID" in r for r in replies)
        assert any(r.get("ErrorID") == p.INVALID_TEXT for r in replies)
        assert np.array_equal(cell.controller.q_cmd, q0) and not cell.controller.moving
        assert server.internal_errors == []
        pc.close()
        # Garbage on the connect port too, then a client in order.
        for data in (b"\x00" * 100, b"{" * 5000 + b"\r\n", b'{"Command":"FRC_GetStatus"}\r\n'):
            with socket.create_connection(("127.0.0.1", server.port), timeout=3) as s:
                s.sendall(data)
                s.shutdown(socket.SHUT_WR)
                s.settimeout(3)
                s.recv(4096)
        nxt = Raw(server.port)
        assert nxt.ask({"Command": "FRC_Initialize"})["ErrorID"] == 0
        assert nxt.ask(motion(1, away))["ErrorID"] == 0  # the reply on completion
        assert cell.controller.current_pose()[0, 3] * 1e3 == pytest.approx(away["X"], abs=2e-3)
        assert server.internal_errors == []
        assert peer.alive


def test_bad_instructions_after_initialize_are_refused_and_never_move() -> None:
    rng = random.Random(SEED + 1)
    with rmi_cell() as (cell, _, server):
        pc = Raw(server.port)
        assert pc.ask({"Command": "FRC_Initialize"})["ErrorID"] == 0
        here = pc.ask({"Command": "FRC_ReadCartesianPosition"})["Position"]
        q0 = cell.controller.q_cmd.copy()
        for _ in range(60):
            packet = motion(1, here | {"X": here["X"] + 10.0})
            key = rng.choice(["Position", "Configuration", "Speed", "SpeedType", "TermType"])
            packet[key] = rng.choice([None, "x", -5, 1e9, {"X": "1"}, [], {"UToolNumber": 99}])
            reply = pc.ask(packet)
            assert reply["ErrorID"] != 0 and reply["SequenceID"] == 1
            assert pc.ask({"Command": "FRC_Reset"})["ErrorID"] == 0
        assert np.array_equal(cell.controller.q_cmd, q0)
        assert server.internal_errors == []
