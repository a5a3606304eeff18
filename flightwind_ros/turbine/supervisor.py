"""Turbine supervisory controller: operating states, fault detection and the stop sequences.

Every controller sample (``controller.dt_s``) :meth:`Supervisor.step` takes what the turbine controller
measures (generator speed, rotor speed, the three blade pitch angles, the converter's trip and LVRT flags,
the safety chain) and decides the state; in power production the pitch and torque commands are the
controller's, in the stop states :meth:`Supervisor.output` replaces them. States (``STATE_CODES``, the
``supervisor_state`` channel):

========================= ==========================================================================
production (0)            the controller's commands
ride_through (1)          the converter's LVRT mode is active: the controller's commands, watched
normal_stop (2)           pitch faults, speed-sensor faults, converter trip: every blade feathers at
                          ``stop_pitch_rate_deg_s``; the generator holds its torque (braking the
                          rotor electrically) until gearbox ratio x rotor speed falls below
                          ``disconnect_gen_speed_rpm``, then ramps down at ``stop_torque_rate_nm_s``
                          and the breaker opens at zero torque (at once after a converter trip),
                          the HSS brake then stops the rotor
emergency_stop (3)        over-speed, safety chain: feather at ``safety_pitch_rate_deg_s``, breaker
                          open at once, HSS brake ramping to ``brake_torque_nm`` over ``brake_deploy_s``
parked (4)                rotor below ``park_rotor_rpm`` after a stop: blades at feather, brake on
========================= ==========================================================================

Detections (each needs its condition to hold continuously for its delay, so it acts at the first sample at
least ``delay`` after the threshold crossing; the first crossing is a ``detected`` event, the state change
a ``protection`` event of the guard's name in the :class:`~flightwind_ros.core.faults.FaultTimeline`):

- ``overspeed_guard``: max(measured generator speed, gearbox ratio x measured rotor speed) above
  ``overspeed_factor`` x rated generator speed (the pitch set point ``controller.pitch.ref_gen_speed_rad_s``,
  1173.7 rpm for the NREL 5-MW [J09 §7.2]); the rotor-speed channel is the independent over-speed relay;
- ``pitch_guard``: a blade further than ``pitch_tracking_error_deg`` from the command it was given (stuck,
  runaway or slow drive);
- ``speed_plausibility``: |generator speed − gearbox ratio x rotor speed| above
  ``speed_plausibility_fraction`` x rated generator speed (generator-speed sensor lost or biased);
- ``converter_trip_stop``: the converter reports a trip (the electrical model's protection);
- ``emergency_stop_chain``: the safety chain is open (no delay).

Brake and safety rate: NREL 5-MW ServoDyn input (OpenFAST): HSS brake HSSBrTqF = 28 116.2 N·m fully deployed,
HSSBrDT = 0.6 s deployment; the pitch rate limit 8 deg/s [J09 §7.2]. The trip thresholds and delays are this
package's choices (no NREL value), documented in docs/faults.md.

[J09] Jonkman et al., NREL/TP-500-38060, 2009.
"""
from __future__ import annotations

import math

from flightwind_ros.core.faults import TIME_TOL_S, FaultTimeline
from flightwind_ros.core.params import Param, ParamSchema
from flightwind_ros.turbine.controller import ControllerOutput

STATE_CODES = {"production": 0, "ride_through": 1, "normal_stop": 2, "emergency_stop": 3, "parked": 4}
GUARDS = ("overspeed_guard", "pitch_guard", "speed_plausibility", "converter_trip_stop", "emergency_stop_chain")

