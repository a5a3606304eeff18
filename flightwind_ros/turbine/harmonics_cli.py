"""``flightwind harmonics``: switched-PWM harmonic study of the DFIG (offline).

Writes ``harmonics_currents.csv`` (phase currents of the study window), ``harmonics_spectrum.png``
and ``harmonics.json`` to ``--out``; prints THD of the stator, rotor and grid currents, the dominant
sidebands against their analytic positions, and the agreement with the averaged model.
"""
from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

log = logging.getLogger("flightwind.harmonics")


def register(sub, groups) -> None:
    from flightwind_ros.cli import add_json_flag

    p = sub.add_parser(
        "harmonics", help="switched-PWM harmonic study of the DFIG converters (offline)",
        description="Run the DFIG with switched two-level converters (triangular carrier, small step) at an "
                    "operating point, record the stator, rotor and grid phase currents after settling, and "
                    "report their THD, the dominant PWM sidebands against the analytic positions "
                    "m f_c + n f_0, and the agreement of fundamentals and mean torque with the averaged model. "
                    "Give --slip and/or --torque (the other follows the NREL 5-MW torque schedule); "
                    "neither = the rated point.")
    p.add_argument("--config", default=None, help="grid-interface parameter file, may also hold pwm.* keys "
                   "(default: shipped NREL 5-MW dfig.yaml)")
    p.add_argument("--slip", type=float, default=None, help="operating slip (e.g. -0.17 at rated speed)")
    p.add_argument("--torque", type=float, default=None, metavar="NM", help="generator (HSS) torque, N m")
    p.add_argument("--carrier-hz", type=float, default=None, help="carrier frequency (default 2000 Hz or the file's)")
    p.add_argument("--cycles", type=int, default=10, help="fundamental (stator) cycles analysed (default 10 = "
                   "the IEC 61000-4-7 window; extended to hold one rotor cycle)")
    p.add_argument("--settle-cycles", type=int, default=10, help="cycles run before the window (default 10)")
    p.add_argument("--step-us", type=float, default=None, help="integration step in microseconds (default 5)")
    p.add_argument("--modulation", choices=("svpwm", "spwm"), default=None, help="default svpwm")
    p.add_argument("--sampling", choices=("regular", "natural"), default=None, help="default regular")
    p.add_argument("--dead-time-us", type=float, default=None, help="bridge dead time in microseconds (default 0)")
    p.add_argument("--gsc", choices=("switched", "averaged"), default=None, help="grid-side converter model")
    p.add_argument("--out", default="runs/harmonics", metavar="DIR", help="output folder (default %(default)s)")
    p.add_argument("--bag", action="store_true", help="also write the currents as a rosbag2 bag (DIR/bag) "
                   "for `flightwind analyze`")
    add_json_flag(p)
    p.set_defaults(func=_harmonics)


def _overrides(args) -> dict:
    ov = {}
    if args.step_us is not None:
        ov["pwm.step_s"] = args.step_us / 1e6
    if args.modulation:
        ov["pwm.modulation"] = args.modulation
    if args.sampling:
        ov["pwm.sampling"] = args.sampling
    if args.dead_time_us is not None:
        ov["pwm.dead_time_s"] = args.dead_time_us / 1e6
    if args.gsc:
        ov["pwm.gsc"] = args.gsc
    return ov


