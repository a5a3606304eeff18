"""Numba kernels of the steady BEM: the numpy reference of ``bem.py`` written element by element.

Same equations (Ning 2014 residual in phi, Prandtl tip/hub loss, Buhl high-induction correction), the
same polar tables (each airfoil sampled on the 0.02 deg grid of :mod:`~flightwind_ros.turbine.airfoil`
and interpolated linearly, i.e. the very arrays the numpy path gathers from), the same brackets
((0, pi/2], else (-pi/4, 0), else (pi/2, pi)), the same Chandrupatla (1997) root finder with the
same tolerances, and the same treatment of unsolvable elements (loads at the undisturbed inflow,
reported unconverged). The numpy path remains the reference (``rotor.backend = "numpy"``);
``test/test_bem.py`` checks that both agree.

Only :mod:`flightwind_ros.turbine.bem` calls these; they take packed arrays:

* ``geom`` (6, E): r [m], chord [m], twist [rad], sigma' (-), span weight w [m], w r [m^2]
* ``af`` (E,) int64 airfoil row; ``tabs`` (2, n_airfoils, n_alpha): Cl and Cd tables
* ``prm`` float64, indices ``P_*``; ``flags`` int64, indices ``F_*`` (see below)
* element outputs ``out`` (N_OUT, ..., E) with rows ``O_*``

Compiled on first use with ``cache=True`` (a few seconds once; later processes load the cache).
When no cache directory is writable (read-only install) the kernels are compiled without a cache.
"""
from __future__ import annotations

import logging
import math

import numba
import numpy as np

log = logging.getLogger(__name__)

# prm indices
P_RHO, P_MU, P_B, P_RTIP, P_RHUB, P_SC, P_CC, P_ST, P_CT, P_H, P_SHEAR, P_XTOL, P_A0, P_INVSTEP = range(14)
N_PRM = 14
# flags indices
F_TIP, F_HUB, F_DRAG, F_HIGH, F_WAKE, F_MAXIT = range(6)
N_FLAGS = 6
# element output rows
(O_NP, O_TP, O_A, O_AP, O_PHI, O_ALPHA, O_CL, O_CD, O_F, O_RE, O_CONV, O_RESID) = range(12)
N_OUT = 12
# per-point sums (solve_points)
S_THRUST, S_TORQUE, S_FLAP, S_NBAD, S_MAXRES = range(5)
N_SUMS = 5

_FTOL = 1e-13
_EPS = 1e-6


def _jit(fn):
    """``numba.njit(cache=True)`` with numpy float semantics; without a cache if none is writable."""
    try:
        return numba.njit(cache=True, error_model="numpy")(fn)
    except RuntimeError as err:           # numba: "cannot cache function ...: no locator available"
        log.info("numba cache unavailable (%s): compiling %s without a cache", err, fn.__name__)
        return numba.njit(cache=False, error_model="numpy")(fn)


@_jit
def _polar(alpha, row, tabs, a0_deg, inv_step):
    """(cl, cd) at ``alpha`` [rad] from the 0.02-deg tables (airfoil._lookup, element-wise)."""
    x = alpha * (180.0 / math.pi) + 180.0
    if not (0.0 <= x < 360.0):            # (x % 360 is x itself inside [0, 360): skip the fmod)
        x = x % 360.0                     # numba's float % has Python's sign rule, as numpy's remainder
    x = (x - 180.0 - a0_deg) * inv_step
    if not (x >= 0.0):
        return math.nan, math.nan
    n = tabs.shape[2]
    i = int(x)
    if i > n - 2:
        i = n - 2
    w = x - i
    c0 = tabs[0, row, i]
    d0 = tabs[1, row, i]
    return c0 + w * (tabs[0, row, i + 1] - c0), d0 + w * (tabs[1, row, i + 1] - d0)


