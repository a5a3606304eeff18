"""IEC 61400-1 extreme operating gust (EOG) at hub height.

IEC 61400-1 ed. 3 (2005) §6.3.2.2, with σ₁ of the normal turbulence model (§6.3.1.3)::

    V_gust = min( 1.35 (V_e1 − V_hub),  3.3 σ₁ / (1 + 0.1 D/Λ₁) )
    V(t)   = V_hub − 0.37 V_gust sin(3πt/T) (1 − cos(2πt/T))     for 0 ≤ t ≤ T,  T = 10.5 s
    V(t)   = V_hub                                                otherwise

with V_e1 = 0.8 V_e50, V_e50 = 1.4 V_ref (at hub height), σ₁ = I_ref (0.75 V_hub + 5.6 m/s),
Λ₁ = 0.7 z_hub (z_hub ≤ 60 m) or 42 m. The gust first dips by 0.37·V_gust·(…) then peaks at
t = T/2 at V_hub + 0.74 V_gust.
"""
from __future__ import annotations

import math

from flightwind_ros.core.params import ConfigError
from flightwind_ros.wind.deterministic import HubWind
from flightwind_ros.wind.kaimal import IEC_REFERENCE_SPEED, longitudinal_scale_m, ntm_sigma

EOG_PERIOD_S = 10.5


def eog_gust_amplitude(v_hub_m_s: float, turbine_class: str, turbulence_class: str, rotor_diameter_m: float,
                       hub_height_m: float) -> float:
    """V_gust of the EOG (m/s), IEC 61400-1 ed. 3 eq. (17)."""
    if turbine_class not in IEC_REFERENCE_SPEED:
        raise ConfigError("wind.turbine_class", turbine_class, f"one of {sorted(IEC_REFERENCE_SPEED)}")
    v_e1 = 0.8 * 1.4 * IEC_REFERENCE_SPEED[turbine_class]
    lam1 = longitudinal_scale_m(hub_height_m) / 8.1
    sigma1 = ntm_sigma(v_hub_m_s, turbulence_class)
    return min(1.35 * (v_e1 - v_hub_m_s), 3.3 * sigma1 / (1.0 + 0.1 * rotor_diameter_m / lam1))


class ExtremeOperatingGust(HubWind):
    """EOG starting at ``t_start_s`` on top of a steady ``v_hub_m_s``."""

    def __init__(self, v_hub_m_s: float, t_start_s: float = 0.0, turbine_class: str = "I",
                 turbulence_class: str = "B", rotor_diameter_m: float = 126.0, hub_height_m: float = 90.0,
                 period_s: float = EOG_PERIOD_S, v_gust_m_s: float | None = None):
        if not v_hub_m_s > 0:
            raise ConfigError("wind.speed_m_s", v_hub_m_s, "expected a hub wind speed > 0 m/s")
        self.v_hub = float(v_hub_m_s)
        self.t0 = float(t_start_s)
        self.period = float(period_s)
        self.v_gust = float(v_gust_m_s) if v_gust_m_s is not None else eog_gust_amplitude(
            v_hub_m_s, turbine_class, turbulence_class, rotor_diameter_m, hub_height_m)

    def speed(self, t_s: float) -> float:
        tau = t_s - self.t0
        if tau < 0.0 or tau > self.period:
            return self.v_hub
        T = self.period
        return self.v_hub - 0.37 * self.v_gust * math.sin(3.0 * math.pi * tau / T) * (1.0 - math.cos(2.0 * math.pi * tau / T))

    def mean_speed(self) -> float:
        return self.v_hub
