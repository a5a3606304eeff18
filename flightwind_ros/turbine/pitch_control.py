"""Collective blade-pitch control: gain-scheduled PI on generator-speed error, and its design.

Controller on the filtered generator speed ω (HSS, rad/s), set point ω_ref (1173.7 rpm), e = ω − ω_ref,
in one of two forms:

* **DISCON form** (``nrel``; the NREL 5-MW baseline [J09 §7.2, Appendix A]): one gain factor on both terms,

      GK = 1/(1 + θ_prev/θ_K),   I ← clip(I + e·dt, θ_min/(GK·K_I), θ_max/(GK·K_I)),
      θ_cmd = clip(GK·(K_P·e + K_I·I), θ_min, θ_max)

  Because GK multiplies the accumulated integral, a small pitch change δθ about θ₀ also changes GK:
  the local loop gains are GK(θ₀)·(K_P, K_I)/(1 + θ₀/(θ₀ + θ_K)) (:func:`discon_local_gains`), i.e.
  2/3 of the scheduled GK·(K_P, K_I) at θ₀ = θ_K.
* **Gain-table form** (``pole_placement``, ``ziegler_nichols``; as ROSCO, Abbas et al. 2022, Wind Energ.
  Sci. 7:53–73): K_P(θ), K_I(θ) from a table over pitch (θ_prev, :class:`GainTable`), and

      I ← clip(I + K_I(θ_prev)·e·dt, θ_min, θ_max),   θ_cmd = clip(K_P(θ_prev)·e + I, θ_min, θ_max)

  whose local gains are exactly the table's.

Both are then rate-limited to ±8 °/s from the previous command.

Gain design (``controller.pitch.gain_design``):

* ``nrel`` – the published K_P = 0.01882681 s, K_I = 0.008068634, θ_K = 6.302336°.
* ``pole_placement`` – at each region-3 operating point (rated speed, the pitch giving rated power) the
  linear loop that runs (:func:`speed_loop_plant`: rigid rotor with aero damping ∂Q/∂Ω, the constant-power
  generator torque P/ω_f acting through the 0.25 Hz speed filter, the filter, the 2nd-order pitch actuator)
  with a PI; K_P and K_I are solved so that the closed loop has the pole pair of ζ, ω_n
  (``design_zeta``, ``design_omega_n_rad_s``; [J09 §7.2]: 0.7, 0.6 rad/s) exactly
  (:func:`place_pi_pole_pair`). The plant's ∂P/∂θ is that of the rotor model the runner uses (the
  quasi-steady BEM table: equilibrium wake). [J09]'s own formula for a bare rigid rotor is
  :func:`pole_placement_gains`.
* ``ziegler_nichols`` – the seed's method at each operating point: the ultimate gain K_u and period T_u of
  the proportional loop from the gain margin (python-control ``margin``); classic PI row K_P = 0.45 K_u,
  T_i = T_u/1.2 (the seed used the PID row on a different plant; we keep the loop PI).

Pitch sensitivity and the published schedule: [J09] fits ∂P/∂θ(θ) = ∂P/∂θ(0)(1 + θ/θ_K) to FAST
linearisations, which hold the wake frozen (:mod:`~flightwind_ros.turbine.rotor_sensitivity`); the
equilibrium-wake BEM gives a much smaller sensitivity near fine pitch (→ 0 at the CP optimum), whose
straight-line fit degenerates (θ_K ≈ 0.1°). :func:`fit_gain_schedule` fits the frozen-wake values by
relative least squares (the schedule is meant to hold GK·∂P/∂θ constant, so the loop-gain error is what
counts); the shipped BEM then gives ∂P/∂θ(0) = −24.9 MW/rad and θ_K = 6.04° (J09: −25.52, 6.302336°).

[J09] Jonkman et al., NREL/TP-500-38060, 2009.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from flightwind_ros.core.errors import SimulationError


@dataclass
class GainTable:
    """PI gains against collective pitch (as ROSCO's PC_GS_angles/KP/KI): rad; K_P s, K_I (rad per rad/s·s).

    Interpolated linearly in 1/K between rows: the gains needed go as 1/|∂P/∂θ| and ∂P/∂θ is nearly linear
    in pitch, so this is exact for [J09]'s schedule K(θ) = K(0)/(1 + θ/θ_K) (linear in the gains themselves
    overshoots between rows near fine pitch, where |∂P/∂θ| triples within 3.5°).
    """

    pitch_rad: tuple
    kp_s: tuple
    ki: tuple

    def __post_init__(self):
        if not (len(self.pitch_rad) == len(self.kp_s) == len(self.ki) >= 1):
            raise ValueError("gain table: pitch, K_P and K_I need the same length >= 1")
        if any(b <= a for a, b in zip(self.pitch_rad, self.pitch_rad[1:])):
            raise ValueError("gain table: pitch angles must increase strictly")
        if min(self.kp_s) <= 0.0 or min(self.ki) <= 0.0:
            raise ValueError("gain table: gains must be > 0")
        self._inv_kp = 1.0 / np.asarray(self.kp_s, dtype=float)
        self._inv_ki = 1.0 / np.asarray(self.ki, dtype=float)

    def gains(self, pitch_rad: float) -> tuple[float, float]:
        """(K_P s, K_I) at ``pitch_rad``, linear in 1/K between the rows, held beyond the ends."""
        return (1.0 / float(np.interp(pitch_rad, self.pitch_rad, self._inv_kp)),
                1.0 / float(np.interp(pitch_rad, self.pitch_rad, self._inv_ki)))


class PitchController:
    """Gain-scheduled PI with integrator clamping and rate limit (DISCON or gain-table form). Angles in rad."""

    def __init__(self, dt_s: float, ref_gen_speed_rad_s: float, kp_s: float, ki: float,
                 gain_schedule_kk_deg: float, min_deg: float, max_deg: float, max_rate_deg_s: float,
                 gain_table: GainTable | None = None, **_unused):
        self.dt_s = dt_s
        self.w_ref = ref_gen_speed_rad_s
        self.kp, self.ki = kp_s, ki
        self.kk = math.radians(gain_schedule_kk_deg)
        self.table = gain_table
        self.lo, self.hi = math.radians(min_deg), math.radians(max_deg)
        self.max_step = math.radians(max_rate_deg_s) * dt_s
        self.int_err = 0.0          # DISCON form: integral of the speed error, rad
        self.int_pitch_rad = 0.0    # gain-table form: integral term as a pitch, rad
        self.command_rad = self.lo

    @classmethod
    def from_params(cls, params, gains: "PitchGains | None" = None) -> "PitchController":
        """Build from :class:`~flightwind_ros.turbine.turbine_params.TurbineParams`; ``gains`` override the file's."""
        p = params.section("controller.pitch")
        if gains is not None:
            p.update(kp_s=gains.kp_s, ki=gains.ki, gain_schedule_kk_deg=gains.kk_deg, gain_table=gains.table)
        return cls(dt_s=params["controller.dt_s"], **p)

    def set_gains(self, kp_s: float, ki: float, gain_schedule_kk_deg: float) -> None:
        """Live tuning at a sample boundary: new gains at zero pitch (K_P s, K_I) and schedule θ_K (deg).

        Bumpless in the DISCON form: the integral of the speed error is rescaled so that the integral
        term GK·K_I·I, i.e. the present pitch it holds, is unchanged (the next command differs from the
        last one only through the new proportional term). The gain-table form runs on its table
        (``gain_design`` other than ``nrel``): rejected there, as the table is not these parameters.
        """
        if self.table is not None:
            raise ValueError("pitch gains are a designed table (controller.pitch.gain_design is not 'nrel')")
        held = self.gain_factor(self.command_rad) * self.ki * self.int_err
        self.kp, self.ki = kp_s, ki
        self.kk = math.radians(gain_schedule_kk_deg)
        gk = self.gain_factor(self.command_rad)
        self.int_err = held / (gk * ki) if ki > 0 else 0.0

    def gain_factor(self, pitch_rad: float) -> float:
        """DISCON GK(θ) = 1/(1 + max(θ, 0)/θ_K)."""
        return 1.0 / (1.0 + max(pitch_rad, 0.0) / self.kk)

    def reset(self, pitch_rad: float) -> None:
        """Bumpless start at ``pitch_rad`` with zero speed error (integrator preset as DISCON does)."""
        self.command_rad = min(max(pitch_rad, self.lo), self.hi)
        gk = self.gain_factor(self.command_rad)
        self.int_err = self.command_rad / (gk * self.ki) if self.ki > 0 else 0.0
        self.int_pitch_rad = self.command_rad

    def step(self, gen_speed_filtered_rad_s: float, blade_pitch_rad: float | None = None) -> float:
        """One sample; returns the collective pitch command (rad).

        ``blade_pitch_rad`` is the measured pitch the rate limit starts from (DISCON); default the
        previous command.
        """
        e = gen_speed_filtered_rad_s - self.w_ref
        if self.table is not None:
            kp, ki = self.table.gains(self.command_rad)
            self.int_pitch_rad = min(max(self.int_pitch_rad + ki * e * self.dt_s, self.lo), self.hi)
            cmd = kp * e + self.int_pitch_rad
        else:
            gk = self.gain_factor(self.command_rad)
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
    """A region-3 operating point at rated rotor speed (LSS), with its sensitivities.

    ``dp_dtheta_w_per_rad``/``dq_domega_nms``: equilibrium wake (the rotor model re-solved, as the
    quasi-steady runner sees it); ``*_frozen``: wake frozen at the operating point (FAST's linearisation).
    """

    wind_m_s: float
    pitch_rad: float
    dp_dtheta_w_per_rad: float
    dq_domega_nms: float = float("nan")
    dp_dtheta_frozen_w_per_rad: float = float("nan")
    dq_domega_frozen_nms: float = float("nan")


