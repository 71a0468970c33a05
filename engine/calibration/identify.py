"""Identification of the calibration's parameters from measured points: a closed-form start
(the rigid fit of the nominal points to the measured ones), then Levenberg–Marquardt on the
position residuals, and what the fit tells of itself (rank, condition, noise, standard errors).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from engine.calibration.chain import (
    NAMES,
    RESIDUAL_UNIT,
    Chain,
    ChainGeometry,
    FreeSet,
    scales,
)
from engine.calibration.observability import (
    Selection,
    observability,
    scaled,
    select_d_optimal,
    select_random,
    unidentifiable,
)
from engine.errors import CalibrationError
from engine.geometry import register

Array = NDArray[np.float64]


@dataclass(frozen=True)
class PoseSet:
    """Configurations and the points measured at them.

    Attributes:
        q: (m, 6) URDF joint values the controller reported [rad].
        tau: (m, 6) gravity torques of the nominal arm at ``q`` [N·m] (for the compliance).
        points: (m, 3) the measured point, in the measuring frame [m].
    """

    q: Array
    tau: Array
    points: Array

    def __post_init__(self) -> None:
        m = len(self.q)
        for name, a, cols in (("q", self.q, 6), ("tau", self.tau, 6), ("points", self.points, 3)):
            if a.shape != (m, cols):
                raise CalibrationError(f"{name} has shape {a.shape}; expected ({m}, {cols})")
            if not np.all(np.isfinite(a)):
                raise CalibrationError(f"{name} holds NaN or inf values")

    def __len__(self) -> int:
        return len(self.q)

    def subset(self, indices: tuple[int, ...] | NDArray[np.intp]) -> PoseSet:
        idx = np.asarray(indices, dtype=np.intp)
        return PoseSet(self.q[idx], self.tau[idx], self.points[idx])


@dataclass(frozen=True)
class Calibrated:
    """A chain with its parameters: where it puts the point."""

    chain: Chain
    params: Array

    def points(self, poses: PoseSet) -> Array:
        return self.chain.points(self.params, poses.q, poses.tau)

    def errors(self, poses: PoseSet, truth: Array | None = None) -> Array:
        """(m,) distance of the predicted point from ``truth`` (default: the measured) [m]."""
        ref = poses.points if truth is None else truth
        return np.asarray(np.linalg.norm(self.points(poses) - ref, axis=1))


@dataclass(frozen=True)
class Identification:
    """The result of a fit.

    Attributes:
        model: The identified chain.
        start: The chain at the closed-form start (nominal, rigidly fitted base).
        free: What was identified.
        std_errors: (k,) standard error of each free parameter [SI], σ̂²(JᵀJ)⁻¹.
        covariance: (k, k) their covariance [SI].
        sigma: Estimated noise per coordinate, √(2·cost / (3m − k)) [m].
        rank: Numerical rank of the scaled Jacobian at the solution (k when identifiable).
        condition: Its condition number.
        iterations: Function evaluations of the solver.
        seconds: Wall time of the fit [s].
    """

    model: Calibrated
    start: Calibrated
    free: FreeSet
    std_errors: Array
    covariance: Array
    sigma: float
    rank: int
    condition: float
    iterations: int
    seconds: float

    def estimates(self) -> dict[str, tuple[float, float]]:
        """Each free parameter: (value, standard error) [SI]."""
        return {
            NAMES[k]: (float(self.model.params[k]), float(s))
            for k, s in zip(self.free.indices, self.std_errors, strict=True)
        }


def closed_form_start(nominal: ChainGeometry, poses: PoseSet) -> Calibrated:
    """The nominal chain with its base fitted rigidly to the measurements (the SVD fit of the
    nominal points in B to the measured ones): Levenberg–Marquardt's start."""
    in_B = Chain(nominal.T_B_1)
    p_B = in_B.points(nominal.params, poses.q, poses.tau)
    T_meas_B = register(p_B, poses.points).T_meas_model
    return Calibrated(Chain(T_meas_B @ nominal.T_B_1), nominal.params.copy())


