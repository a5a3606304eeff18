"""Synthetic runs with known properties, written to bags on the TOPICS.md topics (analysis tests)."""
from __future__ import annotations

import math

import numpy as np

from flightwind_ros.analysis.series_to_bag import write_series_bag

RHO = 1.225
R = 63.0
TOWER_MODE_HZ = 0.32


def quad_run(duration_s=8.0, dt=0.002, roll_osc_deg=1.0, z_dip_m=0.1):
    """Hover at 1 m, 1 m x-step at 2 s (2nd-order response), a wind step at 4 s dipping z by ``z_dip_m``."""
    t = np.arange(0.0, duration_s, dt)
    n = t.size
    ref = np.zeros((n, 3))
    ref[:, 2] = 1.0
    ref[t >= 2.0, 0] = 1.0
    wn, zeta = 4.0, 0.7
    ts = np.clip(t - 2.0, 0, None)
    wd = wn * math.sqrt(1 - zeta ** 2)
    x = np.where(t >= 2.0, 1 - np.exp(-zeta * wn * ts) * (np.cos(wd * ts) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * ts)), 0.0)
    tw = np.clip(t - 4.0, 0, None)
    z = 1.0 - np.where(t >= 4.0, z_dip_m * (tw / 0.3) * np.exp(1 - tw / 0.3), 0.0)
    pos = np.column_stack([x, np.zeros(n), z])
    roll = np.radians(roll_osc_deg) * np.sin(2 * np.pi * 3.0 * t) * (t >= 4.0)
    quat = np.column_stack([np.sin(roll / 2), np.zeros(n), np.zeros(n), np.cos(roll / 2)])
    rng = np.random.default_rng(1)
    est = pos + 0.02 * rng.standard_normal((n, 3))
    wind = np.zeros((n, 3))
    wind[t >= 4.0, 0] = 0.5
    v = 16.8 - 0.1 * t
    i = np.full(n, 10.0)
    throttle = np.full((n, 4), 0.5)
    throttle[(t > 2.0) & (t < 2.1)] = 1.0  # 0.1 s of saturation
    return t, dict(pos_m=pos, quat_xyzw=quat, ref_pos_m=ref, est_pos_m=est, est_quat_xyzw=quat,
                   wind_m_s=wind, battery_v=v, battery_a=i, battery_frac=1 - t / 100, battery_ah=np.zeros(n),
                   throttle=throttle, rotor_omega_rad_s=np.full((n, 4), 700.0), rotor_thrust_n=np.full((n, 4), 3.0))


def turbine_run(duration_s=60.0, dt=0.01, seed=3):
    """Turbulent-looking wind around 11 m/s, loads with a tower mode at ``TOWER_MODE_HZ``."""
    t = np.arange(0.0, duration_s, dt)
    rng = np.random.default_rng(seed)
    v = 11.0 + sum(a * np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi))
                   for a, f in ((0.8, 0.011), (0.5, 0.043), (0.3, 0.13), (0.15, 0.4)))
    omega = 1.2 + 0.02 * (v - 11.0)
    pitch = np.radians(np.clip(2.0 * (v - 11.0), 0, None))
    area = math.pi * R ** 2
    thrust = 0.5 * RHO * area * 0.7 * v ** 2
    moment = 87.6 * thrust + 5e6 * np.sin(2 * np.pi * TOWER_MODE_HZ * t)
    p_aero = 0.45 * 0.5 * RHO * area * v ** 3
    torque = p_aero / omega
    return t, dict(wind_m_s=v, rotor_speed_rad_s=omega, gen_speed_rad_s=97 * omega, aero_torque_nm=torque,
                   gen_torque_nm=torque / 97 * 0.944, pitch_rad=pitch, thrust_n=thrust, tower_moment_nm=moment,
                   tower_shear_n=thrust)


def grid_run(duration_s=60.0, dt=0.005, dip_start=20.0, dip_len=0.5, v_dip=0.3, tau_iq=0.02, p_w=5e6):
    """A dip to ``v_dip`` pu; i_q follows 1.5 (0.9 - V) with a first-order lag ``tau_iq``."""
    t = np.arange(0.0, duration_s, dt)
    dip = (t >= dip_start) & (t < dip_start + dip_len)
    v = np.where(dip, v_dip, 1.0)
    req = np.where(dip, 1.5 * (0.9 - v_dip), 0.0)
    iq = np.zeros_like(t)
    a = dt / tau_iq
    for k in range(1, t.size):
        iq[k] = iq[k - 1] + (1 - math.exp(-a)) * (req[k] - iq[k - 1])
    p = np.where(dip, p_w * v_dip, p_w)
    return t, {"v_rms_pu": v, "v_grid_pu": v, "p_grid_w": p, "q_grid_var": 5e6 * iq, "i_q_pu": iq,
               "i_rotor_pu": np.where(dip, 1.4, 1.0), "crowbar_on": np.zeros_like(t),
               "lvrt_active": dip.astype(float), "tripped": np.zeros_like(t), "frequency_hz": np.full(t.size, 50.0)}


RUN_INFO = {"scenario": {"name": "synthetic_all", "duration_s": 60.0},
            "nodes": {"turbine_plant": {"rotor_radius_m": 63.0}}, "seed": 3, "versions": {"flightwind_ros": "test"}}


def write_full_bag(path, quad=True, turbine=True, grid=True, drop_topics=()):
    """Write a bag with the synthetic quad (8 s), turbine (60 s) and grid (60 s) runs."""
    from flightwind_ros.analysis.series_to_bag import MessageFactory, grid_messages, quad_messages, \
        turbine_messages, write_bag

    f = MessageFactory()
    msgs = []
    if quad:
        tq, q = quad_run()
        msgs += list(quad_messages(f, tq, q))
    if turbine:
        tt, w = turbine_run()
        msgs += list(turbine_messages(f, tt, w))
    if grid:
        tg, g = grid_run()
        msgs += list(grid_messages(f, tg, g))
    msgs = [m for m in msgs if m[0] not in drop_topics]
    msgs.sort(key=lambda m: m[1])
    return write_bag(path, msgs, run_info=RUN_INFO, factory=f)


__all__ = ["quad_run", "turbine_run", "grid_run", "write_full_bag", "write_series_bag", "RUN_INFO"]


_FULL = {}


def full_analysis():
    """(bag, out_dir, metrics) of the full synthetic bag, analyzed once per test session (shared by modules)."""
    if not _FULL:
        import atexit
        import shutil
        import tempfile
        from pathlib import Path

        from flightwind_ros.analysis.analyze import analyze_bag

        d = Path(tempfile.mkdtemp(prefix="fw_analysis_"))
        atexit.register(shutil.rmtree, d, True)
        bag = write_full_bag(d / "bag")
        _FULL["v"] = (bag, d / "out", analyze_bag(bag, d / "out", progress=False))
    return _FULL["v"]
