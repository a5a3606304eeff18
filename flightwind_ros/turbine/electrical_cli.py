"""``flightwind tune grid``: converter loop figures and DFIG operating points of a grid-interface config."""
from __future__ import annotations

import math
import time

from flightwind_ros.turbine import converter as conv

# NREL 5-MW generator torque schedule points (region 2: k w^2 with k = 2.332287 N m/(rad/s)^2; rated)
_K_REGION2 = 2.332287
_SPEEDS_RPM = (670.0, 800.0, 900.0, 1000.0, 1100.0, 1173.7)


def register(sub, groups) -> None:
    from flightwind_ros.cli import add_json_flag

    p = groups["tune"].add_parser(
        "grid", help="RSC/GSC current loops, DC-link loop and DFIG operating points",
        description="Print the rotor- and grid-side current-loop bandwidths and phase margins "
                    "(python-control on the sampled decoupled loop, and on the full network model), "
                    "the DC-link loop, a steady-state operating-point table and the model's cost "
                    "per simulated second.")
    p.add_argument("--config", default=None, help="grid-interface parameter file (default: shipped NREL 5-MW)")
    p.add_argument("--no-bench", action="store_true", help="skip the cost measurement")
    add_json_flag(p)
    p.set_defaults(func=_tune_grid)


def tune_grid(config=None, bench: bool = True) -> dict:
    """Figures of a grid-interface configuration (see :func:`register`)."""
    from flightwind_ros.turbine.grid_interface import GridInterface

    gi = GridInterface.from_config(config)
    p = gi.p
    rated_w = gi.values["dfig.rated_speed_rpm"] * math.pi / 30.0
    loops = {}
    for name, l_pu, r_pu, gains, bw in (
            ("rsc", gi.lr_transient, p.rr, gi.rsc_gains, gi.values["rsc.bandwidth_hz"]),
            ("gsc", gi.lf, gi.rf, gi.gsc_gains, gi.values["gsc.bandwidth_hz"])):
        loop, closed = conv.current_loop_discrete(l_pu, r_pu, p.omega_b, gains, gi.ts)
        fig = conv.loop_figures(loop, closed)
        full = gi.complex_vector_loop(rated_w, name)
        loops[name] = {"design_bandwidth_hz": bw, "kp_pu": gains.kp, "ki_pu_per_s": gains.ki, **fig,
                       "full_model_pos_crossover_hz": full["pos_crossover_hz"],
                       "full_model_pos_phase_margin_deg": full["pos_phase_margin_deg"],
                       "full_model_pos_bandwidth_hz": full["pos_bandwidth_hz"],
                       "full_model_neg_phase_margin_deg": full["neg_phase_margin_deg"],
                       "full_model_neg_crossover_hz": full["neg_crossover_hz"]}
    loop, closed = conv.dc_link_loop(gi.cdc, gi.vdc_ref, gi.dc_gains, gi.values["gsc.bandwidth_hz"], p.s_base_va)
    loops["dc_link"] = {"kp_w_per_v": gi.dc_gains.kp, "ki_w_per_v_s": gi.dc_gains.ki,
                        **conv.loop_figures(loop, closed)}
    rated_t = gi.values["dfig.rated_torque_nm"]
    table = []
    for rpm in _SPEEDS_RPM:
        w = rpm * math.pi / 30.0
        torque = min(_K_REGION2 * w * w, rated_t) if rpm < _SPEEDS_RPM[-1] else rated_t
        out = gi.reset(w, torque)
        table.append({"speed_rpm": rpm, "slip": out["slip"], "torque_nm": out["torque_em_nm"],
                      "p_stator_w": out["p_stator_w"], "p_rotor_w": out["p_rotor_w"], "p_grid_w": out["p_grid_w"],
                      "q_grid_var": out["q_grid_var"], "i_rotor_pu": out["i_rotor_pu"],
                      "i_rotor_a": out["i_rotor_a"], "efficiency": out["p_grid_w"] / out["p_mech_w"]})
    result = {"config": str(config) if config else "default", "sample_rate_hz": 1.0 / gi.ts,
              "loops": loops, "operating_points": table,
              "rated_rotor_voltage_limit_pu": gi._vr_max(), "extra_loss_fraction": gi.loss_fraction}
    if bench:
        result["cost_s_per_sim_s"] = _bench(gi, rated_w, rated_t)
    return result


