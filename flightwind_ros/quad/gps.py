"""GNSS receiver model: noisy position/velocity fixes delivered after a latency.

At every fix epoch t_k = k / gps.rate_hz the receiver measures the true CG state at t_k
(position error: white, or 1st-order Gauss–Markov with ``gps.position_correlation_time_s``;
velocity error white) and delivers the fix at t_k + ``gps.latency_s``. Fixes carry both
local ENU (m) and WGS84 (deg, m) coordinates of the configured origin.
"""
from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np

from flightwind_ros.quad.geodesy import LocalFrame


@dataclass
class GpsFix:
    """One fix: measurement epoch, delivery time, ENU position/velocity and WGS84 position."""

    t_measured_s: float
    t_delivered_s: float
    position_enu_m: np.ndarray
    velocity_enu_m_s: np.ndarray
    lat_deg: float
    lon_deg: float
    alt_m: float


class Gps:
    """GNSS receiver (params: a Vehicle or its flat dict), seeded by ``rng``."""

    def __init__(self, params, rng: np.random.Generator | int = 0):
        P = getattr(params, "params", params)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.period_s = 1.0 / P["gps.rate_hz"]
        self.latency_s = float(P["gps.latency_s"])
        self.sigma_pos = np.array([P["gps.horizontal_noise_m"]] * 2 + [P["gps.vertical_noise_m"]])
        self.sigma_vel = float(P["gps.velocity_noise_m_s"])
        tc = float(P["gps.position_correlation_time_s"])
        self.phi = math.exp(-self.period_s / tc) if tc > 0 else 0.0
        self.frame = LocalFrame(P["gps.origin_lat_deg"], P["gps.origin_lon_deg"], P["gps.origin_alt_m"])
        self._err = self.rng.normal(0.0, 1.0, 3) * self.sigma_pos
        self._queue: collections.deque = collections.deque()

    def measure(self, t_s: float, position_m, velocity_m_s) -> None:
        """Take a fix of the true state at epoch ``t_s``; it becomes available at ``t_s + latency``."""
        self._err = self.phi * self._err + math.sqrt(1 - self.phi ** 2) * self.sigma_pos * self.rng.standard_normal(3)
        p = np.asarray(position_m, dtype=float) + self._err
        v = np.asarray(velocity_m_s, dtype=float) + self.sigma_vel * self.rng.standard_normal(3)
        lat, lon, alt = self.frame.to_geodetic(p)
        self._queue.append(GpsFix(t_s, t_s + self.latency_s, p, v, lat, lon, alt))

    def poll(self, t_s: float) -> list[GpsFix]:
        """Fixes whose delivery time is <= ``t_s`` (oldest first)."""
        out = []
        while self._queue and self._queue[0].t_delivered_s <= t_s + 1e-9:
            out.append(self._queue.popleft())
        return out
