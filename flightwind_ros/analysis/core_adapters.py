"""Bridge from bag signals to the core runners' metric functions.

The batch runners compute their ``metrics.json`` with :mod:`.quad_metrics` and :mod:`.turbine_metrics`
(owned by the quadrotor and turbine engineers). Here the bag's signals are put into the arrays
those functions take (the runner's channel names, one common time base), so the bag analysis
reports the same numbers by construction.

Common time base: the stamps of the primary topic (/turbine/shaft, /quad/odometry); other topics
are taken by zero-order hold at those stamps, and the base is cut to the span where every required
signal has been received. When all topics are recorded at the same stamps (as the batch runner's
bag writer does), the arrays equal the runner's exactly.
"""
from __future__ import annotations

import numpy as np

from .signals import hold


def _common(base_t, pairs: dict) -> tuple[np.ndarray, dict]:
    out = {}
    for name, (t, x) in pairs.items():
        out[name] = x if t is base_t else hold(t, x, base_t)
    ok = np.ones(base_t.size, bool)
    for x in out.values():
        ok &= np.isfinite(x)
    # keep the contiguous span from the first sample where everything is defined
    if ok.any():
        first = int(np.argmax(ok))
        sel = np.arange(base_t.size) >= first
        sel &= ok
    else:
        sel = ok
    return base_t[sel], {k: v[sel] for k, v in out.items()}


def turbine(sig: dict, params: dict) -> dict:
    """:func:`turbine_metrics.turbine_run_metrics` on the bag's turbine signals (ValueError if it cannot run)."""
    from . import turbine_metrics

    need = ("rotor_speed_rad_s", "pitch_rad", "wind_m_s", "power_w", "aero_torque_nm")
    missing = [k for k in need if k not in sig]
    if missing:
        raise ValueError(f"signals missing from the bag: {', '.join(missing)}")
    base_t = sig["rotor_speed_rad_s"][0]
    pairs = {"rotor_speed_rad_s": sig["rotor_speed_rad_s"], "pitch_rad": sig["pitch_rad"],
             "wind_m_s": sig["wind_m_s"], "power_elec_w": sig["power_w"], "aero_torque_nm": sig["aero_torque_nm"]}
    if "thrust_n" in sig:
        pairs["thrust_n"] = sig["thrust_n"]
    if "tower_moment_nm" in sig:
        pairs["tower_base_moment_nm"] = sig["tower_moment_nm"]
    t, a = _common(base_t, pairs)
    if t.size < 3:
        raise ValueError("fewer than 3 samples where all signals are defined")
    series = {"t_s": t, "power_elec_w": a["power_elec_w"], "power_aero_w": a["aero_torque_nm"] * a["rotor_speed_rad_s"],
              "wind_m_s": a["wind_m_s"], "rotor_speed_rad_s": a["rotor_speed_rad_s"], "pitch_rad": a["pitch_rad"],
              "thrust_n": a.get("thrust_n", np.zeros(t.size)),
              "tower_base_moment_nm": a.get("tower_base_moment_nm", np.zeros(t.size))}
    dt = float(np.median(np.diff(t)))
    m = turbine_metrics.turbine_run_metrics(series, params["rotor_radius_m"], params["air_density_kg_m3"], dt)
    m["source"] = "turbine_metrics.turbine_run_metrics on the bag's signals"
    return m


