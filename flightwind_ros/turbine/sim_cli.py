"""``flightwind sim turbine`` (closed-loop batch run) and ``flightwind tune turbine`` (pitch-loop design)."""
from __future__ import annotations

import logging
import math
import sys

from flightwind_ros.core.faults import protection_summary_lines

log = logging.getLogger("flightwind.turbine")


def register(sub, groups) -> None:
    """Add ``sim turbine`` and ``tune turbine`` to the CLI."""
    from flightwind_ros.cli import add_json_flag

    p = groups["sim"].add_parser("turbine", help="closed-loop wind turbine run (no ROS): time series + metrics.json",
                                 description="Run a turbine scenario: wind -> BEM rotor -> drivetrain/tower/pitch "
                                             "<-> controller <-> generator (ideal or averaged DFIG/grid).")
    p.add_argument("--scenario", required=True, help="scenario YAML, e.g. config/scenarios/turbine_gust.yaml")
    p.add_argument("--duration", type=_positive_seconds, default=None, metavar="S",
                   help="simulated seconds, finite and > 0 (default: the scenario's; ignored by a power curve)")
    p.add_argument("--out", default=None, help="output folder for timeseries.npz/csv and metrics.json")
    p.add_argument("--csv", action="store_true", help="write the time series as CSV instead of NPZ")
    add_json_flag(p)
    p.set_defaults(func=_sim)

    t = groups["tune"].add_parser("turbine", help="pitch-loop design (dP/dθ, gains and closed-loop ζ, ω_n per "
                                                  "wind speed) and drivetrain mode",
                                  description="Print the drivetrain torsional mode, tower mode, the BEM pitch "
                                              "sensitivity per region-3 wind speed, the pitch gains of each design "
                                              "and the closed-loop ζ and ω_n each achieves there.")
    t.add_argument("--turbine", default=None, help="turbine.yaml (default: shipped NREL 5-MW)")
    add_json_flag(t)
    t.set_defaults(func=_tune)


def _positive_seconds(text: str) -> float:
    """argparse type: a finite number of seconds > 0 (``--duration 0`` used to mean 'the scenario's')."""
    import argparse

    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of seconds, got {text!r}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds > 0, got {text!r}")
    return v


def _progress(done, total, *_):
    print(f"[flightwind.turbine] {done:.0f}/{total:.0f}", file=sys.stderr, flush=True)


def _sim(args) -> int:
    from flightwind_ros.cli import emit
    from flightwind_ros.turbine.scenario import load_scenario
    from flightwind_ros.turbine.sim import run_scenario

    sc = load_scenario(args.scenario)
    if sc.ignored_sections:
        log.debug("ignoring sections %s", sc.ignored_sections)
    m = run_scenario(sc, args.duration, args.out, "csv" if args.csv else "npz", progress=_progress)
    m.pop("_series", None)
    emit(args, m, _sim_text)
    return 0


