"""Faults in the ROS graph: every node that applies faults gets its system's schedule, the plan gets a
fault_injector, and a fault scenario gives the same results under the batch runner (``flightwind sim``) and
as a lockstep graph (``flightwind run --lockstep``): the same states to round-off and the same timeline (the
same events at the same times). The bag's report shows the fault timeline.

Default: a quadrotor motor loss at hover (``quad_hover.yaml`` with a ``faults:`` override), the turbine's
emergency stop (``turbine_fault_emergency_stop.yaml``, moved to 1 s) and the seed's stator short circuit on
the averaged DFIG (``turbine_lvrt.yaml``), a few simulated seconds each. Slow: every shipped
``quad_fault_*`` / ``turbine_fault_*`` scenario at its full length, a fault injected on demand into a running
lockstep graph (the injector's ``inject`` parameter through the set-parameters service), and a GPS outage
with the in-suite PX4 peer in the loop.
"""
import json
import os
import random
import threading

import numpy as np
import pytest
import yaml

from flightwind_ros.bag.reader import messages_by_topic
from flightwind_ros.core.params import read_yaml
from flightwind_ros.core.paths import config_path
from flightwind_ros.graph.runner import run_graph
from flightwind_ros.graph.scenario import deep_merge, load_graph_scenario, node_class
from flightwind_ros.nodes.fault_hooks import FAULTS_PARAM, read_fault_events, system_part

QUAD_NODES = ("bag_recorder", "trajectory", "wind_field", "quad_plant", "quad_sensors", "quad_controller")
TURBINE_NODES = ("bag_recorder", "wind_field", "turbine_plant", "turbine_controller", "grid_interface")
QUAD_DURATION_S = 3.0
TURBINE_DURATION_S = 4.0
MOTOR_LOSS = [{"kind": "motor_loss", "start_s": 1.0, "rotor": 0, "thrust_factor": 0.7, "torque_factor": 0.7}]
E_STOP = [{"kind": "emergency_stop", "start_s": 1.0}]


def _graph_file(tmp_path, name, system, scenario, overrides, nodes):
    g = tmp_path / f"{name}.yaml"
    g.write_text(yaml.safe_dump({"graph": {"name": name}, system: {"scenario": scenario, "overrides": overrides},
                                 "nodes": {k: {} for k in nodes}}))
    return g


def _stamp(m):
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


def _bag_timeline(bag):
    """(t_s, fault, stage) of every /faults/events entry but the injector's notes, in time order."""
    msgs = messages_by_topic(bag, ["/faults/events"])["/faults/events"]
    return sorted((round(e.t_s, 9), e.fault, e.stage) for _, m in msgs for e in read_fault_events(m)
                  if e.stage != "note")


def _batch_timeline(section):
    return sorted((round(e["t_s"], 9), e["fault"], e["stage"]) for e in section["timeline"] if e["stage"] != "note")


def test_plan_gives_each_fault_node_its_schedule(tmp_path):
    g = _graph_file(tmp_path, "q", "quad", "quad_hover.yaml", {"faults": MOTOR_LOSS}, QUAD_NODES)
    plan = load_graph_scenario(g, QUAD_DURATION_S)
    inj = plan.node("fault_injector")
    doc = json.loads(inj.params["faults"])
    assert list(doc) == ["quad"] and doc["quad"]["faults"][0]["kind"] == "motor_loss"
    holders = [n for n in plan.nodes if n.ours and FAULTS_PARAM.name in node_class(n.executable).full_schema()]
    assert {n.name for n in holders} >= {"quad_plant", "fault_injector"}
    for n in holders:
        if n.name != "fault_injector":   # a quad node holds the quad schedule itself
            assert n.params["faults"] == system_part(inj.params["faults"], "quad"), n.name
    recorded = {t.split(":")[0] for t in plan.record_topics}
    assert {"/faults/schedule", "/faults/state", "/faults/events"} <= recorded
    # no fault declared: no injector (list one in the file to inject into such a run)
    plain = load_graph_scenario(_graph_file(tmp_path, "p", "quad", "quad_hover.yaml", {}, QUAD_NODES), 1.0)
    assert "fault_injector" not in [n.name for n in plain.nodes]
    assert all(n.params.get("faults") in (None, "", '{"faults":[],"system":"quad"}') for n in plain.nodes)


