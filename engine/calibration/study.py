"""A numerical study of the calibration with known truth: the cell's true arm (pinocchio, its
joint placements perturbed) gives the points, isotropic noise is added, poses are chosen and the
parameters identified, and the result is compared with the truth on the held-out poses.

This is where the method is checked (``dpc bench calibration``): the model can represent the
true arm exactly, so what is left is the noise and nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from engine.calibration.chain import (
    NAMES,
    Chain,
    ChainGeometry,
    FreeSet,
    chain_geometry,
    kind,
    position_only,
)
from engine.calibration.identify import Identification, PoseSet, select_and_identify
from engine.calibration.plan import measured_point
from engine.cell.description import CellSpec, load_cell
from engine.geometry import invert_transform
from engine.robot.accuracy import random_configurations
from engine.robot.model import ArmModel
from engine.robot.truth import TrueArm, add_payload

Array = NDArray[np.float64]

CANDIDATES = 800
SELECTED = 100


def gravity_arm(spec: CellSpec, nominal: ArmModel) -> ArmModel:
    """The nominal arm carrying the cell's payload: the gravity torques of the compliance."""
    return nominal.with_model(
        add_payload(pin.Model(nominal.model), spec.payload_mass, spec.payload_com_F)
    )


def true_parameters(
    true_arm: TrueArm, p_F: Array, T_C_B: Array, nominal: ChainGeometry, T_ref_1: Array
) -> Array:
    """The 45 values of the true arm in the chain's parameterisation, with the base about
    ``T_ref_1`` (that of an identification), for comparison with an estimate."""
    g = chain_geometry(
        true_arm.arm, p_F, q0=true_arm.joint_offsets, compliance=true_arm.compliance, like=nominal
    )
    return Chain(T_C_B @ g.T_B_1).rebased(g.params, T_ref_1)  # g's base part is zero


def parameter_difference(a: Array, b: Array) -> Array:
    """``a − b`` with angles wrapped to (−π, π]."""
    d = a - b
    ang = np.array([kind(n) == "angle" for n in NAMES])
    d[ang] = (d[ang] + np.pi) % (2 * np.pi) - np.pi
    return d


@dataclass(frozen=True)
class StudyResult:
    """One run of the study; errors [m]."""

    identification: Identification
    nominal: ChainGeometry
    poses: PoseSet  # every candidate, as measured
    true_points: Array  # (N, 3) where the point truly was [m]
    selected: tuple[int, ...]
    o1_selected: float
    o1_random: float
    o1_curve: Array
    held_out_truth: Array  # distance of the prediction from the true point, per held-out pose
    held_out_measured: Array  # ... from the noisy measurement
    z_scores: Array  # (estimate − truth) / standard error, per free parameter
    start_errors: Array  # the nominal chain (rigid base fit) against the truth, held out

    def as_record(self) -> dict:
        ident = self.identification
        return {
            "parameters": len(ident.free),
            "rank": ident.rank,
            "condition": round(ident.condition, 2),
            "sigma_mm": ident.sigma * 1e3,
            "held_out_truth_mean_mm": float(self.held_out_truth.mean() * 1e3),
            "held_out_truth_max_mm": float(self.held_out_truth.max() * 1e3),
            "held_out_measured_mean_mm": float(self.held_out_measured.mean() * 1e3),
            "nominal_mean_mm": float(self.start_errors.mean() * 1e3),
            "nominal_max_mm": float(self.start_errors.max() * 1e3),
            "z_rms": float(np.sqrt(np.mean(self.z_scores**2))),
            "o1_d_optimal": self.o1_selected,
            "o1_random": self.o1_random,
            "identify_s": ident.seconds,
            "iterations": ident.iterations,
        }


def run_study(
    spec: CellSpec | str = "lrmate200ic",
    *,
    sigma: float = 25e-6,
    seed: int = 0,
    candidates: int = CANDIDATES,
    selected: int = SELECTED,
    compliance: Array | None = None,
    fit_compliance: bool = False,
    free: FreeSet | None = None,
) -> StudyResult:
    """Draw ``candidates`` configurations, measure the true point with isotropic noise σ per
    axis [m], select ``selected`` by D-optimality, identify, validate on the others.

    ``compliance`` (rad/(N·m) per joint) replaces the cell's true compliance (default: none);
    the gears' transmission errors are off, so that the chain can represent the truth
    exactly."""
    spec = spec if isinstance(spec, CellSpec) else load_cell(spec)
    nominal_arm = ArmModel(spec.urdf)
    errors = spec.errors
    truth = TrueArm(nominal_arm, errors, spec.payload_mass, spec.payload_com_F)
    truth.compliance = np.zeros(6) if compliance is None else np.asarray(compliance, float)
    truth.transmission_amplitude = np.zeros(6)  # not a kinematic parameter: off in the study
    rng_q, rng_noise, rng_random = np.random.default_rng(seed).spawn(3)
    q = random_configurations(nominal_arm, candidates, rng_q)
    loaded = gravity_arm(spec, nominal_arm)
    tau = np.array([loaded.gravity(qi) for qi in q])
    _, p_F = measured_point(spec)
    T_C_B = invert_transform(spec.tracker.T_B_C)
    p_h = np.append(p_F, 1.0)
    true_points = np.array([(T_C_B @ truth.fk(qi) @ p_h)[:3] for qi in q])
    poses = PoseSet(q, tau, true_points + rng_noise.normal(0.0, sigma, true_points.shape))
    nominal = chain_geometry(nominal_arm, p_F)
    free = free if free is not None else position_only(compliance=fit_compliance)
    fit = select_and_identify(nominal, poses, selected, free, rng_random)
    ident, held = fit.identification, fit.held_out
    model = ident.model
    x_true = true_parameters(truth, p_F, T_C_B, nominal, model.chain.T_ref_1)
    d = parameter_difference(model.params, x_true)[list(free.indices)]
    held_poses = poses.subset(held)
    return StudyResult(
        identification=ident,
        nominal=nominal,
        poses=poses,
        true_points=true_points,
        selected=fit.selection.indices,
        o1_selected=fit.selection.o1,
        o1_random=fit.o1_random,
        o1_curve=fit.selection.o1_curve,
        held_out_truth=model.errors(held_poses, true_points[held]),
        held_out_measured=model.errors(held_poses),
        z_scores=d / ident.std_errors,
        start_errors=ident.start.errors(held_poses, true_points[held]),
    )
