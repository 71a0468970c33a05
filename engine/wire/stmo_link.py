"""`engine.interfaces.RobotLink` for the DPM mode over Stream Motion (J519): RMI for frames,
positions, registers, moves and alarms; the corrections streamed as joint targets, one per
interpolation period, instead of DPM's offsets.

The cycle is the DPM mode's, so this link plays the TP program's part of its handshake with
the stream itself (there is no DPM program on the controller, only STREAM_MOTN):

=====================  ========================================================================
``set_di(start, on)``  RMI ``FRC_Call STREAM_MOTN``, then Start (200): the stream opens, holding
                       the arm where it is until a correction comes
``get_do(ready)``      the latest status's ``motion_possible``
``set_di(finish,on)``  once the last correction is streamed, the last command (its flag set):
                       STREAM_MOTN ends, ``motion_possible`` drops
``set_di(start,off)``  Stop; before the last command it is an abort (the arm stops at its last
                       command, MOTN-603 posted)
``set_di(heartbeat)``  nothing: the stream is the heartbeat (the controller stops a starved one)
``dpm_write(u)``       the offset ``u`` (x, y, z, w, p, r in the user frame, as DPM takes it)
                       applied as DPM applies it, each axis at the cell's max offset per
                       period, through two 4-period moving averages (which bound acceleration
                       and jerk), each period's pose turned into joints by the arm's nominal
                       model; slowed if the controller's published thresholds need it
``dpm_consumed``       every point streamed and taken by the controller
``hold``               Stop, and RMI's ``FRC_Pause``
=====================  ========================================================================

The stream runs on a thread of its own that answers every status with the next command at
once (the status's sequence number echoed), as FANUC's client does; a status that does not
come within `STATUS_TIMEOUT` ends the stream (`get_do` then reads off, `dpm_consumed`
raises `ConnectionError`).
"""

from __future__ import annotations

import contextlib
import math
import socket
import threading
from collections import deque

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import DpmLimits, IoMap
from engine.errors import DpmRefused, RobotError
from engine.geometry import invert_transform
from engine.robot.controller import apply_offset
from engine.robot.joints import fanuc_to_urdf
from engine.robot.model import ArmModel, IkFailure
from engine.sim.links import check_signal
from engine.wire import rmi_protocol as p
from engine.wire import stmo_protocol as sm
from engine.wire.rmi_client import DEFAULT_TIMEOUT
from engine.wire.rmi_link import RmiLink
from engine.wire.rmi_program import STREAM_PROGRAM

STATUS_TIMEOUT = 0.5  # [s] without a status, the stream is over
BOXES = (4, 4)  # [periods] the two moving averages a correction's profile goes through
MARGIN = 0.8  # of each published threshold a streamed profile may use