def _bench(gi, w, torque) -> dict:
    """Wall time per simulated second, 10 ms steps (noisy on a shared machine)."""
    out = {}
    for mode, fast in (("fast", True), ("detailed", False)):
        gi.fast_enabled = fast
        gi.reset(w, torque)
        for _ in range(5):
            gi.step(0.01, w, torque)          # warm the matrix caches
        t0 = time.perf_counter()
        for k in range(100):
            gi.step(0.01, w + 0.002 * math.sin(0.3 * k), torque)
        out[mode] = time.perf_counter() - t0
    gi.fast_enabled = True
    return out


def _text(r: dict) -> str:
    lines = [f"grid interface ({r['config']}), converter sampling {r['sample_rate_hz']:.0f} Hz"]
    for name in ("rsc", "gsc"):
        x = r["loops"][name]
        lines.append(f"{name.upper()} current loop: design {x['design_bandwidth_hz']:.0f} Hz, Kp {x['kp_pu']:.3f} pu, "
                     f"Ki {x['ki_pu_per_s']:.2f} pu/s")
        lines.append(f"  sampled decoupled loop: crossover {x['crossover_hz']:.1f} Hz, "
                     f"PM {x['phase_margin_deg']:.1f} deg, GM {x['gain_margin_db']:.1f} dB, closed-loop -3 dB {x['bandwidth_hz']:.1f} Hz")
        pos = ", ".join(f"{c:.1f} Hz / {m:.1f} deg" for c, m in zip(x["full_model_pos_crossover_hz"],
                                                                    x["full_model_pos_phase_margin_deg"]))
        neg = ", ".join(f"{c:.1f} Hz / {m:.1f} deg" for c, m in zip(x["full_model_neg_crossover_hz"],
                                                                    x["full_model_neg_phase_margin_deg"]))
        lines.append(f"  full network model, positive sequence: crossover/PM {pos}; "
                     f"-3 dB {x['full_model_pos_bandwidth_hz']:.1f} Hz")
        lines.append(f"  full network model, negative sequence: crossover/PM {neg or 'none'}")
    d = r["loops"]["dc_link"]
    lines.append(f"DC-link loop: crossover {d['crossover_hz']:.1f} Hz, PM {d['phase_margin_deg']:.1f} deg, "
                 f"-3 dB {d['bandwidth_hz']:.1f} Hz (Kp {d['kp_w_per_v']:.0f} W/V, Ki {d['ki_w_per_v_s']:.0f} W/(V s))")
    lines.append("")
    lines.append(f"{'rpm':>7} {'slip':>7} {'torque kNm':>10} {'P_s MW':>7} {'P_r MW':>7} {'P_grid MW':>9} "
                 f"{'Q kvar':>7} {'I_r pu':>6} {'I_r A':>6} {'eta':>6}")
    for o in r["operating_points"]:
        lines.append(f"{o['speed_rpm']:7.1f} {o['slip']:7.4f} {o['torque_nm'] / 1e3:10.2f} "
                     f"{o['p_stator_w'] / 1e6:7.3f} {o['p_rotor_w'] / 1e6:7.3f} {o['p_grid_w'] / 1e6:9.3f} {o['q_grid_var'] / 1e3:7.1f} "
                     f"{o['i_rotor_pu']:6.3f} {o['i_rotor_a']:6.0f} {o['efficiency']:6.3f}")
    if "cost_s_per_sim_s" in r:
        c = r["cost_s_per_sim_s"]
        lines.append("")
        lines.append(f"cost per simulated second (10 ms steps, noisy): fast {c['fast'] * 1e3:.1f} ms, "
                     f"detailed {c['detailed'] * 1e3:.1f} ms")
    return "\n".join(lines)


def _tune_grid(args) -> int:
    from flightwind_ros.cli import emit

    r = tune_grid(args.config, bench=not args.no_bench)
    emit(args, r, _text)
    return 0
