"""Compiled estimator kernels: complementary attitude filter, position propagation and delayed correction.

Line-for-line the algorithms of the readable reference methods in :mod:`.estimator`
(``ComplementaryAttitude._update_reference``, ``PositionEstimator._predict_reference`` /
``_apply_reference``), over flat float64 arrays owned by those objects (layouts below).
"""
from __future__ import annotations

import math

import numpy as np

from flightwind_ros.quad.jit import kernel

# ComplementaryAttitude parameters / state
CP_DT, CP_KACC, CP_KBIAS, CP_G, CP_GATE, CP_CENTRIPETAL = 0, 1, 2, 3, 4, 5
CP_N = 6
CA_Q, CA_BIAS, CA_OMEGA, CA_USED = 0, 4, 7, 10
CA_N = 11
# PositionEstimator parameters / state
PP_DT, PP_DECAY, PP_G = 0, 1, 2
PP_N = 3
PS_P, PS_V, PS_OP, PS_OV, PS_T, PS_BIAS, PS_LDV, PS_I = 0, 3, 6, 9, 12, 13, 14, 16
PS_N = 17
# StateEstimator: parameters [velocity_aided, c_decay, has_cal, accel M_inv (9), accel b (3), gyro M_inv (9),
# gyro b (3)], state [c_x, c_y]
EP_VAIDED, EP_CDECAY, EP_HASCAL, EP_ACAL, EP_GCAL = 0, 1, 2, 3, 15
EP_N = 27


@kernel
def _qmul_small(qw, qx, qy, qz, c, dx, dy, dz):
    return (qw * c - qx * dx - qy * dy - qz * dz,
            qw * dx + qx * c + qy * dz - qz * dy,
            qw * dy - qx * dz + qy * c + qz * dx,
            qw * dz + qx * dy - qy * dx + qz * c)


@kernel
def cf_update(ax_, ay_, az_, gx_, gy_, gz_, mode, vx, vy, vz, P, S):
    """One complementary-filter sample. ``mode`` 0: velocity-correction reference (vx, vy = c);
    1: centripetal ω × v_b removed (vx, vy, vz = world velocity); 2: plain accelerometer."""
    dt = P[CP_DT]
    bx_ = S[CA_BIAS]; by_ = S[CA_BIAS + 1]; bz_ = S[CA_BIAS + 2]
    wx = gx_ - bx_; wy = gy_ - by_; wz = gz_ - bz_
    S[CA_OMEGA] = wx; S[CA_OMEGA + 1] = wy; S[CA_OMEGA + 2] = wz
    qw = S[CA_Q]; qx = S[CA_Q + 1]; qy = S[CA_Q + 2]; qz = S[CA_Q + 3]
    n = math.sqrt(wx * wx + wy * wy + wz * wz)
    if n * dt > 1e-12:
        ha = 0.5 * n * dt
        s = math.sin(ha) / n
        c = math.cos(ha)
        qw, qx, qy, qz = _qmul_small(qw, qx, qy, qz, c, wx * s, wy * s, wz * s)
    fx = ax_; fy = ay_; fz = az_
    px = 0.0; py = 0.0; pz = 0.0
    have_p = False
    if mode == 0:
        cx = vx; cy = vy
        px = fx; py = fy; pz = fz
        have_p = True
        fx += (1 - 2 * (qy * qy + qz * qz)) * cx + 2 * (qx * qy + qw * qz) * cy
        fy += 2 * (qx * qy - qw * qz) * cx + (1 - 2 * (qx * qx + qz * qz)) * cy
        fz += 2 * (qx * qz + qw * qy) * cx + 2 * (qy * qz - qw * qx) * cy
    elif mode == 1:
        r00 = 1 - 2 * (qy * qy + qz * qz); r01 = 2 * (qx * qy - qw * qz); r02 = 2 * (qx * qz + qw * qy)
        r10 = 2 * (qx * qy + qw * qz); r11 = 1 - 2 * (qx * qx + qz * qz); r12 = 2 * (qy * qz - qw * qx)
        r20 = 2 * (qx * qz - qw * qy); r21 = 2 * (qy * qz + qw * qx); r22 = 1 - 2 * (qx * qx + qy * qy)
        bx = r00 * vx + r10 * vy + r20 * vz
        by = r01 * vx + r11 * vy + r21 * vz
        bz = r02 * vx + r12 * vy + r22 * vz
        fx -= wy * bz - wz * by
        fy -= wz * bx - wx * bz
        fz -= wx * by - wy * bx
    fn = math.sqrt(fx * fx + fy * fy + fz * fz)
    S[CA_USED] = 0.0
    pn = 0.0
    if have_p:
        pn = math.sqrt(px * px + py * py + pz * pz)
        ok = fn > 1e-6 and pn > 1e-6
    else:
        ok = fn > 1e-6 and abs(fn - P[CP_G]) < P[CP_GATE]
    if ok:
        mx = fx / fn; my = fy / fn; mz = fz / fn
        if have_p:
            gx = mx; gy = my; gz = mz
            mx = px / pn; my = py / pn; mz = pz / pn
        else:
            gx = 2 * (qx * qz - qw * qy)
            gy = 2 * (qy * qz + qw * qx)
            gz = 1 - 2 * (qx * qx + qy * qy)
        ex = my * gz - mz * gy
        ey = mz * gx - mx * gz
        ez = mx * gy - my * gx
        sn = math.sqrt(ex * ex + ey * ey + ez * ez)
        if sn > 1e-12:
            ang = math.atan2(sn, mx * gx + my * gy + mz * gz) * P[CP_KACC]
            k = math.sin(0.5 * ang) / sn
            qw, qx, qy, qz = _qmul_small(qw, qx, qy, qz, math.cos(0.5 * ang), ex * k, ey * k, ez * k)
            kbias = P[CP_KBIAS]
            if kbias != 0.0:
                kb = kbias * math.atan2(sn, mx * gx + my * gy + mz * gz) / sn
                S[CA_BIAS] = bx_ - kb * ex
                S[CA_BIAS + 1] = by_ - kb * ey
                S[CA_BIAS + 2] = bz_ - kb * ez
            S[CA_USED] = 1.0
    n = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    S[CA_Q] = qw / n; S[CA_Q + 1] = qx / n; S[CA_Q + 2] = qy / n; S[CA_Q + 3] = qz / n


