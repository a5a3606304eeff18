"""The turbine's mechanical and control fault kinds, and how a step applies them.

Kinds (``applies_in`` names the model, and so the graph node, that applies each one):

- ``plant`` (:class:`~flightwind_ros.turbine.pitch_actuator.PitchActuator`, the generator torque reaching the
  drivetrain): ``pitch_stuck``, ``pitch_runaway``, ``pitch_slow`` on one blade; ``overspeed``, caused by a
  loss of generator load (the air-gap torque drops to ``torque_factor`` of what the generator delivers, as when
  a converter stops regulating without sending a trip: the rotor then runs up under the full aerodynamic
  torque until the supervisor's over-speed guard acts);
- ``controller`` (what the turbine controller measures, and its safety chain): ``gen_speed_sensor_loss``
  (frozen at the last good sample or read as zero), ``gen_speed_sensor_bias``, ``emergency_stop`` (the
  safety-chain button: the supervisor feathers at the safety rate, opens the generator breaker and applies
  the high-speed-shaft brake, :mod:`flightwind_ros.turbine.supervisor`).

:class:`PlantFaults` and :class:`SensorFaults` are what the batch runner and the two graph nodes call at each
step's time, so both switch a fault at the same step. Blades are numbered 1–3 as on the ``blade_pitch`` topic.
"""
from __future__ import annotations

import math

from flightwind_ros.core.faults import FaultKind, FaultSchedule, FaultTimeline, record_transitions
from flightwind_ros.core.params import Param

SYSTEM = "turbine"
_BLADE = Param("blade", 1, "faulted blade (1-3, as on /turbine/blade_pitch)", "-", min=1, max=3)
_PITCH_RESPONSE = ("supervisor: a blade further than supervisor.pitch_tracking_error_deg from its command for "
                   "supervisor.pitch_fault_delay_s is a pitch fault -> normal stop, the other blades feather")

#: kinds the plant applies (pitch actuators, generator torque into the drivetrain)
PLANT_KINDS = ("pitch_stuck", "pitch_runaway", "pitch_slow", "overspeed")
#: kinds the controller applies (its generator-speed measurement, the safety chain)
CONTROLLER_KINDS = ("gen_speed_sensor_loss", "gen_speed_sensor_bias", "emergency_stop")
PITCH_KINDS = ("pitch_stuck", "pitch_runaway", "pitch_slow")
SENSOR_KINDS = ("gen_speed_sensor_loss", "gen_speed_sensor_bias")

MECHANICAL_FAULT_KINDS: list[FaultKind] = [
    FaultKind("pitch_stuck", SYSTEM, "one blade's pitch drive seizes: the blade holds the angle it had at the "
              "onset whatever it is commanded", "plant", (_BLADE,), _PITCH_RESPONSE),
    FaultKind("pitch_runaway", SYSTEM, "one blade's drive runs away towards an end stop at a fixed rate, "
              "ignoring its command (a valve or drive fault)", "plant",
              (_BLADE,
               Param("direction", "fine", "which stop the blade runs to: fine (min pitch, more torque, "
                     "over-speed risk) or feather (max pitch)", choices=("fine", "feather")),
               Param("rate_deg_s", 4.0, "runaway rate", "deg/s", min=0.0, max=30.0, min_exclusive=True)),
              _PITCH_RESPONSE),
    FaultKind("pitch_slow", SYSTEM, "one blade's drive is slow (air in the hydraulics, a weak motor): its rate "
              "limit scaled by rate_factor, its servo bandwidth set by time_constant_s", "plant",
              (_BLADE,
               Param("rate_factor", 0.25, "fraction of pitch_actuator.rate_limit_deg_s left", "-",
                     min=0.0, max=1.0, min_exclusive=True),
               Param("time_constant_s", 0.5, "the degraded servo's time constant 1/omega_n (0 = bandwidth "
                     "unchanged)", "s", min=0.0, max=10.0)),
              _PITCH_RESPONSE),
    FaultKind("gen_speed_sensor_loss", SYSTEM, "the generator-speed signal is lost: the controller reads it "
              "frozen at the last good sample, or zero", "controller",
              (Param("mode", "zero", "what the controller reads: zero, or the last good sample (freeze)",
                     choices=("zero", "freeze")),),
              "supervisor: generator speed against the rotor-speed sensor x gearbox ratio beyond "
              "supervisor.speed_plausibility_fraction of rated for supervisor.speed_sensor_delay_s -> normal stop"),
    FaultKind("gen_speed_sensor_bias", SYSTEM, "the generator-speed signal reads bias_rpm off", "controller",
              (Param("bias_rpm", 100.0, "offset added to the measured generator speed", "rpm",
                     min=-1000.0, max=1000.0),),
              "supervisor: speed plausibility against the rotor-speed sensor -> normal stop"),
    FaultKind("overspeed", SYSTEM, "over-speed driven by a loss of generator load: the air-gap torque reaching "
              "the drivetrain drops to torque_factor of the generator's (a converter that stops regulating "
              "without a trip signal); the rotor runs up under the aerodynamic torque", "plant",
              (Param("torque_factor", 0.0, "fraction of the generator torque left (0 = load fully lost)", "-",
                     min=0.0, max=1.0),),
              "supervisor: generator or rotor speed above supervisor.overspeed_factor x rated for "
              "supervisor.overspeed_delay_s -> emergency stop (feather at the safety rate, breaker, brake)"),
    FaultKind("emergency_stop", SYSTEM, "the safety chain opens (emergency-stop button)", "controller", (),
              "supervisor: emergency stop at once: feather at supervisor.safety_pitch_rate_deg_s, generator "
              "breaker open, high-speed-shaft brake supervisor.brake_torque_nm over supervisor.brake_deploy_s"),
]


