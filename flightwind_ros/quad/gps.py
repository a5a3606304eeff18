"""GNSS receiver model: noisy position/velocity fixes delivered after a latency.

At every fix epoch t_k = k T (T = 1 / ``gps.rate_hz``) the receiver measures the true CG state at t_k and
delivers the fix at t_k + ``gps.latency_s``. Fixes carry local ENU (m) and WGS84 (deg, m) coordinates of the
configured origin, and the 1σ accuracies a receiver reports with them (``eph_m``, ``epv_m``, ``sacc_m_s``).

Errors, per ENU axis j:

* velocity: white, σ_vel = ``gps.velocity_noise_m_s`` (Doppler velocity, independent from fix to fix);
* position: a 1st-order Gauss–Markov process e_k+1 = φ_j e_k + √(1 − φ_j²) σ_j n_k with stationary σ_j
  (``gps.horizontal_noise_m`` east/north, ``gps.vertical_noise_m`` up), started from its stationary law.

A receiver's position comes out of the same tracking loops as its velocity, so the error cannot move faster
than the velocity error says: the fix-to-fix difference of the error, Var(e_k+1 − e_k) = 2 σ_j² (1 − φ_j),
must agree with (σ_vel T)². With ``gps.position_correlation_time_s`` = 0 (default) φ_j is derived so that it
does, exactly: φ_j = 1 − (σ_vel T)² / (2 σ_j²) (τ_j = −T / ln φ_j: 2000 s east/north and 4500 s up for 1 m,
1.5 m, 0.1 m/s at 10 Hz). A positive value sets τ for all axes, φ = e^(−T/τ); the vehicle schema rejects
one whose fix differences exceed twice the velocity noise. White position noise (the seed's 1 m at 10 Hz)
would jump 14 m/s RMS between fixes, which no receiver does and which EKF innovation gates reject.

:data:`RECEIVER_PROFILES` holds named sets of ``gps.*`` vehicle parameters: ``seed`` (the source document's
1 m / 0.5 s receiver) and ``ublox_m9n`` (a u-blox M9N-class receiver as PX4/ArduPilot users fly it: 110 ms
latency, PX4's ``EKF2_GPS_DELAY`` default; ArduPilot's ``GPS_DELAY_MS`` accepts up to 250 ms).
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np

from flightwind_ros.quad.geodesy import LocalFrame

#: Named receiver profiles: flat ``gps.*`` vehicle overrides (select one in a scenario's ``vehicle.overrides``).
#: ``ublox_m9n``: u-blox NEO-M9N data sheet (UBX-19014285): horizontal accuracy 1.5 m CEP (σ = CEP / 1.1774 ≈
#: 1.3 m per axis), velocity accuracy 0.05 m/s; vertical ≈ 2 × horizontal (GNSS geometry, VDOP ≈ 2 HDOP);
#: 10 Hz navigation rate; latency 0.11 s (PX4 EKF2_GPS_DELAY default 110 ms).
RECEIVER_PROFILES = {
    "seed": {"gps.rate_hz": 10.0, "gps.horizontal_noise_m": 1.0, "gps.vertical_noise_m": 1.5,
             "gps.velocity_noise_m_s": 0.1, "gps.position_correlation_time_s": 0.0, "gps.latency_s": 0.5},
    "ublox_m9n": {"gps.rate_hz": 10.0, "gps.horizontal_noise_m": 1.3, "gps.vertical_noise_m": 2.5,
                  "gps.velocity_noise_m_s": 0.05, "gps.position_correlation_time_s": 0.0, "gps.latency_s": 0.11},
}


def position_error_phi(sigma_m: float, velocity_noise_m_s: float, period_s: float, correlation_time_s: float) -> float:
    """Gauss–Markov coefficient φ of one axis (see the module docstring; ``correlation_time_s`` 0 = derived)."""
    if correlation_time_s > 0:
        return math.exp(-period_s / correlation_time_s)
    if sigma_m <= 0:
        return 0.0
    return max(0.0, 1.0 - (velocity_noise_m_s * period_s) ** 2 / (2.0 * sigma_m * sigma_m))


def fix_difference_rms_m_s(sigma_m: float, phi: float, period_s: float) -> float:
    """RMS of (e_k+1 − e_k) / T of a stationary Gauss–Markov error: σ √(2 (1 − φ)) / T (m/s)."""
    return sigma_m * math.sqrt(2.0 * (1.0 - phi)) / period_s


@dataclass
class GpsFix:
    """One fix: measurement epoch, delivery time (s), ENU position (m) / velocity (m/s), WGS84 position, and the
    receiver's reported 1σ accuracies: horizontal per axis ``eph_m``, vertical ``epv_m``, speed ``sacc_m_s``."""

    t_measured_s: float
    t_delivered_s: float
    position_enu_m: np.ndarray
    velocity_enu_m_s: np.ndarray
    lat_deg: float
    lon_deg: float
    alt_m: float
    eph_m: float = 0.0
    epv_m: float = 0.0
    sacc_m_s: float = 0.0


