"""The simulated optical CMM (a Creaform C-Track 780): models, visibility, noise, registration.

At every exposure the true target positions are computed from the true poses of the bodies
the models are attached to; each target is classified (`visibility.classify`), measured with
noise (`noise.NoiseModel`), and each model's pose is the registration of its visible targets.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
from numpy.typing import NDArray

from engine.cell.description import MIN_MODEL_SPREAD as MIN_SPREAD
from engine.cell.description import ModelSpec, TrackerSpec
from engine.geometry import MaskedFit, invert_transform
from engine.robot.urdf_check import Primitive
from engine.tracker.frame import MIN_TARGETS, ModelMeasurement, TrackerFrame
from engine.tracker.noise import NoiseModel
from engine.tracker.visibility import Occluders, SightMemory, TargetState, Volume, classify

_VISIBLE, _OUT_OF_VIEW = int(TargetState.VISIBLE), int(TargetState.OUT_OF_VIEW)
_STATE_WORDS = {
    TargetState.OUT_OF_VIEW: "out of view",
    TargetState.BAD_INCIDENCE: "facing away",
    TargetState.OCCLUDED: "occluded",
}


class OccluderGeometry:
    """The links' collision primitives, stacked once so that each frame poses them all in C
    with two matrix products.

    Args:
        primitives: Collision primitives from the URDF.
        link_index: Row of each link in the (L, 4, 4) link-pose array.
    """

    def __init__(self, primitives: list[Primitive], link_index: dict[str, int]) -> None:
        order = {"box": 0, "cylinder": 1, "sphere": 2}
        prims = sorted(primitives, key=lambda p: order[p.kind])
        self.names = tuple(p.link for p in prims)
        self.rows = np.array([link_index[p.link] for p in prims], dtype=np.intp)
        self.T_link_geom = np.array([p.T_link_geom for p in prims]).reshape(-1, 4, 4)
        kinds = [order[p.kind] for p in prims]
        nb, nc = kinds.count(0), kinds.count(1)
        # Sorted by kind: each kind is a contiguous slice (views, not copies, every frame).
        self.box = slice(0, nb)
        self.cyl = slice(nb, nb + nc)
        self.sph = slice(nb + nc, len(prims))
        sizes = np.array([p.size for p in prims]).reshape(-1, 3)
        self.box_h = sizes[self.box]
        self.cyl_rh = sizes[self.cyl, :2]
        self.sph_r = sizes[self.sph, 0]
        radii = np.concatenate(
            [
                np.linalg.norm(self.box_h, axis=1),
                np.hypot(self.cyl_rh[:, 0], self.cyl_rh[:, 1]),
                self.sph_r,
            ]
        )
        self.bound_r2 = radii * radii

    def posed(self, link_poses_B: NDArray[np.float64], T_C_B: NDArray[np.float64]) -> Occluders:
        """The primitives posed in C for links at ``link_poses_B`` (L, 4, 4)."""
        T = T_C_B @ link_poses_B[self.rows] @ self.T_link_geom
        R, c = T[:, :3, :3], T[:, :3, 3]
        return Occluders(
            self.names,
            R[self.box],
            c[self.box],
            self.box_h,
            R[self.cyl],
            c[self.cyl],
            self.cyl_rh,
            c[self.sph],
            self.sph_r,
            c,
            self.bound_r2,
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
    return f"{n_vis} of {len(states)} targets visible, {MIN_TARGETS} needed" + (
        f" ({'; '.join(parts)})" if parts else ""
    )


def volume_of(spec: TrackerSpec) -> Volume:
    """The measuring volume and the cameras of a tracker described by ``spec``."""
    half_b = spec.baseline / 2
    return Volume(
        spec.range_min,
        spec.range_max,
        float(np.tan(spec.half_angle_x)),
        float(np.tan(spec.half_angle_y)),
        float(np.cos(spec.max_incidence)),
        np.array([[-half_b, 0.0, 0.0], [half_b, 0.0, 0.0]]),
    )


class _Scene:
    """What one placement of the models (and of the links in the way) decides in a frame: the
    targets' true positions and states, which models are tracked, why the others are lost,
    the noise's site and the fit's model side. Frames of a scene at rest share it."""

    def __init__(
        self, tracker: SimTracker, T_C_M: NDArray[np.float64], occluders: Occluders | None
    ) -> None:
        self.key = T_C_M.tobytes()
        self.occluders = occluders
        self.volume = tracker.volume
        self.noise_spec = tracker.noise.spec
        R_t = T_C_M[:, :3, :3].swapaxes(1, 2)
        pts = tracker._points @ R_t + T_C_M[:, None, :3, 3]
        nrm = tracker._normals @ R_t
        valid = tracker._valid
        states_flat, blockers_flat = classify(
            pts[valid], nrm[valid], self.volume, occluders, tracker.sight
        )
        states = tracker._no_states.copy()
        states[valid] = states_flat
        states.flags.writeable = False  # shared by the frames of this scene
        self.visible = visible = states == _VISIBLE  # padding rows are never visible
        self.site = tracker.noise.site(pts[visible])
        self.tracked = tracked = np.add.reduce(visible, axis=1, dtype=np.intp) >= MIN_TARGETS
        tracked_list = tracked.tolist()
        self.all_tracked = all(tracked_list)
        self.fit = tracker._fit(tracked, visible) if any(tracked_list) else None
        self.visible_3 = visible[..., None] if self.all_tracked else visible[tracked, :, None]
        # Per model: its states, and why it is lost when too few targets are visible.
        self.states: list[NDArray[np.int8]] = []
        self.lost: list[str | None] = []
        for k, model in enumerate(tracker.models):
            n = len(model.points)
            self.states.append(states[k, :n])
            first = int(tracker._offsets[k])
            self.lost.append(
                None
                if tracked_list[k]
                else lost_reason(states[k, :n], blockers_flat[first : first + n])
            )

    def holds(
        self, tracker: SimTracker, T_C_M: NDArray[np.float64], occluders: Occluders | None
    ) -> bool:
        """Whether a frame with the models at ``T_C_M`` belongs to this scene."""
        return (
            occluders is self.occluders
            and tracker.volume is self.volume
            and tracker.noise.spec is self.noise_spec
            and T_C_M.tobytes() == self.key
        )


FIT_CACHE = 64  # masks whose fit's model side the tracker keeps


class SimTracker:
    """The simulated tracker: computes one frame from the true poses of the models.

    Args:
        spec: Placement, volume, rate, latency and noise from the cell file.
        models: The target sets it tracks.
        rng: Random generator for the noise.
    """

    def __init__(
        self, spec: TrackerSpec, models: tuple[ModelSpec, ...], rng: np.random.Generator
    ) -> None:
        self.spec = spec
        self.models = models
        self.T_B_C = spec.T_B_C
        self.T_C_B = invert_transform(spec.T_B_C)
        self.volume = volume_of(spec)
        self.noise = NoiseModel(spec.noise, rng)
        self.period = 1.0 / spec.rate
        # Models padded to a common number of targets, for batched work on every frame.
        n_max = max(len(m.points) for m in models)
        self._points = np.zeros((len(models), n_max, 3))
        self._normals = np.zeros((len(models), n_max, 3))
        self._valid = np.zeros((len(models), n_max), dtype=bool)
        for k, m in enumerate(models):
            self._points[k, : len(m.points)] = m.points
            self._normals[k, : len(m.points)] = m.normals
            self._valid[k, : len(m.points)] = True
        self._offsets = np.cumsum([0] + [len(m.points) for m in models])[:-1]  # in flat order
        self._no_states = np.full(self._valid.shape, _OUT_OF_VIEW, dtype=np.int8)
        self._zeros = np.zeros(self._points.shape)
        self._nans = np.full(self._points.shape, np.nan)  # where no target is measured
        self._scene: _Scene | None = None  # the last frame's
        self.sight = SightMemory()  # the last occlusion test's clearance
        self._fits: dict[bytes, MaskedFit] = {}

    def _fit(self, tracked: NDArray[np.bool_], visible: NDArray[np.bool_]) -> MaskedFit:
        """The model side of the fit of the tracked models on their visible targets."""
        key = tracked.tobytes() + visible.tobytes()
        fit = self._fits.get(key)
        if fit is None:
            if len(self._fits) >= FIT_CACHE:
                self._fits.clear()
            if tracked.all():
                fit = MaskedFit(self._points, visible)
            else:
                fit = MaskedFit(self._points[tracked], visible[tracked])
            self._fits[key] = fit
        return fit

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
            occluders: Link geometry posed in C (`OccluderGeometry.posed`), or None.
        """
        # All targets of all models at once: one visibility test, one noise draw, one fit.
        T_C_M = self.T_C_B @ np.array([T_B_M[m.name] for m in self.models])  # (M, 4, 4)
        scene = self._scene
        if scene is None or not scene.holds(self, T_C_M, occluders):
            scene = self._scene = _Scene(self, T_C_M, occluders)
        visible = scene.visible
        points = self.noise.measure_site(*scene.site, t_exposure)
        measured = self._nans.copy()
        measured[visible] = points
        if scene.fit is not None:
            if scene.all_tracked:
                fitted = self._zeros.copy()
                fitted[visible] = points
            else:
                fitted = np.where(scene.visible_3, measured[scene.tracked], 0.0)
            T_fit, rms_all, spread_all = scene.fit.fit(fitted)
            rms, spread = rms_all.tolist(), spread_all.tolist()  # floats for the frame
        out: dict[str, ModelMeasurement] = {}
        j = 0
        for k, model in enumerate(self.models):
            n = len(model.points)
            reason = scene.lost[k]
            if reason is None:
                if spread[j] >= MIN_SPREAD:
                    out[model.name] = ModelMeasurement(
                        model.name, T_fit[j], rms[j], scene.states[k], measured[k, :n], None
                    )
                else:
                    reason = (
                        f"the {int(visible[k].sum())} visible targets lie within "
                        f"{spread[j] * 1e3:.1f} mm of a line: rotation undetermined"
                    )
                j += 1
            if reason is not None:
                out[model.name] = ModelMeasurement(
                    model.name, None, float("nan"), scene.states[k], measured[k, :n], reason
                )
        return TrackerFrame(index, t_exposure, t_exposure + self.spec.latency, out)
