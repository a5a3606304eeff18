"""``flightwind sim quad`` (closed-loop batch run) and ``flightwind tune quad`` (loop analysis)."""
from __future__ import annotations

import argparse
import logging

from flightwind_ros.core.faults import protection_summary_lines

log = logging.getLogger("flightwind.sim.quad")

DEFAULT_SCENARIO = "quad_figure8.yaml"


def _scenario_path(name: str | None) -> str:
    from flightwind_ros.core.paths import find_scenario

    return str(find_scenario(DEFAULT_SCENARIO if name is None else name))


def _fmt_xyz(d: dict) -> str:
    return ", ".join(f"{k} {v * 100:.2f}" for k, v in d.items()) + " cm"


def _rtf_text(m: dict) -> str:
    """Both real-time factors side by side (see quad.sim.RTF_NOTE)."""
    rtf = m.get("real_time_factor")
    txt = f"real-time factor {rtf:.1f}x (simulation loop, kernels loaded)" if rtf else "real-time factor n/a"
    if m.get("real_time_factor_wall"):
        txt += (f"; {m['real_time_factor_wall']:.1f}x wall (incl. {m.get('setup_s', 0.0):.2f} s set-up, "
                f"{m.get('kernel_load_s', 0.0):.2f} s kernel load, {m.get('metrics_s', 0.0):.2f} s metrics)")
    return txt


def _summary(m: dict) -> str:
    head = (f"scenario {m['scenario']} ({m['controller']}, estimator in loop: {m['estimator_in_loop']}): "
            f"{m['sim_duration_s']:.1f} s simulated in {m['wall_time_s']:.2f} s -> {_rtf_text(m)}")
    if not m.get("samples"):
        return head + "\n  no samples logged: no metrics"
    lines = [head,
             f"  tracking RMS {_fmt_xyz(m['tracking_rms_m'])}; max {_fmt_xyz(m['tracking_max_m'])}",
             f"  mean |z error| {m['mean_abs_z_error_m'] * 100:.2f} cm, max tilt {m['max_tilt_deg']:.1f} deg, "
             f"attitude oscillation roll {m['attitude_oscillation_deg']['roll']:.2f} deg, pitch "
             f"{m['attitude_oscillation_deg']['pitch']:.2f} deg (about the command: > "
             f"{m.get('attitude_oscillation_highpass_hz', 1.0):g} Hz)"]
    e = m.get("estimator_error") or {}
    if e:
        lines.append(f"  estimator error: position RMS {e['position_rms_m']:.3f} m, tilt RMS {e['tilt_rms_deg']:.2f} deg"
                     f" (max {e['tilt_max_deg']:.2f})")
    if m.get("rise_time_s") is not None:
        lines.append(f"  z step: rise {m['rise_time_s']:.2f} s, overshoot {m['overshoot_pct']:.1f} %, settling "
                     f"{m['settling_time_s']} s")
    lines.append(f"  battery: min {m['min_battery_voltage_v']:.2f} V, energy {m['energy_used_wh']:.2f} Wh, "
                 f"final SoC {m.get('final_soc', float('nan')):.3f}")
    lines += protection_summary_lines(m.get("faults"))
    if m.get("disturbance"):
        d = m["disturbance"]
        lines.append(f"  disturbance test: {'PASS' if d['pass'] else 'FAIL'} — " + "; ".join(d["reasons"]))
    en = m.get("endurance")
    if en:
        lines.append(f"  endurance: hover {en['hover_time_min']:.2f} min from SoC {en['from_soc']:.2f} to "
                     f"{en['to_soc']:.2f}{'' if en['reached_reserve'] else ' (reserve NOT reached)'} "
                     f"(analytic {en['analytic_hover_time_min']:.2f} min), {en['total_mass_kg']:.2f} kg, "
                     f"mean {en['mean_power_w']:.0f} W, energy {en['energy_used_wh']:.1f} Wh, "
                     f"min {en['min_battery_voltage_v']:.2f} V")
    if m.get("stopped"):
        lines.append(f"  stopped: {m['stopped']}")
    return "\n".join(lines)


def _sim(args: argparse.Namespace) -> int:
    from flightwind_ros.cli import emit
    from flightwind_ros.quad.sim import run_scenario

    path = _scenario_path(args.scenario)
    est = None if args.estimator is None else args.estimator == "on"
    res = run_scenario(path, duration_s=args.duration, out_dir=args.out, estimator_enabled=est,
                       progress=not args.json, engine=getattr(args, "engine", None))
    m = dict(res.metrics)
    if args.out:
        m["output"] = res.info.get("paths")
    emit(args, m, _summary)
    d = m.get("disturbance")
    return 1 if d and not d["pass"] else 0


