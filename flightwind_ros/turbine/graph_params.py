"""The turbine's graph parameters: the turbine core's parameters, one ROS parameter each, per node.

The turbine core configures itself from a chain of files: the scenario (wind, dip, initial
perturbation) names the turbine file (drivetrain, tower, pitch actuator, controller), which
names the rotor file (blade table, polars) and the electrical file (DFIG, converter, grid,
LVRT). The graph resolves that chain once (:func:`resolve_chain`) and writes into each turbine
node's parameter file the individual parameters of the core schemas that node uses, exactly as
the quadrotor nodes get ``vehicle.*`` / ``controller.*``:

==================== ================================================================= ==========================
node                 core schemas (ROS parameter names)                                 own parameters
==================== ================================================================= ==========================
turbine_plant        ``rotor.*`` (:data:`~flightwind_ros.turbine.bem.ROTOR_SCHEMA`);    ``aero_model``,
                     ``drivetrain.*``, ``tower.*``, ``pitch_actuator.*``,                ``initial.*``, ``rotor_dir``,
                     ``controller.*`` (:data:`MECHANICS_SCHEMA`: the turbine file's      ``status_rate_hz``
                     schema without its two file links)
turbine_controller   the same ``rotor.*`` and turbine parameters                        ``initial.*``, ``rotor_dir``,
                                                                                        ``status_rate_hz``
grid_interface       ``dfig.*``, ``rsc.*``, ``gsc.*``, ``dc_link.*``, ``chopper.*``,     ``model``, ``step_s``,
                     ``crowbar.*``, ``grid.*``, ``lvrt.*``, ``control.*``, ``sim.*``     ``generator_efficiency``,
                     (:data:`~flightwind_ros.turbine.grid_interface.GRID_INTERFACE_SCHEMA`) ``initial.gen_*``
wind_field           ``turbine.wind.*`` (the turbine scenario's ``WIND_SCHEMA``)         ``turbine.duration_s`` ...
==================== ================================================================= ==========================

turbine_controller also gets the scenario's ``supervisor:`` section as ``supervisor.*``
(:func:`supervisor_schema`); the ``faults`` parameter of both turbine nodes is written by the graph loader
from :attr:`Resolved.faults`.

Paths (``rotor.blade_file``, ``rotor.airfoil_files``, ``turbine.wind.file``) stay strings; the
resolver writes them absolute. The scenario's dip section becomes ``grid.dip.*`` as in the batch
runner. Each node builds the core's own objects from its parameters (:func:`rotor_model`,
:func:`mechanical_simulation`, :func:`generator`) and initialises them the way
:meth:`~flightwind_ros.turbine.sim.TurbineSimulation.initialise` does, at the steady operating
point of ``initial.wind_m_s`` (the wind model's mean); the grid interface, which has no rotor
model, gets that point's generator speed and torque as ``initial.gen_speed_rad_s`` /
``initial.gen_torque_nm``. So the graph starts where the batch runner starts, to the last bit
(floats are written with ``repr`` precision).

Pure (no rclpy, no graph code): the nodes build their core objects with its builders and the
graph scenario loader (``graph/scenario.py``) resolves with its resolvers, as the quadrotor's
parameters come from ``quad/``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from flightwind_ros.core.params import ConfigError, Param, ParamSchema, merge_schemas, read_ros_params, subtree

#: deep-merged into the turbine's core scenario by the graph loader (none: the core rates are the graph's)
GRAPH_OVERRIDES: dict = {}

#: the turbine file's links to the other files: meaningless on a node that is given those files' parameters
FILE_LINKS = ("rotor_file", "electrical_file")


def _mechanics_schema() -> ParamSchema:
    from flightwind_ros.turbine.turbine_params import TURBINE_SCHEMA

    return ParamSchema("turbine mechanics and controller",
                       [p for p in TURBINE_SCHEMA.params if p.name not in FILE_LINKS],
                       TURBINE_SCHEMA.checks)


def _prefixed(name: str, prefix: str, schema: ParamSchema) -> ParamSchema:
    return merge_schemas(name, {prefix: schema})


MECHANICS_SCHEMA = _mechanics_schema()

INITIAL_SCHEMA = ParamSchema("initial state", [
    Param("initial.wind_m_s", 11.4, "wind speed whose steady operating point the run starts from (the graph "
          "resolver writes the wind model's mean, as the batch runner uses)", "m/s", min=0.5, max=40.0),
    Param("initial.speed_factor", 1.0, "start at this factor x the steady rotor speed", "-", min=0.1, max=2.0),
    Param("initial.pitch_offset_deg", 0.0, "start at the steady pitch plus this offset (clipped at 0)", "deg",
          min=-30.0, max=30.0),
])

ROTOR_DIR_SCHEMA = ParamSchema("rotor files", [
    Param("rotor_dir", "", "folder that relative rotor.blade_file / rotor.airfoil_files are resolved against "
          "('' = the shipped config/turbines/nrel5mw; the graph resolver writes absolute paths)"),
])


def rotor_schema() -> ParamSchema:
    """``rotor.*``: the BEM rotor schema, prefixed."""
    from flightwind_ros.turbine.bem import ROTOR_SCHEMA

    return _prefixed("rotor", "rotor", ROTOR_SCHEMA)


def turbine_wind_schema() -> ParamSchema:
    """``turbine.wind.*``: the turbine scenario's wind schema, prefixed, plus the record span."""
    from flightwind_ros.turbine.scenario import WIND_SCHEMA

    span = ParamSchema("turbine wind span", [
        Param("turbine.duration_s", 60.0, "span of the synthesised wind record (Kaimal: periodic beyond it)", "s",
              min=0.0, min_exclusive=True, max=1e6)])
    return merge_schemas("turbine wind", [span, _prefixed("turbine wind", "turbine.wind", WIND_SCHEMA)])