@_jit
def _residual(phi, vx, vy, theta, row, sig, r, tabs, prm, flags):
    """Ning's residual and (a, a', cl, cd, F) at inflow angle ``phi`` (bem._residual, element-wise)."""
    sphi = math.sin(phi)
    cphi = math.cos(phi)
    cl, cd = _polar(phi - theta, row, tabs, prm[P_A0], prm[P_INVSTEP])
    if flags[F_DRAG]:
        cn = cl * cphi + cd * sphi
        ctan = cl * sphi - cd * cphi
    else:
        cn = cl * cphi
        ctan = cl * sphi
    abs_s = abs(sphi)
    F = 1.0
    half_b = 0.5 * prm[P_B]
    if flags[F_TIP]:
        F = (2.0 / math.pi) * math.acos(math.exp(-half_b * (prm[P_RTIP] - r) / (r * abs_s)))
    if flags[F_HUB]:
        F = F * (2.0 / math.pi) * math.acos(math.exp(-half_b * (r - prm[P_RHUB]) / (prm[P_RHUB] * abs_s)))
    k = sig * cn / (4.0 * F * sphi * sphi)
    kp = sig * ctan / (4.0 * F * sphi * cphi)
    pos = phi > 0
    a = k / (1.0 + k)
    if flags[F_HIGH] and pos and k > 2.0 / 3.0:
        Fk = 2.0 * F * k
        g1 = Fk - (10.0 / 9.0 - F)
        g2 = Fk - (4.0 / 3.0 - F) * F
        if g2 < 1e-30:                    # np.maximum: NaN stays NaN
            g2 = 1e-30
        g3 = Fk - (25.0 / 9.0 - 2.0 * F)
        sg2 = math.sqrt(g2)
        if abs(g3) < 1e-6:
            a = 1.0 - 0.5 / sg2
        else:
            a = (g1 - sg2) / g3
    lam = vy / vx
    if flags[F_WAKE]:
        ap = kp / (1.0 - kp)
        ckp = cphi / lam * (1.0 - kp)
    else:
        ap = 0.0 * kp
        ckp = cphi / lam
    if pos:
        f = sphi / (1.0 - a) - ckp
    else:
        a = k / (k - 1.0) if k > 1.0 else 0.0
        f = sphi * (1.0 - k) - ckp
    return f, a, ap, cl, cd, F


@_jit
def _sign(x):
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    return x                               # 0.0 (or NaN), as np.sign


@_jit
def _chandrupatla(lo, hi, rlo, rhi, vx, vy, theta, row, sig, r, tabs, prm, flags):
    """Scalar Chandrupatla (1997) on one element: (root, iteration at which it stopped, residual tuple).

    Step for step the iteration of bem._chandrupatla (which freezes converged elements). ``rlo``/``rhi``
    and the returned tuple are full :func:`_residual` results (f, a, a', cl, cd, F), so the caller
    needs no extra evaluation at the root.
    """
    xtol = prm[P_XTOL]
    max_iter = flags[F_MAXIT]
    x1, x2, f1, f2 = hi, lo, rhi[0], rlo[0]
    r1, r2 = rhi, rlo
    x3, f3 = x2, f2
    t = 0.5
    done = (f1 == 0.0) or (f2 == 0.0)
    for it in range(1, max_iter + 1):
        if not done:
            xt = x1 + t * (x2 - x1)
            rt = _residual(xt, vx, vy, theta, row, sig, r, tabs, prm, flags)
            ft = rt[0]
            if not math.isfinite(ft):
                ft = math.copysign(1e300, f1)          # a pole counts as x1's side
            if _sign(ft) == _sign(f1):
                x3, f3 = x1, f1
            else:
                x3, f3 = x2, f2
                x2, f2, r2 = x1, f1, r1
            x1, f1, r1 = xt, ft, rt
        use1 = abs(f1) < abs(f2)
        best = x1 if use1 else x2
        fbest = f1 if use1 else f2
        width = abs(x2 - x1)
        tl = (2.0 * 2.2e-16 * abs(best) + 0.5 * xtol) / (width if width > 0.0 else 1.0)
        done = done or (tl > 0.5) or (abs(fbest) <= _FTOL) or (width == 0.0)
        if done:
            return best, it, (r1 if use1 else r2)
        xi = (x1 - x2) / (x3 - x2)
        ph = (f1 - f2) / (f3 - f2)
        iqi = (ph * ph < xi) and ((1.0 - ph) * (1.0 - ph) < 1.0 - xi)
        tq = (f1 / (f2 - f1) * f3 / (f2 - f3)
              + (x3 - x1) / (x2 - x1) * f1 / (f3 - f1) * f2 / (f3 - f2))
        t = tq if (iqi and math.isfinite(tq)) else 0.5
        t = min(max(t, tl), 1.0 - tl)
    use1 = abs(f1) < abs(f2)
    return (x1 if use1 else x2), max_iter, (r1 if use1 else r2)


