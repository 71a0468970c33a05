"""The simulated controller's Stream Motion (J519) server: one peer, one status per
interpolation period, one joint command consumed per period.

As the project's reference describes it (§3): a session starts with a Start packet (classic
type 0, or the 200-series' 200) and the controller then sends a status every period (8 ms)
to the peer; the peer answers each with a joint command carrying that status's sequence
number. ``motion_possible`` (status bit 0) is set only while STREAM_MOTN waits at IBGN start
(``FRC_Call`` over RMI) with no alarm. Commands are queued; execution starts once
`START_MOVE` are queued (``$STMO.$START_MOVE``), then one is consumed per period. The
controller enforces its limits on what it is sent: a joint beyond its limits (MOTN-017), its
velocity, acceleration or jerk beyond the thresholds it publishes (MOTN-609, 610, 611, texts
not established): an alarm, and the arm stops. The last command (its flag set) ends the
motion and STREAM_MOTN.

Late or missing commands, as measured on a real controller: with nothing queued the arm
coasts at its last commanded velocity, and after `COAST_PERIODS` periods (9-15 measured) it
stops abruptly and drops ``motion_possible``, with no alarm; MOTN-603 "ST: Receiving interval
over" is posted, as after a Stop while STREAM_MOTN still runs. A packet of an unknown type,
or a Start from a second peer, raises HOST-380 (an alarm, as the reference reports it). A
datagram that is not a packet of its type's length is dropped and counted; nothing moves on
one.
"""

from __future__ import annotations

import socket
import threading
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from engine.errors import ControllerAlarm
from engine.geometry import xyzwpr_mmdeg_from_pose
from engine.robot.controller import JOINT_ACCEL_TIME, SimController
from engine.wire import stmo_protocol as sm
from engine.wire.peer import CellPeer

START_MOVE = 2  # commands queued before execution starts: a reply one period late is absorbed
BUFFER = 10  # commands the controller keeps ($STMO.$PKT_STACK's default)
COAST_PERIODS = 12  # periods a starved stream coasts before it stops (9-15 measured)
JERK_PERIODS = 4  # [ITP] the jerk limit: the acceleration limit reached over 4 periods
RECV_POLL = 0.2
N_AXES = 9  # per packet; this arm has 6


@dataclass
class _Session:
    peer: tuple[str, int]
    family: str  # "classic" or "v3"
    version: int
    sequence: int = 0
    received: bool = False
    executing: bool = False
    ended: bool = False  # the last command executed, or the stream starved: no more motion
    coast: int = 0
    queue: deque[sm.Command] = field(default_factory=lambda: deque(maxlen=BUFFER))
    q: NDArray[np.float64] | None = None  # the last command [rad, URDF]
    v: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))
    a: NDArray[np.float64] = field(default_factory=lambda: np.zeros(6))