class Gps:
    """GNSS receiver (params: a Vehicle or its flat dict), seeded by ``rng``."""

    def __init__(self, params, rng: np.random.Generator | int = 0):
        P = getattr(params, "params", params)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.period_s = 1.0 / P["gps.rate_hz"]
        self.latency_s = float(P["gps.latency_s"])
        self.sigma_pos = np.array([P["gps.horizontal_noise_m"]] * 2 + [P["gps.vertical_noise_m"]], dtype=float)
        self.sigma_vel = float(P["gps.velocity_noise_m_s"])
        tc = float(P["gps.position_correlation_time_s"])
        #: per-axis Gauss–Markov coefficient of the position error (east, north, up)
        self.phi = np.array([position_error_phi(s, self.sigma_vel, self.period_s, tc) for s in self.sigma_pos])
        self._drive = np.sqrt(1.0 - self.phi ** 2) * self.sigma_pos
        self.frame = LocalFrame(P["gps.origin_lat_deg"], P["gps.origin_lon_deg"], P["gps.origin_alt_m"])
        self._err = self.rng.normal(0.0, 1.0, 3) * self.sigma_pos
        self._queue: collections.deque = collections.deque()

    @property
    def correlation_time_s(self) -> np.ndarray:
        """Per-axis correlation time τ = −T / ln φ of the position error (s; inf for a constant error)."""
        return np.array([math.inf if f >= 1.0 else 0.0 if f <= 0.0 else -self.period_s / math.log(f)
                         for f in self.phi])

    def measure(self, t_s: float, position_m, velocity_m_s) -> None:
        """Take a fix of the true state at epoch ``t_s``; it becomes available at ``t_s + latency``."""
        self._err = self.phi * self._err + self._drive * self.rng.standard_normal(3)
        p = np.asarray(position_m, dtype=float) + self._err
        v = np.asarray(velocity_m_s, dtype=float) + self.sigma_vel * self.rng.standard_normal(3)
        lat, lon, alt = self.frame.to_geodetic(p)
        # the receiver reports WGS84: its ENU position is what that fix converts back to (round-off from p), the
        # value every consumer reads, this runner's estimator and the graph's (NavSatFix) alike
        self._queue.append(GpsFix(t_s, t_s + self.latency_s, self.frame.to_enu(lat, lon, alt), v, lat, lon, alt,
                                  float(self.sigma_pos[0]), float(self.sigma_pos[2]), self.sigma_vel))

    def poll(self, t_s: float) -> list[GpsFix]:
        """Fixes whose delivery time is <= ``t_s`` (oldest first)."""
        out = []
        while self._queue and self._queue[0].t_delivered_s <= t_s + 1e-9:
            out.append(self._queue.popleft())
        return out