class PlantFaults:
    """The plant-side kinds at one step: per-blade actuator modes and the generator-load factor.

    Call :meth:`apply` at the start of each step with the step's time; it sets the actuator's blade faults
    (:meth:`PitchActuator.set_blade_fault`) and returns the factor on the generator torque.
    """

    def __init__(self, schedule: FaultSchedule, timeline: FaultTimeline, actuator):
        self.schedule = schedule
        self.timeline = timeline
        self.actuator = actuator
        self.t_prev: float | None = None
        self.active = bool(schedule.of_kind(*PLANT_KINDS))

    def apply(self, t_s: float) -> float:
        if not self.active:
            return 1.0
        record_transitions(self.schedule, self.timeline, self.t_prev, t_s, PLANT_KINDS)
        self.t_prev = t_s
        act = self.actuator
        modes: list = [None] * act.n_blades
        for f in self.schedule.active(t_s, *PITCH_KINDS):
            i = f["blade"] - 1
            if i >= act.n_blades or modes[i] is not None:
                continue      # a later fault on a blade already faulted at this step waits for the first
            if f.kind == "pitch_stuck":
                modes[i] = ("stuck",)
            elif f.kind == "pitch_runaway":
                sign = 1.0 if f["direction"] == "feather" else -1.0
                modes[i] = ("runaway", sign * math.radians(f["rate_deg_s"]))
            else:
                tau = f["time_constant_s"]
                modes[i] = ("slow", 1.0 / tau if tau > 0 else act.wn, f["rate_factor"] * act.rate_max)
        for i, m in enumerate(modes):
            act.set_blade_fault(i, m)
        factor = 1.0
        for f in self.schedule.active(t_s, "overspeed"):
            factor *= f["torque_factor"]
        return factor


class SensorFaults:
    """The controller-side kinds at one step: the measured generator speed, the emergency-stop request."""

    def __init__(self, schedule: FaultSchedule, timeline: FaultTimeline):
        self.schedule = schedule
        self.timeline = timeline
        self.t_prev: float | None = None
        self.last_good_rad_s: float | None = None
        self.active = bool(schedule.of_kind(*CONTROLLER_KINDS))
        self.has_converter_trip = bool(schedule.of_kind("converter_trip"))

    def record(self, t_s: float) -> None:
        """Injected/cleared entries of the controller-side kinds (once per step)."""
        if self.active:
            record_transitions(self.schedule, self.timeline, self.t_prev, t_s, CONTROLLER_KINDS)
            self.t_prev = t_s

    def gen_speed(self, t_s: float, true_rad_s: float) -> float:
        """What the generator-speed sensor reads at ``t_s`` (HSS, rad/s)."""
        if not self.active:
            return true_rad_s
        w = true_rad_s
        lost = self.schedule.first_active(t_s, "gen_speed_sensor_loss")
        if lost is not None:
            w = 0.0 if lost["mode"] == "zero" or self.last_good_rad_s is None else self.last_good_rad_s
        else:
            self.last_good_rad_s = true_rad_s
        for f in self.schedule.active(t_s, "gen_speed_sensor_bias"):
            w += f["bias_rpm"] * math.pi / 30.0
        return w

    def emergency_stop(self, t_s: float) -> bool:
        return self.active and self.schedule.first_active(t_s, "emergency_stop") is not None

    def converter_trip_signal(self, t_s: float) -> bool:
        """The converter's trip status word: set while an electrical ``converter_trip`` (gates blocked) is active
        (the grid model applies the blocking itself; this is the signal the turbine controller receives)."""
        return self.has_converter_trip and self.schedule.first_active(t_s, "converter_trip") is not None
