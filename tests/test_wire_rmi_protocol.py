"""RMI's framing and fields as RMI-MAN gives them: lines ended by CR LF, the identifier key
first, the abbreviations, ErrorID = 2556928 + the RMIT number, positions as 32-bit REALs."""

from __future__ import annotations

import numpy as np
import pytest

from engine.geometry import pose_from_xyzwpr_mmdeg
from engine.wire import rmi_protocol as p


def test_lines_split_on_crlf_or_lf_and_a_long_one_is_refused_once() -> None:
    splitter = p.LineSplitter(max_line=16)
    assert list(splitter.feed(b'{"a":1}\r\n{"b"')) == [b'{"a":1}']
    assert list(splitter.feed(b":2}\n")) == [b'{"b":2}']
    out = list(splitter.feed(b"x" * 40))
    assert len(out) == 1 and isinstance(out[0], p.LineTooLong)
    assert list(splitter.feed(b"y" * 40)) == []  # the same line: reported once
    assert list(splitter.feed(b"z\r\nok\r\n")) == [b"ok"]  # its end dropped, the next kept


def test_packets_are_compact_json_lines_with_the_identifier_first() -> None:
    data = p.encode({"Command": "FRC_GetStatus", "ErrorID": 0})
    assert data == b'{"Command":"FRC_GetStatus","ErrorID":0}\r\n'
    packet = p.parse(b'{"Instruction": "FRC_WaitTime", "SID": 4, "Time": 1}')
    assert packet == {"Instruction": "FRC_WaitTime", "SequenceID": 4, "Time": 1}
    config = p.parse(b'{"Command":"X","Configuration":{"UTNum":2,"UFNum":3,"T4":1}}')
    assert config["Configuration"] == {"UToolNumber": 2, "UFrameNumber": 3, "Turn4": 1}
    for bad in (b'{"Speed":1,"Command":"X"}', b"[]", b"{}", b'{"Command":1}', b"\xff", b"NaN"):
        with pytest.raises(p.PacketError) as refused:
            p.parse(bad)
        assert refused.value.error_id == 2556950  # RMIT-022 Invalid Text String


def test_error_ids_are_the_rmit_numbers_offset() -> None:
    assert p.BAD_SEQUENCE == 2556928 + 29 and p.BUFFER_FULL == 2556928 + 28
    assert p.error_text(2556957) == "RMIT-029 Invalid sequence ID number. (ErrorID 2556957)"
    assert p.error_text(7015).endswith("(ErrorID 7015)")


def test_a_position_is_held_as_reals_and_read_in_either_case() -> None:
    T = pose_from_xyzwpr_mmdeg([1234.56789, -0.1, 500.0, 179.9, -45.123456, 90.0])
    fields = p.position_fields(T)
    assert fields["X"] == float(np.float32(1234.56789)) and fields["Ext1"] == 0.0
    back = p.position_pose(fields)
    assert np.abs(back[:3, 3] - T[:3, 3]).max() < 1e-7  # [m] a REAL near 1.2 m: 6e-8 m
    lower = p.position_pose({k.lower(): v for k, v in fields.items() if k in p.XYZWPR})
    assert np.array_equal(lower, back)
    with pytest.raises(p.PacketError, match="Ext2 must be 0"):
        p.position_pose(fields | {"Ext2": 1.0})
    with pytest.raises(p.PacketError, match="W must be a number"):
        p.position_pose(fields | {"W": "0"})
