"""The turbine's electrical protection relays: thresholds, detection delays, and their rows in the report.

Each relay is definite-time: it *detects* (picks up) at the first control sample its measurement is beyond
the threshold and *acts* when the measurement has stayed beyond it for the detection delay (a pick-up that
drops out earlier resets the timer). The action therefore comes ``delay`` after the threshold crossing,
resolved to one control sample (``1 / rsc.sample_rate_hz``): the requirement the protection table checks.

Relays of :class:`~flightwind_ros.turbine.grid_interface.GridInterface` (the crowbar and the DC chopper
keep their thresholds in ``crowbar.*`` / ``chopper.*`` and their delays below):

* ``crowbar``: rotor current or DC voltage over its threshold -> rotor shorted through the crowbar resistor;
* ``dc_chopper``: DC-link voltage over ``chopper.on_v`` -> chopper resistor switched on;
* ``converter_overcurrent``: converter (rotor) current over ``rsc.current_trip_pu`` -> turbine trip;
* ``stator_differential``: fault current into the generator zone -> stator breaker opens (turbine trip);
* ``undervoltage`` / ``overvoltage``: terminal voltage (control-window RMS) -> turbine trip;
* ``underfrequency`` / ``overfrequency``: terminal-voltage frequency (:class:`FrequencyMeter`) -> turbine trip;
* ``lvrt_curve``: control-window RMS 0.05 pu below the ride-through curve (see :mod:`.lvrt`) -> turbine trip;
* ``dc_overvoltage`` (``dc_link.trip_v``): turbine trip without delay.

Defaults. The stator differential relay (ANSI 87G) is the one that clears the turbine seed's stator
short circuit: its 23 ms delay is one 50 Hz cycle of fundamental-frequency (Fourier) measurement, 20 ms
(the measurement period IEC 61400-21 uses for fundamental quantities), plus 3 ms of trip logic and output,
so the action time after a bolted fault is 23 ms + at most one control sample; the seed reports 23 ms
in its model and 24.3 ms measured on the turbine (the difference, 1.3 ms, is within a relay's output
contact time and below one 50 Hz half-cycle). Voltage and frequency stages are grid-code style: under-voltage
0.8 pu for 3 s (after the ride-through curve's 3 s span the turbine need not stay connected below 0.9 pu),
over-voltage 1.2 pu for 0.1 s, frequency outside 47.5-51.5 Hz (the widest band ENTSO-E's RfG, Regulation
(EU) 2016/631 table 2, asks a unit to ride through in Continental Europe) for 0.1 s. Crowbar, chopper and
converter over-current act at the next control sample by default (hardware comparators and desaturation
detection work in microseconds).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from flightwind_ros.core.faults import FaultSchedule, FaultTimeline, protection_row
from flightwind_ros.core.params import Param
from flightwind_ros.turbine.electrical_faults import ELECTRICAL_KINDS_BY_NAME

PROTECTION_PARAMS = [
    Param("crowbar.detection_delay_s", 0.0, "time the rotor current (or DC voltage) must stay above its crowbar "
          "threshold before the crowbar fires (0 = the next control sample)", "s", min=0.0, max=0.2),
    Param("chopper.detection_delay_s", 0.0, "time the DC voltage must stay above chopper.on_v before the chopper "
          "switches on (0 = the next control sample)", "s", min=0.0, max=0.2),
    Param("rsc.trip_delay_s", 0.0, "time the converter current must stay above rsc.current_trip_pu before the "
          "converter trips (0 = the next control sample)", "s", min=0.0, max=0.2),
    Param("protection.differential_pu", 0.3, "stator differential relay pick-up: fault current into the "
          "generator zone", "pu", min=0.01, max=10.0),
    Param("protection.differential_delay_s", 0.023, "stator differential relay delay (one-cycle Fourier "
          "measurement 20 ms + trip logic 3 ms)", "s", min=0.0, max=1.0),
    Param("protection.lvrt_curve_delay_s", 0.02, "time the voltage must stay 0.05 pu below the ride-through curve "
          "before the turbine trips (one 50 Hz cycle: the curve is judged on the fundamental)", "s",
          min=0.0, max=1.0),
    Param("protection.undervoltage_pu", 0.8, "under-voltage relay pick-up (terminal voltage, control-window RMS)",
          "pu", min=0.0, max=1.0),
    Param("protection.undervoltage_delay_s", 3.0, "under-voltage relay delay", "s", min=0.0, max=60.0),
    Param("protection.overvoltage_pu", 1.2, "over-voltage relay pick-up (terminal voltage, control-window RMS)",
          "pu", min=1.0, max=2.0),
    Param("protection.overvoltage_delay_s", 0.1, "over-voltage relay delay", "s", min=0.0, max=60.0),
    Param("protection.underfrequency_hz", 47.5, "under-frequency relay pick-up", "Hz", min=40.0, max=60.0),
    Param("protection.overfrequency_hz", 51.5, "over-frequency relay pick-up", "Hz", min=45.0, max=70.0),
    Param("protection.frequency_delay_s", 0.1, "under/over-frequency relay delay", "s", min=0.0, max=60.0),
    Param("protection.frequency_window_s", 0.1, "window of the frequency measurement (terminal-voltage phase "
          "advance over the window; 5 cycles average out the 100 Hz ripple of an unbalanced dip)", "s",
          min=0.005, max=1.0),
]

#: relay name -> (threshold parameter, delay parameter, what it does)
RELAYS = {
    "crowbar": ("crowbar.on_current_pu", "crowbar.detection_delay_s", "crowbar fired"),
    "dc_chopper": ("chopper.on_v", "chopper.detection_delay_s", "chopper on"),
    "converter_overcurrent": ("rsc.current_trip_pu", "rsc.trip_delay_s", "converter trip"),
    "stator_differential": ("protection.differential_pu", "protection.differential_delay_s", "stator breaker open"),
    "undervoltage": ("protection.undervoltage_pu", "protection.undervoltage_delay_s", "turbine trip"),
    "overvoltage": ("protection.overvoltage_pu", "protection.overvoltage_delay_s", "turbine trip"),
    "underfrequency": ("protection.underfrequency_hz", "protection.frequency_delay_s", "turbine trip"),
    "overfrequency": ("protection.overfrequency_hz", "protection.frequency_delay_s", "turbine trip"),
    "dc_overvoltage": ("dc_link.trip_v", None, "turbine trip"),
    "lvrt_curve": ("lvrt.curve_voltage_pu", "protection.lvrt_curve_delay_s",
                   "turbine trip (voltage 0.05 pu below the ride-through curve)"),
}


@dataclass
class DefiniteTimeRelay:
    """Picks up when ``value`` is beyond ``threshold`` (above, or below with ``above=False``), acts after it
    stayed there ``delay_s``; latched once acted until :meth:`reset` (or :meth:`release`)."""

    name: str
    threshold: float
    delay_s: float
    above: bool = True
    pickup_t: float | None = None
    acted_t: float | None = None

    def beyond(self, value: float) -> bool:
        return value > self.threshold if self.above else value < self.threshold

    def update(self, t_s: float, value: float) -> str | None:
        """Feed one sample; returns ``"detected"``, ``"acted"``, ``"reset"`` (pick-up dropped out) or None."""
        if self.acted_t is not None:
            return None
        if self.beyond(value):
            if self.pickup_t is None:
                self.pickup_t = t_s
                if self.delay_s <= 0.0:
                    self.acted_t = t_s
                    return "acted"
                return "detected"
            if t_s - self.pickup_t >= self.delay_s - 1e-9:
                self.acted_t = t_s
                return "acted"
            return None
        if self.pickup_t is not None:
            self.pickup_t = None
            return "reset"
        return None

    def release(self) -> None:
        """Drop the latch (a protection that re-arms, e.g. the crowbar after its on-time)."""
        self.pickup_t = None
        self.acted_t = None

    reset = release


class FrequencyMeter:
    """Frequency from the advance of the terminal-voltage phase over a sliding window (Hz).

    In the nominal-frequency dq frame the phasor angle advances at ``2 pi (f - f_n)``; the mean over the
    window removes the 100 Hz ripple a negative sequence adds to the angle.
    """

    def __init__(self, f_nominal_hz: float, window_s: float):
        self.f_n = f_nominal_hz
        self.window_s = window_s
        self.reset()

    def reset(self) -> None:
        self._buf: deque = deque()
        self._angle = 0.0
        self._last = None
        self.value = self.f_n

    def push(self, t_s: float, v_dq: complex) -> float:
        if abs(v_dq) < 0.05:            # no voltage: hold the last reading (a relay blocks below ~5 %)
            return self.value
        ang = math.atan2(v_dq.imag, v_dq.real)
        if self._last is not None:
            d = ang - self._last
            d -= 2 * math.pi * round(d / (2 * math.pi))
            self._angle += d
        self._last = ang
        self._buf.append((t_s, self._angle))
        while len(self._buf) > 2 and t_s - self._buf[1][0] >= self.window_s - 1e-12:
            self._buf.popleft()
        t0, a0 = self._buf[0]
        if t_s - t0 >= 0.5 * self.window_s:
            self.value = self.f_n + (self._angle - a0) / (2 * math.pi * (t_s - t0))
        return self.value


#: fault kind -> (relays of which one must act, limit after the injection (None: the relay's delay + one
#: control period after its detection), requirement text)
EXPECTED = {
    "stator_short_circuit": (("stator_differential",), None,
                             "an internal fault: the stator differential relay opens the breaker"),
    "islanding": (("undervoltage", "overvoltage", "underfrequency", "overfrequency"), 2.0,
                  "loss of mains: a voltage or frequency relay trips within 2 s (IEC 62116 / IEEE 1547 limit)"),
}


def protection_rows(schedule: FaultSchedule, timeline: FaultTimeline, delays_s: dict, control_period_s: float,
                    relays=tuple(RELAYS)) -> list[dict]:
    """Rows of the report's protection table for the grid interface's relays.

    For every electrical fault in ``schedule``: one row per relay that acted on it, with the requirement
    "acts within its configured delay + one control period of its detection"; and for the kinds in
    :data:`EXPECTED` a row that fails when none of the expected relays acted (in time). A relay that picked
    up but dropped out, or was overtaken by another's trip, gets no row (its pick-up is in the timeline).
    Without any fault at all: one "no trip in normal operation" row per relay (``must_act`` False).
    ``delays_s``: relay name -> configured delay (s), e.g. :meth:`GridInterface.relay_delays`. The
    timeline's relay entries start their ``detail`` with ``"<relay>: "``.
    """
    rows = []
    events = timeline.to_rows()

    def first(label, relay, stage):
        for ev in events:
            if ev["fault"] == label and ev["stage"] == stage and ev["detail"].startswith(relay + ":"):
                return ev["t_s"]
        return None

    def pickup(label, relay, t_act):
        """The detection the action came from: the last one at or before it (earlier ones dropped out)."""
        out = None
        for ev in events:
            if (ev["fault"] == label and ev["stage"] == "detected" and ev["detail"].startswith(relay + ":")
                    and ev["t_s"] <= t_act + 1e-12):
                out = ev["t_s"]
        return out

    def limit_of(relay, t_det, t_inj):
        return None if t_det is None else (t_det - t_inj) + delays_s[relay] + control_period_s

    faults = [f for f in schedule if f.kind in ELECTRICAL_KINDS_BY_NAME]
    for f in faults:
        inj = timeline.first(f.label, "injected")
        t_inj = inj.t_s if inj else f.start_s
        expected = EXPECTED.get(f.kind, ((), None, ""))[0]
        for relay in relays:
            t_act = first(f.label, relay, "protection")
            if t_act is None or relay in expected:
                continue
            t_det = pickup(f.label, relay, t_act)
            t_det = t_act if t_det is None else t_det
            rows.append(protection_row(f.label, relay, t_inj, t_act, limit_of(relay, t_det, t_inj),
                                       f"{relay} acts within its delay {delays_s[relay] * 1e3:g} ms + one control "
                                       f"period {control_period_s * 1e3:g} ms of detection", t_det))
        if f.kind in EXPECTED:
            want, limit, text = EXPECTED[f.kind]
            acted = [(first(f.label, r, "protection"), r) for r in want if first(f.label, r, "protection") is not None]
            t_act, who = min(acted) if acted else (None, "/".join(want))
            t_det = pickup(f.label, who, t_act) if acted else None
            lim = limit if limit is not None else (limit_of(who, t_det, t_inj) if acted else None)
            rows.append(protection_row(f.label, who, t_inj, t_act, lim, text + (
                f" (within {lim * 1e3:g} ms of the injection)" if lim is not None else ""), t_det))
    if not len(schedule):
        for relay in relays:
            acted = [ev["t_s"] for ev in events if ev["stage"] == "protection" and ev["detail"].startswith(relay + ":")]
            rows.append(protection_row("normal operation", relay, 0.0, acted[0] if acted else None, None,
                                       f"{relay} does not act in normal operation", must_act=False))
    return rows
