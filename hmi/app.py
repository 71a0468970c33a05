"""``dpc hmi``: serve the live cell in the browser while the engine runs in real time.

The engine advances on its own thread, paced to the wall clock; the scene is refreshed at
about 20 Hz from the engine's state and never holds the engine up.
"""

from __future__ import annotations

import signal
import threading
import time

import viser

from engine import SimCell, SimTrackerStream
from hmi.scene import CellScene

SCENE_PERIOD = 0.05  # [s], 20 Hz


def serve(
    robot: str = "lrmate200ic",
    host: str = "127.0.0.1",
    port: int = 8080,
    *,
    seed: int = 0,
    duration: float | None = None,
) -> None:
    """Start the server and run until interrupted (or for ``duration`` seconds)."""
    cell = SimCell(robot, seed=seed, realtime=True)
    stream = SimTrackerStream(cell)
    server = viser.ViserServer(host=host, port=port, verbose=False)
    server.gui.configure_theme(titlebar_content=None, show_share_button=False)
    server.initial_camera.position = (1.3, -1.1, 0.7)
    server.initial_camera.look_at = (0.4, 0.0, -0.05)
    scene = CellScene(server, cell)
    server.gui.add_markdown(
        f"**{cell.spec.robot_model}** — simulated cell, tracker at {cell.spec.tracker.rate:g} Hz"
    )
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    lock = threading.Lock()

    def engine_loop() -> None:
        # One interpolation period at a time: wait for the wall clock outside the lock, then
        # compute the period (already due, so it does not sleep) holding the lock briefly.
        while not stop.is_set():
            t_next = cell.now + cell.spec.controller.itp
            cell.clock.pace(t_next)
            with lock:
                cell.advance_to(t_next)

    engine = threading.Thread(target=engine_loop, name="engine", daemon=True)
    engine.start()
    print(f"dpc hmi: http://{host}:{server.get_port()}  (Ctrl-C to stop)", flush=True)
    t_end = None if duration is None else time.monotonic() + duration
    try:
        while not stop.is_set() and (t_end is None or time.monotonic() < t_end):
            with lock:
                scene.update(stream.latest())
            time.sleep(SCENE_PERIOD)
    except KeyboardInterrupt:
        pass
    finally:
        stop.set()
        engine.join(timeout=2.0)
        server.stop()
