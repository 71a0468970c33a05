"""What a tracker delivers: time-stamped frames of target and model measurements.

These types are the tracker side of the engine's hardware boundary: the simulated C-Track
produces them, and a real tracker driver or a recorded-data replay must produce the same.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from engine.errors import TrackerError
from engine.tracker.visibility import TargetState

MIN_TARGETS = 4  # fewer visible targets and the model is lost (paper: "at least four")


@dataclass(frozen=True)
class ModelMeasurement:
    """One model (rigid target set) in one frame.

    Attributes:
        name: Model name (``tool``, ``workpiece``, ``reference``).
        T_C_M: Measured pose of the model in the tracker frame C, or None when lost.
        rms_residual: RMS registration residual [m] (NaN when lost).
        states: (N,) `TargetState` of each target.
        points_C: (N, 3) measured target positions in C [m]; NaN rows where not measured.
        lost_reason: Why the model is lost, or None when it is tracked.
    """

    name: str
    T_C_M: NDArray[np.float64] | None
    rms_residual: float
    states: NDArray[np.int8]
    points_C: NDArray[np.float64]
    lost_reason: str | None

    @property
    def lost(self) -> bool:
        return self.T_C_M is None

    @property
    def n_visible(self) -> int:
        return int(np.count_nonzero(self.states == TargetState.VISIBLE))


@dataclass(frozen=True)
class TrackerFrame:
    """One measurement frame.

    Attributes:
        index: Frame counter since the tracker started.
        t_exposure: When the cameras exposed the frame [s, simulation clock].
        t_delivery: When the frame reached the PC [s]; ``t_delivery - t_exposure`` is latency.
        models: Measurements by model name.
    """

    index: int
    t_exposure: float
    t_delivery: float
    models: dict[str, ModelMeasurement]

    def pose(self, name: str) -> NDArray[np.float64] | None:
        """``T_C_M`` of a model, or None if it is lost in this frame.

        Raises:
            TrackerError: No model of that name is tracked.
        """
        model = self.models.get(name)
        if model is None:
            raise TrackerError(
                f"no model named {name!r} in the frame; tracked: {', '.join(self.models)}"
            )
        return model.T_C_M
