"""``dpc sim serve``: the simulated cell as a network peer, on the ports a real cell uses.

`CellServer` runs a `SimCell` in real time (`CellPeer`) and serves it: the controller's RMI
SNPX (a *HOLD on SNPX pauses RMI_MOVE too, as on a controller) and Stream Motion, the
tracker's frames
(`engine.wire.tracker_format`) and the truth port (simulation only, `engine.wire.truth`).
`serve` is the command: it prints one JSON line naming the ports once every one listens, and
stops cleanly on SIGTERM or SIGINT.
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import time
from dataclasses import dataclass
from types import FrameType

from engine.sim.cell import SimCell
from engine.sim.truth_source import TruthSample
from engine.tracker.frame import TrackerFrame
from engine.wire import rmi_protocol, snpx_protocol, stmo_protocol
from engine.wire.peer import CellPeer
from engine.wire.rmi_server import RmiServer
from engine.wire.snpx_server import SnpxServer
from engine.wire.stmo_server import StmoServer
from engine.wire.tracker_server import BroadcastServer, TrackerServer
from engine.wire.truth import encode_truth

TRACKER_PORT, TRUTH_PORT = 29000, 29001


@dataclass(frozen=True)
class Ports:
    """Where a `CellServer` listens (0: a port the OS chooses)."""

    rmi: int = rmi_protocol.CONNECT_PORT
    rmi_session: int = rmi_protocol.SESSION_PORT
    snpx: int = snpx_protocol.PORT
    stream_motion: int = stmo_protocol.PORT
    tracker: int = TRACKER_PORT
    truth: int = TRUTH_PORT


class CellServer:
    """A simulated cell served on ``host`` (started at once; `close` stops it).

    Raises:
        OSError: A port cannot be bound (whatever was bound is closed again).
    """

    def __init__(
        self,
        cell: SimCell,
        host: str = "127.0.0.1",
        ports: Ports = Ports(),
        *,
        advertise: int | None = None,
    ) -> None:
        self.cell = cell
        self.peer = CellPeer(cell)
        self.host = host
        self._servers: list[RmiServer | SnpxServer | StmoServer | BroadcastServer] = []
        try:
            self._controller(ports, advertise)
            self.tracker: BroadcastServer[TrackerFrame] = TrackerServer(host, ports.tracker)
            self._servers.append(self.tracker)
            self.truth = BroadcastServer(encode_truth, host, ports.truth)
            self._servers.append(self.truth)
        except OSError:
            self.close()
            raise
        self.peer.on_frame(self._publish)
        self.peer.start()

    def _controller(self, ports: Ports, advertise: int | None) -> None:
        """The controller's servers, RMI and SNPX (a *HOLD on SNPX pauses RMI_MOVE too)."""
        self.rmi = RmiServer(
            self.peer, self.host, ports.rmi, ports.rmi_session, advertise=advertise
        )
        self._servers.append(self.rmi)
        program = self.rmi.program
        self.snpx = SnpxServer(
            self.peer,
            self.host,
            ports.snpx,
            on_hold=lambda: program.pause() if program.running else None,
            running=lambda: (program.running, program.paused),
        )
        self._servers.append(self.snpx)
        self.stmo = StmoServer(self.peer, self.host, ports.stream_motion, history=program.errors)
        self._servers.append(self.stmo)

    def restart_controller(self, down: float) -> None:
        """The controller's servers closed and, ``down`` seconds later, opened again on the
        same ports (its interface tasks restarted: RMI_MOVE is gone, SNPX tables cleared);
        the arm and the tracker go on."""
        ports = Ports(self.rmi.port, self.rmi.session_port, self.snpx.port, self.stmo.port, 0, 0)
        advertise = self.rmi.advertise
        for server in (self.rmi, self.snpx, self.stmo):
            server.close()
            self._servers.remove(server)
        with self.peer.lock:
            if self.cell.controller.moving:
                self.cell.controller.hold()  # its motion ends with the task that ran it
        time.sleep(down)
        self._controller(ports, advertise)

    def _publish(self, frame: TrackerFrame) -> None:
        self.tracker.publish(frame)
        with self.peer.lock:
            sample = TruthSample.of(self.cell)
        self.truth.publish(sample)

    def ports(self) -> dict[str, int]:
        """The ports as they are bound (the line ``dpc sim serve`` prints)."""
        return {
            "rmi": self.rmi.port,
            "rmi_session": self.rmi.session_port,
            "snpx": self.snpx.port,
            "stream_motion": self.stmo.port,
            "tracker": self.tracker.port,
            "truth": self.truth.port,
        }

    def close(self) -> None:
        self.peer.stop()
        for server in reversed(self._servers):
            server.close()
        self._servers = []


def serve(robot: str, seed: int, host: str, ports: Ports, *, robot_seed: int | None = None) -> int:
    """Serve until SIGTERM/SIGINT; returns the exit status (1 if the cell's thread failed)."""
    stop = threading.Event()

    def on_signal(signum: int, _: FrameType | None) -> None:
        stop.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    server = CellServer(SimCell(robot, seed=seed, robot_seed=robot_seed), host, ports)
    try:
        print(json.dumps(server.ports()), flush=True)
        while not stop.wait(0.5):
            if not server.peer.alive:
                break
    finally:
        server.close()
        for s, handler in previous.items():
            signal.signal(s, handler)
    if server.peer.failure is not None:
        print(f"dpc: error: the cell's thread failed: {server.peer.failure!r}", file=sys.stderr)
        return 1
    return 0
