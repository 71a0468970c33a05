"""The tracked hand probe on the simulated cell (the paper's HandyProbe): its tip, held on a
point, measured by the tracker with the noise of a target there, averaged over frames."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from engine.errors import TrackerError
from engine.sim.cell import SimCell

# Frames averaged per probed point: a third of a second at 29 Hz, as an operator holds the
# probe still on a point before clicking.
PROBE_FRAMES = 10


class SimProbe:
    """Probe points of the cell with the tracker.

    The tip's error is modelled as one target's at the tip (white noise growing with range,
    the frame's common drift, the volume's systematic field): the probe's own targets lie a
    few centimetres away and their registration averages several of them, so this is of the
    right order without a model of the probe's body.
    """

    def __init__(self, cell: SimCell, frames: int = PROBE_FRAMES) -> None:
        if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= 1000:
            raise TrackerError(f"probe frames {frames!r} invalid; allowed 1..1000")
        self.cell = cell
        self.frames = frames

    def measure(self, p_B: ArrayLike, what: str = "probed point") -> NDArray[np.float64]:
        """The point truly at ``p_B`` (World [m]) as the tracker measures it, in C [m]; the
        simulation advances by the frames it takes.

        Raises:
            TrackerError: The point lies outside the tracker's measuring volume.
        """
        cell = self.cell
        tracker = cell.tracker
        p = np.asarray(p_B, dtype=np.float64).reshape(3)
        p_C = (tracker.T_C_B[:3, :3] @ p + tracker.T_C_B[:3, 3]).reshape(1, 3)
        v = tracker.volume
        x, y, z = p_C[0]
        if not (
            v.range_min <= z <= v.range_max
            and abs(x) <= v.tan_half_x * z
            and abs(y) <= v.tan_half_y * z
        ):
            raise TrackerError(
                f"{what} at {np.round(np.asarray(p_B) * 1e3, 1).tolist()} mm (World) is outside "
                f"the tracker's volume: depth {z:.3f} m, allowed {v.range_min:g}..{v.range_max:g} m"
                " within the field of view"
            )
        samples = np.empty((self.frames, 3))
        for k in range(self.frames):
            cell.advance(tracker.period)
            samples[k] = tracker.noise.measure(p_C, cell.now)[0]
        out: NDArray[np.float64] = samples.mean(axis=0)
        return out
