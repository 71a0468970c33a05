"""``dpc hmi``: the operator's HMI in the browser, over a live engine `Session`.

The session runs the cell on its own thread; this module only presents its snapshots (the
scene at about 25 Hz, the plots at about 12 Hz, the panels at about 6 Hz) and turns widgets
into session commands. One browser at a time holds control; E-STOP works from every one.
"""

from __future__ import annotations

import faulthandler
import signal
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import viser

from engine.errors import DpcError, InputError
from engine.geometry import invert_transform, make_transform, xyzwpr_mmdeg_from_pose
from engine.session import Session, Snapshot
from engine.tracker.visibility import TargetState
from hmi.control_token import ControlToken
from hmi.markdown import plain
from hmi.metrology_panels import CalibrationPanel, RepeatabilityPanel
from hmi.panels import (
    CellPanel,
    ControlPanel,
    FramesPanel,
    NetworkPanel,
    ResultPanel,
    TeachPanel,
)
from hmi.plots import LivePlots
from hmi.scene import CellScene, wxyz
from hmi.wire_guard import WireGuard

if TYPE_CHECKING:
    from hmi.fields import Field

PERIOD = 0.04  # [s] the presentation loop: the scene at 25 Hz
PLOT_EVERY = 2  # loop ticks per plot update (12.5 Hz)
PANEL_EVERY = 4  # loop ticks per panel refresh (6.25 Hz)
NOTIFY_SECONDS = 8.0
LEVEL_COLOURS = {"info": "blue", "done": "green", "warning": "yellow", "error": "red"}