def identify(nominal: ChainGeometry, poses: PoseSet, free: FreeSet) -> Identification:
    """Fit the ``free`` parameters to ``poses`` by Levenberg–Marquardt (scipy, MINPACK) from
    the closed-form start, on the three residual components of each pose.

    Raises:
        CalibrationError: Fewer residuals than parameters, or a pose set on which the free
            parameters are not all identifiable (the message names those that are not).
    """
    k = len(free)
    m = len(poses)
    if 3 * m <= k:
        raise CalibrationError(
            f"{m} poses give {3 * m} residuals for {k} parameters; at least "
            f"{k // 3 + 1} poses are needed"
        )
    t0 = time.perf_counter()
    start = closed_form_start(nominal, poses)
    chain = start.chain
    idx = list(free.indices)
    unit = scales(free.indices)
    Js0 = scaled(chain.jacobian(start.params, poses.q, poses.tau, free.indices), free.indices)
    obs = observability(Js0)
    if obs.rank < k:
        raise CalibrationError(
            f"the {k} parameters are not identifiable from these {m} poses (rank {obs.rank}); "
            f"not separable: {', '.join(unidentifiable(Js0, free.indices))}"
        )

    def full(z: Array) -> Array:
        x = start.params.copy()
        x[idx] += z * unit
        return x

    def residuals(z: Array) -> Array:
        r = poses.points - chain.points(full(z), poses.q, poses.tau)
        return np.asarray(r.reshape(-1) / RESIDUAL_UNIT)

    def jacobian(z: Array) -> Array:
        J = chain.jacobian(full(z), poses.q, poses.tau, free.indices)
        return np.asarray(-scaled(J, free.indices).reshape(3 * m, k))

    fit = least_squares(
        residuals, np.zeros(k), jac=jacobian, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15
    )
    x = full(fit.x)
    Js = fit.jac  # scaled, at the solution
    at_solution = observability(Js.reshape(m, 3, k))
    sigma2 = 2.0 * float(fit.cost) / (3 * m - k)  # [mm²]
    cov_scaled = sigma2 * np.linalg.inv(Js.T @ Js)
    cov = cov_scaled * np.outer(unit, unit)  # SI
    model = Calibrated(chain, x)
    return Identification(
        model=model,
        start=start,
        free=free,
        std_errors=np.sqrt(np.diag(cov)),
        covariance=cov,
        sigma=math.sqrt(sigma2) * RESIDUAL_UNIT,
        rank=at_solution.rank,
        condition=at_solution.condition,
        iterations=int(fit.nfev),
        seconds=time.perf_counter() - t0,
    )


@dataclass(frozen=True)
class SelectedFit:
    """A calibration from candidate poses: which were chosen, how observable, the fit.

    Attributes:
        jacobians: (N, 3, k) the scaled Jacobian of every candidate at the closed-form start.
        selection: The D-optimal choice (`select_d_optimal`).
        o1_random: O1 of as many candidates drawn at random, for comparison.
        held_out: The candidates not chosen: the validation set.
        identification: The fit on the chosen ones.
    """

    jacobians: Array
    selection: Selection
    o1_random: float
    held_out: NDArray[np.intp]
    identification: Identification


def select_and_identify(
    nominal: ChainGeometry,
    poses: PoseSet,
    selected: int,
    free: FreeSet,
    rng: np.random.Generator,
) -> SelectedFit:
    """Choose ``selected`` of ``poses`` by D-optimality on the Jacobian at the closed-form
    start (what the nominal model knows before calibrating), identify ``free`` on them, and
    keep the others for validation."""
    start = closed_form_start(nominal, poses)
    Js = scaled(start.chain.jacobian(start.params, poses.q, poses.tau, free.indices), free.indices)
    sel = select_d_optimal(Js, selected)
    rnd = select_random(len(poses), selected, rng)
    return SelectedFit(
        jacobians=Js,
        selection=sel,
        o1_random=observability(Js[list(rnd)]).o1,
        held_out=np.setdiff1d(np.arange(len(poses)), sel.indices),
        identification=identify(nominal, poses.subset(sel.indices), free),
    )