def quad_pair(tmp_path, scenario, overrides, duration_s):
    """One core quadrotor scenario as a lockstep graph and through the batch runner: (graph result, batch
    result, max |position difference| m, max |motor command difference|)."""
    from flightwind_ros.quad.scenario import scenario_from_dict
    from flightwind_ros.quad.sim import QuadSim

    g = _graph_file(tmp_path, "quad_fault", "quad", scenario, overrides, QUAD_NODES)
    plan = load_graph_scenario(g, duration_s)
    res = run_graph(plan, tmp_path / "run", lockstep=True, echo_logs=False)
    assert res.ok, res.reason
    quad = plan.systems["quad"]
    sim = QuadSim(scenario_from_dict(quad["document"], quad["scenario_file"])).run(duration_s)
    batch = sim.data
    msgs = messages_by_topic(res.bag, ["/quad/odometry", "/quad/motor_command"])
    tb = np.round(batch["t_s"], 9)
    odo = {round(_stamp(m), 9): m.pose.pose.position for _, m in msgs["/quad/odometry"]}
    cmd = {round(_stamp(m), 9): list(m.effort) for _, m in msgs["/quad/motor_command"]}
    rows = [i for i, t in enumerate(tb) if t in odo]
    assert len(rows) >= 20 * duration_s
    dx = max(max(abs(odo[tb[i]].x - batch["x_m"][i]), abs(odo[tb[i]].y - batch["y_m"][i]),
                 abs(odo[tb[i]].z - batch["z_m"][i])) for i in rows)
    ub = np.column_stack([batch[f"u{i}"] for i in range(1, 5)])
    du = max(np.abs(np.array(cmd[tb[i]]) - ub[i]).max() for i in range(len(tb)) if tb[i] in cmd)
    print(f"{scenario}, graph vs batch: max |dx| = {dx:.3g} m, max |du| = {du:.3g}")
    return res, sim, dx, du


def test_quad_motor_loss_lockstep_equals_batch(tmp_path):
    res, sim, dx, du = quad_pair(tmp_path, "quad_hover.yaml", {"faults": MOTOR_LOSS}, QUAD_DURATION_S)
    assert dx <= 1e-12 and du <= 1e-12   # the same floats: every message conversion is mirrored by the batch runner
    # the fault acted: the attitude loop asks the weakened rotor for more than the others after 1 s
    tb = sim.data["t_s"]
    ub = np.column_stack([sim.data[f"u{i}"] for i in range(1, 5)])[tb > 1.5]
    assert np.mean(ub[:, 0]) > np.mean(ub[:, 1:]) + 0.02
    # the same timeline: the same events at the same times
    assert _bag_timeline(res.bag) == _batch_timeline(sim.metrics["faults"])
    assert (1.0, "motor_loss#0", "injected") in _bag_timeline(res.bag)


def turbine_pair(tmp_path, scenario, overrides, duration_s):
    """One core turbine scenario as a lockstep graph and through the batch runner: (graph result, batch
    result, {signal: max |difference|}) over rotor speed, each blade's pitch and, with the DFIG model, the
    rotor current, DC-link voltage and grid power."""
    from flightwind_ros.turbine.scenario import load_scenario
    from flightwind_ros.turbine.sim import run_scenario

    src = str(config_path("scenarios", scenario))
    g = _graph_file(tmp_path, "turbine_fault", "turbine", src, overrides, TURBINE_NODES)
    res = run_graph(load_graph_scenario(g, duration_s), tmp_path / "run", lockstep=True, echo_logs=False)
    assert res.ok, res.reason
    doc = deep_merge(read_yaml(src), overrides)
    doc["scenario"]["turbine_file"] = str(config_path("turbines", "nrel5mw", "turbine.yaml"))
    (tmp_path / "batch.yaml").write_text(yaml.safe_dump(doc))
    batch = run_scenario(load_scenario(tmp_path / "batch.yaml"), duration_s)
    series = batch["_series"]
    m = messages_by_topic(res.bag, ["/turbine/shaft", "/turbine/blade_pitch", "/grid/measurements"])
    n = len(series["rotor_speed_rad_s"])
    assert len(m["/turbine/shaft"]) == n
    diff = {"rotor_speed_rad_s": np.abs(np.array([x.velocity[0] for _, x in m["/turbine/shaft"]])
                                        - series["rotor_speed_rad_s"]).max()}
    pitch = np.array([list(x.position) for _, x in m["/turbine/blade_pitch"]])[:n]
    for b in range(pitch.shape[1]):
        ref = series.get(f"pitch_blade_{b + 1}_rad", series["pitch_rad"])
        diff[f"pitch_blade_{b + 1}_rad"] = np.abs(pitch[:, b] - ref[:n]).max()
    if "i_rotor_pu" in series:
        grid = [dict(zip(x.name, x.position)) for _, x in m["/grid/measurements"]][:n]
        for key in ("i_rotor_pu", "v_dc_v", "p_grid_w"):
            diff[key] = np.abs(np.array([r[key] for r in grid]) - series[key][:n]).max()
    print(f"{scenario}, graph vs batch: " + ", ".join(f"max |d {k}| = {v:.3g}" for k, v in diff.items()))
    return res, batch, diff


