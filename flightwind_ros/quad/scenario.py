"""Quadrotor scenario files: which vehicle, payload, reference, wind, controller and estimator to run.

A scenario is a YAML file with one section per concern; sections this module does
not know (e.g. ``nodes:`` used by ``flightwind run``) are ignored::

    scenario:   {name, duration_s, seed, log_rate_hz, stop_at_battery_reserve, disturbance_*, oscillation_highpass_hz}
    vehicle:    {file: ../vehicles/f450.yaml, plant_dt_s, overrides: {payload: {mass_kg: 1.8}}}
    trajectory: {preset: figure8, period_s: 8.0, retime: false, ...}   (trajectory.TRAJECTORY_SCHEMA)
    wind:       {model: none | constant | step | dryden, velocity_m_s, step_time_s, w20_m_s, ...}
    controller: {file: ../controllers/cascade.yaml, overrides: {attitude: {law: sliding_mode}}}
    estimator:  {enabled: true, ...}                                   (estimator.ESTIMATOR_SCHEMA)
    faults:     [{kind: motor_loss, start_s: 5.0, rotor: 0, thrust_factor: 0.7}, ...]   (faults.QUAD_FAULTS)

Paths are relative to the scenario file (else to ``config/``). Every section is
validated by its schema; a bad value raises one :class:`ConfigError` naming the file,
the key (``section.key``), the value and what is allowed.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Mapping

from flightwind_ros.core.faults import FaultSchedule
from flightwind_ros.core.params import ConfigError, Param, ParamSchema, fail, flatten, read_yaml
from flightwind_ros.core.paths import find_scenario, resolve

def _check_time_windows(v: dict) -> None:
    """The metric and disturbance windows must start inside the run (else no sample is ever judged)."""
    for key in ("metrics_start_s", "disturbance_time_s"):
        if v[key] >= v["duration_s"]:
            fail(key, v[key], f"must be before the end of the run, scenario.duration_s = {v['duration_s']!r} s")


SCENARIO_SCHEMA = ParamSchema("scenario", [
    Param("name", "quad", "scenario name (reports, output folder)"),
    Param("duration_s", 10.0, "simulated time", "s", min=0.0, min_exclusive=True, max=36000.0),
    Param("seed", 0, "seed of every random source (sensors, turbulence)", min=0),
    Param("log_rate_hz", 100.0, "rate of the recorded time series", "Hz", min=1.0, max=10000.0),
    Param("start_on_ground", False, "start resting on the ground instead of trimmed at the reference start"),
    Param("stop_at_battery_reserve", False, "end the run when the battery reaches battery.reserve_soc"),
    Param("metrics_start_s", 0.0, "ignore the first seconds for tracking metrics (initial transient)", "s",
          min=0.0),
    Param("disturbance_time_s", -1.0, "onset of the disturbance for the seed's pass criteria (< 0: none)", "s"),
    Param("pass_z_error_m", 0.3, "seed criterion: altitude error after the disturbance below this", "m",
          min=0.0),
    Param("pass_roll_oscillation_deg", 5.0, "seed criterion: roll oscillation below this", "deg", min=0.0),
    Param("oscillation_highpass_hz", 1.0,
          "corner of the zero-phase high-pass that separates attitude oscillation from commanded bank and steady "
          "lean (between the outer- and inner-loop bandwidths, see analysis.quad_metrics)", "Hz",
          min=0.01, max=100.0),
], checks=(_check_time_windows,))

VEHICLE_SECTION_SCHEMA = ParamSchema("vehicle", [
    Param("file", "vehicles/f450.yaml", "vehicle parameter file (ros__parameters)"),
    Param("plant_dt_s", 0.0, "plant step override (0 = the vehicle file's plant.dt_s)", "s", min=0.0, max=0.01),
])

WIND_SCHEMA = ParamSchema("wind", [
    Param("model", "none", "wind model", choices=("none", "constant", "step", "dryden")),
    Param("velocity_m_s", [0.0, 0.0, 0.0], "constant wind / wind after the step / Dryden mean (ENU)", "m/s",
          length=3),
    Param("before_m_s", [0.0, 0.0, 0.0], "wind before the step (ENU)", "m/s", length=3),
    Param("step_time_s", 2.0, "time of the wind step", "s", min=0.0),
    Param("rise_s", 0.0, "linear ramp of the step", "s", min=0.0),
    Param("w20_m_s", 7.7, "Dryden: wind speed at 20 ft setting the intensity (15 kt = light)", "m/s", min=0.0),
    Param("sample_dt_s", 0.01, "Dryden: gust sample time (held between samples)", "s", min=1e-4, max=1.0),
    Param("angular_span_m", 0.0, "Dryden: span b of the angular gusts p, q, r applied to the rotors' inflow "
          "(0 = none; F450 rotor tip to tip 0.65 m); batch runner only", "m", min=0.0, max=100.0),
    Param("rate_hz", 100.0, "rate at which the runner samples the wind model", "Hz", min=1.0, max=10000.0),
])


@dataclass
class Scenario:
    """A validated scenario (flat parameter dicts per section)."""

    path: str | None
    scenario: dict
    vehicle: dict
    vehicle_overrides: dict
    trajectory: dict
    wind: dict
    controller_file: str
    controller_overrides: dict
    estimator: dict
    extra: dict = field(default_factory=dict)
    #: the validated ``faults:`` list (:data:`flightwind_ros.quad.faults.QUAD_FAULTS`)
    faults: FaultSchedule = field(default_factory=lambda: FaultSchedule((), "quad"))

    @property
    def name(self) -> str:
        return self.scenario["name"]

    def vehicle_path(self) -> str:
        return str(resolve(self.vehicle["file"], self.path))

    def controller_path(self) -> str:
        return str(resolve(self.controller_file, self.path))


def _section(doc: Mapping, name: str, source: str | None) -> dict:
    sec = doc.get(name) or {}
    if not isinstance(sec, Mapping):
        raise ConfigError(name, sec, "expected a mapping", source)
    return dict(sec)


def _prefixed(schema: ParamSchema, values: Mapping, prefix: str, source: str | None) -> dict:
    try:
        return schema.validate(values)
    except ConfigError as err:
        raise ConfigError(f"{prefix}.{err.key}", err.value, err.allowed, source) from None


def scenario_from_dict(doc: Mapping, path: str | None = None) -> Scenario:
    """Validate a parsed scenario document."""
    from flightwind_ros.quad.estimator import ESTIMATOR_SCHEMA
    from flightwind_ros.quad.trajectory import TRAJECTORY_SCHEMA

    if not isinstance(doc, Mapping):
        raise ConfigError("<file>", path, "a scenario file must be a mapping of sections")
    src = path
    sc = _prefixed(SCENARIO_SCHEMA, _section(doc, "scenario", src), "scenario", src)
    veh = _section(doc, "vehicle", src)
    v_over = veh.pop("overrides", None) or {}
    if not isinstance(v_over, Mapping):
        raise ConfigError("vehicle.overrides", v_over, "expected a mapping of vehicle parameters", src)
    vehicle = _prefixed(VEHICLE_SECTION_SCHEMA, veh, "vehicle", src)
    traj = _prefixed(TRAJECTORY_SCHEMA, _section(doc, "trajectory", src), "trajectory", src)
    wind = _prefixed(WIND_SCHEMA, _section(doc, "wind", src), "wind", src)
    ctrl = _section(doc, "controller", src)
    c_file = ctrl.pop("file", "controllers/cascade.yaml")
    c_over = ctrl.pop("overrides", None) or {}
    if ctrl:
        raise ConfigError(f"controller.{next(iter(ctrl))}", ctrl[next(iter(ctrl))],
                          "the controller section takes only 'file' and 'overrides'", src)
    est = _prefixed(ESTIMATOR_SCHEMA, _section(doc, "estimator", src), "estimator", src)
    from flightwind_ros.quad.faults import QUAD_FAULTS

    faults = QUAD_FAULTS.parse(doc.get("faults"), src, sc["duration_s"])
    known = {"scenario", "vehicle", "trajectory", "wind", "controller", "estimator", "faults"}
    extra = {k: v for k, v in doc.items() if k not in known}
    return Scenario(path, sc, vehicle, flatten(v_over), traj, wind, str(c_file), flatten(c_over), est, extra,
                    faults)


def load_scenario(path: str | os.PathLike, overrides: Mapping[str, Any] | None = None) -> Scenario:
    """Read and validate a scenario file; ``overrides`` maps sections to values (nested)."""
    p = str(find_scenario(path))
    doc = read_yaml(p)
    if overrides:
        doc = dict(doc or {})
        for sec, vals in overrides.items():
            merged = dict(doc.get(sec) or {})
            merged.update(vals)
            doc[sec] = merged
    return scenario_from_dict(doc, p)
