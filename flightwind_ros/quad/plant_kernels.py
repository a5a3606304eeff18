"""Compiled plant kernels: the right-hand side of :func:`flightwind_ros.quad.plant.make_rhs` and its RK4 step.

The equations are exactly those of ``make_rhs`` (motors + battery + axial-inflow thrust + rigid body +
drag + ground effect + ground contact; see ``docs/quad_plant.md``), written over a flat float64 parameter
array built by :func:`plant_parameters` so that numba can compile them
(:mod:`flightwind_ros.quad.jit`). ``test_quad_kernels`` checks kernel == reference to 1e-10.
"""
from __future__ import annotations

import math

import numpy as np

from flightwind_ros.quad.esc import ES_HELD, ES_K, ES_OUT, ES_RING, esc_parameters
from flightwind_ros.quad.jit import kernel
from flightwind_ros.quad.rotor_aero import in_vortex_ring, inflow_thrust

# parameter-array layout (indices are module constants: numba folds them)
P_INV_M, P_G = 0, 1
P_I = 2            # 9, row-major
P_II = 11          # 9, inverse inertia
P_ROT = 20         # 12: rotor positions x, y, z per rotor
P_SPIN = 32        # 4
P_K1, P_K2, P_KQ, P_TMAX = 36, 37, 38, 39   # nominal k1, k2, kq (the rotors use the per-rotor slots below)
P_KE, P_KT, P_INV_RM, P_INV_JR, P_I0, P_WF, P_INV_WF, P_JR = 40, 41, 42, 43, 44, 45, 46, 47
P_RB, P_CAP, P_IAUX = 48, 49, 50
P_CDX, P_CDY, P_CDZ, P_CRD = 51, 52, 53, 54
P_GE_ON, P_GE_C, P_GE_HMIN, P_GE_ZONE = 55, 56, 57, 58
P_FEET = 59        # 12
P_REACH_C, P_KC, P_CC, P_MU, P_VEPS = 71, 72, 73, 74, 75
P_NTAB = 76
P_KTH, P_KV, P_CMOM, P_VRS = 77, 78, 79, 80   # axial-inflow thrust law (quad/rotor_aero.py); P_KTH nominal
P_ESC = 81         # 6: enabled, n_delay, n_hold, idle, alpha_up, alpha_down (quad/esc.py)
P_GUST = 87        # 3: angular gust, world ENU (rad/s) — an input held like the wind, set by QuadrotorPlant
P_KTH_R = 90       # 4: per-rotor inflow-law K of the true plant (motor.constant_scale; Vehicle.true_rotor_coefficients)
P_K2_R = 94        # 4: per-rotor k2
P_KQ_R = 98        # 4: per-rotor kq
# faults (quad/faults.py, set by QuadrotorPlant.set_faults; 1 = healthy)
P_THRUST_F = 102   # 4: per-rotor thrust factor (a damaged or lost propeller)
P_TORQUE_F = 106   # 4: per-rotor drag-torque factor
P_DRIVE_F = 110    # 4: per-rotor drive factor on the duty (0 = ESC desynced: no drive)
P_OCV_F, P_RB_F = 114, 115   # pack open-circuit voltage factor (lost cells), internal resistance factor
P_TAB = 116        # n_tab + 2 entries of pack OCV
N_AUX = 11         # vb, ib, sf x/y/z, sat x4 (0/1), n_contacts, n_vortex_ring
QUAT_DRIFT_LIMIT = 1e-3