def _sim_text(m: dict) -> str:
    lines = [f"scenario {m['scenario']} ({m['kind']}, generator {m['generator']})"]
    if m["kind"] == "power_curve":
        lines.append(f"{'V m/s':>6} {'rpm':>7} {'pitch°':>7} {'P_el MW':>8} {'P_aero MW':>9} {'T kN':>7}")
        for r in m["power_curve"]:
            lines.append(f"{r['wind_m_s']:6.1f} {r['rotor_rpm']:7.3f} {r['pitch_deg']:7.2f} {r['power_elec_w'] / 1e6:8.3f} "
                         f"{r['power_aero_w'] / 1e6:9.3f} {r['thrust_n'] / 1e3:7.1f}")
        if m.get("rated_point"):
            rp = m["rated_point"]
            lines.append(f"model rated wind (rated power first reached): {rp['wind_m_s']:.3f} m/s at {rp['rotor_rpm']:.2f} rpm, "
                         f"CP {rp['cp']:.4f} (published NREL 5-MW: {rp['published_wind_m_s']} m/s)")
    else:
        pe = m["power_elec_w"]
        lines += [f"mean electrical power {pe['mean'] / 1e6:.3f} MW (10-min means: "
                  f"{', '.join(f'{x / 1e6:.3f}' for x in m['power_elec_10min_mean_w']) or 'run < 10 min'})",
                  f"CP (mean) {m['cp_mean']:.3f}",
                  f"rotor speed {m['rotor_speed_rpm']['mean']:.3f} rpm (std {m['rotor_speed_rpm']['std']:.3f}, "
                  f"max {m['rotor_speed_rpm']['max']:.3f})",
                  f"pitch {m['pitch_deg']['mean']:.2f} deg (std {m['pitch_deg']['std']:.2f}, max {m['pitch_deg']['max']:.2f})",
                  f"max thrust {m['thrust_max_n'] / 1e3:.1f} kN, max tower-base moment "
                  f"{m['tower_base_moment_max_nm'] / 1e6:.2f} MN·m"]
        if m.get("lvrt"):
            v = m["lvrt"]
            e = m.get("electrical", {})
            lines.append(f"LVRT: ride-through {v['ride_through']}, curve compliant {v['curve_compliant']}, "
                         f"reactive current at the law after {v['response_time_s'] * 1e3:.0f} ms "
                         f"(90 % after {v.get('rise_time_s', float('nan')) * 1e3:.0f} ms; required "
                         f"{v.get('required_response_time_s', float('nan')) * 1e3:.0f} ms, ok {v['response_ok']})")
            if "i_converter_peak_pu" in e:
                lines.append(f"      RSC current peak {e['i_converter_peak_pu']:.2f} pu (trip "
                             f"{e['converter_trip_current_pu']:.2f}), winding peak {e['i_rotor_winding_peak_pu']:.2f} pu, "
                             f"crowbar {e['crowbar_firings']}x, {e['crowbar_energy_j'] / 1e3:.0f} kJ "
                             f"(rating {e['crowbar_energy_rating_j'] / 1e3:.0f} kJ), DC max {e['v_dc_max_v']:.0f} V")
    lines += protection_summary_lines(m.get("faults"))
    if "real_time_factor_wall" in m:
        lines.append(f"real-time factor {m['real_time_factor']:.1f}x (time-stepping loop); "
                     f"{m['real_time_factor_wall']:.1f}x including {m['setup_s']:.2f} s set-up")
    else:
        lines.append(f"real-time factor {m['real_time_factor']:.1f}x")
    if m.get("outputs"):
        o = m["outputs"]
        files = [o.get("timeseries")] if o.get("timeseries") else []
        if o.get("operating_point_series"):
            files.append(f"{len(o['operating_point_series'])} operating-point series")
        lines.append(f"wrote {o['metrics']}" + (", " + ", ".join(files) if files else ""))
    return "\n".join(lines)


def tune_report(turbine_file=None) -> dict:
    """Figures of ``flightwind tune turbine``.

    Per region-3 wind speed: the pitch, ∂P/∂θ with equilibrium wake (what the quasi-steady runner sees)
    and frozen wake ([J09]'s linearisation), and for each gain design the local K_P, K_I and the
    closed-loop ζ, ω_n of the linear loop that runs (rotor, generator, speed filter, actuator).
    """
    from flightwind_ros.turbine.drivetrain import TwoMassDrivetrain
    from flightwind_ros.turbine.pitch_control import (closed_loop_speed_mode, design_operating_points,
                                                      design_pitch_gains, fit_gain_schedule,
                                                      operating_point_plant)
    from flightwind_ros.turbine.sim import aero_power_function, load_rotor
    from flightwind_ros.turbine.tower import TowerForeAft
    from flightwind_ros.turbine.turbine_params import load_turbine_params

    params = load_turbine_params(turbine_file)
    dt = TwoMassDrivetrain.from_params(params)
    tw = TowerForeAft.from_params(params)
    rotor, table = load_rotor(params)
    p = aero_power_function(table)
    pts = design_operating_points(params, p, rotor=rotor)
    winds = [pt.wind_m_s for pt in pts]
    gains = {d: design_pitch_gains(params, p, d, winds_m_s=winds)
             for d in ("nrel", "pole_placement", "ziegler_nichols")}
    designs = {d: {"kp_s": g.kp_s, "ki": g.ki, "kk_deg": g.kk_deg, "schedule": "table" if g.table else "discon"}
               for d, g in gains.items()}
    dp0_f, kk_f = fit_gain_schedule(pts, frozen=True)
    dp0_e, kk_e = fit_gain_schedule(pts, frozen=False)
    gains_per_pitch = []
    for pt in pts:
        row = {"wind_m_s": pt.wind_m_s, "pitch_deg": math.degrees(pt.pitch_rad),
               "dp_dtheta_mw_per_rad": pt.dp_dtheta_w_per_rad / 1e6,
               "dp_dtheta_frozen_mw_per_rad": pt.dp_dtheta_frozen_w_per_rad / 1e6}
        plant = operating_point_plant(params, pt)
        for d, g in gains.items():
            kp, ki = g.local_gains(pt.pitch_rad)
            mode = closed_loop_speed_mode(plant, kp, ki)
            row.update({f"{d}_kp_s": kp, f"{d}_ki": ki, f"{d}_zeta": mode["zeta"],
                        f"{d}_omega_n_rad_s": mode["omega_n_rad_s"], f"{d}_stable": mode["stable"]})
        gains_per_pitch.append(row)
    c = params.section("controller.pitch")
    return {
        "drivetrain": {"natural_frequency_hz": dt.natural_frequency_hz(), "damping_ratio": dt.damping_ratio(),
                       "total_inertia_lss_kg_m2": dt.total_inertia_lss_kg_m2},
        "tower": {"natural_frequency_hz": tw.natural_frequency_hz, "modal_mass_kg": tw.modal_mass_kg,
                  "stiffness_n_m": tw.stiffness_n_m},
        "pitch_sensitivity": {"dp_dtheta0_mw_per_rad": dp0_f / 1e6, "kk_deg": math.degrees(kk_f), "wake": "frozen",
                              "equilibrium_dp_dtheta0_mw_per_rad": dp0_e / 1e6,
                              "equilibrium_kk_deg": math.degrees(kk_e),
                              "published_dp_dtheta0_mw_per_rad": -25.52, "published_kk_deg": 6.302336},
        "design_target": {"zeta": c["design_zeta"], "omega_n_rad_s": c["design_omega_n_rad_s"]},
        "designs": designs,
        "gains_per_pitch": gains_per_pitch,
    }


