"""The control law: the paper's PID (equation 15) on the six pose-error components."""

from engine.control.pid import Pid, PidGains, closed_loop_radius

__all__ = ["Pid", "PidGains", "closed_loop_radius"]