@_jit
def _element(vx, vy, theta, parked, row, sig, r, chord, tabs, prm, flags, out, idx):
    """Solve one element and write its outputs to ``out[:, idx]`` (flat element index); returns iterations."""
    phi = math.atan2(vx, vy)               # undisturbed inflow, used where BEM does not apply
    ok = False
    iters = 0
    if vx > 0.0 and vy > 0.0 and not parked:
        half = math.pi / 2
        r_lo = _residual(_EPS, vx, vy, theta, row, sig, r, tabs, prm, flags)
        r_hi = _residual(half, vx, vy, theta, row, sig, r, tabs, prm, flags)
        lo, hi = _EPS, half
        if not (r_lo[0] * r_hi[0] <= 0.0):
            # Ning's second and third brackets (the numpy path evaluates these four points always)
            r_m45 = _residual(-math.pi / 4, vx, vy, theta, row, sig, r, tabs, prm, flags)
            r_meps = _residual(-_EPS, vx, vy, theta, row, sig, r, tabs, prm, flags)
            if r_m45[0] < 0.0 and r_meps[0] > 0.0:
                lo, hi, r_lo, r_hi = -math.pi / 4, -_EPS, r_m45, r_meps
            else:
                lo, hi, r_lo = half, math.pi - _EPS, r_hi
                r_hi = _residual(math.pi - _EPS, vx, vy, theta, row, sig, r, tabs, prm, flags)
        flo, fhi = r_lo[0], r_hi[0]
        bracketed = (flo * fhi <= 0.0) and math.isfinite(flo) and math.isfinite(fhi)
        x, iters, r_root = _chandrupatla(lo, hi, r_lo, r_hi, vx, vy, theta, row, sig, r, tabs, prm, flags)
        if bracketed:
            phi = x
            ok = True
    if ok:
        f, a, ap, cl, cd, F = r_root       # the residual at the root, same arguments as a re-evaluation
    else:
        f, a, ap, cl, cd, F = _residual(phi, vx if vx > 0.0 else 1.0, vy if vy > 0.0 else 1.0,
                                        theta, row, sig, r, tabs, prm, flags)
    if ok:
        w2 = (vx * (1.0 - a)) * (vx * (1.0 - a)) + (vy * (1.0 + ap)) * (vy * (1.0 + ap))
        resid = abs(f)
    else:
        a = 0.0
        ap = 0.0
        w2 = vx * vx + vy * vy
        resid = 0.0
    rho = prm[P_RHO]
    q = 0.5 * rho * w2
    sphi = math.sin(phi)
    cphi = math.cos(phi)
    out[O_NP, idx] = (cl * cphi + cd * sphi) * q * chord
    out[O_TP, idx] = (cl * sphi - cd * cphi) * q * chord
    out[O_A, idx] = a
    out[O_AP, idx] = ap
    out[O_PHI, idx] = phi
    out[O_ALPHA, idx] = phi - theta
    out[O_CL, idx] = cl
    out[O_CD, idx] = cd
    out[O_F, idx] = F
    out[O_RE, idx] = rho * math.sqrt(w2) * chord / prm[P_MU]
    out[O_CONV, idx] = 1.0 if (ok or parked or (vx == 0.0 and vy == 0.0)) else 0.0
    out[O_RESID, idx] = resid
    return iters


@_jit
def solve_elements(vx, vy, theta, parked, geom, af, tabs, prm, flags, out):
    """Flat elements (element k uses blade station k % E). ``out`` is (N_OUT, n); returns max iterations."""
    n_el = af.size
    iters = 0
    for k in range(vx.size):
        e = k % n_el
        it = _element(vx[k], vy[k], theta[k], parked[k] != 0, af[e], geom[3, e], geom[0, e], geom[1, e],
                      tabs, prm, flags, out, k)
        if it > iters:
            iters = it
    return iters


