"""The tracker's frames on the wire: the project's own format, what a bridge on the tracker's
PC (its vendor's SDK on one side, TCP on the other) sends to the engine, one message a frame.

Every message is a 12-byte header and a payload, all little-endian:

======  =====  ==============================================================
offset  type   field
======  =====  ==============================================================
0       4 B    magic ``DPCT``
4       u16    version, 1
6       u16    kind: 1 a frame
8       u32    payload length [bytes], at most `MAX_PAYLOAD`
======  =====  ==============================================================

A frame's payload:

- ``u64`` index (the tracker's frame counter), ``f64`` exposure time [s, the tracker's
  clock], ``u16`` number of models (at most `MAX_MODELS`); then per model:
- ``u8`` name length, the name (UTF-8, at most `MAX_NAME` bytes); ``u8`` flags (bit 0: the
  model is tracked); if tracked, 12 ``f64``: the rotation R (row by row) and the translation t
  [m] of its pose in the tracker's frame C; ``f64`` RMS registration residual [m] (NaN when
  lost); ``u16`` number of targets (at most `MAX_TARGETS`), per target a ``u8`` state
  (`engine.tracker.visibility.TargetState`) and its measured position, 3 ``f64`` [m] (NaN
  where not measured); if not tracked, ``u16`` length and the reason (UTF-8, at most
  `MAX_REASON` bytes).

The payload is consumed exactly. What the receiver adds is the delivery time, on its own
clock: the frame's latency is the bridge's and the network's. Poses are sent as measured, NaN
or inf included: judging a frame is the runner's (`engine.dpc.guards`), not the format's. What
the format refuses (`WireFormatError`, naming the field) is a message that is not one: a wrong
magic, version or kind, a length beyond the limits or not matching what it holds, a state that
is no target state, a name or reason that is not UTF-8.
"""

from __future__ import annotations

import struct

import numpy as np
from numpy.typing import NDArray

from engine.errors import TrackerError
from engine.tracker.frame import ModelMeasurement, TrackerFrame
from engine.tracker.visibility import TargetState

MAGIC = b"DPCT"
VERSION = 1
KIND_FRAME = 1
HEADER = struct.Struct("<4sHHI")
MAX_MODELS = 16
MAX_TARGETS = 256
MAX_NAME = 64
MAX_REASON = 512
# The largest frame the limits allow, rounded up: a reader never buffers more for one message.
MAX_PAYLOAD = 1 << 20

_FRAME_HEAD = struct.Struct("<QdH")
_POSE = struct.Struct("<12d")
_F64 = struct.Struct("<d")
_U16 = struct.Struct("<H")
_TARGET = np.dtype([("state", "u1"), ("point", "<f8", 3)])  # 25 bytes: a state, a point
_STATES = frozenset(int(s) for s in TargetState)


class WireFormatError(TrackerError):
    """Bytes that are not a message of the format; the message names the field."""


def encode_frame(frame: TrackerFrame) -> bytes:
    """The message of ``frame`` (its delivery time is the receiver's, not sent).

    Raises:
        WireFormatError: The frame exceeds the format's limits (models, targets, names).
    """
    models = list(frame.models.values())
    if len(models) > MAX_MODELS:
        raise WireFormatError(f"models: {len(models)} in the frame, at most {MAX_MODELS}")
    parts = [_FRAME_HEAD.pack(frame.index, frame.t_exposure, len(models))]
    for model in models:
        parts.append(_encode_model(model))
    payload = b"".join(parts)
    return HEADER.pack(MAGIC, VERSION, KIND_FRAME, len(payload)) + payload


def _encode_model(model: ModelMeasurement) -> bytes:
    name = model.name.encode()
    if not 0 < len(name) <= MAX_NAME:
        raise WireFormatError(f"model name: {len(name)} bytes, 1 to {MAX_NAME} allowed")
    n = len(model.states)
    if n > MAX_TARGETS or model.points_C.shape != (n, 3):
        raise WireFormatError(
            f"model {model.name!r}: {n} targets with points of shape {model.points_C.shape}, "
            f"at most {MAX_TARGETS} targets with one point each"
        )
    tracked = model.T_C_M is not None
    out = [bytes([len(name)]), name, bytes([int(tracked)])]
    if model.T_C_M is not None:
        T = np.asarray(model.T_C_M, dtype=np.float64)
        out.append(_POSE.pack(*T[:3, :3].ravel(), *T[:3, 3]))
    out.append(_F64.pack(model.rms_residual))
    out.append(_U16.pack(n))
    targets = np.empty(n, dtype=_TARGET)
    targets["state"] = model.states
    targets["point"] = model.points_C
    out.append(targets.tobytes())
    if not tracked:
        reason = (model.lost_reason or "").encode()
        if len(reason) > MAX_REASON:
            raise WireFormatError(
                f"model {model.name!r} lost reason: {len(reason)} bytes, at most {MAX_REASON}"
            )
        out.append(_U16.pack(len(reason)) + reason)
    return b"".join(out)