@dataclass
class PitchGains:
    """Pitch PI gains at zero pitch, the DISCON schedule corner θ_K, and (table designs) the gain table.

    With a ``table`` the controller uses the table; ``kp_s``/``ki`` are then its first row and ``kk_deg``
    the θ_K of the DISCON schedule nearest to it (for comparison with [J09]'s 6.3°).
    """

    kp_s: float
    ki: float
    kk_deg: float
    design: str
    details: dict = field(default_factory=dict)
    table: GainTable | None = None

    def local_gains(self, pitch_rad: float) -> tuple[float, float]:
        """(K_P s, K_I) the loop sees for small changes about ``pitch_rad``."""
        if self.table is not None:
            return self.table.gains(pitch_rad)
        return discon_local_gains(self.kp_s, self.ki, math.radians(self.kk_deg), pitch_rad)


AeroPower = Callable[[float, float, float], float]


def rated_wind_at_fine_pitch(aero_power_w: AeroPower, omega_rated_rad_s: float, rated_power_mech_w: float,
                             lo_m_s: float = 3.0, hi_m_s: float = 25.0) -> float:
    """Lowest wind (m/s) at which the rotor gives rated power at rated speed and zero pitch (``brentq``)."""
    from scipy.optimize import brentq

    def g(v):
        return aero_power_w(v, omega_rated_rad_s, 0.0) - rated_power_mech_w

    if g(lo_m_s) > 0.0 or g(hi_m_s) < 0.0:
        raise SimulationError(f"rated power is not reached at fine pitch between {lo_m_s} and {hi_m_s} m/s")
    return float(brentq(g, lo_m_s, hi_m_s, xtol=1e-6))