def _text(r: dict) -> str:
    op, pw, w = r["operating_point"], r["pwm"], r["window"]
    lines = [f"DFIG switched-PWM harmonic study ({r['config']})",
             f"operating point: {op['gen_speed_rpm']:.1f} rpm, slip {op['slip']:+.4f}, "
             f"torque {op['torque_ref_nm']:.0f} N m, rotor frequency {op['rotor_frequency_hz']:.3f} Hz",
             f"PWM: {pw['modulation']} {pw['sampling']}-sampled, carrier {pw['carrier_hz']:g} Hz, controller "
             f"{pw['controller_rate_hz']:g} Hz, step {pw['step_s'] * 1e6:.3g} us ({pw['steps_per_carrier']} per "
             f"carrier), dead time {pw['dead_time_s'] * 1e6:.3g} us, RSC {pw['rsc']}, GSC {pw['gsc']}, "
             f"V_dc {pw['v_dc_v']:.0f} V",
             f"window: {w['record_s'] * 1e3:.0f} ms after {w['settle_s'] * 1e3:.0f} ms settling "
             f"({w['stator_cycles']} stator cycles, {w['rotor_cycles']} rotor cycles)", "",
             f"{'current':8} {'f1 Hz':>7} {'I1 pu':>7} {'averaged':>8} {'diff %':>7} {'THD2-50 %':>9} {'THDG %':>7} "
             f"{'total %':>7} {'TDD %':>6}"]
    for name in ("stator", "rotor", "grid"):
        c = r["currents"][name]
        lines.append(f"{name:8} {c['f1_hz']:7.3f} {c['fundamental_pu']:7.4f} {c['fundamental_averaged_pu']:8.4f} "
                     f"{100 * c['fundamental_error']:7.3f} {100 * c['thd_h50']:9.3f} {100 * c['thdg_h50']:7.3f} "
                     f"{100 * c['td']:7.3f} {100 * c['distortion_pu']:6.3f}")
    t = r["torque"]
    lines.append(f"torque: mean {t['mean_switched_nm']:.0f} N m, averaged model {t['averaged_nm']:.0f} N m "
                 f"({100 * t['error']:+.3f} %), ripple {t['ripple_pp_nm']:.0f} N m peak-peak")
    lines.append("")
    lines.append("dominant sidebands, measured vs analytic m f_c + n f_0 (RSC f_0 = s f_s in the rotor frame, "
                 "GSC f_0 = f_s; stator frame = rotor frame + (1 - s) f_s):")
    for name in ("stator", "rotor", "grid"):
        c = r["currents"][name]
        for g, peaks in c["sidebands"].items():
            txt = ", ".join(f"{pk['f_hz']:.2f} ({pk['source']} m={pk['m']} n={pk['n']:+d}: "
                            f"{pk['f_analytic_hz']:.2f}, {100 * pk['amplitude_pu'] / c['fundamental_pu']:.2f} %"
                            f"{'' if pk['resolved'] else ', unresolved'})" for pk in peaks)
            lines.append(f"  {name:7} {g}: {txt}")
    err = max(c["sideband_max_error_hz"] for c in r["currents"].values())
    unres = sum(c["sidebands_unresolved"] for c in r["currents"].values())
    lines.append(f"largest sideband position error {err:.3f} Hz over the resolved lines "
                 f"(window resolution {r['currents']['stator']['sideband_resolution_hz']:.2f} Hz; {unres} peaks "
                 "with a strong analytic neighbour within 3 bins marked unresolved: raise --cycles to separate them)")
    lines.append(f"run time {r['run_time_s']:.2f} s; files in {r['out']}")
    return "\n".join(lines)


def _harmonics(args) -> int:
    from flightwind_ros.cli import emit
    from flightwind_ros.turbine import harmonics

    tty = sys.stderr.isatty()

    def progress(frac):
        if tty:
            end = "\n" if frac >= 1 else ""
            sys.stderr.write(f"\r[flightwind.harmonics] switched model {100 * frac:5.1f} %{end}")
            sys.stderr.flush()
        elif round(10 * frac) % 5 == 0:
            log.info("switched model %.0f %%", 100 * frac)

    log.info("running the switched model")
    r = harmonics.run_study(args.config, slip=args.slip, torque_nm=args.torque, carrier_hz=args.carrier_hz,
                            cycles=args.cycles, settle_cycles=args.settle_cycles, overrides=_overrides(args),
                            progress=progress)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log.info("writing %s", out)
    harmonics.write_csv(out / "harmonics_currents.csv", r)
    harmonics.plot_spectra(out / "harmonics_spectrum.png", r)
    files = {"csv": str(out / "harmonics_currents.csv"), "spectrum_png": str(out / "harmonics_spectrum.png"),
             "json": str(out / "harmonics.json")}
    if args.bag:
        log.info("writing the bag")
        harmonics.write_bag(out / "bag", r)
        files["bag"] = str(out / "bag")
    r.pop("_series")
    r["out"] = str(out)
    r["files"] = files
    from flightwind_ros.core.jsonio import to_json

    (out / "harmonics.json").write_text(json.dumps(json.loads(to_json(r)), indent=2), encoding="utf-8")
    emit(args, r, _text)
    return 0
