"""Environment of the quadrotor: gravity, air, body drag, ground effect and ground contact.

Ground effect (Cheeseman & Bennett 1955, "The effect of the ground on a helicopter rotor in
forward flight", ARC R&M 3021), at constant power::

    T_IGE / T_OGE = 1 / (1 − (R / 4z)²)

z = rotor height above ground, R = rotor radius. The ratio diverges at z = R/4, so z is held
at ``ground_effect.min_height_over_radius`` · R below that height (default 0.5 R: ratio 4/3).

Ground contact: each landing-gear foot below z = 0 gets a normal spring–damper force
F_n = max(0, −k z_f − c ż_f) and regularised Coulomb friction F_t = −μ F_n v_t / max(|v_t|, v_ε)
(viscous below the slip speed v_ε, so a resting vehicle does not chatter).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np


def gravity_world(g_m_s2: float) -> np.ndarray:
    """Gravitational acceleration in ENU (m/s²)."""
    return np.array([0.0, 0.0, -g_m_s2])


def ground_effect_factor(height_m, rotor_radius_m: float, min_height_over_radius: float = 0.5):
    """Cheeseman–Bennett thrust ratio T_IGE/T_OGE at rotor height ``height_m`` (clipped near the ground)."""
    z = np.maximum(np.asarray(height_m, dtype=float), min_height_over_radius * rotor_radius_m)
    r = rotor_radius_m / (4.0 * z)
    out = 1.0 / (1.0 - r * r)
    return float(out) if out.ndim == 0 else out


def body_drag_force_body(v_air_body: Sequence[float], cda_m2: Sequence[float], rho_kg_m3: float) -> np.ndarray:
    """Quadratic body drag −½ ρ CdA_i |v| v_i in body axes (N), ``v_air_body`` = body velocity relative to the air."""
    v = np.asarray(v_air_body, dtype=float)
    return -0.5 * rho_kg_m3 * np.asarray(cda_m2, dtype=float) * np.linalg.norm(v) * v


def rotor_drag_force_body(v_air_body: Sequence[float], omega_sum_rad_s: float, coefficient: float) -> np.ndarray:
    """Rotor H-force drag −c Σω v_⊥ (N): in-plane (x, y) components only."""
    v = np.asarray(v_air_body, dtype=float)
    return np.array([-coefficient * omega_sum_rad_s * v[0], -coefficient * omega_sum_rad_s * v[1], 0.0])


def contact_force_world(foot_height_m: float, foot_velocity_world: Sequence[float], stiffness: float,
                        damping: float, mu: float, slip_velocity_m_s: float) -> np.ndarray:
    """Ground reaction (N, ENU) on one foot at height ``foot_height_m`` (negative = penetrating)."""
    if foot_height_m >= 0.0:
        return np.zeros(3)
    vx, vy, vz = (float(c) for c in foot_velocity_world)
    fn = -stiffness * foot_height_m - damping * vz
    if fn <= 0.0:
        return np.zeros(3)
    vt = math.hypot(vx, vy)
    k = mu * fn / max(vt, slip_velocity_m_s)
    return np.array([-k * vx, -k * vy, fn])