# ----------------------------------------------------------------------------- node-side builders
_ROTORS: dict = {}
_TABLES: dict = {}


def _rotor_inputs(p: dict) -> tuple[dict, Path, str]:
    from flightwind_ros.core.paths import config_path

    values = subtree(p, "rotor")
    base = Path(p.get("rotor_dir") or config_path("turbines", "nrel5mw"))
    key = repr((str(base), sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in values.items())))
    return values, base / "rotor.yaml", key


def rotor_model(p: dict):
    """(BladeElementMomentum, its AeroTable) from a node's ``rotor.*`` and ``rotor_dir`` (cached per process).

    The lockstep container composes plant and controller in one process: they share one rotor.
    """
    from flightwind_ros.turbine.bem import BladeElementMomentum

    values, rotor_file, key = _rotor_inputs(p)
    if key not in _ROTORS:
        table = aero_table(p)   # builds the rotor too when the on-disk cache does not hold the table
        if key not in _ROTORS:
            _ROTORS[key] = (BladeElementMomentum.from_params(values, base=rotor_file), table)
    return _ROTORS[key]


def aero_table(p: dict):
    """The rotor's quasi-steady AeroTable, from the on-disk cache (``turbine/aero_table_cache.py``) when it holds
    it: then no rotor model is built (a node in table mode needs none)."""
    from flightwind_ros.turbine.aero_table_cache import cached_aero_table
    from flightwind_ros.turbine.bem import BladeElementMomentum

    values, rotor_file, key = _rotor_inputs(p)
    if key not in _TABLES:
        def build():
            rotor = BladeElementMomentum.from_params(values, base=rotor_file)
            _ROTORS[key] = (rotor, rotor.aero_table())
            return _ROTORS[key][1]
        _TABLES[key] = cached_aero_table(values, rotor_file, build)
    return _TABLES[key]


def turbine_params(p: dict):
    """The core's TurbineParams from a node's mechanics/controller parameters."""
    from flightwind_ros.turbine.turbine_params import TurbineParams

    return TurbineParams({q.name: p[q.name] for q in MECHANICS_SCHEMA.params}, None)