#: agreement of graph and batch runner per turbine signal (same objects, same step order: round-off)
TURBINE_TOLERANCE = {"rotor_speed_rad_s": 1e-9, "i_rotor_pu": 1e-9, "v_dc_v": 1e-6, "p_grid_w": 1e-3}


def _assert_turbine_agrees(diff):
    for k, v in diff.items():
        assert v < TURBINE_TOLERANCE.get(k, 1e-9), (k, v)


@pytest.fixture(scope="module")
def turbine_fault_run(tmp_path_factory):
    return turbine_pair(tmp_path_factory.mktemp("turbine_fault"), "turbine_fault_emergency_stop.yaml",
                        {"faults": E_STOP}, TURBINE_DURATION_S)


def test_turbine_emergency_stop_lockstep_equals_batch(turbine_fault_run):
    res, batch, diff = turbine_fault_run
    _assert_turbine_agrees(diff)
    # the stop acted: the blades pitch towards feather after 1 s (8 deg/s safety rate), the rotor slows
    series = batch["_series"]
    t = np.round(series["t_s"], 9)
    assert series["pitch_rad"][t == 3.0][0] - series["pitch_rad"][t == 1.0][0] > np.radians(10.0)
    assert series["rotor_speed_rad_s"][-1] < series["rotor_speed_rad_s"][t == 1.0][0]
    assert _bag_timeline(res.bag) == _batch_timeline(batch["faults"])
    assert (1.0, "emergency_stop#0", "injected") in _bag_timeline(res.bag)


STATOR_SHORT = [{"kind": "stator_short_circuit", "start_s": 0.5, "duration_s": 0.1}]
GRID_DURATION_S = 1.5


def test_stator_short_circuit_lockstep_equals_batch(tmp_path):
    """The seed's case on the averaged DFIG (``turbine_lvrt.yaml``, its own dip switched off): the rotor
    current, DC-link voltage and grid power of the graph equal the batch runner's, and so do the events."""
    res, batch, diff = turbine_pair(tmp_path, "turbine_lvrt.yaml",
                                    {"faults": STATOR_SHORT, "grid": {"dip_enabled": False}}, GRID_DURATION_S)
    assert {"i_rotor_pu", "v_dc_v", "p_grid_w"} <= set(diff)
    _assert_turbine_agrees(diff)
    # the fault acted: the rotor current rises above its pre-fault value while the short lasts
    series = batch["_series"]
    t = np.round(series["t_s"], 9)
    pre, during = series["i_rotor_pu"][t < 0.5], series["i_rotor_pu"][(t >= 0.5) & (t < 0.6)]
    assert during.max() > 1.5 * pre.max()
    assert _bag_timeline(res.bag) == _batch_timeline(batch["faults"])
    assert (0.5, "stator_short_circuit#0", "injected") in _bag_timeline(res.bag)


def _fault_scenarios(prefix):
    return sorted(p.name for p in config_path("scenarios").glob(f"{prefix}_fault_*.yaml")
                  if "faults" in (read_yaml(p) or {}))