@_jit
def solve_points(ops, yaw, az, geom, af, tabs, prm, flags, out, sums):
    """Operating points ``ops`` (N, 3) = wind [m/s], omega [rad/s], pitch [rad] at sector azimuths ``az``.

    Inflow as BladeElementMomentum.inflow; ``out`` is (N_OUT, N * S * E) in (point, sector, element)
    order; ``sums`` (N, N_SUMS) gets sum(np w), sum(tp w r), sum(np w r), #unconverged, max |residual|.
    Returns the maximum iteration count.
    """
    n_el = af.size
    n_s = az.size
    sc, cc, st, ct = prm[P_SC], prm[P_CC], prm[P_ST], prm[P_CT]
    sy, cy = math.sin(yaw), math.cos(yaw)
    shear = prm[P_SHEAR]
    hub_h = prm[P_H]
    iters = 0
    for n in range(ops.shape[0]):
        wind, omega, pitch = ops[n, 0], ops[n, 1], ops[n, 2]
        parked = not (omega != 0.0)
        s_t = 0.0
        s_q = 0.0
        s_f = 0.0
        n_bad = 0
        max_res = 0.0
        for s in range(n_s):
            sa, ca = math.sin(az[s]), math.cos(az[s])
            for e in range(n_el):
                r = geom[0, e]
                x_az = -r * sc
                z_az = r * cc
                if shear != 0.0:
                    height = z_az * ca * ct - x_az * st
                    v = wind * (1.0 + height / hub_h) ** shear
                else:
                    v = wind * 1.0
                vx = v * ((cy * st * ca + sy * sa) * sc + cy * ct * cc)
                vy = v * (cy * st * sa - sy * ca) + omega * z_az
                theta = geom[2, e] + pitch
                k = (n * n_s + s) * n_el + e
                it = _element(vx, vy, theta, parked, af[e], geom[3, e], r, geom[1, e], tabs, prm, flags, out, k)
                if it > iters:
                    iters = it
                s_t += out[O_NP, k] * geom[4, e]
                s_q += out[O_TP, k] * geom[5, e]
                s_f += out[O_NP, k] * geom[5, e]
                if out[O_CONV, k] == 0.0:
                    n_bad += 1
                if out[O_RESID, k] > max_res:
                    max_res = out[O_RESID, k]
        sums[n, S_THRUST] = s_t
        sums[n, S_TORQUE] = s_q
        sums[n, S_FLAP] = s_f
        sums[n, S_NBAD] = n_bad
        sums[n, S_MAXRES] = max_res
    return iters


def pack(rotor) -> dict:
    """Kernel constants of a :class:`~flightwind_ros.turbine.bem.BladeElementMomentum` (contiguous, typed)."""
    p = rotor.params
    af_set = rotor.airfoils
    from flightwind_ros.turbine.airfoil import GRID_STEP_DEG

    geom = np.ascontiguousarray(np.vstack([rotor._r, rotor._chord, rotor._twist, rotor._sigma_p,
                                           rotor._w, rotor._w * rotor._r]), dtype=np.float64)
    prm = np.zeros(N_PRM)
    prm[P_RHO], prm[P_MU], prm[P_B] = rotor.rho, rotor.mu, float(rotor.B)
    prm[P_RTIP], prm[P_RHUB] = rotor.tip_radius_m, rotor.hub_radius_m
    prm[P_SC], prm[P_CC] = math.sin(rotor.precone_rad), math.cos(rotor.precone_rad)
    prm[P_ST], prm[P_CT] = math.sin(rotor.tilt_rad), math.cos(rotor.tilt_rad)
    prm[P_H], prm[P_SHEAR] = rotor.hub_height_m, rotor.shear_exponent
    prm[P_XTOL] = p["tolerance_rad"]
    prm[P_A0], prm[P_INVSTEP] = af_set.a0_deg, 1.0 / GRID_STEP_DEG
    flags = np.zeros(N_FLAGS, dtype=np.int64)
    flags[F_TIP], flags[F_HUB] = bool(p["tip_loss"]), bool(p["hub_loss"])
    flags[F_DRAG], flags[F_HIGH] = bool(p["drag_in_induction"]), bool(p["high_induction"])
    flags[F_WAKE], flags[F_MAXIT] = bool(p["wake_rotation"]), int(p["max_iterations"])
    tabs = np.ascontiguousarray(np.stack([af_set.cl, af_set.cd]), dtype=np.float64)
    return dict(geom=geom, af=np.ascontiguousarray(rotor._af, dtype=np.int64), tabs=tabs, prm=prm, flags=flags)


def warm_up(k: dict) -> None:
    """Compile (or load from the cache) both entry points with the exact argument types used."""
    ops = np.array([[10.0, 1.2, 0.0]])
    az = np.zeros(1)
    n = k["af"].size
    out = np.empty((N_OUT, n))
    solve_points(ops, 0.0, az, k["geom"], k["af"], k["tabs"], k["prm"], k["flags"], out, np.empty((1, N_SUMS)))
    v = np.ones(n)
    solve_elements(v, v, v, np.zeros(n, dtype=np.bool_), k["geom"], k["af"], k["tabs"], k["prm"], k["flags"], out)
