"""Sliding-mode attitude controller with a boundary layer (alternative to the attitude PID).

Per body axis, with the quaternion error vector e (rad, see
:func:`~flightwind_ros.quad.attitude_pid.quaternion_error`) and its rate ė (the
backward difference of e through the attitude PID's derivative filter ``attitude.tau_d_s``,
so a moving set-point's rate ω_d is included: ė ≈ ω_d − ω)::

    s = ė + λ e                         sliding surface
    α = λ ė + k sat(s/φ) + η s          angular-acceleration command (rad/s²)
    τ = J α + ω × J ω

On the surface the error decays as e^{-λt}; outside, the switching term with gain k
drives s to the surface in finite time against any bounded disturbance
|d| < k (Slotine & Li, *Applied Nonlinear Control*, 1991, ch. 7). The boundary
layer of width φ replaces sign(s) by sat(s/φ) to avoid chattering; inside it the
law is linear, a PD with kp = λ (k/φ + η) and kd = λ + k/φ + η, which is what
the bandwidth rule analyses (:meth:`SlidingModeAttitude.equivalent_pd`).
"""
from __future__ import annotations

from typing import Mapping

from flightwind_ros.core.params import Param
from flightwind_ros.quad.attitude_pid import quaternion_error
from flightwind_ros.quad.body import torque_for_angular_acceleration

SLIDING_MODE_PARAMS = [
    Param("sliding_mode.lambda_1_s", [5.0, 5.0, 2.0], "surface slope lambda per axis", "1/s", length=3,
          min=0.0, min_exclusive=True),
    Param("sliding_mode.switching_gain_rad_s2", [25.0, 25.0, 5.0], "switching gain k (bound on the disturbance)",
          "rad/s^2", length=3, min=0.0),
    Param("sliding_mode.boundary_layer_rad_s", [4.0, 4.0, 2.0], "boundary-layer width phi of s", "rad/s",
          length=3, min=0.0, min_exclusive=True),
    Param("sliding_mode.eta_1_s", [1.0, 1.0, 1.0], "linear reaching gain eta", "1/s", length=3, min=0.0),
]


class SlidingModeAttitude:
    """Sliding-mode attitude law stepped at ``1/attitude.rate_hz``; :meth:`step` returns body torque (N m)."""

    def __init__(self, params: Mapping, inertia_kg_m2):
        p = self.p = dict(params)
        self.dt_s = 1.0 / p["attitude.rate_hz"]
        self.lam = list(p["sliding_mode.lambda_1_s"])
        self.k = list(p["sliding_mode.switching_gain_rad_s2"])
        self.phi = list(p["sliding_mode.boundary_layer_rad_s"])
        self.eta = list(p["sliding_mode.eta_1_s"])
        self.u_max = list(p["attitude.max_accel_rad_s2"])
        self.J = [[float(inertia_kg_m2[i][j]) for j in range(3)] for i in range(3)]
        self.gyro = bool(p["attitude.gyroscopic_compensation"])
        tau = p["attitude.tau_d_s"]
        self._a = tau / (tau + self.dt_s)
        self._b = 1.0 / (tau + self.dt_s)
        self.reset()

    def reset(self) -> None:
        """Clear the error-rate filter."""
        self._e_prev = None
        self._ed = [0.0, 0.0, 0.0]
        self.error = (0.0, 0.0, 0.0)
        self.surface = (0.0, 0.0, 0.0)
        self.saturated = False

    def equivalent_pd(self, axis: int) -> tuple:
        """(kp, kd) of the linear law inside the boundary layer."""
        g = self.k[axis] / self.phi[axis] + self.eta[axis]
        return self.lam[axis] * g, self.lam[axis] + g

    def linear_controller(self, axis: int):
        """C(s) = kp + kd s/(tau_d s + 1) of the boundary-layer law (python-control)."""
        import control

        kp, kd = self.equivalent_pd(axis)
        s = control.tf("s")
        return kp + kd * s / (self.p["attitude.tau_d_s"] * s + 1)

    def step(self, q, omega, qd, alpha_ff=(0.0, 0.0, 0.0)) -> tuple:
        """Torque (N m, body FLU) driving attitude ``q`` with rate ``omega`` to ``qd``."""
        e = quaternion_error(q, qd)
        self.error = e
        ep = self._e_prev if self._e_prev is not None else e
        self._e_prev = e
        out = [0.0, 0.0, 0.0]
        surf = [0.0, 0.0, 0.0]
        sat_any = False
        for i in range(3):
            ed = self._ed[i] = self._a * self._ed[i] + self._b * (e[i] - ep[i])
            s = ed + self.lam[i] * e[i]
            surf[i] = s
            r = s / self.phi[i]
            r = 1.0 if r > 1.0 else (-1.0 if r < -1.0 else r)
            v = self.lam[i] * ed + self.k[i] * r + self.eta[i] * s + alpha_ff[i]
            um = self.u_max[i]
            u = um if v > um else (-um if v < -um else v)
            sat_any = sat_any or u != v
            out[i] = u
        self.surface = tuple(surf)
        self.saturated = sat_any
        return torque_for_angular_acceleration(self.J, out, omega, self.gyro)
