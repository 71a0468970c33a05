"""``dpc bench dpc --transport wire``: the correction cycles over the network, side by side
with the same trials in process.

Each trial is the in-process bench's (`engine.bench.dpc`): the robot, the noise and the
stops drawn from its seed, an initial error of the paper's size. Over the wire, the cell is
a ``dpc sim serve`` process of its own on free loopback ports, and the run reaches it through
RMI (PR mode) or RMI and SNPX or Stream Motion (DPM mode), the tracker's stream and the truth
port, in real time. The in-process run of the same seeds is the reference: success
(converged and the true final error inside the tolerance) and the median time to tolerance
of each transport, their ratio, and the round trips of RMI's commands and SNPX's requests
(p50, p99).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from itertools import product

import numpy as np

from engine.bench.dpc import ROBOTS, TOLERANCE, initial_error
from engine.cell.description import load_cell
from engine.sim.experiment import check_initial_error, resolved_settings, run_experiment
from engine.wire.connect import open_run
from engine.wire.fanuc_link import FanucLink
from engine.wire.rmi_link import RmiLink

LINKS = ("snpx", "stream-motion", "rmi")  # DPM by SNPX or Stream Motion, PR by RMI
ALGORITHM = "best"
CONCURRENT = 2  # trials at once: each is paced by the wall clock, not the CPU
SERVE_TIMEOUT = 60.0  # [s] for a served cell to print its ports
FREE_PORTS = [
    *(
        "--rmi-port",
        "0",
        "--rmi-session-port",
        "0",
        "--snpx-port",
        "0",
        "--stream-motion-port",
        "0",
    ),
    *("--tracker-port", "0", "--truth-port", "0"),
]


def _serve(robot: str, k: int) -> tuple[subprocess.Popen[str], dict[str, int]]:
    command = [sys.executable, "-m", "engine.cli.main", "sim", "serve", "--robot", robot]
    command += ["--seed", str(k), "--robot-seed", str(1000 + k), *FREE_PORTS]
    proc = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    line = proc.stdout.readline()  # the ports, once every one listens
    if not line:
        proc.kill()
        raise RuntimeError(
            f"dpc sim serve did not start: {proc.stderr.read() if proc.stderr else ''}"
        )
    return proc, json.loads(line)


def _wire_trial(robot: str, via: str, k: int) -> dict:
    """One trial over the wire (``via`` one of `LINKS`): its success, time to tolerance and
    round trips."""
    mode = "pr" if via == "rmi" else "dpm"
    spec = load_cell(robot)
    e0 = check_initial_error(spec, initial_error(ROBOTS[robot], np.random.default_rng([k, 17])))
    settings, facts = resolved_settings(spec, mode, ALGORITHM, None)
    proc, ports = _serve(robot, k)
    try:
        at = "127.0.0.1"
        run = open_run(
            spec,
            controller=f"rmi://{at}:{ports['rmi']}",
            dpm=None if via == "rmi" else f"{via}://{at}:{ports[via.replace('-', '_')]}",
            tracker=f"tcp://{at}:{ports['tracker']}",
            truth=f"tcp://{at}:{ports['truth']}",
            mode=mode,
        )
        try:
            report = run.run(e0, settings, facts, algorithm=ALGORITHM)
            link = run.link
            assert isinstance(link, RmiLink)
            rmi = list(link.rmi.round_trips)
            snpx = list(link.snpx.round_trips) if isinstance(link, FanucLink) else []
        finally:
            run.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    inside = bool(np.all(np.abs(report["final_error_true"]) <= TOLERANCE))
    return {
        "seed": k,
        "reason": report["reason"],
        "converged": report["converged"],
        "success": report["converged"] and inside,
        "time": report["time_to_tolerance_s"],
        "rmi": rmi,
        "snpx": snpx,
    }


def _in_process(robot: str, mode: str, k: int) -> dict:
    e0 = initial_error(ROBOTS[robot], np.random.default_rng([k, 17]))
    r = run_experiment(
        robot, mode=mode, algorithm=ALGORITHM, initial_error_mmdeg=e0, seed=k, robot_seed=1000 + k
    )
    inside = bool(np.all(np.abs(r["final_error_true"]) <= TOLERANCE))
    return {
        "converged": r["converged"],
        "success": r["converged"] and inside,
        "time": r["time_to_tolerance_s"],
    }


def _summary(out: list[dict]) -> dict:
    times = np.array([o["time"] for o in out if o["converged"] and o["time"] is not None])
    n = len(out)
    return {
        "failures": {o["seed"]: o["reason"] for o in out if not o["success"] and "seed" in o},
        "success_rate": round(sum(o["success"] for o in out) / n, 4),
        "converged_rate": round(sum(o["converged"] for o in out) / n, 4),
        "median_time_s": round(float(np.median(times)), 3) if len(times) else None,
    }


def _percentiles_ms(samples: list[float]) -> dict | None:
    if not samples:
        return None
    a = np.array(samples) * 1e3
    return {
        "p50_ms": round(float(np.percentile(a, 50)), 3),
        "p99_ms": round(float(np.percentile(a, 99)), 3),
        "n": len(a),
    }


def bench_wire(trials: int, *, robots: tuple[str, ...] = tuple(ROBOTS)) -> dict:
    rows = []
    for robot, via in product(robots, LINKS):
        mode = "pr" if via == "rmi" else "dpm"
        t0 = time.perf_counter()
        with ThreadPoolExecutor(CONCURRENT) as pool:
            wire = list(pool.map(_wire_trial, [robot] * trials, [via] * trials, range(trials)))
        wall = time.perf_counter() - t0
        local = [_in_process(robot, mode, k) for k in range(trials)]
        w, p = _summary(wire), _summary(local)
        ratio = (
            round(w["median_time_s"] / p["median_time_s"], 3)
            if w["median_time_s"] and p["median_time_s"]
            else None
        )
        rows.append(
            {
                "robot": robot,
                "mode": mode,
                "link": via,
                "algorithm": ALGORITHM,
                "trials": trials,
                "wire": w,
                "in_process": p,
                "median_wire_over_in_process": ratio,
                "round_trip_rmi": _percentiles_ms([x for o in wire for x in o["rmi"]]),
                "round_trip_snpx": _percentiles_ms([x for o in wire for x in o["snpx"]]),
                "wall_s": round(wall, 1),
            }
        )
    return {
        "item": "bench dpc --transport wire",
        "trials": trials,
        "rows": rows,
        "targets": {"wire_success_rate": 0.99, "median_wire_over_in_process": 1.15},
    }
