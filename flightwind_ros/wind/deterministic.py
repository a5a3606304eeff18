"""Deterministic hub-height wind: steady, step and ramp.

Turbine-scale wind models are :class:`~flightwind_ros.wind.steady.WindModel` s like the quadrotor's
(``velocity(t_s, position_m) -> ndarray(3)``, ENU, m/s; here the mean wind blows towards +x (east)
and only the longitudinal component is modelled, uniform over the rotor). They add the scalar
fast path the turbine loop uses, ``speed(t_s) -> float`` (hub-height longitudinal speed, m/s),
and ``mean_speed()`` to initialise a run.
"""
from __future__ import annotations

import numpy as np

from flightwind_ros.core.params import ConfigError
from flightwind_ros.wind.steady import WindModel


class HubWind(WindModel):
    """Base class of hub-height (rotor-uniform) winds: ``velocity`` from ``speed``."""

    def speed(self, t_s: float) -> float:  # pragma: no cover - abstract
        raise NotImplementedError

    def velocity(self, t_s: float, position_m=None) -> np.ndarray:
        """ENU air velocity (u, 0, 0) m/s: the wind blows towards +x."""
        return np.array([self.speed(t_s), 0.0, 0.0])

    def mean_speed(self) -> float:
        """Nominal mean speed (m/s), used to initialise a run."""
        return self.speed(0.0)


class SteadyWind(HubWind):
    """Constant wind ``speed_m_s``."""

    def __init__(self, speed_m_s: float):
        if not speed_m_s >= 0.0:
            raise ConfigError("wind.speed_m_s", speed_m_s, "expected a speed >= 0 m/s")
        self.v = float(speed_m_s)

    def speed(self, t_s: float) -> float:
        return self.v


class StepWind(HubWind):
    """``initial_m_s`` until ``t_step_s``, then ``final_m_s`` (ramped over ``ramp_s``, 0 = a true step)."""

    def __init__(self, initial_m_s: float, final_m_s: float, t_step_s: float, ramp_s: float = 0.0):
        for k, v in (("wind.initial_m_s", initial_m_s), ("wind.final_m_s", final_m_s)):
            if not v >= 0.0:
                raise ConfigError(k, v, "expected a speed >= 0 m/s")
        if ramp_s < 0:
            raise ConfigError("wind.ramp_s", ramp_s, "expected a duration >= 0 s")
        self.v0, self.v1, self.t0, self.ramp = float(initial_m_s), float(final_m_s), float(t_step_s), float(ramp_s)

    def speed(self, t_s: float) -> float:
        if t_s < self.t0:
            return self.v0
        if self.ramp > 0.0 and t_s < self.t0 + self.ramp:
            return self.v0 + (self.v1 - self.v0) * (t_s - self.t0) / self.ramp
        return self.v1
