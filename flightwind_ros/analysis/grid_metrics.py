"""Grid metrics: voltage dips, LVRT compliance against a grid-code curve, reactive-current response.

The ride-through and reactive-current judgement is the core's own
:func:`flightwind_ros.turbine.lvrt.judge_ride_through` (pure numpy), fed from the recorded signals,
so a bag and the batch runner judge a dip the same way by construction:

* curve: the turbine must stay connected while the voltage is at or above the piecewise-linear
  LVRT curve after the dip start (a trip is permitted only below it);
* reactive current, on one-cycle (20 ms) causal means of I_q and of the terminal voltage:
  **rise time** = dip start until I_q reaches 90 % of the law and keeps it for the rest of the dip;
  **settling time** (the core's ``response_time_s``) = dip start until |I_q - law| <= 0.1 pu for the
  rest of the dip; both within the required response time. The law applies from the dip start to
  the recovery of the voltage (after clearance it is zero).

Grid code used when the run states none (no ``lvrt.*`` in /flightwind/run_info):
**GB/T 19963-2011** (Chinese technical rule for connecting wind farms, §9; the seeds are Chinese):
ride through while U >= 0.20 pu for 0-0.625 s, then above a line to 0.90 pu at 2.0 s; dynamic
reactive current ``I_q >= 1.5 (0.9 - U_t) I_N`` for 0.2 <= U_t <= 0.9 pu (so at most 1.05 I_N),
within **75 ms**. As core settings (:func:`gb_t_19963_settings`): law ``grid_code`` with k = 1.5,
knee 0.9 pu, cap 1.05 pu. The seed's controller law ``Q_ref = 1.5 (1 - V)`` is a set-point law
(knee at 1.0 pu), stricter than the code. Sign convention: ``i_q_pu`` > 0 is capacitive current.

Dips are found on an instantaneous voltage (:func:`find_dips`): below 0.9 pu, ending when it is back
above 0.9 pu + 2 % hysteresis (IEC 61000-4-30 §5.4); excursions that never go below the hysteresis
band (0.88 pu: e.g. the terminal voltage's post-clearance swing) are not LVRT events.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from flightwind_ros.turbine.lvrt import LVRTSettings, judge_ride_through, reactive_current_law

#: (time since fault s, minimum voltage pu) corners of the GB/T 19963-2011 LVRT curve.
GB_T_19963_LVRT = ((0.0, 0.20), (0.625, 0.20), (2.0, 0.90))
DIP_THRESHOLD_PU = 0.9
DIP_HYSTERESIS_PU = 0.02
IQ_GAIN = 1.5
IQ_RESPONSE_LIMIT_S = 0.075
MEASURE_WINDOW_S = 0.02   # one fundamental cycle at 50 Hz (IEC 61400-21 fundamental-frequency values)
SETTLING_BAND_PU = 0.1    # the core's settling band (FGW TR3 / VDE-AR-N 4120 style)


def gb_t_19963_settings() -> LVRTSettings:
    """GB/T 19963-2011 as core LVRT settings: curve, Iq >= 1.5 (0.9 - U) (U floored at 0.2 pu), 75 ms."""
    return LVRTSettings(law="grid_code", k_factor=IQ_GAIN, deadband_pu=DIP_THRESHOLD_PU,
                        iq_max_pu=IQ_GAIN * (DIP_THRESHOLD_PU - 0.2), response_time_s=IQ_RESPONSE_LIMIT_S,
                        curve_time_s=tuple(c[0] for c in GB_T_19963_LVRT),
                        curve_voltage_pu=tuple(c[1] for c in GB_T_19963_LVRT))


def law_description(s: LVRTSettings) -> str:
    """The reactive-current law of ``s`` as a formula."""
    if s.law == "seed":
        return f"Iq = min({s.seed_gain:g} (1 - Ut), {s.iq_max_pu:g}) pu"
    return f"Iq = min({s.k_factor:g} ({s.deadband_pu:g} - Ut), {s.iq_max_pu:g}) pu"


@dataclass
class Dip:
    """One voltage dip: indices into the series and its figures (pu, s).

    ``i_end`` is the first sample back above the threshold + hysteresis (or the last sample)."""

    i_start: int
    i_end: int
    t_start: float
    t_end: float
    v_min: float
    v_residual: float
    metrics: dict = field(default_factory=dict)

    @property
    def duration_s(self) -> float:
        return self.t_end - self.t_start


def lvrt_curve(t_since_fault_s, curve=GB_T_19963_LVRT) -> np.ndarray:
    """Minimum voltage (pu) the turbine must ride through, at times since the fault."""
    ts = np.array([c[0] for c in curve])
    vs = np.array([c[1] for c in curve])
    t = np.asarray(t_since_fault_s, dtype=float)
    return np.interp(t, ts, vs, left=vs[0], right=vs[-1])


def find_dips(t_s, v_pu, threshold_pu: float = DIP_THRESHOLD_PU, hysteresis_pu: float = DIP_HYSTERESIS_PU,
              min_duration_s: float = 0.005) -> list[Dip]:
    """Voltage dips of the instantaneous voltage ``v_pu`` below ``threshold_pu``.

    A dip starts at the first sample below the threshold and ends at the first sample at or above
    threshold + hysteresis; dips whose minimum stays within the hysteresis band, or shorter than
    ``min_duration_s``, are ignored. ``v_residual`` is the median voltage during the dip."""
    t = np.asarray(t_s, dtype=float)
    v = np.asarray(v_pu, dtype=float)
    dips = []
    i, n = 0, v.size
    while i < n:
        if v[i] < threshold_pu:
            j = i
            while j < n and not (v[j] >= threshold_pu + hysteresis_pu):
                j += 1
            end = min(j, n - 1)
            seg = v[i:max(end, i + 1)]
            seg = seg[np.isfinite(seg)]
            if seg.size and t[end] - t[i] >= min_duration_s and seg.min() < threshold_pu - hysteresis_pu:
                dips.append(Dip(i, end, float(t[i]), float(t[end]), float(seg.min()), float(np.median(seg))))
            i = j + 1
        else:
            i += 1
    return dips


def iq_required_pu(v_pu, gain: float = IQ_GAIN, knee_pu: float = DIP_THRESHOLD_PU) -> np.ndarray:
    """GB/T 19963 required capacitive reactive current (pu of rated): gain (knee - max(V, 0.2)), >= 0."""
    v = np.asarray(v_pu, dtype=float)
    return np.clip(gain * (knee_pu - np.maximum(v, 0.2)), 0.0, None)


def causal_mean(x, n_win: int) -> np.ndarray:
    """Mean of the last ``n_win`` samples (fewer at the start): the core judge's one-cycle mean."""
    x = np.asarray(x, float)
    c = np.cumsum(np.concatenate([[0.0], x]))
    idx = np.arange(1, x.size + 1)
    lo = np.maximum(idx - n_win, 0)
    return (c[idx] - c[lo]) / (idx - lo)


