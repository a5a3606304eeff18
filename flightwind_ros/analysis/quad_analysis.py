"""Quadrotor part of the bag analysis: signals from /quad/*, tracking metrics, verdicts, figures.

Time base: the truth odometry stamps (/quad/odometry). The reference (/quad/reference) is taken by
zero-order hold at those times, which is what the position controller saw. Velocities in the
odometry are body-frame (FLU, ROS convention) and are rotated to world ENU here.

The tracking figures that the batch runner also reports come from
:mod:`flightwind_ros.analysis.quad_metrics` (the quadrotor engineer's module) when it is installed,
so the bag and the core runner agree by construction; the bag-only figures (estimator error vs
truth, battery energy, motor saturation time) and the seed's disturbance verdicts are computed
here when that module does not provide them.

Seed verdicts (000 §4.4, 0.5 m/s wind-step disturbance test): z error above 0.3 m means the
altitude-loop gain is too low; roll oscillation above 5° means the attitude-loop bandwidth is too low.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import plots
from .bag_reader import BagData
from .signals import criterion, hold, interp, stats

Z_ERROR_LIMIT_M = 0.3
ROLL_OSC_LIMIT_DEG = 5.0
SAT_HIGH = 0.999
SAT_LOW = 0.001


def quat_to_euler(qx, qy, qz, qw) -> np.ndarray:
    """(N,3) ZYX roll, pitch, yaw (rad) of body->world quaternions (vectorised)."""
    roll = np.arctan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
    pitch = np.arcsin(np.clip(2 * (qw * qy - qz * qx), -1, 1))
    yaw = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
    return np.column_stack([roll, pitch, yaw])


def rotate_body_to_world(qx, qy, qz, qw, v) -> np.ndarray:
    """(N,3) world vectors of body vectors ``v`` (N,3) under quaternions (x, y, z, w)."""
    # v' = v + 2 w (u x v) + 2 u x (u x v), u = (qx, qy, qz)
    u = np.column_stack([qx, qy, qz])
    c1 = np.cross(u, v)
    return v + 2 * qw[:, None] * c1 + 2 * np.cross(u, c1)


def extract(bag: BagData) -> dict:
    """Arrays of the quadrotor run: ``t``, ``pos`` (N,3), ``euler`` (N,3), ``vel_world`` (N,3), ``omega_body``,
    ``ref_pos``, ``ref_vel``, ``ref_yaw`` (held at ``t``), plus estimate/battery/motor/wind series when recorded."""
    t0 = bag.t0_s
    od = bag.get("/quad/odometry")
    if od is None:
        return {}
    q = [od.col(k) for k in ("qx", "qy", "qz", "qw")]
    sig = {"t": od.time_s(t0), "pos": np.column_stack([od.col("px"), od.col("py"), od.col("pz")]),
           "quat_xyzw": np.column_stack(q), "euler": quat_to_euler(*q),
           "vel_world": rotate_body_to_world(*q, np.column_stack([od.col("vx"), od.col("vy"), od.col("vz")])),
           "omega_body": np.column_stack([od.col("wx"), od.col("wy"), od.col("wz")])}
    ref = bag.get("/quad/reference")
    if ref is not None:
        tr = ref.time_s(t0)
        sig["ref_pos"] = np.column_stack([hold(tr, ref.col(k), sig["t"]) for k in ("px", "py", "pz")])
        sig["ref_vel"] = np.column_stack([hold(tr, ref.col(k), sig["t"]) for k in ("vx", "vy", "vz")])
        yaw = 2 * np.arctan2(ref.col("qz"), ref.col("qw"))
        sig["ref_yaw"] = hold(tr, yaw, sig["t"])
    est = bag.get("/quad/estimate")
    if est is not None:
        te = est.time_s(t0)
        qe = [est.col(k) for k in ("qx", "qy", "qz", "qw")]
        sig["est"] = {"t": te, "pos": np.column_stack([est.col("px"), est.col("py"), est.col("pz")]),
                      "euler": quat_to_euler(*qe)}
    bat = bag.get("/quad/battery")
    if bat is not None:
        sig["battery"] = {"t": bat.time_s(t0), "voltage": bat.col("voltage"), "current": bat.col("current"),
                          "percentage": bat.col("percentage")}
    mc = bag.get("/quad/motor_command")
    if mc is not None:
        sig["motor"] = {"t": mc.time_s(t0), "throttle": np.column_stack([mc.col(f"rotor_{i}.effort") for i in range(4)])}
    w = bag.get("/quad/wind")
    if w is not None:
        sig["wind"] = {"t": w.time_s(t0), "v": np.column_stack([w.col("x"), w.col("y"), w.col("z")])}
    return sig


def _fallback_tracking(sig: dict) -> dict:
    """Tracking figures when quad_metrics is not installed (per axis max/RMS, mean |z error|, tilt)."""
    out = {}
    if "ref_pos" in sig:
        e = sig["pos"] - sig["ref_pos"]
        ok = np.isfinite(e).all(axis=1)
        e = e[ok]
        out["tracking_rms_m"] = {a: float(np.sqrt(np.mean(e[:, i] ** 2))) for i, a in enumerate("xyz")}
        out["tracking_max_m"] = {a: float(np.max(np.abs(e[:, i]))) for i, a in enumerate("xyz")}
        out["mean_abs_z_error_m"] = float(np.mean(np.abs(e[:, 2])))
    eul = sig["euler"]
    tilt = np.degrees(np.arccos(np.clip(np.cos(eul[:, 0]) * np.cos(eul[:, 1]), -1, 1)))
    out["max_tilt_deg"] = float(np.max(tilt))
    # attitude oscillation: half peak-to-peak of roll about its 1 s moving mean
    out["roll_oscillation_deg"] = _oscillation_deg(sig["t"], eul[:, 0])
    out["pitch_oscillation_deg"] = _oscillation_deg(sig["t"], eul[:, 1])
    out["source"] = "analysis fallback (quad_metrics not installed)"
    return out


def _oscillation_deg(t, angle_rad, window_s: float = 1.0) -> float:
    """Half peak-to-peak (deg) of ``angle_rad`` after removing its ``window_s`` moving mean."""
    if t.size < 3:
        return float("nan")
    dt = float(np.median(np.diff(t)))
    n = max(1, int(round(window_s / dt)))
    a = np.unwrap(angle_rad)
    kernel = np.ones(n) / n
    mean = np.convolve(a, kernel, mode="same")
    half = n // 2
    core = slice(half, a.size - half) if a.size > 2 * half + 1 else slice(None)
    d = (a - mean)[core]
    return float(np.degrees(0.5 * (d.max() - d.min()))) if d.size else float("nan")


def metrics(sig: dict, bag: BagData | None = None) -> dict:
    """Quadrotor metrics (see module docstring)."""
    if not sig:
        return {}
    m: dict = {}
    core = None
    try:
        from . import quad_metrics  # noqa: F401
        from . import core_adapters

        core = core_adapters.quad(sig)
    except ImportError:
        core = None
    m["tracking"] = core if core is not None else _fallback_tracking(sig)
    t = sig["t"]
    m["duration_s"] = float(t[-1] - t[0]) if t.size > 1 else 0.0
    if "est" in sig:
        e = sig["est"]
        truth = np.column_stack([interp(t, sig["pos"][:, i], e["t"]) for i in range(3)])
        err = e["pos"] - truth
        ok = np.isfinite(err).all(axis=1)
        troll = interp(t, np.unwrap(sig["euler"][:, 0]), e["t"])
        tpitch = interp(t, sig["euler"][:, 1], e["t"])
        att = np.degrees(np.column_stack([np.unwrap(e["euler"][:, 0]) - troll, e["euler"][:, 1] - tpitch]))
        oka = np.isfinite(att).all(axis=1)
        m["estimator_error"] = {
            "position_rms_m": {a: float(np.sqrt(np.mean(err[ok, i] ** 2))) for i, a in enumerate("xyz")},
            "position_max_m": {a: float(np.max(np.abs(err[ok, i]))) for i, a in enumerate("xyz")} if ok.any() else {},
            "roll_rms_deg": float(np.sqrt(np.mean(att[oka, 0] ** 2))) if oka.any() else float("nan"),
            "pitch_rms_deg": float(np.sqrt(np.mean(att[oka, 1] ** 2))) if oka.any() else float("nan")}
    if "battery" in sig:
        b = sig["battery"]
        m["battery"] = {"min_voltage_v": float(np.nanmin(b["voltage"])),
                        "start_voltage_v": float(b["voltage"][0])}
        if np.isfinite(b["current"]).any():
            m["battery"]["energy_wh"] = float(np.trapezoid(np.nan_to_num(b["voltage"] * b["current"]), b["t"]) / 3600)
            m["battery"]["max_current_a"] = float(np.nanmax(b["current"]))
    if "motor" in sig:
        mt = sig["motor"]
        thr = mt["throttle"]
        sat = (thr >= SAT_HIGH) | (thr <= SAT_LOW)
        dt = np.diff(mt["t"], append=mt["t"][-1])
        any_sat = sat.any(axis=1)
        m["motor"] = {"saturation_time_s": float(np.sum(dt[any_sat])),
                      "saturation_fraction": float(np.mean(any_sat)),
                      "throttle_max": float(np.nanmax(thr)), "throttle_mean": float(np.nanmean(thr))}
    if "wind" in sig:
        m["wind_speed_m_s"] = stats(np.linalg.norm(sig["wind"]["v"], axis=1))
    return m


def criteria(m: dict) -> list[dict]:
    """The seed's disturbance verdicts: z error > 0.3 m, roll oscillation > 5°."""
    rows = []
    tr = m.get("tracking", {})
    verdicts = tr.get("verdicts")
    if isinstance(verdicts, list) and verdicts:
        return [criterion(v.get("name", "verdict"), v.get("value", float("nan")), v.get("limit", float("nan")),
                          v.get("passed"), v.get("reason", ""), v.get("unit", ""), v.get("basis", "seed 000 §4.4"))
                for v in verdicts]
    zmax = tr.get("tracking_max_m", {}).get("z")
    if zmax is not None:
        ok = zmax <= Z_ERROR_LIMIT_M
        rows.append(criterion("altitude error (max |z error|)", zmax, Z_ERROR_LIMIT_M, ok,
                              "altitude held" if ok else "altitude-loop gain too low", "m",
                              "seed 000 §4.4: z error > 0.3 m means altitude gain too low"))
    osc = tr.get("roll_oscillation_deg", tr.get("attitude_oscillation_deg"))
    if isinstance(osc, dict):
        osc = osc.get("roll", max(osc.values()) if osc else None)
    if osc is not None and np.isfinite(osc):
        ok = osc <= ROLL_OSC_LIMIT_DEG
        rows.append(criterion("roll oscillation", osc, ROLL_OSC_LIMIT_DEG, ok,
                              "attitude loop damped" if ok else "attitude-loop bandwidth too low", "deg",
                              "seed 000 §4.4: roll oscillation > 5° means attitude bandwidth too low"))
    return rows


