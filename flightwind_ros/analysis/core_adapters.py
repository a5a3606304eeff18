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


def quad(sig: dict) -> dict | None:
    """The quadrotor engineer's metrics on the bag's quadrotor signals (None if not applicable)."""
    from . import quad_metrics

    fn = getattr(quad_metrics, "quad_run_metrics", None) or getattr(quad_metrics, "run_metrics", None)
    if fn is None or "ref_pos" not in sig:
        return None
    return fn(quad_series(sig))


def quad_series(sig: dict) -> dict:
    """The bag's quadrotor signals with the batch runner's channel names."""
    t, pos, ref = sig["t"], sig["pos"], sig["ref_pos"]
    ok = np.isfinite(ref).all(axis=1)
    return {"t_s": t[ok], "pos_m": pos[ok], "ref_pos_m": ref[ok], "euler_rad": sig["euler"][ok],
            "vel_m_s": sig["vel_world"][ok], "omega_body_rad_s": sig["omega_body"][ok]}
