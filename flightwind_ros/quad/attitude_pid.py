"""Attitude PID on the quaternion error, derivative from the measured body rate, anti-windup and saturation.

Error: ``q_e = q⁻¹ ⊗ q_d`` (body frame, current -> desired), error vector
``e = 2 sign(q_e,w) vec(q_e)`` (rad; equals the rotation vector for small errors and
takes the short way round for large ones, no Euler-angle singularity).

Per body axis a parallel PID produces an angular-acceleration command (rad/s²),
so the gains are inertia-free (the loop per axis is a double integrator 1/s²
behind the motor lag); the torque is ``τ = J α + ω × J ω`` (gyroscopic term
cancelled). The PID is exactly :class:`flightwind_ros.core.pid.PID` (backward-Euler
filtered derivative with time constant ``tau_d_s``, back-calculation or clamping
anti-windup, output saturation ±``max_*_accel``) fused into one scalar routine for
the three axes: ``core.pid.PID.step`` costs ~4 µs per axis here, which a 1 kHz
loop in a 50× real-time runner cannot afford; test_attitude_pid checks the two
agree sample by sample.

Derivative source (``attitude.derivative_on``): ``rate`` (default) differentiates the
*measurement*, as PX4's and ArduPilot's rate loops do: the D term is ``−kd ω`` (measured
body rate, rad/s) through the same first-order filter, ``d ← a d − b ω dt``, which is
core.pid's ``derivative_on_measurement`` with the attitude θ = ∫ω dt as measurement. A step
of the attitude set-point (or a new desired attitude at every position-loop sample) then
moves only the P and I terms: no derivative kick, no saturated command winding the
integrator. ``error`` keeps the textbook form (derivative of e), for comparison. The loop
transfer function broken at the actuator is the same for both; only the set-point path differs.

Default gains (roll/pitch kp = 250 1/s², kd = 20 1/s, ki = 7 1/s³; yaw kp = 60, kd = 9,
ki = 2; tau_d = 2 ms) come from the loop shaping in ``flightwind tune quad`` with the
F450's 16.1 ms motor time constant (rotor inertia 1.86e-5 kg m²; 26.0 ms with the earlier
3e-5) and a 1.5-sample delay: roll/pitch phase margin 37° at 22 rad/s (gain margins +21 / −55 dB),
set-point bandwidth 23 rad/s (what the position loop sees, 8× its own); yaw 46°. The seed's P = 8.5, I = 1.2,
D = 0.3 are in volts for its model, not transferable.
"""
from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from flightwind_ros.core.params import Param
from flightwind_ros.quad.body import torque_for_angular_acceleration

ATTITUDE_PID_PARAMS = [
    Param("attitude.rate_hz", 1000.0, "attitude-loop sample rate", "Hz", min=10.0, max=10000.0),
    Param("attitude.kp", [250.0, 250.0, 60.0], "proportional gain roll, pitch, yaw (angular accel per rad)",
          "1/s^2", length=3, min=0.0),
    Param("attitude.ki", [7.0, 7.0, 2.0], "integral gain", "1/s^3", length=3, min=0.0),
    Param("attitude.kd", [20.0, 20.0, 9.0], "derivative gain", "1/s", length=3, min=0.0),
    Param("attitude.tau_d_s", 0.002, "derivative filter time constant", "s", min=0.0),
    Param("attitude.derivative_on", "rate",
          "D term from the measured body rate (-kd*omega, no set-point kick) or from the attitude error",
          choices=("rate", "error")),
    Param("attitude.max_accel_rad_s2", [200.0, 200.0, 40.0], "output saturation (angular acceleration)",
          "rad/s^2", length=3, min=0.0, min_exclusive=True),
    Param("attitude.anti_windup", "backcalc", "integrator protection", choices=("backcalc", "clamp", "none")),
    Param("attitude.gyroscopic_compensation", True, "add omega x J omega to the torque"),
]


