"""Graph scenario files: which nodes to start, with which parameters, for which core scenario.

A graph scenario references the core engineers' scenario files (their loaders stay the
authority on those) and names the nodes::

    graph:   {name: graph_quad, duration_s: 10.0, seed: 1}
    quad:                       # optional: the quadrotor system
      scenario: quad_figure8.yaml          # core scenario (relative to this file, else config/scenarios)
      overrides: {controller: {overrides: {attitude: {rate_hz: 250.0}}}}   # deep-merged into it
    turbine:                    # optional: the turbine system
      scenario: turbine_turbulent.yaml
      overrides: {...}
    nodes:                      # one entry per process; the key is the node name
      quad_plant: {}                                   # executable = key, parameters resolved
      quad_controller: {executable: mavlink_bridge, params_file: <ros__parameters file>}   # swapped
      bag_recorder: {params: {compression: lz4}}       # resolved parameters + overrides
    record: {topics: auto}      # auto = what the listed nodes publish; or a list of topic names

For a node whose executable is one of ours, the parameter file is *resolved* from the
core scenario (vehicle, controller, trajectory, wind, turbine files, seed) by
:data:`RESOLVERS`, then ``params`` are applied on top, validated against the node's
schema, and written (floats as floats) into the run folder; ``params_file`` replaces
the resolution entirely (the file is passed through as given).

Faults: every node whose schema has the ``faults`` parameter (``nodes/fault_hooks.py``) gets the core
scenario's ``faults:`` schedule of its system (a list can also be given in ``overrides``); when a system
declares any, the plan gets a ``fault_injector`` node (schedule and state topics, injection on demand),
unless the file lists one itself (list it to inject on demand into a run without declared faults).
"""
from __future__ import annotations

import copy
import importlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

from flightwind_ros.core.params import ConfigError, flatten, read_yaml, write_ros_params
from flightwind_ros.core.paths import config_path, resolve
from flightwind_ros.core.faults import FaultSchedule
from flightwind_ros.nodes.fault_hooks import FAULTS_PARAM, node_fault_system, schedules_json

OUR_NODES = {
    "trajectory": "TrajectoryNode", "quad_controller": "QuadControllerNode", "quad_plant": "QuadPlantNode",
    "quad_sensors": "QuadSensorsNode", "wind_field": "WindFieldNode", "turbine_plant": "TurbinePlantNode",
    "turbine_controller": "TurbineControllerNode", "grid_interface": "GridInterfaceNode",
    "bag_recorder": "BagRecorder", "mavlink_bridge": "MavlinkBridgeNode",
    "plc_bridge": "PlcBridgeNode", "fault_injector": "FaultInjectorNode",
}

#: Rates of the graph (msg_docs/README.md has the budget): the core scenario's rates are replaced by
#: these so that every timer period is an integer multiple of the plant tick.
QUAD_GRAPH_OVERRIDES = {
    "vehicle": {"overrides": {"imu": {"rate_hz": 250.0}}},
    "controller": {"overrides": {"attitude": {"rate_hz": 250.0}, "position": {"rate_hz": 125.0}}},
    "wind": {"rate_hz": 125.0},
}


def deep_merge(base: Mapping, over: Mapping) -> dict:
    """``over`` merged into a copy of ``base`` (mappings recursively, everything else replaced)."""
    out = copy.deepcopy(dict(base))
    for k, v in over.items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = deep_merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def node_class(executable: str):
    """The FlightwindNode subclass of one of our executables (None for foreign ones)."""
    cls_name = OUR_NODES.get(executable)
    if cls_name is None:
        return None
    mod = importlib.import_module(f"flightwind_ros.nodes.{executable}")
    return getattr(mod, cls_name)


@dataclass
class NodeSpec:
    """One process of the graph."""

    name: str
    executable: str
    params: dict                   # flat, validated (ours) or as given (foreign)
    params_file: str | None = None  # user file passed through
    namespace: str | None = None
    scheduling: dict | None = None  # real-time runs: {policy, priority, cpus} (graph/runner.py Scheduling)

    @property
    def ours(self) -> bool:
        return self.executable in OUR_NODES