def plant_parameters(veh, ocv_table_n: int, friction_ramp_rad_s: float, plant_dt_s: float | None = None) -> np.ndarray:
    """Flat parameter array of vehicle ``veh`` (same derived quantities as ``make_rhs``; the ESC's per-step
    coefficients for ``plant_dt_s``, default the vehicle's plant step)."""
    P = veh.params
    rr = veh.rotor_radius_m
    reach_r = max(float(np.linalg.norm(r)) for r in veh.rotor_positions_m)
    half_rho = 0.5 * veh.air_density_kg_m3
    cells = float(P["battery.cells"])
    grid = np.linspace(0.0, 1.0, ocv_table_n + 1)
    table = [cells * float(v) for v in np.interp(grid, P["battery.soc_grid"], P["battery.cell_ocv_v"])]
    table.append(table[-1])
    a = np.zeros(P_TAB + len(table))
    a[P_INV_M] = 1.0 / veh.total_mass_kg
    a[P_G] = veh.gravity_m_s2
    a[P_I:P_I + 9] = np.asarray(veh.inertia_kg_m2, float).ravel()
    a[P_II:P_II + 9] = np.linalg.inv(veh.inertia_kg_m2).ravel()
    a[P_ROT:P_ROT + 12] = np.asarray(veh.rotor_positions_m, float).ravel()
    a[P_SPIN:P_SPIN + 4] = veh.rotor_spin
    a[P_K1], a[P_K2], a[P_KQ], a[P_TMAX] = veh.k1, veh.k2, veh.torque_coefficient, veh.max_thrust_n
    a[P_KE], a[P_KT] = veh.ke_v_s_rad, veh.kt_n_m_a
    a[P_INV_RM], a[P_INV_JR] = 1.0 / veh.resistance_ohm, 1.0 / veh.rotor_inertia_kg_m2
    a[P_I0], a[P_WF], a[P_INV_WF], a[P_JR] = (veh.no_load_current_a, friction_ramp_rad_s, 1.0 / friction_ramp_rad_s,
                                              veh.rotor_inertia_kg_m2)
    a[P_RB] = float(P["battery.resistance_ohm"])
    a[P_CAP] = float(P["battery.capacity_ah"]) * 3600.0
    a[P_IAUX] = float(P["battery.avionics_current_a"])
    a[P_CDX:P_CDX + 3] = [half_rho * float(c) for c in P["drag.cda_m2"]]
    a[P_CRD] = float(P["rotors.drag_coefficient_n_s_m_rad"])
    a[P_GE_ON] = 1.0 if P["ground_effect.enabled"] else 0.0
    a[P_GE_C] = rr / 4.0
    a[P_GE_HMIN] = float(P["ground_effect.min_height_over_radius"]) * rr
    a[P_GE_ZONE] = 30.0 * rr + reach_r
    a[P_FEET:P_FEET + 12] = np.asarray(veh.contact_points_m, float).ravel()
    a[P_REACH_C] = max(float(np.linalg.norm(c)) for c in veh.contact_points_m)
    a[P_KC] = float(P["ground.stiffness_n_m"])
    a[P_CC] = float(P["ground.damping_n_s_m"])
    a[P_MU] = float(P["ground.friction_coefficient"])
    a[P_VEPS] = float(P["ground.slip_velocity_m_s"])
    a[P_NTAB] = float(ocv_table_n)
    a[P_KTH], a[P_KV], a[P_CMOM] = veh.inflow_coefficients()
    a[P_VRS] = float(P["prop.vortex_ring_onset_ratio"])
    a[P_ESC:P_ESC + 6] = esc_parameters(P, veh.plant_dt_s if plant_dt_s is None else plant_dt_s)
    a[P_KTH_R:P_KTH_R + 4], a[P_K2_R:P_K2_R + 4], a[P_KQ_R:P_KQ_R + 4] = veh.true_rotor_coefficients()
    a[P_THRUST_F:P_RB_F + 1] = 1.0
    a[P_TAB:] = table
    return a


