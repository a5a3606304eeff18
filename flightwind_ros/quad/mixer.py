"""Control allocation: collective thrust + body torque -> per-rotor thrust -> throttle.

The effectiveness matrix comes from the vehicle geometry (body FLU about the CG):
a rotor at (x_i, y_i) with thrust f_i along body z gives roll torque y_i f_i,
pitch torque -x_i f_i, and a reaction yaw torque -s_i (kq/k1) f_i (s_i = +1 spins
counter-clockwise seen from above; its drag torque turns the body clockwise)::

    [T, τx, τy, τz]ᵀ = M f,   f = M⁻¹ [T, τx, τy, τz]ᵀ   (4 rotors: M is square)

Desaturation keeps what matters most for staying upright (priority as in PX4's
multirotor mixer): (1) roll/pitch torque, (2) collective thrust, (3) yaw torque.
Yaw is scaled down first until the rotor thrusts fit [f_min, f_max]; if roll/pitch
alone do not fit at the commanded thrust, the collective is shifted (the least
shift that fits); only if the roll/pitch spread exceeds the whole range are
roll/pitch scaled. Per-rotor throttle from the steady motor model at the measured
battery voltage (:meth:`Vehicle.throttle_for_thrust`, written out in scalars here).
"""
from __future__ import annotations

import math

import numpy as np