@dataclass
class GraphPlan:
    """A resolved graph scenario."""

    path: str
    name: str
    duration_s: float
    seed: int
    nodes: list[NodeSpec]
    systems: dict = field(default_factory=dict)   # system -> resolved core scenario document
    record_topics: list[str] = field(default_factory=list)
    document: dict = field(default_factory=dict)

    def node(self, name: str) -> NodeSpec:
        for n in self.nodes:
            if n.name == name:
                return n
        raise KeyError(name)

    def write_param_files(self, folder: str | os.PathLike) -> dict[str, list[str]]:
        """Write one ros__parameters file per node (floats stay floats); return name -> files in order.

        A node with a user ``params_file`` gets that file first, then the runner's additions
        (stats file, start-up gate) in a second file: ROS applies them in order.
        """
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        out = {}
        for n in self.nodes:
            files = [n.params_file] if n.params_file else []
            if n.params:
                path = folder / f"{n.name}.yaml"
                write_ros_params(path, n.params, node="/**")
                files.append(str(path))
            out[n.name] = files
        return out

    def run_info(self) -> dict:
        """What /flightwind/run_info stores: the scenario document, every node's parameters, versions."""
        import platform
        import time as _time

        from flightwind_ros import __version__

        return {"scenario_file": self.path, "name": self.name, "duration_s": self.duration_s, "seed": self.seed,
                "scenario": self.document, "systems": self.systems,
                "nodes": {n.name: {"executable": n.executable, "params": n.params, "params_file": n.params_file}
                          for n in self.nodes},
                "versions": {"flightwind_ros": __version__, "python": platform.python_version()},
                "wall_start_time": _time.strftime("%Y-%m-%dT%H:%M:%S%z")}


# ----------------------------------------------------------------------------- resolution
class Context:
    """What the resolvers read: the loaded core scenarios and the graph section."""

    def __init__(self, path: str, graph: dict, quad_doc: dict | None, turbine_doc: dict | None,
                 quad_path: str | None, turbine_path: str | None):
        self.path, self.graph = path, graph
        self.quad_doc, self.turbine_doc = quad_doc, turbine_doc
        self.quad_path, self.turbine_path = quad_path, turbine_path
        self._quad = None
        self._turbine = None

    @property
    def seed(self) -> int:
        return int(self.graph.get("seed", 0))

    @property
    def quad(self):
        """The core quadrotor Scenario (validated by the core loader)."""
        if self._quad is None:
            if self.quad_doc is None:
                raise ConfigError("quad", None, "this graph scenario has no 'quad' section", self.path)
            from flightwind_ros.quad.scenario import scenario_from_dict

            self._quad = scenario_from_dict(self.quad_doc, self.quad_path)
        return self._quad

    def turbine(self):
        """The turbine file chain (``turbine.graph_params.Resolved``), resolved once, over the run's span."""
        if self._turbine is None:
            from flightwind_ros.turbine import graph_params

            self._turbine = graph_params.resolve_chain(self.turbine_doc, self.turbine_path,
                                                       getattr(self, "run_duration_s", None))
        return self._turbine

    def fault_schedules(self) -> dict:
        """System -> its :class:`~flightwind_ros.core.faults.FaultSchedule` (the core scenario's ``faults:``
        list, validated by the system's loader; empty when it declares none)."""
        out = {}
        if self.quad_doc is not None:
            out["quad"] = getattr(self.quad, "faults", None) or FaultSchedule((), "quad")
        if self.turbine_doc is not None:
            out["turbine"] = getattr(self.turbine(), "faults", None) or FaultSchedule((), "turbine")
        return out

    def node_faults(self, cls) -> str:
        """The ``faults`` parameter of a node of class ``cls``: its system's schedule JSON, or the combined
        ``{"quad": ..., "turbine": ...}`` document for a node of both systems (``fault_injector``)."""
        schedules = self.fault_schedules()
        system = node_fault_system(cls)
        if system is None:
            return schedules_json(schedules)
        return schedules[system].to_json() if system in schedules else ""

    def quad_vehicle(self) -> dict:
        from flightwind_ros.quad.vehicle import VEHICLE_SCHEMA

        sc = self.quad
        over = dict(sc.vehicle_overrides)
        if sc.vehicle["plant_dt_s"] > 0:
            over["plant.dt_s"] = sc.vehicle["plant_dt_s"]
        return VEHICLE_SCHEMA.load(sc.vehicle_path(), overrides=over)

    def quad_controller(self) -> dict:
        from flightwind_ros.quad.controller import load_controller_params

        sc = self.quad
        return load_controller_params(sc.controller_path(), sc.controller_overrides)