def mechanical_simulation(p: dict, controller: bool = False, unsteady: bool = False):
    """The core TurbineSimulation (drivetrain, tower, pitch actuators, controller), initialised.

    ``controller=True`` builds the controller as the batch runner does (gain design, MPPT table), else a
    plain one whose reset commands (the steady pitch and torque) are all the plant uses;
    ``unsteady=True`` the unsteady rotor model. Initialised exactly as
    :meth:`TurbineSimulation.initialise` at ``initial.wind_m_s``.
    """
    from flightwind_ros.turbine.sim import TurbineSimulation, build_controller
    from flightwind_ros.wind.deterministic import SteadyWind

    params = turbine_params(p)
    # the unsteady model needs the rotor itself; the quasi-steady one only its table (radius and density in it)
    rotor, table = rotor_model(p) if unsteady else (None, aero_table(p))
    if controller:
        ctrl = build_controller(params, table, table.radius_m)[0]
    else:   # only its reset commands (steady pitch and torque) are used: skip the MPPT table / gain design
        from flightwind_ros.turbine.controller import TurbineController
        from flightwind_ros.turbine.turbine_params import TurbineParams

        ctrl = TurbineController.from_params(TurbineParams({**params.values, "controller.torque.mode": "k_omega2"}))
    unst = None
    if unsteady:
        from flightwind_ros.turbine.unsteady import UnsteadyRotorAero

        unst = UnsteadyRotorAero(rotor)
    sim = TurbineSimulation(params, table, SteadyWind(p["initial.wind_m_s"]), controller=ctrl, unsteady=unst,
                            rotor_radius_m=table.radius_m, air_density=table.rho)
    sim.initialise(speed_factor=p["initial.speed_factor"], pitch_offset_rad=math.radians(p["initial.pitch_offset_deg"]))
    return sim


GENERATOR_SCHEMA = ParamSchema("generator", [
    Param("model", "averaged", "generator model: ideal torque-following, or the averaged DFIG + converter + grid "
          "(dfig.*, rsc.*, ... below; unused when ideal)", choices=("ideal", "averaged")),
    Param("generator_efficiency", 0.944, "ideal model: P_elec = efficiency x torque x speed "
          "(the turbine file's drivetrain.generator_efficiency)", "-", min=0.5, max=1.0),
    Param("step_s", 0.01, "electrical step per generator command: the turbine controller's controller.dt_s", "s",
          min=1e-4, max=1.0),
    Param("initial.gen_speed_rad_s", 122.9096, "generator speed of the initial steady operating point "
          "(HSS; default: the NREL 5-MW rated point)", "rad/s", min=0.0, max=1000.0),
    Param("initial.gen_torque_nm", 43093.55, "generator torque of the initial steady operating point "
          "(HSS; default: the NREL 5-MW rated torque)", "N·m", min=-1e7, max=1e7),
])


def generator(p: dict):
    """The batch runner's generator object (IdealGenerator or GridGenerator over GridInterface), reset."""
    from flightwind_ros.turbine.sim import GridGenerator, IdealGenerator

    if p["model"] == "ideal":
        gen = IdealGenerator(p["generator_efficiency"])
    else:
        from flightwind_ros.turbine.grid_interface import GRID_INTERFACE_SCHEMA, GridInterface

        gen = GridGenerator(GridInterface({q.name: p[q.name] for q in GRID_INTERFACE_SCHEMA.params}))
    gen.reset(p["initial.gen_speed_rad_s"], p["initial.gen_torque_nm"])
    return gen


def make_turbine_wind(p: dict):
    """wind_field's hub wind: t -> (u, 0, 0) from ``turbine.wind.*`` (the core's own wind factory)."""
    from flightwind_ros.turbine.scenario import (GRID_SCHEMA, POWER_CURVE_SCHEMA, SCENARIO_SCHEMA, TurbineScenario,
                                                  make_wind)

    sc = TurbineScenario(SCENARIO_SCHEMA.defaults(), subtree(p, "turbine.wind"), POWER_CURVE_SCHEMA.defaults(),
                         GRID_SCHEMA.defaults(), None)
    if sc.wind["model"] == "csv" and not sc.wind["file"]:
        raise ConfigError("turbine.wind.file", "", "wind model 'csv' needs a file")
    model = make_wind(sc, p["turbine.duration_s"])

    def hub(t: float):
        return (model.speed(t), 0.0, 0.0)
    return hub