_P = Param
SUPERVISOR_SCHEMA = ParamSchema("turbine supervisor", [
    _P("enabled", "auto", "run the supervisor in the loop: auto = when the scenario declares faults",
       choices=("auto", "on", "off")),
    _P("overspeed_factor", 1.15, "over-speed trip at this x rated generator speed (controller.pitch."
       "ref_gen_speed_rad_s)", "-", 1.0, 1.5, min_exclusive=True),
    _P("overspeed_delay_s", 0.1, "over-speed detection delay (condition held this long)", "s", 0.0, 5.0),
    _P("max_speed_factor", 1.20, "landing criterion: a protected stop keeps the generator speed below this x "
       "rated", "-", 1.0, 2.0, min_exclusive=True),
    _P("pitch_tracking_error_deg", 3.0, "pitch fault: a blade this far from its command", "deg", 0.1, 45.0),
    _P("pitch_fault_delay_s", 0.3, "pitch-fault detection delay", "s", 0.0, 5.0),
    _P("speed_plausibility_fraction", 0.05, "speed-sensor fault: |generator − gearbox x rotor speed| beyond "
       "this fraction of rated generator speed", "-", 0.005, 1.0),
    _P("speed_sensor_delay_s", 0.2, "speed-sensor fault detection delay", "s", 0.0, 5.0),
    _P("stop_pitch_rate_deg_s", 4.0, "normal stop: feathering rate", "deg/s", 0.1, 30.0),
    _P("safety_pitch_rate_deg_s", 8.0, "emergency stop: feathering rate (NREL 5-MW pitch rate limit, J09 7.2)",
       "deg/s", 0.1, 30.0),
    _P("feather_deg", 90.0, "feathered pitch (clipped by pitch_actuator.max_deg)", "deg", 0.0, 95.0),
    _P("disconnect_gen_speed_rpm", 670.0, "normal stop: the generator torque is held until the generator speed "
       "(gearbox x rotor sensor) falls below this (NREL 5-MW cut-in VS_CtInSp)", "rpm", 0.0, 2000.0),
    _P("stop_torque_rate_nm_s", 15000.0, "normal stop: generator torque ramp-down rate (HSS; NREL 5-MW "
       "VS_MaxRat)", "N·m/s", 1.0, 1e7),
    _P("brake_torque_nm", 28116.2, "fully deployed HSS brake torque (NREL 5-MW ServoDyn HSSBrTqF)", "N·m",
       0.0, 1e6),
    _P("brake_deploy_s", 0.6, "brake torque ramps linearly to full over this time (ServoDyn HSSBrDT)", "s",
       0.0, 10.0),
    _P("park_rotor_rpm", 1.0, "a stopping rotor below this speed is parked", "rpm", 0.01, 10.0),
    _P("stop_time_limit_s", 60.0, "landing requirement: rotor parked within this time of the fault", "s",
       0.1, 3600.0),
])


class _Delayed:
    """A condition that must hold continuously for ``delay_s`` (sample-based, exact to one step)."""

    def __init__(self, delay_s: float):
        self.delay_s = delay_s
        self.since: float | None = None

    def update(self, t_s: float, condition: bool) -> tuple[bool, bool]:
        """(first sample of a crossing, delay elapsed)."""
        if not condition:
            self.since = None
            return False, False
        first = self.since is None
        if first:
            self.since = t_s
        return first, t_s - self.since >= self.delay_s - TIME_TOL_S


