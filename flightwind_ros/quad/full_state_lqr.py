"""Full-state LQR about hover (alternative to the LQR-position / PID-attitude cascade).

One gain maps the whole error state straight to collective thrust and body
angular accelerations, at the attitude rate. Linearisation about hover with
small attitude deviation δ (body rotation vector from the reference attitude)
and position/velocity errors in the heading frame (world rotated by the yaw
reference, so the model is yaw-independent)::

    x = [e_p (3), e_v (3), δ (3), ω (3), ∫e_z]       13 states
    u = [a_z, α_x, α_y, α_z]                          thrust accel, angular accels
    ė_p = e_v,  ė_vx = g δ_y,  ė_vy = −g δ_x,  ė_vz = a_z,  δ̇ = ω,  ω̇ = α,  d/dt ∫e_z = e_z

Weights by Bryson's rule (defaults: 0.1 m horizontal, 3 cm vertical, 0.3 m/s,
0.1 rad tilt, 1 rad/s rate, 1 m/s² thrust, 20 rad/s² angular acceleration).
The reference attitude carries the feed-forward tilt of the reference
acceleration; the thrust is m (g + a_ref,z + a_z) / cos(tilt).
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from flightwind_ros.core.params import ConfigError, Param
from flightwind_ros.quad.attitude_pid import quaternion_error
from flightwind_ros.quad.lqr_position import quat_from_z_yaw

FULL_STATE_PARAMS = [
    Param("full_state.q_position", [100.0, 100.0, 1000.0], "Q on position error", "1/m^2", length=3, min=0.0),
    Param("full_state.q_velocity", [10.0, 10.0, 10.0], "Q on velocity error", "s^2/m^2", length=3, min=0.0),
    Param("full_state.q_attitude", [100.0, 100.0, 10.0], "Q on attitude deviation", "1/rad^2", length=3, min=0.0),
    Param("full_state.q_rate", [1.0, 1.0, 1.0], "Q on body rate", "s^2/rad^2", length=3, min=0.0),
    Param("full_state.q_integral_z", 100.0, "Q on the integrated altitude error", "1/(m^2 s^2)", min=0.0),
    Param("full_state.r", [1.0, 0.0025, 0.0025, 0.01], "R on [thrust accel, alpha x, alpha y, alpha z]",
          "", length=4, min=0.0, min_exclusive=True),
    Param("full_state.max_real_part", -0.3, "closed-loop eigenvalues must have real part <= this", "1/s", max=0.0),
    Param("full_state.integral_limit_m_s2", 3.0, "bound of the altitude integral action", "m/s^2", min=0.0),
]


def hover_model(g: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of the 13-state hover linearisation."""
    a = np.zeros((13, 13))
    b = np.zeros((13, 4))
    a[0:3, 3:6] = np.eye(3)
    a[3, 7] = g
    a[4, 6] = -g
    b[5, 0] = 1.0
    a[6:9, 9:12] = np.eye(3)
    b[9:12, 1:4] = np.eye(3)
    a[12, 2] = 1.0
    return a, b


def design(p: Mapping, g: float) -> dict:
    """LQR gain K (4×13) and closed-loop eigenvalues; checks the eigenvalue bound."""
    import control

    a, b = hover_model(g)
    q = np.diag(list(p["full_state.q_position"]) + list(p["full_state.q_velocity"])
                + list(p["full_state.q_attitude"]) + list(p["full_state.q_rate"]) + [p["full_state.q_integral_z"]])
    r = np.diag(p["full_state.r"])
    try:
        k, s, e = control.lqr(a, b, q, r)
    except Exception as exc:
        raise ConfigError("full_state.q_position", p["full_state.q_position"],
                          f"LQR has no stabilising solution with these weights ({exc})") from None
    k = np.asarray(k)
    eig = np.linalg.eigvals(a - b @ k)
    worst = float(np.max(eig.real))
    if worst > p["full_state.max_real_part"]:
        raise ConfigError("full_state.max_real_part", p["full_state.max_real_part"],
                          f"closed-loop eigenvalue with real part {worst:.4g} 1/s is slower than the bound")
    return {"K": k, "P": np.asarray(s), "eigenvalues": eig, "A": a, "B": b, "Q": q, "R": r}