@pytest.mark.slow
@pytest.mark.parametrize("scenario", _fault_scenarios("quad"))
def test_every_quad_fault_scenario_lockstep_equals_batch(scenario, tmp_path):
    """Each shipped quadrotor fault scenario, at its full length."""
    res, sim, dx, du = quad_pair(tmp_path, scenario, {}, float(read_yaml(config_path("scenarios", scenario))
                                                               ["scenario"]["duration_s"]))
    assert dx <= 1e-12 and du <= 1e-12   # the same floats: every message conversion is mirrored by the batch runner
    assert _bag_timeline(res.bag) == _batch_timeline(sim.metrics["faults"])


@pytest.mark.slow
@pytest.mark.parametrize("scenario", _fault_scenarios("turbine"))
def test_every_turbine_fault_scenario_lockstep_equals_batch(scenario, tmp_path):
    """Each shipped turbine fault scenario, at its full length."""
    res, batch, diff = turbine_pair(tmp_path, scenario, {}, float(read_yaml(config_path("scenarios", scenario))
                                                                  ["scenario"]["duration_s"]))
    _assert_turbine_agrees(diff)
    assert _bag_timeline(res.bag) == _batch_timeline(batch["faults"])


def test_report_of_the_fault_bag(turbine_fault_run, tmp_path):
    from flightwind_ros.analysis import fault_report
    from flightwind_ros.analysis.analyze import analyze_bag

    res, batch, _ = turbine_fault_run
    out = analyze_bag(res.bag, tmp_path / "report", progress=False)
    html = (tmp_path / "report" / "report.html").read_text()
    assert "Faults and protection" in html and "emergency_stop#0" in html
    assert "figures/fault_timeline.png" in out["figures"]
    acts = {r["fault"]: r for r in out["faults"]["actions"]}
    ref = {r["fault"]: r for r in fault_report.action_rows(fault_report.view_from_section(batch["faults"]))}
    assert acts.keys() == ref.keys() and acts["emergency_stop#0"]["t_injected_s"] == 1.0
    for label, row in ref.items():
        for k, v in row.items():
            assert acts[label][k] == (pytest.approx(v, abs=1e-9) if isinstance(v, float) else v), (label, k)


@pytest.mark.slow
def test_inject_motor_loss_on_demand_into_a_lockstep_graph(tmp_path):
    """A ROS client sets ``inject`` on the running graph's fault_injector; the plant applies the fault from
    its next step, the bag has the request (note) and the plant's injected event, and the controller answers."""
    import rclpy
    from rcl_interfaces.srv import SetParameters
    from rclpy.executors import SingleThreadedExecutor

    domain = random.SystemRandom().randint(120, 200)
    g = tmp_path / "g.yaml"
    g.write_text(yaml.safe_dump({"graph": {"name": "inject"}, "quad": {"scenario": "quad_hover.yaml"},
                                 "nodes": {k: {} for k in QUAD_NODES + ("fault_injector",)}}))
    plan = load_graph_scenario(g, 5.0)
    out = {}
    runner = threading.Thread(target=lambda: out.update(res=run_graph(
        plan, tmp_path / "run", lockstep=True, echo_logs=False, env=dict(os.environ, ROS_DOMAIN_ID=str(domain)))))
    runner.start()
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    try:
        node = rclpy.create_node("fault_tool", context=ctx)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        cli = node.create_client(SetParameters, "/fault_injector/set_parameters")
        assert cli.wait_for_service(timeout_sec=120.0), "the graph's fault_injector never offered its service"
        entry = {"system": "quad", "kind": "motor_loss", "rotor": 2, "thrust_factor": 0.6, "torque_factor": 0.6}
        bad = _set(executor, cli, json.dumps({**entry, "thrust_factor": 1.5}))
        assert not bad.successful and "inject.thrust_factor" in bad.reason
        ok = _set(executor, cli, json.dumps(entry))
        assert ok.successful, ok.reason
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    runner.join(timeout=300)
    res = out["res"]
    assert res.ok, res.reason
    msgs = messages_by_topic(res.bag, ["/faults/events", "/faults/schedule", "/quad/motor_command"])
    events = [e for _, m in msgs["/faults/events"] for e in read_fault_events(m)]
    note = next(e for e in events if e.stage == "note")
    injected = next(e for e in events if e.stage == "injected")
    assert note.fault == injected.fault == "motor_loss#0" and note.source == "fault_injector"
    # the plant applies it over the physics sub-steps of its next tick, the first of which starts at the
    # request's instant (the state of that instant was already published)
    assert injected.source == "quad_plant" and -1e-9 <= injected.t_s - note.t_s <= 0.004 + 1e-9, (note, injected)
    last = json.loads(msgs["/faults/schedule"][-1][1].data)
    assert last["quad"]["faults"][0]["on_demand"] is True and len(msgs["/faults/schedule"]) == 2
    cmd = [(_stamp(m), list(m.effort)) for _, m in msgs["/quad/motor_command"]]
    later = np.array([u for t, u in cmd if t > injected.t_s + 0.5])
    assert later.size and later[:, 2].mean() > np.delete(later, 2, axis=1).mean() + 0.02


