"""MEMS IMU model: accelerometer (specific force) and gyroscope, Kalibr noise convention.

Per axis and sample k at sample time dt (Kalibr ``imu.yaml`` continuous-time densities)::

    y_k = Q( M x_k + b_on + b_rw,k + b_gm,k + σ_w/√dt · n_k )
    b_rw,k+1 = b_rw,k + σ_rw √dt · n            (bias random walk, "random_walk")
    b_gm,k+1 = φ b_gm,k + √(1−φ²) σ_gm · n      (bias instability as 1st-order Gauss–Markov,
                                                 φ = e^(−dt/T_c))

``M = I + E``: axis misalignment / cross-axis coupling, off-diagonal E ~ N(0, σ_m²) drawn once;
``b_on`` turn-on bias drawn once; Q rounds to the LSB and clips to the full-scale range.

Bias instability B (datasheet figure, the flat floor of the Allan deviation, 0.664·B for
flicker noise) is represented by the Gauss–Markov process whose Allan-deviation peak equals
0.664·B: σ_gm = 0.664·B / √f_max, with f_max = max_x (2x − 3 + 4e^(−x) − e^(−2x))/x² (IEEE Std 952
exponentially-correlated term, x = τ/T_c). T_c is best set near the τ of the Allan minimum
((σ_w/(0.664 B))² / 1.89).

Defaults (vehicle schema) are the Bosch BMI088 data sheet (BST-BMI088-DS001): gyro 0.014 °/s/√Hz,
bias stability 2 °/h, ±1 °/s zero-rate offset; accel 175 µg/√Hz, ±20 mg offset, 16 bit at
±2000 °/s and ±24 g.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.signal import lfilter

FLICKER_FLOOR = math.sqrt(2.0 * math.log(2.0) / math.pi)  # 0.664: ADEV floor / bias instability


def gauss_markov_avar_shape(x):
    """Allan variance of a unit-variance 1st-order Gauss–Markov process at τ = x·T_c."""
    x = np.asarray(x, dtype=float)
    return (2 * x - 3 + 4 * np.exp(-x) - np.exp(-2 * x)) / (x * x)


_res = minimize_scalar(lambda x: -gauss_markov_avar_shape(x), bounds=(0.1, 20.0), method="bounded",
                       options={"xatol": 1e-10})
GM_AVAR_PEAK = float(-_res.fun)      # ≈ 0.38
GM_AVAR_PEAK_X = float(_res.x)       # ≈ 1.89


def gauss_markov_sigma(bias_instability: float) -> float:
    """Stationary σ of the Gauss–Markov bias that represents datasheet bias instability B."""
    return FLICKER_FLOOR * bias_instability / math.sqrt(GM_AVAR_PEAK)


@dataclass
class ImuSample:
    """One IMU output: time (s), specific force (m/s², body FLU), angular rate (rad/s, body FLU)."""

    t_s: float
    accel_m_s2: np.ndarray
    gyro_rad_s: np.ndarray


class _Axes:
    """Three axes of one instrument with their noise processes (scalar Python for speed)."""

    def __init__(self, P, prefix, dt, rng, corr_key):
        self.dt = dt
        self.white = P[f"imu.{prefix}_noise_density"] / math.sqrt(dt)
        self.rw = P[f"imu.{prefix}_random_walk"] * math.sqrt(dt)
        tc = P[corr_key]
        self.phi = math.exp(-dt / tc)
        self.sigma_gm = gauss_markov_sigma(P[f"imu.{prefix}_bias_instability"])
        self.gm_drive = math.sqrt(1.0 - self.phi * self.phi) * self.sigma_gm
        self.lsb = P[f"imu.{prefix}_resolution"]
        self.range = P[f"imu.{prefix}_range"]
        self.turn_on = [float(b) for b in rng.normal(0.0, P[f"imu.{prefix}_turn_on_bias"], 3)]
        e = rng.normal(0.0, P["imu.misalignment_rad"], (3, 3))
        np.fill_diagonal(e, 0.0)
        self.M = [[float(v) for v in row] for row in (np.eye(3) + e)]
        self.b_rw = [0.0, 0.0, 0.0]
        self.b_gm = [float(b) for b in rng.normal(0.0, self.sigma_gm, 3)]  # start stationary

    def measure(self, x, z):
        """``x`` true 3-vector, ``z`` nine unit normals; returns the measured list."""
        out = []
        M = self.M
        for i in range(3):
            self.b_rw[i] += self.rw * z[3 * i]
            self.b_gm[i] = self.phi * self.b_gm[i] + self.gm_drive * z[3 * i + 1]
            v = (M[i][0] * x[0] + M[i][1] * x[1] + M[i][2] * x[2] + self.turn_on[i]
                 + self.b_rw[i] + self.b_gm[i] + self.white * z[3 * i + 2])
            if self.lsb > 0:
                v = round(v / self.lsb) * self.lsb
            if v > self.range:
                v = self.range
            elif v < -self.range:
                v = -self.range
            out.append(v)
        return out

    @property
    def bias(self):
        return [self.turn_on[i] + self.b_rw[i] + self.b_gm[i] for i in range(3)]


class Imu:
    """The IMU of a vehicle (params: a Vehicle or its flat parameter dict), seeded by ``rng``.

    Call :meth:`measure` once per IMU sample (every ``dt_s`` = 1/imu.rate_hz).
    """

    _BLOCK = 2048

    def __init__(self, params, rng: np.random.Generator | int = 0):
        P = getattr(params, "params", params)
        self.params = P
        self.dt_s = 1.0 / P["imu.rate_hz"]
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.accel = _Axes(P, "accelerometer", self.dt_s, self.rng, _key(P, "accelerometer"))
        self.gyro = _Axes(P, "gyroscope", self.dt_s, self.rng, _key(P, "gyroscope"))
        self._z = []
        self._zi = 0

    def _normals(self):
        if self._zi >= len(self._z):
            self._z = self.rng.standard_normal((self._BLOCK, 18)).tolist()
            self._zi = 0
        z = self._z[self._zi]
        self._zi += 1
        return z

    def measure(self, specific_force_body_m_s2, omega_body_rad_s, t_s: float = 0.0) -> ImuSample:
        """One sample from the true specific force (m/s², FLU) and body rate (rad/s, FLU)."""
        z = self._normals()
        a = self.accel.measure(specific_force_body_m_s2, z[0:9])
        g = self.gyro.measure(omega_body_rad_s, z[9:18])
        return ImuSample(t_s, np.array(a), np.array(g))

    @property
    def accel_bias_m_s2(self) -> np.ndarray:
        """Present total accelerometer bias (turn-on + random walk + Gauss–Markov)."""
        return np.array(self.accel.bias)

    @property
    def gyro_bias_rad_s(self) -> np.ndarray:
        """Present total gyro bias."""
        return np.array(self.gyro.bias)

    def noise_series(self, n: int, instrument: str = "gyroscope", dt_s: float | None = None,
                     quantise: bool = False) -> np.ndarray:
        """Zero-input error series (n, 3) of one instrument, vectorised (white + random walk + Gauss–Markov).

        Same process as :meth:`measure` (without turn-on bias and misalignment), optionally at another
        sample time ``dt_s`` — the densities are continuous-time, so Allan deviations do not depend on it.
        """
        P = self.params
        dt = self.dt_s if dt_s is None else dt_s
        white = P[f"imu.{instrument}_noise_density"] / math.sqrt(dt)
        rw = P[f"imu.{instrument}_random_walk"] * math.sqrt(dt)
        tc = P[_key(P, instrument)]
        phi = math.exp(-dt / tc)
        sgm = gauss_markov_sigma(P[f"imu.{instrument}_bias_instability"])
        z = self.rng.standard_normal((3, n, 3))
        gm0 = self.rng.normal(0.0, sgm, 3)
        gm = lfilter([math.sqrt(1 - phi * phi) * sgm], [1.0, -phi], z[1], axis=0, zi=(phi * gm0)[None, :])[0]
        y = white * z[0] + np.cumsum(rw * z[2], axis=0) + gm
        if quantise:
            lsb = P[f"imu.{instrument}_resolution"]
            y = np.round(y / lsb) * lsb
        return y


def _key(P, instrument):
    return f"imu.{instrument}_bias_correlation_time_s"


def allan_model_fit(taus, adev, noise_density_guess, tc_s):
    """Fit AVAR(τ) = N²/τ + σ_gm² f(τ/T_c) + K²τ/3 (IEEE Std 952 terms) by weighted non-negative least squares.

    Returns ``(N, B, K)``: noise density, bias instability (= 0.664⁻¹ √(σ_gm² f_max)) and random walk.
    """
    from scipy.optimize import nnls

    taus = np.asarray(taus, float)
    avar = np.asarray(adev, float) ** 2
    A = np.column_stack([1 / taus, gauss_markov_avar_shape(taus / tc_s), taus / 3])
    w = 1.0 / avar
    coef, _ = nnls(A * w[:, None], avar * w)
    n2, s2, k2 = coef
    return math.sqrt(n2), math.sqrt(s2 * GM_AVAR_PEAK) / FLICKER_FLOOR, math.sqrt(k2)
