"""The simulated optical CMM (a Creaform C-Track 780): models, visibility, noise, registration.

At every exposure the true target positions are computed from the true poses of the bodies
the models are attached to; each target is classified (`visibility.classify`), measured with
noise (`noise.NoiseModel`), and each model's pose is the registration of its visible targets.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import ModelSpec, TrackerSpec
from engine.geometry import invert_transform, register
from engine.robot.urdf_check import Primitive
from engine.tracker.frame import MIN_TARGETS, ModelMeasurement, TrackerFrame
from engine.tracker.noise import NoiseModel
from engine.tracker.visibility import Occluders, TargetState, Volume, classify

_STATE_WORDS = {
    TargetState.OUT_OF_VIEW: "out of view",
    TargetState.BAD_INCIDENCE: "facing away",
    TargetState.OCCLUDED: "occluded",
}


def build_occluders(
    primitives: list[Primitive], link_poses_B: dict[str, NDArray[np.float64]], T_C_B: NDArray[np.float64]
) -> Occluders:
    """Pose the links' collision primitives in C, grouped by kind."""
    groups: dict[str, list[tuple[str, NDArray[np.float64], NDArray[np.float64]]]] = {
        "box": [], "cylinder": [], "sphere": []}
    for p in primitives:
        groups[p.kind].append((p.link, T_C_B @ link_poses_B[p.link] @ p.T_link_geom, p.size))
    boxes, cyls, sphs = groups["box"], groups["cylinder"], groups["sphere"]

    def stack_R(items: list) -> NDArray[np.float64]:
        return np.array([T[:3, :3] for _, T, _ in items]).reshape(-1, 3, 3)

    def stack_c(items: list) -> NDArray[np.float64]:
        return np.array([T[:3, 3] for _, T, _ in items]).reshape(-1, 3)

    return Occluders(
        names=tuple(name for name, _, _ in boxes + cyls + sphs),
        box_R=stack_R(boxes), box_c=stack_c(boxes),
        box_h=np.array([s for _, _, s in boxes]).reshape(-1, 3),
        cyl_R=stack_R(cyls), cyl_c=stack_c(cyls),
        cyl_rh=np.array([s[:2] for _, _, s in cyls]).reshape(-1, 2),
        sph_c=stack_c(sphs), sph_r=np.array([s[0] for _, _, s in sphs]),
    )


def lost_reason(states: NDArray[np.int8], blockers: list[str | None]) -> str:
    """Human-readable reason: how many targets are visible and why the others are not."""
    n_vis = int(np.count_nonzero(states == TargetState.VISIBLE))
    parts = []
    for state, word in _STATE_WORDS.items():
        idx = np.flatnonzero(states == state)
        if not idx.size:
            continue
        if state == TargetState.OCCLUDED:
            by = Counter(blockers[i] for i in idx)
            word += " by " + ", ".join(sorted(str(b) for b in by))
        parts.append(f"{idx.size} {word}")
    return (f"{n_vis} of {len(states)} targets visible, {MIN_TARGETS} needed"
            + (f" ({'; '.join(parts)})" if parts else ""))


class SimTracker:
    """The simulated tracker: computes one frame from the true poses of the models.

    Args:
        spec: Placement, volume, rate, latency and noise from the cell file.
        models: The target sets it tracks.
        rng: Random generator for the noise.
    """

    def __init__(self, spec: TrackerSpec, models: tuple[ModelSpec, ...], rng: np.random.Generator) -> None:
        self.spec = spec
        self.models = models
        self.T_B_C = spec.T_B_C
        self.T_C_B = invert_transform(spec.T_B_C)
        half_b = spec.baseline / 2
        self.volume = Volume(
            spec.range_min, spec.range_max, float(np.tan(spec.half_angle_x)),
            float(np.tan(spec.half_angle_y)), float(np.cos(spec.max_incidence)),
            np.array([[-half_b, 0.0, 0.0], [half_b, 0.0, 0.0]]),
        )
        self.noise = NoiseModel(spec.noise, rng)
        self.period = 1.0 / spec.rate

    def measure(
        self,
        index: int,
        t_exposure: float,
        T_B_M: dict[str, NDArray[np.float64]],
        occluders: Occluders | None,
    ) -> TrackerFrame:
        """Produce the frame exposed at ``t_exposure``.

        Args:
            index: Frame number on the tracker's exposure grid.
            t_exposure: Exposure time [s].
            T_B_M: True pose in World of every model's frame, by model name.
            occluders: Link geometry posed in C (see `build_occluders`), or None.
        """
        out: dict[str, ModelMeasurement] = {}
        for model in self.models:
            T_C_M = self.T_C_B @ T_B_M[model.name]
            pts = model.points @ T_C_M[:3, :3].T + T_C_M[:3, 3]
            nrm = model.normals @ T_C_M[:3, :3].T
            states, blockers = classify(pts, nrm, self.volume, occluders)
            visible = states == TargetState.VISIBLE
            measured = np.full_like(pts, np.nan)
            if visible.any():
                measured[visible] = self.noise.measure(pts[visible], t_exposure)
            if np.count_nonzero(visible) < MIN_TARGETS:
                out[model.name] = ModelMeasurement(model.name, None, float("nan"), states, measured,
                                                   lost_reason(states, blockers))
                continue
            reg = register(model.points[visible], measured[visible])
            out[model.name] = ModelMeasurement(model.name, reg.T_meas_model, reg.rms_residual,
                                               states, measured, None)
        return TrackerFrame(index, t_exposure, t_exposure + self.spec.latency, out)
