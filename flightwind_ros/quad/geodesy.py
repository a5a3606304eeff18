"""WGS84 geodetic <-> ECEF <-> local ENU conversions (NIMA TR8350.2 constants).

Standard formulas: geodetic -> ECEF with the prime-vertical radius N(φ) = a / √(1 − e² sin²φ);
ECEF -> geodetic by Bowring's iteration (converges to < 1e-12 rad in 3–4 passes for
terrestrial heights); ENU is the tangent frame at the origin (x east, y north, z up).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

WGS84_A = 6378137.0                  # semi-major axis, m
WGS84_F = 1.0 / 298.257223563        # flattening
WGS84_B = WGS84_A * (1.0 - WGS84_F)  # semi-minor axis, m
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)  # first eccentricity squared
WGS84_EP2 = WGS84_E2 / (1.0 - WGS84_E2)


def geodetic_to_ecef(lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
    """ECEF position (m) of a WGS84 latitude, longitude (deg) and ellipsoidal height (m)."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    s, c = math.sin(lat), math.cos(lat)
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * s * s)
    return np.array([(n + alt_m) * c * math.cos(lon), (n + alt_m) * c * math.sin(lon),
                     (n * (1.0 - WGS84_E2) + alt_m) * s])


def ecef_to_geodetic(xyz: Sequence[float]) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_m) of an ECEF position (Bowring's method, iterated)."""
    x, y, z = (float(v) for v in xyz)
    lon = math.atan2(y, x)
    p = math.hypot(x, y)
    if p < 1e-9:  # on the polar axis
        return (90.0 if z >= 0 else -90.0), math.degrees(lon), abs(z) - WGS84_B
    beta = math.atan2(z, (1.0 - WGS84_F) * p)
    lat = 0.0
    for _ in range(10):
        sb, cb = math.sin(beta), math.cos(beta)
        lat_new = math.atan2(z + WGS84_EP2 * WGS84_B * sb ** 3, p - WGS84_E2 * WGS84_A * cb ** 3)
        beta_new = math.atan2((1.0 - WGS84_F) * math.sin(lat_new), math.cos(lat_new))
        done = abs(lat_new - lat) < 1e-14
        lat, beta = lat_new, beta_new
        if done:
            break
    s = math.sin(lat)
    n = WGS84_A / math.sqrt(1.0 - WGS84_E2 * s * s)
    if abs(math.cos(lat)) > 1e-6:
        alt = p / math.cos(lat) - n
    else:
        alt = z / s - n * (1.0 - WGS84_E2)
    return math.degrees(lat), math.degrees(lon), alt


def _enu_matrix(lat_deg: float, lon_deg: float) -> np.ndarray:
    """Rows: east, north, up unit vectors in ECEF at the given point."""
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])


class LocalFrame:
    """Local ENU tangent frame at a WGS84 origin (lat_deg, lon_deg, alt_m)."""

    def __init__(self, lat_deg: float, lon_deg: float, alt_m: float):
        self.origin = (float(lat_deg), float(lon_deg), float(alt_m))
        self._o = geodetic_to_ecef(*self.origin)
        self._R = _enu_matrix(lat_deg, lon_deg)

    def to_geodetic(self, enu_m: Sequence[float]) -> tuple[float, float, float]:
        """WGS84 (lat_deg, lon_deg, alt_m) of a local ENU position."""
        return ecef_to_geodetic(self._o + self._R.T @ np.asarray(enu_m, dtype=float))

    def to_enu(self, lat_deg: float, lon_deg: float, alt_m: float) -> np.ndarray:
        """Local ENU position (m) of a WGS84 point."""
        return self._R @ (geodetic_to_ecef(lat_deg, lon_deg, alt_m) - self._o)

    def meridian_radius_m(self) -> float:
        """Radius of curvature in the meridian at the origin, M = a(1−e²)/(1−e² sin²φ)^1.5."""
        s = math.sin(math.radians(self.origin[0]))
        return WGS84_A * (1 - WGS84_E2) / (1 - WGS84_E2 * s * s) ** 1.5

    def prime_vertical_radius_m(self) -> float:
        """Prime-vertical radius N = a/√(1−e² sin²φ) at the origin."""
        s = math.sin(math.radians(self.origin[0]))
        return WGS84_A / math.sqrt(1 - WGS84_E2 * s * s)
