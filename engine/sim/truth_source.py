"""Where the cell truly is: what a simulation knows and a real cell does not.

A `TruthSource` answers with the true tool, workpiece and user frame (`TruthSample`) and
carries the TriCal, the paper's independent check. The simulated cell in this process is one
(`CellTruth`); the truth port of a simulated cell served over the network is another
(`engine.wire.truth.TruthStream`). A run without one (a real cell) reports no true error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from engine.sim.cell import SimCell


@dataclass(frozen=True)
class TruthSample:
    """The cell's truth at time ``t`` [s] (transforms in World, m)."""

    t: float
    T_B_T: NDArray[np.float64]
    T_B_W: NDArray[np.float64]
    T_B_U: NDArray[np.float64]

    @classmethod
    def of(cls, cell: SimCell) -> TruthSample:
        return cls(cell.now, cell.true_tool_pose(), cell.T_B_W.copy(), cell.T_B_U_true.copy())


class TruthSource(Protocol):
    def sample(self) -> TruthSample:
        """The truth now (or as of the latest sample, for a source over the network)."""
        ...

    def trical_zero(self, p_B: NDArray[np.float64] | None = None) -> None:
        """Zero the TriCal at ``p_B`` in World [m] (by default the true TCP now)."""
        ...

    def trical_read(self) -> NDArray[np.float64]:
        """The TriCal's readings [m]; RobotError when not zeroed or beyond its travel."""
        ...


class CellTruth:
    """The truth of a `SimCell` in this process."""

    def __init__(self, cell: SimCell) -> None:
        self.cell = cell

    def sample(self) -> TruthSample:
        return TruthSample.of(self.cell)

    def trical_zero(self, p_B: NDArray[np.float64] | None = None) -> None:
        if p_B is None:
            self.cell.trical_zero()
        else:
            self.cell.trical.zero(p_B)

    def trical_read(self) -> NDArray[np.float64]:
        return self.cell.trical_read()
