"""Motion profiles of the controller's interpolator: trapezoidal velocity in time.

A linear move interpolates the tool pose along a straight line (position) and a geodesic
(orientation) with a common path parameter ``s(t) ∈ [0, 1]``; a joint move interpolates all
joints with one synchronised profile. The profiles are evaluated once per interpolation
period by `engine.robot.controller.SimController`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from engine.geometry import log_so3
from engine.geometry.transforms import _BOTTOM_ROW, _exp_so3


@dataclass(frozen=True)
class Trapezoid:
    """A rest-to-rest trapezoidal (or triangular) profile over a distance ``length``.

    Attributes:
        length: Distance to travel (any unit; > 0 or the profile is empty).
        v_peak: Peak speed reached.
        accel: Acceleration and deceleration.
        duration: Total time [s].
    """

    length: float
    v_peak: float
    accel: float
    duration: float

    @staticmethod
    def plan(length: float, v_max: float, accel: float) -> Trapezoid:
        if length <= 0.0:
            return Trapezoid(0.0, 0.0, accel, 0.0)
        if length * accel < v_max * v_max:  # triangular: never reaches v_max
            v = math.sqrt(length * accel)
            return Trapezoid(length, v, accel, 2.0 * v / accel)
        return Trapezoid(length, v_max, accel, length / v_max + v_max / accel)

    def fraction(self, t: float) -> float:
        """Fraction of the distance travelled at time ``t`` (0 before, 1 after)."""
        if self.duration <= 0.0 or t >= self.duration:
            return 1.0
        if t <= 0.0:
            return 0.0
        t_acc = self.v_peak / self.accel
        if t < t_acc:
            d = 0.5 * self.accel * t * t
        elif t < self.duration - t_acc:
            d = 0.5 * self.accel * t_acc * t_acc + self.v_peak * (t - t_acc)
        else:
            r = self.duration - t
            d = self.length - 0.5 * self.accel * r * r
        return d / self.length

    def scaled(self, factor: float) -> Trapezoid:
        """The same path at ``factor`` (< 1) times the speed: time stretched by 1/factor."""
        return Trapezoid(
            self.length, self.v_peak * factor, self.accel * factor * factor, self.duration / factor
        )


@dataclass(frozen=True)
class LinearPath:
    """Straight-line TCP path from ``T0`` to ``T1`` (both ``T_B_T``, the tool in World)."""

    T0: NDArray[np.float64]
    T1: NDArray[np.float64]
    profile: Trapezoid
    rotvec: NDArray[np.float64]  # rotation from T0 to T1, in World (axis × angle) [rad]
    # What every period's pose needs, computed once: T0's rotation and position, the
    # displacement to T1 [m] and ``rotvec`` as floats.
    _R0: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _p0: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _dp: NDArray[np.float64] = field(init=False, repr=False, compare=False)
    _w: tuple[float, float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        x, y, z = self.rotvec.tolist()
        for name, value in (
            ("_R0", self.T0[:3, :3].copy()),
            ("_p0", self.T0[:3, 3].copy()),
            ("_dp", self.T1[:3, 3] - self.T0[:3, 3]),
            ("_w", (x, y, z)),
        ):
            object.__setattr__(self, name, value)

    @staticmethod
    def plan(
        T0: NDArray[np.float64],
        T1: NDArray[np.float64],
        speed: float,
        accel: float,
        rot_speed: float,
        rot_accel: float,
    ) -> LinearPath:
        """Plan with the slower of the translation and rotation profiles leading."""
        length = float(np.linalg.norm(T1[:3, 3] - T0[:3, 3]))
        rotvec = log_so3(T1[:3, :3] @ T0[:3, :3].T)
        angle = float(np.linalg.norm(rotvec))
        lin = Trapezoid.plan(length, speed, accel)
        rot = Trapezoid.plan(angle, rot_speed, rot_accel)
        lead = lin if lin.duration >= rot.duration else rot
        unit = (
            Trapezoid(1.0, lead.v_peak / lead.length, lead.accel / lead.length, lead.duration)
            if lead.length > 0
            else Trapezoid(0.0, 0.0, 1.0, 0.0)
        )
        return LinearPath(T0, T1, unit, rotvec)

    def pose(self, t: float) -> NDArray[np.float64]:
        """The commanded tool pose at time ``t`` [s] of the move."""
        return self.pose_at(self.profile.fraction(t))

    def pose_at(self, s: float) -> NDArray[np.float64]:
        """The tool pose at path parameter ``s`` ∈ [0, 1]."""
        T = np.empty((4, 4))
        T[3] = _BOTTOM_ROW
        T[:3, 3] = self._p0 + s * self._dp
        x, y, z = self._w
        T[:3, :3] = _exp_so3(s * x, s * y, s * z).dot(self._R0)  # ndarray.dot: cheaper than @
        return T

    def with_profile(self, profile: Trapezoid) -> LinearPath:
        return LinearPath(self.T0, self.T1, profile, self.rotvec)


@dataclass(frozen=True)
class JointPath:
    """Joint-interpolated path from ``q0`` to ``q1`` (URDF values [rad])."""

    q0: NDArray[np.float64]
    q1: NDArray[np.float64]
    profile: Trapezoid

    @staticmethod
    def plan(
        q0: NDArray[np.float64],
        q1: NDArray[np.float64],
        v_max: NDArray[np.float64],
        accel_time: float,
    ) -> JointPath:
        """Synchronised trapezoid: the joint that needs longest leads, the others follow."""
        dq = np.abs(q1 - q0)
        durations = [
            Trapezoid.plan(d, v, v / accel_time).duration for d, v in zip(dq, v_max, strict=True)
        ]
        lead = int(np.argmax(durations))
        if dq[lead] <= 0.0:
            return JointPath(q0, q1, Trapezoid(0.0, 0.0, 1.0, 0.0))
        p = Trapezoid.plan(dq[lead], v_max[lead], v_max[lead] / accel_time)
        unit = Trapezoid(1.0, p.v_peak / p.length, p.accel / p.length, p.duration)
        return JointPath(q0, q1, unit)

    def q(self, t: float) -> NDArray[np.float64]:
        return self.q0 + self.profile.fraction(t) * (self.q1 - self.q0)
