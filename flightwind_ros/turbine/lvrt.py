"""Low-voltage ride-through (LVRT): voltage detection, reactive-current law, protection
switching (crowbar / DC chopper) and the ride-through judgement against a grid-code curve.

Voltage measurement. In the dq frame the magnitude of a balanced voltage phasor *is*
its per-unit RMS value; the sliding-window RMS ``sqrt(mean |v|^2)`` over a window
(seed: 0.1 s) reproduces what an RMS relay of that window reports. Two windows:

* ``lvrt.rms_window_s`` (default 0.1 s, the seed): the reported ``v_rms_pu``, the exit from
  LVRT mode and the ride-through judgement;
* ``lvrt.control_window_s`` (default 0.01 s, half a cycle): LVRT entry and the voltage in
  the reactive-current law. With the seed's 0.1 s window in the law, the reactive current
  settles only ~0.1 s after the dip -- longer than the 40-60 ms response grid codes ask --
  so the control uses the short window (test ``test_law_window_response``).

Reactive-current laws (current in pu of rated, positive = capacitive / over-excited,
generator convention), capped at ``lvrt.iq_max_pu``:

* ``seed``:      I_q = k_seed (1 - V),  k_seed = 1.5. The seed writes ``Q_ref = 1.5 (1 - V)``;
  read as reactive *power* it would need 6 pu current at V = 0.2, which no converter has,
  so it is read as reactive current (the physically consistent reading);
* ``grid_code``: I_q = I_q0 + k (0.9 - V) for V < 0.9, k = 2 (E.ON Netz 2006 / VDE 4120
  style, dead band 0.9-1.1 pu).

Active current is limited to what the rotor-current limit leaves (reactive priority).

Ride-through curve (default: the classic E.ON / FERC-style curve): the turbine must stay
connected while the voltage is above the piecewise-linear curve through
``(0 s, 0.2 pu), (0.625 s, 0.2 pu), (3.0 s, 0.9 pu)`` after the dip start, and 0.9 pu after it.
The required reactive-current response time is ``lvrt.response_time_s`` (default 60 ms:
GB/T 19963 asks the reactive current to reach 90 % of its reference within 75 ms, FGW TR3 /
VDE-AR-N 4120 a settling time of 60 ms): both the rise time (at >= 90 % of the law from then on)
and the settling time (within 0.1 pu of the law from then on) must be within it, judged on
one-cycle (20 ms) means from the dip start to the fault clearance (:func:`judge_ride_through`).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from flightwind_ros.core.params import Param, ParamSchema, fail


def _check_lvrt(v: dict) -> None:
    t, u = v["lvrt.curve_time_s"], v["lvrt.curve_voltage_pu"]
    if len(t) != len(u):
        fail("lvrt.curve_voltage_pu", u, f"must have as many points as lvrt.curve_time_s ({len(t)})")
    if len(t) < 2 or any(b <= a for a, b in zip(t, t[1:])):
        fail("lvrt.curve_time_s", t, "at least 2 strictly increasing times")
    if v["lvrt.exit_pu"] < v["lvrt.enter_pu"]:
        fail("lvrt.exit_pu", v["lvrt.exit_pu"], f"must be >= lvrt.enter_pu = {v['lvrt.enter_pu']} (hysteresis)")


LVRT_PARAMS = [
    Param("lvrt.rms_window_s", 0.1, "sliding RMS window for detection/judgement (seed 0.1 s)", "s",
          min=0.001, max=1.0),
    Param("lvrt.control_window_s", 0.01, "sliding RMS window for LVRT entry and the reactive law", "s",
          min=0.0005, max=1.0),
    Param("lvrt.enter_pu", 0.9, "voltage below which LVRT mode starts", "pu", min=0.1, max=1.0),
    Param("lvrt.exit_pu", 0.9, "voltage (rms window) above which LVRT mode may end", "pu", min=0.1, max=1.1),
    Param("lvrt.hold_s", 0.1, "time LVRT mode stays on after the voltage recovered", "s", min=0.0, max=5.0),
    Param("lvrt.law", "grid_code", "reactive-current law", choices=("seed", "grid_code")),
    Param("lvrt.seed_gain", 1.5, "seed law gain: Iq = gain (1 - V)", "pu/pu", min=0.0, max=10.0),
    Param("lvrt.k_factor", 2.0, "grid-code law gain: dIq = k (0.9 - V)", "pu/pu", min=0.0, max=10.0),
    Param("lvrt.deadband_pu", 0.9, "grid-code law knee voltage", "pu", min=0.5, max=1.0),
    Param("lvrt.iq_max_pu", 1.0, "maximum reactive current during LVRT", "pu", min=0.0, max=3.0),
    Param("lvrt.protection", "crowbar_and_chopper", "rotor/DC-link protection",
          choices=("crowbar", "chopper", "crowbar_and_chopper")),
    Param("lvrt.response_time_s", 0.06, "required reactive-current response time (judgement)", "s",
          min=0.005, max=1.0),
    Param("lvrt.curve_time_s", [0.0, 0.625, 3.0], "ride-through curve: times after dip start", "s", min=0.0),
    Param("lvrt.curve_voltage_pu", [0.2, 0.2, 0.9], "ride-through curve: voltages", "pu", min=0.0, max=1.2),
]

LVRT_SCHEMA = ParamSchema("lvrt", LVRT_PARAMS, checks=(_check_lvrt,))


class SlidingRMS:
    """RMS of a sampled magnitude over a sliding time window (variable sample spacing).

    Each ``push(v, dt)`` adds a sample held for ``dt`` seconds; the value is
    sqrt(integral of v^2 over the last ``window_s`` / covered time).
    """

    def __init__(self, window_s: float, initial: float = 1.0):
        self.window_s = window_s
        self.reset(initial)

    def reset(self, value: float) -> None:
        self._buf: deque = deque()
        self._sum = value * value * self.window_s
        self._span = self.window_s
        self._buf.append([value * value, self.window_s])

    def push(self, v: float, dt: float) -> float:
        v2 = v * v
        self._buf.append([v2, dt])
        self._sum += v2 * dt
        self._span += dt
        excess = self._span - self.window_s
        while excess > 1e-12:
            first = self._buf[0]
            if first[1] <= excess + 1e-12:
                self._buf.popleft()
                self._sum -= first[0] * first[1]
                self._span -= first[1]
                excess -= first[1]
            else:
                first[1] -= excess
                self._sum -= first[0] * excess
                self._span -= excess
                excess = 0.0
        return self.value

    @property
    def value(self) -> float:
        return math.sqrt(max(self._sum, 0.0) / self._span) if self._span > 0 else 0.0


@dataclass
class LVRTSettings:
    rms_window_s: float = 0.1
    control_window_s: float = 0.01
    enter_pu: float = 0.9
    exit_pu: float = 0.9
    hold_s: float = 0.1
    law: str = "grid_code"
    seed_gain: float = 1.5
    k_factor: float = 2.0
    deadband_pu: float = 0.9
    iq_max_pu: float = 1.0
    protection: str = "crowbar_and_chopper"
    response_time_s: float = 0.06
    curve_time_s: tuple = (0.0, 0.625, 3.0)
    curve_voltage_pu: tuple = (0.2, 0.2, 0.9)

    @classmethod
    def from_flat(cls, v: dict) -> "LVRTSettings":
        kw = {k.split(".", 1)[1]: v[k] for k in v if k.startswith("lvrt.")}
        kw["curve_time_s"] = tuple(kw["curve_time_s"])
        kw["curve_voltage_pu"] = tuple(kw["curve_voltage_pu"])
        return cls(**kw)


def reactive_current_law(v_pu: float, s: LVRTSettings, iq0_pu: float = 0.0) -> float:
    """Required reactive current (pu, capacitive positive) at voltage ``v_pu``, capped at iq_max."""
    if s.law == "seed":
        iq = s.seed_gain * max(0.0, 1.0 - v_pu)
    else:
        iq = iq0_pu + s.k_factor * max(0.0, s.deadband_pu - v_pu)
    return min(iq, s.iq_max_pu)


def curve_voltage(t_after_dip_s: float, s: LVRTSettings) -> float:
    """Grid-code curve: voltage above which the turbine must stay connected."""
    if t_after_dip_s < 0.0:
        return 0.0
    return float(np.interp(t_after_dip_s, s.curve_time_s, s.curve_voltage_pu))


class LVRTController:
    """LVRT mode, reactive-current reference and crowbar/chopper switching.

    Call :meth:`measure` every control sample with the terminal voltage magnitude, then
    :meth:`protection` with the rotor-current magnitude and DC voltage.
    """

    def __init__(self, settings: LVRTSettings, crowbar_on_current_pu: float, crowbar_off_current_pu: float,
                 crowbar_on_dc_v: float, crowbar_min_on_s: float, chopper_on_v: float, chopper_off_v: float,
                 crowbar_max_on_s: float = math.inf, crowbar_delay_s: float = 0.0, chopper_delay_s: float = 0.0):
        self.s = settings
        # detection delays (definite time, see turbine/protection.py); on_event(t, relay, stage, detail)
        # hears each pick-up and action
        self.cb_delay, self.ch_delay = crowbar_delay_s, chopper_delay_s
        self.on_event = None
        self.cb_on_i, self.cb_off_i = crowbar_on_current_pu, crowbar_off_current_pu
        self.cb_on_v, self.cb_min_on, self.cb_max_on = crowbar_on_dc_v, crowbar_min_on_s, crowbar_max_on_s
        self.ch_on_v, self.ch_off_v = chopper_on_v, chopper_off_v
        self.use_crowbar = settings.protection in ("crowbar", "crowbar_and_chopper")
        self.use_chopper = settings.protection in ("chopper", "crowbar_and_chopper")
        self.rms = SlidingRMS(settings.rms_window_s)
        self.fast = SlidingRMS(settings.control_window_s)
        self.reset(1.0)

    def reset(self, v_pu: float) -> None:
        self.rms.reset(v_pu)
        self.fast.reset(v_pu)
        self.active = False
        self.crowbar_on = False
        self.chopper_on = False
        self._cb_since = -math.inf
        self._cb_pickup = None
        self._ch_pickup = None
        self._recovered_since = None
        self.activations = 0
        self.crowbar_firings = 0

    def measure(self, t: float, v_pu: float, dt: float) -> bool:
        """Update the RMS windows and the LVRT mode; returns ``active``."""
        self.rms.push(v_pu, dt)
        vf = self.fast.push(v_pu, dt)
        if not self.active:
            if vf < self.s.enter_pu:
                self.active = True
                self.activations += 1
                self._recovered_since = None
        else:
            if self.rms.value >= self.s.exit_pu and vf >= self.s.exit_pu:
                if self._recovered_since is None:
                    self._recovered_since = t
                elif t - self._recovered_since >= self.s.hold_s:
                    self.active = False
            else:
                self._recovered_since = None
        return self.active

    def iq_ref(self, iq0_pu: float = 0.0) -> float:
        """Reactive-current reference (pu) for the current voltage; ``iq0_pu`` outside LVRT."""
        if not self.active:
            return iq0_pu
        return reactive_current_law(self.fast.value, self.s, iq0_pu)

    def protection(self, t: float, i_rotor_pu: float, v_dc_v: float) -> tuple[bool, bool]:
        """Crowbar and chopper states from the rotor current and DC voltage (with hysteresis and each one's
        detection delay: the condition must hold that long before it switches on)."""
        if self.use_crowbar:
            over = i_rotor_pu > self.cb_on_i or v_dc_v > self.cb_on_v
            if not self.crowbar_on and over:
                if self._cb_pickup is None:
                    self._cb_pickup = t
                    self._event(t, "crowbar", "detected", f"rotor current {i_rotor_pu:.2f} pu (> "
                                f"{self.cb_on_i:g}) or DC {v_dc_v:.0f} V (> {self.cb_on_v:g})")
                if t - self._cb_pickup >= self.cb_delay - 1e-9:
                    self.crowbar_on = True
                    self.crowbar_firings += 1
                    self._cb_since = t
                    self._cb_pickup = None
                    self._event(t, "crowbar", "protection", f"fired at rotor current {i_rotor_pu:.2f} pu, DC "
                                f"{v_dc_v:.0f} V")
            elif not self.crowbar_on:
                self._cb_pickup = None
            elif self.crowbar_on and v_dc_v < self.cb_on_v and (
                    (t - self._cb_since >= self.cb_min_on and i_rotor_pu < self.cb_off_i)
                    or t - self._cb_since >= self.cb_max_on):
                self.crowbar_on = False
        if self.use_chopper:
            if v_dc_v > self.ch_on_v:
                if not self.chopper_on:
                    if self._ch_pickup is None:
                        self._ch_pickup = t
                        self._event(t, "dc_chopper", "detected", f"DC {v_dc_v:.0f} V > {self.ch_on_v:g} V")
                    if t - self._ch_pickup >= self.ch_delay - 1e-9:
                        self.chopper_on = True
                        self._ch_pickup = None
                        self._event(t, "dc_chopper", "protection", f"on at DC {v_dc_v:.0f} V")
            else:
                self._ch_pickup = None
                if v_dc_v < self.ch_off_v:
                    self.chopper_on = False
        return self.crowbar_on, self.chopper_on

    def _event(self, t: float, relay: str, stage: str, detail: str) -> None:
        if self.on_event is not None:
            self.on_event(t, relay, stage, detail)


def judge_ride_through(t_s, v_pu, tripped, iq_pu, dip_start_s: float, s: LVRTSettings,
                       iq_law_pu=None, dip_end_s: float | None = None, measure_window_s: float = 0.02,
                       v_law_pu=None, band_pu: float = 0.1) -> dict:
    """Judge a recorded dip against the curve and the reactive-current requirement.

    ``t_s, v_pu, tripped, iq_pu``: arrays of time, voltage for the curve (the imposed grid-side
    voltage, or an RMS measurement of it), trip flag and terminal reactive current (pu of rated,
    capacitive +). ``v_law_pu``: the voltage the law is evaluated on (the terminal voltage;
    default ``v_pu``), or ``iq_law_pu`` the law value at each sample. Both the current and the
    law voltage are one-cycle causal means (``measure_window_s``, 20 ms at 50 Hz, as the
    fundamental-frequency measurement of IEC 61400-21), which also removes the 50 Hz
    natural-flux ripple. The reactive requirement applies from ``dip_start_s`` to ``dip_end_s``
    (default: while ``v_pu`` is below the dead band): after the fault clears the law is zero and
    the recovery transient is not part of it.

    Returns ``curve_compliant`` (no trip while V was above the curve), ``above_curve`` (V never
    below the curve), ``min_margin_pu``, ``rise_time_s`` (dip start until Iq has reached 90 % of
    the law and keeps it for the rest of the dip: GB/T 19963's response time, made robust to the
    first-cycle natural-flux spike), ``response_time_s`` (dip start until |Iq - law| <= ``band_pu``
    for the rest of the dip: the settling time of FGW TR3 / VDE-AR-N 4120) and ``response_ok``
    (both within ``s.response_time_s``).
    """
    t = np.asarray(t_s, float)
    v = np.asarray(v_pu, float)
    tr = np.asarray(tripped, bool)
    iq = np.asarray(iq_pu, float)
    curve = np.array([curve_voltage(x - dip_start_s, s) for x in t])
    in_window = (t >= dip_start_s) & (t <= dip_start_s + s.curve_time_s[-1])
    above = v >= curve - 1e-9
    trip_allowed = in_window & ~above
    compliant = not np.any(tr & ~trip_allowed & (t >= dip_start_s))
    n_win = 1
    if measure_window_s > 0 and t.size > 1:
        n_win = max(1, int(round(measure_window_s / float(np.median(np.diff(t))))))

    def causal_mean(a):
        c = np.cumsum(np.concatenate([[0.0], a]))
        idx = np.arange(1, a.size + 1)
        lo = np.maximum(idx - n_win, 0)
        return (c[idx] - c[lo]) / (idx - lo)

    iq = causal_mean(iq)
    if iq_law_pu is None:
        vl = np.sqrt(causal_mean(np.asarray(v if v_law_pu is None else v_law_pu, float) ** 2))
        law = np.array([reactive_current_law(x, s) for x in vl])
    else:
        law = causal_mean(np.asarray(iq_law_pu, float))
    dip = (t >= dip_start_s) & (v < s.deadband_pu if s.law == "grid_code" else v < 0.9)
    if dip_end_s is not None:
        dip = (t >= dip_start_s) & (t < dip_end_s)
    resp = rise = math.inf
    if np.any(dip):
        t_dip = t[dip]
        ok = np.abs(iq[dip] - law[dip]) <= band_pu
        bad = np.nonzero(~ok)[0]
        if bad.size == 0:
            resp = float(t_dip[0] - dip_start_s)
        elif bad[-1] + 1 < t_dip.size:
            resp = float(t_dip[bad[-1] + 1] - dip_start_s)
        below = np.nonzero(iq[dip] < 0.9 * law[dip])[0]
        if below.size == 0:
            rise = float(t_dip[0] - dip_start_s)
        elif below[-1] + 1 < t_dip.size:
            rise = float(t_dip[below[-1] + 1] - dip_start_s)
    return {"curve_compliant": bool(compliant), "above_curve": bool(np.all(above[in_window])),
            "min_margin_pu": float(np.min((v - curve)[in_window])) if np.any(in_window) else float("nan"),
            "rise_time_s": rise, "response_time_s": resp, "required_response_time_s": s.response_time_s,
            "response_ok": bool(resp <= s.response_time_s and rise <= s.response_time_s)}
