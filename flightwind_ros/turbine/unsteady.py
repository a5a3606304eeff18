"""Unsteady rotor aerodynamics for time simulation: dynamic inflow, dynamic stall, torque low-pass.

:class:`UnsteadyRotorAero` marches the blade elements of every blade (B x elements, each blade at its
own azimuth, so shear and tilt give the 3P ripple) in time:

* **Dynamic inflow** -- Oye's two-time-constant filter on the induced velocities
  (Hansen, *Aerodynamics of Wind Turbines*, 2nd ed. 2008, sec. 10.1; Snel & Schepers 1995):

      H = W_qs + k tau1 dW_qs/dt,   W_int + tau1 dW_int/dt = H,   W + tau2 dW/dt = W_int
      tau1 = 1.1 / (1 - 1.3 min(a, 0.5)) * R / U,   tau2 = (0.39 - 0.26 (r/R)^2) tau1,   k = 0.6

  integrated exactly over a step for piecewise-constant H. The quasi-steady induced velocities
  W_qs = (a_qs U_x, a'_qs U_y) come from the same momentum relations as the steady solver
  (a = kappa/(1+kappa) or Buhl, a' = kappa'/(1-kappa'), Prandtl F), evaluated at the *current*
  inflow angle; so a constant input settles exactly on the steady BEM solution.
  With ``dynamic_inflow`` off the induction is the equilibrium one at every step (a full bracketed
  BEM solve per step, ~0.2 ms with the numba BEM backend, ~1.5 ms with numpy: use the table path
  :class:`~flightwind_ros.turbine.bem.AeroTable`
  when only quasi-steady loads are wanted).
* **Dynamic stall** -- Oye's model (Oye 1991; Hansen 2008 sec. 9.1): a separation function f with
  first-order lag ``df/dt = (f_st - f)/tau``, ``tau = stall_time_factor * c / W``, and
  ``Cl = Cl_st + (f - f_st)(Cl_inv - Cl_fs)`` (identical to Oye's f Cl_inv + (1-f) Cl_fs where the
  Kirchhoff relation holds, and exactly the static Cl in steady flow). ``Cl_inv = Cl_alpha (alpha - alpha0)``
  with alpha0 and Cl_alpha from the AD15 UA constants (alpha0, C_nalpha) when present.
  Beddoes-Leishman is not implemented (the AD15 constants are read and kept in ``Polar.ua``).
* **Torque low-pass** -- the seed's 10 Hz second-order Butterworth on aero torque and thrust
  (``scipy.signal.butter``, bilinear transform at the step), order and cut-off configurable, 0 = off.

Usage::

    aero = UnsteadyRotorAero.from_config(None)          # NREL 5-MW, switches from rotor.yaml
    aero.reset(wind_m_s=10.0, omega_rad_s=1.2, pitch_rad=0.0)   # steady initial state
    torque_nm, thrust_n = aero.step(0.01, wind_m_s, omega_rad_s, pitch_rad)

Cost per step (3 x 17 elements, numpy): ~0.1-0.2 ms, i.e. > 50x real time at 100 Hz on its own.
"""
from __future__ import annotations

import math

import numpy as np

from flightwind_ros.turbine.airfoil import GRID_STEP_DEG, AirfoilSet, zero_lift_alpha_and_slope
from flightwind_ros.turbine.bem import BladeElementMomentum