def _prefixed(prefix: str, flat: Mapping) -> dict:
    return {f"{prefix}.{k}": v for k, v in flat.items()}


def _quad_seed(ctx: Context) -> int:
    return int(ctx.quad.scenario["seed"])


def resolve_trajectory(ctx: Context) -> dict:
    veh = ctx.quad_vehicle()
    ctrl = ctx.quad_controller()
    return {"rate_hz": ctrl["position.rate_hz"], "plant_dt_s": veh["plant.dt_s"],
            **_prefixed("trajectory", ctx.quad.trajectory)}


def resolve_quad_plant(ctx: Context) -> dict:
    from flightwind_ros.quad.trajectory import build_trajectory, limits_from_params

    sc = ctx.quad
    veh = ctx.quad_vehicle()
    ctrl = ctx.quad_controller()
    traj, _ = build_trajectory(sc.trajectory, limits_from_params(sc.trajectory))
    r0 = traj.sample(0.0)
    p0 = [float(c) for c in r0.position_m]
    if sc.scenario["start_on_ground"]:
        p0[2] = 0.0
    att = ctrl["attitude.rate_hz"]
    out = {"seed": _quad_seed(ctx), "tick_rate_hz": att, "battery_rate_hz": ctrl["position.rate_hz"],
           "odometry_rate_hz": att if not sc.estimator["enabled"] else ctrl["position.rate_hz"],
           "initial.position_m": p0, "initial.yaw_rad": float(r0.yaw_rad),
           "initial.on_ground": bool(sc.scenario["start_on_ground"])}
    if abs(veh["imu.rate_hz"] - att) > 1e-9:
        raise ConfigError("vehicle.imu.rate_hz", veh["imu.rate_hz"],
                          f"the graph runs one attitude sample per IMU sample: must equal "
                          f"controller attitude.rate_hz = {att}", ctx.path)
    out.update(_prefixed("vehicle", veh))
    return out


def resolve_quad_sensors(ctx: Context) -> dict:
    return {"seed": _quad_seed(ctx), **_prefixed("vehicle", ctx.quad_vehicle()),
            **_prefixed("estimator", ctx.quad.estimator)}


def resolve_quad_controller(ctx: Context) -> dict:
    return {"state_source": "estimate" if ctx.quad.estimator["enabled"] else "odometry",
            **_prefixed("vehicle", ctx.quad_vehicle()), **_prefixed("controller", ctx.quad_controller())}


def resolve_wind_field(ctx: Context) -> dict:
    out: dict[str, Any] = {"seed": ctx.seed}
    if ctx.quad_doc is not None:
        out["quad.enabled"] = True
        out["seed"] = _quad_seed(ctx)
        out.update(_prefixed("quad", ctx.quad.wind))
    else:
        out["quad.enabled"] = False
    if ctx.turbine_doc is not None:
        from flightwind_ros.turbine import graph_params

        out.update(graph_params.wind_params(ctx.turbine()))
    else:
        out["turbine.enabled"] = False
    return out


def resolve_mavlink_bridge(ctx: Context) -> dict:
    """The vehicle (geometry for the motor map, GPS origin and accuracy, IMU rate = the bridge's step)."""
    return _prefixed("vehicle", ctx.quad_vehicle())


def resolve_plc_bridge(ctx: Context) -> dict:
    """The turbine's pitch stops, torque limit and pitch-rate limit (accepted demands, shutdown rate)."""
    from flightwind_ros.turbine.plc_link import bridge_params

    return bridge_params(ctx.turbine().params)


