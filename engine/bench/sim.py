"""``dpc bench sim``: how many times faster than real time the simulated cell runs.

The scenario is 10 s of a correction cycle's traffic: a linear move to an approach pose,
DPM offsets streamed at every tracker frame while both models are tracked, a move back, and
rest. The tracker runs at 29 Hz with every model registered, the controller at 125 Hz, and
the PC side reads every frame through the tracker stream and talks through the robot link.
"""

from __future__ import annotations

import os
import platform
import time
from dataclasses import replace

import numpy as np

from engine.cell.description import load_cell
from engine.geometry import pose_from_xyzwpr_mmdeg
from engine.sim.cell import SimCell
from engine.sim.links import SimRobotLink, SimTrackerStream


def make_cell(robot: str, seed: int) -> SimCell:
    """The cell of the scenario, tracking the two models of a correction cycle."""
    spec = load_cell(robot)
    spec = replace(spec, models=tuple(m for m in spec.models if m.name in ("tool", "workpiece")))
    return SimCell(spec, seed=seed)


def run_scenario(cell: SimCell, seconds: float) -> dict:
    """Run the scenario on a fresh cell for ``seconds`` of simulated time."""
    link, stream = SimRobotLink(cell), SimTrackerStream(cell)
    start = link.read_pose()
    away = start @ pose_from_xyzwpr_mmdeg([20.0, 15.0, 30.0, 1.0, -1.0, 2.0])
    frames = tracked = 0
    phase = "out"
    link.write_pr(1, away)
    link.write_pr(2, start)
    link.move_pr(1, 0.2)
    dpm_until = 0.0
    while cell.now < seconds:
        frame = stream.next_frame()
        frames += 1
        tracked += sum(not m.lost for m in frame.models.values())
        if phase == "out" and link.motion_done():
            link.dpm_enable()
            phase, dpm_until = "dpm", cell.now + 5.0
        elif phase == "dpm":
            if cell.now >= dpm_until:
                link.dpm_disable()
                link.move_pr(2, 0.2)
                phase = "back"
            elif link.dpm_consumed():
                k = frame.index
                link.dpm_write(
                    np.array(
                        [
                            0.05e-3 * np.sin(k / 5),
                            0.05e-3 * np.cos(k / 7),
                            0.03e-3,
                            1e-5 * np.sin(k / 3),
                            0.0,
                            -1e-5,
                        ]
                    )
                )
        elif phase == "back" and link.motion_done():
            phase = "rest"
    return {
        "frames": frames,
        "models_tracked": tracked,
        "ticks": cell._ticks,
        "sim_seconds": cell.now,
        "final_phase": phase,
        "tracker_hz": cell.spec.tracker.rate,
        "controller_hz": 1 / cell.spec.controller.itp,
    }


QUIET_CPU_REFERENCE = 0.028  # [s] `cpu_reference` on the 2-core Xeon of 2026-12-13, quiet


def cpu_reference() -> float:
    """Seconds for a fixed pure-Python loop (10⁶ additions): the machine's speed at the time
    of the run, so that results from a slow and a fast moment can be compared."""
    t0 = time.perf_counter()
    total = 0
    for i in range(1_000_000):
        total += i
    return time.perf_counter() - t0


def bench_sim(
    robot: str = "lrmate200ic", *, seconds: float = 10.0, repeats: int = 3, seed: int = 0
) -> dict:
    """Run the scenario ``repeats`` times on one core; report the median and best factor."""
    pinned = hasattr(os, "sched_setaffinity")
    if pinned:
        cpus = os.sched_getaffinity(0)
        os.sched_setaffinity(0, {min(cpus)})
    try:
        run_scenario(make_cell(robot, seed), 1.0)  # warm-up: imports, caches, CPU clock
        walls, refs, info = [], [], {}
        for k in range(repeats):
            cell = make_cell(robot, seed + k)  # set-up (URDF, models) is not part of the run
            refs.append(cpu_reference())
            t0 = time.perf_counter()
            info = run_scenario(cell, seconds)
            walls.append(time.perf_counter() - t0)
    finally:
        if pinned:
            os.sched_setaffinity(0, cpus)
    factors = [info["sim_seconds"] / w for w in walls]
    # As on a quiet machine: each run's factor scaled by the speed measured just before it.
    normalised = [f * r / QUIET_CPU_REFERENCE for f, r in zip(factors, refs, strict=True)]
    return {
        "item": "bench sim",
        "robot": robot,
        "realtime_factor": round(float(np.median(factors)), 1),
        "realtime_factor_best": round(max(factors), 1),
        "realtime_factor_normalised": round(float(np.median(normalised)), 1),
        "wall_seconds": [round(w, 4) for w in walls],
        "cpu_reference_s": round(float(np.median(refs)), 4),
        "quiet_cpu_reference_s": QUIET_CPU_REFERENCE,
        "target": 100.0,
        **info,
        "python": platform.python_version(),
        "numpy": np.__version__,
    }
