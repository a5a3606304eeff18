"""The quadrotor plant: motors + battery + 6-DOF rigid body, integrated together with RK4.

State (18, SI): world ENU position p and velocity v of the CG, attitude quaternion
q (wxyz, body FLU -> world ENU), body rate ω (FLU), four rotor speeds Ω (rad/s,
magnitudes; direction from ``rotors.spin``) and the battery state of charge.

Inputs per step (held over the step): throttle u ∈ [0, 1] per rotor (values outside are
clipped and flagged in :attr:`QuadrotorPlant.motor_saturated`), passed through the ESC model
(:mod:`.esc`: latency, update rate, idle, spin-up/down filter; off by default) to the motor duty,
and the wind velocity (world ENU, m/s) at the vehicle — the plant never owns a wind model.

Each rotor integrates its *true* constants sᵢ k1, sᵢ k2, sᵢ kq (``motor.constant_scale``,
:meth:`.Vehicle.true_rotor_coefficients`); every other consumer of the vehicle (controller, mixer, trim) keeps
the nominal ones, so a scale ≠ 1 is a motor/propeller mismatch the flight code does not know about.
Faults (:meth:`QuadrotorPlant.set_faults`, from :mod:`.faults`) scale each rotor's thrust, drag torque and
duty and the pack's open-circuit voltage and resistance on top of that.

The right-hand side is hand-fused scalar Python (see ``docs/quad_plant.md``): numpy calls
on 3-vectors cost microseconds each, which would make one 1 kHz step ~150 µs. The same
equations written with the readable numpy models (:mod:`.motor`, :mod:`.battery`,
:mod:`.environment`, :mod:`.body`) are :func:`reference_derivative` (nominal rotor constants only); the tests
check the two agree.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from flightwind_ros.core.errors import SimulationError
from flightwind_ros.core.rotations import from_euler
from flightwind_ros.quad.esc import Esc
from flightwind_ros.quad.rotor_aero import in_vortex_ring, inflow_thrust
from flightwind_ros.quad.vehicle import Vehicle

STATE_NAMES = ("position_x_m", "position_y_m", "position_z_m",
               "velocity_x_m_s", "velocity_y_m_s", "velocity_z_m_s",
               "quaternion_w", "quaternion_x", "quaternion_y", "quaternion_z",
               "omega_x_rad_s", "omega_y_rad_s", "omega_z_rad_s",
               "rotor1_speed_rad_s", "rotor2_speed_rad_s", "rotor3_speed_rad_s", "rotor4_speed_rad_s",
               "battery_soc")
N_STATE = len(STATE_NAMES)

_OCV_TABLE_N = 1000        # OCV(SoC) resampled on a uniform grid: O(1) lookup in the hot loop
_FRICTION_RAMP_RAD_S = 5.0  # no-load friction torque ramps in over 0..5 rad/s (no stick-slip chatter)
_QUAT_DRIFT_LIMIT = 1e-3    # |q| − 1 after one RK4 step beyond this means the integration blew up


#: the healthy plant: (thrust factor x4, drag-torque factor x4, drive factor x4, OCV factor, resistance factor)
NO_FAULTS = (1.0,) * 14


def make_rhs(veh: Vehicle, faults: Sequence[float] = NO_FAULTS):
    """Return ``f(s, u0, u1, u2, u3, wind_x, wind_y, wind_z, aux, gust) -> ds`` for vehicle ``veh``.

    ``faults`` (layout :data:`NO_FAULTS`, see :meth:`QuadrotorPlant.set_faults`) scales each rotor's thrust,
    drag torque and motor duty, the pack's open-circuit voltage and its internal resistance.

    ``gust`` is the angular velocity of the air (world ENU, rad/s: Dryden p, q, r); the rotors see the air move
    across the disks as the body's rate relative to it, ω − Rᵀ gust (differential axial inflow).

    ``s`` is an 18-tuple of floats. With ``aux=True`` it returns ``(ds, outputs)`` where outputs
    = (battery voltage, battery current, specific force body x/y/z, thrust-saturated flags x4,
    number of feet in contact, number of rotors in the vortex-ring band).
    """
    P = veh.params
    m = veh.total_mass_kg
    inv_m = 1.0 / m
    g = veh.gravity_m_s2
    I = veh.inertia_kg_m2
    Ii = np.linalg.inv(I)
    i00, i01, i02, i10, i11, i12, i20, i21, i22 = (float(x) for x in I.ravel())
    j00, j01, j02, j10, j11, j12, j20, j21, j22 = (float(x) for x in Ii.ravel())
    (x0, y0, z0), (x1, y1, z1), (x2, y2, z2), (x3, y3, z3) = (tuple(map(float, r)) for r in veh.rotor_positions_m)
    s0, s1, s2, s3 = (float(s) for s in veh.rotor_spin)
    tmax = veh.max_thrust_n
    _, kv, cm = veh.inflow_coefficients()
    # per-rotor true constants (motor.constant_scale): the controller's nominal k1, k2, kq are not used here
    (kth0, kth1, kth2, kth3), (k20, k21, k22, k23), (kq0, kq1, kq2, kq3) = (
        tuple(float(c) for c in a) for a in veh.true_rotor_coefficients())
    vrs_on = float(P["prop.vortex_ring_onset_ratio"])
    ke, kt, rm, jr, i0 = veh.ke_v_s_rad, veh.kt_n_m_a, veh.resistance_ohm, veh.rotor_inertia_kg_m2, veh.no_load_current_a
    wf = _FRICTION_RAMP_RAD_S
    inv_rm, inv_jr, inv_wf = 1.0 / rm, 1.0 / jr, 1.0 / wf
    fth0, fth1, fth2, fth3 = (float(f) for f in faults[0:4])
    fq0, fq1, fq2, fq3 = (float(f) for f in faults[4:8])
    fd0, fd1, fd2, fd3 = (float(f) for f in faults[8:12])
    kq0, kq1, kq2, kq3 = kq0 * fq0, kq1 * fq1, kq2 * fq2, kq3 * fq3
    rb = float(P["battery.resistance_ohm"]) * float(faults[13])
    cells = float(P["battery.cells"]) * float(faults[12])
    grid = np.linspace(0.0, 1.0, _OCV_TABLE_N + 1)
    table = [cells * float(v) for v in np.interp(grid, P["battery.soc_grid"], P["battery.cell_ocv_v"])]
    table.append(table[-1])
    n_tab = float(_OCV_TABLE_N)
    cap_as = float(P["battery.capacity_ah"]) * 3600.0
    i_aux = float(P["battery.avionics_current_a"])
    half_rho = 0.5 * veh.air_density_kg_m3
    cdx, cdy, cdz = (half_rho * float(c) for c in P["drag.cda_m2"])
    crd = float(P["rotors.drag_coefficient_n_s_m_rad"])
    ge_on = bool(P["ground_effect.enabled"])
    rr = veh.rotor_radius_m
    ge_c = rr / 4.0
    ge_hmin = float(P["ground_effect.min_height_over_radius"]) * rr
    reach_r = max(float(np.linalg.norm(r)) for r in veh.rotor_positions_m)
    ge_zone = 30.0 * rr + reach_r   # beyond: factor - 1 < 7e-5, skipped
    feet = [tuple(map(float, c)) for c in veh.contact_points_m]
    reach_c = max(float(np.linalg.norm(c)) for c in veh.contact_points_m)
    kc = float(P["ground.stiffness_n_m"])
    cc = float(P["ground.damping_n_s_m"])
    mu = float(P["ground.friction_coefficient"])
    veps = float(P["ground.slip_velocity_m_s"])
    sqrt = math.sqrt

    def rhs(s, u0, u1, u2, u3, wnx, wny, wnz, aux=False, gust=(0.0, 0.0, 0.0)):
        (px, py, pz, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz, o0, o1, o2, o3, soc) = s
        u0, u1, u2, u3 = u0 * fd0, u1 * fd1, u2 * fd2, u3 * fd3
        # rotation matrix body -> world
        xx, yy, zz = qx * qx, qy * qy, qz * qz
        xy, xz, yz = qx * qy, qx * qz, qy * qz
        wxq, wyq, wzq = qw * qx, qw * qy, qw * qz
        r00 = 1.0 - 2.0 * (yy + zz); r01 = 2.0 * (xy - wzq); r02 = 2.0 * (xz + wyq)
        r10 = 2.0 * (xy + wzq); r11 = 1.0 - 2.0 * (xx + zz); r12 = 2.0 * (yz - wxq)
        r20 = 2.0 * (xz - wyq); r21 = 2.0 * (yz + wxq); r22 = 1.0 - 2.0 * (xx + yy)
        # battery terminal voltage: v = ocv - rb * (sum u_i i_i + i_aux), i_i = (u_i v - ke o_i)/rm
        sc = soc * n_tab
        if sc <= 0.0:
            ocv = table[0]
        elif sc >= n_tab:
            ocv = table[-1]
        else:
            k = int(sc)
            ocv = table[k] + (sc - k) * (table[k + 1] - table[k])
        a = (u0 * u0 + u1 * u1 + u2 * u2 + u3 * u3) * inv_rm
        b = ke * (u0 * o0 + u1 * o1 + u2 * o2 + u3 * o3) * inv_rm
        vb = (ocv + rb * (b - i_aux)) / (1.0 + rb * a)
        c0 = (u0 * vb - ke * o0) * inv_rm
        c1 = (u1 * vb - ke * o1) * inv_rm
        c2 = (u2 * vb - ke * o2) * inv_rm
        c3 = (u3 * vb - ke * o3) * inv_rm
        ib = u0 * c0 + u1 * c1 + u2 * c2 + u3 * c3 + i_aux
        # motor torques (no-load friction ramps in from standstill) and rotor accelerations
        t0 = kt * (c0 - (i0 if o0 >= wf else i0 * o0 * inv_wf))
        t1 = kt * (c1 - (i0 if o1 >= wf else i0 * o1 * inv_wf))
        t2 = kt * (c2 - (i0 if o2 >= wf else i0 * o2 * inv_wf))
        t3 = kt * (c3 - (i0 if o3 >= wf else i0 * o3 * inv_wf))
        d0 = (t0 - kq0 * o0 * o0) * inv_jr
        d1 = (t1 - kq1 * o1 * o1) * inv_jr
        d2 = (t2 - kq2 * o2 * o2) * inv_jr
        d3 = (t3 - kq3 * o3 * o3) * inv_jr
        if o0 <= 0.0 and d0 < 0.0:
            d0 = 0.0
        if o1 <= 0.0 and d1 < 0.0:
            d1 = 0.0
        if o2 <= 0.0 and d2 < 0.0:
            d2 = 0.0
        if o3 <= 0.0 and d3 < 0.0:
            d3 = 0.0
        # air-relative velocity of the CG in body axes (wind is world ENU)
        ax_ = vx - wnx
        ay_ = vy - wny
        az_ = vz - wnz
        bx = r00 * ax_ + r10 * ay_ + r20 * az_
        by = r01 * ax_ + r11 * ay_ + r21 * az_
        bz = r02 * ax_ + r12 * ay_ + r22 * az_
        # thrust from the axial inflow at each rotor (climb speed bz + ((ω − ω_air) × r)_z), saturation,
        # ground effect; ω_air is the angular gust in body axes
        gx, gy, gz = gust
        rx = wx - (r00 * gx + r10 * gy + r20 * gz)
        ry = wy - (r01 * gx + r11 * gy + r21 * gz)
        va0 = bz + rx * y0 - ry * x0
        va1 = bz + rx * y1 - ry * x1
        va2 = bz + rx * y2 - ry * x2
        va3 = bz + rx * y3 - ry * x3
        T0 = fth0 * (inflow_thrust(o0, va0, kth0, kv, cm) + k20 * o0)
        T1 = fth1 * (inflow_thrust(o1, va1, kth1, kv, cm) + k21 * o1)
        T2 = fth2 * (inflow_thrust(o2, va2, kth2, kv, cm) + k22 * o2)
        T3 = fth3 * (inflow_thrust(o3, va3, kth3, kv, cm) + k23 * o3)
        sat0 = T0 > tmax
        sat1 = T1 > tmax
        sat2 = T2 > tmax
        sat3 = T3 > tmax
        if sat0:
            T0 = tmax
        if sat1:
            T1 = tmax
        if sat2:
            T2 = tmax
        if sat3:
            T3 = tmax
        if ge_on and pz < ge_zone and r22 > 0.0:
            h = pz + r20 * x0 + r21 * y0 + r22 * z0
            h = ge_c / (h if h > ge_hmin else ge_hmin)
            T0 /= 1.0 - h * h
            h = pz + r20 * x1 + r21 * y1 + r22 * z1
            h = ge_c / (h if h > ge_hmin else ge_hmin)
            T1 /= 1.0 - h * h
            h = pz + r20 * x2 + r21 * y2 + r22 * z2
            h = ge_c / (h if h > ge_hmin else ge_hmin)
            T2 /= 1.0 - h * h
            h = pz + r20 * x3 + r21 * y3 + r22 * z3
            h = ge_c / (h if h > ge_hmin else ge_hmin)
            T3 /= 1.0 - h * h
        thrust = T0 + T1 + T2 + T3
        # aerodynamic drag (body axes): body quadratic drag + rotor H-force
        sp = sqrt(bx * bx + by * by + bz * bz)
        rd = crd * (o0 + o1 + o2 + o3)
        fbx = -(cdx * sp + rd) * bx
        fby = -(cdy * sp + rd) * by
        fbz = thrust - cdz * sp * bz
        fx = r00 * fbx + r01 * fby + r02 * fbz
        fy = r10 * fbx + r11 * fby + r12 * fbz
        fz = r20 * fbx + r21 * fby + r22 * fbz
        # torques (body): thrust moments, motor reaction (−spin · motor torque), rotor gyroscopics
        hr = jr * (s0 * o0 + s1 * o1 + s2 * o2 + s3 * o3)
        tx = y0 * T0 + y1 * T1 + y2 * T2 + y3 * T3 - wy * hr
        ty = -(x0 * T0 + x1 * T1 + x2 * T2 + x3 * T3) + wx * hr
        tz = -(s0 * t0 + s1 * t1 + s2 * t2 + s3 * t3)
        ncont = 0
        if pz < reach_c:
            for (cx, cy, cz) in feet:
                hz = pz + r20 * cx + r21 * cy + r22 * cz
                if hz >= 0.0:
                    continue
                ncont += 1
                # foot velocity v + R (ω × c)
                ox = wy * cz - wz * cy
                oy = wz * cx - wx * cz
                oz = wx * cy - wy * cx
                fvx = vx + r00 * ox + r01 * oy + r02 * oz
                fvy = vy + r10 * ox + r11 * oy + r12 * oz
                fvz = vz + r20 * ox + r21 * oy + r22 * oz
                fn = -kc * hz - cc * fvz
                if fn <= 0.0:
                    continue
                vt = sqrt(fvx * fvx + fvy * fvy)
                kf = mu * fn / (vt if vt > veps else veps)
                gx = -kf * fvx
                gy = -kf * fvy
                fx += gx
                fy += gy
                fz += fn
                # torque c × (Rᵀ F)
                lx = r00 * gx + r10 * gy + r20 * fn
                ly = r01 * gx + r11 * gy + r21 * fn
                lz = r02 * gx + r12 * gy + r22 * fn
                tx += cy * lz - cz * ly
                ty += cz * lx - cx * lz
                tz += cx * ly - cy * lx
        # Euler's equation  I ω̇ = τ − ω × (I ω)
        hx = i00 * wx + i01 * wy + i02 * wz
        hy = i10 * wx + i11 * wy + i12 * wz
        hz_ = i20 * wx + i21 * wy + i22 * wz
        ex = tx - (wy * hz_ - wz * hy)
        ey = ty - (wz * hx - wx * hz_)
        ez = tz - (wx * hy - wy * hx)
        ds = (vx, vy, vz,
              fx * inv_m, fy * inv_m, fz * inv_m - g,
              -0.5 * (qx * wx + qy * wy + qz * wz),
              0.5 * (qw * wx + qy * wz - qz * wy),
              0.5 * (qw * wy - qx * wz + qz * wx),
              0.5 * (qw * wz + qx * wy - qy * wx),
              j00 * ex + j01 * ey + j02 * ez,
              j10 * ex + j11 * ey + j12 * ez,
              j20 * ex + j21 * ey + j22 * ez,
              d0, d1, d2, d3,
              -ib / cap_as)
        if not aux:
            return ds
        sfx = (r00 * fx + r10 * fy + r20 * fz) * inv_m
        sfy = (r01 * fx + r11 * fy + r21 * fz) * inv_m
        sfz = (r02 * fx + r12 * fy + r22 * fz) * inv_m
        n_vrs = (in_vortex_ring(T0, va0, cm, vrs_on) + in_vortex_ring(T1, va1, cm, vrs_on)
                 + in_vortex_ring(T2, va2, cm, vrs_on) + in_vortex_ring(T3, va3, cm, vrs_on))
        return ds, (vb, ib, sfx, sfy, sfz, (sat0, sat1, sat2, sat3), ncont, int(n_vrs))

    return rhs


class QuadrotorPlant:
    """The quadrotor plant stepped at a fixed step (default ``vehicle.plant_dt_s``) with RK4.

    ``seed`` is accepted for interface symmetry (the plant is deterministic; sensors and
    wind own the random sources). ``engine``: ``"numba"`` (default when numba is installed)
    steps the compiled kernel of :mod:`.plant_kernels`; ``"python"`` the readable reference
    :func:`make_rhs` (same equations; the tests check they agree). The state lives in the
    float64 array :attr:`x` (layout :data:`STATE_NAMES`); :attr:`state_tuple` is a cheap
    tuple-of-floats view for hot loops.
    """

    def __init__(self, vehicle: Vehicle, dt_s: float | None = None, seed: int = 0, engine: str | None = None):
        from flightwind_ros.quad import plant_kernels as pk
        from flightwind_ros.quad.jit import check_engine

        self.vehicle = vehicle
        self.dt_s = float(vehicle.plant_dt_s if dt_s is None else dt_s)
        if not (self.dt_s > 0 and math.isfinite(self.dt_s)):
            raise ValueError(f"dt_s must be positive, got {dt_s!r}")
        self.seed = seed
        self.engine = check_engine(engine)
        self._rhs = make_rhs(vehicle)
        #: the fault factors in force (:meth:`set_faults`)
        self.fault_factors = NO_FAULTS
        self.params_array = pk.plant_parameters(vehicle, _OCV_TABLE_N, _FRICTION_RAMP_RAD_S, self.dt_s)
        #: the four ESCs between the throttle command and the motors (latency, update rate, idle, spin filter)
        self.esc = Esc(vehicle.params, self.dt_s)
        self._kesc = pk.esc_step
        self._duty = np.zeros(4)
        self._gust = (0.0, 0.0, 0.0)
        self._pk_gust = pk.P_GUST
        self.x = np.zeros(N_STATE)
        self._xn = np.zeros(N_STATE)
        self._work = np.zeros((5, N_STATE))
        self._aux_arr = np.zeros(pk.N_AUX)
        self._kstep = pk.plant_rk4_step
        self._krhs = pk.plant_rhs
        self._aux = None
        self.reset()

    # ----- state handling
    def reset(self, position_m: Sequence[float] = (0.0, 0.0, 0.0), yaw_rad: float = 0.0, on_ground: bool = True,
              *, velocity_m_s: Sequence[float] = (0.0, 0.0, 0.0), quaternion_wxyz: Sequence[float] | None = None,
              omega_body_rad_s: Sequence[float] = (0.0, 0.0, 0.0),
              rotor_speed_rad_s: Sequence[float] | None = None, soc: float | None = None) -> None:
        """Start a run at time 0.

        ``on_ground=True`` places the vehicle level (with ``yaw_rad``) resting on its feet at
        static equilibrium (``position_m[2]`` ignored), rotors stopped. Otherwise the vehicle is at
        ``position_m`` with the given attitude and rates, and the rotors spin at the hover trim
        speeds unless ``rotor_speed_rad_s`` is given.
        """
        veh = self.vehicle
        q = from_euler(0.0, 0.0, yaw_rad) if quaternion_wxyz is None else np.asarray(quaternion_wxyz, float)
        q = q / np.linalg.norm(q)
        soc = float(veh.params["battery.initial_soc"] if soc is None else soc)
        p = [float(c) for c in position_m]
        if on_ground:
            q = from_euler(0.0, 0.0, yaw_rad)
            low = float(veh.contact_points_m[:, 2].min())
            n_low = int(np.sum(np.isclose(veh.contact_points_m[:, 2], low, atol=1e-4)))
            sink = veh.weight_n / (n_low * float(veh.params["ground.stiffness_n_m"]))
            p[2] = -low - sink
            omega = [0.0, 0.0, 0.0]
            rotors = [0.0] * 4 if rotor_speed_rad_s is None else [float(r) for r in rotor_speed_rad_s]
            vel = [0.0, 0.0, 0.0]
        else:
            omega = [float(w) for w in omega_body_rad_s]
            vel = [float(v) for v in velocity_m_s]
            if rotor_speed_rad_s is None:
                # the hover thrusts of the true rotors: T_i / s_i on the nominal curve (k1, k2 scale together)
                rotors = [float(w) for w in veh.omega_from_thrust(veh.hover_rotor_thrusts_n()
                                                                  / veh.rotor_constant_scale)]
            else:
                rotors = [float(r) for r in rotor_speed_rad_s]
        self.x[:] = p + vel + [float(c) for c in q] + omega + rotors + [soc]
        # ESCs in steady state at the throttle that holds the initial rotor speeds (0 on the ground), at the
        # loaded terminal voltage (fixed point v = OCV − R_b (Σ u_i i_i + i_aux); a few iterations converge)
        if self.esc.enabled:
            ocv, rb = veh.pack_ocv(soc), float(veh.params["battery.resistance_ohm"])
            # steady motor current with the true drag torque s_i kq ω², then the duty that holds it
            i_m = [float(sc * veh.torque_coefficient * w * w / veh.kt_n_m_a + veh.no_load_current_a)
                   for sc, w in zip(veh.rotor_constant_scale, rotors)]
            v = ocv
            for _ in range(30):
                u = [min(1.0, (veh.ke_v_s_rad * w + veh.resistance_ohm * i) / v) if w > 0 else 0.0
                     for w, i in zip(rotors, i_m)]
                v = ocv - rb * (sum(a * b for a, b in zip(u, i_m)) + float(veh.params["battery.avionics_current_a"]))
            self.esc.reset(u)
        else:
            self.esc.reset()
        self._t = 0.0
        self._n = 0
        self._u = (0.0, 0.0, 0.0, 0.0)
        self._wind = (0.0, 0.0, 0.0)
        self.set_angular_gust((0.0, 0.0, 0.0))
        self._clipped = (False, False, False, False)
        self._aux = None
        self._check(self.x)

    @property
    def state(self) -> np.ndarray:
        """Copy of the 18-element state vector (layout: :data:`STATE_NAMES`)."""
        return self.x.copy()

    @property
    def state_tuple(self) -> tuple:
        """The 18-element state as a tuple of Python floats (cheap: one ``tolist``), layout :data:`STATE_NAMES`."""
        return tuple(self.x.tolist())

    @property
    def _s(self) -> tuple:
        # backwards-compatible name of :attr:`state_tuple` (read-only)
        return tuple(self.x.tolist())

    def set_state(self, x: Sequence[float], t_s: float | None = None) -> None:
        """Overwrite the state (quaternion renormalised); optionally the time."""
        x = [float(v) for v in x]
        if len(x) != N_STATE:
            raise ValueError(f"state must have {N_STATE} elements, got {len(x)}")
        n = math.sqrt(sum(c * c for c in x[6:10]))
        x[6:10] = [c / n for c in x[6:10]]
        self.x[:] = x
        if t_s is not None:
            self._t = float(t_s)
            self._n = int(round(self._t / self.dt_s))
        self._aux = None
        self._check(self.x)

    def set_faults(self, factors: Sequence[float]) -> None:
        """Apply fault factors from the next step on (layout :data:`NO_FAULTS`; :func:`.faults.plant_factors`
        builds them from a schedule): per rotor the thrust factor (on the inflow-law thrust), the drag-torque
        factor (on kq) and the drive factor (on the motor duty after the ESC: 0 = desynced), then the factors on
        the pack's open-circuit voltage and internal resistance. Both engines read the same values."""
        from flightwind_ros.quad import plant_kernels as pk

        f = tuple(float(v) for v in factors)
        if len(f) != len(NO_FAULTS):
            raise ValueError(f"fault factors: expected {len(NO_FAULTS)} values, got {len(f)}")
        if f == self.fault_factors:
            return
        self.fault_factors = f
        self.params_array[pk.P_THRUST_F:pk.P_RB_F + 1] = f
        self._rhs = make_rhs(self.vehicle, f)
        self._aux = None

    def set_angular_gust(self, rate_world_rad_s) -> None:
        """Angular velocity of the air (world ENU, rad/s; Dryden p, q, r) held from the next step on."""
        g = tuple(float(c) for c in rate_world_rad_s)
        self._gust = g
        self.params_array[self._pk_gust:self._pk_gust + 3] = g
        self._aux = None

    @property
    def angular_gust_rad_s(self) -> tuple:
        """The angular gust (world ENU, rad/s) the plant applies."""
        return self._gust

    def set_time(self, t_s: float, n_steps: int | None = None) -> None:
        """Set the simulated time (and step count) without touching the state (used by the batch runner)."""
        self._n = int(round(t_s / self.dt_s)) if n_steps is None else int(n_steps)
        self._t = self._n * self.dt_s
        self._aux = None

    # ----- stepping
    def step(self, throttle: Sequence[float], wind_world_m_s: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Advance one plant step with ``throttle`` (4, in [0, 1]) held and the wind (ENU, m/s) at the vehicle."""
        u0, u1, u2, u3 = throttle
        c0 = u0 < 0.0 or u0 > 1.0
        c1 = u1 < 0.0 or u1 > 1.0
        c2 = u2 < 0.0 or u2 > 1.0
        c3 = u3 < 0.0 or u3 > 1.0
        if c0 or c1 or c2 or c3 or u0 != u0 or u1 != u1 or u2 != u2 or u3 != u3:
            if not all(math.isfinite(float(u)) for u in throttle):
                raise SimulationError(f"throttle {list(map(float, throttle))} is not finite at t = {self._t:.6f} s")
            u0, u1, u2, u3 = (0.0 if u < 0.0 else 1.0 if u > 1.0 else float(u) for u in (u0, u1, u2, u3))
        else:
            u0, u1, u2, u3 = float(u0), float(u1), float(u2), float(u3)
        wx, wy, wz = wind_world_m_s
        wx, wy, wz = float(wx), float(wy), float(wz)
        if self.esc.enabled:
            if self.engine == "numba":
                d = self._duty
                self._kesc(u0, u1, u2, u3, self.params_array, self.esc.state_array, d)
                u0, u1, u2, u3 = d.tolist()
            else:
                u0, u1, u2, u3 = self.esc.step_reference(u0, u1, u2, u3)
        if self.engine == "numba":
            code = self._kstep(self.x, self._xn, u0, u1, u2, u3, wx, wy, wz, self.dt_s, self.params_array,
                               self._work)
            if code:
                n = self._xn.tolist()
                self._fail(n, math.sqrt(sum(c * c for c in n[6:10])))
        else:
            self._step_reference(u0, u1, u2, u3, wx, wy, wz)
        self._n += 1
        self._t = self._n * self.dt_s
        self._u = (u0, u1, u2, u3)
        self._wind = (wx, wy, wz)
        self._clipped = (c0, c1, c2, c3)
        self._aux = None

    def _step_reference(self, u0, u1, u2, u3, wx, wy, wz) -> None:
        """The readable RK4 step with :func:`make_rhs` (reference for the compiled kernel)."""
        f = self._rhs
        h = self.dt_s
        h2 = 0.5 * h
        s = tuple(self.x.tolist())
        g = self._gust
        k1 = f(s, u0, u1, u2, u3, wx, wy, wz, False, g)
        k2 = f([a + h2 * b for a, b in zip(s, k1)], u0, u1, u2, u3, wx, wy, wz, False, g)
        k3 = f([a + h2 * b for a, b in zip(s, k2)], u0, u1, u2, u3, wx, wy, wz, False, g)
        k4 = f([a + h * b for a, b in zip(s, k3)], u0, u1, u2, u3, wx, wy, wz, False, g)
        h6 = h / 6.0
        n = [a + h6 * (b + 2.0 * (c + d) + e) for a, b, c, d, e in zip(s, k1, k2, k3, k4)]
        qn = math.sqrt(n[6] * n[6] + n[7] * n[7] + n[8] * n[8] + n[9] * n[9])
        if not (abs(qn - 1.0) < _QUAT_DRIFT_LIMIT):
            self._fail(n, qn)
        n[6] /= qn
        n[7] /= qn
        n[8] /= qn
        n[9] /= qn
        # rotors never turn backwards (unidirectional ESC); keep exact zero after braking overshoot
        for i in range(13, 17):
            if n[i] < 0.0:
                n[i] = 0.0
        if not math.isfinite(n[0] + n[1] + n[2] + n[3] + n[4] + n[5] + n[6] + n[7] + n[8] + n[9] + n[10] + n[11]
                             + n[12] + n[13] + n[14] + n[15] + n[16] + n[17]):
            self._fail(n, qn)
        self.x[:] = n

    def run(self, throttle: Sequence[float], duration_s: float,
            wind_world_m_s: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Step ``round(duration_s / dt_s)`` times with constant inputs."""
        for _ in range(int(round(duration_s / self.dt_s))):
            self.step(throttle, wind_world_m_s)

    def _fail(self, n, qn):
        for name, v in zip(STATE_NAMES, n):
            if not math.isfinite(v):
                raise SimulationError(f"plant state {name} = {v} is not finite at t = {self._t + self.dt_s:.6f} s")
        raise SimulationError(f"quaternion norm drifted to {qn:.9g} (|q| - 1 = {qn - 1:.3g}) in one step at "
                              f"t = {self._t + self.dt_s:.6f} s: the integration diverged (body rate "
                              f"{[round(w, 3) for w in n[10:13]]} rad/s)")

    def _check(self, s):
        for name, v in zip(STATE_NAMES, s):
            if not math.isfinite(v):
                raise SimulationError(f"plant state {name} = {v} is not finite at t = {self._t:.6f} s")

    # ----- outputs
    def _outputs(self):
        if self._aux is None:
            u, w = self._u, self._wind
            if self.engine == "numba":
                a = self._aux_arr
                self._krhs(self.x, u[0], u[1], u[2], u[3], w[0], w[1], w[2], self.params_array, self._xn, a)
                al = a.tolist()
                self._aux = (al[0], al[1], al[2], al[3], al[4], (al[5] > 0.5, al[6] > 0.5, al[7] > 0.5, al[8] > 0.5),
                             int(al[9]), int(al[10]))
            else:
                self._aux = self._rhs(tuple(self.x.tolist()), u[0], u[1], u[2], u[3], w[0], w[1], w[2], True,
                                      self._gust)[1]
        return self._aux

    def derivative(self, throttle=None, wind_world_m_s=None) -> np.ndarray:
        """Time derivative of the state now (with the last inputs unless given)."""
        u = self._u if throttle is None else [min(1.0, max(0.0, float(x))) for x in throttle]
        w = self._wind if wind_world_m_s is None else [float(x) for x in wind_world_m_s]
        if self.engine == "numba":
            ds = np.zeros(N_STATE)
            self._krhs(self.x, u[0], u[1], u[2], u[3], w[0], w[1], w[2], self.params_array, ds, self._aux_arr.copy())
            return ds
        return np.array(self._rhs(tuple(self.x.tolist()), u[0], u[1], u[2], u[3], w[0], w[1], w[2], False,
                                  self._gust))

    @property
    def t_s(self) -> float:
        """Simulated time (s)."""
        return self._t

    @property
    def position_m(self) -> np.ndarray:
        """CG position, world ENU (m)."""
        return self.x[0:3].copy()

    @property
    def velocity_m_s(self) -> np.ndarray:
        """CG velocity, world ENU (m/s)."""
        return self.x[3:6].copy()

    @property
    def quaternion_wxyz(self) -> np.ndarray:
        """Attitude, body FLU -> world ENU."""
        return self.x[6:10].copy()

    @property
    def omega_body_rad_s(self) -> np.ndarray:
        """Body angular rate, FLU (rad/s)."""
        return self.x[10:13].copy()

    @property
    def rotor_speed_rad_s(self) -> np.ndarray:
        """Rotor speeds (rad/s, magnitudes)."""
        return self.x[13:17].copy()

    @property
    def battery_soc(self) -> float:
        """Battery state of charge (1 = full)."""
        return float(self.x[17])

    @property
    def battery_voltage_v(self) -> float:
        """Battery terminal voltage (V) under the present load."""
        return self._outputs()[0]

    @property
    def battery_current_a(self) -> float:
        """Battery current (A, positive = discharge)."""
        return self._outputs()[1]

    @property
    def specific_force_body_m_s2(self) -> np.ndarray:
        """Specific force (non-gravitational acceleration) at the CG in body FLU: what an ideal accelerometer reads."""
        a = self._outputs()
        return np.array(a[2:5])

    @property
    def motor_saturated(self) -> np.ndarray:
        """Per rotor: throttle command outside [0, 1] (clipped) or thrust at its cap, during the last step."""
        thr = self._outputs()[5]
        return np.array([c or t for c, t in zip(self._clipped, thr)])

    @property
    def on_ground(self) -> bool:
        """True when any landing-gear foot touches the ground."""
        return self._outputs()[6] > 0

    @property
    def rotors_in_vortex_ring(self) -> int:
        """Rotors whose axial descent rate lies in the vortex-ring band (see :mod:`.rotor_aero`): thrust there is
        the momentum/blade-element extrapolation, not a VRS model."""
        return self._outputs()[7]

    @property
    def throttle(self) -> np.ndarray:
        """The duty applied to the motors in the last step: the clipped command after the ESCs (:mod:`.esc`)."""
        return np.array(self._u)

    def rotor_thrust_n(self) -> np.ndarray:
        """True rotor thrusts (N) in hover inflow, out of ground effect, at the present speeds:
        sᵢ (k1 Ω² + k2 Ω) capped at prop.max_thrust_n (sᵢ = ``motor.constant_scale``)."""
        veh = self.vehicle
        w = np.maximum(self.rotor_speed_rad_s, 0.0)
        return np.minimum(veh.rotor_constant_scale * (veh.k1 * w * w + veh.k2 * w), veh.max_thrust_n)