def resolve_bag_recorder(ctx: Context) -> dict:
    return {}


def _turbine(name: str) -> Callable[[Context], dict]:
    def f(ctx: Context) -> dict:
        from flightwind_ros.turbine import graph_params

        return getattr(graph_params, name)(ctx.turbine())
    return f


def check_quad_controller(params: dict, source: str) -> None:
    """The cascade's bandwidth rule (``quad.controller.check_bandwidth_rule``: python-control, about 1 CPU s),
    checked once here, in the runner's process, instead of in the node at every start (where it cost the
    whole graph's start-up a CPU second). A broken rule fails the run before any process starts, with the
    same message, naming the node's parameter; the node is told it was checked (``check_bandwidth: false``).
    """
    if not params.get("check_bandwidth", True):
        return
    from flightwind_ros.core.params import subtree
    from flightwind_ros.quad.controller import check_bandwidth_rule
    from flightwind_ros.quad.vehicle import Vehicle

    try:
        check_bandwidth_rule(subtree(params, "controller"), Vehicle.from_flat(subtree(params, "vehicle")))
    except ConfigError as err:
        raise ConfigError(f"controller.{err.key}", err.value, err.allowed, source) from None
    params["check_bandwidth"] = False


#: checks of a node's validated parameters that need more than its schema, run once while resolving
POST_CHECKS: dict[str, Callable[[dict, str], None]] = {"quad_controller": check_quad_controller}

RESOLVERS: dict[str, Callable[[Context], dict]] = {
    "trajectory": resolve_trajectory, "quad_plant": resolve_quad_plant, "quad_sensors": resolve_quad_sensors,
    "quad_controller": resolve_quad_controller, "wind_field": resolve_wind_field,
    "bag_recorder": resolve_bag_recorder, "mavlink_bridge": resolve_mavlink_bridge,
    "turbine_plant": _turbine("plant_params"), "turbine_controller": _turbine("controller_params"),
    "grid_interface": _turbine("grid_params"), "plc_bridge": resolve_plc_bridge,
}


def _load_system(section: Any, base: str, key: str, extra_overrides: Mapping | None) -> tuple[dict, str]:
    if not isinstance(section, Mapping) or "scenario" not in section:
        raise ConfigError(f"{key}.scenario", section, "expected {scenario: <core scenario file>, overrides: {...}}",
                          base)
    p = str(section["scenario"])
    path = resolve(p, base)
    if not path.exists():
        cand = config_path("scenarios", p)
        path = cand if cand.exists() else path
    doc = read_yaml(path) or {}
    if extra_overrides:
        doc = deep_merge(doc, extra_overrides)
    over = section.get("overrides") or {}
    if not isinstance(over, Mapping):
        raise ConfigError(f"{key}.overrides", over, "expected a mapping of scenario sections", base)
    return deep_merge(doc, over), str(path)


