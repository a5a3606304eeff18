"""Offline harmonic study of the DFIG with switched (PWM) converters.

:func:`run_study` sets an operating point of the shipped (or a given) DFIG configuration, starts the
switched model (:class:`.pwm_converter.SwitchedGridInterface`) from the averaged steady state, lets it
settle, records the stator, rotor and grid phase currents and computes, for each:

* ``thd_h50`` -- THD over **plain FFT bins at the fundamental's multiples**, orders 2..50, on a
  rectangular window of whole fundamental cycles: :func:`flightwind_ros.analysis.spectra.harmonic_spectrum`
  (IEC 61000-4-7 window and order range, no grouping; the number ``flightwind analyze`` reports);
* ``thdg_h50`` -- the same with IEC 61000-4-7 **harmonic groups** (each order plus the interharmonic
  bins around it, the edge bins at half weight), which keeps the rotor converter's sidebands: seen
  from the stator they are interharmonics, not multiples of 50 Hz;
* ``td`` -- **total distortion**: every line of the window except DC and the fundamental, up to the
  Nyquist frequency of the step, over the fundamental (harmonics + interharmonics + sidebands: the
  PWM ripple). For the rotor current (fundamental = slip frequency, a few Hz) only ``td`` is
  meaningful: order 50 is below the carrier. ``distortion_pu`` is the same RMS-sum in pu of the rated
  (peak) current, i.e. a total demand distortion (IEEE 519 style) that does not grow at light load.

Frames: stator and grid currents are phase currents in the stator (50 Hz); rotor currents are the
rotor-winding phase currents (slip frequency ``|s| f_s``). Signs: stator and grid currents in
generator convention (towards the grid), rotor current out of the rotor-side converter.

Sidebands (the independent check): the dominant lines of each spectrum around ``f_c`` and ``2 f_c``
are located (Hann window, parabolic refinement on the log power of three bins) and matched with the
analytic carrier-PWM lines ``m f_c + n f_0`` of each converter (:func:`.pwm_converter.analytic_sidebands`:
RSC ``f_0 = s f_s`` in the rotor frame, GSC ``f_0 = f_s`` in the stator frame) carried into the
current's frame (rotor -> stator: ``+ (1 - s) f_s``).

Comparison with the averaged model (same configuration, controller and operating point): fundamental
amplitudes of the three currents and the mean electromagnetic torque.

Operating point: ``slip`` and/or ``torque_nm``; the missing one follows the NREL 5-MW torque
schedule (region 2 ``k w^2`` with k = 2.332287 N m/(rad/s)^2, rated torque at and above rated speed,
constant power above it); neither = the rated point.
"""
from __future__ import annotations

import logging
import math
import time

import numpy as np

from flightwind_ros.analysis import spectra
from flightwind_ros.core.params import ConfigError
from flightwind_ros.turbine.pwm_converter import SwitchedGridInterface, analytic_sidebands, phase_currents

log = logging.getLogger(__name__)

K_REGION2 = 2.332287          # NREL 5-MW region-2 torque constant on the HSS, N m / (rad/s)^2
MIN_ROTOR_HZ = 1.0            # slip frequency below which the rotor current has no usable fundamental


def schedule_operating_point(gi, slip: float | None = None, torque_nm: float | None = None) -> tuple[float, float]:
    """(generator speed rad/s, torque N m) from ``slip`` and/or ``torque_nm`` on the NREL torque schedule."""
    p = gi.p
    w_rated = gi.values["dfig.rated_speed_rpm"] * math.pi / 30.0
    t_rated = gi.values["dfig.rated_torque_nm"]
    if slip is None and torque_nm is None:
        return w_rated, t_rated
    if slip is not None:
        if not -0.5 < slip < 0.5:
            raise ConfigError("slip", slip, "expected a DFIG slip in (-0.5, 0.5)")
        w = (1.0 - slip) * p.omega_sync_mech
        if torque_nm is None:
            torque_nm = min(K_REGION2 * w * w, t_rated) if w < w_rated else t_rated * w_rated / w
        return w, float(torque_nm)
    if torque_nm <= 0:
        raise ConfigError("torque_nm", torque_nm, "expected a generating torque > 0 N m (the HSS torque command)")
    w = min(math.sqrt(torque_nm / K_REGION2), w_rated)
    return w, float(torque_nm)