def region3_winds(aero_power_w: AeroPower, omega_rated_rad_s: float, rated_power_mech_w: float,
                  cut_out_m_s: float = 25.0, step_m_s: float = 0.5) -> np.ndarray:
    """Design winds from rated to cut-out: the fine-pitch rated wind, then the multiples of ``step_m_s``
    from at least half a step above it."""
    v_r = rated_wind_at_fine_pitch(aero_power_w, omega_rated_rad_s, rated_power_mech_w)
    first = math.ceil((v_r + 0.5 * step_m_s) / step_m_s - 1e-9) * step_m_s
    return np.r_[v_r, np.arange(first, cut_out_m_s + 1e-9, step_m_s)]


def region3_operating_points(aero_power_w: AeroPower, winds_m_s, omega_rated_rad_s: float,
                             rated_power_mech_w: float, pitch_max_rad: float = math.radians(40.0),
                             dtheta_rad: float = math.radians(0.25), rotor=None) -> list[OperatingPoint]:
    """For each wind speed, the pitch giving rated power at rated rotor speed and the sensitivities there.

    Bracketed root finding (``scipy.optimize.brentq``) on P(θ) − P_rated; equilibrium-wake ∂P/∂θ and
    ∂Q/∂Ω from ``aero_power_w`` by central differences (one-sided at θ = 0); the frozen-wake ones from
    ``rotor`` (a BEM rotor; skipped when None). Wind speeds where even zero pitch is below rated power
    are skipped.
    """
    from scipy.optimize import brentq

    from flightwind_ros.turbine.rotor_sensitivity import frozen_wake_sensitivities

    out = []
    for v in winds_m_s:
        v = float(v)

        def g(th):
            return aero_power_w(v, omega_rated_rad_s, th) - rated_power_mech_w

        if g(0.0) < -1e-6 * rated_power_mech_w:
            continue
        if g(pitch_max_rad) > 0.0:
            raise SimulationError(f"rotor model gives {g(pitch_max_rad) + rated_power_mech_w:.3g} W at "
                                  f"{math.degrees(pitch_max_rad):.0f}° pitch and {v} m/s: cannot find the "
                                  "rated-power pitch")
        th = brentq(g, 0.0, pitch_max_rad, xtol=1e-6) if g(0.0) > 0.0 else 0.0
        h = dtheta_rad
        lo = max(th - h, 0.0)
        dp = (aero_power_w(v, omega_rated_rad_s, th + h) - aero_power_w(v, omega_rated_rad_s, lo)) / (th + h - lo)
        dw = 0.01 * omega_rated_rad_s
        dq = (aero_power_w(v, omega_rated_rad_s + dw, th) / (omega_rated_rad_s + dw)
              - aero_power_w(v, omega_rated_rad_s - dw, th) / (omega_rated_rad_s - dw)) / (2 * dw)
        dpf = dqf = float("nan")
        if rotor is not None:
            dpf, dqf = frozen_wake_sensitivities(rotor, v, omega_rated_rad_s, th, dtheta_rad)
        out.append(OperatingPoint(v, th, dp, dq, dpf, dqf))
    return out