class Hmi:
    """The HMI of one session on one viser server (every browser sees the same state)."""

    def __init__(self, server: viser.ViserServer, session: Session) -> None:
        self.server, self.session = server, session
        self.token = ControlToken()
        self.guard = WireGuard(server, self.notify)  # before any widget can be sent to
        self._values: dict[int, Any] = {}  # accepted widget values, to revert refused edits
        self.fields: dict[str, Field] = {}  # the numeric fields, by label
        self.errors: list[str] = []  # what callbacks raised unexpectedly (bugs), the last few
        self._client_md: dict[int, Any] = {}
        self._tick_errors: set[str] = set()  # the presentation loop's errors, each told once
        snap = session.snapshot()
        gui = server.gui
        gui.configure_theme(titlebar_content=None, show_share_button=False, control_width="large")
        self._robot = ""
        self.scene: CellScene | None = None
        self._build_scene(snap)
        self.status = gui.add_markdown("", order=0)
        self.take = gui.add_button("Take control", order=1)
        self.listen(self.take.on_click, self._take)
        self.estop = gui.add_button("E-STOP", color="red", order=2, hint=snap.backend.estop)
        self.listen(self.estop.on_click, lambda _e: session.estop())  # from every browser
        self.alarm_reset = gui.add_button("Reset alarm", order=3, visible=False)
        self.listen(self.alarm_reset.on_click, self.on(session.reset_alarm))
        tabs = gui.add_tab_group(order=4)
        simulated = snap.backend.simulated  # the simulation's own tabs, on it only
        with tabs.add_tab("Cell"):
            self.cell: CellPanel | NetworkPanel = (
                CellPanel(self) if simulated else NetworkPanel(self)
            )
        with tabs.add_tab("Frames"):
            self.frames = FramesPanel(self)
        with tabs.add_tab("Teach"):
            self.teach = TeachPanel(self)
        with tabs.add_tab("Control"):
            self.control = ControlPanel(self)
        with tabs.add_tab("Result"):
            self.result = ResultPanel(self)
        self.metrology: list[RepeatabilityPanel | CalibrationPanel] = []
        if simulated:
            with tabs.add_tab("Repeatability"):
                self.repeatability = RepeatabilityPanel(self)
            with tabs.add_tab("Calibration"):
                self.calibration = CalibrationPanel(self)
            self.metrology = [self.repeatability, self.calibration]
        with gui.add_folder("Live plots", order=5):
            self.plots = LivePlots(server)
        self.gizmo = server.scene.add_transform_controls(
            "/gizmo", scale=0.15, disable_sliders=True, visible=False
        )
        self.listen(self.gizmo.on_update, self._gizmo_moved)
        self._events_seen = snap.events[-1].number if snap.events else 0
        self._shown = self._plotted = -1  # the snapshots the scene and the plots show
        self._ticks = 0
        self.listen(server.on_client_connect, self._connect)
        self.listen(server.on_client_disconnect, self._disconnect)

    # -- callbacks, commands and their guards -------------------------------------------

    def listen(self, register: Callable[[Callable[[Any], None]], Any], fn: Callable) -> None:
        """Register ``fn`` (a widget's, the gizmo's or a connection's callback) through
        ``register``, so that whatever it raises becomes a notification to the browser it
        served (and a traceback on stderr), never a lost callback or a disconnect."""

        def guarded(event: Any) -> None:
            try:
                fn(event)
            except Exception as e:
                traceback.print_exc(file=sys.stderr)
                self.errors[:] = [*self.errors[-9:], f"{type(e).__name__}: {e}"]
                client = getattr(event, "client", event)  # a connection's callback: the client
                if hasattr(client, "add_notification"):
                    self.notify(client, "Error", f"{type(e).__name__}: {e}", "red")

        register(guarded)

    def notify(self, client: Any, title: str, body: str, color: str = "blue") -> None:
        client.add_notification(
            title, body, auto_close_seconds=NOTIFY_SECONDS, color=color, with_close_button=True
        )

    def refuse_watcher(self, client: Any) -> None:
        holder = self.token.holder
        who = "no one" if holder is None else f"browser {holder}"
        self.notify(
            client, "Watching only", f"{who} has control; press Take control to command", "yellow"
        )

    def command(self, event: Any, fn: Callable[[], Any], reads: Sequence[Field] = ()) -> bool:
        """Run ``fn`` for the browser of ``event`` if it holds control, once the fields it
        ``reads`` are committed (what they show is what it uses); a refusal (a field's, or
        the engine's: bad input, a busy cell) is shown to that browser. True if the engine
        took it."""
        client = event.client
        if client is None:
            return False
        if not self.token.holds(event.client_id):
            self.refuse_watcher(client)
            return False
        if not all([f.commit(client) for f in reads]):  # every field told, not the first
            return False
        try:
            fn()
        except (DpcError, ValueError) as e:  # bad input, a busy cell, a bad cell file
            self.notify(client, "Refused", str(e), "red")
            return False
        return True

    def on(self, fn: Callable[[], Any], reads: Sequence[Field] = ()) -> Callable[[Any], None]:
        """A button's callback: `command` ``fn``."""

        def callback(event: Any) -> None:
            self.command(event, fn, reads)

        return callback

    def editable(self, handle: Any, apply: Callable[[], None]) -> None:
        """Route every update of ``handle`` (a dropdown, a checkbox) through `edit`."""
        self._values[id(handle)] = handle.value
        self.listen(handle.on_update, lambda e: self.edit(e, handle, apply))

    def watch_only(self, handle: Any) -> None:
        """An input (a dropdown, a checkbox, a name) that commands nothing by itself: only the
        holder may change it (a watcher's edit is reverted)."""
        self._values[id(handle)] = handle.value

        def changed(event: Any) -> None:
            if event.client is None or self.token.holds(event.client_id):
                self._values[id(handle)] = handle.value
                return
            self.refuse_watcher(event.client)
            handle.value = self._values[id(handle)]

        self.listen(handle.on_update, changed)

    def edit(self, event: Any, handle: Any, apply: Callable[[], None]) -> None:
        """An input that commands the engine: ``apply`` for the holder; reverted otherwise, or
        when the engine (or the input checks before it) refuses."""
        if event.client is None:  # the HMI's own write
            self._values[id(handle)] = handle.value
            return
        previous = self._values.get(id(handle), handle.value)
        if self.command(event, apply):
            self._values[id(handle)] = handle.value
            return
        handle.value = previous
        self.control.refresh(self.session.snapshot(), force=True)

    def _take(self, event: Any) -> None:
        if event.client is None:
            return
        previous = self.token.take(event.client_id)
        self.notify(
            event.client,
            "You have control",
            "Commands from this browser now reach the cell",
            "green",
        )
        if previous is not None and previous != event.client_id:
            old = self.server.get_clients().get(previous)
            if old is not None:
                self.notify(
                    old, "Control taken", f"browser {event.client_id} took control", "yellow"
                )
        self._show_clients()

    def _connect(self, client: Any) -> None:
        self._client_md[client.client_id] = client.gui.add_markdown("", order=0.5)
        self._show_clients()

    def _disconnect(self, client: Any) -> None:
        self._client_md.pop(client.client_id, None)
        if self.token.release(client.client_id):
            self._show_clients()

    def _show_clients(self) -> None:
        holder = self.token.holder
        for cid, md in list(self._client_md.items()):
            md.content = (
                f"**Browser {cid}: IN CONTROL**"
                if cid == holder
                else f"Browser {cid}: watching"
                + ("" if holder is None else f" (browser {holder} in control)")
            )

    def show_gizmo(self, on: bool) -> None:
        if on:
            T = self.session.snapshot().T_B_W
            self.gizmo.position, self.gizmo.wxyz = T[:3, 3], wxyz(T[:3, :3])
        self.gizmo.visible = on

    def _gizmo_moved(self, event: Any) -> None:
        if event.phase != "end":
            return
        T_B_W0 = self.session.snapshot().spec.workpiece.T_B_W
        g = self.gizmo
        R = viser.transforms.SO3(np.asarray(g.wxyz)).as_matrix()
        move = xyzwpr_mmdeg_from_pose(invert_transform(T_B_W0) @ make_transform(R, g.position))
        if not self.command(event, lambda: self.session.move_workpiece(move)):
            self.show_gizmo(True)  # back where the cube is

    # -- presentation -------------------------------------------------------------------

    def _build_scene(self, snap: Snapshot) -> None:
        if self.scene is not None:
            self.scene.remove()
        self.scene = CellScene(self.server, snap.spec, list(snap.joint_names), snap.T_B_root)
        self._robot = snap.robot
        # Seen from the front, between the robot's base and the cube, from a distance that
        # grows with the cell (the M-20iA's is three times the LR Mate's).
        c = snap.T_B_W[:3, 3]
        look_at = 0.5 * c
        direction = np.array([1.0, -1.0, 0.55]) / np.linalg.norm([1.0, -1.0, 0.55])
        position = look_at + (2.2 * float(np.linalg.norm(c)) + 0.4) * direction
        cam = self.server.initial_camera
        cam.look_at, cam.position = tuple(look_at), tuple(position)
        for client in self.server.get_clients().values():
            try:  # a browser's camera is what that browser last reported
                client.camera.look_at, client.camera.position = tuple(look_at), tuple(position)
            except (TypeError, ValueError):
                pass

    def _status(self, snap: Snapshot) -> str:
        state = f"**Busy:** {plain(snap.busy)}" if snap.busy else "**Ready**"
        if snap.alarm:
            state = f"**ALARM {plain(snap.alarm)}**"
        lost = [f"**{plain(m.name)} LOST** ({plain(m.lost)})" for m in snap.models if m.lost]
        seen = sum(int((m.states == TargetState.VISIBLE).sum()) for m in snap.models)
        total = sum(len(m.states) for m in snap.models)
        if snap.error is None:
            err = "error: –"
        else:
            e = snap.error * np.array([1e3] * 3 + [180 / np.pi] * 3)
            err = (
                f"error X {e[0]:+.3f} Y {e[1]:+.3f} Z {e[2]:+.3f} mm · "
                f"W {e[3]:+.3f} P {e[4]:+.3f} R {e[5]:+.3f}°"
            )
        # The simulation's time is the run's; over the network the clock is the PC's own.
        where = (
            "over the network" if snap.sim is None else f"seed {snap.sim.seed} · t {snap.t:.2f} s"
        )
        link = "" if snap.link_fault is None else " · **controller not answering**"
        return (
            f"**{plain(snap.robot_model)}** · {where} · {state}{link}\n\n"
            f"{err}\n\ntargets seen {seen}/{total}" + ("" if not lost else " · " + " · ".join(lost))
        )

    def refresh(self) -> None:
        """One tick of the presentation loop."""
        snap = self.session.snapshot()
        self._ticks += 1
        if snap.robot != self._robot:
            self._build_scene(snap)
        if snap.number != self._shown and self.scene is not None:
            self.scene.update(snap)
        self._shown = snap.number
        if self._ticks % PLOT_EVERY == 0 and snap.number != self._plotted:
            self.plots.update(snap)
            self._plotted = snap.number
        if self._ticks % PANEL_EVERY == 0:
            self.status.content = self._status(snap)
            self.alarm_reset.visible = snap.alarm is not None
            self.cell.refresh(snap)
            self.frames.refresh(snap)
            self.teach.refresh(snap)
            self.control.refresh(snap)
            self.result.refresh(snap)
            for panel in self.metrology:
                panel.refresh(snap)
        new = [e for e in snap.events if e.number > self._events_seen]
        if new:
            self._events_seen = new[-1].number
            for client in self.server.get_clients().values():
                for e in new:
                    self.notify(client, e.title, e.text, LEVEL_COLOURS.get(e.level, "blue"))

    def run(self, stop: threading.Event, duration: float | None = None) -> None:
        """The presentation loop, until ``stop`` is set (or for ``duration`` seconds)."""
        t_end = None if duration is None else time.monotonic() + duration
        while not stop.is_set() and (t_end is None or time.monotonic() < t_end):
            t0 = time.monotonic()
            try:
                self.refresh()
            except Exception as e:  # a bug shown on stderr (once), not a dead HMI
                key = f"{type(e).__name__}: {e}"
                if key not in self._tick_errors:
                    self._tick_errors.add(key)
                    traceback.print_exc(file=sys.stderr)
            stop.wait(max(0.0, PERIOD - (time.monotonic() - t0)))