class FullStateLQR:
    """Full-state hover LQR; :meth:`step` returns (thrust_n, (tx, ty, tz))."""

    def __init__(self, params: Mapping, mass_kg: float, gravity_m_s2: float, inertia_kg_m2, dt_s: float):
        self.p = dict(params)
        self.design = design(self.p, gravity_m_s2)
        self.K = [[float(x) for x in row] for row in self.design["K"]]
        self.m, self.g, self.dt_s = mass_kg, gravity_m_s2, dt_s
        self.J = [[float(inertia_kg_m2[i][j]) for j in range(3)] for i in range(3)]
        ki = abs(self.K[0][12])
        self.i_bound = self.p["full_state.integral_limit_m_s2"] / ki if ki > 0 else math.inf
        self.reset()

    def reset(self) -> None:
        """Zero the altitude integrator."""
        self.iz = 0.0
        self.saturated = False

    def step(self, pos, vel, q, omega, ref_pos, ref_vel, ref_acc, ref_yaw: float, f_max_n: float) -> tuple:
        """One sample: thrust (N) and body torque (N m)."""
        g, m = self.g, self.m
        c, s = math.cos(ref_yaw), math.sin(ref_yaw)
        ex, ey, ez = pos[0] - ref_pos[0], pos[1] - ref_pos[1], pos[2] - ref_pos[2]
        vx, vy, vz = vel[0] - ref_vel[0], vel[1] - ref_vel[1], vel[2] - ref_vel[2]
        # heading frame
        hx, hy = c * ex + s * ey, -s * ex + c * ey
        hvx, hvy = c * vx + s * vy, -s * vx + c * vy
        # reference attitude from the feed-forward acceleration
        fx, fy, fz = ref_acc[0], ref_acc[1], ref_acc[2] + g
        fn = math.sqrt(fx * fx + fy * fy + fz * fz)
        q_ref = quat_from_z_yaw(fx / fn, fy / fn, fz / fn, ref_yaw)
        d = quaternion_error(q_ref, q)  # deviation of q from q_ref, body axes
        x = (hx, hy, ez, hvx, hvy, vz, d[0], d[1], d[2], omega[0], omega[1], omega[2], self.iz)
        u = [-sum(k * xi for k, xi in zip(row, x)) for row in self.K]
        bzz = 1 - 2 * (q[1] * q[1] + q[2] * q[2])
        thrust = m * (fn + u[0]) / max(bzz, 0.5)
        sat = thrust > f_max_n or thrust < 0.0
        thrust = min(max(thrust, 0.05 * m * g), f_max_n)
        self.saturated = sat
        if not (sat and ez * u[0] < 0):  # conditional integration
            self.iz = min(max(self.iz + ez * self.dt_s, -self.i_bound), self.i_bound)
        J = self.J
        ax, ay, az = u[1], u[2], u[3]
        wx, wy, wz = omega
        hx_ = J[0][0] * wx + J[0][1] * wy + J[0][2] * wz
        hy_ = J[1][0] * wx + J[1][1] * wy + J[1][2] * wz
        hz_ = J[2][0] * wx + J[2][1] * wy + J[2][2] * wz
        tx = J[0][0] * ax + J[0][1] * ay + J[0][2] * az + wy * hz_ - wz * hy_
        ty = J[1][0] * ax + J[1][1] * ay + J[1][2] * az + wz * hx_ - wx * hz_
        tz = J[2][0] * ax + J[2][1] * ay + J[2][2] * az + wx * hy_ - wy * hx_
        return thrust, (tx, ty, tz)