def fit_gain_schedule(points: list[OperatingPoint], frozen: bool = True) -> tuple[float, float]:
    """Line ∂P/∂θ(θ) = ∂P/∂θ(0)·(1 + θ/θ_K) [J09 §7.2]; returns (∂P/∂θ(0) W/rad, θ_K rad).

    Fitted to the frozen-wake sensitivities (``frozen``; [J09]'s FAST linearisation) or the
    equilibrium ones, by least squares on the *relative* error: the gain factor
    GK = 1/(1 + θ/θ_K) = ∂P/∂θ(0)/∂P/∂θ(θ) is meant to hold the loop gain GK·∂P/∂θ constant.
    """
    th = np.array([p.pitch_rad for p in points])
    dp = np.array([p.dp_dtheta_frozen_w_per_rad if frozen else p.dp_dtheta_w_per_rad for p in points])
    if not np.all(np.isfinite(dp)):
        raise ValueError("fit_gain_schedule: sensitivities missing (frozen=True needs points built with a rotor)")
    b, a = np.polyfit(th, dp, 1, w=1.0 / np.abs(dp))
    return float(a), float(a / b)


def discon_local_gains(kp_s: float, ki: float, kk_rad: float, pitch_rad: float) -> tuple[float, float]:
    """Small-signal (K_P, K_I) of the DISCON form at ``pitch_rad``: GK·(K_P, K_I)/(1 + θ/(θ + θ_K)).

    From θ = GK(θ)·u with GK' = −GK²/θ_K and u = θ/GK at equilibrium: δθ·(1 + θ GK/θ_K) = GK·δu.
    """
    th = max(pitch_rad, 0.0)
    gk = 1.0 / (1.0 + th / kk_rad)
    f = gk / (1.0 + th / (th + kk_rad))
    return kp_s * f, ki * f