def read_header(header: bytes) -> int:
    """The payload length a message's 12-byte header announces.

    Raises:
        WireFormatError: Not this format's header, or a length beyond `MAX_PAYLOAD`.
    """
    if len(header) != HEADER.size:
        raise WireFormatError(f"header: {len(header)} bytes, {HEADER.size} expected")
    magic, version, kind, length = HEADER.unpack(header)
    if magic != MAGIC:
        raise WireFormatError(f"magic: {magic!r}, {MAGIC!r} expected")
    if version != VERSION:
        raise WireFormatError(f"version: {version}, {VERSION} understood")
    if kind != KIND_FRAME:
        raise WireFormatError(f"kind: {kind}, {KIND_FRAME} (a frame) understood")
    if length > MAX_PAYLOAD:
        raise WireFormatError(f"payload length: {length} bytes, at most {MAX_PAYLOAD}")
    return int(length)


def decode_frame(payload: bytes, t_delivery: float) -> TrackerFrame:
    """The frame a payload holds, delivered at ``t_delivery`` [s, the receiver's clock].

    Raises:
        WireFormatError: The payload is not a frame: cut short, longer than what it holds, a
            count beyond the limits, a state that is no target state, text not UTF-8.
    """
    reader = _Reader(payload)
    index, t_exposure, n_models = reader.unpack(_FRAME_HEAD, "frame header")
    if n_models > MAX_MODELS:
        raise WireFormatError(f"models: {n_models}, at most {MAX_MODELS}")
    models: dict[str, ModelMeasurement] = {}
    for k in range(n_models):
        model = _decode_model(reader, k)
        if model.name in models:
            raise WireFormatError(f"model {model.name!r}: sent twice in one frame")
        models[model.name] = model
    if reader.left:
        raise WireFormatError(f"payload: {reader.left} bytes beyond the frame's last model")
    return TrackerFrame(int(index), float(t_exposure), float(t_delivery), models)


def _decode_model(reader: _Reader, k: int) -> ModelMeasurement:
    where = f"model {k + 1}"
    name = reader.text(reader.take(1, f"{where} name length")[0], f"{where} name", MAX_NAME)
    if not name:
        raise WireFormatError(f"{where} name: empty")
    where = f"model {name!r}"
    flags = reader.take(1, f"{where} flags")[0]
    if flags & ~1:
        raise WireFormatError(f"{where} flags: {flags:#04x}, only bit 0 (tracked) defined")
    T_C_M: NDArray[np.float64] | None = None
    if flags & 1:
        values = reader.unpack(_POSE, f"{where} pose")
        T_C_M = np.eye(4)
        T_C_M[:3, :3] = np.reshape(values[:9], (3, 3))
        T_C_M[:3, 3] = values[9:]
    (rms,) = reader.unpack(_F64, f"{where} residual")
    (n,) = reader.unpack(_U16, f"{where} target count")
    if n > MAX_TARGETS:
        raise WireFormatError(f"{where} target count: {n}, at most {MAX_TARGETS}")
    raw = reader.take(_TARGET.itemsize * n, f"{where} targets")
    targets = np.frombuffer(raw, dtype=_TARGET)
    states = targets["state"].astype(np.int8)
    bad = set(np.unique(targets["state"]).tolist()) - _STATES
    if bad:
        raise WireFormatError(
            f"{where} target state: {sorted(bad)}, allowed {sorted(_STATES)} (TargetState)"
        )
    reason = None
    if T_C_M is None:
        (length,) = reader.unpack(_U16, f"{where} lost reason length")
        reason = reader.text(length, f"{where} lost reason", MAX_REASON)
    points = np.array(targets["point"], dtype=np.float64).reshape(n, 3)
    return ModelMeasurement(name, T_C_M, float(rms), states, points, reason)


class _Reader:
    """The payload read front to back; every read names what it reads."""

    def __init__(self, payload: bytes) -> None:
        self.data, self.at = memoryview(payload), 0

    @property
    def left(self) -> int:
        return len(self.data) - self.at

    def take(self, n: int, what: str) -> bytes:
        if n > self.left:
            raise WireFormatError(f"{what}: cut short ({self.left} of {n} bytes)")
        out = bytes(self.data[self.at : self.at + n])
        self.at += n
        return out

    def unpack(self, fmt: struct.Struct, what: str) -> tuple:
        return fmt.unpack(self.take(fmt.size, what))

    def text(self, n: int, what: str, limit: int) -> str:
        if n > limit:
            raise WireFormatError(f"{what}: {n} bytes, at most {limit}")
        try:
            return self.take(n, what).decode()
        except UnicodeDecodeError as exc:
            raise WireFormatError(f"{what}: not UTF-8 ({exc.reason})") from None