class StreamMotionLink(RmiLink):
    """RMI at ``host:rmi_port``, Stream Motion at UDP ``stream_host:stream_port``; ``io`` the
    handshake's signals, ``dpm`` the DPM limits whose rate a correction is streamed at, and
    ``arm`` the arm's nominal model (all the cell file's)."""

    def __init__(
        self,
        host: str,
        rmi_port: int,
        stream_host: str,
        stream_port: int,
        *,
        arm: ArmModel,
        io: IoMap,
        dpm: DpmLimits,
        timeout: float = DEFAULT_TIMEOUT,
    ) -> None:
        super().__init__(host, rmi_port, arm=arm, timeout=timeout)
        self.address = (stream_host, stream_port)
        self.io, self.per_itp = io, dpm.per_itp
        self.itp, self.start_move = 0.008, 2
        self.limits = np.zeros((3, arm.model.nq))  # [rad/s, rad/s², rad/s³] per joint
        self._sock: socket.socket | None = None
        self._stream: _Streamer | None = None
        self._frames_BU_FT = (np.eye(4), np.eye(4))  # the user frame and tool of the stream

    @property
    def dpm_delay(self) -> float:
        """How long after `dpm_write` the controller begins to apply it, as the cycle's model
        of the motion counts it [s]: the commands queued before it (``$STMO.$START_MOVE``)
        and the quarter period of the controller's own DPM. The moving averages' delay is
        their shape's (`dpm_smoothing`)."""
        return (self.start_move + 0.25) * self.itp

    @property
    def dpm_smoothing(self) -> tuple[int, ...]:
        """The moving averages a correction's ramp goes through [periods each]: the cycle's
        model of the motion applies them too."""
        return BOXES

    def connect(self) -> None:
        """RMI, then Stream Motion (`connect_stream`)."""
        self.rmi.connect()
        self.connect_stream()

    def connect_stream(self) -> None:
        """Stream Motion's capability and thresholds (the limits it will enforce)."""
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        sock.settimeout(self.rmi.timeout)
        sock.connect(self.address)
        try:
            sock.send(sm.capability_request())
            cap = sm.parse_capability(sock.recv(2048))
            self.itp, self.start_move = cap["sampling_rate"] * 1e-3, cap["start_move"]
            for axis, kind in np.ndindex(self.limits.shape[1], 3):
                sock.send(sm.threshold_request(axis + 1, kind))
                a, k, value = sm.parse_threshold(sock.recv(2048))
                if (a, k) != (axis + 1, kind) or not value > 0:
                    raise ConnectionError(f"Stream Motion threshold {a}/{k}: {value}")
                self.limits[kind, axis] = math.radians(value)
        except (TimeoutError, sm.StmoError) as exc:
            sock.close()
            raise ConnectionError(f"Stream Motion at {self.address}: {exc}") from None
        self._sock = sock

    def close(self) -> None:
        self._abort()
        try:
            super().close()
        finally:
            if self._sock is not None:
                self._sock.close()

    # -- the handshake, played by the stream ------------------------------------------

    def set_di(self, n: int, value: bool) -> None:
        check_signal(n, "DI")
        io = self.io
        if n == io.di_start:
            self._open() if value else self._abort()
        elif n == io.di_finish:
            if value and self._stream is not None:
                self._stream.finish()
        elif n != io.di_heartbeat:
            raise RobotError(f"DI[{n}] is not the handshake's: over Stream Motion, use SNPX")

    def get_do(self, n: int) -> bool:
        check_signal(n, "DO")
        if n != self.io.do_ready:
            raise RobotError(f"DO[{n}] is not the handshake's: over Stream Motion, use SNPX")
        return self._stream is not None and self._stream.ready

    def _open(self) -> None:
        if self._stream is not None and self._stream.alive:
            return
        if self._sock is None:
            raise ConnectionError("Stream Motion is not connected")
        self._ensure_program()
        sid = self._sequence
        self.rmi.instruct("FRC_Call", sid, ProgramName=STREAM_PROGRAM)
        self._sequence = sid + 1
        q = fanuc_to_urdf(self.read_joints())
        uframe, utool = self._frames()
        T_B_U = p.position_pose(self.rmi.command("FRC_ReadUFrameData", FrameNumber=uframe)["Frame"])
        T_F_T = p.position_pose(self.rmi.command("FRC_ReadUToolData", ToolNumber=utool)["Frame"])
        self._stream = _Streamer(self._sock, q, self.start_move)
        self._frames_BU_FT = (T_B_U, T_F_T)

    def _abort(self) -> None:
        stream, self._stream = self._stream, None
        if stream is not None:
            stream.stop()

    def hold(self) -> None:
        self._abort()
        super().hold()

    # -- corrections --------------------------------------------------------------------

    def dpm_enable(self) -> None:
        raise DpmRefused(
            f"over Stream Motion the stream opens with DI[{self.io.di_start}] (STREAM_MOTN)"
        )

    def dpm_write(self, offset: NDArray) -> None:
        d = np.asarray(offset, dtype=np.float64)
        if d.shape != (6,) or not np.isfinite(d).all():
            raise DpmRefused(f"offset must be 6 finite numbers (x, y, z, w, p, r), got {offset!r}")
        stream = self._stream
        if stream is None or not stream.ready:
            raise DpmRefused("offset refused: the stream is not open (motion not possible)")
        if not stream.consumed():
            raise DpmRefused("offset refused: the previous offset is not consumed yet")
        stream.send(self._profile(stream.goal, d))

    def _profile(
        self, q0: NDArray[np.float64], offset: NDArray[np.float64]
    ) -> list[NDArray[np.float64]]:
        """Joint targets, one a period, that apply ``offset`` from ``q0`` as DPM applies it:
        each axis at its own per-period limit (x, y, z, w, p, r in the user frame, about the
        TCP), through two moving averages, each pose reached by the nominal model's IK;
        slower if the controller's thresholds need it."""
        T_B_U, T_F_T = self._frames_BU_FT
        T_U_T0 = invert_transform(T_B_U) @ self.arm.fk(q0) @ T_F_T
        T_T_F = invert_transform(T_F_T)
        dpm_steps = steps = max(1, math.ceil(float(np.max(np.abs(offset) / self.per_itp))))
        while True:
            k = np.arange(steps + 1)[:, None]
            rate = self.per_itp * dpm_steps / steps
            applied = np.sign(offset) * np.minimum(np.abs(offset), k * rate)
            for box in BOXES:  # moving averages over each axis's applied offset
                padded = np.vstack(
                    [applied[:1]] * (box - 1) + [applied] + [applied[-1:]] * (box - 1)
                )
                kernel = np.ones(box) / box
                applied = np.column_stack(
                    [np.convolve(padded[:, c], kernel, mode="valid") for c in range(6)]
                )
            points, q = [], q0
            try:
                for o in applied[1:]:
                    q = self.arm.ik(T_B_U @ apply_offset(T_U_T0, o) @ T_T_F, q)
                    points.append(q)
            except IkFailure as exc:
                raise DpmRefused(f"offset refused: its path leaves the reach ({exc})") from None
            if self._within(np.vstack([q0, q0, q0, *points])):
                return points
            steps = math.ceil(steps * 1.25)

    def _within(self, q: NDArray[np.float64]) -> bool:
        v = np.diff(q, axis=0) / self.itp
        a = np.diff(v, axis=0) / self.itp
        j = np.diff(a, axis=0) / self.itp
        return all(
            bool(np.all(np.abs(x) <= MARGIN * lim))
            for x, lim in zip((v, a, j), self.limits, strict=True)
        )

    def dpm_consumed(self) -> bool:
        stream = self._stream
        if stream is None:
            return True
        if not stream.alive and not stream.finished:
            raise ConnectionError(f"the Stream Motion stream ended: {stream.why}")
        return stream.consumed()

    def dpm_disable(self) -> None:
        """Nothing pending once the stream is closed (`set_di(start, off)` or `hold`)."""
        self._abort()


