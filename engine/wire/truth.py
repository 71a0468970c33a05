"""The simulation's truth port: where the tool, the workpiece and the user frame truly are.

A real cell has no such port; the simulated one serves it so that a run over the wire can be
judged as an in-process run is (``final_error_true``, the TriCal). One JSON line per tracker
frame the cell delivers, sampled at that instant::

    {"t": 12.345, "tool": [16 numbers], "workpiece": [16 numbers], "user": [16 numbers]}

``t`` is the cell's time [s]; ``tool`` is the true ``T_B_T``, ``workpiece`` the true
``T_B_W``, ``user`` the true ``T_B_U``, each a 4x4 transform [m] in row-major order. The
TriCal is the PC's: a `TriCal` along the true user frame's axes, zeroed and read on the true
tool position (as the simulated cell's own), so the port runs one way.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from engine.errors import InputError, RobotError
from engine.geometry import check_transform
from engine.robot.trical import TriCal
from engine.sim.truth_source import TruthSample
from engine.wire import sockets
from engine.wire.rmi_protocol import LineSplitter, LineTooLong

MAX_LINE = 4096  # [bytes] a sample is about 1.2 kB


def encode_truth(sample: TruthSample) -> bytes:
    message = {
        "t": sample.t,
        "tool": sample.T_B_T.ravel().tolist(),
        "workpiece": sample.T_B_W.ravel().tolist(),
        "user": sample.T_B_U.ravel().tolist(),
    }
    return json.dumps(message, separators=(",", ":")).encode("ascii") + b"\n"


def decode_truth(line: bytes) -> TruthSample:
    """A sample from one line.

    Raises:
        InputError: The line is not one (named).
    """
    try:
        message = json.loads(line)
        t = float(message["t"])
        poses = [np.array(message[k], dtype=np.float64) for k in ("tool", "workpiece", "user")]
        T = [check_transform(v.reshape(4, 4), k) for v, k in zip(poses, "TWU", strict=True)]
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(f"not a truth sample: {exc}") from None
    if not np.isfinite(t):
        raise InputError("not a truth sample: t is not finite")
    return TruthSample(t, *T)


class TruthStream:
    """The latest truth from ``host:port``, read by a thread of its own.

    Raises:
        OSError: No connection within ``connect_timeout``.
    """

    def __init__(
        self,
        host: str,
        port: int,
        *,
        connect_timeout: float = 2.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._sock = sockets.connect(host, port, connect_timeout)
        self._clock = clock
        self._cond = threading.Condition()
        self._latest: TruthSample | None = None
        self._received = 0
        self.ended: str | None = None
        self.trical: TriCal | None = None
        threading.Thread(target=self._read, name="truth-read", daemon=True).start()

    def _read(self) -> None:
        splitter, why = LineSplitter(MAX_LINE), "the cell closed the truth port"
        try:
            while True:
                data = self._sock.recv(65536)
                if not data:
                    break
                for line in splitter.feed(data):
                    if isinstance(line, LineTooLong):
                        raise InputError(str(line))
                    sample = decode_truth(line)
                    with self._cond:
                        self._latest, self._received = sample, self._received + 1
                        self._cond.notify_all()
        except (OSError, InputError) as exc:
            why = f"{type(exc).__name__}: {exc}"
        with self._cond:
            self.ended = why
            self._cond.notify_all()

    def fresh(self, timeout: float = 2.0) -> TruthSample:
        """The first sample received after this call (the truth now, not before).

        Raises:
            RobotError: None within ``timeout`` seconds, or the port closed.
        """
        deadline = self._clock() + timeout
        with self._cond:
            seen = self._received
            while self._received == seen:
                if self.ended is not None:
                    raise RobotError(f"truth port: {self.ended}")
                left = deadline - self._clock()
                if left <= 0:
                    raise RobotError(f"truth port: no sample within {timeout:g} s")
                self._cond.wait(left)
            assert self._latest is not None
            return self._latest

    def sample(self) -> TruthSample:
        """The latest sample (the first one, if none has come yet)."""
        with self._cond:
            latest = self._latest
        return latest if latest is not None else self.fresh()

    def trical_zero(self, p_B: NDArray[np.float64] | None = None) -> None:
        """Zero a TriCal along the true user frame's axes at ``p_B`` in World [m] (by
        default the true TCP now)."""
        sample = self.fresh()
        self.trical = TriCal(sample.T_B_U[:3, :3])
        self.trical.zero(sample.T_B_T[:3, 3] if p_B is None else p_B)

    def trical_read(self) -> NDArray[np.float64]:
        """The TriCal's readings [m] (`TriCal.read`)."""
        if self.trical is None:
            raise RobotError("TriCal is not zeroed: zero it at the reference pose first")
        return self.trical.read(self.fresh().T_B_T[:3, 3])

    def close(self) -> None:
        sockets.close(self._sock)
