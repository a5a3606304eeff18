"""Barometer: static pressure of the ISA troposphere with noise and a drifting bias.

p(h) = p0 (1 − L h / T0)^(g0 M / (R L)), L = 0.0065 K/m, g0 M/(R L) = 5.25588 (ICAO standard
atmosphere, valid below 11 km); the inverse gives the pressure altitude.
"""
from __future__ import annotations

import math

import numpy as np

LAPSE_K_M = 0.0065
ISA_EXPONENT = 9.80665 * 0.0289644 / (8.31446 * LAPSE_K_M)  # 5.25588


def isa_pressure_pa(height_m: float, p0_pa: float = 101325.0, t0_k: float = 288.15) -> float:
    """Static pressure (Pa) at ``height_m`` above the reference level."""
    return p0_pa * (1.0 - LAPSE_K_M * height_m / t0_k) ** ISA_EXPONENT


def pressure_altitude_m(p_pa: float, p0_pa: float = 101325.0, t0_k: float = 288.15) -> float:
    """Height (m) above the reference level of static pressure ``p_pa`` (inverse of :func:`isa_pressure_pa`)."""
    return t0_k / LAPSE_K_M * (1.0 - (p_pa / p0_pa) ** (1.0 / ISA_EXPONENT))


class Barometer:
    """Barometer (params: a Vehicle or its flat dict), seeded by ``rng``; sample every 1/baro.rate_hz."""

    def __init__(self, params, rng: np.random.Generator | int = 0):
        P = getattr(params, "params", params)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.dt_s = 1.0 / P["baro.rate_hz"]
        self.noise_pa = float(P["baro.noise_pa"])
        self.drift = float(P["baro.drift_pa_per_sqrt_s"]) * math.sqrt(self.dt_s)
        self.p0 = float(P["baro.ground_pressure_pa"])
        self.t0 = float(P["baro.ground_temperature_k"])
        self.bias_pa = 0.0

    def measure(self, height_m: float) -> tuple[float, float]:
        """One sample at true height ``height_m``: (pressure Pa, pressure altitude m)."""
        self.bias_pa += self.drift * self.rng.standard_normal()
        p = isa_pressure_pa(height_m, self.p0, self.t0) + self.bias_pa + self.noise_pa * self.rng.standard_normal()
        return p, pressure_altitude_m(p, self.p0, self.t0)
