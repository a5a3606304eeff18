"""Discrete PID with filtered derivative, anti-windup and output saturation.

Parallel form u = Kp*e + Ki*∫e dt + Kd*d/dt(e) (derivative through a first-order
filter with time constant ``tau_d_s``, backward-Euler, i.e. Simulink's
"PID with filtered derivative" with N = 1/tau_d). Anti-windup by back-calculation
(Åström & Hägglund, *Advanced PID Control*, 2006, §3.5): the integrator is
driven by ``Kb*(u_sat - u)`` with tracking gain ``Kb`` (default ``1/sqrt(Ti*Td)``
clipped, or Ki/Kp when Kd = 0), or by clamping (``anti_windup='clamp'``), or
not at all (``'none'``, to show the difference). Works on floats or numpy arrays.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np


class PID:
    """Discrete PID controller stepped at ``dt_s``.

    Parameters
    ----------
    kp, ki, kd : gains (units of output per unit of error, per error·s, per error/s).
    dt_s : sample time, s.
    tau_d_s : derivative filter time constant, s (0 = unfiltered backward difference).
    u_min, u_max : output saturation (None = unbounded).
    anti_windup : 'backcalc' (default), 'clamp' or 'none'.
    kb : back-calculation tracking gain, 1/s (default chosen from the gains).
    derivative_on_measurement : differentiate -y instead of e (no derivative kick on setpoint steps).
    """

    def __init__(self, kp: float, ki: float, kd: float, dt_s: float, tau_d_s: float = 0.0,
                 u_min: Any = None, u_max: Any = None, anti_windup: str = "backcalc",
                 kb: float | None = None, derivative_on_measurement: bool = False):
        if dt_s <= 0:
            raise ValueError(f"dt_s must be positive, got {dt_s}")
        if anti_windup not in ("backcalc", "clamp", "none"):
            raise ValueError(f"anti_windup must be backcalc, clamp or none, got {anti_windup!r}")
        self.kp, self.ki, self.kd = kp, ki, kd
        self.dt_s = dt_s
        self.tau_d_s = tau_d_s
        self.u_min, self.u_max = u_min, u_max
        self.anti_windup = anti_windup
        if kb is None:
            if ki > 0 and kd > 0 and kp > 0:
                kb = 1.0 / math.sqrt((kp / ki) * (kd / kp))
            elif ki > 0 and kp > 0:
                kb = ki / kp
            else:
                kb = 1.0 / dt_s
        self.kb = min(kb, 1.0 / dt_s)
        self.derivative_on_measurement = derivative_on_measurement
        # backward-Euler filtered derivative: d[k] = a*d[k-1] + b*(x[k]-x[k-1])
        self._a = tau_d_s / (tau_d_s + dt_s)
        self._b = kd / (tau_d_s + dt_s)
        self.reset()

    def reset(self, integral: Any = 0.0) -> None:
        """Clear the derivative memory and set the integrator state (output units)."""
        self.i_term = integral
        self.d_term = 0.0
        self._x_prev = None
        self.u = 0.0
        self.saturated = False

    def _sat(self, u: Any) -> Any:
        if self.u_min is None and self.u_max is None:
            return u
        return np.clip(u, self.u_min, self.u_max) if isinstance(u, np.ndarray) else \
            min(max(u, -math.inf if self.u_min is None else self.u_min),
                math.inf if self.u_max is None else self.u_max)

    def step(self, error: Any, measurement: Any = None, feedforward: Any = 0.0) -> Any:
        """Advance one sample; return the saturated output.

        ``measurement`` is required when ``derivative_on_measurement`` is set.
        ``feedforward`` is added before saturation.
        """
        x = -measurement if self.derivative_on_measurement else error
        if self._x_prev is None:
            self._x_prev = x
        self.d_term = self._a * self.d_term + self._b * (x - self._x_prev)
        self._x_prev = x
        p = self.kp * error
        v = p + self.i_term + self.d_term + feedforward
        u = self._sat(v)
        self.saturated = bool(np.any(u != v))
        di = self.ki * error * self.dt_s
        if self.anti_windup == "backcalc":
            di = di + self.kb * (u - v) * self.dt_s
            self.i_term = self.i_term + di
        elif self.anti_windup == "clamp":
            # stop integrating in the direction that drives the output further into saturation
            pushing = (u != v) & (np.sign(di) == np.sign(v - u)) if isinstance(v, np.ndarray) else \
                (u != v and di * (v - u) > 0)
            self.i_term = self.i_term + (np.where(pushing, 0.0, di) if isinstance(v, np.ndarray)
                                         else (0.0 if pushing else di))
        else:
            self.i_term = self.i_term + di
        self.u = u
        return u
