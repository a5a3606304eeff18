"""Tower fore-aft first mode as a single degree of freedom driven by rotor thrust.

    m · x'' + c · x' + k · x = F_thrust,     m = m_RNA + φ · m_tower,  k = m (2π f₁)²,  c = 2 ζ sqrt(k m)

x is the tower-top (hub) fore-aft displacement (m, downwind positive). The modal mass adds to the
rotor–nacelle assembly the share of the tower mass that moves with the top; for a uniform
cantilever in its first mode the Rayleigh value is φ = 33/140 ≈ 0.236. With the NREL 5-MW numbers
[J09 Table 1-1, §6] that gives m = 431,900 kg and, for the published first fore-aft frequency
f₁ = 0.3240 Hz [J09 Table 9-1], k = 1.79 MN/m, i.e. a top deflection of ≈ 0.45 m under the
800 kN rated thrust — the order FAST reports for the onshore tower (0.25–0.45 m).

Tower-base fore-aft bending moment (N·m): the elastic + damping force carried by the tower acts at
hub height H, plus optionally the P-Δ moment of the RNA weight::

    M_base = (k x + c x') · H + m_RNA · g · x

[J09] Jonkman et al., NREL/TP-500-38060, 2009.
"""
from __future__ import annotations

import math

from flightwind_ros.core.errors import SimulationError

G = 9.80665


class TowerForeAft:
    """1-DOF tower fore-aft model. Build with :meth:`from_params`; step with the thrust."""

    def __init__(self, natural_frequency_hz: float, damping_ratio: float, rna_mass_kg: float,
                 tower_mass_kg: float, tower_mass_fraction: float, hub_height_m: float,
                 include_p_delta: bool = True, aero_feedback: bool = True):
        self.modal_mass_kg = rna_mass_kg + tower_mass_fraction * tower_mass_kg
        if self.modal_mass_kg <= 0:
            raise ValueError("tower modal mass must be positive")
        w = 2.0 * math.pi * natural_frequency_hz
        self.stiffness_n_m = self.modal_mass_kg * w * w
        self.damping_ns_m = 2.0 * damping_ratio * math.sqrt(self.stiffness_n_m * self.modal_mass_kg)
        self.natural_frequency_hz = natural_frequency_hz
        self.damping_ratio = damping_ratio
        self.rna_mass_kg = rna_mass_kg
        self.hub_height_m = hub_height_m
        self.include_p_delta = include_p_delta
        self.aero_feedback = aero_feedback
        self.x_m = 0.0
        self.v_m_s = 0.0

    @classmethod
    def from_params(cls, params) -> "TowerForeAft":
        """Build from :class:`~flightwind_ros.turbine.turbine_params.TurbineParams` (``tower.*``)."""
        return cls(**params.section("tower"))

    def reset(self, thrust_n: float = 0.0) -> None:
        """Static equilibrium under ``thrust_n``."""
        self.x_m = thrust_n / self.stiffness_n_m
        self.v_m_s = 0.0

    def _acc(self, x: float, v: float, f: float) -> float:
        return (f - self.damping_ns_m * v - self.stiffness_n_m * x) / self.modal_mass_kg

    def step(self, dt_s: float, thrust_n: float, t_s: float = 0.0) -> float:
        """Advance ``dt_s`` (RK4, thrust held); returns the top displacement (m)."""
        x, v = self.x_m, self.v_m_s
        a = self._acc
        h2 = 0.5 * dt_s
        k1x, k1v = v, a(x, v, thrust_n)
        k2x, k2v = v + h2 * k1v, a(x + h2 * k1x, v + h2 * k1v, thrust_n)
        k3x, k3v = v + h2 * k2v, a(x + h2 * k2x, v + h2 * k2v, thrust_n)
        k4x, k4v = v + dt_s * k3v, a(x + dt_s * k3x, v + dt_s * k3v, thrust_n)
        h6 = dt_s / 6.0
        self.x_m = x + h6 * (k1x + 2.0 * (k2x + k3x) + k4x)
        self.v_m_s = v + h6 * (k1v + 2.0 * (k2v + k3v) + k4v)
        if not math.isfinite(self.x_m) or abs(self.x_m) > 50.0:
            raise SimulationError(f"tower top displacement {self.x_m!r} m at t = {t_s:.3f} s (diverged)")
        return self.x_m

    def base_moment_nm(self) -> float:
        """Tower-base fore-aft bending moment (N·m) of the current state."""
        m = (self.stiffness_n_m * self.x_m + self.damping_ns_m * self.v_m_s) * self.hub_height_m
        if self.include_p_delta:
            m += self.rna_mass_kg * G * self.x_m
        return m

    def relative_wind(self, wind_m_s: float) -> float:
        """Wind seen by the rotor, reduced by the tower-top velocity when ``aero_feedback`` is on."""
        return wind_m_s - self.v_m_s if self.aero_feedback else wind_m_s