def window_samples(t_s, window_s: float = MEASURE_WINDOW_S) -> int:
    """Samples in ``window_s`` at the median step (as the core judge rounds it)."""
    t = np.asarray(t_s, float)
    if window_s <= 0 or t.size < 2:
        return 1
    return max(1, int(round(window_s / float(np.median(np.diff(t))))))


def law_pu(t_s, v_law_pu, s: LVRTSettings, window_s: float = MEASURE_WINDOW_S) -> np.ndarray:
    """The law of ``s`` at each sample, on the one-cycle RMS of the law voltage (as the core judge)."""
    vl = np.sqrt(causal_mean(np.asarray(v_law_pu, float) ** 2, window_samples(t_s, window_s)))
    return np.array([reactive_current_law(x, s) for x in vl])


def reactive_current_response(t_s, v_law_pu, iq_pu, dip: Dip, settings: LVRTSettings | None = None,
                              v_curve_pu=None, tripped=None, window_s: float = MEASURE_WINDOW_S,
                              settling: bool = True) -> dict:
    """Judge one dip with the core's :func:`~flightwind_ros.turbine.lvrt.judge_ride_through`.

    ``t_s`` are the instants the samples describe; ``v_law_pu`` the terminal voltage (the law's input),
    ``v_curve_pu`` the voltage judged against the curve (default ``v_law_pu``), ``tripped`` the trip
    flag (None: not recorded, judged as never tripped and reported as such), judged at its onsets
    (rising edges; a flag already set at the first sample is no onset). The arrays should
    span this dip only (from the end of the previous one to the start of the next), so a later
    trip is not judged against this dip's curve.

    Returns the core's keys (``curve_compliant``, ``above_curve``, ``min_margin_pu``,
    ``rise_time_s``, ``response_time_s`` = settling time, ``response_ok``) plus ``limit_s``,
    ``settling_judged``, ``response_s`` (the figure judged against the limit: the later of rise and
    settling, or the rise alone with ``settling=False``: for a law that is a minimum requirement such
    as GB/T 19963's, delivering more than it is not a fault, only the controller's own reference is
    tracked within a band), ``response_ok`` accordingly,
    ``law_mean_pu``/``iq_mean_pu`` (one-cycle means from the rise until the dip end; the whole dip if
    I_q never rises), ``level_ok`` (mean >= 90 % of the mean law) and ``compliant``.
    """
    s = settings or gb_t_19963_settings()
    t = np.asarray(t_s, float)
    iq = np.asarray(iq_pu, float)
    v_law = np.asarray(v_law_pu, float)
    v_curve = v_law if v_curve_pu is None else np.asarray(v_curve_pu, float)
    tr = np.zeros(t.size, bool) if tripped is None else np.asarray(tripped, float) > 0.5
    # a trip is judged where it happens, its onset: the protection latches it, and staying disconnected
    # after a permitted trip (beyond the curve window) is its consequence, not a second violation
    onset = tr & ~np.concatenate((tr[:1], tr[:-1]))
    j = judge_ride_through(t, v_curve, onset, iq, dip.t_start, s, v_law_pu=v_law, dip_end_s=dip.t_end,
                           measure_window_s=window_s, band_pu=SETTLING_BAND_PU)
    n_win = window_samples(t, window_s)
    iq_m = causal_mean(iq, n_win)
    law = law_pu(t, v_law, s, window_s)
    during = (t >= dip.t_start) & (t < dip.t_end)
    rise = j["rise_time_s"]
    after = during & (t >= dip.t_start + rise - 1e-9) if math.isfinite(rise) else during
    if not after.any():
        after = during
    law_mean = float(np.mean(law[after])) if after.any() else float("nan")
    iq_mean = float(np.mean(iq_m[after])) if after.any() else float("nan")
    out = dict(j)
    out.pop("required_response_time_s", None)
    resp = max(j["rise_time_s"], j["response_time_s"]) if settling else j["rise_time_s"]
    out["response_ok"] = bool(resp <= s.response_time_s)
    level_ok = bool(law_mean <= 0 or iq_mean >= 0.9 * law_mean)
    out.update({"limit_s": s.response_time_s, "response_s": resp, "settling_judged": settling, "law_mean_pu": law_mean,
                "iq_required_pu": law_mean, "iq_mean_pu": iq_mean,
                "iq_max_pu": float(np.max(iq[during])) if during.any() else float("nan"),
                "level_ok": level_ok, "trip_recorded": tripped is not None,
                "compliant": bool(out["response_ok"] and level_ok)})
    return out


