"""Two-mass flexible drivetrain: rotor and generator inertias joined by a torsional low-speed shaft.

Everything is referred to the low-speed shaft (LSS) except the generator speed and torque,
which live on the high-speed shaft (HSS) as a controller sees them::

    J_r · dω_r/dt        = T_aero − T_shaft − T_friction(ω_r)
    J_g · dω_g/dt        = T_shaft,HSS − T_gen − T_brake        (ω_g, T_gen, T_brake on the HSS)
    dδ/dt                = ω_r − ω_g / N                        (δ: shaft twist, LSS)
    T_shaft              = K · dz(δ) + C · dδ/dt  while the gear teeth are in contact
    T_shaft,HSS          = η · T_shaft / N  (power to the generator),  T_shaft / (η N) otherwise

``dz`` is the backlash dead zone (no torque for |δ| ≤ b/2, the spring acts on the excess), and
the contact torque is clipped so the teeth can only push. Friction on the LSS is the Karnopp
stick–slip model: inside a small speed band the rotor sticks until the net torque exceeds the
breakaway torque; outside it the friction is Coulomb + viscous. The mechanical brake (``brake_torque_nm``,
set by the supervisor's stop sequences) is Coulomb on the HSS: it opposes the generator's rotation and,
inside the same stick band, holds it up to its torque.

Without backlash, friction and losses the twist obeys J_eq δ'' + C δ' + K δ = 0 with
J_eq = J_r·N²J_g/(J_r + N²J_g), so the free-free torsional frequency is
f = (1/2π)·sqrt(K (1/J_r + 1/(N² J_g))) (:meth:`TwoMassDrivetrain.natural_frequency_hz`); with the
NREL 5-MW numbers [J09 §5, §7.3] that is 2.22 Hz and ζ = 5.0 %.

[J09] Jonkman et al., NREL/TP-500-38060, 2009.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from flightwind_ros.core.errors import SimulationError


@dataclass
class DrivetrainState:
    """Rotor speed (LSS, rad/s), generator speed (HSS, rad/s), shaft twist (LSS, rad), rotor azimuth (rad)."""

    omega_rotor_rad_s: float = 0.0
    omega_gen_rad_s: float = 0.0
    twist_rad: float = 0.0
    azimuth_rad: float = 0.0


class TwoMassDrivetrain:
    """Flexible two-mass drivetrain with gearbox, backlash and stick–slip friction.

    Parameters (SI): ``rotor_inertia_kg_m2`` (LSS), ``generator_inertia_kg_m2`` (HSS),
    ``shaft_stiffness_nm_per_rad``, ``shaft_damping_nms_per_rad`` (LSS), ``gearbox_ratio``,
    ``gearbox_efficiency``, ``backlash_rad`` (total, LSS), ``breakaway_torque_nm``,
    ``coulomb_torque_nm``, ``viscous_friction_nms_per_rad``, ``stick_speed_rad_s``.
    """

    def __init__(self, rotor_inertia_kg_m2: float, generator_inertia_kg_m2: float,
                 shaft_stiffness_nm_per_rad: float, shaft_damping_nms_per_rad: float,
                 gearbox_ratio: float, gearbox_efficiency: float = 1.0, backlash_rad: float = 0.0,
                 breakaway_torque_nm: float = 0.0, coulomb_torque_nm: float = 0.0,
                 viscous_friction_nms_per_rad: float = 0.0, stick_speed_rad_s: float = 1e-3,
                 generator_efficiency: float = 1.0):
        self.j_r = float(rotor_inertia_kg_m2)
        self.j_g = float(generator_inertia_kg_m2)
        self.k = float(shaft_stiffness_nm_per_rad)
        self.c = float(shaft_damping_nms_per_rad)
        self.n = float(gearbox_ratio)
        self.eta = float(gearbox_efficiency)
        self.half_gap = 0.5 * float(backlash_rad)
        self.t_brk = float(breakaway_torque_nm)
        self.t_c = float(coulomb_torque_nm)
        self.c_v = float(viscous_friction_nms_per_rad)
        self.w_stick = float(stick_speed_rad_s)
        self.generator_efficiency = float(generator_efficiency)
        self.state = DrivetrainState()
        self.shaft_torque_nm = 0.0
        self.friction_torque_nm = 0.0
        #: mechanical brake on the HSS (N·m, magnitude), held over a step: set by the supervisor's stop sequence
        self.brake_torque_nm = 0.0

    @classmethod
    def from_params(cls, params) -> "TwoMassDrivetrain":
        """Build from :class:`~flightwind_ros.turbine.turbine_params.TurbineParams` (``drivetrain.*``)."""
        d = params.section("drivetrain")
        return cls(**d)

    # ----- analytic figures -----
    @property
    def generator_inertia_lss_kg_m2(self) -> float:
        """Generator inertia referred to the LSS, N²·J_g."""
        return self.n * self.n * self.j_g

    @property
    def total_inertia_lss_kg_m2(self) -> float:
        """Rigid drivetrain inertia J_r + N² J_g on the LSS ([J09 §7.3]: 43,784,725 kg·m²)."""
        return self.j_r + self.generator_inertia_lss_kg_m2

    def natural_frequency_hz(self) -> float:
        """Undamped free-free torsional frequency (1/2π)·sqrt(K (1/J_r + 1/(N² J_g)))."""
        return math.sqrt(self.k * (1.0 / self.j_r + 1.0 / self.generator_inertia_lss_kg_m2)) / (2.0 * math.pi)

    def damping_ratio(self) -> float:
        """Damping ratio of the torsional mode, C / (2 sqrt(K J_eq))."""
        j_eq = self.j_r * self.generator_inertia_lss_kg_m2 / self.total_inertia_lss_kg_m2
        return self.c / (2.0 * math.sqrt(self.k * j_eq))

    # ----- state handling -----
    def reset(self, omega_rotor_rad_s: float, shaft_torque_nm: float = 0.0, azimuth_rad: float = 0.0) -> None:
        """Start in steady rotation at ``omega_rotor_rad_s`` with the shaft wound to carry ``shaft_torque_nm``."""
        twist = shaft_torque_nm / self.k
        if twist > 0:
            twist += self.half_gap
        elif twist < 0:
            twist -= self.half_gap
        self.state = DrivetrainState(omega_rotor_rad_s, omega_rotor_rad_s * self.n, twist, azimuth_rad)
        self.shaft_torque_nm = shaft_torque_nm

    def shaft_torque(self, twist_rad: float, twist_rate_rad_s: float) -> float:
        """LSS shaft torque from twist and twist rate, with the backlash dead zone (N·m)."""
        h = self.half_gap
        if twist_rad > h:
            t = self.k * (twist_rad - h) + self.c * twist_rate_rad_s
            return t if t > 0.0 else 0.0
        if twist_rad < -h:
            t = self.k * (twist_rad + h) + self.c * twist_rate_rad_s
            return t if t < 0.0 else 0.0
        return 0.0

    def _hss_torque(self, t_shaft: float, omega_g: float) -> float:
        if self.eta == 1.0:
            return t_shaft / self.n
        if t_shaft * omega_g >= 0.0:
            return self.eta * t_shaft / self.n
        return t_shaft / (self.eta * self.n)

    def _friction(self, omega_r: float, t_drive: float) -> float:
        """Friction torque opposing rotor motion; ``t_drive`` is the rest of the net LSS torque."""
        if omega_r > self.w_stick:
            return self.t_c + self.c_v * omega_r
        if omega_r < -self.w_stick:
            return -self.t_c + self.c_v * omega_r
        # Karnopp: inside the stick band friction cancels the drive up to the breakaway torque
        if abs(t_drive) <= self.t_brk:
            return t_drive
        return self.t_c if t_drive > 0 else -self.t_c

    def derivatives(self, w_r: float, w_g: float, twist: float, t_aero: float, t_gen: float):
        """(dω_r, dω_g, dδ) for the given state, aerodynamic torque (LSS) and generator torque (HSS)."""
        rate = w_r - w_g / self.n
        ts = self.shaft_torque(twist, rate)
        drive = t_aero - ts
        fr = self._friction(w_r, drive)
        if -self.w_stick <= w_r <= self.w_stick and fr == drive:
            dw_r = -w_r * 50.0  # stuck: pull the residual speed to zero (50 1/s, much faster than any mode here)
        else:
            dw_r = (drive - fr) / self.j_r
        net_g = self._hss_torque(ts, w_g) - t_gen
        tb = self.brake_torque_nm
        if tb > 0.0:    # brake: Coulomb on the HSS; inside the stick band it holds up to its torque
            if w_g > self.w_stick:
                net_g -= tb
            elif w_g < -self.w_stick:
                net_g += tb
            elif abs(net_g) <= tb:
                return dw_r, -w_g * 50.0, rate, ts, fr
            else:
                net_g -= math.copysign(tb, net_g)
        dw_g = net_g / self.j_g
        return dw_r, dw_g, rate, ts, fr

    def step(self, dt_s: float, aero_torque_nm: float, gen_torque_nm: float, t_s: float = 0.0) -> DrivetrainState:
        """Advance ``dt_s`` with the torques held (RK4); returns the new state.

        ``aero_torque_nm`` acts on the LSS, ``gen_torque_nm`` is the generator air-gap torque on the HSS.
        """
        s = self.state
        w_r, w_g, d = s.omega_rotor_rad_s, s.omega_gen_rad_s, s.twist_rad
        f = self.derivatives
        h2 = 0.5 * dt_s
        a1, b1, c1, _, _ = f(w_r, w_g, d, aero_torque_nm, gen_torque_nm)
        a2, b2, c2, _, _ = f(w_r + h2 * a1, w_g + h2 * b1, d + h2 * c1, aero_torque_nm, gen_torque_nm)
        a3, b3, c3, _, _ = f(w_r + h2 * a2, w_g + h2 * b2, d + h2 * c2, aero_torque_nm, gen_torque_nm)
        a4, b4, c4, _, _ = f(w_r + dt_s * a3, w_g + dt_s * b3, d + dt_s * c3, aero_torque_nm, gen_torque_nm)
        h6 = dt_s / 6.0
        w_r_new = w_r + h6 * (a1 + 2.0 * (a2 + a3) + a4)
        w_g_new = w_g + h6 * (b1 + 2.0 * (b2 + b3) + b4)
        d_new = d + h6 * (c1 + 2.0 * (c2 + c3) + c4)
        if not (math.isfinite(w_r_new) and math.isfinite(w_g_new) and abs(d_new) < 1.0):
            raise SimulationError(f"drivetrain diverged at t = {t_s:.3f} s: rotor speed {w_r_new!r} rad/s, "
                                  f"generator speed {w_g_new!r} rad/s, shaft twist {d_new!r} rad")
        s.azimuth_rad = (s.azimuth_rad + h6 * (w_r + 2.0 * (w_r + h2 * a1 + w_r + h2 * a2) + w_r + dt_s * a3)) \
            % (2.0 * math.pi)
        s.omega_rotor_rad_s, s.omega_gen_rad_s, s.twist_rad = w_r_new, w_g_new, d_new
        _, _, _, self.shaft_torque_nm, self.friction_torque_nm = f(w_r_new, w_g_new, d_new, aero_torque_nm,
                                                                   gen_torque_nm)
        return s

    def state_matrix(self):
        """Linear state matrix A for x = (ω_r, ω_g, δ) without backlash, friction or losses (for eigen-analysis)."""
        import numpy as np

        n, k, c = self.n, self.k, self.c
        return np.array([
            [-c / self.j_r, c / (n * self.j_r), -k / self.j_r],
            [c / (n * self.j_g), -c / (n * n * self.j_g), k / (n * self.j_g)],
            [1.0, -1.0 / n, 0.0],
        ])