def figures(sig: dict, m: dict, out_dir: Path) -> list[tuple[str, Path]]:
    """Trajectory, position and error, attitude, motors and battery."""
    out = []
    if not sig:
        return out
    t = sig["t"]
    pos = sig["pos"]
    fig, (ax,) = plots.figure(1, height_in=4.0)
    ax.plot(pos[:, 0], pos[:, 1], label="flown (truth)")
    if "ref_pos" in sig:
        ax.plot(sig["ref_pos"][:, 0], sig["ref_pos"][:, 1], "--", label="reference")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="best")
    ax.set_title("Horizontal path (world ENU)")
    out.append(("Horizontal path", plots.save(fig, out_dir / "quad_path.png")))
    panels = []
    for i, a in enumerate("xyz"):
        lines = [(pos[:, i], f"{a} flown")]
        if "ref_pos" in sig:
            lines.append((sig["ref_pos"][:, i], f"{a} reference", {"ls": "--"}))
        panels.append({"ylabel": f"{a} [m]", "lines": lines})
    if "ref_pos" in sig:
        e = pos - sig["ref_pos"]
        panels.append({"ylabel": "error [m]", "lines": [(e[:, i], f"e_{a}") for i, a in enumerate("xyz")],
                       "hlines": [(Z_ERROR_LIMIT_M, "z limit 0.3 m", "C3"), (-Z_ERROR_LIMIT_M, "", "C3")]})
    out.append(("Position tracking", plots.save(plots.time_panels("Position and tracking error", t, panels),
                                               out_dir / "quad_position.png")))
    eul = np.degrees(sig["euler"])
    panels = [{"ylabel": "roll, pitch [deg]", "lines": [(eul[:, 0], "roll φ"), (eul[:, 1], "pitch θ")]},
              {"ylabel": "yaw [deg]", "lines": [(eul[:, 2], "yaw ψ")] +
               ([(np.degrees(sig["ref_yaw"]), "yaw reference", {"ls": "--"})] if "ref_yaw" in sig else [])},
              {"ylabel": "body rate [rad/s]", "lines": [(sig["omega_body"][:, i], n) for i, n in enumerate("pqr")]}]
    out.append(("Attitude", plots.save(plots.time_panels("Attitude (ZYX Euler, display only)", t, panels),
                                      out_dir / "quad_attitude.png")))
    panels = []
    if "motor" in sig:
        mt = sig["motor"]
        panels.append({"ylabel": "throttle [-]", "lines": [((mt["t"], mt["throttle"][:, i]), f"rotor {i}")
                                                           for i in range(4)]})
    if "battery" in sig:
        b = sig["battery"]
        panels.append({"ylabel": "battery voltage [V]", "lines": [((b["t"], b["voltage"]), "voltage")]})
        if np.isfinite(b["current"]).any():
            panels.append({"ylabel": "battery current [A]", "lines": [((b["t"], b["current"]), "current")]})
    if panels:
        out.append(("Motors and battery", plots.save(plots.time_panels("Motors and battery", None, panels),
                                                    out_dir / "quad_power.png")))
    return out


def overlay_series(sig: dict) -> tuple[np.ndarray, dict]:
    """(t, columns) for comparison plots."""
    data = {f"pos_{a}": sig["pos"][:, i] for i, a in enumerate("xyz")}
    if "ref_pos" in sig:
        e = sig["pos"] - sig["ref_pos"]
        data.update({f"err_{a}": e[:, i] for i, a in enumerate("xyz")})
    data["roll_deg"] = np.degrees(sig["euler"][:, 0])
    data["pitch_deg"] = np.degrees(sig["euler"][:, 1])
    return sig["t"], data