def pole_placement_gains(drivetrain_inertia_kg_m2: float, omega_rated_rotor_rad_s: float, gearbox_ratio: float,
                         dp_dtheta0_w_per_rad: float, zeta: float, omega_n_rad_s: float) -> tuple[float, float]:
    """[J09 §7.2] K_P = 2JΩ₀ζω_n/(N(−∂P/∂θ)), K_I = JΩ₀ω_n²/(N(−∂P/∂θ)) (HSS speed error -> pitch rad).

    Rigid rotor without aero or generator damping, speed filter or actuator.
    """
    s = -dp_dtheta0_w_per_rad
    base = drivetrain_inertia_kg_m2 * omega_rated_rotor_rad_s / (gearbox_ratio * s)
    return 2.0 * base * zeta * omega_n_rad_s, base * omega_n_rad_s ** 2


def speed_loop_plant(drivetrain_inertia_kg_m2: float, omega_rated_rotor_rad_s: float, gearbox_ratio: float,
                     dp_dtheta_w_per_rad: float, dq_domega_nms: float, rated_power_mech_w: float,
                     filter_corner_hz: float, actuator_wn_rad_s: float, actuator_zeta: float):
    """Linear plant from pitch command (rad) to *filtered* generator speed (rad/s) at one operating point.

    Rigid rotor (LSS): J δΩ' = ∂Q/∂Ω δΩ + (P/Ω₀²) δΩ_f + (1/Ω₀)(∂P/∂θ) δθ, where (P/Ω₀²) δΩ_f is the
    constant-power generator torque P/Ω_f, which the controller computes from the *filtered* speed;
    δω_gen = N δΩ; first-order speed filter F = ω_c/(s + ω_c); second-order pitch actuator. So

        G(s) = −N (∂P/∂θ/Ω₀) ω_c ω_a² / ([(J s − ∂Q/∂Ω)(s + ω_c) − (P/Ω₀²) ω_c] (s² + 2ζ_a ω_a s + ω_a²))

    a python-control TransferFunction whose sign is folded (∂P/∂θ < 0) so that the loop closes with a
    positive gain on the speed error.
    """
    import control

    j, w0 = drivetrain_inertia_kg_m2, omega_rated_rotor_rad_s
    wc = 2.0 * math.pi * filter_corner_hz
    g = rated_power_mech_w / w0 ** 2
    rotor_den = np.polymul([j, -dq_domega_nms], [1.0, wc]) - np.array([0.0, 0.0, g * wc])
    wn, z = actuator_wn_rad_s, actuator_zeta
    den = np.polymul(rotor_den, [1.0, 2.0 * z * wn, wn * wn])
    return control.tf([-gearbox_ratio * dp_dtheta_w_per_rad / w0 * wc * wn * wn], den)


def _num_den(plant):
    return np.asarray(plant.num[0][0], dtype=float), np.asarray(plant.den[0][0], dtype=float)


