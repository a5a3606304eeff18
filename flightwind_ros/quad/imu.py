"""MEMS IMU model: accelerometer (specific force) and gyroscope, Kalibr noise convention.

Per axis and sample k at sample time dt (Kalibr ``imu.yaml`` continuous-time densities)::

    y_k = Q( M x_k + b_on + b_rw,k + b_gm,k + σ_w/√dt · n_k )
    b_rw,k+1 = b_rw,k + σ_rw √dt · n            (bias random walk, "random_walk")
    b_gm,k+1 = φ b_gm,k + √(1−φ²) σ_gm · n      (bias instability as 1st-order Gauss–Markov,
                                                 φ = e^(−dt/T_c))

``M = I + E``: axis misalignment / cross-axis coupling, off-diagonal E ~ N(0, σ_m²) drawn once;
``b_on`` turn-on bias drawn once; Q rounds to the LSB and clips to the full-scale range. ``x_k`` is what the
sensing element feels (:mod:`.imu_mount`: lever arm from the CG, rotor vibration, anti-alias filter).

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

from flightwind_ros.quad.imu_mount import ImuMount
from flightwind_ros.quad.vehicle import Vehicle

FLICKER_FLOOR = math.sqrt(2.0 * math.log(2.0) / math.pi)  # 0.664: ADEV floor / bias instability


def gauss_markov_avar_shape(x):
    """Allan variance of a unit-variance 1st-order Gauss–Markov process at τ = x·T_c."""
    x = np.asarray(x, dtype=float)
    return (2 * x - 3 + 4 * np.exp(-x) - np.exp(-2 * x)) / (x * x)


def _gauss_markov_avar_peak_x(lo: float = 0.1, hi: float = 20.0) -> float:
    """x = τ/T_c of the Allan-variance peak of :func:`gauss_markov_avar_shape`, by bisection.

    With g(x) = 2x − 3 + 4e^(−x) − e^(−2x), d/dx [g/x²] = 0 ⇔ h(x) = x·g'(x) − 2g(x) = 0, where
    h(x) = 2x(1 − e^(−x))² − 4x + 6 − 8e^(−x) + 2e^(−2x) is positive below the peak and negative above.
    Pure Python (no scipy.optimize at import: every quadrotor node imports this module).
    """
    def h(x):
        e = math.exp(-x)
        return 2 * x * (1 - e) ** 2 - 4 * x + 6 - 8 * e + 2 * e * e

    for _ in range(80):
        mid = 0.5 * (lo + hi)
        if h(mid) > 0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


GM_AVAR_PEAK_X = _gauss_markov_avar_peak_x()                       # ≈ 1.89
GM_AVAR_PEAK = float(gauss_markov_avar_shape(GM_AVAR_PEAK_X))      # ≈ 0.38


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
    """Three axes of one instrument with their noise processes.

    Parameters and state live in the float64 arrays :attr:`params_array` / :attr:`state_array`
    (layout ``sensor_kernels.AX_*``) shared with the compiled kernel; ``b_rw``, ``b_gm``,
    ``turn_on`` and ``M`` are views/copies of them.
    """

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
        self.params_array = np.array([self.white, self.rw, self.phi, self.gm_drive, self.lsb, self.range]
                                     + [v for row in self.M for v in row] + self.turn_on)
        self.state_array = np.zeros(6)
        self.state_array[3:6] = rng.normal(0.0, self.sigma_gm, 3)  # start stationary

        self._healthy = (list(self.turn_on), self.range)

    def set_fault(self, bias=(0.0, 0.0, 0.0), range_limit: float | None = None) -> None:
        """A fault from the next sample on: ``bias`` added to the turn-on bias (the factory calibration does not
        know it), the range clipped to ``range_limit`` (None = the instrument's own); zeros/None = healthy."""
        from flightwind_ros.quad import sensor_kernels as sk

        turn_on, rng = self._healthy
        self.turn_on = [b + float(d) for b, d in zip(turn_on, bias)]
        self.range = rng if range_limit is None else min(rng, float(range_limit))
        self.params_array[sk.AX_TURN_ON:sk.AX_TURN_ON + 3] = self.turn_on
        self.params_array[sk.AX_RANGE] = self.range

    @property
    def b_rw(self) -> np.ndarray:
        """Bias random-walk part per axis (view)."""
        return self.state_array[0:3]

    @property
    def b_gm(self) -> np.ndarray:
        """Gauss–Markov bias part per axis (view)."""
        return self.state_array[3:6]

    def measure(self, x, z):
        """``x`` true 3-vector, ``z`` nine unit normals; returns the measured list (readable reference)."""
        out = []
        M = self.M
        st = self.state_array
        b_rw = st[0:3].tolist()
        b_gm = st[3:6].tolist()
        for i in range(3):
            b_rw[i] += self.rw * z[3 * i]
            b_gm[i] = self.phi * b_gm[i] + self.gm_drive * z[3 * i + 1]
            v = (M[i][0] * x[0] + M[i][1] * x[1] + M[i][2] * x[2] + self.turn_on[i]
                 + b_rw[i] + b_gm[i] + self.white * z[3 * i + 2])
            if self.lsb > 0:
                v = round(v / self.lsb) * self.lsb
            if v > self.range:
                v = self.range
            elif v < -self.range:
                v = -self.range
            out.append(v)
        st[0:3] = b_rw
        st[3:6] = b_gm
        return out

    @property
    def bias(self):
        st = self.state_array.tolist()
        return [self.turn_on[i] + st[i] + st[3 + i] for i in range(3)]


class Imu:
    """The IMU of a vehicle (params: a Vehicle or its flat parameter dict), seeded by ``rng``.

    Call :meth:`measure` once per IMU sample (every ``dt_s`` = 1/imu.rate_hz).
    """

    _BLOCK = 2048

    def __init__(self, params, rng: np.random.Generator | int = 0, engine: str | None = None):
        from flightwind_ros.quad import sensor_kernels as sk
        from flightwind_ros.quad.jit import check_engine

        P = getattr(params, "params", params)
        self.params = P
        self.engine = check_engine(engine)
        self.dt_s = 1.0 / P["imu.rate_hz"]
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.accel = _Axes(P, "accelerometer", self.dt_s, self.rng, _key(P, "accelerometer"))
        self.gyro = _Axes(P, "gyroscope", self.dt_s, self.rng, _key(P, "gyroscope"))
        veh = params if isinstance(params, Vehicle) else Vehicle.from_flat(P)
        #: lever arm, rotor vibration and anti-alias filter (deterministic: draws nothing from ``rng``)
        self.mount = ImuMount(veh, self.dt_s)
        #: unit normals, drawn from :attr:`rng` in blocks of ``_BLOCK`` rows of 18 (one row per sample)
        self.noise_buffer = np.zeros((0, 18))
        self.noise_index = 0
        self._kmeasure = sk.imu_measure
        self._acc = np.zeros(3)
        self._gyr = np.zeros(3)

    def reserve(self, n_samples: int) -> None:
        """Make sure the noise buffer holds at least ``n_samples`` unused rows.

        New rows are drawn in the same ``_BLOCK``-row blocks as sample-by-sample use would draw
        them, so the noise sequence does not depend on when the buffer is refilled.
        """
        left = self.noise_buffer.shape[0] - self.noise_index
        if left >= n_samples:
            return
        blocks = [self.noise_buffer[self.noise_index:]]
        while left < n_samples:
            blocks.append(self.rng.standard_normal((self._BLOCK, 18)))
            left += self._BLOCK
        self.noise_buffer = np.concatenate(blocks)
        self.noise_index = 0

    def _normals(self):
        self.reserve(1)
        z = self.noise_buffer[self.noise_index]
        self.noise_index += 1
        return z

    def measure(self, specific_force_body_m_s2, omega_body_rad_s, t_s: float = 0.0,
                rotor_speed_rad_s=(0.0, 0.0, 0.0, 0.0), omega_dot_body_rad_s2=(0.0, 0.0, 0.0)) -> ImuSample:
        """One sample from the true specific force at the CG (m/s², FLU), body rate (rad/s, FLU), rotor speeds
        (rad/s; drive the vibration) and body angular acceleration (rad/s², FLU; lever-arm term)."""
        f, w = self.mount.signals(specific_force_body_m_s2, omega_body_rad_s, omega_dot_body_rad_s2,
                                  rotor_speed_rad_s, self.engine)
        if self.engine == "numba":
            self.reserve(1)
            self._kmeasure(float(f[0]), float(f[1]), float(f[2]), float(w[0]), float(w[1]), float(w[2]),
                           self.noise_buffer, self.noise_index, self.accel.params_array, self.accel.state_array,
                           self.gyro.params_array, self.gyro.state_array, self._acc, self._gyr)
            self.noise_index += 1
            return ImuSample(t_s, self._acc.copy(), self._gyr.copy())
        z = self._normals().tolist()
        a = self.accel.measure(f, z[0:9])
        g = self.gyro.measure(w, z[9:18])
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
        from scipy.signal import lfilter     # analysis only: the nodes never call this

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
