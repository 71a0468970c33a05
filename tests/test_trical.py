"""The TriCal: readings of the true displacement along its axes, at 0.001 mm resolution."""

from __future__ import annotations

import numpy as np
import pytest

from engine.errors import RobotError
from engine.geometry import rot_z
from engine.robot.trical import TriCal


def test_reads_displacement_quantised() -> None:
    tc = TriCal()
    tc.zero(np.array([0.5, 0.1, 0.2]))
    r = tc.read(np.array([0.5 + 12.3456e-6, 0.1 - 0.4e-6, 0.2 + 0.6e-6]))
    np.testing.assert_allclose(r, [12e-6, 0.0, 1e-6], atol=1e-12)


def test_axes_of_the_device() -> None:
    tc = TriCal(rot_z(np.pi / 2))  # indicator x along World y
    tc.zero(np.zeros(3))
    np.testing.assert_allclose(tc.read(np.array([0.0, 10e-6, 0.0])), [10e-6, 0, 0], atol=1e-12)


def test_not_zeroed_and_out_of_travel() -> None:
    tc = TriCal()
    with pytest.raises(RobotError, match="not zeroed"):
        tc.read(np.zeros(3))
    tc.zero(np.zeros(3))
    with pytest.raises(RobotError, match="travel"):
        tc.read(np.array([0.02, 0.0, 0.0]))


def test_nan_refused() -> None:
    tc = TriCal()
    with pytest.raises(RobotError, match="finite"):
        tc.zero(np.array([np.nan, 0.0, 0.0]))
    tc.zero(np.zeros(3))
    with pytest.raises(RobotError, match="finite"):
        tc.read(np.array([0.0, np.inf, 0.0]))
