"""Discrete filters and PID against analytic responses."""
import math

import numpy as np
import pytest

from flightwind_ros.core.filters import DelayLine, LowPass1, RateLimiter
from flightwind_ros.core.pid import PID


def test_lowpass_step_is_exact_exponential():
    dt, tau = 0.001, 0.05
    f = LowPass1(dt, tau_s=tau)
    ys = [f.step(1.0) for _ in range(200)]
    t = dt * np.arange(1, 201)
    assert np.allclose(ys, 1 - np.exp(-t / tau), atol=1e-12)


def test_lowpass_cutoff_gain_is_minus_3db():
    dt, fc = 1e-4, 10.0
    f = LowPass1(dt, cutoff_hz=fc)
    t = np.arange(0, 2.0, dt)
    y = np.array([f.step(math.sin(2 * math.pi * fc * tk)) for tk in t])
    amp = np.abs(y[len(y) // 2:]).max()
    assert amp == pytest.approx(1 / math.sqrt(2), rel=0.01)


def test_rate_limiter_slope():
    r = RateLimiter(0.01, rate_per_s=8.0)
    ys = [r.step(1.0) for _ in range(20)]
    assert ys[0] == pytest.approx(0.08) and ys[11] == pytest.approx(0.96) and ys[12] == 1.0


def test_delay_line():
    d = DelayLine.from_seconds(0.5, 0.1, initial=-1)
    out = [d.step(k) for k in range(8)]
    assert out == [-1, -1, -1, -1, -1, 0, 1, 2]
    with pytest.raises(ValueError, match="not a multiple"):
        DelayLine.from_seconds(0.25, 0.1)


def test_pid_first_order_plant_matches_closed_form():
    # PI on x' = -x/T + u/T with pole-zero cancellation (Ti = T): closed loop is first order
    # with time constant T/Kp, so x(t) = 1 - exp(-t Kp / T).
    T, kp, dt = 0.5, 4.0, 1e-4
    pid = PID(kp, kp / T, 0.0, dt)
    x = 0.0
    for _ in range(int(0.3 / dt)):
        u = pid.step(1.0 - x)
        x += dt * (-x + u) / T
    assert x == pytest.approx(1 - math.exp(-0.3 * kp / T), abs=2e-3)


def test_pid_filtered_derivative_of_ramp():
    dt, tau = 1e-3, 0.02
    pid = PID(0.0, 0.0, 2.0, dt, tau_d_s=tau)
    for k in range(1000):
        u = pid.step(0.5 * k * dt)  # ramp of slope 0.5
    assert u == pytest.approx(2.0 * 0.5, rel=1e-6)


@pytest.mark.parametrize("mode", ["backcalc", "clamp"])
def test_anti_windup_removes_overshoot(mode):
    # First-order plant x' = -x + u, PI with Ti = T (pole-zero cancellation): the linear loop
    # is first order and cannot overshoot; with |u| <= 6 a step to 5 saturates the actuator,
    # and only integrator windup can make x overshoot.
    def run(aw):
        dt = 1e-3
        pid = PID(5.0, 5.0, 0.0, dt, u_min=-6.0, u_max=6.0, anti_windup=aw)
        x, peak = 0.0, 0.0
        for _ in range(int(20 / dt)):
            x += dt * (-x + pid.step(5.0 - x))
            peak = max(peak, x)
        return peak, x
    peak_none, _ = run("none")
    peak_aw, final = run(mode)
    assert peak_none > 5.0 * 1.15     # the unprotected integrator overshoots by > 15 %
    assert peak_aw < 5.0 * 1.001      # protected: no overshoot
    assert final == pytest.approx(5.0, abs=1e-3)


def test_pid_vector():
    pid = PID(1.0, 0.0, 0.0, 0.01, u_min=-0.5, u_max=0.5)
    assert np.allclose(pid.step(np.array([0.2, 2.0, -3.0])), [0.2, 0.5, -0.5])
