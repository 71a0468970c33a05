"""``dpc bench calibration``: the calibration method against known truth (the numerical study,
`engine.calibration.study`) and the time of one identification.

Targets (issue 5): noise-free held-out error under 1e-4 mm; with 0.025 mm of noise, held-out
error against the truth mean ≤ 0.015 mm and max ≤ 0.040 mm, estimated noise within ±10 %,
parameter z-scores RMS 0.85–1.15; D-optimal selection's O1 at least 5 % above random
selection; 100 poses identified in under 5 s.
"""

from __future__ import annotations

import platform
import time

import numpy as np

from engine.calibration.study import run_study

SIGMA = 25e-6  # [m]


def bench_calibration(robot: str = "lrmate200ic", *, seeds: int = 5, seed: int = 0) -> dict:
    """Run the study noise-free once and with noise for ``seeds`` seeds; figures in mm."""
    t0 = time.perf_counter()
    clean = run_study(robot, sigma=0.0, seed=seed)
    noisy = [run_study(robot, sigma=SIGMA, seed=seed + 1 + k) for k in range(seeds)]
    rec = [r.as_record() for r in noisy]

    def med(key: str) -> float:
        return float(np.median([r[key] for r in rec]))

    def worst(key: str) -> float:
        return float(max(r[key] for r in rec))

    gain = [r["o1_d_optimal"] / r["o1_random"] - 1.0 for r in rec]
    sigma_err = [abs(r["sigma_mm"] / (SIGMA * 1e3) - 1.0) for r in rec]
    # The z-scores of all runs pooled: for one run of 27 values the RMS itself scatters by
    # ±0.14, for the pool by ±0.14/√seeds.
    z_pool = float(np.sqrt(np.mean(np.concatenate([r.z_scores for r in noisy]) ** 2)))
    identify_s = [r["identify_s"] for r in rec]
    figures: dict[str, float] = {
        "noise_free_held_out_max_mm": float(clean.held_out_truth.max() * 1e3),
        "held_out_truth_mean_mm": med("held_out_truth_mean_mm"),
        "held_out_truth_mean_mm_worst": worst("held_out_truth_mean_mm"),
        "held_out_truth_max_mm": med("held_out_truth_max_mm"),
        "held_out_truth_max_mm_worst": worst("held_out_truth_max_mm"),
        "held_out_measured_mean_mm": med("held_out_measured_mean_mm"),
        "sigma_estimate_error_worst": float(max(sigma_err)),
        "z_rms_pooled": z_pool,
        "o1_gain_over_random_worst": float(min(gain)),
        "identify_100_poses_s_worst": float(max(identify_s)),
        "condition": med("condition"),
    }
    checks = {
        "noise_free": figures["noise_free_held_out_max_mm"] < 1e-4,
        "held_out_mean": figures["held_out_truth_mean_mm_worst"] <= 0.015,
        "held_out_max": figures["held_out_truth_max_mm_worst"] <= 0.040,
        "sigma_within_10pct": figures["sigma_estimate_error_worst"] <= 0.10,
        "z_rms_0.85_1.15": 0.85 <= z_pool <= 1.15,
        "o1_5pct_above_random": figures["o1_gain_over_random_worst"] >= 0.05,
        "identify_under_5s": figures["identify_100_poses_s_worst"] < 5.0,
    }
    return {
        "robot": robot,
        "candidates": 800,
        "selected": 100,
        "sigma_mm": SIGMA * 1e3,
        "seeds": seeds,
        **figures,
        "z_rms_per_run": [round(r["z_rms"], 3) for r in rec],
        "rank": int(min(r["rank"] for r in rec)),
        "checks": checks,
        "passed": all(checks.values()),
        "wall_s": round(time.perf_counter() - t0, 2),
        "python": platform.python_version(),
    }
