"""Grid part of the bag analysis: /grid/measurements through each voltage dip, LVRT compliance,
reactive-current response time and, when the switched converter model recorded phase currents,
their harmonic spectrum and THD.

Signals are the named values of /grid/measurements (TOPICS.md). Voltage: ``v_rms_pu`` (else
``v_grid_pu``). Trip signal: ``tripped`` (1 = disconnected) or ``connected`` (0 = disconnected)
when recorded. Phase-current waveforms: any of ``i_a_pu``, ``i_a_a``, ``i_grid_a_pu``, ``i_stator_a_pu``
(instantaneous values, sampled well above the fundamental; the harmonic orders resolvable are
limited by Nyquist and stated).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import grid_metrics, plots, spectra
from .bag_reader import BagData
from .signals import criterion, find_key

WAVEFORM_COLUMNS = ("i_a_pu", "i_a_a", "i_grid_a_pu", "i_stator_a_pu", "i_rotor_a_pu")
PQVI = ("v_rms_pu", "v_grid_pu", "p_grid_w", "q_grid_var", "p_stator_w", "q_stator_var", "i_rotor_pu", "i_q_pu",
        "v_dc_v", "torque_em_nm", "crowbar_on", "lvrt_active", "frequency_hz")


def extract(bag: BagData) -> dict:
    """``{'t': s, name: array}`` of /grid/measurements (time from the bag origin); {} if absent."""
    g = bag.get("/grid/measurements")
    if g is None:
        return {}
    out = {"t": g.time_s(bag.t0_s)}
    out.update(g.data)
    return out


def grid_code(run_info: dict) -> dict:
    """The LVRT curve and response-time limit the run was configured with (``lvrt.curve_time_s``,
    ``lvrt.curve_voltage_pu``, ``lvrt.response_time_s`` in /flightwind/run_info), else GB/T 19963-2011."""
    ts = find_key(run_info, ("curve_time_s",), lists=True)
    vs = find_key(run_info, ("curve_voltage_pu",), lists=True)
    rt = find_key(run_info, ("response_time_s",))
    if isinstance(ts, list) and isinstance(vs, list) and len(ts) == len(vs) >= 2:
        return {"curve": tuple(zip(map(float, ts), map(float, vs))), "name": "the run's LVRT curve (run_info)",
                "response_limit_s": float(rt) if rt else grid_metrics.IQ_RESPONSE_LIMIT_S}
    return {"curve": grid_metrics.GB_T_19963_LVRT, "name": "GB/T 19963-2011",
            "response_limit_s": float(rt) if rt else grid_metrics.IQ_RESPONSE_LIMIT_S}


def metrics(sig: dict, run_info: dict | None = None) -> dict:
    """Dips (P, Q, V, I before/during/after), LVRT timeline, reactive-current response, THD."""
    if not sig:
        return {}
    code = grid_code(run_info or {})
    t = sig["t"]
    vname = "v_rms_pu" if "v_rms_pu" in sig else ("v_grid_pu" if "v_grid_pu" in sig else None)
    m: dict = {"signals": sorted(k for k in sig if k != "t")}
    if vname is None:
        m["note"] = "no voltage signal (v_rms_pu / v_grid_pu) recorded: no dip analysis"
    else:
        v = sig[vname]
        m["voltage_signal"] = vname
        dips = grid_metrics.find_dips(t, v)
        cols = {k: sig[k] for k in PQVI if k in sig}
        tripped = None
        if "tripped" in sig:
            tripped = sig["tripped"]
        elif "connected" in sig:
            tripped = 1.0 - np.asarray(sig["connected"], float)
        timeline = grid_metrics.lvrt_timeline(t, v, dips, tripped, code["curve"])
        m["lvrt"] = {k: timeline[k] for k in ("trip_recorded", "compliant", "below_curve_s", "curve")
                     if k in timeline}
        m["lvrt"]["grid_code"] = code["name"]
        m["lvrt"]["response_limit_s"] = code["response_limit_s"]
        if "violations" in timeline:
            m["lvrt"]["violations"] = timeline["violations"]
            m["lvrt"]["first_violation_s"] = timeline["first_violation_s"]
        m["_timeline"] = timeline
        m["dips"] = []
        for d in dips:
            dm = grid_metrics.dip_metrics(t, cols, d)
            if "i_q_pu" in sig:
                dm["reactive_current"] = grid_metrics.reactive_current_response(
                    t, v, sig["i_q_pu"], d, limit_s=code["response_limit_s"])
            m["dips"].append(dm)
        m["_dips"] = dips
    wave = next((c for c in WAVEFORM_COLUMNS if c in sig), None)
    if wave is not None:
        f1 = float(np.nanmedian(sig["frequency_hz"])) if "frequency_hz" in sig else 50.0
        try:
            hs = spectra.harmonic_spectrum(t, sig[wave], f1)
            m["harmonics"] = {"signal": wave, "f1_hz": f1, "thd": hs["thd"], "max_order": hs["max_order"],
                              "window_s": hs["window_s"], "orders": hs["orders"], "amplitudes": hs["amplitudes"]}
        except ValueError as exc:
            m["harmonics"] = {"signal": wave, "error": str(exc)}
    return m


def criteria(m: dict) -> list[dict]:
    """LVRT ride-through and reactive-current rows (GB/T 19963-2011)."""
    rows = []
    lv = m.get("lvrt")
    if lv is not None and m.get("dips"):
        if lv.get("compliant") is None:
            rows.append(criterion("LVRT ride-through", float("nan"), float("nan"), None,
                                  "no trip signal recorded: ride-through not verifiable", "",
                                  f"{lv['grid_code']} LVRT curve"))
        else:
            rows.append(criterion("LVRT ride-through (trips above the curve)", lv.get("violations", 0), 0, lv["compliant"],
                                  "stayed connected above the LVRT curve" if lv["compliant"]
                                  else "tripped while the voltage was above the LVRT curve", "trips",
                                  f"{lv['grid_code']} LVRT curve"))
        for i, d in enumerate(m["dips"]):
            rc = d.get("reactive_current")
            if not rc or rc["iq_required_pu"] <= 0:
                continue
            rt = rc["response_time_s"]
            lim = rc["limit_s"]
            ok = bool(np.isfinite(rt) and rt <= lim)
            rows.append(criterion(f"dip {i + 1}: reactive current response", 1e3 * rt if np.isfinite(rt) else rt,
                                  1e3 * lim, ok,
                                  "reactive current reached 90 % of 1.5(0.9-U) in time" if ok
                                  else "reactive current too slow or too small: raise the q-axis current-loop bandwidth",
                                  "ms", f"Iq >= 1.5 (0.9 - Ut) In (GB/T 19963-2011) within {1e3 * lim:.0f} ms"))
            ok2 = rc["iq_mean_pu"] >= 0.9 * rc["iq_required_pu"]
            rows.append(criterion(f"dip {i + 1}: reactive current level", rc["iq_mean_pu"], 0.9 * rc["iq_required_pu"], ok2,
                                  "enough capacitive current injected" if ok2 else "reactive current below the requirement",
                                  "pu", "mean Iq after the response >= 90 % of 1.5 (0.9 - U_residual)"))
    return rows


def figures(sig: dict, m: dict, out_dir: Path) -> list[tuple[str, Path]]:
    """P, Q, V, I with the LVRT curve; one zoom per dip; harmonic spectrum."""
    out = []
    if not sig or "voltage_signal" not in m:
        return out
    t = sig["t"]
    tl = m["_timeline"]

    def panels(sel):
        ps = [{"ylabel": "voltage [pu]", "lines": [((t[sel], sig[m["voltage_signal"]][sel]), "grid voltage (RMS)"),
                                                  ((t[sel], tl["v_required_pu"][sel]), f"LVRT curve ({m['lvrt']['grid_code']})",
                                                   {"color": "C3", "ls": "--"})]}]
        pq = []
        if "p_grid_w" in sig:
            pq.append(((t[sel], sig["p_grid_w"][sel] / 1e6), "P [MW]"))
        if "q_grid_var" in sig:
            pq.append(((t[sel], sig["q_grid_var"][sel] / 1e6), "Q [Mvar]"))
        if pq:
            ps.append({"ylabel": "P [MW], Q [Mvar]", "lines": pq})
        cur = [((t[sel], sig[k][sel]), k) for k in ("i_q_pu", "i_rotor_pu") if k in sig]
        if "i_q_pu" in sig and m.get("dips"):
            req = np.full(t.size, np.nan)
            for d in m["_dips"]:
                req[d.i_start:d.i_end + 1] = grid_metrics.iq_required_pu(d.v_residual)
            cur.append(((t[sel], req[sel]), "Iq required", {"color": "k", "ls": ":"}))
        if cur:
            ps.append({"ylabel": "current [pu]", "lines": cur})
        return ps

    allsel = np.ones(t.size, bool)
    out.append(("Grid: voltage, power and current", plots.save(plots.time_panels("Grid interface", None, panels(allsel)),
                                                             out_dir / "grid_overview.png")))
    for i, d in enumerate(m.get("_dips", [])):
        sel = (t >= d.t_start - 0.2) & (t <= d.t_end + 0.5)
        out.append((f"Dip {i + 1}: {d.v_residual:.2f} pu for {1e3 * d.duration_s:.0f} ms",
                    plots.save(plots.time_panels(f"Voltage dip {i + 1}", None, panels(sel)),
                               out_dir / f"grid_dip_{i + 1}.png")))
    h = m.get("harmonics")
    if h and "thd" in h:
        out.append(("Harmonic spectrum", plots.save(plots.harmonics_plot(h["orders"], h["amplitudes"], h["f1_hz"], h["thd"],
                                                                         h["signal"]), out_dir / "grid_harmonics.png")))
    return out
