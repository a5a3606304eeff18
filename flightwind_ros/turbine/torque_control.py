"""Generator-torque control: regions 1, 1½, 2, 2½ and 3 with torque rate limit.

The law of the NREL 5-MW baseline controller [J09 §7.1, DISCON source in Appendix A], on the
filtered generator (HSS) speed ω (rad/s):

* region 1   (ω ≤ ω_cut-in):                  T = 0
* region 1½  (ω_cut-in < ω < ω_rgn2):          linear ramp to the region-2 curve
* region 2   (ω_rgn2 ≤ ω < ω_trans):           T = k·ω²   (k = 2.332287 N·m/(rad/s)²)
* region 2½  (ω_trans ≤ ω < ω_rated):          induction-machine-like line through the synchronous
  speed ω_sync = ω_rated/(1 + slip) and the rated point (P_rated/ω_rated at ω_rated)
* region 3   (ω ≥ ω_rated or previous pitch command ≥ 1°): T = P_rated,mech/ω (constant power)

then saturated at T_max and rate-limited (15,000 N·m/s). ω_trans is where the k·ω² curve meets
the 2½ line (the smaller root of k ω² = slope·(ω − ω_sync)).

``mode='mppt_table'`` replaces region 2 with optimal-speed tracking: a table of the rotor speed
that maximises the BEM aerodynamic power at each wind speed (computed with
``scipy.optimize.minimize_scalar`` by :func:`optimal_speed_table`) gives a speed reference from
the filtered anemometer wind; the torque is the table's optimal aerodynamic torque as
feed-forward plus a PI on the speed error (the seed's "最优转速查表法").

[J09] Jonkman et al., NREL/TP-500-38060, 2009.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from flightwind_ros.core.filters import RateLimiter


@dataclass
class OptimalSpeedTable:
    """Optimal rotor operating points per wind speed (LSS quantities)."""

    wind_m_s: np.ndarray
    omega_rotor_rad_s: np.ndarray
    torque_aero_nm: np.ndarray
    cp: np.ndarray
    tsr: np.ndarray

    def lookup(self, wind_m_s: float) -> tuple[float, float]:
        """(optimal rotor speed rad/s, aerodynamic torque N·m) at ``wind_m_s`` (clamped to the table)."""
        w = float(np.interp(wind_m_s, self.wind_m_s, self.omega_rotor_rad_s))
        q = float(np.interp(wind_m_s, self.wind_m_s, self.torque_aero_nm))
        return w, q


def optimal_speed_table(aero_power_w: Callable[[float, float, float], float], wind_m_s,
                        omega_min_rad_s: float, omega_max_rad_s: float, rotor_radius_m: float,
                        air_density: float = 1.225, pitch_rad: float = 0.0) -> OptimalSpeedTable:
    """Maximise the aerodynamic power over rotor speed at each wind speed (bounded Brent search).

    ``aero_power_w(wind, omega_rotor, pitch)`` is the rotor model (e.g. the BEM). The optimum is
    searched inside [``omega_min``, ``omega_max``]; where it sits on a bound the bound is kept.
    """
    from scipy.optimize import minimize_scalar

    winds = np.asarray(wind_m_s, dtype=float)
    om, q, cp, tsr = [], [], [], []
    area = math.pi * rotor_radius_m ** 2
    for v in winds:
        res = minimize_scalar(lambda w: -aero_power_w(float(v), float(w), pitch_rad),
                              bounds=(omega_min_rad_s, omega_max_rad_s), method="bounded",
                              options={"xatol": 1e-4})
        w = float(res.x)
        p = aero_power_w(float(v), w, pitch_rad)
        om.append(w)
        q.append(p / w)
        cp.append(p / (0.5 * air_density * area * v ** 3))
        tsr.append(w * rotor_radius_m / v)
    return OptimalSpeedTable(winds, np.array(om), np.array(q), np.array(cp), np.array(tsr))


class GeneratorTorqueController:
    """Generator torque command on the HSS (N·m) from the filtered generator speed.

    Parameters are the ``controller.torque.*`` entries of the turbine file (see
    :mod:`~flightwind_ros.turbine.turbine_params`); ``gearbox_ratio`` and an
    :class:`OptimalSpeedTable` are needed for ``mode='mppt_table'``.
    """

    def __init__(self, dt_s: float, mode: str, cut_in_gen_speed_rad_s: float, rgn2_start_gen_speed_rad_s: float,
                 rated_gen_speed_rad_s: float, rgn2_k_nm_per_rad2_s2: float, slip_percent: float,
                 rated_power_mech_w: float, max_torque_nm: float, max_rate_nm_s: float, rgn3_min_pitch_deg: float,
                 mppt_speed_kp_nms: float = 0.0, mppt_speed_ki_nm: float = 0.0, mppt_wind_filter_tau_s: float = 5.0,
                 gearbox_ratio: float = 97.0, mppt_table: OptimalSpeedTable | None = None):
        if mode not in ("k_omega2", "mppt_table"):
            raise ValueError(f"unknown torque mode {mode!r}")
        if mode == "mppt_table" and mppt_table is None:
            raise ValueError("mode 'mppt_table' needs an OptimalSpeedTable (see optimal_speed_table)")
        self.dt_s = dt_s
        self.mode = mode
        self.w_cut_in = cut_in_gen_speed_rad_s
        self.w_rgn2 = rgn2_start_gen_speed_rad_s
        self.w_rated = rated_gen_speed_rad_s
        self.k = rgn2_k_nm_per_rad2_s2
        self.p_rated = rated_power_mech_w
        self.t_max = max_torque_nm
        self.rgn3_pitch = math.radians(rgn3_min_pitch_deg)
        self.w_sync = rated_gen_speed_rad_s / (1.0 + 0.01 * slip_percent)
        self.slope15 = self.k * self.w_rgn2 ** 2 / (self.w_rgn2 - self.w_cut_in)
        self.slope25 = (self.p_rated / self.w_rated) / (self.w_rated - self.w_sync)
        disc = self.slope25 * (self.slope25 - 4.0 * self.k * self.w_sync)
        self.w_trans = (self.slope25 - math.sqrt(disc)) / (2.0 * self.k) if disc >= 0 else self.w_sync
        self.rate = RateLimiter(dt_s, max_rate_nm_s)
        self.n_gear = gearbox_ratio
        self.table = mppt_table
        self.kp_mppt, self.ki_mppt = mppt_speed_kp_nms, mppt_speed_ki_nm
        self.alpha_wind = math.exp(-dt_s / mppt_wind_filter_tau_s)
        self.wind_f = None
        self.i_mppt = 0.0
        self.region = 1.0
        self.torque_nm = 0.0

    @classmethod
    def from_params(cls, params, mppt_table: OptimalSpeedTable | None = None) -> "GeneratorTorqueController":
        """Build from :class:`~flightwind_ros.turbine.turbine_params.TurbineParams`."""
        return cls(dt_s=params["controller.dt_s"], gearbox_ratio=params["drivetrain.gearbox_ratio"],
                   mppt_table=mppt_table, **params.section("controller.torque"))

    def reset(self, torque_nm: float, wind_m_s: float | None = None) -> None:
        """Start from a torque command (bumpless start at an operating point)."""
        self.rate.reset(torque_nm)
        self.torque_nm = torque_nm
        self.wind_f = wind_m_s
        self.i_mppt = 0.0

    def set_constants(self, rgn2_k_nm_per_rad2_s2: float | None = None, max_rate_nm_s: float | None = None,
                      mppt_speed_kp_nms: float | None = None, mppt_speed_ki_nm: float | None = None) -> None:
        """Live tuning at a sample boundary: the region-2 (MPPT) gain k (N·m/(rad/s)², HSS), the torque
        rate limit (N·m/s), the MPPT-table speed PI (N·m·s, N·m); None keeps a value. The curve's derived
        points (the region-1½ slope, ω_trans where k·ω² meets the 2½ line) are recomputed; the rate
        limiter and the MPPT integrator keep their state."""
        if rgn2_k_nm_per_rad2_s2 is not None:
            self.k = rgn2_k_nm_per_rad2_s2
            self.slope15 = self.k * self.w_rgn2 ** 2 / (self.w_rgn2 - self.w_cut_in)
            disc = self.slope25 * (self.slope25 - 4.0 * self.k * self.w_sync)
            self.w_trans = (self.slope25 - math.sqrt(disc)) / (2.0 * self.k) if disc >= 0 else self.w_sync
        if max_rate_nm_s is not None:
            self.rate.max_delta = max_rate_nm_s * self.dt_s
        if mppt_speed_kp_nms is not None:
            self.kp_mppt = mppt_speed_kp_nms
        if mppt_speed_ki_nm is not None:
            self.ki_mppt = mppt_speed_ki_nm

    def steady_torque(self, gen_speed_rad_s: float, pitch_rad: float = 0.0) -> float:
        """The k·ω² law (regions 1–3) without rate limit: the static torque–speed curve (N·m)."""
        w = gen_speed_rad_s
        if w >= self.w_rated or pitch_rad >= self.rgn3_pitch:
            self.region = 3.0
            t = self.p_rated / max(w, 1e-6)
        elif w <= self.w_cut_in:
            self.region = 1.0
            t = 0.0
        elif w < self.w_rgn2:
            self.region = 1.5
            t = self.slope15 * (w - self.w_cut_in)
        elif w < self.w_trans:
            self.region = 2.0
            t = self.k * w * w
        else:
            self.region = 2.5
            t = self.slope25 * (w - self.w_sync)
        return min(t, self.t_max)

    def _mppt_torque(self, w: float, pitch_rad: float, wind_m_s: float) -> float:
        t_static = self.steady_torque(w, pitch_rad)
        if self.region in (1.0, 3.0):
            return t_static
        if self.wind_f is None:
            self.wind_f = wind_m_s
        self.wind_f = self.alpha_wind * self.wind_f + (1.0 - self.alpha_wind) * wind_m_s
        w_opt_r, q_opt = self.table.lookup(self.wind_f)
        w_ref = min(max(w_opt_r * self.n_gear, self.w_rgn2), self.w_trans)
        err = w - w_ref
        ff = q_opt / self.n_gear
        t = ff + self.kp_mppt * err + self.ki_mppt * self.i_mppt
        if 0.0 < t < self.t_max or (t <= 0.0 < err) or (t >= self.t_max > 0 > err):
            self.i_mppt += err * self.dt_s  # clamp anti-windup
        if self.region == 1.5:
            t = min(t, self.slope15 * (w - self.w_cut_in))
        elif self.region == 2.5:
            t = max(t, self.slope25 * (w - self.w_sync))
        else:
            self.region = 2.0
        return min(max(t, 0.0), self.t_max)

    def step(self, gen_speed_filtered_rad_s: float, pitch_command_rad: float = 0.0,
             wind_m_s: float | None = None) -> float:
        """One controller sample; returns the rate-limited generator torque command (HSS, N·m).

        ``pitch_command_rad`` is the previous pitch command (DISCON uses it to force region 3);
        ``wind_m_s`` (anemometer) is needed in ``mppt_table`` mode.
        """
        if self.mode == "mppt_table":
            if wind_m_s is None:
                raise ValueError("mppt_table torque mode needs the measured wind speed")
            t = self._mppt_torque(gen_speed_filtered_rad_s, pitch_command_rad, wind_m_s)
        else:
            t = self.steady_torque(gen_speed_filtered_rad_s, pitch_command_rad)
        self.torque_nm = self.rate.step(t)
        return self.torque_nm
