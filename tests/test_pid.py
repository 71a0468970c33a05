"""The PID of equation 15: hand-computed steps, anti-windup, bad gains refused."""

from __future__ import annotations

import numpy as np
import pytest

from engine.control import Pid, PidGains
from engine.errors import InputError

BIG = np.full(6, 1.0)


def test_proportional_by_hand() -> None:
    pid = Pid(PidGains(kp=[0.5, 0.5, 0.5, 0.2, 0.2, 0.2]), BIG)
    u = pid.update([1e-3, -2e-3, 0, 1e-3, 0, 0], 0.1)
    np.testing.assert_allclose(u, [0.5e-3, -1e-3, 0, 0.2e-3, 0, 0])


def test_integral_and_derivative_by_hand() -> None:
    pid = Pid(PidGains(kp=0.0, ki=2.0, kd=0.1), BIG, derivative_tau=0.0)
    e1, e2 = np.full(6, 1e-3), np.full(6, 3e-3)
    np.testing.assert_allclose(pid.update(e1, 0.5), 2.0 * 0.5e-3)  # Ki·e·dt, no derivative yet
    u2 = pid.update(e2, 0.5)
    # integral 0.5e-3 + 1.5e-3 = 2e-3 -> 4e-3; derivative (3e-3 - 1e-3)/0.5 = 4e-3/s -> 0.4e-3
    np.testing.assert_allclose(u2, 4e-3 + 0.4e-3)


def test_a_p_loop_on_an_integrating_plant_converges_geometrically() -> None:
    pid = Pid(PidGains(kp=0.6), BIG)
    e = np.array([10.5e-3, 17.5e-3, -5.5e-3, -0.016, -0.010, -0.035])
    for _ in range(10):
        e = e - pid.update(e, 0.34)  # the robot moves by the correction
    np.testing.assert_allclose(
        e, np.array([10.5e-3, 17.5e-3, -5.5e-3, -0.016, -0.010, -0.035]) * 0.4**10, rtol=1e-9
    )


def test_output_clamped_and_no_windup() -> None:
    u_max = np.full(6, 1e-3)
    pid = Pid(PidGains(kp=0.5, ki=5.0), u_max)
    for _ in range(100):  # a large error held for 10 s: saturated throughout
        u = pid.update(np.full(6, 50e-3), 0.1)
        assert np.all(np.abs(u) <= u_max)
    assert np.all(np.abs(5.0 * pid.integral) <= u_max + 1e-15)
    # When the error changes sign, the output follows at once (no stored windup to unwind).
    assert np.all(pid.update(np.full(6, -1e-3), 0.1) < 0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"kp": -0.1}, "Kp"),
        ({"kp": float("nan")}, "Kp must be finite"),
        ({"kp": 2.5}, "Kp .* out of range"),
        ({"kp": 0.5, "ki": -1.0}, "Ki"),
        ({"kp": 0.5, "kd": [0, 0, 0, 0, 0, np.inf]}, "Kd"),
    ],
)
def test_bad_gains_refused(kwargs: dict, message: str) -> None:
    with pytest.raises(InputError, match=message):
        PidGains(**kwargs)


def test_bad_error_or_dt_refused() -> None:
    pid = Pid(PidGains(kp=0.5), BIG)
    with pytest.raises(InputError, match="6 finite"):
        pid.update([np.nan] * 6, 0.1)
    with pytest.raises(InputError, match="dt"):
        pid.update(np.zeros(6), 0.0)


def test_closed_loop_radius_of_a_proportional_loop_is_one_minus_kp() -> None:
    from engine.control import closed_loop_radius

    dt = 10 / 29
    alpha = dt / (0.05 + dt)
    for kp in (0.3, 0.75, 1.5, 1.9):
        r = closed_loop_radius(PidGains(kp=kp), dt)
        # e' = (1 - Kp) e, beside the derivative filter's own decaying mode (1 - α).
        np.testing.assert_allclose(r, max(abs(1 - kp), 1 - alpha), atol=1e-12)


@pytest.mark.parametrize(
    "gains",
    [
        PidGains(kp=0.75),
        PidGains(kp=0.75, ki=0.5),
        PidGains(kp=0.75, kd=0.1),
        PidGains(kp=1.5, kd=0.3),
        PidGains(kp=0.5, kd=0.5),
        PidGains(kp=1.2, ki=3.0),
    ],
)
def test_closed_loop_radius_predicts_what_the_pid_does(gains: PidGains) -> None:
    # Independent of the matrix: close the loop with the Pid itself (each correction fully
    # executed before the next estimate) and see whether a unit error dies out or grows.
    from engine.control import closed_loop_radius

    dt = 10 / 29
    radius = closed_loop_radius(gains, dt)[0]
    pid = Pid(gains, np.full(6, 1e9))
    e = np.ones(6)
    for _ in range(200):
        e = e - pid.update(e, dt)
    if radius < 0.99:
        assert np.abs(e).max() < 1e-3
    elif radius > 1.01:
        assert np.abs(e).max() > 1e3