def place_pi_pole_pair(plant, zeta: float, omega_n_rad_s: float) -> tuple[float, float]:
    """(K_P, K_I) that put a closed-loop pole pair of ``plant`` with PI K_P + K_I/s at ζ, ω_n exactly.

    Characteristic polynomial s·den(s) + (K_P s + K_I)·num(s); at s* = ω_n(−ζ + j√(1−ζ²)) it vanishes
    when K_P s* + K_I = −s* den(s*)/num(s*), one complex equation linear in the two real gains.
    Raises :class:`SimulationError` when the other poles are unstable or slower than the pair.
    """
    import control

    if not 0.0 < zeta < 1.0:
        raise ValueError(f"place_pi_pole_pair: zeta {zeta} must be in (0, 1) for a complex pair")
    num, den = _num_den(plant)
    s = omega_n_rad_s * complex(-zeta, math.sqrt(1.0 - zeta * zeta))
    x = -s * np.polyval(den, s) / np.polyval(num, s)
    kp = x.imag / s.imag
    ki = x.real - kp * s.real
    poles = control.feedback(control.tf([kp, ki], [1.0, 0.0]) * plant, 1).poles()
    others = [p for p in poles if abs(p - s) > 1e-6 * omega_n_rad_s and abs(p - s.conjugate()) > 1e-6 * omega_n_rad_s]
    if kp <= 0.0 or ki <= 0.0 or any(p.real >= -zeta * omega_n_rad_s for p in others):
        raise SimulationError(f"pole placement (zeta {zeta}, omega_n {omega_n_rad_s} rad/s): gains K_P {kp:.4g}, "
                              f"K_I {ki:.4g} leave other poles at {np.round(others, 3).tolist()}, not faster "
                              "than the placed pair")
    return float(kp), float(ki)


def closed_loop_speed_mode(plant, kp_s: float, ki: float, n_slow: int = 3) -> dict:
    """Rotor-speed mode of ``plant`` with PI (K_P, K_I): ζ and ω_n (rad/s) of the closed loop.

    The mode is taken among the ``n_slow`` slowest closed-loop poles (rotor, speed filter and PI
    integrator; the actuator's are an order of magnitude faster): their complex pair, or, when all are
    real (over-damped), the second-order equivalent of the two slowest, ω_n = √(p₁p₂), ζ = −(p₁+p₂)/(2ω_n).
    Also the remaining slow real pole (rad/s, negative) and whether the whole loop is stable.
    """
    import control

    poles = control.feedback(control.tf([kp_s, ki], [1.0, 0.0]) * plant, 1).poles()
    slow = sorted(poles, key=abs)[:n_slow]
    cplx = [p for p in slow if p.imag > 1e-9]
    real = sorted((p.real for p in slow if abs(p.imag) <= 1e-9), key=abs)
    out = {"stable": bool(np.all(poles.real < 0.0))}
    if cplx:
        p = cplx[0]
        out.update(omega_n_rad_s=float(abs(p)), zeta=float(-p.real / abs(p)))
    else:
        p1, p2 = real[0], real[1]
        wn = math.sqrt(p1 * p2) if p1 * p2 > 0 else float("nan")
        out.update(omega_n_rad_s=wn, zeta=-(p1 + p2) / (2.0 * wn))
        real = real[2:]
    out["other_real_pole_rad_s"] = float(real[0]) if real else float("nan")
    return out


def ziegler_nichols_gains(plant) -> tuple[float, float, float, float]:
    """Classic Ziegler–Nichols PI from the gain margin of the P loop: (K_P, K_I, K_u, T_u)."""
    import control

    gm, _pm, wcg, _wcp = control.margin(plant)
    if not math.isfinite(gm) or not math.isfinite(wcg) or wcg <= 0:
        raise SimulationError("Ziegler–Nichols: the proportional speed loop has no finite ultimate gain")
    ku, tu = float(gm), 2.0 * math.pi / float(wcg)
    kp = 0.45 * ku
    return kp, kp / (tu / 1.2), ku, tu


def operating_point_plant(params, point: OperatingPoint, frozen: bool = False):
    """:func:`speed_loop_plant` of the turbine file at ``point`` (equilibrium- or frozen-wake sensitivities)."""
    n = params["drivetrain.gearbox_ratio"]
    j = params["drivetrain.rotor_inertia_kg_m2"] + n * n * params["drivetrain.generator_inertia_kg_m2"]
    dp = point.dp_dtheta_frozen_w_per_rad if frozen else point.dp_dtheta_w_per_rad
    dq = point.dq_domega_frozen_nms if frozen else point.dq_domega_nms
    return speed_loop_plant(j, params["controller.pitch.ref_gen_speed_rad_s"] / n, n, dp, dq,
                            params["controller.torque.rated_power_mech_w"],
                            params["controller.speed_filter_corner_hz"],
                            2 * math.pi * params["pitch_actuator.natural_frequency_hz"],
                            params["pitch_actuator.damping_ratio"])


