"""Magnetometer: a fixed local geomagnetic field seen in the body frame, with noise and hard iron.

The field at the origin comes from its total intensity F, declination D (east of true north)
and inclination I (down positive), e.g. from the NOAA World Magnetic Model calculator:
north = F cos I cos D, east = F cos I sin D, down = F sin I; in ENU (east, north, up).
"""
from __future__ import annotations

import math

import numpy as np


def field_enu_t(field_ut: float, declination_deg: float, inclination_deg: float) -> np.ndarray:
    """Earth field vector (tesla) in world ENU."""
    d, i = math.radians(declination_deg), math.radians(inclination_deg)
    h = field_ut * math.cos(i)
    return 1e-6 * np.array([h * math.sin(d), h * math.cos(d), -field_ut * math.sin(i)])


class Magnetometer:
    """Magnetometer (params: a Vehicle or its flat dict), seeded by ``rng``; output in tesla, body FLU."""

    def __init__(self, params, rng: np.random.Generator | int = 0):
        P = getattr(params, "params", params)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.dt_s = 1.0 / P["mag.rate_hz"]
        self.field_world_t = field_enu_t(P["mag.field_ut"], P["mag.declination_deg"], P["mag.inclination_deg"])
        self.noise_t = 1e-6 * float(P["mag.noise_ut"])
        self.hard_iron_t = 1e-6 * float(P["mag.hard_iron_ut"]) * self.rng.standard_normal(3)

    def measure(self, rotation_body_to_world: np.ndarray) -> np.ndarray:
        """One sample given the attitude matrix R (body -> world)."""
        return (rotation_body_to_world.T @ self.field_world_t + self.hard_iron_t
                + self.noise_t * self.rng.standard_normal(3))