# ----------------------------------------------------------------------------- resolution (graph loader side)
@dataclass
class Resolved:
    """The turbine file chain of one graph scenario, validated by the core schemas."""

    scenario: object            # TurbineScenario
    params: object              # TurbineParams
    rotor: dict                 # ROTOR_SCHEMA values, paths absolute
    electrical: dict | None     # GRID_INTERFACE_SCHEMA values (averaged model), dip applied
    wind: dict                  # WIND_SCHEMA values, file absolute
    wind_mean_m_s: float
    duration_s: float

    @property
    def faults(self):
        """The scenario's validated ``faults:`` list (a FaultSchedule)."""
        return self.scenario.faults

    @property
    def supervisor(self) -> dict:
        """The scenario's ``supervisor:`` section (SUPERVISOR_SCHEMA values)."""
        return self.scenario.supervisor


def _scenario(doc: dict, src: str | None):
    from flightwind_ros.turbine import scenario as ts

    sc = ts.scenario_from_doc(doc or {}, src)
    if sc.scenario["kind"] != "time":
        raise ConfigError("scenario.kind", sc.scenario["kind"], "the graph runs time simulations ('time')", src)
    return sc


def _overrides(sc) -> dict:
    s = sc.scenario
    ov = {}
    if s["pitch_gain_design"]:
        ov["controller.pitch.gain_design"] = s["pitch_gain_design"]
    if s["torque_mode"]:
        ov["controller.torque.mode"] = s["torque_mode"]
    if s.get("controller_type"):
        ov["controller.type"] = s["controller_type"]
    if s.get("rosco_schedule"):
        ov["controller.rosco.schedule"] = s["rosco_schedule"]
    return ov


def duration_s(doc: dict) -> float:
    """Simulated span (s) of a turbine core scenario document."""
    return float((doc.get("scenario") or {}).get("duration_s", 60.0))


def resolve_chain(doc: dict, source: str | None, run_duration_s: float | None = None) -> Resolved:
    """Resolve the turbine chain the batch runner would load for the core scenario document ``doc``
    (read from ``source``); the wind record spans ``run_duration_s`` (default: the scenario's)."""
    from flightwind_ros.core.paths import config_path, resolve
    from flightwind_ros.turbine.bem import ROTOR_SCHEMA
    from flightwind_ros.turbine.scenario import make_wind
    from flightwind_ros.turbine.turbine_params import load_turbine_params

    sc = _scenario(doc, source)
    params = load_turbine_params(sc.turbine_file, _overrides(sc))
    rpath = params.linked_file("rotor_file")
    if not rpath.exists():          # as BladeElementMomentum.from_config(None): the shipped rotor
        rpath = config_path("turbines", "nrel5mw", "rotor.yaml")
    rotor = ROTOR_SCHEMA.validate(read_ros_params(rpath), source=str(rpath))
    rotor["blade_file"] = str(resolve(rotor["blade_file"], rpath))
    rotor["airfoil_files"] = [str(resolve(f, rpath)) for f in rotor["airfoil_files"]]
    electrical = None
    if sc.scenario["electrical"] != "ideal":
        from flightwind_ros.turbine.grid_interface import DEFAULT_CONFIG, GRID_INTERFACE_SCHEMA

        g = sc.grid
        efile = sc.resolve(g["electrical_file"]) if g["electrical_file"] else params.linked_file("electrical_file")
        if not efile.exists():
            efile = config_path(*DEFAULT_CONFIG)
        values = read_ros_params(efile)
        if g["dip_enabled"]:
            values.update({"grid.dip.enabled": True, "grid.dip.start_s": g["dip_start_s"],
                           "grid.dip.residual_pu": g["dip_retained_pu"], "grid.dip.duration_s": g["dip_duration_s"],
                           "grid.dip.recovery_s": g["dip_recovery_s"]})
        electrical = GRID_INTERFACE_SCHEMA.validate(values, source=str(efile))
    wind = dict(sc.wind)
    if wind["file"]:
        wind["file"] = str(sc.resolve(wind["file"]))
    dur = float(run_duration_s or sc.scenario["duration_s"])
    mean = float(make_wind(sc, dur).mean_speed())
    return Resolved(sc, params, rotor, electrical, wind, mean, dur)


def _mechanics(r: Resolved) -> dict:
    return {q.name: r.params[q.name] for q in MECHANICS_SCHEMA.params}