def quad_log_columns(sig: dict) -> dict:
    """The bag's quadrotor signals as the batch runner's log columns (``quad.sim.LOG_COLUMNS``) on the
    odometry stamps; columns of topics the bag lacks are NaN."""
    t = sig["t"]
    n = t.size
    nan = np.full(n, np.nan)
    q = sig["quat_xyzw"]
    d = {"t_s": t, "x_m": sig["pos"][:, 0], "y_m": sig["pos"][:, 1], "z_m": sig["pos"][:, 2],
         "vx_m_s": sig["vel_world"][:, 0], "vy_m_s": sig["vel_world"][:, 1], "vz_m_s": sig["vel_world"][:, 2],
         "qw": q[:, 3], "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2],
         "wx_rad_s": sig["omega_body"][:, 0], "wy_rad_s": sig["omega_body"][:, 1], "wz_rad_s": sig["omega_body"][:, 2]}
    for i, a in enumerate("xyz"):
        d[f"ref_{a}_m"] = sig["ref_pos"][:, i] if "ref_pos" in sig else nan
        d[f"ref_v{a}_m_s"] = sig["ref_vel"][:, i] if "ref_pos" in sig else nan
    d["ref_yaw_rad"] = sig.get("ref_yaw", nan)
    e = sig.get("est")
    for i, a in enumerate("xyz"):
        d[f"est_{a}_m"] = hold(e["t"], e["pos"][:, i], t) if e else nan
        d[f"est_v{a}_m_s"] = hold(e["t"], e["vel_world"][:, i], t) if e else nan
    for j, a in zip((3, 0, 1, 2), ("w", "x", "y", "z")):
        d[f"est_q{a}"] = hold(e["t"], e["quat_xyzw"][:, j], t) if e else nan
    mt = sig.get("motor")
    for i in range(4):
        d[f"u{i + 1}"] = hold(mt["t"], mt["throttle"][:, i], t) if mt else nan
    rs = sig.get("rotor")
    for i in range(4):
        d[f"rotor{i + 1}_rad_s"] = hold(rs["t"], rs["omega"][:, i], t) if rs else nan
    d["thrust_cmd_n"] = nan
    b = sig.get("battery")
    d["battery_v"] = hold(b["t"], b["voltage"], t) if b else nan
    d["battery_a"] = hold(b["t"], b["current"], t) if b else nan
    d["battery_soc"] = hold(b["t"], b["percentage"], t) if b else nan
    w = sig.get("wind")
    for i, a in enumerate("xyz"):
        d[f"wind_{a}_m_s"] = hold(w["t"], w["v"][:, i], t) if w else nan
    return d


class _Step:
    """The ideal set-point step that :func:`quad_metrics.compute_metrics` reads (``StepTrajectory`` attributes)."""

    def __init__(self, t_step, start, end):
        self.step_time_s, self.start_m, self.end_m = float(t_step), np.asarray(start), np.asarray(end)


def detect_step(t, ref) -> _Step | None:
    """A single set-point step in the reference (piecewise constant with one jump), else None."""
    ok = np.isfinite(ref).all(axis=1)
    if ok.sum() < 3:
        return None
    t, ref = t[ok], ref[ok]
    jumps = np.flatnonzero(np.any(np.abs(np.diff(ref, axis=0)) > 1e-9, axis=1))
    if jumps.size != 1:
        return None
    k = jumps[0] + 1
    return _Step(t[k], ref[0], ref[-1])


def quad(sig: dict, scenario: dict | None = None, onset_s: float | None = None) -> dict:
    """:func:`quad_metrics.compute_metrics` on the bag's quadrotor signals.

    ``scenario``: the run's scenario section (metrics_start_s, disturbance_time_s, pass limits);
    ``onset_s``: disturbance onset to use when the scenario does not give one. Figures whose topics
    are missing from the bag are dropped.
    """
    from . import quad_metrics

    data = quad_log_columns(sig)
    sc = dict(scenario or {})
    if onset_s is not None and float(sc.get("disturbance_time_s", -1.0)) < 0:
        sc["disturbance_time_s"] = onset_s
    has_ref = "ref_pos" in sig
    if not has_ref:  # tracking needs the reference: fill it so the other figures compute, drop it after
        for a in "xyz":
            data[f"ref_{a}_m"] = np.zeros(sig["t"].size)
        sc["disturbance_time_s"] = -1.0
    traj = detect_step(sig["t"], sig["ref_pos"]) if has_ref else None
    with np.errstate(invalid="ignore"):
        m = quad_metrics.compute_metrics(data, sc, traj)
    if not has_ref:
        for k in ("tracking_rms_m", "tracking_max_m", "tracking_rms_3d_m", "tracking_max_3d_m", "mean_abs_z_error_m"):
            m.pop(k, None)
    if "est" not in sig:
        m.pop("estimator_error", None)
    if "battery" not in sig:
        for k in ("min_battery_voltage_v", "energy_used_wh", "charge_used_ah", "final_soc", "mean_power_w"):
            m.pop(k, None)
    m["source"] = "quad_metrics.compute_metrics on the bag's signals"
    return m
