"""Dryden turbulence, MIL-F-8785C low-altitude model (h < 1000 ft).

Spectra (one-sided, temporal frequency ω in rad/s, Taylor's frozen turbulence at speed V)::

    Φ_u(ω) = σ_u² · 2L_u/(πV) · 1 / (1 + (L_u ω/V)²)
    Φ_v(ω) = σ_v² · L_v/(πV) · (1 + 3(L_v ω/V)²) / (1 + (L_v ω/V)²)²      (Φ_w likewise with L_w, σ_w)

with ∫₀^∞ Φ dω = σ². Shaping filters driven by unit white noise (MIL-HDBK-1797)::

    H_u(s) = σ_u √(2L_u/(πV)) / (1 + (L_u/V) s)
    H_v(s) = σ_v √(L_v/(πV)) (1 + √3 (L_v/V) s) / (1 + (L_v/V) s)²

Low-altitude scales and intensities (h in ft, clamped to 10..1000 ft)::

    L_w = h,   L_u = L_v = h / (0.177 + 0.000823 h)^1.2
    σ_w = 0.1 W20,   σ_u = σ_v = σ_w / (0.177 + 0.000823 h)^0.4

W20 is the mean wind speed at 20 ft (6.1 m): 15 kt light, 30 kt moderate, 45 kt severe.

Discretisation: each filter is put in state space and sampled *exactly* for its sample
time (``A_d = e^{A dt}``, process-noise covariance by Van Loan's method), so the sampled
sequence has the continuous process's covariance at any dt — no dependence of the
variance on the step, unlike scaling white noise by 1/√dt into a forward-Euler filter.
The turbulence frame: u along the mean wind (horizontal), v horizontal to its left, w up.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from scipy.linalg import expm
from scipy.signal import lfilter, ss2tf

from flightwind_ros.wind.steady import WindModel

FT = 0.3048
KNOT = 0.514444
W20_LIGHT_M_S = 15 * KNOT
W20_MODERATE_M_S = 30 * KNOT
W20_SEVERE_M_S = 45 * KNOT
H_MIN_M = 10 * FT
H_MAX_M = 1000 * FT


def low_altitude_scales_m(altitude_m: float) -> tuple[float, float, float]:
    """Turbulence scale lengths (L_u, L_v, L_w) in m at ``altitude_m`` (clamped to 10..1000 ft)."""
    h = min(max(altitude_m, H_MIN_M), H_MAX_M) / FT
    lu = h / (0.177 + 0.000823 * h) ** 1.2
    return lu * FT, lu * FT, h * FT


def low_altitude_sigmas(altitude_m: float, w20_m_s: float) -> tuple[float, float, float]:
    """Turbulence intensities (σ_u, σ_v, σ_w) in m/s at ``altitude_m`` for wind ``w20_m_s`` at 20 ft."""
    h = min(max(altitude_m, H_MIN_M), H_MAX_M) / FT
    sw = 0.1 * w20_m_s
    su = sw / (0.177 + 0.000823 * h) ** 0.4
    return su, su, sw


def dryden_psd(omega_rad_s, sigma: float, length_m: float, airspeed_m_s: float, component: str) -> np.ndarray:
    """One-sided Dryden PSD (m²/s² per rad/s) of ``component`` 'u' (longitudinal) or 'v'/'w' (transverse)."""
    x = length_m * np.asarray(omega_rad_s, dtype=float) / airspeed_m_s
    if component == "u":
        return sigma ** 2 * 2 * length_m / (math.pi * airspeed_m_s) / (1 + x * x)
    return sigma ** 2 * length_m / (math.pi * airspeed_m_s) * (1 + 3 * x * x) / (1 + x * x) ** 2


def shaping_filter(sigma: float, length_m: float, airspeed_m_s: float, component: str):
    """Continuous state space (A, B, C) of the Dryden filter for unit white noise (one-sided PSD 1 per rad/s)."""
    T = length_m / airspeed_m_s
    if component == "u":
        k = sigma * math.sqrt(2 * length_m / (math.pi * airspeed_m_s))
        return np.array([[-1 / T]]), np.array([[k / T]]), np.array([[1.0]])
    k = sigma * math.sqrt(length_m / (math.pi * airspeed_m_s))
    A = np.array([[0.0, 1.0], [-1 / T ** 2, -2 / T]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[k / T ** 2, k * math.sqrt(3) / T]])
    return A, B, C


def discretize(A: np.ndarray, B: np.ndarray, dt_s: float, intensity: float = math.pi):
    """Exact sampling of ẋ = A x + B n, E[n(t)n(τ)] = intensity·δ(t−τ): returns (A_d, Q_d) (Van Loan).

    Unit one-sided PSD per rad/s corresponds to a two-sided intensity of π.
    """
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = intensity * B @ B.T
    M[n:, n:] = A.T
    E = expm(M * dt_s)
    Ad = E[n:, n:].T
    Qd = Ad @ E[:n, n:]
    return Ad, 0.5 * (Qd + Qd.T)


class _Channel:
    """One exactly-sampled shaping filter; ``coeffs`` are its matrices as Python floats for stepping
    (a 1- or 2-state filter costs a few scalar operations; numpy calls on 2-vectors cost µs each)."""

    def __init__(self, sigma, length_m, airspeed_m_s, component, dt_s):
        A, B, C = shaping_filter(sigma, length_m, airspeed_m_s, component)
        self.Ad, self.Qd = discretize(A, B, dt_s)
        self.C = C
        self.n = A.shape[0]
        self.Ld = np.linalg.cholesky(self.Qd + 1e-300 * np.eye(self.n)) if self.n else None
        self.stationary_cov = _lyap_discrete(self.Ad, self.Qd)
        #: n = 1: (a, l, c); n = 2: (a00, a01, a10, a11, l00, l10, l11, c0, c1) — Ld is lower triangular
        if self.n == 1:
            self.coeffs = (float(self.Ad[0, 0]), float(self.Ld[0, 0]), float(C[0, 0]))
        else:
            a, l_ = self.Ad, self.Ld
            self.coeffs = (float(a[0, 0]), float(a[0, 1]), float(a[1, 0]), float(a[1, 1]),
                           float(l_[0, 0]), float(l_[1, 0]), float(l_[1, 1]), float(C[0, 0]), float(C[0, 1]))


def _lyap_discrete(Ad, Qd):
    from scipy.linalg import solve_discrete_lyapunov

    return solve_discrete_lyapunov(Ad, Qd)


class DrydenTurbulence:
    """Seeded Dryden gust generator (u, v, w in the turbulence frame, m/s).

    ``sample(dt_s, altitude_m, airspeed_m_s)`` advances by one sample of ``dt_s`` and returns
    the gust (3,). Filters are rebuilt (and cached) when altitude (0.25 m bins) or airspeed
    (0.05 m/s bins) change; the state starts from the stationary distribution.
    """

    def __init__(self, w20_m_s: float = W20_LIGHT_M_S, seed: int = 0, min_airspeed_m_s: float = 1.0):
        if not (w20_m_s >= 0 and math.isfinite(w20_m_s)):
            raise ValueError(f"w20_m_s must be >= 0, got {w20_m_s}")
        self.w20_m_s = float(w20_m_s)
        self.min_airspeed_m_s = float(min_airspeed_m_s)
        self._cache: dict = {}
        self.reset(seed)

    _BLOCK = 4096   # normals drawn per refill of the noise buffer

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)
        self._x = None        # filter states as Python floats: [x_u, x_v0, x_v1, x_w0, x_w1]
        self._z: list = []    # buffered unit normals, consumed in the order single draws would give
        self._zi = 0
        self._key = None
        self._ch = None

    def _normals(self, n: int) -> list:
        """The next ``n`` unit normals of the seeded stream (drawn in blocks: the same numbers, in the same
        order, as ``n`` single draws from ``rng``)."""
        z, i = self._z, self._zi
        if i + n > len(z):
            z = z[i:] + self.rng.standard_normal(max(self._BLOCK, n)).tolist()
            i = 0
            self._z = z
        self._zi = i + n
        return z[i:i + n]

    def sigmas(self, altitude_m: float) -> tuple[float, float, float]:
        return low_altitude_sigmas(altitude_m, self.w20_m_s)

    def scales_m(self, altitude_m: float) -> tuple[float, float, float]:
        return low_altitude_scales_m(altitude_m)

    def channels(self, dt_s: float, altitude_m: float, airspeed_m_s: float) -> list[_Channel]:
        """The three discretised filters for these conditions (cached)."""
        V = max(airspeed_m_s, self.min_airspeed_m_s)
        key = (dt_s, round(min(max(altitude_m, H_MIN_M), H_MAX_M) * 4), round(V * 20))
        ch = self._cache.get(key)
        if ch is None:
            h = key[1] / 4.0
            V = key[2] / 20.0
            s = self.sigmas(h)
            L = self.scales_m(h)
            ch = [_Channel(s[i], L[i], V, "uvw"[i], dt_s) for i in range(3)]
            if len(self._cache) > 512:
                self._cache.clear()
            self._cache[key] = ch
        return ch

    def sample(self, dt_s: float, altitude_m: float, airspeed_m_s: float) -> np.ndarray:
        """Advance one sample of ``dt_s``; return the gust (u, v, w) in m/s."""
        return np.array(self.sample_tuple(dt_s, altitude_m, airspeed_m_s))

    def sample_tuple(self, dt_s: float, altitude_m: float, airspeed_m_s: float) -> tuple[float, float, float]:
        """:meth:`sample` as a tuple of floats (the batch runner's and the wind node's hot path)."""
        V = airspeed_m_s if airspeed_m_s > self.min_airspeed_m_s else self.min_airspeed_m_s
        h = H_MIN_M if altitude_m < H_MIN_M else (H_MAX_M if altitude_m > H_MAX_M else altitude_m)
        key = (dt_s, round(h * 4), round(V * 20))
        if key != self._key:
            self._ch = self.channels(dt_s, altitude_m, airspeed_m_s)
            self._key = key
        ch = self._ch
        if self._x is None:
            x0 = []
            for c in ch:
                x0.extend((np.linalg.cholesky(c.stationary_cov) @ np.array(self._normals(c.n))).tolist())
            self._x = x0
        x = self._x
        z = self._normals(5)
        a, l_, c = ch[0].coeffs
        xu = a * x[0] + l_ * z[0]
        a00, a01, a10, a11, l00, l10, l11, c0, c1 = ch[1].coeffs
        xv0 = a00 * x[1] + a01 * x[2] + l00 * z[1]
        xv1 = a10 * x[1] + a11 * x[2] + (l10 * z[1] + l11 * z[2])
        b00, b01, b10, b11, m00, m10, m11, d0, d1 = ch[2].coeffs
        xw0 = b00 * x[3] + b01 * x[4] + m00 * z[3]
        xw1 = b10 * x[3] + b11 * x[4] + (m10 * z[3] + m11 * z[4])
        self._x = [xu, xv0, xv1, xw0, xw1]
        return c * xu, c0 * xv0 + c1 * xv1, d0 * xw0 + d1 * xw1

    def series(self, n: int, dt_s: float, altitude_m: float, airspeed_m_s: float) -> np.ndarray:
        """``n`` consecutive samples (n, 3) at fixed conditions, generated vectorised (same process as sample())."""
        ch = self.channels(dt_s, altitude_m, airspeed_m_s)
        out = np.empty((n, 3))
        for i, c in enumerate(ch):
            rho = float(abs(np.linalg.eigvals(c.Ad)).max())
            burn = int(math.ceil(30.0 / max(1e-12, -math.log(rho))))  # e^-30: forgets the zero start
            w = np.reshape(self._normals((n + burn) * c.n), (n + burn, c.n)) @ c.Ld.T   # w_k ~ N(0, Qd)
            y = np.zeros(n + burn)
            for j in range(c.n):  # y = C (zI - Ad)^-1 w : one SISO filter per noise input
                num, den = ss2tf(c.Ad, np.eye(c.n)[:, [j]], c.C, np.zeros((1, 1)))
                y += lfilter(num[0], den, w[:, j])
            out[:, i] = y[burn:]
        return out


class DrydenWind(WindModel):
    """Mean wind plus Dryden turbulence, through the common wind interface.

    The gusts are generated at ``sample_dt_s`` (held between samples) at the vehicle's
    height; the airspeed that sets the time scales is ``|mean wind|`` (frozen turbulence
    carried past a hovering vehicle), at least ``min_airspeed_m_s``. ``w20_m_s`` defaults
    to the mean wind speed (the wind at 20 ft in MIL-F-8785C).
    """

    def __init__(self, mean_m_s: Sequence[float] = (0.0, 0.0, 0.0), w20_m_s: float | None = None,
                 sample_dt_s: float = 0.01, seed: int = 0, min_airspeed_m_s: float = 1.0):
        self.mean = np.asarray(mean_m_s, dtype=float)
        if self.mean.shape != (3,):
            raise ValueError("mean wind must be a 3-vector (ENU, m/s)")
        speed_h = float(math.hypot(self.mean[0], self.mean[1]))
        w20 = speed_h if w20_m_s is None else float(w20_m_s)
        self.turbulence = DrydenTurbulence(w20, seed, min_airspeed_m_s)
        self.sample_dt_s = float(sample_dt_s)
        heading = math.atan2(self.mean[1], self.mean[0]) if speed_h > 0 else 0.0
        c, s = math.cos(heading), math.sin(heading)
        # columns: u (along the wind), v (left of it), w (up) in ENU
        self._frame = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        self._cs = (c, s)
        self._mean_t = tuple(float(v) for v in self.mean)
        self.airspeed_m_s = float(np.linalg.norm(self.mean))
        self.reset(seed)

    def reset(self, seed=None):
        self.turbulence.reset(seed)
        self._k = -1
        self._v = self._mean_t

    def velocity(self, t_s, position_m):
        return np.array(self.velocity_tuple(t_s, position_m))

    def velocity_tuple(self, t_s, position_m) -> tuple[float, float, float]:
        """:meth:`velocity` as a tuple of floats (hot loops)."""
        k = int(math.floor(t_s / self.sample_dt_s + 1e-9))
        if self._k < k:
            turb, dt, V, h = self.turbulence, self.sample_dt_s, self.airspeed_m_s, float(position_m[2])
            c, s = self._cs
            while self._k < k:
                u, v, w = turb.sample_tuple(dt, h, V)
                self._k += 1
            mx, my, mz = self._mean_t
            self._v = (mx + (c * u - s * v), my + (s * u + c * v), mz + w)
        return self._v
