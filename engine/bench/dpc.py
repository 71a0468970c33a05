"""``dpc bench dpc``: Monte Carlo of the correction cycles, the paper's and the project's best.

Each trial draws a robot (its kinematic errors), the tracker noise and the stop errors from
its seed, and an initial error of the paper's size: every component of the paper's table
for that robot (Table 1, LR Mate; Table 3, M-20iA) scaled by a factor drawn in [0.5, 1.2],
with a random sign. A trial succeeds when the cycle converges and the *true* final error is
inside the tolerance on every axis. Rows run in parallel on the machine's cores.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from itertools import product

import numpy as np

from engine.cell.description import load_cell
from engine.control import Pid
from engine.dpc.cycles import CellFacts
from engine.dpc.error import cycle_error, teach
from engine.dpc.guards import FrameGuard
from engine.dpc.moving_estimate import MovingEstimate
from engine.dpc.rest_estimate import RestEstimate, frames_to_confirm
from engine.dpc.runner import MODELS
from engine.dpc.settings import DpcSettings, preset
from engine.filters.static_model import StaticModelFilter
from engine.reproduce.tables import TABLE_1, TABLE_3
from engine.sim.cell import SimCell
from engine.sim.experiment import per_correction_limit, run_experiment, workpiece_centroid
from engine.sim.links import SimTrackerStream

ROBOTS = {"lrmate200ic": TABLE_1, "m20ia": TABLE_3}
MODES = ("dpm", "pr")
ALGORITHMS = ("paper", "best")
TOLERANCE = np.array([0.050] * 3 + [0.050] * 3)  # mm, deg


def initial_error(table: tuple[float, ...], rng: np.random.Generator) -> np.ndarray:
    scale = rng.uniform(0.5, 1.2, 6) * rng.choice([-1.0, 1.0], 6)
    return np.array(table) * scale


def _trial(args: tuple[str, str, str, int]) -> tuple[bool, bool, float | None]:
    robot, mode, algorithm, k = args
    e0 = initial_error(ROBOTS[robot], np.random.default_rng([k, 17]))
    r = run_experiment(
        robot, mode=mode, algorithm=algorithm, initial_error_mmdeg=e0, seed=k, robot_seed=1000 + k
    )
    inside = bool(np.all(np.abs(r["final_error_true"]) <= TOLERANCE))
    return r["converged"], r["converged"] and inside, r["time_to_tolerance_s"]


def iteration_time_us(robot: str = "lrmate200ic", n: int = 2000) -> dict[str, float]:
    """Median compute time of one control iteration [µs], for each algorithm: both models
    registered from their targets (a tracker frame), the runner's guards on it, the filter,
    the error (eq. 6–14), and the control law (the paper's: block RMS and the PID; the
    project's: the workpiece held as taught, the estimate at rest and the one of a DPM
    correction's frames, and the decision between confirming and correcting)."""
    cell = SimCell(robot, seed=0)
    stream = SimTrackerStream(cell)
    taught = teach(stream, workpiece_centroid=workpiece_centroid(cell.spec))
    R_C_U = (cell.tracker.T_C_B @ cell.T_B_U_true)[:3, :3]
    settings = preset(cell.spec, "paper", "dpm")
    pid = Pid(settings.gains, per_correction_limit(cell, settings))
    f_tool, f_work = settings.make_filter(), settings.make_filter()
    facts = CellFacts.of(cell.spec, "best")
    assert facts.frame_sigma is not None and taught.workpiece_centroid is not None
    tol = DpcSettings().tolerance
    workpiece = StaticModelFilter(taught.workpiece_centroid, reference=taught.workpiece)
    ctl = cell.spec.controller
    assert facts.lever is not None
    lever, floor = facts.lever, facts.frame_sigma

    def begin() -> MovingEstimate:
        """The model of a correction of the paper's size sent just before the frames."""
        u = np.array(TABLE_1) * np.array([1e-3] * 3 + [np.pi / 180] * 3)
        still = 0.05 * np.repeat([tol[0], tol[3]], 3)
        rate = ctl.dpm.per_itp / ctl.itp
        return MovingEstimate(u, -1.0, ctl.itp, rate, ctl.servo_tau, lever, floor, still)

    moving = begin()
    guard = FrameGuard(cell.spec.tracker.rate)
    paper, best = [], []
    for k in range(n):
        t0 = time.perf_counter()
        frame = cell._expose(k / 29.0)  # registration of every model's visible targets
        T_C_T, T_C_W = frame.pose("tool"), frame.pose("workpiece")
        assert T_C_T is not None and T_C_W is not None  # the home pose sees every target
        # The runner's guards, the same for every cycle: liveness, content, the raw error's
        # consistency with the last frame's.
        frame = replace(frame, index=k + 1, t_exposure=k / 29.0, t_delivery=k / 29.0)
        guard.live(frame, frame.t_delivery)
        guard.content(frame, MODELS)
        guard.consistent(cycle_error(T_C_T, T_C_W, taught, R_C_U), k / 29.0)
        t1 = time.perf_counter()
        f_tool.update(T_C_T)
        f_work.update(T_C_W)
        e = cycle_error(T_C_T, T_C_W, taught, R_C_U)
        pid.update(e, 1 / 29)
        t2 = time.perf_counter()
        e_best = cycle_error(T_C_T, workpiece.update(T_C_W), taught, R_C_U)
        # With DPM every frame after a correction goes to the moving estimate (the costlier
        # path; at rest after a PR move, RestEstimate takes the frame instead).
        moving.add(k / 29.0, e_best)
        mean, var = moving.value()
        sem = np.sqrt(var)
        fixed = taught.sigma(workpiece.holds_reference)
        frames_to_confirm(mean, sem**2, facts.frame_sigma, fixed, tol)
        after = RestEstimate(facts.frame_sigma)
        after.prior, after.prior_var = mean, sem**2
        after.corrected(mean)
        frames_to_confirm(sem, after.prior_var, facts.frame_sigma, fixed, tol)
        t3 = time.perf_counter()
        if moving.n_known >= 30:  # a cycle corrects or converges long before
            moving = begin()
        paper.append(t2 - t0)
        best.append((t1 - t0) + (t3 - t2))
    return {"paper": float(np.median(paper) * 1e6), "best": float(np.median(best) * 1e6)}


def lower_bound_s(robot: str, mode: str) -> float:
    """The fastest any cycle could be, from the cell's limits, for the paper's initial error:
    a frame and the tracker's latency to see the error, the largest axis at the fastest rate
    the robot allows (DPM per-period limits, or the linear speed, acceleration and rotation
    limits of a move, with the FINE settling), and a frame to see it done."""
    spec = load_cell(robot)
    e = np.abs(np.array(ROBOTS[robot])) * np.array([1e-3] * 3 + [np.pi / 180] * 3)
    see = 2 / spec.tracker.rate + spec.tracker.latency
    ctl = spec.controller
    if mode == "dpm":
        rate = ctl.dpm.per_itp / ctl.itp
        return see + float((e / rate).max())
    dist, angle = float(np.linalg.norm(e[:3])), float(np.linalg.norm(e[3:]))

    def trapezoid(d: float, v: float, a: float) -> float:
        return 2 * np.sqrt(d / a) if d * a < v * v else d / v + v / a

    move = max(
        trapezoid(dist, ctl.linear_speed, ctl.linear_accel),
        trapezoid(angle, ctl.rotation_speed, ctl.rotation_accel),
    )
    return see + move + ctl.settle_time


def bench_dpc(
    trials: int = 200,
    *,
    robots: tuple[str, ...] = tuple(ROBOTS),
    modes: tuple[str, ...] = MODES,
    workers: int | None = None,
) -> dict:
    workers = workers or max(1, min(2, os.cpu_count() or 1))
    rows, walls = [], {}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        for robot, mode, algorithm in product(robots, modes, ALGORITHMS):
            t0 = time.perf_counter()
            out = list(pool.map(_trial, [(robot, mode, algorithm, k) for k in range(trials)]))
            walls[(robot, mode, algorithm)] = time.perf_counter() - t0
            times = np.array([t for c, _, t in out if c and t is not None])
            rows.append(
                {
                    "robot": robot,
                    "mode": mode,
                    "algorithm": algorithm,
                    "trials": trials,
                    "converged_rate": round(sum(c for c, _, _ in out) / trials, 4),
                    "success_rate": round(sum(s for _, s, _ in out) / trials, 4),
                    "median_time_s": round(float(np.median(times)), 3) if len(times) else None,
                    "p95_time_s": round(float(np.percentile(times, 95)), 3) if len(times) else None,
                    "wall_s": round(walls[(robot, mode, algorithm)], 1),
                }
            )
    ratios = []
    median = {(r["robot"], r["mode"], r["algorithm"]): r["median_time_s"] for r in rows}
    for robot, mode in product(robots, modes):
        paper, best = median[(robot, mode, "paper")], median[(robot, mode, "best")]
        if isinstance(paper, float) and isinstance(best, float):
            ratios.append(
                {
                    "robot": robot,
                    "mode": mode,
                    "best_over_paper": round(best / paper, 3),
                    "lower_bound_s": round(lower_bound_s(robot, mode), 3),
                }
            )
    return {
        "item": "bench dpc",
        "trials": trials,
        "workers": workers,
        "rows": rows,
        "ratios": ratios,
        "iteration_us": {k: round(v, 1) for k, v in iteration_time_us().items()},
        "targets": {
            "paper_within": 0.35,
            "best_success_rate": 0.99,
            "best_over_paper": 0.5,
            "iteration_us": 1000.0,
            "row_wall_s": 60.0,
        },
    }