class Mixer:
    """X (or any 4-rotor) mixer built from a :class:`~flightwind_ros.quad.vehicle.Vehicle`.

    ``engine="numba"`` (default when available) runs :func:`.control_kernels.mixer_mix` over
    :attr:`params_array` / :attr:`state_array`; ``"python"`` the readable :meth:`allocate` /
    :meth:`throttle_for_thrust` reference.
    """

    def __init__(self, vehicle, min_thrust_fraction: float = 0.02, engine: str | None = None):
        from flightwind_ros.quad import control_kernels as ck
        from flightwind_ros.quad.jit import check_engine

        pos = np.asarray(vehicle.rotor_positions_m, float)
        spin = np.asarray(vehicle.rotor_spin, float)
        if pos.shape != (4, 3):
            raise ValueError("the mixer handles 4 rotors")
        self.engine = check_engine(engine)
        c = vehicle.torque_coefficient / vehicle.k1
        self.M = np.vstack([np.ones(4), pos[:, 1], -pos[:, 0], -spin * c])
        self.Minv = np.linalg.inv(self.M)
        self._cols = [tuple(float(x) for x in self.Minv[i]) for i in range(4)]
        v = vehicle
        self.k1, self.k2 = v.k1, v.k2
        self.kq, self.kt, self.ke = v.torque_coefficient, v.kt_n_m_a, v.ke_v_s_rad
        self.r, self.i0 = v.resistance_ohm, v.no_load_current_a
        self.max_thrust_cap = v.max_thrust_n
        self.min_thrust_fraction = min_thrust_fraction
        self.params_array = np.array([x for col in self._cols for x in col]
                                     + [self.k1, self.k2, self.kq, self.kt, self.ke, self.r, self.i0])
        self.state_array = np.zeros(ck.MS_N)
        self.state_array[ck.MS_YAW] = 1.0
        self._kmix = ck.mixer_mix
        self._thr = np.zeros(4)
        self.set_voltage(v.nominal_voltage_v)

    # state views (public names)
    @property
    def v_batt(self) -> float:
        """Battery voltage used for the throttles (V)."""
        return float(self.state_array[0])

    @property
    def f_max(self) -> float:
        """Thrust ceiling per rotor at :attr:`v_batt` (N)."""
        return float(self.state_array[1])

    @property
    def f_min(self) -> float:
        """Idle thrust per rotor (N)."""
        return float(self.state_array[2])

    @property
    def saturated(self) -> bool:
        """The last allocation had to desaturate."""
        return bool(self.state_array[3] != 0.0)

    @saturated.setter
    def saturated(self, value) -> None:
        self.state_array[3] = 1.0 if value else 0.0

    @property
    def yaw_scale(self) -> float:
        """Fraction of the commanded yaw torque kept in the last allocation."""
        return float(self.state_array[4])

    @property
    def thrusts_n(self) -> tuple:
        """Per-rotor thrusts (N) of the last allocation."""
        return tuple(self.state_array[5:9].tolist())

    def max_rotor_thrust_n(self, v_batt: float) -> float:
        """Full-throttle steady thrust of one rotor at ``v_batt`` (scalar form of Vehicle.max_thrust_per_rotor_n)."""
        b = self.kt * self.ke / self.r
        c = self.kt * (v_batt / self.r - self.i0)
        if c <= 0:
            return 0.0
        w = (-b + math.sqrt(b * b + 4.0 * self.kq * c)) / (2.0 * self.kq)
        return min(self.k1 * w * w + self.k2 * w, self.max_thrust_cap)

    def set_voltage(self, v_batt: float) -> None:
        """Update the battery voltage used for throttles and the thrust ceiling."""
        st = self.state_array
        vb = max(v_batt, 1e-3)
        fm = self.max_rotor_thrust_n(vb)
        st[0] = vb
        st[1] = fm
        st[2] = self.min_thrust_fraction * fm

    def allocate(self, thrust_n: float, tx: float, ty: float, tz: float) -> tuple:
        """Per-rotor thrusts (N) within [f_min, f_max] after desaturation (readable reference)."""
        cols = self._cols
        rp = [cols[i][0] * thrust_n + cols[i][1] * tx + cols[i][2] * ty for i in range(4)]
        yw = [cols[i][3] * tz for i in range(4)]
        lo, hi = self.f_min, self.f_max
        sat = False
        mn, mx = min(rp), max(rp)
        spread = mx - mn
        if spread > hi - lo:
            # roll/pitch alone exceed the range: scale them about the mean, centre the collective
            sat = True
            mean = 0.25 * sum(rp)
            k = (hi - lo) / spread
            rp = [mean + (f - mean) * k for f in rp]
            mn, mx = min(rp), max(rp)
            shift = 0.5 * (lo + hi) - 0.5 * (mn + mx)
            rp = [f + shift for f in rp]
            yaw_scale = 0.0
        else:
            shift = 0.0
            if mn < lo:
                shift = lo - mn
            elif mx > hi:
                shift = hi - mx
            if shift != 0.0:
                sat = True
                rp = [f + shift for f in rp]
            # largest yaw fraction s in [0, 1] keeping every rotor inside [lo, hi]
            yaw_scale = 1.0
            for f, y in zip(rp, yw):
                if y > 0 and f + y > hi:
                    yaw_scale = min(yaw_scale, max(hi - f, 0.0) / y)
                elif y < 0 and f + y < lo:
                    yaw_scale = min(yaw_scale, max(f - lo, 0.0) / -y)
            if yaw_scale < 1.0:
                sat = True
        out = tuple(min(max(f + yaw_scale * y, lo), hi) for f, y in zip(rp, yw))
        st = self.state_array
        st[3] = 1.0 if sat else 0.0
        st[4] = yaw_scale
        st[5:9] = out
        return out

    def throttle_for_thrust(self, thrust_n: float) -> float:
        """Steady-state throttle for one rotor (same model as Vehicle.throttle_for_thrust), clipped to [0, 1]."""
        k1, k2 = self.k1, self.k2
        w = (-k2 + math.sqrt(k2 * k2 + 4.0 * k1 * max(thrust_n, 0.0))) / (2.0 * k1)
        i = self.kq * w * w / self.kt + self.i0
        u = (self.ke * w + self.r * i) / self.v_batt
        return 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)

    def mix(self, thrust_n: float, tx: float, ty: float, tz: float) -> list:
        """Throttles (4, in [0, 1]) for collective thrust (N) and body torque (N m)."""
        if self.engine == "numba":
            self._kmix(float(thrust_n), float(tx), float(ty), float(tz), self.params_array, self.state_array,
                       self._thr)
            return self._thr.tolist()
        f = self.allocate(thrust_n, tx, ty, tz)
        return [self.throttle_for_thrust(fi) for fi in f]

    def wrench(self, thrusts_n) -> np.ndarray:
        """[T, τx, τy, τz] produced by per-rotor thrusts (steady state)."""
        return self.M @ np.asarray(thrusts_n, float)