class OyeDynamicStall:
    """Oye dynamic stall on the lift of a set of elements (arrays of airfoil index and chord)."""

    def __init__(self, airfoils: AirfoilSet, af_index, chord_m, time_factor: float = 4.0):
        self.airfoils = airfoils
        self.af_index = np.asarray(af_index)
        self.chord_m = np.asarray(chord_m, dtype=float)
        self.time_factor = float(time_factor)
        n = len(airfoils)
        grid = airfoils.airfoils[0].alpha_grid_deg
        self._a0 = grid[0]
        self.fst = np.zeros((n, grid.size))
        self.dcl = np.zeros((n, grid.size))       # Cl_inv - Cl_fs
        for i, af in enumerate(airfoils.airfoils):
            self.fst[i], self.dcl[i] = _separation_tables(af)
        self.f = None

    def static_f(self, alpha_rad):
        """Steady separation function f_st at ``alpha_rad`` for each element."""
        return self._gather(self.fst, alpha_rad)

    def _gather(self, table, alpha_rad):
        deg = (np.degrees(alpha_rad) + 180.0) % 360.0 - 180.0
        x = (deg - self._a0) * (1.0 / GRID_STEP_DEG)
        i = np.minimum(x.astype(np.intp), table.shape[1] - 2)
        w = x - i
        t0 = table[self.af_index, i]
        return t0 + w * (table[self.af_index, i + 1] - t0)

    def reset(self, alpha_rad):
        """Start in steady flow at ``alpha_rad``."""
        self.f = self.static_f(alpha_rad)

    def step(self, dt_s: float, alpha_rad, w_rel_m_s, cl_static, index=None):
        """Advance f over ``dt_s`` and return the dynamic Cl for the elements.

        ``index`` = (i, w) grid position of ``alpha_rad`` if the caller already has it.
        """
        if index is None:
            fst = self.static_f(alpha_rad)
            dcl = self._gather(self.dcl, alpha_rad)
        else:
            i, w = index
            f0 = self.fst[self.af_index, i]
            fst = f0 + w * (self.fst[self.af_index, i + 1] - f0)
            d0 = self.dcl[self.af_index, i]
            dcl = d0 + w * (self.dcl[self.af_index, i + 1] - d0)
        if self.f is None:
            self.f = fst.copy()
        self.f = fst + (self.f - fst) * np.exp((-dt_s / self.time_factor) * w_rel_m_s / self.chord_m)
        return cl_static + (self.f - fst) * dcl


def _separation_tables(airfoil):
    """(f_st, Cl_inv - Cl_fs) on the airfoil's alpha grid (Kirchhoff inversion of the static Cl)."""
    a_deg = airfoil.alpha_grid_deg
    cl = airfoil.cl_grid
    alpha0, slope = zero_lift_alpha_and_slope(airfoil)
    n = a_deg.size
    if slope <= 0.0:
        return np.zeros(n), np.zeros(n)
    cl_inv = slope * (np.radians(a_deg) - alpha0)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(np.abs(cl_inv) > 1e-9, cl / cl_inv, 1.0)
    f = np.clip(2.0 * np.sqrt(np.clip(ratio, 0.0, None)) - 1.0, 0.0, 1.0) ** 2
    # beyond the first fully separated angle on either side of alpha0 the flow stays separated
    k0 = int(np.argmin(np.abs(np.radians(a_deg) - alpha0)))
    up = np.nonzero(f[k0:] <= 0.0)[0]
    if up.size:
        f[k0 + up[0]:] = 0.0
    down = np.nonzero(f[:k0 + 1][::-1] <= 0.0)[0]
    if down.size:
        f[:k0 - down[0] + 1] = 0.0
    with np.errstate(divide="ignore", invalid="ignore"):
        cl_fs = np.where(f < 0.999, (cl - cl_inv * f) / (1.0 - f), 0.5 * cl_inv)
    return f, cl_inv - cl_fs


class ButterworthLowPass:
    """Discrete Butterworth low-pass (scipy.signal.butter, bilinear), scalar in, scalar out.

    Coefficients are recomputed when the step changes; a cut-off at or above Nyquist passes through.
    """

    def __init__(self, cutoff_hz: float, order: int = 2):
        self.cutoff_hz = float(cutoff_hz)
        self.order = int(order)
        self._dt = None
        self._sos = None
        self._z = None
        self._y0 = 0.0

    def reset(self, value: float) -> None:
        """Set the filter in steady state at ``value``."""
        self._y0 = float(value)
        self._z = None

    def __call__(self, dt_s: float, x: float) -> float:
        if self.cutoff_hz <= 0.0 or self.cutoff_hz >= 0.5 / dt_s:
            return x
        if dt_s != self._dt:
            from scipy.signal import butter, sosfilt_zi

            self._sos = butter(self.order, self.cutoff_hz, fs=1.0 / dt_s, output="sos").tolist()
            zi = sosfilt_zi(np.asarray(self._sos))
            self._zi_unit = zi.tolist()
            self._dt = dt_s
            if self._z is not None:
                self._y0 = self._last
            self._z = None
        if self._z is None:
            self._z = [[z[0] * self._y0, z[1] * self._y0] for z in self._zi_unit]
        y = x
        for (b0, b1, b2, _a0, a1, a2), z in zip(self._sos, self._z):
            out = b0 * y + z[0]
            z[0] = b1 * y - a1 * out + z[1]
            z[1] = b2 * y - a2 * out
            y = out
        self._last = y
        return y