def quaternion_error(q: Sequence[float], qd: Sequence[float]) -> tuple:
    """Error vector 2 sign(w) vec(q⁻¹ ⊗ q_d) (rad, body axes)."""
    aw, ax, ay, az = q[0], -q[1], -q[2], -q[3]
    bw, bx, by, bz = qd
    w = aw * bw - ax * bx - ay * by - az * bz
    x = aw * bx + ax * bw + ay * bz - az * by
    y = aw * by - ax * bz + ay * bw + az * bx
    z = aw * bz + ax * by - ay * bx + az * bw
    s = 2.0 if w >= 0 else -2.0
    return s * x, s * y, s * z


class AttitudePID:
    """Three-axis attitude PID stepped at ``1/attitude.rate_hz``; :meth:`step` returns body torque (N m).

    ``engine="numba"`` (default when available) runs :func:`.control_kernels.attitude_pid_step` over the
    parameter/state arrays :attr:`params_array` / :attr:`state_array`; ``"python"`` the readable
    :meth:`_step_reference` (identical arithmetic).
    """

    def __init__(self, params: Mapping, inertia_kg_m2, engine: str | None = None):
        from flightwind_ros.quad import control_kernels as ck
        from flightwind_ros.quad.jit import check_engine

        p = self.p = dict(params)
        self.engine = check_engine(engine)
        self.dt_s = dt = 1.0 / p["attitude.rate_hz"]
        self.kp = list(p["attitude.kp"])
        self.ki = list(p["attitude.ki"])
        self.kd = list(p["attitude.kd"])
        tau = p["attitude.tau_d_s"]
        self.a = tau / (tau + dt)
        self.b = [kd / (tau + dt) for kd in self.kd]
        self.u_max = list(p["attitude.max_accel_rad_s2"])
        self.mode = p["attitude.anti_windup"]
        kb = []
        for kp, ki, kd in zip(self.kp, self.ki, self.kd):
            if ki > 0 and kd > 0 and kp > 0:
                k = 1.0 / math.sqrt((kp / ki) * (kd / kp))
            elif ki > 0 and kp > 0:
                k = ki / kp
            else:
                k = 1.0 / dt
            kb.append(min(k, 1.0 / dt))
        self.kb = kb
        self.J = [[float(inertia_kg_m2[i][j]) for j in range(3)] for i in range(3)]
        self.gyro = bool(p["attitude.gyroscopic_compensation"])
        self.d_on_rate = p["attitude.derivative_on"] == "rate"
        mode = {"none": ck.MODE_NONE, "backcalc": ck.MODE_BACKCALC, "clamp": ck.MODE_CLAMP}[self.mode]
        self.params_array = np.array(self.kp + self.ki + [self.a] + self.b + self.u_max + self.kb + [mode, dt]
                                     + [x for row in self.J for x in row] + [1.0 if self.gyro else 0.0]
                                     + [1.0 if self.d_on_rate else 0.0])
        assert self.params_array.size == ck.AP_N
        self.state_array = np.zeros(ck.AS_N)
        self._k = ck.attitude_pid_step
        self._out = np.zeros(3)
        self.reset()

    # state views (the arrays are the state; these names are the public API)
    @property
    def i_term(self) -> np.ndarray:
        """Integrator per axis (rad/s², view)."""
        return self.state_array[0:3]

    @property
    def d_term(self) -> np.ndarray:
        """Filtered derivative per axis (rad/s², view)."""
        return self.state_array[3:6]

    @property
    def e_prev(self):
        """Previous error vector (None before the first sample)."""
        s = self.state_array
        return tuple(s[6:9].tolist()) if s[9] != 0.0 else None

    @property
    def alpha_cmd(self) -> tuple:
        """Last commanded angular acceleration (rad/s², after saturation)."""
        return tuple(self.state_array[10:13].tolist())

    @property
    def error(self) -> tuple:
        """Last attitude error vector (rad)."""
        return tuple(self.state_array[13:16].tolist())

    @property
    def saturated(self) -> bool:
        """Any axis saturated in the last sample."""
        return bool(self.state_array[16] != 0.0)

    def reset(self) -> None:
        """Clear integrators and derivative memory."""
        self.state_array[:] = 0.0

    def step(self, q, omega, qd, alpha_ff=(0.0, 0.0, 0.0)) -> tuple:
        """Torque (N m, body FLU) driving attitude ``q`` (wxyz) with rate ``omega`` (rad/s) to ``qd``."""
        if self.engine == "numba" and not any(alpha_ff):
            o = self._out
            self._k(float(q[0]), float(q[1]), float(q[2]), float(q[3]), float(omega[0]), float(omega[1]),
                    float(omega[2]), float(qd[0]), float(qd[1]), float(qd[2]), float(qd[3]),
                    self.params_array, self.state_array, o)
            return tuple(o.tolist())
        return self._step_reference(q, omega, qd, alpha_ff)

    def _step_reference(self, q, omega, qd, alpha_ff=(0.0, 0.0, 0.0)) -> tuple:
        """The readable PID step (reference for the compiled kernel)."""
        st = self.state_array
        e = quaternion_error(q, qd)
        ep = self.e_prev if self.e_prev is not None else e
        i_term = st[0:3].tolist()
        d_term = st[3:6].tolist()
        dt, a = self.dt_s, self.a
        out = [0.0, 0.0, 0.0]
        sat_any = False
        mode = self.mode
        for i in range(3):
            ei = e[i]
            if self.d_on_rate:
                d = a * d_term[i] - self.b[i] * omega[i] * dt
            else:
                d = a * d_term[i] + self.b[i] * (ei - ep[i])
            d_term[i] = d
            v = self.kp[i] * ei + i_term[i] + d + alpha_ff[i]
            um = self.u_max[i]
            u = um if v > um else (-um if v < -um else v)
            di = self.ki[i] * ei * dt
            if u != v:
                sat_any = True
                if mode == "backcalc":
                    di += self.kb[i] * (u - v) * dt
                elif mode == "clamp" and di * (v - u) > 0:
                    di = 0.0
            i_term[i] += di
            out[i] = u
        st[0:3] = i_term
        st[3:6] = d_term
        st[6:9] = e
        st[9] = 1.0
        st[10:13] = out
        st[13:16] = e
        st[16] = 1.0 if sat_any else 0.0
        return torque_for_angular_acceleration(self.J, out, omega, self.gyro)

    def linear_controller(self, axis: int):
        """The continuous-time equivalent C(s) = kp + ki/s + kd s/(tau_d s + 1) of ``axis`` (python-control).

        This is the feedback path (the loop broken at the actuator) for either derivative source; the
        set-point path of ``derivative_on: rate`` is :meth:`setpoint_controller`."""
        import control

        s = control.tf("s")
        tau = self.p["attitude.tau_d_s"]
        return self.kp[axis] + self.ki[axis] / s + self.kd[axis] * s / (tau * s + 1)

    def setpoint_controller(self, axis: int):
        """C_r(s) from the attitude set-point to the command: kp + ki/s (rate) or the full C(s) (error)."""
        import control

        if not self.d_on_rate:
            return self.linear_controller(axis)
        s = control.tf("s")
        return self.kp[axis] + self.ki[axis] / s

    def set_gains(self, changes: Mapping) -> None:
        """Live tuning at a sample boundary: new ``attitude.kp`` / ``ki`` / ``kd`` / ``tau_d_s`` (validated
        values, units as in the schema); the integrator and derivative memory are kept (bumpless for the
        P and I paths), and the compiled kernel's parameter array is rewritten in place."""
        p = {**self.p, **{k: v for k, v in changes.items() if k.startswith("attitude.")}}
        fresh = AttitudePID(p, self.J, self.engine)
        self.p = p
        self.kp, self.ki, self.kd, self.a, self.b, self.kb = fresh.kp, fresh.ki, fresh.kd, fresh.a, fresh.b, fresh.kb
        self.params_array[:] = fresh.params_array
