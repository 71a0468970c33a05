"""The tracked hand probe on the simulated cell (the paper's HandyProbe): a rigid body of
targets with a stylus; the tracker measures its targets, the body's pose is registered, and the
tip is where the stylus puts it. The tip's error is thus the targets' noise carried to the tip
by the registration (the stylus is a lever on the body's rotation error), averaged over frames.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from engine.errors import TrackerError
from engine.geometry import register
from engine.sim.cell import SimCell

# Frames averaged per probed point: a third of a second at 29 Hz, as an operator holds the
# probe still on a point before clicking.
PROBE_FRAMES = 10
# The probe's body, chosen (no datasheet figure at hand): 7 targets, one at the centre and six
# on a 40 mm circle, in a plane facing the tracker, the stylus tip 120 mm from the centre along
# the plane's normal; the size of a hand-held probe.
BODY_RADIUS = 0.040  # [m]
STYLUS = 0.120  # [m]
MIN_FACING = 0.0  # the probed surface must not face away from the tracker (at most 90°)


def probe_body() -> NDArray[np.float64]:
    """(7, 3) the probe's targets in its own frame (tip at the origin, body along +z) [m]."""
    a = np.linspace(0.0, 2 * np.pi, 6, endpoint=False)
    ring = np.stack([BODY_RADIUS * np.cos(a), BODY_RADIUS * np.sin(a), np.full(6, STYLUS)], 1)
    return np.vstack([[0.0, 0.0, STYLUS], ring])


class SimProbe:
    """Probe points of the cell with the tracker, the body held facing the tracker."""

    def __init__(self, cell: SimCell, frames: int = PROBE_FRAMES) -> None:
        if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= 1000:
            raise TrackerError(f"probe frames {frames!r} invalid; allowed 1..1000")
        self.cell = cell
        self.frames = frames
        self.body = probe_body()

    def _pose_C(
        self, p_C: NDArray[np.float64], n_C: NDArray[np.float64] | None = None
    ) -> NDArray[np.float64]:
        """The probe's pose in C with its tip at ``p_C``, the body towards the tracker (or,
        on a surface of outward normal ``n_C``, halfway between the two: out of the part)."""
        z = -p_C / np.linalg.norm(p_C)  # from the tip towards the tracker
        if n_C is not None:
            z = (z + n_C) / np.linalg.norm(z + n_C)
        x = np.cross([0.0, 1.0, 0.0], z)
        x /= np.linalg.norm(x)
        T = np.eye(4)
        T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
        T[:3, 3] = p_C
        return T

    def measure(
        self,
        p_B: ArrayLike,
        what: str = "probed point",
        *,
        normal_B: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """The point truly at ``p_B`` (World [m]) as the probe measures it, in C [m]; the
        simulation advances by the frames it takes. With ``normal_B``, the outward normal of
        the surface probed, the body is held between the normal and the tracker, and a surface
        that faces away from the tracker is refused (the probe could not be seen there).

        Raises:
            TrackerError: The point lies outside the tracker's measuring volume, or on a
                surface that faces away from the tracker.
        """
        cell = self.cell
        tracker = cell.tracker
        p = np.asarray(p_B, dtype=np.float64).reshape(3)
        p_C = tracker.T_C_B[:3, :3] @ p + tracker.T_C_B[:3, 3]
        v = tracker.volume
        x, y, z = p_C
        if not (
            v.range_min <= z <= v.range_max
            and abs(x) <= v.tan_half_x * z
            and abs(y) <= v.tan_half_y * z
        ):
            raise TrackerError(
                f"{what} at {np.round(p * 1e3, 1).tolist()} mm (World) is outside the "
                f"tracker's volume: depth {z:.3f} m, allowed {v.range_min:g}..{v.range_max:g} m"
                " within the field of view"
            )
        n_C = None
        if normal_B is not None:
            n_C = tracker.T_C_B[:3, :3] @ np.asarray(normal_B, dtype=np.float64)
            n_C = n_C / np.linalg.norm(n_C)
            facing = float(n_C @ (-p_C) / np.linalg.norm(p_C))
            if facing < MIN_FACING:
                angle = np.degrees(np.arccos(np.clip(facing, -1.0, 1.0)))
                raise TrackerError(
                    f"{what}: the surface faces away from the tracker ({angle:.0f}° from it, at "
                    f"most {np.degrees(np.arccos(MIN_FACING)):.0f}°): the probe held toward the "
                    "tracker would be inside the part"
                )
        T_C_P = self._pose_C(p_C, n_C)
        targets_C = self.body @ T_C_P[:3, :3].T + T_C_P[:3, 3]
        tips = np.empty((self.frames, 3))
        for k in range(self.frames):
            cell.advance(tracker.period)
            measured = tracker.noise.measure(targets_C, cell.now)
            tips[k] = register(self.body, measured).T_meas_model[:3, 3]  # the tip: body origin
        out: NDArray[np.float64] = tips.mean(axis=0)
        return out