class Supervisor:
    """The state machine (module docstring); pure, one :meth:`step` + :meth:`output` per controller sample."""

    def __init__(self, values: dict, dt_s: float, rated_gen_speed_rad_s: float, gearbox_ratio: float,
                 pitch_max_rad: float, timeline: FaultTimeline | None = None):
        v = values
        self.values = dict(v)
        self.dt_s = dt_s
        self.n = gearbox_ratio
        self.w_rated = rated_gen_speed_rad_s
        self.w_trip = v["overspeed_factor"] * rated_gen_speed_rad_s
        self.track_err = math.radians(v["pitch_tracking_error_deg"])
        self.plaus = v["speed_plausibility_fraction"] * rated_gen_speed_rad_s
        self.stop_rate = math.radians(v["stop_pitch_rate_deg_s"])
        self.safety_rate = math.radians(v["safety_pitch_rate_deg_s"])
        self.feather = min(math.radians(v["feather_deg"]), pitch_max_rad)
        self.torque_rate = v["stop_torque_rate_nm_s"]
        self.brake_full = v["brake_torque_nm"]
        self.brake_deploy = v["brake_deploy_s"]
        self.w_park = v["park_rotor_rpm"] * math.pi / 30.0
        self.w_disconnect = v["disconnect_gen_speed_rpm"] * math.pi / 30.0
        self.rotor_speed_rad_s = 0.0
        self.t_ramp: float | None = None
        self.timeline = timeline if timeline is not None else FaultTimeline("supervisor")
        self.overspeed = _Delayed(v["overspeed_delay_s"])
        self.pitch = _Delayed(v["pitch_fault_delay_s"])
        self.sensor = _Delayed(v["speed_sensor_delay_s"])
        self.reset()

    @classmethod
    def from_params(cls, values: dict, params, timeline: FaultTimeline | None = None) -> "Supervisor":
        """From the supervisor section and the turbine parameters (controller.dt_s, pitch set point, gearbox)."""
        return cls(values, params["controller.dt_s"], params["controller.pitch.ref_gen_speed_rad_s"],
                   params["drivetrain.gearbox_ratio"], math.radians(params["pitch_actuator.max_deg"]), timeline)

    def reset(self, pitch_rad=None, torque_nm: float = 0.0) -> None:
        self.state = "production"
        self.reason = ""
        self.t_stop: float | None = None
        self.stop_pitch0: list = []
        self.stop_torque0 = torque_nm
        self.feather_rate = self.stop_rate
        self.breaker_closed = True
        self.t_brake: float | None = None
        self.brake_torque_nm = 0.0
        self.last_pitch_cmd = None if pitch_rad is None else list(pitch_rad)
        self.last_torque_cmd = torque_nm
        self.t_parked: float | None = None
        self.t_ramp = None

    @property
    def producing(self) -> bool:
        """True while the controller's commands go to the turbine."""
        return self.state in ("production", "ride_through")

    @property
    def code(self) -> int:
        return STATE_CODES[self.state]

    def _enter(self, t_s: float, state: str, guard: str, detail: str, blade_pitch) -> None:
        self.timeline.record(t_s, guard, "protection", f"{state}: {detail}")
        self.state, self.reason, self.t_stop = state, f"{guard}: {detail}", t_s
        self.stop_pitch0 = list(blade_pitch)
        self.stop_torque0 = self.last_torque_cmd
        self.feather_rate = self.safety_rate if state == "emergency_stop" else self.stop_rate
        if state == "emergency_stop":
            self._open_breaker(t_s, "emergency stop")
            self._apply_brake(t_s)

    def _open_breaker(self, t_s: float, why: str) -> None:
        if self.breaker_closed:
            self.breaker_closed = False
            self.timeline.record(t_s, "supervisor", "note", f"generator breaker open ({why})")

    def _apply_brake(self, t_s: float) -> None:
        if self.t_brake is None and self.brake_full > 0.0:
            self.t_brake = t_s
            self.timeline.record(t_s, "supervisor", "note", f"HSS brake applied ({self.brake_full:g} N·m)")

    def step(self, t_s: float, gen_speed_rad_s: float, rotor_speed_rad_s: float, blade_pitch_rad,
             converter_tripped: bool = False, lvrt_active: bool = False, safety_chain_open: bool = False) -> str:
        """Decide the state at sample ``t_s`` from the measurements; returns it."""
        tl = self.timeline
        self.rotor_speed_rad_s = rotor_speed_rad_s
        if self.last_pitch_cmd is None:
            self.last_pitch_cmd = list(blade_pitch_rad)
        w_max = max(gen_speed_rad_s, self.n * rotor_speed_rad_s)
        if safety_chain_open and self.state not in ("emergency_stop", "parked"):
            tl.record(t_s, "emergency_stop_chain", "detected", "safety chain open")
            self._enter(t_s, "emergency_stop", "emergency_stop_chain", "safety chain open", blade_pitch_rad)
        if self.state not in ("emergency_stop", "parked"):
            self._guard(t_s, self.overspeed, w_max > self.w_trip, "overspeed_guard", "emergency_stop",
                        f"generator speed {w_max * 30 / math.pi:.1f} rpm > {self.w_trip * 30 / math.pi:.1f} rpm",
                        blade_pitch_rad)
        if self.producing:
            self._production_checks(t_s, gen_speed_rad_s, rotor_speed_rad_s, blade_pitch_rad, converter_tripped)
        if self.producing:
            new = "ride_through" if lvrt_active else "production"
            if new != self.state:
                tl.record(t_s, "supervisor", "note", f"{self.state} -> {new}")
                self.state = new
        elif self.state != "parked" and abs(rotor_speed_rad_s) < self.w_park:
            tl.record(t_s, "supervisor", "note", f"parked ({self.state} since {self.t_stop:.2f} s)")
            self.state, self.t_parked = "parked", t_s
            self._open_breaker(t_s, "parked")
            self._apply_brake(t_s)
        if converter_tripped:
            self._open_breaker(t_s, "converter trip")
        return self.state

    def _guard(self, t_s: float, timer: _Delayed, condition: bool, guard: str, state: str, detail: str,
               blade_pitch) -> bool:
        """One delayed detection: ``detected`` at the crossing, the stop once the delay has elapsed (True)."""
        first, due = timer.update(t_s, condition)
        if first:
            self.timeline.record(t_s, guard, "detected", detail)
        if due:
            self._enter(t_s, state, guard, detail, blade_pitch)
        return due

    def _production_checks(self, t_s, w_g, w_r, blade_pitch, tripped) -> None:
        errs = [abs(th - c) for th, c in zip(blade_pitch, self.last_pitch_cmd)]
        worst = max(range(len(errs)), key=errs.__getitem__)
        if self._guard(t_s, self.pitch, errs[worst] > self.track_err, "pitch_guard", "normal_stop",
                       f"blade {worst + 1} {math.degrees(errs[worst]):.2f} deg from its command", blade_pitch):
            return
        dev = abs(w_g - self.n * w_r)
        if self._guard(t_s, self.sensor, dev > self.plaus, "speed_plausibility", "normal_stop",
                       f"generator vs rotor speed differ by {dev * 30 / math.pi:.1f} rpm", blade_pitch):
            return
        if tripped:
            self.timeline.record(t_s, "converter_trip_stop", "detected", "converter reports a trip")
            self._enter(t_s, "normal_stop", "converter_trip_stop", "converter trip", blade_pitch)

    def output(self, t_s: float, controller_output):
        """The commands of this sample: the controller's while producing, the stop sequence's otherwise.

        ``controller_output`` (a :class:`~flightwind_ros.turbine.controller.ControllerOutput`, None when
        not producing) is passed through or replaced; the brake torque of the sample is
        :attr:`brake_torque_nm` and the generator breaker :attr:`breaker_closed`.
        """
        if self.producing:
            out = controller_output
            cmd = out.actuator_command()
            self.last_pitch_cmd = list(cmd) if not isinstance(cmd, (int, float)) else [cmd] * len(self.last_pitch_cmd)
            self.last_torque_cmd = out.torque_command_nm
            return out
        dt = t_s - self.t_stop
        pitch = [min(p0 + self.feather_rate * dt, self.feather) if p0 < self.feather else p0
                 for p0 in self.stop_pitch0]
        torque = 0.0
        if self.breaker_closed:
            if self.t_ramp is None and self.n * self.rotor_speed_rad_s < self.w_disconnect:
                self.t_ramp = t_s
            ramp = 0.0 if self.t_ramp is None else t_s - self.t_ramp
            torque = max(self.stop_torque0 - self.torque_rate * ramp, 0.0)
            if torque <= 0.0:
                self._open_breaker(t_s, "torque ramped down")
                self._apply_brake(t_s)
        if self.t_brake is not None:
            frac = 1.0 if self.brake_deploy <= 0 else min((t_s - self.t_brake) / self.brake_deploy, 1.0)
            self.brake_torque_nm = self.brake_full * frac
        self.last_pitch_cmd = pitch
        self.last_torque_cmd = torque
        return ControllerOutput(torque, sum(pitch) / len(pitch), gen_speed_filtered_rad_s=0.0, region=0.0,
                                blade_pitch_commands_rad=pitch)


