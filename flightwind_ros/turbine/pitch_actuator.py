"""Blade pitch actuator: per blade a second-order servo with rate and position limits.

    θ' = sat(v, ±r_max),    v' = ω_n² (θ_cmd − θ) − 2 ζ ω_n v

with v held inside ±r_max (the rate limit of the hydraulic/electric drive; [J09 §7.2]: 8 °/s)
and θ held between the end stops (v zeroed against a stop). Small steps follow the linear
second-order response (overshoot exp(−πζ/sqrt(1−ζ²)), 4.6 % at ζ = 0.7); large steps ramp at the
rate limit. Default ω_n = 2π·5 Hz from the seed's inner-loop bandwidth requirement (≥ 5 Hz).

A blade can be faulted (:meth:`PitchActuator.set_blade_fault`, from
:mod:`flightwind_ros.turbine.mechanical_faults`): stuck, running away at a fixed rate, or slow (its own
bandwidth and rate limit).

Angles in rad inside; the parameter file gives degrees. Integrated with RK4 in sub-steps of
at most 0.2/ω_n so the servo stays accurate at the controller's 10 ms step.

[J09] Jonkman et al., NREL/TP-500-38060, 2009.
"""
from __future__ import annotations

import math
from typing import Sequence


class PitchActuator:
    """``n_blades`` independent second-order pitch servos with rate and position limits (rad, rad/s)."""

    def __init__(self, natural_frequency_hz: float, damping_ratio: float, rate_limit_deg_s: float,
                 min_deg: float, max_deg: float, n_blades: int = 3):
        self.wn = 2.0 * math.pi * natural_frequency_hz
        self.zeta = damping_ratio
        self.rate_max = math.radians(rate_limit_deg_s)
        self.lo = math.radians(min_deg)
        self.hi = math.radians(max_deg)
        self.n_blades = int(n_blades)
        self.theta = [self.lo] * self.n_blades
        self.rate = [0.0] * self.n_blades
        #: per blade: None (healthy) or a fault mode set by set_blade_fault
        self.blade_fault: list = [None] * self.n_blades

    @classmethod
    def from_params(cls, params) -> "PitchActuator":
        """Build from :class:`~flightwind_ros.turbine.turbine_params.TurbineParams` (``pitch_actuator.*``)."""
        return cls(**params.section("pitch_actuator"))

    def reset(self, pitch_rad: float | Sequence[float]) -> None:
        """Set every blade (or each blade) to a pitch at rest."""
        p = [pitch_rad] * self.n_blades if isinstance(pitch_rad, (int, float)) else list(pitch_rad)
        self.theta = [min(max(x, self.lo), self.hi) for x in p]
        self.rate = [0.0] * self.n_blades

    @property
    def mean_pitch_rad(self) -> float:
        """Collective (mean) blade pitch, rad."""
        return sum(self.theta) / self.n_blades

    def set_blade_fault(self, blade: int, mode: tuple | None) -> None:
        """Fault mode of blade ``blade`` (0-based) from the next step: None (healthy), ``("stuck",)`` (holds
        its angle), ``("runaway", rate_rad_s)`` (moves at that signed rate to a stop, ignoring its command),
        ``("slow", omega_n_rad_s, rate_limit_rad_s)`` (the servo with that bandwidth and rate limit)."""
        self.blade_fault[blade] = mode

    def _one(self, th: float, v: float, u: float, dt: float, nsub: int, wn: float | None = None,
             rate_max: float | None = None):
        wn = self.wn if wn is None else wn
        wn2, c, r = wn * wn, 2.0 * self.zeta * wn, self.rate_max if rate_max is None else rate_max

        def f(th, v):
            dth = r if v > r else (-r if v < -r else v)
            dv = wn2 * (u - th) - c * v
            if (v >= r and dv > 0.0) or (v <= -r and dv < 0.0):
                dv = 0.0  # rate-saturated drive: no wind-up of the velocity state
            return dth, dv

        h = dt / nsub
        h2, h6 = 0.5 * h, h / 6.0
        for _ in range(nsub):
            a1, b1 = f(th, v)
            a2, b2 = f(th + h2 * a1, v + h2 * b1)
            a3, b3 = f(th + h2 * a2, v + h2 * b2)
            a4, b4 = f(th + h * a3, v + h * b3)
            th = th + h6 * (a1 + 2.0 * (a2 + a3) + a4)
            v = v + h6 * (b1 + 2.0 * (b2 + b3) + b4)
            if v > r:
                v = r
            elif v < -r:
                v = -r
            if th >= self.hi:
                th = self.hi
                if v > 0.0:
                    v = 0.0
            elif th <= self.lo:
                th = self.lo
                if v < 0.0:
                    v = 0.0
        return th, v

    def step(self, dt_s: float, command_rad: float | Sequence[float]) -> list:
        """Advance ``dt_s`` towards the command (collective float or one per blade); returns the pitches."""
        nsub = max(1, int(math.ceil(self.wn * dt_s / 0.2)))
        cmds = [command_rad] * self.n_blades if isinstance(command_rad, (int, float)) else command_rad
        for i in range(self.n_blades):
            mode = self.blade_fault[i]
            if mode is None:
                self.theta[i], self.rate[i] = self._one(self.theta[i], self.rate[i], cmds[i], dt_s, nsub)
            elif mode[0] == "stuck":
                self.rate[i] = 0.0
            elif mode[0] == "runaway":
                th = min(max(self.theta[i] + mode[1] * dt_s, self.lo), self.hi)
                self.rate[i] = (th - self.theta[i]) / dt_s
                self.theta[i] = th
            else:   # slow: the degraded servo (its own sub-steps for its bandwidth)
                ns = max(1, int(math.ceil(mode[1] * dt_s / 0.2)))
                self.theta[i], self.rate[i] = self._one(self.theta[i], self.rate[i], cmds[i], dt_s, ns,
                                                        mode[1], mode[2])
        return self.theta
