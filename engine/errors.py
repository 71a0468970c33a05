"""The package's exception hierarchy: every error the engine raises is a `DpcError`."""

from __future__ import annotations


class DpcError(Exception):
    """Root of every error raised by the engine."""


class ConfigError(DpcError, ValueError):
    """A cell file, URDF or other input file is malformed; the message names file and field."""


class InputError(DpcError, ValueError):
    """A value handed to the engine is malformed: wrong shape, NaN or inf, out of range."""


class GeometryError(InputError):
    """Degenerate geometric input: collinear points, too few targets, too little rotation."""


class SimError(InputError):
    """A request the simulation cannot meet (a time that is not finite)."""


class RobotError(DpcError):
    """A request the simulated or real robot controller refuses."""


class ControllerAlarm(RobotError):
    """A controller alarm that stops motion (joint limit, out of reach, singularity).

    Attributes:
        code: The alarm code as the pendant shows it, e.g. ``"MOTN-017"``.
        message: The alarm text.
    """

    def __init__(self, code: str, message: str) -> None:
        super().__init__(f"{code} {message}")
        self.code = code
        self.message = message


class DpmRefused(RobotError):
    """A DPM offset the controller refuses (channel not enabled, previous offset not consumed)."""


class TrackerError(DpcError):
    """A tracker measurement that cannot be produced (unknown model, model lost)."""


class TrackerTimeout(TrackerError):
    """No tracker frame arrived within the time a reader allowed (a dropout, a dead link)."""


class CalibrationError(InputError):
    """A calibration that cannot be computed from its input: too few poses, a rank-deficient
    set, measurements that do not match their configurations."""
