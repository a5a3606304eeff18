"""Collective blade-pitch control: gain-scheduled PI on generator-speed error, and its design.

Controller, as in the NREL 5-MW baseline [J09 §7.2, DISCON in Appendix A], on the filtered
generator speed ω (HSS, rad/s) with set point ω_ref (1173.7 rpm):

    GK = 1 / (1 + θ_prev/θ_K)                          (gain schedule, θ_K = 6.302336°)
    e  = ω − ω_ref,   I ← clip(I + e·dt, θ_min/(GK·K_I), θ_max/(GK·K_I))   (anti-windup)
    θ_cmd = clip(GK·(K_P·e + K_I·I), θ_min, θ_max), then rate-limited to ±8 °/s

Gain design (selectable, ``controller.pitch.gain_design``):

* ``nrel`` – the published K_P = 0.01882681 s, K_I = 0.008068634, θ_K = 6.302336°.
* ``pole_placement`` – [J09 §7.2]: rigid drivetrain J Δω' = (N/Ω₀)(∂P/∂θ)Δθ with a PI gives
  ω_n² = N K_I (−∂P/∂θ)/(J Ω₀), 2ζω_n = N K_P (−∂P/∂θ)/(J Ω₀); so
  K_P = 2 J Ω₀ ζ ω_n / (N (−∂P/∂θ)),  K_I = J Ω₀ ω_n² / (N (−∂P/∂θ)).
  ∂P/∂θ is computed from the rotor model at each region-3 operating point (rated speed, the
  pitch that gives rated power) and fitted by the straight line ∂P/∂θ(θ) = ∂P/∂θ(0)(1 + θ/θ_K),
  which gives θ_K. [J09 §7.2]: ∂P/∂θ(0) = −25.52 MW/rad, θ_K = 6.302336°.
* ``ziegler_nichols`` – the seed's method: the ultimate gain K_u and period T_u of the
  proportional loop (rotor with aero and constant-power generator damping, speed filter, pitch
  actuator), from the gain margin (python-control ``margin``); classic PI row K_P = 0.45 K_u,
  T_i = T_u/1.2 (the seed used the PID row on a different plant; we keep the loop PI).

[J09] Jonkman et al., NREL/TP-500-38060, 2009.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from flightwind_ros.core.errors import SimulationError


class PitchController:
    """Gain-scheduled PI with integrator clamping and rate limit (DISCON form). Angles in rad."""

    def __init__(self, dt_s: float, ref_gen_speed_rad_s: float, kp_s: float, ki: float,
                 gain_schedule_kk_deg: float, min_deg: float, max_deg: float, max_rate_deg_s: float,
                 schedule_min_pitch_deg: float = 0.0, **_unused):
        self.dt_s = dt_s
        self.w_ref = ref_gen_speed_rad_s
        self.kp, self.ki = kp_s, ki
        self.kk = math.radians(gain_schedule_kk_deg)
        self.sched_min = math.radians(schedule_min_pitch_deg)
        self.lo, self.hi = math.radians(min_deg), math.radians(max_deg)
        self.max_step = math.radians(max_rate_deg_s) * dt_s
        self.int_err = 0.0
        self.command_rad = self.lo

    @classmethod
    def from_params(cls, params, gains: "PitchGains | None" = None) -> "PitchController":
        """Build from :class:`~flightwind_ros.turbine.turbine_params.TurbineParams`; ``gains`` override K_P/K_I/θ_K."""
        p = params.section("controller.pitch")
        if gains is not None:
            p.update(kp_s=gains.kp_s, ki=gains.ki, gain_schedule_kk_deg=gains.kk_deg,
                     schedule_min_pitch_deg=gains.schedule_min_pitch_deg)
        return cls(dt_s=params["controller.dt_s"], **p)

    def gain_factor(self, pitch_rad: float) -> float:
        """GK(θ) = 1/(1 + max(θ, θ_min,sched)/θ_K) (θ_min,sched = 0 in the NREL design)."""
        return 1.0 / (1.0 + max(pitch_rad, self.sched_min) / self.kk)

    def reset(self, pitch_rad: float) -> None:
        """Bumpless start at ``pitch_rad`` with zero speed error (integrator preset as DISCON does)."""
        self.command_rad = min(max(pitch_rad, self.lo), self.hi)
        gk = self.gain_factor(self.command_rad)
        self.int_err = self.command_rad / (gk * self.ki) if self.ki > 0 else 0.0

    def step(self, gen_speed_filtered_rad_s: float, blade_pitch_rad: float | None = None) -> float:
        """One sample; returns the collective pitch command (rad).

        ``blade_pitch_rad`` is the measured pitch the rate limit starts from (DISCON); default the
        previous command.
        """
        gk = self.gain_factor(self.command_rad)
        e = gen_speed_filtered_rad_s - self.w_ref
        self.int_err += e * self.dt_s
        if self.ki > 0:
            lo_i, hi_i = self.lo / (gk * self.ki), self.hi / (gk * self.ki)
            self.int_err = min(max(self.int_err, lo_i), hi_i)
        cmd = gk * (self.kp * e + self.ki * self.int_err)
        cmd = min(max(cmd, self.lo), self.hi)
        base = self.command_rad if blade_pitch_rad is None else blade_pitch_rad
        d = cmd - base
        if d > self.max_step:
            d = self.max_step
        elif d < -self.max_step:
            d = -self.max_step
        self.command_rad = min(max(base + d, self.lo), self.hi)
        return self.command_rad


# --------------------------------------------------------------------------- design
@dataclass
class OperatingPoint:
    """A region-3 operating point at rated rotor speed (LSS), with the pitch sensitivity."""

    wind_m_s: float
    pitch_rad: float
    dp_dtheta_w_per_rad: float
    dq_domega_nms: float = float("nan")


@dataclass
class PitchGains:
    """Pitch PI gains at zero pitch and the gain-schedule corner."""

    kp_s: float
    ki: float
    kk_deg: float
    design: str
    details: dict = field(default_factory=dict)
    schedule_min_pitch_deg: float = 0.0


AeroPower = Callable[[float, float, float], float]


def region3_operating_points(aero_power_w: AeroPower, winds_m_s, omega_rated_rad_s: float,
                             rated_power_mech_w: float, pitch_max_rad: float = math.radians(40.0),
                             dtheta_rad: float = math.radians(0.25)) -> list[OperatingPoint]:
    """For each wind speed, the pitch giving rated power at rated rotor speed and ∂P/∂θ there.

    Bracketed root finding (``scipy.optimize.brentq``) on P(θ) − P_rated; ∂P/∂θ and ∂Q/∂Ω by
    central differences. Wind speeds where even zero pitch is below rated power are skipped.
    """
    from scipy.optimize import brentq

    out = []
    for v in winds_m_s:
        v = float(v)

        def g(th):
            return aero_power_w(v, omega_rated_rad_s, th) - rated_power_mech_w

        if g(0.0) < 0.0:
            continue
        if g(pitch_max_rad) > 0.0:
            raise SimulationError(f"rotor model gives {g(pitch_max_rad) + rated_power_mech_w:.3g} W at "
                                  f"{math.degrees(pitch_max_rad):.0f}° pitch and {v} m/s: cannot find the "
                                  "rated-power pitch")
        th = brentq(g, 0.0, pitch_max_rad, xtol=1e-6)
        h = dtheta_rad
        lo = max(th - h, 0.0)
        dp = (aero_power_w(v, omega_rated_rad_s, th + h) - aero_power_w(v, omega_rated_rad_s, lo)) / (th + h - lo)
        dw = 0.01 * omega_rated_rad_s
        dq = (aero_power_w(v, omega_rated_rad_s + dw, th) / (omega_rated_rad_s + dw)
              - aero_power_w(v, omega_rated_rad_s - dw, th) / (omega_rated_rad_s - dw)) / (2 * dw)
        out.append(OperatingPoint(v, th, dp, dq))
    return out


def fit_gain_schedule(points: list[OperatingPoint]) -> tuple[float, float]:
    """Least-squares line ∂P/∂θ(θ) = ∂P/∂θ(0)·(1 + θ/θ_K) [J09 §7.2]; returns (∂P/∂θ(0) W/rad, θ_K rad).

    The gain factor GK = 1/(1 + θ/θ_K) = ∂P/∂θ(0)/∂P/∂θ(θ) then keeps the loop gain constant.
    """
    th = np.array([p.pitch_rad for p in points])
    dp = np.array([p.dp_dtheta_w_per_rad for p in points])
    b, a = np.polyfit(th, dp, 1)
    return float(a), float(a / b)


def pole_placement_gains(drivetrain_inertia_kg_m2: float, omega_rated_rotor_rad_s: float, gearbox_ratio: float,
                         dp_dtheta0_w_per_rad: float, zeta: float, omega_n_rad_s: float) -> tuple[float, float]:
    """[J09 §7.2] K_P = 2JΩ₀ζω_n/(N(−∂P/∂θ)), K_I = JΩ₀ω_n²/(N(−∂P/∂θ)) (HSS speed error -> pitch rad)."""
    s = -dp_dtheta0_w_per_rad
    base = drivetrain_inertia_kg_m2 * omega_rated_rotor_rad_s / (gearbox_ratio * s)
    return 2.0 * base * zeta * omega_n_rad_s, base * omega_n_rad_s ** 2


def speed_loop_plant(drivetrain_inertia_kg_m2: float, omega_rated_rotor_rad_s: float, gearbox_ratio: float,
                     dp_dtheta_w_per_rad: float, dq_domega_nms: float, rated_power_mech_w: float,
                     filter_corner_hz: float, actuator_wn_rad_s: float, actuator_zeta: float):
    """Linear plant from pitch command (rad) to *filtered* generator speed (rad/s) at one operating point.

    Rigid rotor: J δΩ' = (∂Q/∂Ω + P/Ω₀²) δΩ + (1/Ω₀)(∂P/∂θ) δθ, where +P/Ω₀² is the negative
    damping of the constant-power generator torque P/Ω; δω_gen = N δΩ; first-order speed filter;
    second-order pitch actuator. Returns a python-control TransferFunction whose sign is folded
    (∂P/∂θ < 0) so that the loop closes with a positive gain on the speed error.
    """
    import control

    j = drivetrain_inertia_kg_m2
    a = (dq_domega_nms + rated_power_mech_w / omega_rated_rotor_rad_s ** 2) / j
    b = gearbox_ratio * (-dp_dtheta_w_per_rad) / (omega_rated_rotor_rad_s * j)
    rotor = control.tf([b], [1.0, -a])
    wc = 2.0 * math.pi * filter_corner_hz
    filt = control.tf([wc], [1.0, wc])
    wn, z = actuator_wn_rad_s, actuator_zeta
    act = control.tf([wn * wn], [1.0, 2.0 * z * wn, wn * wn])
    return rotor * filt * act


def ziegler_nichols_gains(plant) -> tuple[float, float, float, float]:
    """Classic Ziegler–Nichols PI from the gain margin of the P loop: (K_P, K_I, K_u, T_u)."""
    import control

    gm, _pm, wcg, _wcp = control.margin(plant)
    if not math.isfinite(gm) or not math.isfinite(wcg) or wcg <= 0:
        raise SimulationError("Ziegler–Nichols: the proportional speed loop has no finite ultimate gain")
    ku, tu = float(gm), 2.0 * math.pi / float(wcg)
    kp = 0.45 * ku
    return kp, kp / (tu / 1.2), ku, tu


def design_pitch_gains(params, aero_power_w: AeroPower | None, design: str | None = None,
                       winds_m_s=None) -> PitchGains:
    """Gains for ``design`` ('nrel', 'pole_placement', 'ziegler_nichols'; default: the file's choice)."""
    c = params.section("controller.pitch")
    design = design or c["gain_design"]
    if design == "nrel":
        return PitchGains(c["kp_s"], c["ki"], c["gain_schedule_kk_deg"], "nrel")
    if aero_power_w is None:
        raise ValueError(f"pitch gain design {design!r} needs the rotor model")
    n = params["drivetrain.gearbox_ratio"]
    j = params["drivetrain.rotor_inertia_kg_m2"] + n * n * params["drivetrain.generator_inertia_kg_m2"]
    w0 = params["controller.pitch.ref_gen_speed_rad_s"] / n
    p_rated = params["controller.torque.rated_power_mech_w"]
    winds = np.arange(12.0, 25.01, 1.0) if winds_m_s is None else winds_m_s
    pts = region3_operating_points(aero_power_w, winds, w0, p_rated)
    if len(pts) < 3:
        raise SimulationError("pitch gain design: fewer than 3 region-3 operating points found")
    dp0, kk = fit_gain_schedule(pts)
    # The equilibrium-wake BEM has dP/dθ -> 0 at fine pitch (fine pitch sits at the CP optimum), so
    # the fitted line nearly passes through the origin and GK(0) would be unbounded. The schedule is
    # therefore held below the first region-3 point's pitch (J09's -25.5 MW/rad at 0° comes from a
    # frozen-wake linearisation, which our BEM table does not reproduce).
    sched_min = math.degrees(pts[0].pitch_rad)
    details = {"dp_dtheta0_w_per_rad": dp0, "kk_deg": math.degrees(kk), "drivetrain_inertia_kg_m2": j,
               "omega_rated_rotor_rad_s": w0,
               "points": [{"wind_m_s": p.wind_m_s, "pitch_deg": math.degrees(p.pitch_rad),
                           "dp_dtheta_w_per_rad": p.dp_dtheta_w_per_rad, "dq_domega_nms": p.dq_domega_nms}
                          for p in pts]}
    if design == "pole_placement":
        kp, ki = pole_placement_gains(j, w0, n, dp0, c["design_zeta"], c["design_omega_n_rad_s"])
        return PitchGains(kp, ki, math.degrees(kk), design, details, sched_min)
    if design == "ziegler_nichols":
        p0 = pts[0]
        plant = speed_loop_plant(j, w0, n, p0.dp_dtheta_w_per_rad, p0.dq_domega_nms, p_rated,
                                 params["controller.speed_filter_corner_hz"],
                                 2 * math.pi * params["pitch_actuator.natural_frequency_hz"],
                                 params["pitch_actuator.damping_ratio"])
        kp, ki, ku, tu = ziegler_nichols_gains(plant)
        # ZN at the first region-3 point; referred back to θ = 0 through the same schedule
        g1 = 1.0 + max(p0.pitch_rad, 0.0) / kk
        details.update(ultimate_gain_s=ku, ultimate_period_s=tu, design_pitch_deg=math.degrees(p0.pitch_rad))
        return PitchGains(kp * g1, ki * g1, math.degrees(kk), design, details, sched_min)
    raise ValueError(f"unknown pitch gain design {design!r}")