class UnsteadyRotorAero:
    """Time-marching rotor aerodynamics (see module docstring). SI units; angles in rad."""

    def __init__(self, rotor: BladeElementMomentum, dynamic_inflow: bool | None = None,
                 dynamic_stall: str | None = None, torque_filter_hz: float | None = None,
                 filter_order: int | None = None, oye_k: float | None = None,
                 stall_time_factor: float | None = None, yaw_rad: float = 0.0):
        p = rotor.params
        self.rotor = rotor
        self.dynamic_inflow = p["unsteady.dynamic_inflow"] if dynamic_inflow is None else bool(dynamic_inflow)
        self.dynamic_stall = p["unsteady.dynamic_stall"] if dynamic_stall is None else dynamic_stall
        if self.dynamic_stall not in ("oye", "none"):
            raise ValueError(f"dynamic_stall = {self.dynamic_stall!r}: expected 'oye' or 'none'")
        self.oye_k = p["unsteady.oye_k"] if oye_k is None else float(oye_k)
        fc = p["unsteady.torque_filter_hz"] if torque_filter_hz is None else float(torque_filter_hz)
        order = p["unsteady.torque_filter_order"] if filter_order is None else int(filter_order)
        self.torque_filter = ButterworthLowPass(fc, order)
        self.thrust_filter = ButterworthLowPass(fc, order)
        self.yaw_rad = float(yaw_rad)
        B, E = rotor.B, rotor._r.size
        self._shape = (B, E)
        self._blade_offsets = 2.0 * math.pi * np.arange(B) / B
        self._af = np.broadcast_to(rotor._af, (B, E))
        self._sig = np.broadcast_to(rotor._sigma_p, (B, E))
        self._r = np.broadcast_to(rotor._r, (B, E))
        self._chord = np.broadcast_to(rotor._chord, (B, E))
        self._tau2_shape = 0.39 - 0.26 * (rotor._r / rotor.tip_radius_m) ** 2
        tf = p["unsteady.stall_time_factor"] if stall_time_factor is None else float(stall_time_factor)
        self.stall = OyeDynamicStall(rotor.airfoils, self._af, self._chord, tf)
        self._cc = math.cos(rotor.precone_rad)
        self._w_thrust = rotor._w * self._cc
        self._w_torque = rotor._w * rotor._r * self._cc
        hb = 0.5 * rotor.B
        r = self._r
        exps = []
        if p["tip_loss"]:
            exps.append(-hb * (rotor.tip_radius_m - r) / r)
        if p["hub_loss"]:
            exps.append(-hb * (r - rotor.hub_radius_m) / rotor.hub_radius_m)
        self._loss_exp = exps[0] if exps else None
        self._loss_exp2 = exps[1] if len(exps) > 1 else None
        self._reverse_possible = True
        self.azimuth_rad = 0.0
        self.time_s = 0.0
        self._initialised = False
        self.last = {}

    @classmethod
    def from_config(cls, path=None, **kw) -> "UnsteadyRotorAero":
        """Build from a rotor.yaml (None = shipped NREL 5-MW); keyword switches override the file."""
        return cls(BladeElementMomentum.from_config(path), **kw)

    # ---------------------------------------------------------------- helpers
    def _inflow(self, wind, omega):
        az = self.azimuth_rad + self._blade_offsets
        vx, vy = self.rotor.inflow(wind, omega, az, self.yaw_rad)
        return np.broadcast_to(vx, self._shape), np.broadcast_to(vy, self._shape)

    def _quasi_steady(self, phi, cl, cd, vx, vy):
        """Quasi-steady induction factors (a, a') at inflow angle ``phi`` (same relations as bem.py)."""
        p = self.rotor.params
        sphi, cphi = np.sin(phi), np.cos(phi)
        if p["drag_in_induction"]:
            cn = cl * cphi + cd * sphi
            ct = cl * sphi - cd * cphi
        else:
            cn, ct = cl * cphi, cl * sphi
        inv_s = 1.0 / np.maximum(np.abs(sphi), 1e-6)
        if self._loss_exp is not None:
            F = (2.0 / math.pi) * np.arccos(np.exp(self._loss_exp * inv_s))
            if self._loss_exp2 is not None:
                F *= (2.0 / math.pi) * np.arccos(np.exp(self._loss_exp2 * inv_s))
            F = np.maximum(F, 1e-4)
        else:
            F = 1.0
        k = self._sig * cn * (inv_s * inv_s) / (4.0 * F)
        a = k / (1.0 + k)
        if p["high_induction"] and np.any(k > 2.0 / 3.0):
            Fk = 2.0 * F * k
            g1 = Fk - (10.0 / 9.0 - F)
            sg2 = np.sqrt(np.maximum(Fk - (4.0 / 3.0 - F) * F, 1e-30))
            g3 = Fk - (25.0 / 9.0 - 2.0 * F)
            small = np.abs(g3) < 1e-6
            a_b = np.where(small, 1.0 - 0.5 / sg2, (g1 - sg2) / np.where(small, 1.0, g3))
            a = np.where(k > 2.0 / 3.0, a_b, a)
        a = np.clip(np.where(phi > 0.0, a, 0.0), -0.5, 0.95)
        if p["wake_rotation"]:
            kp = self._sig * ct * inv_s / (4.0 * F * np.where(np.abs(cphi) > 1e-6, cphi, 1e-6))
            ap = np.clip(kp / (1.0 - np.minimum(kp, 0.9)), -0.5, 2.0)
        else:
            ap = 0.0 * a
        return a, ap

    def _loads(self, phi, alpha, cl, cd, w2):
        q = 0.5 * self.rotor.rho * w2 * self._chord
        sphi, cphi = np.sin(phi), np.cos(phi)
        np_ = (cl * cphi + cd * sphi) * q
        tp_ = (cl * sphi - cd * cphi) * q
        thrust = float(np.sum(np_ @ self._w_thrust))
        torque = float(np.sum(tp_ @ self._w_torque))
        return torque, thrust, np_, tp_

    # ---------------------------------------------------------------- public
    def reset(self, wind_m_s: float, omega_rad_s: float, pitch_rad: float, azimuth_rad: float = 0.0):
        """Start from the steady (equilibrium) solution at these inputs; returns (torque, thrust)."""
        self.azimuth_rad = float(azimuth_rad)
        self.time_s = 0.0
        vx, vy = self._inflow(wind_m_s, omega_rad_s)
        theta = self.rotor._twist + pitch_rad
        el = self.rotor._solve_elements(vx, vy, np.broadcast_to(theta, self._shape), omega_rad_s != 0.0)
        self._w = np.stack((el["a"] * vx, el["ap"] * vy))
        self._w_int = self._w.copy()
        self._w_qs = self._w.copy()
        self.stall.reset(el["alpha"])
        w2 = (vx - self._wa) ** 2 + (vy + self._wt) ** 2
        torque, thrust, _, _ = self._loads(el["phi"], el["alpha"], el["cl"], el["cd"], w2)
        self.torque_filter.reset(torque)
        self.thrust_filter.reset(thrust)
        self._initialised = True
        self.last = dict(torque_nm=torque, thrust_n=thrust, torque_unfiltered_nm=torque,
                         thrust_unfiltered_n=thrust, a=el["a"], alpha_rad=el["alpha"])
        return torque, thrust

    def step(self, dt_s: float, wind_m_s: float, omega_rad_s: float, pitch_rad: float):
        """Advance ``dt_s`` with hub wind [m/s], rotor speed [rad/s], pitch [rad]; return (torque N m, thrust N)."""
        if not self._initialised:
            self.reset(wind_m_s, omega_rad_s, pitch_rad)
        if not (dt_s > 0.0) or not all(map(math.isfinite, (wind_m_s, omega_rad_s, pitch_rad))):
            raise ValueError(f"step: need dt_s > 0 and finite inputs (dt {dt_s}, wind {wind_m_s}, "
                             f"omega {omega_rad_s}, pitch {pitch_rad})")
        rot = self.rotor
        self.azimuth_rad = (self.azimuth_rad + omega_rad_s * dt_s) % (2.0 * math.pi)
        self.time_s += dt_s
        vx, vy = self._inflow(wind_m_s, omega_rad_s)
        theta = rot._twist + pitch_rad
        if self.dynamic_inflow:
            ux = vx - self._wa
            uy = vy + self._wt
            phi = np.arctan2(ux, uy)
            alpha = phi - theta
            af = rot.airfoils
            x = (((alpha * (180.0 / math.pi) + 180.0) % 360.0) - 180.0 - af.a0_deg) * (1.0 / GRID_STEP_DEG)
            i = np.minimum(x.astype(np.intp), af.cl.shape[1] - 2)
            wgt = x - i
            c0 = af.cl[self._af, i]
            cl_st = c0 + wgt * (af.cl[self._af, i + 1] - c0)
            d0 = af.cd[self._af, i]
            cd = d0 + wgt * (af.cd[self._af, i + 1] - d0)
            index = (i, wgt)
            w2 = ux * ux + uy * uy
        else:
            el = rot._solve_elements(vx, vy, np.broadcast_to(theta, self._shape), omega_rad_s != 0.0)
            phi, alpha, cl_st, cd = el["phi"], el["alpha"], el["cl"], el["cd"]
            self._wa, self._wt = el["a"] * vx, el["ap"] * vy
            w2 = (vx - self._wa) ** 2 + (vy + self._wt) ** 2
            index = None
        if self.dynamic_stall == "oye":
            cl = self.stall.step(dt_s, alpha, np.sqrt(w2), cl_st, index)
        else:
            cl = cl_st
        torque, thrust, np_, tp_ = self._loads(phi, alpha, cl, cd, w2)
        if self.dynamic_inflow:
            self._advance_inflow(dt_s, wind_m_s, phi, cl, cd, vx, vy)
        tq = self.torque_filter(dt_s, torque)
        th = self.thrust_filter(dt_s, thrust)
        self.last = dict(torque_nm=tq, thrust_n=th, torque_unfiltered_nm=torque, thrust_unfiltered_n=thrust,
                         a=self._wa / np.where(vx != 0, vx, 1.0), alpha_rad=alpha)
        return tq, th

    def _advance_inflow(self, dt, wind, phi, cl, cd, vx, vy):
        a_qs, ap_qs = self._quasi_steady(phi, cl, cd, vx, vy)
        if self._reverse_possible:
            ok = (vx > 0.0) & (vy > 0.0)
            a_qs, ap_qs = np.where(ok, a_qs, 0.0), np.where(ok, ap_qs, 0.0)
        qs = np.stack((a_qs * vx, ap_qs * vy))            # (2, B, E): axial, tangential induced velocity
        u = max(abs(wind), 0.1)
        a_loc = np.clip(self._w[0] / np.where(vx > 0, vx, 1.0), 0.0, 0.5)
        tau1 = (1.1 * self.rotor.tip_radius_m / u) / (1.0 - 1.3 * a_loc)
        e1 = np.exp(-dt / tau1)
        e2 = np.exp(-dt / (self._tau2_shape * tau1))
        h = qs + (self.oye_k / dt) * tau1 * (qs - self._w_qs)
        self._w_int = h + (self._w_int - h) * e1
        self._w = self._w_int + (self._w - self._w_int) * e2
        self._w_qs = qs

    # induced-velocity views (m/s) used by step()
    @property
    def _wa(self):
        return self._w[0]

    @_wa.setter
    def _wa(self, value):
        self._w[0] = value

    @property
    def _wt(self):
        return self._w[1]

    @_wt.setter
    def _wt(self, value):
        self._w[1] = value