class _Streamer:
    """The thread that answers each status with the next joint command."""

    def __init__(self, sock: socket.socket, q: NDArray[np.float64], start_move: int) -> None:
        self.sock = sock
        self.goal = q.copy()  # where the last correction ends [rad, URDF]
        self.start_move = start_move
        self._points: deque[NDArray[np.float64]] = deque()
        self._hold = q.copy()
        self._lock = threading.Lock()
        self._after_last = start_move + 1  # statuses since the last point was sent (none yet)
        self._finish = False
        self.finished = False
        self.ready = False
        self.why = ""
        self._stop = threading.Event()
        sock.settimeout(STATUS_TIMEOUT)
        sock.send(sm.simple(sm.START_V3, sm.VERSION))
        self._thread = threading.Thread(target=self._run, name="stmo-stream", daemon=True)
        self._thread.start()

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def send(self, points: list[NDArray[np.float64]]) -> None:
        with self._lock:
            self._points.extend(points)
            self.goal = points[-1].copy()
            self._after_last = 0

    def consumed(self) -> bool:
        with self._lock:
            return not self._points and self._after_last > self.start_move

    def finish(self) -> None:
        self._finish = True

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        with contextlib.suppress(OSError):
            self.sock.send(sm.simple(sm.STOP, sm.VERSION))

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                status = sm.parse_status(self.sock.recv(2048))
            except (TimeoutError, OSError) as exc:
                self.why, self.ready = f"no status: {type(exc).__name__}: {exc}", False
                return
            except sm.StmoError:
                continue  # a reply to something else
            self.ready = status.motion_possible
            last = self._next_is_last()
            q = self._next()
            cmd = sm.Command(status.sequence, last, tuple(np.degrees(q).tolist()) + (0.0,) * 3)
            self.sock.send(sm.command_v3(sm.VERSION, cmd))
            if last:
                self.finished = True
                self._finish = False

    def _next_is_last(self) -> bool:
        with self._lock:
            return self._finish and not self._points and not self.finished

    def _next(self) -> NDArray[np.float64]:
        with self._lock:
            if self._points:
                self._hold = self._points.popleft()
            else:
                self._after_last += 1
            return self._hold