#: the guard that must answer each kind (its configured delay: the supervisor value named second)
GUARD_OF_KIND = {"pitch_stuck": ("pitch_guard", "pitch_fault_delay_s"),
                 "pitch_runaway": ("pitch_guard", "pitch_fault_delay_s"),
                 "pitch_slow": ("pitch_guard", "pitch_fault_delay_s"),
                 "gen_speed_sensor_loss": ("speed_plausibility", "speed_sensor_delay_s"),
                 "gen_speed_sensor_bias": ("speed_plausibility", "speed_sensor_delay_s"),
                 "overspeed": ("overspeed_guard", "overspeed_delay_s"),
                 "emergency_stop": ("emergency_stop_chain", None),
                 "converter_trip": ("converter_trip_stop", None)}


def _first(timeline: FaultTimeline, name: str, stage: str, after_s: float):
    for ev in sorted(timeline.events, key=lambda e: e.t_s):
        if ev.fault == name and ev.stage == stage and ev.t_s >= after_s - TIME_TOL_S:
            return ev
    return None


def protection_rows(schedule, timeline: FaultTimeline, supervisor: Supervisor, t_s, gen_speed_rad_s) -> list[dict]:
    """The supervisor's rows of the report's protection table (:func:`~flightwind_ros.core.faults.protection_row`).

    Per declared fault with a guard (:data:`GUARD_OF_KIND`): the guard acts within its configured delay of
    the threshold crossing (its ``detected`` event), to one controller step; a fault injected while the
    turbine was stopped for another reason before this guard acted needs no action of its own. Once per run
    with a stop ("rotor landed"): the rotor is parked within ``stop_time_limit_s`` of the stop decision and
    the generator speed stayed below ``max_speed_factor`` x rated from the causing fault on (not judged when
    the run ends sooner). Without faults: no stop at all (normal operation trips nothing).
    ``t_s``/``gen_speed_rad_s``: the recorded series.
    """
    import numpy as np

    from flightwind_ros.core.faults import protection_row

    v, dt = supervisor.values, supervisor.dt_s
    stops = sorted((e for e in timeline.events if e.stage == "protection" and e.fault in GUARDS),
                   key=lambda e: e.t_s)
    rows = []
    if not schedule:
        first = stops[0] if stops else None
        rows.append(protection_row("normal operation", "supervisor", 0.0, first.t_s if first else None, None,
                                   "no protective stop without a fault", must_act=False))
        if first is not None:
            rows[-1]["detail"] = first.detail
        return rows
    cause = None
    for f in schedule:
        if f.kind not in GUARD_OF_KIND:
            continue
        guard, delay_key = GUARD_OF_KIND[f.kind]
        delay = v[delay_key] if delay_key else 0.0
        det = _first(timeline, guard, "detected", f.start_s)
        act = _first(timeline, guard, "protection", det.t_s if det else f.start_s)
        other = next((e for e in stops if e.fault != guard), None)
        if act is None and other is not None:   # the turbine stopped for another reason before this guard acted
            rows.append(protection_row(f.label, guard, f.start_s, other.t_s, None,
                                       f"none of its own: the turbine was stopped by {other.fault} ({other.detail})",
                                       det.t_s if det else None))
            continue
        if det is None:
            rows.append(protection_row(f.label, guard, f.start_s, None, None,
                                       f"{guard} acts within {delay:g} s of its threshold crossing (never "
                                       "crossed)"))
            continue
        limit = (det.t_s - f.start_s) + delay + dt
        rows.append(protection_row(f.label, guard, f.start_s, act.t_s if act else None, limit,
                                   f"{guard} acts within {delay:g} s (+ one {dt:g} s step) of its threshold "
                                   f"crossing at {det.t_s:.3f} s", det.t_s))
        if act is not None and stops and act.t_s == stops[0].t_s and cause is None:
            cause = f
    t_end = float(t_s[-1]) if len(t_s) else 0.0
    if stops and supervisor.t_parked is None and t_end - stops[0].t_s < v["stop_time_limit_s"]:
        pass     # the run ended before the landing could be judged (faults_section's supervisor.landing says so)
    elif stops:
        cause = cause or schedule.faults[0]
        t = np.asarray(t_s)
        w = np.asarray(gen_speed_rad_s)
        sel = t >= cause.start_s - TIME_TOL_S
        peak = float(np.max(w[sel])) if np.any(sel) else math.nan
        w_lim = v["max_speed_factor"] * supervisor.w_rated
        t_stop, t_park = stops[0].t_s, supervisor.t_parked
        row = protection_row(cause.label, "rotor landed", cause.start_s, t_park, None,
                             f"rotor below {v['park_rotor_rpm']:g} rpm within {v['stop_time_limit_s']:g} s of the "
                             f"stop decision and generator speed below {v['max_speed_factor']:g} x rated "
                             f"({w_lim * 30 / math.pi:.1f} rpm)", t_stop)
        stop_to_park = None if t_park is None else t_park - t_stop
        row.update(limit_s=v["stop_time_limit_s"], stop_to_park_s=stop_to_park, peak_gen_speed_rpm=peak * 30 / math.pi,
                   gen_speed_limit_rpm=w_lim * 30 / math.pi,
                   passed=bool(stop_to_park is not None and stop_to_park <= v["stop_time_limit_s"] + TIME_TOL_S
                               and peak < w_lim))
        rows.append(row)
    return rows
