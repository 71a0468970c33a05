"""``dpc bench hmi``: the HMI's cost while the engine runs correction cycles in real time.

One browser is connected, in a process of its own: Debian's Chromium (`hmi.browser_probe`,
rendering the page) where it is installed, else `hmi.wire_client`'s stand-in, which decodes
every message as the browser does. Either reports when each scene update (a frame with changes
of the cell's nodes) and each plot update (the position-error chart's data) arrived. The HMI
process's CPU time beyond the engine is the process's CPU time less the cell thread's, over
the cycles only.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import threading
import time

import numpy as np
import viser

from engine.bench.sim import cpu_reference
from engine.session import Session
from hmi.app import Hmi

JOG_MM = 8.0  # [mm] each cycle starts this far from the taught pose (a real correction)
PROBE_MARGIN = 6.0  # [s] the probe stays connected beyond the expected run


def _rate(times: list[float], windows: list[tuple[float, float]]) -> float:
    """Arrivals per second inside the windows."""
    t = np.asarray(times)
    n = sum(int(((t >= a) & (t <= b)).sum()) for a, b in windows)
    return n / sum(b - a for a, b in windows)


def _wait(session: Session, busy: bool, timeout: float = 60.0) -> None:
    t_end = time.monotonic() + timeout
    while (session.busy is not None) != busy:
        if time.monotonic() > t_end:
            raise TimeoutError("the session did not change state")
        time.sleep(0.002)


def bench_hmi(args: argparse.Namespace) -> dict:
    """Run ``args.repeats`` cycles (jogged away, then corrected) with one browser connected."""
    cycles = min(int(args.repeats), 10)
    session = Session(args.robot, seed=args.seed, record_dir=None)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    stop = threading.Event()
    hmi = Hmi(server, session)
    presenter = threading.Thread(target=hmi.run, args=(stop,), daemon=True)
    presenter.start()
    expected = cycles * 4.0 + 12.0  # teach 10 s, then each jog and cycle a few seconds
    browser = "chromium" if shutil.which("chromium") else "wire"
    port = str(server.get_port())
    target = (
        ["hmi.browser_probe", f"http://127.0.0.1:{port}"]
        if browser == "chromium"
        else [
            "hmi.wire_client",
            port,
        ]
    )
    probe = subprocess.Popen(
        [sys.executable, "-m", *target, str(expected)], stdout=subprocess.PIPE, text=True
    )
    try:
        while not server.get_clients():  # the browser is connected
            if probe.poll() is not None:
                raise RuntimeError(f"the {browser} probe exited before connecting")
            time.sleep(0.01)
        time.sleep(2.0)  # the page has loaded everything the server sent on connecting
        windows, cpu, engine = [], 0.0, 0.0
        session.teach("bench")  # where it stands: every cycle corrects back onto this
        session.wait_idle()
        for _ in range(cycles):
            session.jog("user", "X", JOG_MM)
            session.wait_idle()
            w0, c0, e0 = time.monotonic(), time.process_time(), session.cpu_time()
            session.start_cycle()
            _wait(session, busy=True)
            session.wait_idle()
            w1, c1, e1 = time.monotonic(), time.process_time(), session.cpu_time()
            windows.append((w0, w1))
            cpu += c1 - c0
            engine += e1 - e0
        out, _ = probe.communicate(timeout=expected + PROBE_MARGIN + 30)
    finally:
        stop.set()
        presenter.join(timeout=5)
        if probe.poll() is None:
            probe.kill()
        session.close()
        server.stop()
    seen = json.loads(out)
    wall = sum(b - a for a, b in windows)
    runs = [r.report for r in session.history.entries()]
    return {
        "robot": session.snapshot().robot,
        "browser": browser,
        "cycles": cycles,
        "converged": sum(bool(r["converged"]) for r in runs),
        "cycle_wall_s": round(wall, 2),
        "scene_hz": round(_rate(seen["scene"], windows), 1),
        "plots_hz": round(_rate(seen["plot"], windows), 1),
        "hmi_cpu_share_of_one_core": round((cpu - engine) / wall, 3),
        "engine_cpu_share_of_one_core": round(engine / wall, 3),
        "targets": {"scene_hz": ">= 20", "plots_hz": ">= 10", "hmi_cpu": "<= 0.25"},
        # The machine's speed at the time (a fixed pure-Python loop, `dpc bench sim`'s): the
        # CPU shares scale with it (0.028 s on a quiet machine of this kind).
        "cpu_reference_s": round(cpu_reference(), 4),
    }
