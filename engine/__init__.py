"""Dynamic pose correction engine (headless): the simulated cell and its hardware boundaries.

The public API a script or the HMI uses::

    from engine import SimCell, SimRobotLink, SimTrackerStream, load_cell
"""

from engine.cell.description import CellSpec, load_cell
from engine.errors import (
    ConfigError,
    ControllerAlarm,
    DpcError,
    DpmRefused,
    GeometryError,
    RobotError,
    TrackerError,
    TrackerTimeout,
)
from engine.interfaces import RobotLink, TrackerStream
from engine.sim.cell import SimCell
from engine.sim.links import SimRobotLink, SimTrackerStream
from engine.tracker.frame import ModelMeasurement, TrackerFrame

__all__ = [
    "CellSpec",
    "ConfigError",
    "ControllerAlarm",
    "DpcError",
    "DpmRefused",
    "GeometryError",
    "ModelMeasurement",
    "RobotError",
    "RobotLink",
    "SimCell",
    "SimRobotLink",
    "SimTrackerStream",
    "TrackerError",
    "TrackerFrame",
    "TrackerStream",
    "TrackerTimeout",
    "load_cell",
]
