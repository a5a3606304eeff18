"""Turbine side of the graph: one resolved turbine scenario shared by the turbine nodes.

The turbine core configures itself from its scenario file (turbine mechanics/controller file,
rotor file, electrical file). The graph passes every turbine node the *resolved* scenario
document as one string parameter ``turbine.scenario_yaml`` (paths made absolute), and each
node builds the core's own initialised :class:`~flightwind_ros.turbine.sim.TurbineSimulation`
from it (:func:`build_simulation`), then uses only its part of it: the plant its rotor
aerodynamics, drivetrain, tower and pitch actuators; the controller its TurbineController; the
grid interface its generator model. So every node starts from the same steady operating point
the batch runner starts from.
"""
from __future__ import annotations

import os
import tempfile
from functools import lru_cache

import yaml

from flightwind_ros.core.params import ConfigError, Param, ParamSchema

GRAPH_OVERRIDES: dict = {}

TURBINE_NODE_SCHEMA = ParamSchema("turbine", [
    Param("turbine.scenario_yaml", "", "the resolved turbine scenario document (YAML text, absolute paths)"),
    Param("turbine.duration_s", 60.0, "span of synthesised wind records", "s", min=0.0, min_exclusive=True),
])


def _absolute(doc: dict, base: str) -> dict:
    from flightwind_ros.core.paths import resolve

    doc = {k: (dict(v) if isinstance(v, dict) else v) for k, v in doc.items()}
    sc = doc.setdefault("scenario", {})
    sc["turbine_file"] = str(resolve(sc.get("turbine_file", "../turbines/nrel5mw/turbine.yaml"), base))
    for sec, key in (("grid", "electrical_file"), ("wind", "file")):
        if doc.get(sec, {}).get(key):
            doc[sec][key] = str(resolve(doc[sec][key], base))
    return doc


def duration_s(ctx) -> float:
    return float((ctx.turbine_doc.get("scenario") or {}).get("duration_s", 60.0))


def _common(ctx, dur: float | None = None) -> dict:
    doc = _absolute(ctx.turbine_doc, ctx.turbine_path)
    text = yaml.safe_dump(doc, sort_keys=False)
    scenario_from_text(text)   # validate now (one ConfigError naming the key) rather than in every node
    return {"turbine.scenario_yaml": text, "turbine.duration_s": float(dur or duration_s(ctx))}


def wind_params(ctx) -> dict:
    sc = scenario_from_text(_common(ctx)["turbine.scenario_yaml"])
    p = load_params(_common(ctx)["turbine.scenario_yaml"])
    return {"turbine.enabled": True, "turbine.seed": int(sc.wind["seed"]), "turbine.rate_hz": 1.0 / p["controller.dt_s"],
            "turbine.plant_dt_s": float(p["controller.dt_s"]),
            "turbine.scenario_file": "", **{f"turbine_doc.{k}": v for k, v in _common(ctx).items()}}


def plant_params(ctx) -> dict:
    return _common(ctx)


def controller_params(ctx) -> dict:
    return _common(ctx)


def grid_params(ctx) -> dict:
    return _common(ctx)


@lru_cache(maxsize=4)
def scenario_from_text(text: str):
    """A TurbineScenario from YAML text (via a temporary file: the core loader reads files)."""
    from flightwind_ros.turbine.scenario import load_scenario

    if not text.strip():
        raise ConfigError("turbine.scenario_yaml", "", "empty: the node needs the resolved turbine scenario")
    fd, path = tempfile.mkstemp(suffix=".yaml", prefix="turbine_scenario_")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        sc = load_scenario(path)
    finally:
        os.unlink(path)
    sc.source = None
    if sc.scenario["kind"] != "time":
        raise ConfigError("scenario.kind", sc.scenario["kind"], "the graph runs time simulations ('time')")
    return sc


def _overrides(sc) -> dict:
    s = sc.scenario
    ov = {}
    if s["pitch_gain_design"]:
        ov["controller.pitch.gain_design"] = s["pitch_gain_design"]
    if s["torque_mode"]:
        ov["controller.torque.mode"] = s["torque_mode"]
    return ov


@lru_cache(maxsize=4)
def load_params(text: str):
    from flightwind_ros.turbine.turbine_params import load_turbine_params

    sc = scenario_from_text(text)
    return load_turbine_params(sc.turbine_file, _overrides(sc))


def build_simulation(text: str, duration_s: float):
    """The core's TurbineSimulation for this scenario, initialised at its steady operating point."""
    import math

    from flightwind_ros.turbine.scenario import make_wind
    from flightwind_ros.turbine.sim import GridGenerator, TurbineSimulation, build_controller, load_rotor

    sc = scenario_from_text(text)
    params = load_params(text)
    rotor, table = load_rotor(params)
    generator = None
    if sc.scenario["electrical"] != "ideal":
        from flightwind_ros.turbine.grid_interface import GridInterface

        g = sc.grid
        efile = sc.resolve(g["electrical_file"]) if g["electrical_file"] else params.linked_file("electrical_file")
        ov = {}
        if g["dip_enabled"]:
            ov = {"grid.dip.enabled": True, "grid.dip.start_s": g["dip_start_s"],
                  "grid.dip.residual_pu": g["dip_retained_pu"], "grid.dip.duration_s": g["dip_duration_s"],
                  "grid.dip.recovery_s": g["dip_recovery_s"]}
        generator = GridGenerator(GridInterface.from_config(efile if efile.exists() else None, ov))
    wind = make_wind(sc, duration_s)
    controller, _ = build_controller(params, table, rotor.radius_m)
    unsteady = None
    if sc.scenario["aero_model"] == "unsteady":
        from flightwind_ros.turbine.unsteady import UnsteadyRotorAero

        unsteady = UnsteadyRotorAero(rotor)
    sim = TurbineSimulation(params, table, wind, generator=generator, controller=controller, unsteady=unsteady,
                            rotor_radius_m=rotor.radius_m, air_density=rotor.rho)
    s = sc.scenario
    sim.initialise(speed_factor=s["initial_speed_factor"], pitch_offset_rad=math.radians(s["initial_pitch_offset_deg"]))
    return sim


def make_turbine_wind(p: dict):
    """wind_field's hub wind: t -> (u, 0, 0) from the resolved scenario's wind model."""
    from flightwind_ros.turbine.scenario import make_wind

    text = p["turbine_doc.turbine.scenario_yaml"]
    model = make_wind(scenario_from_text(text), p["turbine_doc.turbine.duration_s"])

    def hub(t: float):
        return (model.speed(t), 0.0, 0.0)
    return hub