def _set(executor, cli, text):
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    fut = cli.call_async(SetParameters.Request(parameters=[Parameter(name="inject", value=ParameterValue(
        type=ParameterType.PARAMETER_STRING, string_value=text))]))
    executor.spin_until_future_complete(fut, timeout_sec=60.0)
    assert fut.done(), "no answer from the fault_injector"
    return fut.result().results[0]


GPS_OUTAGE = [{"kind": "gps_outage", "start_s": 8.0, "duration_s": 4.0}]
HIL_DURATION_S = 20.0


@pytest.mark.slow
def test_gps_outage_under_hil_with_the_px4_peer(tmp_path):
    """The autopilot in the loop (the in-suite PX4 SITL peer through the MAVLink bridge): a GPS outage in
    quad_plant stops the fixes and so the bridge's HIL_GPS stream for exactly the outage, the bridge keeps
    serving HIL_SENSOR and the peer keeps flying (it holds on HIL_STATE_QUATERNION), and the fault's events
    are in the bag."""
    from hil_echo import free_port
    from test_hil_peers import _run

    port = free_port()
    g = tmp_path / "hil.yaml"
    doc = read_yaml(config_path("scenarios", "hil_px4.yaml"))
    doc["quad"]["scenario"] = str(config_path("scenarios", doc["quad"]["scenario"]))
    doc["quad"]["overrides"]["vehicle"]["file"] = str(config_path("vehicles", "x500.yaml"))
    doc["quad"]["overrides"]["faults"] = GPS_OUTAGE
    g.write_text(yaml.safe_dump(doc))
    # the peer outlives the graph (it stops when the bridge closes the link at the end of the run)
    res, result = _run(g, tmp_path, HIL_DURATION_S, True, ("px4", port, HIL_DURATION_S + 5.0), f"tcp:127.0.0.1:{port}")
    msgs = messages_by_topic(res.bag, ["/quad/gps", "/faults/events", "/quad/odometry"])
    fixes = np.array([_stamp(m) for _, m in msgs["/quad/gps"]])
    start, end = GPS_OUTAGE[0]["start_s"], GPS_OUTAGE[0]["start_s"] + GPS_OUTAGE[0]["duration_s"]
    assert not np.any((fixes >= start - 1e-9) & (fixes < end - 1e-9)), "a fix was measured during the outage"
    assert np.any(fixes < start) and np.any(fixes > end)
    events = [(round(e.t_s, 9), e.fault, e.stage) for _, m in msgs["/faults/events"] for e in read_fault_events(m)]
    assert (start, "gps_outage#0", "injected") in events and (end, "gps_outage#0", "cleared") in events
    st = res.stats["mavlink_bridge"]["mavlink"]
    # one HIL_GPS per fix the bridge got: none during the outage; HIL_SENSOR every plant tick all along
    assert st["sent"]["HIL_GPS"] <= len(fixes) and st["sent"]["HIL_GPS"] >= len(fixes) - 2
    assert st["sent"]["HIL_SENSOR"] >= 250 * (HIL_DURATION_S - 1.0) and st["timeouts"] == 0
    assert result["counts"]["gps_received"] == st["sent"]["HIL_GPS"]
    # the peer flew through the outage: still airborne at the end (it arms after ~1 s and climbs to 2.5 m)
    z = np.array([m.pose.pose.position.z for _, m in msgs["/quad/odometry"]])
    assert z[-1] - z[0] > 1.5
