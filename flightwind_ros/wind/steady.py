"""Deterministic wind and the common wind interface.

Every wind model answers ``velocity(t_s, position_m) -> ndarray (3,)``: the air velocity
(world ENU, m/s, the direction the air moves *to*) at time ``t_s`` and position
``position_m`` (ENU, z = height above ground). Models with internal state (turbulence)
require non-decreasing ``t_s`` and restart with ``reset(seed)``.
The quadrotor plant takes this velocity as an input; the ROS ``wind_field`` node and
the batch runner both evaluate the same objects.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np


class WindModel:
    """Interface of a wind field."""

    def velocity(self, t_s: float, position_m: Sequence[float]) -> np.ndarray:
        """Air velocity (ENU, m/s) at ``t_s`` and ``position_m``."""
        raise NotImplementedError

    def velocity_tuple(self, t_s: float, position_m: Sequence[float]) -> tuple[float, float, float]:
        """:meth:`velocity` as a tuple of Python floats (hot loops; models may override it to skip numpy)."""
        v = self.velocity(t_s, position_m)
        return float(v[0]), float(v[1]), float(v[2])

    def reset(self, seed: int | None = None) -> None:
        """Restart at t = 0 (random models re-seed when ``seed`` is given)."""

    def __add__(self, other: "WindModel") -> "SumWind":
        return SumWind([self, other])


def wind_from_direction(speed_m_s: float, from_deg: float) -> np.ndarray:
    """ENU velocity of a horizontal wind of ``speed_m_s`` blowing *from* compass bearing ``from_deg``
    (meteorological convention: 0 = from north, 90 = from east)."""
    b = math.radians(from_deg)
    return np.array([-speed_m_s * math.sin(b), -speed_m_s * math.cos(b), 0.0])


class ConstantWind(WindModel):
    """Uniform, steady wind."""

    def __init__(self, velocity_m_s: Sequence[float] = (0.0, 0.0, 0.0)):
        v = np.asarray(velocity_m_s, dtype=float)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise ValueError(f"wind velocity must be 3 finite numbers (ENU, m/s), got {velocity_m_s!r}")
        self.velocity_m_s = v
        self._t = tuple(float(x) for x in v)

    def velocity(self, t_s, position_m):
        return self.velocity_m_s.copy()

    def velocity_tuple(self, t_s, position_m):
        return self._t


class StepWind(WindModel):
    """Uniform wind that switches from ``before_m_s`` to ``after_m_s`` at ``t_step_s``
    (optionally ramped linearly over ``rise_s``)."""

    def __init__(self, after_m_s: Sequence[float], t_step_s: float, before_m_s: Sequence[float] = (0.0, 0.0, 0.0),
                 rise_s: float = 0.0):
        self.before = np.asarray(before_m_s, dtype=float)
        self.after = np.asarray(after_m_s, dtype=float)
        if self.before.shape != (3,) or self.after.shape != (3,):
            raise ValueError("step wind velocities must be 3-vectors (ENU, m/s)")
        if rise_s < 0:
            raise ValueError(f"rise_s must be >= 0, got {rise_s}")
        self.t_step_s = float(t_step_s)
        self.rise_s = float(rise_s)
        self._b = tuple(float(x) for x in self.before)
        self._a = tuple(float(x) for x in self.after)

    def velocity(self, t_s, position_m):
        if t_s < self.t_step_s:
            return self.before.copy()
        if self.rise_s > 0 and t_s < self.t_step_s + self.rise_s:
            a = (t_s - self.t_step_s) / self.rise_s
            return (1 - a) * self.before + a * self.after
        return self.after.copy()

    def velocity_tuple(self, t_s, position_m):
        if t_s < self.t_step_s:
            return self._b
        if self.rise_s > 0 and t_s < self.t_step_s + self.rise_s:
            a = (t_s - self.t_step_s) / self.rise_s
            return tuple((1 - a) * b + a * c for b, c in zip(self._b, self._a))
        return self._a


class SumWind(WindModel):
    """Superposition of wind models (e.g. a steady mean plus turbulence)."""

    def __init__(self, parts: Sequence[WindModel]):
        self.parts = list(parts)

    def velocity(self, t_s, position_m):
        out = np.zeros(3)
        for p in self.parts:
            out += p.velocity(t_s, position_m)
        return out

    def reset(self, seed=None):
        for i, p in enumerate(self.parts):
            p.reset(None if seed is None else seed + 7919 * i)
