"""Turbine scenario files (``config/scenarios/turbine_*.yaml``) and the objects they describe.

A scenario is a YAML mapping with these sections (each validated by its own schema; unknown
*top-level* sections such as the graph engineer's ``nodes:`` are ignored, unknown keys inside a
known section are errors)::

    scenario:      name, kind (time | power_curve), duration_s, turbine_file, electrical
                   (ideal | averaged), aero_model (table | unsteady), record_every, initial perturbation
    wind:          model (steady | step | eog | kaimal | kaimal_field | csv) and its parameters
    power_curve:   winds_m_s, settle_s, average_s  (kind = power_curve only)
    grid:          voltage dip for the electrical model (retained voltage, start, duration, recovery)
    supervisor:    the supervisory controller's trip thresholds, delays and stop sequences
                   (:data:`~flightwind_ros.turbine.supervisor.SUPERVISOR_SCHEMA`)
    faults:        a list of faults, each {kind, start_s, duration_s, <its parameters>}, validated by
                   :data:`~flightwind_ros.turbine.faults.TURBINE_FAULTS` (``flightwind faults list``);
                   a fault must start before the end of the run

Paths are relative to the scenario file.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from flightwind_ros.core.faults import FaultSchedule
from flightwind_ros.core.params import ConfigError, Param, ParamSchema, fail, read_yaml
from flightwind_ros.turbine.supervisor import SUPERVISOR_SCHEMA

_P = Param

SCENARIO_SCHEMA = ParamSchema("turbine scenario", [
    _P("name", "turbine", "scenario name"),
    _P("kind", "time", "a time simulation or a steady power-curve sweep", choices=("time", "power_curve")),
    _P("duration_s", 60.0, "simulated time of a 'time' run", "s", 0.0, min_exclusive=True),
    _P("turbine_file", "../turbines/nrel5mw/turbine.yaml", "turbine mechanics/controller file"),
    _P("electrical", "ideal", "generator model: ideal torque-following or the averaged DFIG/converter/grid",
       choices=("ideal", "averaged")),
    _P("aero_model", "table", "quasi-steady BEM table or the unsteady (dynamic stall/inflow) model",
       choices=("table", "unsteady")),
    _P("record_every", 1, "record every n-th controller step", "-", 1),
    _P("initial_speed_factor", 1.0, "start at this factor x the steady rotor speed", "-", 0.1, 2.0),
    _P("initial_pitch_offset_deg", 0.0, "start at the steady pitch plus this offset (clipped at 0)", "deg", -30.0, 30.0),
    _P("pitch_gain_design", "", "override controller.pitch.gain_design ('' = the turbine file's)",
       choices=("", "nrel", "pole_placement", "ziegler_nichols")),
    _P("torque_mode", "", "override controller.torque.mode ('' = the turbine file's)",
       choices=("", "k_omega2", "mppt_table")),
    _P("controller_type", "", "override controller.type ('' = the turbine file's; rosco = NREL ROSCO's DISCON)",
       choices=("", "baseline", "rosco")),
    _P("rosco_schedule", "", "override controller.rosco.schedule ('' = the turbine file's; baseline = ROSCO flying "
       "the legacy NREL 5-MW baseline's operating schedule)", choices=("", "rosco", "baseline")),
])

WIND_SCHEMA = ParamSchema("turbine scenario wind", [
    _P("model", "steady", "wind model (kaimal = one hub point applied over the rotor; kaimal_field = IEC "
       "Kaimal + coherence box on a y-z grid sampled by every blade station)",
       choices=("steady", "step", "eog", "kaimal", "kaimal_field", "csv")),
    _P("speed_m_s", 11.4, "steady / mean hub-height wind (steady, eog, kaimal)", "m/s", 0.0),
    _P("initial_m_s", 8.0, "step: speed before the step", "m/s", 0.0),
    _P("final_m_s", 12.0, "step: speed after the step", "m/s", 0.0),
    _P("t_step_s", 10.0, "step: time of the step", "s", 0.0),
    _P("ramp_s", 0.0, "step: ramp duration (0 = step)", "s", 0.0),
    _P("t_start_s", 10.0, "eog: gust start time", "s", 0.0),
    _P("turbine_class", "I", "IEC turbine class (V_ref 50 / 42.5 / 37.5 m/s)", choices=("I", "II", "III")),
    _P("turbulence_class", "B", "IEC turbulence category (I_ref 0.18/0.16/0.14/0.12)", choices=("A+", "A", "B", "C")),
    _P("turbulence_intensity", -1.0, "kaimal(_field): explicit TI (-1 = from the IEC class)", "-", -1.0, 0.99),
    _P("seed", 1, "kaimal(_field): random seed", "-", 0),
    _P("dt_s", 0.05, "kaimal(_field): sample time of the synthesised series / box planes", "s", 0.0, 1.0,
       min_exclusive=True),
    _P("scale_to_sigma", True, "kaimal(_field): scale the record (box: its mean point variance) to sigma_1"),
    _P("grid_ny", 15, "kaimal_field: lateral grid points", "-", 2, 101),
    _P("grid_nz", 15, "kaimal_field: vertical grid points", "-", 2, 101),
    _P("grid_width_m", 130.0, "kaimal_field: lateral grid extent, centred on the hub", "m", 0.0, 1000.0,
       min_exclusive=True),
    _P("grid_height_m", 130.0, "kaimal_field: vertical grid extent, centred on the hub", "m", 0.0, 1000.0,
       min_exclusive=True),
    _P("coherence_decay", 12.0, "kaimal_field: IEC coherence decrement a in exp(-a sqrt((f r/V)^2 + "
       "(0.12 r/L_c)^2))", "-", 0.0, 100.0, min_exclusive=True),
    _P("field_sampling", "rotor", "kaimal_field: 'rotor' = every blade station samples the box as the rotor "
       "turns; 'hub' = the box's hub-point series over the whole rotor (the single-point picture, for "
       "comparison)", choices=("rotor", "hub")),
    _P("file", "", "csv: measured series 'time_s, wind_m_s' (relative to the scenario)"),
    _P("rotor_diameter_m", 126.0, "eog: rotor diameter D", "m", 0.0, min_exclusive=True),
    _P("hub_height_m", 90.0, "eog/kaimal(_field): hub height (sets the Kaimal and coherence scales)", "m", 0.0,
       min_exclusive=True),
])

POWER_CURVE_SCHEMA = ParamSchema("turbine scenario power_curve", [
    _P("winds_m_s", [3.0, 25.0], "wind speeds of the sweep", "m/s", 0.5, 40.0),
    _P("settle_s", 150.0, "settling time per wind speed", "s", 0.0),
    _P("average_s", 20.0, "averaging window at the end of each run", "s", 0.0, min_exclusive=True),
    _P("speed_factor", 0.95, "start each run at this factor x the equilibrium rotor speed", "-", 0.5, 1.5),
    _P("pitch_offset_deg", -2.0, "start each run at the equilibrium pitch + this offset", "deg", -20.0, 20.0),
])

GRID_SCHEMA = ParamSchema("turbine scenario grid", [
    _P("dip_enabled", False, "apply a voltage dip at the point of connection"),
    _P("dip_retained_pu", 0.2, "retained voltage during the dip", "pu", 0.0, 1.0),
    _P("dip_start_s", 5.0, "dip start", "s", 0.0),
    _P("dip_duration_s", 0.625, "dip duration", "s", 0.0, min_exclusive=True),
    _P("dip_recovery_s", 0.0, "linear recovery ramp back to 1 pu after the dip", "s", 0.0),
    _P("electrical_file", "", "electrical file override ('' = the turbine file's electrical_file)"),
])

KNOWN_SECTIONS = {"scenario": SCENARIO_SCHEMA, "wind": WIND_SCHEMA, "power_curve": POWER_CURVE_SCHEMA,
                  "grid": GRID_SCHEMA, "supervisor": SUPERVISOR_SCHEMA}


@dataclass
class TurbineScenario:
    """A validated scenario: one flat dict per section, and the file it came from."""

    scenario: dict
    wind: dict
    power_curve: dict
    grid: dict
    source: Path | None = None
    ignored_sections: list = field(default_factory=list)
    supervisor: dict = field(default_factory=SUPERVISOR_SCHEMA.defaults)
    #: the validated ``faults:`` list
    faults: FaultSchedule = field(default_factory=lambda: FaultSchedule((), "turbine"))

    def resolve(self, rel: str) -> Path:
        """A path from the file, relative to the scenario's folder (or to config/scenarios)."""
        from flightwind_ros.core.paths import config_path

        p = Path(rel)
        if p.is_absolute():
            return p
        base = self.source.parent if self.source else config_path("scenarios")
        return (base / p).resolve()

    @property
    def turbine_file(self) -> Path:
        return self.resolve(self.scenario["turbine_file"])

    @property
    def supervisor_enabled(self) -> bool:
        """Whether the supervisor runs in the loop (``supervisor.enabled``; auto = when faults are declared)."""
        e = self.supervisor["enabled"]
        return e == "on" or (e == "auto" and bool(self.faults))


