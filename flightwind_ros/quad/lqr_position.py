"""LQR position loop: tracking error -> commanded acceleration -> thrust and desired attitude.

Linearised translational model about hover (per world axis, ENU), with integral
action so that a thrust-model error, battery sag or a steady wind is rejected::

    state   x = [∫e dt, e, ė],   e = p - p_ref          (m·s, m, m/s)
    input   u = a_cmd - a_ref                            (m/s²)
    ẋ = A x + B u,  A = [[0,1,0],[0,0,1],[0,0,0]],  B = [0, 0, 1]ᵀ

The three axes are stacked into one 9-state model and the gain comes from
python-control ``lqr`` (the continuous algebraic Riccati equation); the closed
loop ``A - B K`` must have every eigenvalue with real part <= ``max_real_part``.

Weights follow Bryson's rule (Q_ii = 1/x_max², R_jj = 1/u_max²) so that their
intent reads off the file: the default q_position = [25, 25, 1000] says "1 m/s²
of acceleration is worth 0.2 m of horizontal error but only 3 cm of altitude
error": altitude is held much more tightly than the horizontal position, as in the
seed (its 100 : 1000). The horizontal weights are bounded by the outer loop's phase
margin through the attitude loop and motor lag (``flightwind tune quad``): tracking
comes from the acceleration feed-forward, not from high gain. q_integral trims
(thrust-model error, battery sag, steady wind); the proportional part tracks.

Acceleration to attitude (exact, not small-angle): the thrust vector
f = m (a_cmd + g e3) is saturated (tilt <= ``max_tilt_deg``, vertical component in
[thrust_min, thrust_max]), its direction is the desired body z axis and the yaw
reference fixes the heading; the collective thrust is f projected on the current
body z axis (Mellinger & Kumar 2011). Anti-windup: the integral of an axis is
frozen while that axis's acceleration is saturated in the direction the error pushes
(conditional integration, Åström & Hägglund 2006 §3.5), and bounded.

Braking curve (large errors). Written as a velocity loop, the proportional part asks for a closing
speed c = (kp/kd)·|e|; a linear law lets the vehicle reach speeds it cannot brake: climbing 10 m at
full thrust (+15.6 m/s² on the F450) it switches to braking at 13.7 m/s, but only g − f_min/m =
8.8 m/s² of deceleration exist, so it overshoots by ~50 % whatever the integrator does. The
closing speed is therefore limited to the braking curve sqrt(2 f a_avail |e|) (the speed from which
the fraction f of the available deceleration stops the vehicle exactly at the reference; f < 1
leaves margin for the attitude and motor lag), with a_avail = g − f_min/m (approaching from below),
f_max/m − g (from above), g tan(max_tilt) horizontally (a vector limit on x/y). Small errors
(|e| < 2 f a_avail (kd/kp)², 0.5 m vertically, 2 m horizontally by default) keep the LQR law
exactly; while the curve limits an axis its integral is frozen (the loop is saturated there).
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from flightwind_ros.core.params import ConfigError, Param

LQR_POSITION_PARAMS = [
    Param("position.rate_hz", 100.0, "position-loop sample rate", "Hz", min=1.0, max=2000.0),
    Param("position.q_position", [25.0, 25.0, 1000.0],
          "Q weight of the position error x, y, z (Bryson: 1/(max error)^2)", "1/m^2", length=3, min=0.0),
    Param("position.q_velocity", [1.0, 1.0, 10.0], "Q weight of the velocity error", "s^2/m^2", length=3, min=0.0),
    Param("position.q_integral", [10.0, 10.0, 1000.0], "Q weight of the integrated position error",
          "1/(m^2 s^2)", length=3, min=0.0),
    Param("position.r_acceleration", [1.0, 1.0, 1.0], "R weight of the acceleration command (1/(max accel)^2)",
          "s^4/m^2", length=3, min=0.0, min_exclusive=True),
    Param("position.max_real_part", -0.5, "closed-loop eigenvalues must have real part <= this", "1/s", max=0.0),
    Param("position.max_tilt_deg", 35.0, "tilt limit of the commanded thrust vector", "deg", min=1.0, max=80.0),
    Param("position.thrust_margin", 0.9,
          "fraction of the total available thrust the position loop may command (rest kept for attitude)",
          "", min=0.3, max=1.0),
    Param("position.min_thrust_fraction", 0.1, "lowest collective thrust as a fraction of the weight", "",
          min=0.0, max=0.9),
    Param("position.integral_limit_m_s2", 3.0, "bound of the integral action per axis", "m/s^2", min=0.0),
    Param("position.anti_windup", "clamp", "integrator protection when the command saturates",
          choices=("clamp", "none")),
    Param("position.feedforward", True, "add the reference acceleration to the command"),
    Param("position.braking_fraction", 0.5,
          "braking curve: the proportional term never asks for a closing speed above sqrt(2 f a_avail |e|), "
          "a_avail the deceleration the thrust/tilt limits leave (f = this fraction; 0 = linear law only)",
          "", min=0.0, max=1.0),
]


def translational_model(n_axes: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of n stacked double integrators with integral state, x = [∫e, e, ė] per axis."""
    a1 = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
    b1 = np.array([[0.0], [0.0], [1.0]])
    return np.kron(np.eye(n_axes), a1), np.kron(np.eye(n_axes), b1)


