"""Discrete-time building blocks: first-order low-pass, rate limiter, delay line.

All work on Python floats or numpy arrays (elementwise) and are stepped at a
fixed sample time ``dt_s``.
"""
from __future__ import annotations

import math
from collections import deque
from typing import Any


class LowPass1:
    """First-order low-pass y' = (u - y)/tau, discretised exactly for a held input (ZOH).

    ``alpha = exp(-dt/tau)``; ``y[k+1] = alpha*y[k] + (1-alpha)*u[k]``. The step
    response at the samples is exactly ``1 - exp(-t/tau)``. ``cutoff_hz`` sets
    ``tau = 1/(2*pi*fc)``.
    """

    def __init__(self, dt_s: float, tau_s: float | None = None, cutoff_hz: float | None = None,
                 initial: Any = 0.0):
        if (tau_s is None) == (cutoff_hz is None):
            raise ValueError("give exactly one of tau_s or cutoff_hz")
        if dt_s <= 0:
            raise ValueError(f"dt_s must be positive, got {dt_s}")
        tau = tau_s if tau_s is not None else 1.0 / (2.0 * math.pi * cutoff_hz)
        if tau < 0:
            raise ValueError(f"time constant must be >= 0, got {tau}")
        self.tau_s = tau
        self.alpha = math.exp(-dt_s / tau) if tau > 0 else 0.0
        self.y = initial

    def reset(self, value: Any = 0.0) -> None:
        """Set the output (and state) to ``value``."""
        self.y = value

    def step(self, u: Any) -> Any:
        """Advance one sample with input ``u``; return the new output."""
        self.y = self.alpha * self.y + (1.0 - self.alpha) * u
        return self.y


class RateLimiter:
    """Limit how fast a signal may change: |dy/dt| <= rate (units per second)."""

    def __init__(self, dt_s: float, rate_per_s: float, initial: float = 0.0):
        if rate_per_s <= 0:
            raise ValueError(f"rate must be positive, got {rate_per_s}")
        self.max_delta = rate_per_s * dt_s
        self.y = initial

    def reset(self, value: float) -> None:
        """Jump to ``value``."""
        self.y = value

    def step(self, u: float) -> float:
        """Move toward ``u`` by at most ``rate*dt``; return the new output."""
        d = u - self.y
        m = self.max_delta
        self.y += m if d > m else (-m if d < -m else d)
        return self.y


class DelayLine:
    """A pure transport delay of ``n`` samples (``delay_s = n*dt_s``); outputs ``initial`` until filled."""

    def __init__(self, n_samples: int, initial: Any = 0.0):
        if n_samples < 0:
            raise ValueError(f"delay must be >= 0 samples, got {n_samples}")
        self.n = int(n_samples)
        self._buf: deque = deque([initial] * self.n, maxlen=self.n or None)

    @classmethod
    def from_seconds(cls, delay_s: float, dt_s: float, initial: Any = 0.0) -> "DelayLine":
        """Delay of ``round(delay_s/dt_s)`` samples (raises if not a whole number of samples)."""
        n = delay_s / dt_s
        if abs(n - round(n)) > 1e-6 * max(1.0, n):
            raise ValueError(f"delay {delay_s} s is not a multiple of the sample time {dt_s} s")
        return cls(int(round(n)), initial)

    def step(self, u: Any) -> Any:
        """Push ``u``; return the value from ``n`` samples ago."""
        if self.n == 0:
            return u
        out = self._buf[0]
        self._buf.append(u)
        return out