class StmoServer:
    """Stream Motion for the controller of ``peer`` on UDP ``host:port`` (0: free)."""

    def __init__(
        self,
        peer: CellPeer,
        host: str = "127.0.0.1",
        port: int = sm.PORT,
        *,
        history: deque[str] | None = None,
    ) -> None:
        self.peer = peer
        # Where its warnings go (the controller's error history, which RMI reads).
        self.history: deque[str] = deque(maxlen=5) if history is None else history
        ctl = peer.cell.controller
        self.itp = ctl.spec.itp
        self.v_limit = ctl.v_joint.copy()  # [rad/s]
        self.a_limit = self.v_limit / JOINT_ACCEL_TIME
        self.j_limit = self.a_limit / (JERK_PERIODS * self.itp)
        self.vmax = round(ctl.spec.linear_speed * 1e3)  # [mm/s]
        self.dropped = 0  # datagrams that were not packets
        self.session: _Session | None = None
        self.start_move = START_MOVE
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind((host, port))
        self._sock.settimeout(RECV_POLL)
        self._stop = threading.Event()
        peer.on_tick(self.tick)
        self._thread = threading.Thread(target=self._receive, name="stmo-recv", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return int(self._sock.getsockname()[1])

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.peer.remove_tick(self.tick)
        with self.peer.lock:
            self._end()
        self._sock.close()

    # -- datagrams from the PC ---------------------------------------------------------

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                data, addr = self._sock.recvfrom(2048)
            except TimeoutError:
                continue
            except OSError:
                return
            with self.peer.lock:
                try:
                    self._handle(data, addr)
                except sm.StmoError:
                    self.dropped += 1

    def _handle(self, data: bytes, addr: tuple[str, int]) -> None:
        t, version = sm.head(data)
        n = len(data)
        if t in (sm.START, sm.START_V3) and n == 8:
            self._start(addr, "classic" if t == sm.START else "v3", version)
        elif t == sm.STOP and n == 8:
            if self.session is not None and addr == self.session.peer:
                self._end()
                self.session = None
        elif t in (sm.COMMAND, sm.COMMAND_DOUBLE, sm.COMMAND_V3):
            self._command(sm.parse_command(data), addr)
        else:
            self._answer(t, n, data, addr)

    def _answer(self, t: int, n: int, data: bytes, addr: tuple[str, int]) -> None:
        """The requests answered at once: capability, version, threshold, command position."""
        if t == sm.CAPABILITY and n == 28:
            reply = sm.capability(sm.VERSION, self.start_move)
        elif t == sm.SET_CAPABILITY and n == 28:
            asked = sm.parse_capability(data)["start_move"]
            if not 0 <= asked <= 9:
                raise sm.StmoError(f"start_move {asked}; allowed 0..9")
            self.start_move = asked  # $STMO.$START_MOVE, for the sessions that follow
            reply = sm.capability(sm.VERSION, self.start_move, sm.SET_CAPABILITY)
        elif t == sm.VERSION_REQ and n == 8:
            reply = sm.simple(sm.VERSION_REQ, sm.VERSION)
        elif t == sm.THRESHOLD and n == 16:
            axis, kind = sm.parse_threshold_request(data)
            reply = sm.threshold(sm.VERSION, axis, kind, self.vmax, self._limit(axis, kind))
        elif t == sm.COMMAND_POSITION and n == 8:
            ctl = self.peer.cell.controller
            pose, joints = self._pose_joints(ctl, ctl.q_cmd)
            reply = sm.command_position(sm.VERSION, self._ms(), pose, joints)
        elif t in (
            sm.START, sm.START_V3, sm.STOP, sm.CAPABILITY, sm.SET_CAPABILITY, sm.VERSION_REQ,
            sm.THRESHOLD,
        ):  # fmt: skip
            raise sm.StmoError(f"type {t} of {n} bytes")  # a known type, a wrong length
        else:
            self._alarm("HOST-380", "System error 0x19,0x0")  # an unknown packet type
            return
        self._sock.sendto(reply, addr)

    def _limit(self, axis: int, kind: int) -> float:
        """A threshold in deg/s, deg/s² or deg/s³ (axes beyond the arm's: 0)."""
        if not 1 <= axis <= N_AXES or kind not in (0, 1, 2):
            raise sm.StmoError(f"threshold of axis {axis}, type {kind}")
        if axis > len(self.v_limit):
            return 0.0
        limits = (self.v_limit, self.a_limit, self.j_limit)[kind]
        return float(np.degrees(limits[axis - 1]))

    def _start(self, addr: tuple[str, int], family: str, version: int) -> None:
        live = self.session
        if live is not None and live.peer != addr:
            self._alarm("HOST-380", "System error 0x30,0x0")  # a foreign Start
            return
        self.session = _Session(addr, family, version)

    def _command(self, cmd: sm.Command, addr: tuple[str, int]) -> None:
        s = self.session
        if s is None or addr != s.peer or s.ended:
            return  # not a command of the live stream: nothing moves
        if not cmd.joint_data:
            self._alarm("MOTN-625", "ST: Position data is abnormal (Cartesian data refused)")
            return
        if not all(np.isfinite(cmd.joints)):
            self._alarm("MOTN-625", "ST: Position data is abnormal")
            return
        s.received = True
        s.queue.append(cmd)

    # -- once an interpolation period ---------------------------------------------------

    def tick(self, now: float) -> None:
        s = self.session
        if s is None:
            return
        ctl = self.peer.cell.controller
        if not s.ended and ctl.stream_program and ctl.alarm is None:
            try:
                self._consume(s, ctl)
            except ControllerAlarm:
                s.ended = True  # the alarm stopped the arm and ended STREAM_MOTN
        s.sequence += 1
        self._sock.sendto(self._status(s, ctl), s.peer)

    def _consume(self, s: _Session, ctl: SimController) -> None:
        if not s.executing:
            if len(s.queue) < max(self.start_move, 1):
                return
            ctl.stream_begin()
            s.executing, s.q = True, ctl.q_cmd.copy()
        assert s.q is not None
        if s.queue:
            cmd = s.queue.popleft()
            q = np.radians(np.asarray(cmd.joints[: len(s.q)], dtype=np.float64))
            self._check(s, q)
            ctl.stream_to(q)
            s.coast = 0
            if cmd.last:
                self._end(last=True)
            return
        s.coast += 1  # starved: coast at the last velocity, then stop
        if s.coast > COAST_PERIODS:
            self._warn("MOTN-603 ST: Receiving interval over")
            ctl.hold()
            s.ended = True
            return
        self._check(s, s.q + s.v * self.itp)
        ctl.stream_to(s.q)

    def _check(self, s: _Session, q: NDArray[np.float64]) -> None:
        """The command's velocity, acceleration and jerk against the limits (an alarm)."""
        assert s.q is not None
        v = (q - s.q) / self.itp
        a = (v - s.v) / self.itp
        j = (a - s.a) / self.itp
        for values, limit, code, what in (
            (v, self.v_limit, "MOTN-609", "velocity"),
            (a, self.a_limit, "MOTN-610", "acceleration"),
            (j, self.j_limit, "MOTN-611", "jerk"),
        ):
            over = np.abs(values) > limit
            if over.any():
                k = int(np.argmax(over))
                self._alarm(code, f"ST: joint {what} limit (G:1^A:{k + 1})")
                raise ControllerAlarm(code, what)
        s.q, s.v, s.a = q, v, a

    def _end(self, *, last: bool = False) -> None:
        """The stream's motion over: by its last command, or stopped before it (MOTN-603,
        as a controller posts it after a Stop while STREAM_MOTN still runs); the arm stays
        at its last command and STREAM_MOTN ends."""
        s, ctl = self.session, self.peer.cell.controller
        if s is None:
            return
        if ctl.stream_program and not s.ended and not last:
            self._warn("MOTN-603 ST: Receiving interval over")
        if ctl.streaming or ctl.stream_program:
            ctl.stream_end()
        s.ended = True

    def _warn(self, text: str) -> None:
        self.history.appendleft(text)

    def _alarm(self, code: str, message: str) -> None:
        self.peer.cell.controller.raise_alarm(code, message)  # the arm stops; never raises
        if self.session is not None:
            self.session.ended = True

    # -- status ---------------------------------------------------------------------------

    def _ms(self) -> int:
        return int(self.peer.cell.now * 1e3) % 2**32

    def _pose_joints(
        self, ctl: SimController, q: NDArray[np.float64]
    ) -> tuple[tuple[float, ...], tuple[float, ...]]:
        pose = tuple(xyzwpr_mmdeg_from_pose(ctl.arm.fk(q)).tolist()) + (0.0,) * 3
        joints = tuple(np.degrees(q).tolist()) + (0.0,) * (N_AXES - len(q))
        return pose, joints

    def _status(self, s: _Session, ctl: SimController) -> bytes:
        ready = ctl.alarm is None
        possible = ready and ctl.stream_program and not s.ended
        bits = (sm.READY if possible else 0) | (sm.RECEIVED if s.received else 0)
        bits |= (sm.SYSRDY if ready else 0) | (sm.IN_MOTION if bool(np.any(s.v)) else 0)
        pose, joints = self._pose_joints(ctl, ctl.q_servo)
        status = sm.Status(s.sequence, bits, 0 if ready else sm.IN_ERROR, self._ms(), pose, joints)
        if s.family == "classic":
            return sm.status_classic(s.version, status)
        return sm.status_v3(s.version, status)