def weights(p: Mapping) -> tuple[np.ndarray, np.ndarray]:
    """(Q, R) of the 9-state model from validated parameters."""
    q = []
    for i in range(3):
        q += [p["position.q_integral"][i], p["position.q_position"][i], p["position.q_velocity"][i]]
    return np.diag(q), np.diag(p["position.r_acceleration"])


def design(p: Mapping) -> dict:
    """LQR design: gain K (3×9), Riccati solution P, closed-loop eigenvalues; checks the eigenvalue bound."""
    # scipy's CARE solver directly (what control.lqr calls): the quad_controller node designs at start-up, and
    # importing python-control there cost it about 1 CPU s
    from scipy.linalg import solve_continuous_are

    a, b = translational_model()
    q, r = weights(p)
    try:
        s = solve_continuous_are(a, b, q, r)
        k = np.linalg.solve(r, b.T @ s)
    except Exception as exc:  # (A,B) is controllable, so this means a degenerate Q (e.g. all zero)
        raise ConfigError("position.q_position", p["position.q_position"],
                          f"LQR has no stabilising solution with these weights ({exc})") from None
    k = np.asarray(k)
    eig = np.linalg.eigvals(a - b @ k)
    bound = p["position.max_real_part"]
    worst = float(np.max(eig.real))
    if worst > bound:
        raise ConfigError("position.max_real_part", bound,
                          f"closed-loop eigenvalue with real part {worst:.4g} 1/s is slower than the bound; "
                          f"raise q_position/q_integral or lower r_acceleration (eigenvalues "
                          f"{np.round(np.sort_complex(eig), 3).tolist()})")
    gains = [(float(k[i, 3 * i]), float(k[i, 3 * i + 1]), float(k[i, 3 * i + 2])) for i in range(3)]
    return {"K": k, "P": np.asarray(s), "eigenvalues": eig, "A": a, "B": b, "Q": q, "R": r,
            "axis_gains": gains}


def axis_closed_loop(ki: float, kp: float, kd: float):
    """Transfer function p_ref -> p of one axis with an ideal inner loop (no feed-forward):
    (kp s + ki) / (s³ + kd s² + kp s + ki)."""
    import control

    return control.tf([kp, ki], [1.0, kd, kp, ki])


def quat_from_z_yaw(zx: float, zy: float, zz: float, yaw: float) -> tuple:
    """Unit quaternion (wxyz) whose body z axis is the unit vector (zx, zy, zz) and whose heading is ``yaw``."""
    cx, cy = math.cos(yaw), math.sin(yaw)
    # y_b = z × x_c / |z × x_c| with x_c = (cx, cy, 0)
    yx, yy, yz = -zz * cy, zz * cx, zx * cy - zy * cx
    n = math.sqrt(yx * yx + yy * yy + yz * yz)
    if n < 1e-9:  # thrust axis horizontal along the heading: degenerate, keep y horizontal
        yx, yy, yz, n = -cy, cx, 0.0, 1.0
    yx, yy, yz = yx / n, yy / n, yz / n
    xx, xy, xz = yy * zz - yz * zy, yz * zx - yx * zz, yx * zy - yy * zx
    # rotation matrix with columns x, y, z (m[r][c]: m00 = xx, m10 = xy, m01 = yx, ...) -> quaternion (Shepperd)
    tr = xx + yy + zz
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (0.25 * s, (yz - zy) / s, (zx - xz) / s, (xy - yx) / s)
    elif xx > yy and xx > zz:
        s = 2.0 * math.sqrt(1.0 + xx - yy - zz)
        q = ((yz - zy) / s, 0.25 * s, (yx + xy) / s, (zx + xz) / s)
    elif yy > zz:
        s = 2.0 * math.sqrt(1.0 + yy - xx - zz)
        q = ((zx - xz) / s, (yx + xy) / s, 0.25 * s, (zy + yz) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + zz - xx - yy)
        q = ((xy - yx) / s, (zx + xz) / s, (zy + yz) / s, 0.25 * s)
    if q[0] < 0:
        q = (-q[0], -q[1], -q[2], -q[3])
    return q