def load_scenario(path: str | os.PathLike) -> TurbineScenario:
    """Read and validate a scenario file (or a name in config/scenarios); one :class:`ConfigError` per problem."""
    from flightwind_ros.core.paths import find_scenario

    path = find_scenario(path)
    return scenario_from_doc(read_yaml(path), path)


def scenario_from_doc(doc, path: str | os.PathLike) -> TurbineScenario:
    """Validate an already parsed scenario document that came from ``path`` (paths resolve against it)."""
    src = str(path)
    if not isinstance(doc, dict):
        raise ConfigError("<file>", src, "expected a mapping with sections scenario:, wind:, ...")
    if "scenario" not in doc:
        raise ConfigError("scenario", None, "missing section 'scenario:'", src)
    parts = {}
    for name, schema in KNOWN_SECTIONS.items():
        sec = doc.get(name) or {}
        if not isinstance(sec, dict):
            raise ConfigError(name, sec, "expected a mapping", src)
        try:
            parts[name] = schema.validate(sec)
        except ConfigError as err:
            raise ConfigError(f"{name}.{err.key}", err.value, err.allowed, src) from None
    faults = _faults(doc.get("faults"), parts["scenario"], src)
    sc = TurbineScenario(parts["scenario"], parts["wind"], parts["power_curve"], parts["grid"], Path(path),
                         sorted(k for k in doc if k not in KNOWN_SECTIONS and k != "faults"),
                         parts["supervisor"], faults)
    try:
        _cross_checks(sc)
    except ConfigError as err:
        raise err.with_source(src) from None
    return sc


