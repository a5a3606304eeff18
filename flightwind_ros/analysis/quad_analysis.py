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
from .signals import criterion, hold, stats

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
                      "quat_xyzw": np.column_stack(qe), "euler": quat_to_euler(*qe),
                      "vel_world": rotate_body_to_world(*qe, np.column_stack([est.col("vx"), est.col("vy"),
                                                                              est.col("vz")]))}
    rs = bag.get("/quad/rotor_state")
    if rs is not None:
        sig["rotor"] = {"t": rs.time_s(t0), "omega": np.column_stack([rs.col(f"rotor_{i}.velocity") for i in range(4)])}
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


def disturbance_onset(sig: dict, threshold_m_s: float = 0.1) -> float | None:
    """Time of the first wind change above ``threshold_m_s`` from its initial value (the seed's wind step)."""
    w = sig.get("wind")
    if not w or w["t"].size < 2:
        return None
    dv = np.linalg.norm(w["v"] - w["v"][0], axis=1)
    k = np.flatnonzero(dv > threshold_m_s)
    return float(w["t"][k[0]]) if k.size else None


def scenario_section(run_info: dict) -> dict:
    """The ``scenario`` section of the run's scenario (metrics_start_s, disturbance_time_s, pass limits)."""
    sc = (run_info or {}).get("scenario")
    if isinstance(sc, dict) and isinstance(sc.get("scenario"), dict):
        return sc["scenario"]
    return sc if isinstance(sc, dict) else {}


def metrics(sig: dict, bag: BagData | None = None) -> dict:
    """Quadrotor metrics: the batch runner's (:func:`quad_metrics.compute_metrics`, same keys as its
    metrics.json) plus motor saturation time and wind statistics."""
    from . import core_adapters

    if not sig:
        return {}
    sc = scenario_section(bag.run_info if bag is not None else {})
    onset = disturbance_onset(sig)
    m = core_adapters.quad(sig, sc, onset)
    m["disturbance_onset_source"] = ("scenario" if float(sc.get("disturbance_time_s", -1.0)) >= 0
                                     else ("wind step in /quad/wind" if onset is not None else "none"))
    t = sig["t"]
    m["duration_s"] = float(t[-1] - t[0]) if t.size > 1 else 0.0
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
    """The seed's disturbance verdicts (z error > 0.3 m: altitude gain too low; roll oscillation > 5°:
    attitude bandwidth too low), judged after the disturbance onset; n/a without a disturbance."""
    d = m.get("disturbance")
    basis_z = "seed 000 §4.4: z error > 0.3 m means altitude gain too low"
    basis_r = "seed 000 §4.4: roll oscillation > 5° means attitude bandwidth too low"
    if not d or "z_error_max_m" not in d:
        rows = []
        if "tracking_max_m" in m:
            rows.append(criterion("altitude error after the disturbance", m["tracking_max_m"]["z"], Z_ERROR_LIMIT_M,
                                  None, "no wind disturbance in this run: criterion not applicable", "m", basis_z))
        return rows
    zl, rl = d.get("z_limit_m", Z_ERROR_LIMIT_M), d.get("roll_limit_deg", ROLL_OSC_LIMIT_DEG)
    okz = d["z_error_max_m"] < zl
    okr = d["roll_oscillation_deg"] < rl
    on = f" (after the onset at {d['onset_s']:.2f} s)"
    return [criterion("altitude error (max |z error|)", d["z_error_max_m"], zl, okz,
                      ("altitude held" if okz else "altitude-loop gain too low"), "m", basis_z + on),
            criterion("roll oscillation", d["roll_oscillation_deg"], rl, okr,
                      ("attitude loop damped" if okr else "attitude-loop bandwidth too low"), "deg", basis_r + on)]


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