class LQRPositionController:
    """Discrete position loop stepped at ``1/position.rate_hz``.

    :meth:`step` takes the state (floats, world ENU) and the reference and returns
    ``(thrust_n, qd)``: collective thrust (N) and desired attitude quaternion (wxyz).
    """

    def __init__(self, params: Mapping, mass_kg: float, gravity_m_s2: float, max_total_thrust_n: float):
        self.p = dict(params)
        self.design = design(self.p)
        self.gains = self.design["axis_gains"]
        self.dt_s = 1.0 / self.p["position.rate_hz"]
        self.mass_kg = mass_kg
        self.g = gravity_m_s2
        self.set_max_thrust(max_total_thrust_n)
        self.tan_tilt = math.tan(math.radians(self.p["position.max_tilt_deg"]))
        self.i_limit = self.p["position.integral_limit_m_s2"]
        self.clamp = self.p["position.anti_windup"] == "clamp"
        self.ff = 1.0 if self.p["position.feedforward"] else 0.0
        self.brake = self.p["position.braking_fraction"]
        self.reset()

    def set_max_thrust(self, max_total_thrust_n: float) -> None:
        """Update the thrust ceiling (it falls with the battery voltage)."""
        self.f_max = self.p["position.thrust_margin"] * max_total_thrust_n
        self.f_min = self.p["position.min_thrust_fraction"] * self.mass_kg * self.g

    def reset(self) -> None:
        """Zero the integrators."""
        self.integral = [0.0, 0.0, 0.0]  # ∫e dt per axis (m s)
        self.saturated = False
        self.a_cmd = (0.0, 0.0, 0.0)

    def _braking_curve(self, e, pterm) -> tuple:
        """Limit the proportional terms ``pterm`` (= kp e, m/s²) in place to kd × the braking-curve speed."""
        f = self.brake
        if f <= 0.0:
            return (False, False, False)
        m, g = self.mass_kg, self.g
        lim = [False, False, False]
        # vertical: e < 0 means below the reference, moving up, braked by cutting thrust
        ki, kp, kd = self.gains[2]
        if kp > 0 and kd > 0:
            a_av = (g - self.f_min / m) if e[2] < 0 else (self.f_max / m - g)
            if a_av > 0:
                c_max = math.sqrt(2.0 * f * a_av * abs(e[2]))
                if abs(pterm[2]) > kd * c_max:
                    pterm[2] = math.copysign(kd * c_max, e[2])
                    lim[2] = True
        # horizontal: one vector limit (keeps the direction of the error)
        kdx, kdy = self.gains[0][2], self.gains[1][2]
        if kdx > 0 and kdy > 0:
            cx, cy = pterm[0] / kdx, pterm[1] / kdy      # closing velocity asked by the P-term
            c = math.hypot(cx, cy)
            eh = math.hypot(e[0], e[1])
            c_max = math.sqrt(2.0 * f * g * self.tan_tilt * eh)
            if c > c_max:
                k = c_max / c
                pterm[0] *= k
                pterm[1] *= k
                lim[0] = lim[1] = True
        return tuple(lim)

    def step(self, pos, vel, q, ref_pos, ref_vel, ref_acc, ref_yaw: float) -> tuple:
        """One sample. ``pos, vel, ref_*`` are 3-sequences (m, m/s, m/s²), ``q`` the attitude (wxyz)."""
        m, g, dt = self.mass_kg, self.g, self.dt_s
        a = [0.0, 0.0, 0.0]
        e = [0.0, 0.0, 0.0]
        pterm = [0.0, 0.0, 0.0]
        for i in range(3):
            e[i] = pos[i] - ref_pos[i]
            pterm[i] = self.gains[i][1] * e[i]
        limited = self._braking_curve(e, pterm)
        for i in range(3):
            ki, kp, kd = self.gains[i]
            ed = vel[i] - ref_vel[i]
            a[i] = self.ff * ref_acc[i] - pterm[i] - kd * ed - ki * self.integral[i]
        # thrust vector and its saturation: vertical first, then tilt / magnitude
        fx, fy, fz = m * a[0], m * a[1], m * (a[2] + g)
        fz_s = min(max(fz, self.f_min), self.f_max)
        h = math.hypot(fx, fy)
        h_max = min(fz_s * self.tan_tilt, math.sqrt(max(self.f_max ** 2 - fz_s ** 2, 0.0)))
        scale = h_max / h if h > h_max else 1.0
        fxs, fys = fx * scale, fy * scale
        sat = (fxs != fx, fys != fy, fz_s != fz)
        self.saturated = any(sat)
        a_s = (fxs / m, fys / m, fz_s / m - g)
        self.a_cmd = a_s
        lim = self.i_limit
        for i in range(3):
            ki = self.gains[i][0]
            de = e[i] * dt
            if self.clamp and sat[i] and (-ki * de) * (a[i] - a_s[i]) > 0:
                continue  # integrating would push further into saturation
            if self.clamp and limited[i]:
                continue  # on the braking curve: the proportional term is saturated on this axis
            v = self.integral[i] + de
            if self.clamp and ki > 0:
                bound = lim / ki
                v = min(max(v, -bound), bound)
            self.integral[i] = v
        fn = math.sqrt(fxs * fxs + fys * fys + fz_s * fz_s)
        zx, zy, zz = fxs / fn, fys / fn, fz_s / fn
        qd = quat_from_z_yaw(zx, zy, zz, ref_yaw)
        # collective thrust: f projected on the current body z axis (never below f_min)
        qw, qx, qy, qz = q
        bzx = 2 * (qx * qz + qw * qy)
        bzy = 2 * (qy * qz - qw * qx)
        bzz = 1 - 2 * (qx * qx + qy * qy)
        thrust = max(fxs * bzx + fys * bzy + fz_s * bzz, self.f_min)
        return thrust, qd