def line_spectrum(t_s, x, f1_hz: float, n_cycles: int) -> tuple[np.ndarray, np.ndarray]:
    """(frequencies Hz, peak amplitudes) of every FFT line of the last ``n_cycles`` periods of ``f1_hz``
    (rectangular window; DC excluded), via the analysis package's harmonic spectrum on the line spacing."""
    df = f1_hz / n_cycles
    hs = spectra.harmonic_spectrum(t_s, x, df, n_cycles=1, max_order=10 ** 9)
    return hs["orders"] * df, hs["amplitudes"]


def harmonic_groups(amplitudes: np.ndarray, n_cycles: int, max_order: int = 50) -> np.ndarray:
    """IEC 61000-4-7 harmonic-group amplitudes G_1 .. G_H from line amplitudes (lines 1, 2, ... of the
    window; line ``h n_cycles`` = order h). ``G_h^2 = sum of the lines within +-f_1/2 of h f_1``, the two
    lines at exactly +-f_1/2 at half weight (10 cycles: C_{k-5}^2/2 + sum_{-4..4} C_{k+i}^2 + C_{k+5}^2/2)."""
    a2 = np.concatenate([[0.0], np.asarray(amplitudes, float) ** 2])      # index = line number
    half = n_cycles / 2.0
    h_max = min(max_order, int((a2.size - 1 - math.ceil(half)) // n_cycles))
    out = np.zeros(h_max)
    for h in range(1, h_max + 1):
        k = h * n_cycles
        lo, hi = math.ceil(k - half), math.floor(k + half)
        w = np.ones(hi - lo + 1)
        if n_cycles % 2 == 0:
            w[0] = w[-1] = 0.5
        out[h - 1] = math.sqrt(float(np.dot(w, a2[lo:hi + 1])))
    return out


def current_metrics(t_s, x, f1_hz: float, n_cycles: int) -> dict:
    """Fundamental, THD (orders 2-50 plain bins and IEC groups) and total distortion of one phase current."""
    hs = spectra.harmonic_spectrum(t_s, x, f1_hz, n_cycles=n_cycles, max_order=50)
    f, a = line_spectrum(t_s, x, f1_hz, n_cycles)
    k1 = n_cycles - 1                                                  # line index of the fundamental
    groups = harmonic_groups(a, n_cycles)
    rest = np.delete(a, k1)
    return {"f1_hz": float(f1_hz), "cycles": int(n_cycles), "window_s": float(hs["window_s"]),
            "fundamental_pu": float(a[k1]), "thd_h50": float(hs["thd"]), "h50_max_order": int(hs["max_order"]),
            "thdg_h50": float(np.sqrt(np.sum(groups[1:] ** 2)) / groups[0]) if groups.size > 1 else float("nan"),
            "td": float(np.sqrt(np.sum(rest ** 2)) / a[k1]), "td_band_hz": float(f[-1]),
            "distortion_pu": float(np.sqrt(np.sum(rest ** 2))),
            "_f": f, "_a": a}


def hann_spectrum(t_s, x) -> tuple[np.ndarray, np.ndarray]:
    """(f Hz, peak amplitude) of ``x`` over its whole record with a Hann window (amplitude-corrected, mean
    removed): the view for lines that are not multiples of the window's fundamental (less leakage)."""
    x = np.asarray(x, float)
    dt = float(t_s[1] - t_s[0])
    w = np.hanning(x.size)
    amp = 2.0 * np.abs(np.fft.rfft((x - x.mean()) * w)) / w.sum()
    return np.fft.rfftfreq(x.size, dt), amp


def sideband_peaks(t_s, x, f_lo_hz: float, f_hi_hz: float, n_peaks: int = 4) -> list[dict]:
    """The ``n_peaks`` largest spectral lines of ``x`` in [f_lo, f_hi] (:func:`hann_spectrum`), each local
    maximum refined by :func:`flightwind_ros.analysis.spectra.dominant_peak` on its three bins."""
    from scipy.signal import find_peaks

    f, amp = hann_spectrum(t_s, x)
    band = np.flatnonzero((f >= f_lo_hz) & (f <= f_hi_hz))
    if band.size < 3:
        return []
    idx, _ = find_peaks(amp[band])
    idx = band[idx]
    idx = idx[np.argsort(amp[idx])[::-1][:n_peaks]]
    out = []
    for i in idx:
        fk, _ = spectra.dominant_peak(f[i - 1:i + 2], amp[i - 1:i + 2] ** 2)
        out.append({"f_hz": float(fk), "amplitude_pu": float(amp[i])})
    return out


def expected_lines(carrier_hz: float, slip: float, f_s_hz: float, frame: str, gsc_switched: bool = True,
                   m_max: int = 2, n_max: int = 8) -> list[dict]:
    """Analytic PWM lines of both converters seen in ``frame`` ('stator' or 'rotor')."""
    f_re = (1.0 - slip) * f_s_hz                   # rotor electrical frequency seen from the stator
    rsc_shift, gsc_shift = (f_re, 0.0) if frame == "stator" else (0.0, -f_re)
    lines = [dict(d, source="rsc") for d in analytic_sidebands(carrier_hz, slip * f_s_hz, rsc_shift, m_max, n_max)]
    if gsc_switched:
        lines += [dict(d, source="gsc") for d in analytic_sidebands(carrier_hz, f_s_hz, gsc_shift, m_max, n_max)]
    return lines


def match_lines(peaks: list[dict], lines: list[dict], resolution_hz: float, coincide_hz: float = 0.5) -> list[dict]:
    """Each measured peak with its nearest analytic line (``m``, ``n``, ``source``, ``f_analytic_hz``, error).

    Lines of both converters within ``coincide_hz`` of each other are reported together (``source`` 'rsc+gsc':
    e.g. the RSC's 2 f_c +- f_r lines land on the GSC's 2 f_c +- f_s in the stator frame). ``resolved`` is False
    when another distinct, strong (|n| <= 4) analytic line lies within 3 bins of the match (the Hann main lobe
    is 4 bins wide): the peak position is then biased by its neighbour -- a longer window (--cycles) separates
    them."""
    out = []
    for pk in peaks:
        best = min(lines, key=lambda d: abs(d["f_hz"] - pk["f_hz"]))
        same = [d for d in lines if abs(d["f_hz"] - best["f_hz"]) <= coincide_hz]
        sources = "+".join(sorted({d["source"] for d in same}, key=["rsc", "gsc"].index))
        near = [d for d in lines
                if abs(d["n"]) <= 4 and coincide_hz < abs(d["f_hz"] - best["f_hz"]) < 3 * resolution_hz]
        out.append({**pk, "f_analytic_hz": best["f_hz"], "error_hz": pk["f_hz"] - best["f_hz"],
                    "m": best["m"], "n": best["n"], "source": sources, "resolved": not near})
    return out


def run_study(config=None, slip: float | None = None, torque_nm: float | None = None, carrier_hz: float | None = None,
              cycles: int = 10, settle_cycles: int = 10, overrides: dict | None = None, progress=None) -> dict:
    """Run the switched-model harmonic study (see module doc). Returns the result dict; arrays in ``_series``."""
    if int(cycles) < 1:
        raise ConfigError("cycles", cycles, "expected at least 1 fundamental cycle")
    if int(settle_cycles) < 0:
        raise ConfigError("settle_cycles", settle_cycles, "expected >= 0 cycles")
    ov = dict(overrides or {})
    if carrier_hz is not None:
        ov["pwm.carrier_hz"] = float(carrier_hz)
    sw, gi = SwitchedGridInterface.from_config(config, ov)
    p = gi.p
    f_s = p.f_hz
    w, torque = schedule_operating_point(gi, slip, torque_nm)
    s = p.slip(w)
    f_r = abs(s) * f_s
    if f_r < MIN_ROTOR_HZ:
        raise ConfigError("slip", round(s, 6), f"|slip| must be >= {MIN_ROTOR_HZ / f_s:g}: the rotor current's "
                          f"fundamental (|s| f_s = {f_r:.3g} Hz) is too low for a harmonic window")
    n_st = max(int(cycles), math.ceil(f_s / f_r - 1e-9))          # the window must hold one rotor cycle
    record_s = n_st / f_s
    n_rot = int(math.floor(record_s * f_r + 1e-9))
    duration = record_s + settle_cycles / f_s
    t0 = time.perf_counter()
    r = sw.run(w, torque, duration, record_s, progress=progress)
    run_s = time.perf_counter() - t0
    t = r["t_s"]
    av = r["averaged"]
    i_base = p.i_base_peak
    cur = {"stator": phase_currents(-r["i_s"], t, r["w_s_rad_s"]),
           "grid": phase_currents(-(r["i_s"] + r["i_f"]), t, r["w_s_rad_s"]),
           "rotor": phase_currents(r["i_r"], t, r["w_slip_rad_s"])}
    f1 = {"stator": f_s, "grid": f_s, "rotor": f_r}
    ncy = {"stator": n_st, "grid": n_st, "rotor": n_rot}
    ref_amp = {"stator": abs(av["i_s"]), "grid": abs(av["i_s"] + av["i_f"]), "rotor": abs(av["i_r"])}
    fc = sw.s.carrier_hz
    gsc_sw = sw.s.gsc == "switched"
    rsc_sw = sw.s.rsc == "switched"
    currents = {}
    for name, ph in cur.items():
        m = current_metrics(t, ph[0], f1[name], ncy[name])
        m["fundamental_averaged_pu"] = ref_amp[name]
        m["fundamental_error"] = m["fundamental_pu"] / ref_amp[name] - 1.0
        frame = "rotor" if name == "rotor" else "stator"
        lines = expected_lines(fc, s, f_s, frame, gsc_sw) if rsc_sw else \
            [dict(d, source="gsc") for d in analytic_sidebands(fc, f_s, -(1 - s) * f_s if frame == "rotor" else 0.0)]
        groups = {}
        for mgrp in (1, 2):
            peaks = sideband_peaks(t, ph[0], (mgrp - 0.5) * fc, (mgrp + 0.5) * fc)
            groups[f"m{mgrp}"] = match_lines(peaks, lines, 1.0 / record_s)
        m["sidebands"] = groups
        errs = [abs(pk["error_hz"]) for g in groups.values() for pk in g if pk["resolved"]]
        m["sideband_resolution_hz"] = 1.0 / record_s
        m["sideband_max_error_hz"] = max(errs) if errs else float("nan")
        m["sidebands_unresolved"] = sum(not pk["resolved"] for g in groups.values() for pk in g)
        m["_lines"] = lines
        currents[name] = m
    torque_sw = -float(np.mean(r["torque_pu"])) * p.t_base_nm
    result = {
        "config": str(config) if config else "default",
        "operating_point": {"gen_speed_rpm": w * 30.0 / math.pi, "slip": s, "torque_ref_nm": torque,
                            "rotor_frequency_hz": f_r, "stator_frequency_hz": f_s},
        "pwm": {"carrier_hz": fc, "modulation": sw.s.modulation, "sampling": sw.s.sampling,
                "updates_per_carrier": sw.s.updates_per_carrier, "controller_rate_hz": 1.0 / sw.s.interval_s,
                "step_s": sw.s.step_s, "steps_per_carrier": sw.s.steps * sw.s.updates_per_carrier,
                "dead_time_s": sw.s.dead_time_s, "rsc": sw.s.rsc, "gsc": sw.s.gsc, "v_dc_v": r["v_dc_v"],
                "overmodulated_intervals": r["overmodulated_intervals"]},
        "window": {"settle_s": settle_cycles / f_s, "record_s": record_s, "stator_cycles": n_st,
                   "rotor_cycles": n_rot},
        "currents": {k: {kk: vv for kk, vv in v.items() if not kk.startswith("_")} for k, v in currents.items()},
        "torque": {"mean_switched_nm": torque_sw, "averaged_nm": av["torque_em_nm"],
                   "error": torque_sw / av["torque_em_nm"] - 1.0,
                   "ripple_pp_nm": float(np.ptp(r["torque_pu"])) * p.t_base_nm},
        "bases": {"i_stator_base_peak_a": i_base, "i_rotor_base_peak_a": i_base / p.turns_ratio,
                  "t_base_nm": p.t_base_nm},
        "run_time_s": run_s,
        "_series": {"t_s": t, "phase": cur, "torque_nm": -r["torque_pu"] * p.t_base_nm, "metrics": currents},
    }
    return result


def write_csv(path, result: dict) -> None:
    """Phase currents of the study window: t_s, stator/rotor/grid a-b-c in A (rotor: actual rotor amps)
    and phase a in pu (``i_stator_a_pu``, ``i_rotor_a_pu``, ``i_grid_a_pu``), electromagnetic torque N m."""
    s = result["_series"]
    b = result["bases"]
    cols = {"t_s": s["t_s"]}
    for name, base in (("stator", b["i_stator_base_peak_a"]), ("rotor", b["i_rotor_base_peak_a"]),
                       ("grid", b["i_stator_base_peak_a"])):
        for k, ph in enumerate("abc"):
            cols[f"i_{name}_{ph}_a"] = s["phase"][name][k] * base
    for name in ("stator", "rotor", "grid"):
        cols[f"i_{name}_a_pu"] = s["phase"][name][0]
    cols["torque_em_nm"] = s["torque_nm"]
    data = np.column_stack(list(cols.values()))
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.9g")


def plot_spectra(path, result: dict, f_max_hz: float | None = None) -> None:
    """PNG: amplitude spectra (% of fundamental, log scale; Hann window over the record) of the stator,
    rotor and grid phase-a currents, with the analytic PWM line positions (|n| <= 2) marked."""
    from flightwind_ros.analysis import plots

    s = result["_series"]
    fc = result["pwm"]["carrier_hz"]
    f_max = f_max_hz or 2.6 * fc
    fig, axes = plots.figure(3, 1, height_in=7.4, sharex=True)
    for ax, name in zip(axes, ("stator", "rotor", "grid")):
        m = s["metrics"][name]
        f, a = hann_spectrum(s["t_s"], s["phase"][name][0])
        sel = f <= f_max
        rel = 100.0 * a[sel] / m["fundamental_pu"]
        ax.semilogy(f[sel], np.maximum(rel, 1e-4), lw=0.7, color="C0", label=f"{name} current, phase a")
        for ln in m["_lines"]:
            if ln["f_hz"] <= f_max and abs(ln["n"]) <= 2:
                ax.axvline(ln["f_hz"], color="C3" if ln["source"] == "rsc" else "C2", lw=0.5, ls=":", alpha=0.8)
        ax.set_ylim(1e-3, 200)
        ax.set_ylabel("amplitude [% of fund.]")
        ax.set_title(f"{name}: fundamental {m['f1_hz']:.2f} Hz, {m['fundamental_pu']:.3f} pu peak\n"
                     f"THD(2-50) {100 * m['thd_h50']:.2f} %, THDG(2-50) {100 * m['thdg_h50']:.2f} %, "
                     f"total distortion {100 * m['td']:.2f} %", fontsize=8)
        ax.plot([], [], color="C3", ls=":", label="analytic RSC lines m f_c + n f_0, |n| <= 2")
        if result["pwm"]["gsc"] == "switched":
            ax.plot([], [], color="C2", ls=":", label="analytic GSC lines")
        ax.legend(loc="upper right")
    axes[-1].set_xlabel("frequency [Hz]")
    op = result["operating_point"]
    fig.suptitle(f"DFIG switched PWM: {fc:g} Hz carrier, slip {op['slip']:.4f}, "
                 f"{op['torque_ref_nm'] / 1e3:.1f} kN m (Hann window, {result['window']['record_s'] * 1e3:.0f} ms)",
                 fontsize=9)
    plots.save(fig, path)


def write_bag(path, result: dict) -> None:
    """The study window's instantaneous currents as /grid/measurements (``i_a_pu`` = grid phase a,
    ``i_grid_a_pu``, ``i_stator_a_pu``, ``i_rotor_a_pu``, ``frequency_hz``, ``torque_em_nm``) at the full
    step rate, so ``flightwind analyze`` computes their THD."""
    from flightwind_ros.analysis.series_to_bag import write_series_bag

    s = result["_series"]
    t = s["t_s"] - s["t_s"][0]
    n = t.size
    grid = {"i_a_pu": s["phase"]["grid"][0], "i_grid_a_pu": s["phase"]["grid"][0],
            "i_stator_a_pu": s["phase"]["stator"][0], "i_rotor_a_pu": s["phase"]["rotor"][0],
            "frequency_hz": np.full(n, result["operating_point"]["stator_frequency_hz"]),
            "torque_em_nm": s["torque_nm"]}
    info = {"source": "flightwind harmonics", "operating_point": result["operating_point"], "pwm": result["pwm"]}
    write_series_bag(path, t, grid=grid, run_info=info, rates={"/grid/measurements": None})
