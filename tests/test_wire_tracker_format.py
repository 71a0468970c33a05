"""The tracker's wire format: frames of the simulated tracker round-trip bit for bit, the
header's bytes are the documented ones, and bytes that are no frame are refused by name."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from engine.sim.cell import SimCell
from engine.sim.links import SimTrackerStream
from engine.tracker.frame import ModelMeasurement, TrackerFrame
from engine.wire.tracker_format import (
    HEADER,
    MAX_MODELS,
    MAX_PAYLOAD,
    WireFormatError,
    decode_frame,
    encode_frame,
    read_header,
)


def _frames(n: int = 20) -> list[TrackerFrame]:
    stream = SimTrackerStream(SimCell("lrmate200ic", seed=3))
    return [stream.next_frame() for _ in range(n)]


def _same(a: TrackerFrame, b: TrackerFrame) -> None:
    assert (a.index, a.t_exposure) == (b.index, b.t_exposure) and a.models.keys() == b.models.keys()
    for name, m in a.models.items():
        n = b.models[name]
        assert (m.T_C_M is None) == (n.T_C_M is None) and m.lost_reason == n.lost_reason
        if m.T_C_M is not None:
            assert m.T_C_M.tobytes() == n.T_C_M.tobytes()  # bit for bit (the frozen guard)
        assert np.array_equal(m.states, n.states) and m.states.dtype == n.states.dtype
        assert np.array_equal(m.points_C, n.points_C, equal_nan=True)
        assert np.array_equal(m.rms_residual, n.rms_residual, equal_nan=True)


def test_the_simulated_trackers_frames_round_trip_bit_for_bit() -> None:
    for frame in _frames():
        message = encode_frame(frame)
        length = read_header(message[: HEADER.size])
        assert length == len(message) - HEADER.size
        back = decode_frame(message[HEADER.size :], t_delivery=frame.t_delivery + 1.0)
        _same(frame, back)
        assert back.t_delivery == frame.t_delivery + 1.0  # the receiver's clock, not sent


def test_the_header_is_the_documented_bytes() -> None:
    frame = _frames(1)[0]
    message = encode_frame(frame)
    assert message[:4] == b"DPCT"
    assert struct.unpack("<HHI", message[4:12]) == (1, 1, len(message) - 12)
    # The payload starts with the index (u64) and the exposure time (f64), little-endian.
    assert struct.unpack("<Qd", message[12:28]) == (frame.index, frame.t_exposure)


def test_a_lost_model_and_a_nan_pose_travel_as_they_are() -> None:
    frame = _frames(1)[0]
    tool = frame.models["tool"]
    T = tool.T_C_M.copy()
    T[0, 3] = np.nan
    lost = ModelMeasurement(
        "workpiece", None, float("nan"), frame.models["workpiece"].states,
        np.full_like(frame.models["workpiece"].points_C, np.nan), "occluded: 3 targets left",
    )  # fmt: skip
    nan_tool = ModelMeasurement("tool", T, tool.rms_residual, tool.states, tool.points_C, None)
    odd = TrackerFrame(7, 1.25, 1.28, {"tool": nan_tool, "workpiece": lost})
    _same(odd, decode_frame(encode_frame(odd)[HEADER.size :], 1.28))


@pytest.mark.parametrize(
    ("header", "field"),
    [
        (b"XPCT" + struct.pack("<HHI", 1, 1, 10), "magic"),
        (b"DPCT" + struct.pack("<HHI", 2, 1, 10), "version"),
        (b"DPCT" + struct.pack("<HHI", 1, 9, 10), "kind"),
        (b"DPCT" + struct.pack("<HHI", 1, 1, MAX_PAYLOAD + 1), "payload length"),
        (b"DPCT" + struct.pack("<HH", 1, 1), "header"),
    ],
)
def test_a_header_that_is_not_this_formats_is_refused_by_name(header: bytes, field: str) -> None:
    with pytest.raises(WireFormatError, match=f"^{field}"):
        read_header(header)


def test_every_cut_and_every_extra_byte_is_refused_never_misread() -> None:
    payload = encode_frame(_frames(1)[0])[HEADER.size :]
    for n in range(len(payload)):
        with pytest.raises(WireFormatError):
            decode_frame(payload[:n], 0.0)
    with pytest.raises(WireFormatError, match="beyond the frame's last model"):
        decode_frame(payload + b"\0", 0.0)


def test_random_bytes_are_refused_or_read_as_a_frame_never_a_crash() -> None:
    rng = np.random.default_rng(11)
    payload = bytearray(encode_frame(_frames(1)[0])[HEADER.size :])
    for _ in range(2000):
        corrupt = bytearray(payload)
        for i in rng.integers(0, len(corrupt), rng.integers(1, 6)):
            corrupt[i] = int(rng.integers(0, 256))
        try:
            decode_frame(bytes(corrupt), 0.0)
        except WireFormatError:
            pass


def test_counts_beyond_the_limits_are_refused() -> None:
    head = struct.pack("<QdH", 1, 0.5, MAX_MODELS + 1)
    with pytest.raises(WireFormatError, match="models: 17"):
        decode_frame(head, 0.0)
    frame = _frames(1)[0]
    bad_state = bytearray(encode_frame(frame)[HEADER.size :])
    # The first model's first target state: after the frame head, the name, the flags, the
    # pose, the residual and the target count.
    name = next(iter(frame.models)).encode()
    at = 18 + 1 + len(name) + 1 + 96 + 8 + 2
    bad_state[at] = 9
    with pytest.raises(WireFormatError, match="target state: \\[9\\]"):
        decode_frame(bytes(bad_state), 0.0)


def test_a_frame_beyond_the_formats_limits_is_refused_when_sent() -> None:
    frame = _frames(1)[0]
    work = frame.models["workpiece"]
    long = ModelMeasurement("workpiece", None, 0.0, work.states, work.points_C, "x" * 513)
    with pytest.raises(WireFormatError, match="lost reason: 513 bytes, at most 512"):
        encode_frame(TrackerFrame(1, 0.0, 0.0, {"workpiece": long}))