def _tune_text(r: dict) -> str:
    d = r["drivetrain"]
    s = r["pitch_sensitivity"]
    lines = [f"drivetrain torsion: {d['natural_frequency_hz']:.3f} Hz, zeta {d['damping_ratio']:.3f}, "
             f"J_total {d['total_inertia_lss_kg_m2']:.4g} kg m^2 (LSS)",
             f"tower fore-aft: {r['tower']['natural_frequency_hz']:.3f} Hz, "
             f"modal mass {r['tower']['modal_mass_kg']:.4g} kg",
             f"BEM pitch sensitivity, frozen wake (J09's linearisation): "
             f"dP/dθ(0) = {s['dp_dtheta0_mw_per_rad']:.2f} MW/rad, θ_K = {s['kk_deg']:.3f}° "
             f"(J09: {s['published_dp_dtheta0_mw_per_rad']:.2f} MW/rad, {s['published_kk_deg']:.3f}°)",
             f"  equilibrium wake (the quasi-steady runner): "
             f"dP/dθ(0) = {s['equilibrium_dp_dtheta0_mw_per_rad']:.2f} MW/rad, "
             f"θ_K = {s['equilibrium_kk_deg']:.3f}° (vanishes at fine pitch: the CP optimum)"]
    for k, g in r["designs"].items():
        lines.append(f"  {k:16s} KP(0) = {g['kp_s']:.5f} s, KI(0) = {g['ki']:.5f}, θ_K = {g['kk_deg']:.3f}° "
                     f"({g['schedule']} schedule)")
    t = r["design_target"]
    lines.append(f"closed-loop rotor-speed mode of the linear loop (design: zeta {t['zeta']}, "
                 f"omega_n {t['omega_n_rad_s']} rad/s); dP/dθ in MW/rad, KP the local small-signal gain in s")
    lines.append(f"{'V':>6} {'pitch°':>6} {'eq':>7} {'frozen':>7} | {'KP nrel':>8} {'ζ':>5} {'ωn':>5} | "
                 f"{'KP pole':>8} {'ζ':>5} {'ωn':>5} | {'KP ZN':>8} {'ζ':>6} {'ωn':>5}")
    for row in r["gains_per_pitch"]:
        cells = " | ".join(f"{row[f'{k}_kp_s']:8.5f} {row[f'{k}_zeta']:5.2f} {row[f'{k}_omega_n_rad_s']:5.2f}"
                           for k in ("nrel", "pole_placement", "ziegler_nichols"))
        lines.append(f"{row['wind_m_s']:6.2f} {row['pitch_deg']:6.2f} {row['dp_dtheta_mw_per_rad']:7.2f} "
                     f"{row['dp_dtheta_frozen_mw_per_rad']:7.2f} | {cells}")
    return "\n".join(lines)


def _tune(args) -> int:
    from flightwind_ros.cli import emit

    emit(args, tune_report(args.turbine), _tune_text)
    return 0