def lvrt_timeline(t_s, v_pu, dips: list[Dip], tripped=None, curve=GB_T_19963_LVRT) -> dict:
    """Compliance timeline: per sample the required minimum voltage and the state

    0 = normal (no dip), 1 = inside a dip, voltage at/above the curve (must ride through),
    2 = inside a dip, voltage below the curve (trip permitted).
    A violation is a trip onset (``tripped`` rising above 0.5) while the state is 1; ``tripped=None``:
    not recorded, compliance then unknown (None).
    """
    t = np.asarray(t_s, float)
    v = np.asarray(v_pu, float)
    v_req = np.full(t.size, np.nan)
    state = np.zeros(t.size, dtype=int)
    for d in dips:
        seg = slice(d.i_start, d.i_end + 1)
        v_req[seg] = lvrt_curve(t[seg] - d.t_start, curve)
        state[seg] = np.where(v[seg] >= v_req[seg], 1, 2)
    out = {"t": t, "v_required_pu": v_req, "state": state, "trip_recorded": tripped is not None,
           "curve": [list(c) for c in curve]}
    if tripped is not None:
        tr = np.asarray(tripped, float) > 0.5
        # a trip is judged where it happens (its onset); staying disconnected afterwards is its consequence
        onset = tr & ~np.concatenate(([False], tr[:-1]))
        viol = onset & (state == 1)
        out["trips"] = int(onset.sum())
        out["violations"] = int(viol.sum())
        out["first_violation_s"] = float(t[viol][0]) if viol.any() else None
        out["compliant"] = not bool(viol.any())
    else:
        out["compliant"] = None
    out["below_curve_s"] = float(np.sum(np.diff(t, append=t[-1])[state == 2])) if t.size else 0.0
    return out


def dip_metrics(t_s, cols: dict, dip: Dip, pre_window_s: float = 0.1) -> dict:
    """P, Q, V, I before, during and after a dip: ``{signal: {'pre', 'min', 'max', 'mean'}}`` plus
    crowbar time and active-power recovery time (to 90 % of the pre-dip value after clearance)."""
    t = np.asarray(t_s, float)
    pre = (t >= dip.t_start - pre_window_s) & (t < dip.t_start)
    dur = np.zeros(t.size, bool)
    dur[dip.i_start:max(dip.i_end, dip.i_start + 1)] = True
    out: dict = {"t_start_s": dip.t_start, "t_end_s": dip.t_end, "duration_s": dip.duration_s,
                 "v_min_pu": dip.v_min, "v_residual_pu": dip.v_residual}
    for name, x in cols.items():
        x = np.asarray(x, float)
        if not np.isfinite(x).any():
            continue
        during = x[dur]
        out[name] = {"pre": float(np.nanmean(x[pre])) if pre.any() else float("nan"),
                     "min": float(np.nanmin(during)), "max": float(np.nanmax(during)),
                     "mean": float(np.nanmean(during))}
    if "crowbar_on" in cols:
        cb = np.asarray(cols["crowbar_on"], float) > 0.5
        dt = np.diff(t, append=t[-1])
        out["crowbar_on_s"] = float(np.sum(dt[cb & (t >= dip.t_start - 1e-9)
                                              & (t <= dip.t_end + 1.0)]))
    if "p_grid_w" in cols and pre.any():
        p = np.asarray(cols["p_grid_w"], float)
        p_pre = np.nanmean(p[pre])
        after = np.flatnonzero((t >= dip.t_end) & (p >= 0.9 * p_pre)) if p_pre > 0 else np.zeros(0, int)
        out["p_recovery_s"] = float(t[after[0]] - dip.t_end) if after.size else float("nan")
    return out