def check_bindable(host: str) -> None:
    """Refuse a host this machine cannot listen on: viser would try 1000 ports on it, then
    wait for ever for a server that never started."""
    try:
        family, kind, _, _, address = socket.getaddrinfo(host, 0, type=socket.SOCK_STREAM)[0]
        with socket.socket(family, kind) as probe:
            probe.bind(address)  # port 0: any, to see that the address is this machine's
    except OSError as e:
        raise InputError(
            f"cannot serve on host {host!r} ({e}); allowed: an address of this machine"
        ) from None


@dataclass(frozen=True)
class Network:
    """Where a cell over the network is (`Session.connect`'s addresses)."""

    controller: str
    tracker: str
    dpm: str | None = None
    truth: str | None = None


def serve(
    robot: str = "lrmate200ic",
    host: str = "127.0.0.1",
    port: int = 8080,
    *,
    seed: int = 0,
    duration: float | None = None,
    record_dir: str | Path | None = "runs",
    network: Network | None = None,
) -> None:
    """Start the session (on the simulated cell, or on the cell at ``network``) and the
    server; run until interrupted (or for ``duration`` s).

    Raises:
        InputError: ``host`` is no address of this machine, or an address is malformed.
        RobotError: The cell over the network could not be reached.
    """
    check_bindable(host)
    if network is None:
        session = Session(robot, seed=seed, record_dir=record_dir)
    else:
        session = Session.connect(
            robot,
            controller=network.controller,
            tracker=network.tracker,
            dpm=network.dpm,
            truth=network.truth,
            record_dir=record_dir,
        )
    server = viser.ViserServer(host=host, port=port, verbose=False)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    # A process that will not stop can be asked where it is: SIGUSR1 prints every thread's
    # stack to stderr (the end-to-end test does so before it gives up on a shutdown).
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    try:
        hmi = Hmi(server, session)
        actual = server.get_port()
        if actual != port and port != 0:
            print(f"dpc hmi: port {port} is taken; serving on {actual}", flush=True)
        print(f"dpc hmi: http://{host}:{actual}  (Ctrl-C to stop)", flush=True)
        hmi.run(stop, duration)
    except KeyboardInterrupt:
        pass
    finally:
        stop.set()
        session.close()
        server.stop()