def _initial(r: Resolved) -> dict:
    s = r.scenario.scenario
    return {"initial.wind_m_s": r.wind_mean_m_s, "initial.speed_factor": s["initial_speed_factor"],
            "initial.pitch_offset_deg": s["initial_pitch_offset_deg"]}


def _rotor(r: Resolved) -> dict:
    return {f"rotor.{k}": v for k, v in r.rotor.items()}


def plant_params(r: Resolved) -> dict:
    """turbine_plant's parameters."""
    return {"aero_model": r.scenario.scenario["aero_model"], **_initial(r), **_rotor(r), **_mechanics(r)}


def controller_params(r: Resolved) -> dict:
    """turbine_controller's parameters (with the supervisor's ``supervisor.*``)."""
    return {**_initial(r), **_rotor(r), **_mechanics(r), **{f"supervisor.{k}": v for k, v in r.supervisor.items()}}


def supervisor_schema() -> ParamSchema:
    """``supervisor.*``: the supervisory controller's schema, prefixed (turbine_controller)."""
    from flightwind_ros.turbine.supervisor import SUPERVISOR_SCHEMA

    return _prefixed("supervisor", "supervisor", SUPERVISOR_SCHEMA)


def grid_params(r: Resolved) -> dict:
    """The generator model's parameters plus the initial steady point's generator speed and torque.

    The point is the one :meth:`TurbineSimulation.initialise` computes (same function, same inputs).
    """
    from flightwind_ros.turbine.sim import steady_operating_point

    p = {**_rotor(r), "rotor_dir": ""}
    table = aero_table(p)
    op = steady_operating_point(table, r.params, r.wind_mean_m_s)
    n = r.params["drivetrain.gearbox_ratio"]
    w = op.omega_rotor_rad_s * r.scenario.scenario["initial_speed_factor"]
    out = {"model": r.scenario.scenario["electrical"],
           "generator_efficiency": r.params["drivetrain.generator_efficiency"],
           "step_s": r.params["controller.dt_s"], "initial.gen_speed_rad_s": n * w,
           "initial.gen_torque_nm": op.gen_torque_nm}
    if r.electrical is not None:
        out.update(r.electrical)
    return out


def wind_params(r: Resolved) -> dict:
    """wind_field's ``turbine.*`` parameters."""
    dt = float(r.params["controller.dt_s"])
    return {"turbine.enabled": True, "turbine.rate_hz": 1.0 / dt, "turbine.plant_dt_s": dt,
            "turbine.duration_s": r.duration_s, **{f"turbine.wind.{k}": v for k, v in r.wind.items()}}


def run_info(r: Resolved) -> dict:
    """What the analysis needs from the turbine (``systems.turbine.parameters`` of /flightwind/run_info).

    Swept radius R = R_tip cos(precone) (as the BEM model and the batch runner's CP), air density,
    rated rotor speed (the pitch loop's set point), and with the averaged model the grid code the
    LVRT judgement uses: ``lvrt.curve_time_s`` / ``lvrt.curve_voltage_pu`` / ``lvrt.response_time_s``.
    """
    rot = r.rotor
    n = r.params["drivetrain.gearbox_ratio"]
    out = {"rotor_radius_m": rot["tip_radius_m"] * math.cos(math.radians(rot["precone_deg"])),
           "tip_radius_m": rot["tip_radius_m"], "hub_radius_m": rot["hub_radius_m"],
           "precone_deg": rot["precone_deg"], "rho_kg_m3": rot["rho_kg_m3"],
           "rated_rotor_speed_rpm": r.params["controller.pitch.ref_gen_speed_rad_s"] / n * 30.0 / math.pi,
           "rated_power_elec_w": r.params["controller.torque.rated_power_mech_w"]
           * r.params["drivetrain.generator_efficiency"],
           "gearbox_ratio": n, "electrical": r.scenario.scenario["electrical"],
           "aero_model": r.scenario.scenario["aero_model"], "wind_model": r.wind["model"],
           "wind_mean_m_s": r.wind_mean_m_s}
    if r.electrical is not None:
        e = r.electrical
        out.update({k: e[k] for k in e if k.startswith(("lvrt.curve_", "lvrt.response_time_s", "grid.dip."))})
    return out