def tune_report(scenario: str | None) -> dict:
    """Loop analysis of the scenario's controller on its vehicle."""
    from flightwind_ros.quad.controller import loop_analysis
    from flightwind_ros.quad.scenario import load_scenario
    from flightwind_ros.quad.controller import load_controller_params
    from flightwind_ros.quad.vehicle import load_vehicle

    sc = load_scenario(_scenario_path(scenario))
    veh = load_vehicle(sc.vehicle_path(), sc.vehicle_overrides)
    p = load_controller_params(sc.controller_path(), sc.controller_overrides)
    a = loop_analysis(p, veh)
    from flightwind_ros.quad.controller import GAIN_MARGIN_NOTE

    a["gain_margin_note"] = GAIN_MARGIN_NOTE
    a["scenario"] = sc.name
    a["vehicle"] = veh.name
    if p["type"] == "cascade":
        a["bandwidth_rule"] = {"min_ratio": p["bandwidth.min_ratio"], "ratio": a["bandwidth_ratio"],
                               "pass": a["bandwidth_ratio"] >= p["bandwidth.min_ratio"]}
    for k in ("K",):
        a.pop(k, None)

    def cplx(v):
        if isinstance(v, complex):
            return [v.real, v.imag]
        if isinstance(v, list):
            return [cplx(x) for x in v]
        if isinstance(v, dict):
            return {k: cplx(x) for k, x in v.items()}
        return v

    return cplx(a)


def _tune_text(a: dict) -> str:
    if a["type"] != "cascade":
        poles = ", ".join(f"{re:.2f}{im:+.2f}j" for re, im in a["closed_loop_poles"])
        return f"{a['scenario']} ({a['vehicle']}): full-state LQR closed-loop poles: {poles}"
    lines = [f"{a['scenario']} ({a['vehicle']}): motor time constant {a['motor_time_constant_s'] * 1e3:.1f} ms",
             "loop        bandwidth     gain margin up / down (at rad/s)   phase margin  crossover    |1+L|min"]
    cond = False
    for grp in ("inner", "outer"):
        for ax, d in a[grp].items():
            up = d.get("gain_margin_upper_db")
            lo = d.get("gain_margin_lower_db")
            gu = "inf" if up is None else f"+{up:.1f} dB ({d['gain_margin_upper_rad_s']:.3g})"
            gl = "-" if lo is None else f"{lo:.1f} dB ({d['gain_margin_lower_rad_s']:.3g})"
            cond = cond or bool(d.get("conditionally_stable"))
            pm = "-" if d["phase_margin_deg"] is None else f"{d['phase_margin_deg']:.1f} deg"
            wc = "-" if d["crossover_rad_s"] is None else f"{d['crossover_rad_s']:.2f} rad/s"
            sm = "-" if d.get("stability_margin") is None else f"{d['stability_margin']:.2f}"
            lines.append(f"{grp[:5]} {ax:<5}  {d['bandwidth_rad_s']:6.2f} rad/s  {gu:>17} / {gl:<16}  {pm:>11}  "
                         f"{wc:>11}  {sm:>6}")
    if cond:
        lines.append("  gain margins: 'up' = the loop gain may rise by this much before instability; 'down' = the "
                     "lower gain margin of a conditionally stable loop (the integrator on 1/s^2 gives -270 deg of "
                     "phase at low frequency, so too LITTLE gain destabilises it too). python-control's margin() "
                     "reports whichever is closer to 0 dB (gain_margin_db in --json); |1+L|min = stability margin.")
    r = a["bandwidth_rule"]
    lines.append(f"bandwidth rule: inner {a['inner_bandwidth_rad_s']:.2f} rad/s (roll/pitch set-point -> attitude) / outer "
                 f"{a['outer_bandwidth_rad_s']:.2f} rad/s = {r['ratio']:.2f} (>= {r['min_ratio']:g}: "
                 f"{'ok' if r['pass'] else 'BROKEN'})")
    lines.append("LQR closed-loop eigenvalues: " + ", ".join(f"{re:.2f}{im:+.2f}j" for re, im in a["lqr_eigenvalues"]))
    return "\n".join(lines)


def _tune(args: argparse.Namespace) -> int:
    from flightwind_ros.cli import emit

    a = tune_report(args.scenario)
    emit(args, a, _tune_text)
    return 0


def register(sub, groups) -> None:
    """Add ``sim quad`` and ``tune quad``."""
    from flightwind_ros.cli import add_json_flag

    p = groups["sim"].add_parser("quad", help="quadrotor closed loop (trajectory, LQR/PID, plant, sensors, estimator)",
                                 description="Run a quadrotor scenario without ROS as fast as possible; write the "
                                             "time series (NPZ + CSV) and metrics.json with --out.")
    p.add_argument("--scenario", default=None,
                   help=f"scenario file or shipped name (default: {DEFAULT_SCENARIO})")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    p.add_argument("--out", default=None, help="output folder for timeseries.npz/.csv and metrics.json")
    p.add_argument("--estimator", choices=("on", "off"), default=None,
                   help="controller on the estimate (on) or on the true state (off); default: the scenario's")
    p.add_argument("--engine", choices=("numba", "python"), default=None,
                   help="compiled kernels (numba, default when installed) or the readable reference objects "
                        "(python); both give the same numbers")
    add_json_flag(p)
    p.set_defaults(func=_sim)
    t = groups["tune"].add_parser("quad", help="loop bandwidths, margins and closed-loop poles of the controller",
                                  description="Linearised loop analysis (python-control) of a scenario's controller.")
    t.add_argument("--scenario", default=None, help=f"scenario file or name (default: {DEFAULT_SCENARIO})")
    add_json_flag(t)
    t.set_defaults(func=_tune)
