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
ISSUE_TARGETS = (
    "noise_free",
    "held_out_mean",
    "held_out_max",
    "sigma_within_10pct",
    "z_rms_0.85_1.15",
    "o1_5pct_above_random",
    "identify_under_5s",
)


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
    # Compliance injected at J2 and J3 (the LR Mate cell's, a strain-wave gear's 1.5e-5
    # rad/(N·m)): a kinematic fit cannot follow it, a fit with c2, c3 can (calibration.md).
    c_true = np.array([0.0, 1.5e-5, 1.5e-5, 0.0, 0.0, 0.0])
    kin = run_study(robot, sigma=SIGMA, seed=seed + 1, compliance=c_true).as_record()
    soft = run_study(robot, sigma=SIGMA, seed=seed + 1, compliance=c_true, fit_compliance=True)
    est = soft.identification.estimates()
    c_est = {k: est[f"J{k}.c"] for k in (2, 3)}
    figures |= {
        "compliance_kinematic_sigma_mm": kin["sigma_mm"],
        "compliance_kinematic_mean_mm": kin["held_out_truth_mean_mm"],
        "compliance_fit_mean_mm": float(soft.held_out_truth.mean() * 1e3),
        "compliance_fit_max_mm": float(soft.held_out_truth.max() * 1e3),
        "compliance_fit_condition": soft.identification.condition,
        "c2_relative_error": abs(c_est[2][0] / c_true[1] - 1.0),
        "c3_relative_error": abs(c_est[3][0] / c_true[2] - 1.0),
        "c3_relative_standard_error": c_est[3][1] / c_true[2],
    }
    checks = {
        "noise_free": figures["noise_free_held_out_max_mm"] < 1e-4,
        "held_out_mean": figures["held_out_truth_mean_mm_worst"] <= 0.015,
        "held_out_max": figures["held_out_truth_max_mm_worst"] <= 0.040,
        "sigma_within_10pct": figures["sigma_estimate_error_worst"] <= 0.10,
        "z_rms_0.85_1.15": 0.85 <= z_pool <= 1.15,
        "o1_5pct_above_random": figures["o1_gain_over_random_worst"] >= 0.05,
        "identify_under_5s": figures["identify_100_poses_s_worst"] < 5.0,
        # calibration.md's rows for compliance (not the issue's targets): reported, checked.
        "compliance_kinematic_sigma_above_2sigma": figures["compliance_kinematic_sigma_mm"]
        > 2 * SIGMA * 1e3,
        "compliance_kinematic_mean_above_0.04": figures["compliance_kinematic_mean_mm"] > 0.04,
        "compliance_fit_mean": figures["compliance_fit_mean_mm"] <= 0.015,
        "compliance_fit_max": figures["compliance_fit_max_mm"] <= 0.040,
        "c2_within_10pct": figures["c2_relative_error"] <= 0.10,
        "c3_within_10pct": figures["c3_relative_error"] <= 0.10,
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
        "checks": {k: bool(v) for k, v in checks.items()},
        "passed": bool(all(v for k, v in checks.items() if k in ISSUE_TARGETS)),
        "wall_s": round(time.perf_counter() - t0, 2),
        "python": platform.python_version(),
    }
