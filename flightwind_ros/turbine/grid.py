"""Grid seen by the turbine: a Thevenin source behind transformer + line impedance,
with programmable voltage dips and frequency events.

The source phasor is expressed in the simulation's dq frame, which rotates at the
*nominal* grid frequency; a frequency deviation ``df`` therefore makes the phasor
rotate at ``2 pi df`` rad/s (``phase_rad``). Impedances are per unit on the DFIG base
(``dfig.base_power_va``, ``dfig.rated_voltage_v``), ``R = X / (X/R)``.

Dip shape (balanced, three-phase): the source magnitude steps from ``voltage_pu`` to
``residual_pu`` at ``start_s``, stays there for ``duration_s``, then ramps linearly
back to ``voltage_pu`` over ``recovery_s`` (0 = instantaneous recovery).
A dip whose ramp follows the grid-code curve is ``residual 0.2, duration 0.625,
recovery 2.375 x (1 - 0.2)/(0.9 - 0.2)`` (see :mod:`.lvrt`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from flightwind_ros.core.params import Param, ParamSchema

GRID_PARAMS = [
    Param("grid.voltage_pu", 1.0, "pre-fault source voltage magnitude", "pu", min=0.5, max=1.2),
    Param("grid.x_pu", 0.10, "transformer + line reactance between source and turbine terminals", "pu",
          min=0.0, max=1.0, min_exclusive=True),
    Param("grid.x_over_r", 10.0, "X/R ratio of that impedance", "", min=0.5, max=100.0),
    Param("grid.dip.enabled", False, "apply the voltage dip below"),
    Param("grid.dip.start_s", 1.0, "dip start time", "s", min=0.0),
    Param("grid.dip.residual_pu", 0.2, "residual source voltage during the dip", "pu", min=0.0, max=1.2),
    Param("grid.dip.duration_s", 0.625, "time at the residual voltage", "s", min=0.0, max=60.0),
    Param("grid.dip.recovery_s", 0.0, "linear recovery ramp back to voltage_pu (0 = step)", "s", min=0.0, max=60.0),
    Param("grid.freq.enabled", False, "apply the frequency event below"),
    Param("grid.freq.start_s", 1.0, "frequency event start", "s", min=0.0),
    Param("grid.freq.delta_hz", -0.5, "frequency deviation reached", "Hz", min=-5.0, max=5.0),
    Param("grid.freq.rocof_hz_per_s", 0.0, "rate of change of frequency (0 = step)", "Hz/s", min=0.0, max=10.0),
]

GRID_SCHEMA = ParamSchema("grid", GRID_PARAMS)


@dataclass
class VoltageDip:
    """One balanced dip: step to ``residual_pu`` at ``start_s`` for ``duration_s``, ramp back in ``recovery_s``."""

    start_s: float
    residual_pu: float
    duration_s: float
    recovery_s: float = 0.0

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s + self.recovery_s

    def factor(self, t: float, nominal: float) -> float | None:
        """Source magnitude at ``t`` (None outside the dip)."""
        if t < self.start_s or t >= self.end_s:
            return None
        t_ramp = t - self.start_s - self.duration_s
        if t_ramp < 0.0:
            return self.residual_pu
        return self.residual_pu + (nominal - self.residual_pu) * t_ramp / self.recovery_s


@dataclass
class FrequencyEvent:
    """Frequency deviation ``delta_hz`` from ``start_s``, reached at ``rocof`` Hz/s (0 = step)."""

    start_s: float
    delta_hz: float
    rocof_hz_per_s: float = 0.0

    @property
    def ramp_s(self) -> float:
        return abs(self.delta_hz) / self.rocof_hz_per_s if self.rocof_hz_per_s > 0 else 0.0

    def deviation_hz(self, t: float) -> float:
        if t < self.start_s:
            return 0.0
        tr = self.ramp_s
        if tr > 0 and t < self.start_s + tr:
            return self.delta_hz * (t - self.start_s) / tr
        return self.delta_hz

    def phase_rad(self, t: float) -> float:
        """Integral of 2 pi deviation from the start (closed form)."""
        if t <= self.start_s:
            return 0.0
        tr = self.ramp_s
        tau = t - self.start_s
        if tr > 0 and tau < tr:
            return 2 * math.pi * self.delta_hz * tau * tau / (2 * tr)
        return 2 * math.pi * self.delta_hz * (tau - tr / 2)


@dataclass
class Grid:
    """Thevenin source with dips and frequency events. ``r_pu``, ``x_pu`` on the DFIG base."""

    voltage_pu: float = 1.0
    x_pu: float = 0.10
    x_over_r: float = 10.0
    f_nominal_hz: float = 50.0
    dips: list = field(default_factory=list)
    freq_events: list = field(default_factory=list)

    @classmethod
    def from_flat(cls, v: dict, f_nominal_hz: float) -> "Grid":
        g = cls(voltage_pu=v["grid.voltage_pu"], x_pu=v["grid.x_pu"], x_over_r=v["grid.x_over_r"],
                f_nominal_hz=f_nominal_hz)
        if v["grid.dip.enabled"]:
            g.add_dip(v["grid.dip.start_s"], v["grid.dip.residual_pu"], v["grid.dip.duration_s"],
                      v["grid.dip.recovery_s"])
        if v["grid.freq.enabled"]:
            g.freq_events.append(FrequencyEvent(v["grid.freq.start_s"], v["grid.freq.delta_hz"],
                                                v["grid.freq.rocof_hz_per_s"]))
        return g

    @property
    def r_pu(self) -> float:
        return self.x_pu / self.x_over_r

    def add_dip(self, start_s: float, residual_pu: float, duration_s: float, recovery_s: float = 0.0) -> VoltageDip:
        """Program a dip (see module doc); returns it."""
        dip = VoltageDip(start_s, residual_pu, duration_s, recovery_s)
        self.dips.append(dip)
        return dip

    def magnitude_pu(self, t: float) -> float:
        """Source voltage magnitude at ``t`` (the lowest of overlapping dips)."""
        v = self.voltage_pu
        for dip in self.dips:
            f = dip.factor(t, self.voltage_pu)
            if f is not None:
                v = min(v, f)
        return v

    def frequency_hz(self, t: float) -> float:
        return self.f_nominal_hz + sum(ev.deviation_hz(t) for ev in self.freq_events)

    def phase_rad(self, t: float) -> float:
        return sum(ev.phase_rad(t) for ev in self.freq_events)

    def source_dq(self, t: float) -> tuple[float, float]:
        """Source phasor (d, q) in pu in the nominal-frequency frame."""
        v = self.magnitude_pu(t)
        th = self.phase_rad(t)
        if th == 0.0:
            return v, 0.0
        return v * math.cos(th), v * math.sin(th)

    def is_quiet(self, t0: float, t1: float) -> bool:
        """True if the source is constant (no dip, no frequency ramp or offset) over [t0, t1]."""
        for dip in self.dips:
            if dip.start_s < t1 and dip.end_s > t0:
                return False
        for ev in self.freq_events:
            if ev.start_s < t1:
                return False
        return True

    def next_event_s(self, t: float) -> float:
        """Time of the next dip / frequency event start after ``t`` (inf if none)."""
        times = [d.start_s for d in self.dips if d.start_s > t] + [e.start_s for e in self.freq_events if e.start_s > t]
        return min(times) if times else math.inf