@kernel
def plant_rhs(s, u0, u1, u2, u3, wnx, wny, wnz, P, ds, aux):
    """ds = f(s, u, wind); aux = (vb, ib, specific force x/y/z, thrust-saturated flags x4, n_contacts, n_vrs)."""
    px = s[0]; py = s[1]; pz = s[2]; vx = s[3]; vy = s[4]; vz = s[5]
    qw = s[6]; qx = s[7]; qy = s[8]; qz = s[9]; wx = s[10]; wy = s[11]; wz = s[12]
    o0 = s[13]; o1 = s[14]; o2 = s[15]; o3 = s[16]; soc = s[17]
    u0 *= P[P_DRIVE_F]; u1 *= P[P_DRIVE_F + 1]; u2 *= P[P_DRIVE_F + 2]; u3 *= P[P_DRIVE_F + 3]
    xx = qx * qx; yy = qy * qy; zz = qz * qz
    xy = qx * qy; xz = qx * qz; yz = qy * qz
    wxq = qw * qx; wyq = qw * qy; wzq = qw * qz
    r00 = 1.0 - 2.0 * (yy + zz); r01 = 2.0 * (xy - wzq); r02 = 2.0 * (xz + wyq)
    r10 = 2.0 * (xy + wzq); r11 = 1.0 - 2.0 * (xx + zz); r12 = 2.0 * (yz - wxq)
    r20 = 2.0 * (xz - wyq); r21 = 2.0 * (yz + wxq); r22 = 1.0 - 2.0 * (xx + yy)
    # battery terminal voltage (closed form of the V <-> I loop)
    n_tab = P[P_NTAB]
    sc = soc * n_tab
    if sc <= 0.0:
        ocv = P[P_TAB]
    elif sc >= n_tab:
        ocv = P[P_TAB + int(n_tab) + 1]
    else:
        k = int(sc)
        ocv = P[P_TAB + k] + (sc - k) * (P[P_TAB + k + 1] - P[P_TAB + k])
    ocv *= P[P_OCV_F]
    inv_rm = P[P_INV_RM]; ke = P[P_KE]; kt = P[P_KT]; rb = P[P_RB] * P[P_RB_F]; i_aux = P[P_IAUX]
    a = (u0 * u0 + u1 * u1 + u2 * u2 + u3 * u3) * inv_rm
    b = ke * (u0 * o0 + u1 * o1 + u2 * o2 + u3 * o3) * inv_rm
    vb = (ocv + rb * (b - i_aux)) / (1.0 + rb * a)
    c0 = (u0 * vb - ke * o0) * inv_rm
    c1 = (u1 * vb - ke * o1) * inv_rm
    c2 = (u2 * vb - ke * o2) * inv_rm
    c3 = (u3 * vb - ke * o3) * inv_rm
    ib = u0 * c0 + u1 * c1 + u2 * c2 + u3 * c3 + i_aux
    i0 = P[P_I0]; wf = P[P_WF]; inv_wf = P[P_INV_WF]; inv_jr = P[P_INV_JR]
    kq0 = P[P_KQ_R] * P[P_TORQUE_F]; kq1 = P[P_KQ_R + 1] * P[P_TORQUE_F + 1]
    kq2 = P[P_KQ_R + 2] * P[P_TORQUE_F + 2]; kq3 = P[P_KQ_R + 3] * P[P_TORQUE_F + 3]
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
    ax_ = vx - wnx
    ay_ = vy - wny
    az_ = vz - wnz
    bx = r00 * ax_ + r10 * ay_ + r20 * az_
    by = r01 * ax_ + r11 * ay_ + r21 * az_
    bz = r02 * ax_ + r12 * ay_ + r22 * az_
    x0 = P[P_ROT]; y0 = P[P_ROT + 1]; z0 = P[P_ROT + 2]
    x1 = P[P_ROT + 3]; y1 = P[P_ROT + 4]; z1 = P[P_ROT + 5]
    x2 = P[P_ROT + 6]; y2 = P[P_ROT + 7]; z2 = P[P_ROT + 8]
    x3 = P[P_ROT + 9]; y3 = P[P_ROT + 10]; z3 = P[P_ROT + 11]
    tmax = P[P_TMAX]; kv = P[P_KV]; cm = P[P_CMOM]
    gx = P[P_GUST]; gy = P[P_GUST + 1]; gz = P[P_GUST + 2]
    rx = wx - (r00 * gx + r10 * gy + r20 * gz)
    ry = wy - (r01 * gx + r11 * gy + r21 * gz)
    va0 = bz + rx * y0 - ry * x0
    va1 = bz + rx * y1 - ry * x1
    va2 = bz + rx * y2 - ry * x2
    va3 = bz + rx * y3 - ry * x3
    T0 = P[P_THRUST_F] * (inflow_thrust(o0, va0, P[P_KTH_R], kv, cm) + P[P_K2_R] * o0)
    T1 = P[P_THRUST_F + 1] * (inflow_thrust(o1, va1, P[P_KTH_R + 1], kv, cm) + P[P_K2_R + 1] * o1)
    T2 = P[P_THRUST_F + 2] * (inflow_thrust(o2, va2, P[P_KTH_R + 2], kv, cm) + P[P_K2_R + 2] * o2)
    T3 = P[P_THRUST_F + 3] * (inflow_thrust(o3, va3, P[P_KTH_R + 3], kv, cm) + P[P_K2_R + 3] * o3)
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
    if P[P_GE_ON] != 0.0 and pz < P[P_GE_ZONE] and r22 > 0.0:
        ge_c = P[P_GE_C]; ge_hmin = P[P_GE_HMIN]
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
    sp = math.sqrt(bx * bx + by * by + bz * bz)
    rd = P[P_CRD] * (o0 + o1 + o2 + o3)
    fbx = -(P[P_CDX] * sp + rd) * bx
    fby = -(P[P_CDY] * sp + rd) * by
    fbz = thrust - P[P_CDZ] * sp * bz
    fx = r00 * fbx + r01 * fby + r02 * fbz
    fy = r10 * fbx + r11 * fby + r12 * fbz
    fz = r20 * fbx + r21 * fby + r22 * fbz
    s0 = P[P_SPIN]; s1 = P[P_SPIN + 1]; s2 = P[P_SPIN + 2]; s3 = P[P_SPIN + 3]
    hr = P[P_JR] * (s0 * o0 + s1 * o1 + s2 * o2 + s3 * o3)
    tx = y0 * T0 + y1 * T1 + y2 * T2 + y3 * T3 - wy * hr
    ty = -(x0 * T0 + x1 * T1 + x2 * T2 + x3 * T3) + wx * hr
    tz = -(s0 * t0 + s1 * t1 + s2 * t2 + s3 * t3)
    ncont = 0
    if pz < P[P_REACH_C]:
        kc = P[P_KC]; cc = P[P_CC]; mu = P[P_MU]; veps = P[P_VEPS]
        for j in range(4):
            cx = P[P_FEET + 3 * j]; cy = P[P_FEET + 3 * j + 1]; cz = P[P_FEET + 3 * j + 2]
            hz = pz + r20 * cx + r21 * cy + r22 * cz
            if hz >= 0.0:
                continue
            ncont += 1
            ox = wy * cz - wz * cy
            oy = wz * cx - wx * cz
            oz = wx * cy - wy * cx
            fvx = vx + r00 * ox + r01 * oy + r02 * oz
            fvy = vy + r10 * ox + r11 * oy + r12 * oz
            fvz = vz + r20 * ox + r21 * oy + r22 * oz
            fn = -kc * hz - cc * fvz
            if fn <= 0.0:
                continue
            vt = math.sqrt(fvx * fvx + fvy * fvy)
            kf = mu * fn / (vt if vt > veps else veps)
            gx = -kf * fvx
            gy = -kf * fvy
            fx += gx
            fy += gy
            fz += fn
            lx = r00 * gx + r10 * gy + r20 * fn
            ly = r01 * gx + r11 * gy + r21 * fn
            lz = r02 * gx + r12 * gy + r22 * fn
            tx += cy * lz - cz * ly
            ty += cz * lx - cx * lz
            tz += cx * ly - cy * lx
    hx = P[P_I] * wx + P[P_I + 1] * wy + P[P_I + 2] * wz
    hy = P[P_I + 3] * wx + P[P_I + 4] * wy + P[P_I + 5] * wz
    hz_ = P[P_I + 6] * wx + P[P_I + 7] * wy + P[P_I + 8] * wz
    ex = tx - (wy * hz_ - wz * hy)
    ey = ty - (wz * hx - wx * hz_)
    ez = tz - (wx * hy - wy * hx)
    inv_m = P[P_INV_M]
    ds[0] = vx
    ds[1] = vy
    ds[2] = vz
    ds[3] = fx * inv_m
    ds[4] = fy * inv_m
    ds[5] = fz * inv_m - P[P_G]
    ds[6] = -0.5 * (qx * wx + qy * wy + qz * wz)
    ds[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    ds[8] = 0.5 * (qw * wy - qx * wz + qz * wx)
    ds[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    ds[10] = P[P_II] * ex + P[P_II + 1] * ey + P[P_II + 2] * ez
    ds[11] = P[P_II + 3] * ex + P[P_II + 4] * ey + P[P_II + 5] * ez
    ds[12] = P[P_II + 6] * ex + P[P_II + 7] * ey + P[P_II + 8] * ez
    ds[13] = d0
    ds[14] = d1
    ds[15] = d2
    ds[16] = d3
    ds[17] = -ib / P[P_CAP]
    aux[0] = vb
    aux[1] = ib
    aux[2] = (r00 * fx + r10 * fy + r20 * fz) * inv_m
    aux[3] = (r01 * fx + r11 * fy + r21 * fz) * inv_m
    aux[4] = (r02 * fx + r12 * fy + r22 * fz) * inv_m
    aux[5] = 1.0 if sat0 else 0.0
    aux[6] = 1.0 if sat1 else 0.0
    aux[7] = 1.0 if sat2 else 0.0
    aux[8] = 1.0 if sat3 else 0.0
    aux[9] = ncont
    vr = P[P_VRS]
    nv = 0
    if in_vortex_ring(T0, va0, cm, vr):
        nv += 1
    if in_vortex_ring(T1, va1, cm, vr):
        nv += 1
    if in_vortex_ring(T2, va2, cm, vr):
        nv += 1
    if in_vortex_ring(T3, va3, cm, vr):
        nv += 1
    aux[10] = nv


@kernel
def esc_step(u0, u1, u2, u3, P, ES, out):
    """One plant step of the four ESCs (:meth:`.esc.Esc.step_reference`, same arithmetic): duties into ``out``."""
    if P[P_ESC] == 0.0:
        out[0] = u0; out[1] = u1; out[2] = u2; out[3] = u3
        return
    k = int(ES[ES_K])
    nd = int(P[P_ESC + 1])
    n = nd + 1
    w = ES_RING + 4 * (k % n)
    ES[w] = u0; ES[w + 1] = u1; ES[w + 2] = u2; ES[w + 3] = u3
    if k % int(P[P_ESC + 2]) == 0:
        r = ES_RING + 4 * ((k + 1) % n) if nd > 0 else w
        for i in range(4):
            ES[ES_HELD + i] = ES[r + i]
    idle = P[P_ESC + 3]; a_up = P[P_ESC + 4]; a_dn = P[P_ESC + 5]
    for i in range(4):
        c = ES[ES_HELD + i]
        if c < idle:
            c = idle
        y = ES[ES_OUT + i]
        y += (a_up if c > y else a_dn) * (c - y)
        ES[ES_OUT + i] = y
        out[i] = y
    ES[ES_K] = k + 1


@kernel
def plant_rk4_step(x, xn, u0, u1, u2, u3, wnx, wny, wnz, h, P, work):
    """One RK4 step of ``x`` with inputs held. ``work``: (5, 18) scratch, ``xn``: (18,) new state.

    Returns 0 and updates ``x`` in place on success; returns 1 (quaternion norm drifted) or
    2 (non-finite state) leaving ``x`` untouched and the failed state in ``xn``.
    """
    k1 = work[0]; k2 = work[1]; k3 = work[2]; k4 = work[3]; y = work[4]
    aux = np.empty(N_AUX)
    h2 = 0.5 * h
    plant_rhs(x, u0, u1, u2, u3, wnx, wny, wnz, P, k1, aux)
    for i in range(18):
        y[i] = x[i] + h2 * k1[i]
    plant_rhs(y, u0, u1, u2, u3, wnx, wny, wnz, P, k2, aux)
    for i in range(18):
        y[i] = x[i] + h2 * k2[i]
    plant_rhs(y, u0, u1, u2, u3, wnx, wny, wnz, P, k3, aux)
    for i in range(18):
        y[i] = x[i] + h * k3[i]
    plant_rhs(y, u0, u1, u2, u3, wnx, wny, wnz, P, k4, aux)
    h6 = h / 6.0
    for i in range(18):
        xn[i] = x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
    qn = math.sqrt(xn[6] * xn[6] + xn[7] * xn[7] + xn[8] * xn[8] + xn[9] * xn[9])
    if not (abs(qn - 1.0) < QUAT_DRIFT_LIMIT):
        return 1
    xn[6] /= qn
    xn[7] /= qn
    xn[8] /= qn
    xn[9] /= qn
    for i in range(13, 17):
        if xn[i] < 0.0:
            xn[i] = 0.0
    tot = 0.0
    for i in range(18):
        tot += xn[i]
    if not math.isfinite(tot):
        return 2
    for i in range(18):
        x[i] = xn[i]
    return 0
