"""Grid metrics: voltage dips, LVRT compliance against a grid-code curve, reactive-current response.

Grid code used by default: **GB/T 19963-2011** (Chinese technical rule for connecting wind farms,
§9; the seeds are Chinese). Its LVRT curve, time from the fault instant:

* the turbine must stay connected while the voltage is at or above 0.20 pu for 0-0.625 s,
  then above a line from 0.20 pu at 0.625 s to 0.90 pu at 2.0 s; below the curve it may trip;
* dynamic reactive current for 0.2 <= U_t <= 0.9 pu: ``I_q >= 1.5 (0.9 - U_t) I_N``, reaching
  it within **75 ms** of the dip (response time measured to 90 % of the requirement, as
  IEC 61400-21-1 §8 measures rise times).

The seed's controller uses ``Q_ref = 1.5 (1 - V)``: that is a setpoint law, stricter than the code
(knee at 1.0 pu instead of 0.9); the check here is against the code, the knee is a parameter.
Sign convention: ``i_q_pu`` > 0 is capacitive (voltage-supporting) current.
A dip starts when ``v_rms_pu`` falls below 0.9 pu and ends when it recovers above 0.9 pu + hysteresis.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: (time since fault s, minimum voltage pu) corners of the GB/T 19963-2011 LVRT curve.
GB_T_19963_LVRT = ((0.0, 0.20), (0.625, 0.20), (2.0, 0.90))
DIP_THRESHOLD_PU = 0.9
IQ_GAIN = 1.5
IQ_RESPONSE_LIMIT_S = 0.075


@dataclass
class Dip:
    """One voltage dip: indices into the series and its figures (pu, s)."""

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


def find_dips(t_s, v_pu, threshold_pu: float = DIP_THRESHOLD_PU, hysteresis_pu: float = 0.02,
              min_duration_s: float = 0.005) -> list[Dip]:
    """Voltage dips of ``v_pu`` (RMS, pu) below ``threshold_pu``."""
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
            if t[end] - t[i] >= min_duration_s:
                seg = v[i:end + 1]
                seg = seg[np.isfinite(seg)]
                dips.append(Dip(i, end, float(t[i]), float(t[end]), float(seg.min()), float(np.median(seg))))
            i = j + 1
        else:
            i += 1
    return dips


def iq_required_pu(v_pu, gain: float = IQ_GAIN, knee_pu: float = DIP_THRESHOLD_PU) -> np.ndarray:
    """Required capacitive reactive current (pu of rated) at voltage ``v_pu``: gain (knee - V), >= 0, 0.2 <= V."""
    v = np.asarray(v_pu, dtype=float)
    return np.clip(gain * (knee_pu - np.maximum(v, 0.2)), 0.0, None)


def reactive_current_response(t_s, v_pu, iq_pu, dip: Dip, fraction: float = 0.9,
                              gain: float = IQ_GAIN, knee_pu: float = DIP_THRESHOLD_PU,
                              limit_s: float = IQ_RESPONSE_LIMIT_S) -> dict:
    """Response of the reactive current to ``dip``: required I_q, achieved I_q and response time.

    Response time = first time after the dip start at which ``iq_pu`` reaches ``fraction`` of the
    requirement at the residual voltage; NaN when it never does within the dip.
    """
    t = np.asarray(t_s, float)
    iq = np.asarray(iq_pu, float)
    req = float(iq_required_pu(dip.v_residual, gain, knee_pu))
    seg = slice(dip.i_start, dip.i_end + 1)
    ts, iqs = t[seg], iq[seg]
    if req <= 0:
        return {"iq_required_pu": req, "iq_mean_pu": float(np.nanmean(iqs)), "response_time_s": 0.0,
                "limit_s": limit_s, "compliant": True}
    hit = np.flatnonzero(iqs >= fraction * req)
    rt = float(ts[hit[0]] - dip.t_start) if hit.size else float("nan")
    # the steady part: after the response, until the dip ends
    steady = iqs[hit[0]:] if hit.size else iqs
    return {"iq_required_pu": req, "iq_mean_pu": float(np.nanmean(steady)), "iq_max_pu": float(np.nanmax(iqs)),
            "response_time_s": rt, "limit_s": limit_s,
            "compliant": bool(np.isfinite(rt) and rt <= limit_s
                              and np.nanmean(steady) >= fraction * req)}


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
    dur[dip.i_start:dip.i_end + 1] = True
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
        after = np.flatnonzero((t > dip.t_end) & (p >= 0.9 * p_pre)) if p_pre > 0 else np.zeros(0, int)
        out["p_recovery_s"] = float(t[after[0]] - dip.t_end) if after.size else float("nan")
    return out
