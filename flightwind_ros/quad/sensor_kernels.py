"""Compiled IMU kernel: one sample of one instrument (3 axes) from pre-generated unit normals.

Same arithmetic as the readable reference ``imu._Axes._measure_reference``. Parameter layout per
instrument (built by ``imu._Axes``): white σ/√dt, random-walk σ√dt, φ, Gauss–Markov drive, LSB,
full scale, misalignment M (9, row-major), turn-on bias (3). State: bias random walk (3),
Gauss–Markov bias (3). The normals come from the IMU's block buffer (numpy seeded Generator),
so a run is reproducible and equal for both engines.
"""
from __future__ import annotations

from flightwind_ros.quad.jit import kernel

AX_WHITE, AX_RW, AX_PHI, AX_GM, AX_LSB, AX_RANGE, AX_M, AX_TURN_ON = 0, 1, 2, 3, 4, 5, 6, 15
AX_N = 18


@kernel
def imu_axes_measure(x0, x1, x2, z, z0, P, S, out):
    """Measured 3-vector into ``out`` for true ``(x0, x1, x2)``; ``z[z0:z0+9]`` unit normals."""
    rw = P[AX_RW]; phi = P[AX_PHI]; gm = P[AX_GM]; white = P[AX_WHITE]; lsb = P[AX_LSB]; rng = P[AX_RANGE]
    for i in range(3):
        S[i] += rw * z[z0 + 3 * i]
        S[3 + i] = phi * S[3 + i] + gm * z[z0 + 3 * i + 1]
        m = AX_M + 3 * i
        v = (P[m] * x0 + P[m + 1] * x1 + P[m + 2] * x2 + P[AX_TURN_ON + i]
             + S[i] + S[3 + i] + white * z[z0 + 3 * i + 2])
        if lsb > 0:
            v = round(v / lsb) * lsb
        if v > rng:
            v = rng
        elif v < -rng:
            v = -rng
        out[i] = v


@kernel
def imu_measure(fx, fy, fz, wx, wy, wz, zbuf, zi, PA, SA, PG, SG, acc, gyr):
    """One IMU sample (accelerometer from specific force, gyro from body rate) using row ``zi`` of ``zbuf``."""
    z = zbuf[zi]
    imu_axes_measure(fx, fy, fz, z, 0, PA, SA, acc)
    imu_axes_measure(wx, wy, wz, z, 9, PG, SG, gyr)