def load_graph_scenario(path: str | os.PathLike, duration_s: float | None = None) -> GraphPlan:
    """Read a graph scenario, resolve and validate every node's parameters."""
    p = str(path)
    if not os.path.exists(p):
        cand = config_path("scenarios", p if p.endswith(".yaml") else p + ".yaml")
        if cand.exists():
            p = str(cand)
    doc = read_yaml(p)
    if not isinstance(doc, Mapping) or "nodes" not in doc:
        raise ConfigError("nodes", None, "a graph scenario needs a 'nodes' section (name: {executable, params})", p)
    known = {"graph", "quad", "turbine", "nodes", "record"}
    for k in doc:
        if k not in known:
            raise ConfigError(k, doc[k], f"unknown section; expected one of {sorted(known)}", p)
    graph = dict(doc.get("graph") or {})
    for k in graph:
        if k not in ("name", "duration_s", "seed"):
            raise ConfigError(f"graph.{k}", graph[k], "graph takes name, duration_s, seed", p)
    quad_doc = quad_path = turbine_doc = turbine_path = None
    if doc.get("quad") is not None:
        quad_doc, quad_path = _load_system(doc["quad"], p, "quad", QUAD_GRAPH_OVERRIDES)
    if doc.get("turbine") is not None:
        from flightwind_ros.turbine import graph_params

        turbine_doc, turbine_path = _load_system(doc["turbine"], p, "turbine", graph_params.GRAPH_OVERRIDES)
    ctx = Context(p, graph, quad_doc, turbine_doc, quad_path, turbine_path)
    durations = []
    if quad_doc is not None:
        durations.append(ctx.quad.scenario["duration_s"])
    if turbine_doc is not None:
        from flightwind_ros.turbine import graph_params

        durations.append(graph_params.duration_s(turbine_doc))
    dur = float(duration_s if duration_s is not None else graph.get("duration_s", max(durations or [10.0])))
    if not dur > 0:
        raise ConfigError("duration_s", dur, "must be > 0", p)
    ctx.run_duration_s = dur   # turbine: the wind record spans the run, as `flightwind sim turbine --duration`
    nodes_doc = doc["nodes"]
    if not isinstance(nodes_doc, Mapping) or not nodes_doc:
        raise ConfigError("nodes", nodes_doc, "expected a mapping node name -> {executable, params, params_file}", p)
    if any(ctx.fault_schedules().values()) and not any(
            str((e or {}).get("executable", n)) == "fault_injector" for n, e in nodes_doc.items()):
        nodes_doc = {**nodes_doc, "fault_injector": {}}   # publishes the schedule and state, injects on demand
    nodes = []
    for name, ent in nodes_doc.items():
        ent = dict(ent or {})
        exe = str(ent.pop("executable", name))
        pfile = ent.pop("params_file", None)
        sched = ent.pop("scheduling", None)
        over = ent.pop("params", None) or {}
        if ent:
            raise ConfigError(f"nodes.{name}.{next(iter(ent))}", ent[next(iter(ent))],
                              "a node takes executable, params, params_file, scheduling", p)
        cls = node_class(exe)
        if pfile:
            pfile = str(resolve(pfile, p))
            params = flatten(over) if over else {}
        elif cls is None:
            params = flatten(over)
        else:
            resolver = RESOLVERS.get(exe)
            params = resolver(ctx) if resolver else {}
            if FAULTS_PARAM.name in cls.full_schema():   # every node that applies faults holds the schedule
                params[FAULTS_PARAM.name] = ctx.node_faults(cls)
            params.update(flatten(over))
            try:
                params = cls.full_schema().validate(params, source=f"{p} (node {name})")
            except ConfigError as err:
                raise err if err.source else err.with_source(p) from None
            if exe in POST_CHECKS:
                POST_CHECKS[exe](params, f"{p} (node {name})")
        if sched is not None:
            from flightwind_ros.graph.scheduling import Scheduling

            sched = Scheduling.from_dict(sched, f"nodes.{name}.scheduling", p).as_dict()
        nodes.append(NodeSpec(name, exe, params, pfile, cls.NAMESPACE if cls else None, sched))
    rec = doc.get("record") or {"topics": "auto"}
    topics = rec.get("topics", "auto")
    if topics == "auto":
        record = []
        for n in nodes:
            cls = node_class(n.executable)
            if cls is not None and n.executable != "bag_recorder":
                for t, (ty, kind) in cls.recorded_topics().items():
                    record.append(f"{t}:{ty}:{kind}")
    else:
        record = [str(t) for t in topics]
    systems = {}
    if quad_doc is not None:
        systems["quad"] = {"scenario_file": quad_path, "document": quad_doc}
    if turbine_doc is not None:
        from flightwind_ros.turbine import graph_params

        # rotor radius, air density, LVRT grid code: what the analysis reads from /flightwind/run_info
        systems["turbine"] = {"scenario_file": turbine_path, "document": turbine_doc,
                              "parameters": graph_params.run_info(ctx.turbine())}
    seed = int(graph.get("seed", ctx.quad.scenario["seed"] if quad_doc is not None else 0))
    return GraphPlan(p, str(graph.get("name", Path(p).stem)), dur, seed, nodes, systems, sorted(set(record)),
                     json.loads(json.dumps(doc, default=str)))