def design_operating_points(params, aero_power_w: AeroPower, winds_m_s=None, rotor=None) -> list[OperatingPoint]:
    """Region-3 operating points of the turbine file (default winds: :func:`region3_winds`)."""
    n = params["drivetrain.gearbox_ratio"]
    w0 = params["controller.pitch.ref_gen_speed_rad_s"] / n
    p_rated = params["controller.torque.rated_power_mech_w"]
    winds = region3_winds(aero_power_w, w0, p_rated) if winds_m_s is None else winds_m_s
    pts = region3_operating_points(aero_power_w, winds, w0, p_rated, rotor=rotor)
    if len(pts) < 3:
        raise SimulationError("pitch gain design: fewer than 3 region-3 operating points found")
    return pts


def _equivalent_kk_deg(table: GainTable) -> float:
    """θ_K (deg) of the DISCON schedule K_P0/(1 + θ/θ_K) closest (relative least squares) to the table's K_P."""
    th, kp = np.asarray(table.pitch_rad), np.asarray(table.kp_s)
    b, a = np.polyfit(th, 1.0 / kp, 1, w=kp)   # 1/K_P = (1 + θ/θ_K)/K_P0
    return math.degrees(a / b) if b > 0 else float("inf")


def design_pitch_gains(params, aero_power_w: AeroPower | None, design: str | None = None,
                       winds_m_s=None, rotor=None) -> PitchGains:
    """Gains for ``design`` ('nrel', 'pole_placement', 'ziegler_nichols'; default: the file's choice).

    ``aero_power_w(V, Ω, θ)`` is the rotor model the loop runs with (the runner's aero table);
    ``rotor`` (optional BEM) adds the frozen-wake sensitivities and the [J09]-form schedule fit to
    ``details``.
    """
    c = params.section("controller.pitch")
    design = design or c["gain_design"]
    if design == "nrel":
        return PitchGains(c["kp_s"], c["ki"], c["gain_schedule_kk_deg"], "nrel")
    if aero_power_w is None:
        raise ValueError(f"pitch gain design {design!r} needs the rotor model")
    pts = design_operating_points(params, aero_power_w, winds_m_s, rotor)
    details = {"points": [{"wind_m_s": p.wind_m_s, "pitch_deg": math.degrees(p.pitch_rad),
                           "dp_dtheta_w_per_rad": p.dp_dtheta_w_per_rad, "dq_domega_nms": p.dq_domega_nms,
                           "dp_dtheta_frozen_w_per_rad": p.dp_dtheta_frozen_w_per_rad,
                           "dq_domega_frozen_nms": p.dq_domega_frozen_nms} for p in pts]}
    if rotor is not None:
        dp0, kk = fit_gain_schedule(pts, frozen=True)
        details.update(dp_dtheta0_frozen_w_per_rad=dp0, kk_frozen_deg=math.degrees(kk))
    kp, ki = [], []
    for p in pts:
        plant = operating_point_plant(params, p)
        if design == "pole_placement":
            g = place_pi_pole_pair(plant, c["design_zeta"], c["design_omega_n_rad_s"])
        elif design == "ziegler_nichols":
            g = ziegler_nichols_gains(plant)[:2]
        else:
            raise ValueError(f"unknown pitch gain design {design!r}")
        kp.append(g[0])
        ki.append(g[1])
    table = GainTable(tuple(p.pitch_rad for p in pts), tuple(kp), tuple(ki))
    return PitchGains(kp[0], ki[0], _equivalent_kk_deg(table), design, details, table=table)
