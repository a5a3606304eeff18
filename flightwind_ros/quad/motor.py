"""Brushless DC motor + ESC + propeller of one rotor (readable reference model).

ESC (ideal synchronous buck, regenerative): motor voltage v_m = u · v_batt, battery-side
current u · i. Motor (inductance neglected: L/R ~ 0.1 ms ≪ mechanical τ)::

    i = (v_m − Ke ω) / R,          Ke = Kt = 60 / (2π KV)      (SI: V s/rad = N m/A)
    J ω̇ = Kt (i − i0) − kq ω²       (i0: no-load current, friction + iron loss)

Linearised about ω₀ the speed responds to a voltage step with the time constant
τ = J / (Kt Ke / R + 2 kq ω₀), and the static gain dω/dv = (Kt/R) τ / J.
"""
from __future__ import annotations

import math

from flightwind_ros.quad.vehicle import Vehicle

FRICTION_RAMP_RAD_S = 5.0


def motor_current_a(veh: Vehicle, throttle: float, v_batt: float, omega_rad_s: float) -> float:
    """Armature current (A) at throttle ``u``, battery terminal voltage and rotor speed."""
    return (throttle * v_batt - veh.ke_v_s_rad * omega_rad_s) / veh.resistance_ohm


def motor_torque_n_m(veh: Vehicle, current_a: float, omega_rad_s: float) -> float:
    """Shaft torque Kt (i − i0), the no-load loss ramping in over 0..5 rad/s from standstill."""
    ramp = min(1.0, max(0.0, omega_rad_s) / FRICTION_RAMP_RAD_S)
    return veh.kt_n_m_a * (current_a - veh.no_load_current_a * ramp)


def rotor_acceleration(veh: Vehicle, motor_torque: float, omega_rad_s: float) -> float:
    """ω̇ = (τ_m − kq ω²) / J, never spinning the rotor backwards from rest."""
    d = (motor_torque - veh.torque_coefficient * omega_rad_s ** 2) / veh.rotor_inertia_kg_m2
    return 0.0 if (omega_rad_s <= 0.0 and d < 0.0) else d


def linearised_time_constant_s(veh: Vehicle, omega_rad_s: float) -> float:
    """τ = J / (Kt Ke / R + 2 kq ω) (and k2 does not enter: it changes thrust, not torque)."""
    return veh.motor_time_constant_s(omega_rad_s)


def step_response_omega(veh: Vehicle, omega0: float, omega1: float, t_s: float) -> float:
    """First-order prediction of ω(t) for a small throttle step from steady ω0 to steady ω1."""
    tau = linearised_time_constant_s(veh, 0.5 * (omega0 + omega1))
    return omega1 + (omega0 - omega1) * math.exp(-t_s / tau)
