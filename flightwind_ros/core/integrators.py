"""Fixed-step explicit integrators for ``ẋ = f(t, x)``.

:func:`rk4_step` is the classic 4th-order Runge–Kutta step for numpy state vectors;
:func:`integrate` runs it over a time grid. :func:`rk4_step_list` is the same
method on plain Python lists of floats, which is faster than numpy for the small
(10–30 element) states of the plant models (tiny numpy calls cost microseconds each).
Inputs are held constant over a step (zero-order hold), as a sampled controller does.
"""
from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

Derivative = Callable[[float, np.ndarray], np.ndarray]


def rk4_step(f: Derivative, t: float, x: np.ndarray, dt: float) -> np.ndarray:
    """One classic RK4 step of size ``dt`` from ``(t, x)``; returns the new state."""
    k1 = f(t, x)
    k2 = f(t + 0.5 * dt, x + 0.5 * dt * k1)
    k3 = f(t + 0.5 * dt, x + 0.5 * dt * k2)
    k4 = f(t + dt, x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def euler_step(f: Derivative, t: float, x: np.ndarray, dt: float) -> np.ndarray:
    """One explicit Euler step (for comparison and order tests)."""
    return x + dt * f(t, x)


def integrate(f: Derivative, x0: Sequence[float], t_end: float, dt: float,
              t0: float = 0.0, step: Callable = rk4_step,
              post: Callable[[np.ndarray], np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Integrate from ``t0`` to ``t_end`` with a fixed step; returns ``(t, X)`` with X[i] at t[i].

    ``t_end - t0`` must be an integer number of steps. ``post`` (e.g. quaternion
    renormalisation) is applied to the state after every step.
    """
    n = int(round((t_end - t0) / dt))
    if n < 0 or abs(n * dt - (t_end - t0)) > 1e-9 * max(1.0, abs(t_end)):
        raise ValueError(f"t_end - t0 = {t_end - t0} is not a multiple of dt = {dt}")
    x = np.asarray(x0, dtype=float).copy()
    out = np.empty((n + 1, x.size))
    out[0] = x
    t = t0
    for i in range(n):
        x = step(f, t, x, dt)
        if post is not None:
            x = post(x)
        t = t0 + (i + 1) * dt
        out[i + 1] = x
    return t0 + dt * np.arange(n + 1), out


def rk4_step_list(f: Callable[[float, list], list], t: float, x: list, dt: float) -> list:
    """RK4 on Python lists of floats (``f`` returns a list of the same length)."""
    h2 = 0.5 * dt
    k1 = f(t, x)
    k2 = f(t + h2, [a + h2 * b for a, b in zip(x, k1)])
    k3 = f(t + h2, [a + h2 * b for a, b in zip(x, k2)])
    k4 = f(t + dt, [a + dt * b for a, b in zip(x, k3)])
    h6 = dt / 6.0
    return [a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4)]