def _faults(entries, scenario: dict, src: str) -> FaultSchedule:
    from flightwind_ros.turbine.faults import TURBINE_FAULTS

    if entries and scenario["kind"] != "time":
        raise ConfigError("faults", f"{len(entries)} fault(s)", "faults need scenario.kind: time", src)
    return TURBINE_FAULTS.parse(entries, src, scenario["duration_s"])


def check_faults_within(schedule: FaultSchedule, duration_s: float, source: str | None = None) -> None:
    """A run shortened below a fault's start (``--duration``) is refused: that fault would never act."""
    from flightwind_ros.core.faults import TIME_TOL_S

    for f in schedule:
        if f.start_s >= duration_s - TIME_TOL_S:
            raise ConfigError(f"faults[{f.index}].start_s", f.start_s,
                              f"must be before the end of the run ({duration_s!r} s)", source)


def _cross_checks(sc: TurbineScenario) -> None:
    w = sc.wind
    if w["model"] == "csv" and not w["file"]:
        fail("wind.file", w["file"], "wind model 'csv' needs a file")
    if w["model"] in ("eog", "kaimal", "kaimal_field") and w["speed_m_s"] <= 0:
        fail("wind.speed_m_s", w["speed_m_s"], f"wind model '{w['model']}' needs a mean speed > 0")
    if sc.scenario["kind"] == "power_curve" and len(sc.power_curve["winds_m_s"]) < 1:
        fail("power_curve.winds_m_s", sc.power_curve["winds_m_s"], "need at least one wind speed")
    if sc.grid["dip_enabled"] and sc.scenario["electrical"] != "averaged":
        fail("grid.dip_enabled", True, "a voltage dip needs scenario.electrical: averaged")
    if sc.scenario["electrical"] != "averaged":
        from flightwind_ros.turbine.faults import TURBINE_FAULTS

        for f in sc.faults:
            if TURBINE_FAULTS[f.kind].applies_in == "grid":
                fail(f"faults[{f.index}].kind", f.kind, "an electrical fault needs scenario.electrical: averaged")
    if w["model"] == "kaimal_field" and w["grid_height_m"] / 2 >= w["hub_height_m"]:
        fail("wind.grid_height_m", w["grid_height_m"], f"the grid must stay above ground: < 2 x hub height "
             f"({2 * w['hub_height_m']} m)")
    if (w["model"] == "kaimal_field" and w["field_sampling"] == "rotor"
            and sc.scenario["aero_model"] == "unsteady"):
        fail("wind.field_sampling", "rotor", "full-field sampling runs on the quasi-steady BEM "
             "(scenario.aero_model: table); use field_sampling: hub with the unsteady model")


def make_wind(sc: TurbineScenario, duration_s: float | None = None):
    """The wind model the scenario names."""
    from flightwind_ros.wind.deterministic import StepWind, SteadyWind
    from flightwind_ros.wind.iec_gust import ExtremeOperatingGust
    from flightwind_ros.wind.kaimal import KaimalTurbulence
    from flightwind_ros.wind.measured import MeasuredWind
    from flightwind_ros.wind.turbulence_box import TurbulenceBox

    w = sc.wind
    m = w["model"]
    if m == "steady":
        return SteadyWind(w["speed_m_s"])
    if m == "step":
        return StepWind(w["initial_m_s"], w["final_m_s"], w["t_step_s"], w["ramp_s"])
    if m == "eog":
        return ExtremeOperatingGust(w["speed_m_s"], w["t_start_s"], w["turbine_class"], w["turbulence_class"],
                                    w["rotor_diameter_m"], w["hub_height_m"])
    if m == "kaimal":
        dur = max(duration_s or sc.scenario["duration_s"], 10 * w["dt_s"])
        ti = w["turbulence_intensity"] if w["turbulence_intensity"] >= 0 else None
        return KaimalTurbulence(w["speed_m_s"], w["turbulence_class"], dur, w["dt_s"], w["seed"],
                                w["hub_height_m"], ti, w["scale_to_sigma"])
    if m == "kaimal_field":
        dur = max(duration_s or sc.scenario["duration_s"], 10 * w["dt_s"])
        ti = w["turbulence_intensity"] if w["turbulence_intensity"] >= 0 else None
        return TurbulenceBox(w["speed_m_s"], w["turbulence_class"], dur, w["dt_s"], w["seed"], w["hub_height_m"],
                             w["grid_ny"], w["grid_nz"], w["grid_width_m"], w["grid_height_m"], ti,
                             w["scale_to_sigma"], w["coherence_decay"])
    return MeasuredWind(sc.resolve(w["file"]))