@kernel
def pos_push(S, ht, hx):
    """Append the present state to the ring-buffer history."""
    nh = ht.shape[0]
    i = int(S[PS_I]) % nh
    ht[i] = S[PS_T]
    for k in range(6):
        hx[i, k] = S[PS_P + k]
    S[PS_I] += 1.0


@kernel
def pos_predict(t_s, qw, qx, qy, qz, fx, fy, fz, P, S, ht, hx):
    """Propagate the position/velocity with specific force ``f`` (body) rotated by ``q``; push history."""
    dt = P[PP_DT]
    ax = (1 - 2 * (qy * qy + qz * qz)) * fx + 2 * (qx * qy - qw * qz) * fy + 2 * (qx * qz + qw * qy) * fz
    ay = 2 * (qx * qy + qw * qz) * fx + (1 - 2 * (qx * qx + qz * qz)) * fy + 2 * (qy * qz - qw * qx) * fz
    az = 2 * (qx * qz - qw * qy) * fx + 2 * (qy * qz + qw * qx) * fy + (1 - 2 * (qx * qx + qy * qy)) * fz - P[PP_G]
    hd = 0.5 * dt * dt
    S[PS_P] += S[PS_V] * dt + ax * hd
    S[PS_P + 1] += S[PS_V + 1] * dt + ay * hd
    S[PS_P + 2] += S[PS_V + 2] * dt + az * hd
    S[PS_V] += ax * dt
    S[PS_V + 1] += ay * dt
    S[PS_V + 2] += az * dt
    k = P[PP_DECAY]
    for i in range(3):
        S[PS_OP + i] *= k
        S[PS_OV + i] *= k
    S[PS_T] = t_s
    pos_push(S, ht, hx)


@kernel
def pos_state_at(t_s, ht):
    """Index of the latest history entry at or before ``t_s`` (-1 if none)."""
    best = -1
    tb = -np.inf
    for i in range(ht.shape[0]):
        h = ht[i]
        if h <= t_s + 1e-9 and h > tb:
            tb = h
            best = i
    if best >= 0 and not math.isfinite(tb):
        return -1
    return best


@kernel
def pos_apply(i_hist, dp0, dp1, dp2, dv0, dv1, dv2, S, ht, hx):
    """Add a correction made at history entry ``i_hist`` to it, to every later entry and to now."""
    t0 = ht[i_hist]
    for j in range(ht.shape[0]):
        if ht[j] >= t0 - 1e-12:
            lag = ht[j] - t0
            hx[j, 0] += dp0 + dv0 * lag
            hx[j, 1] += dp1 + dv1 * lag
            hx[j, 2] += dp2 + dv2 * lag
            hx[j, 3] += dv0
            hx[j, 4] += dv1
            hx[j, 5] += dv2
    d = S[PS_T] - t0
    cp0 = dp0 + dv0 * d; cp1 = dp1 + dv1 * d; cp2 = dp2 + dv2 * d
    S[PS_P] += cp0; S[PS_P + 1] += cp1; S[PS_P + 2] += cp2
    S[PS_V] += dv0; S[PS_V + 1] += dv1; S[PS_V + 2] += dv2
    S[PS_OP] += cp0; S[PS_OP + 1] += cp1; S[PS_OP + 2] += cp2
    S[PS_OV] += dv0; S[PS_OV + 1] += dv1; S[PS_OV + 2] += dv2


@kernel
def _cal(m, o, x0, x1, x2):
    y0 = x0 - m[o + 9]; y1 = x1 - m[o + 10]; y2 = x2 - m[o + 11]
    return (m[o] * y0 + m[o + 1] * y1 + m[o + 2] * y2,
            m[o + 3] * y0 + m[o + 4] * y1 + m[o + 5] * y2,
            m[o + 6] * y0 + m[o + 7] * y1 + m[o + 8] * y2)


@kernel
def estimator_update_imu(t_s, ax, ay, az, gx, gy, gz, EP, ES, CPa, CSa, PPa, PSa, ht, hx):
    """StateEstimator.update_imu: calibration, attitude update, position propagation."""
    if EP[EP_HASCAL] != 0.0:
        ax, ay, az = _cal(EP, EP_ACAL, ax, ay, az)
        gx, gy, gz = _cal(EP, EP_GCAL, gx, gy, gz)
    if EP[EP_VAIDED] != 0.0:
        cf_update(ax, ay, az, gx, gy, gz, 0, ES[0], ES[1], 0.0, CPa, CSa)
        ES[0] *= EP[EP_CDECAY]
        ES[1] *= EP[EP_CDECAY]
    else:
        mode = 1 if CPa[CP_CENTRIPETAL] != 0.0 else 2
        cf_update(ax, ay, az, gx, gy, gz, mode, PSa[PS_V], PSa[PS_V + 1], PSa[PS_V + 2], CPa, CSa)
    pos_predict(t_s, CSa[CA_Q], CSa[CA_Q + 1], CSa[CA_Q + 2], CSa[CA_Q + 3], ax, ay, az, PPa, PSa, ht, hx)
