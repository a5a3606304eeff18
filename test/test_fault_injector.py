"""fault_injector node, in-process: the schedule is latched on /faults/schedule, a fault set through the
``inject`` parameter (set-parameters service) is validated by the catalogue (a bad one refused with the
schema's message), added with the next free index and taken by a node applying faults at its next step
boundary; /faults/state follows the simulated time; the combined-document helpers of fault_hooks.

The catalogue here is the test's own (one kind with one bounded parameter) so that the plumbing is tested
whatever the systems' catalogues hold; test_fault_graph.py runs the real ones through the real nodes.
"""
import json
import time

import pytest

from flightwind_ros.core.faults import FaultCatalogue, FaultKind, record_transitions
from flightwind_ros.core.params import ConfigError, Param, ParamSchema, write_ros_params
from flightwind_ros.nodes import fault_hooks
from flightwind_ros.nodes.fault_hooks import (FAULT_EVENTS_PUBLICATION, FAULTS_PARAM, NodeFaults, schedules_json,
                                              system_part)

PROBE = FaultCatalogue("quad", [FaultKind("probe_loss", "quad", "a probe fault", "plant",
                                          (Param("factor", 0.5, "remaining fraction", min=0.0, max=1.0),))])
DECLARED = PROBE.parse([{"kind": "probe_loss", "start_s": 0.0, "duration_s": 0.1, "factor": 0.3}])


@pytest.fixture
def probe_catalogue(monkeypatch):
    monkeypatch.setitem(fault_hooks.CATALOGUE_OVERRIDES, "quad", PROBE)
    return PROBE


def test_combined_document_round_trip(probe_catalogue):
    doc = schedules_json({"quad": DECLARED})
    assert json.loads(doc)["quad"]["faults"][0]["kind"] == "probe_loss"
    # a node reads its own system's part of the combined document, or a plain schedule as it is
    assert PROBE.from_json(system_part(doc, "quad")).to_json() == DECLARED.to_json()
    assert system_part(DECLARED.to_json(), "quad") == DECLARED.to_json()
    assert system_part(doc, "turbine") == "" and system_part("", "quad") == ""
    assert fault_hooks.fault_catalogue("quad") is PROBE


def test_injected_fault_validation(probe_catalogue):
    from flightwind_ros.nodes.fault_injector import injected_fault

    scheds = {"quad": DECLARED}
    system, f = injected_fault(scheds, '{"system": "quad", "kind": "probe_loss", "factor": 0.2}', 1.25)
    assert (system, f.index, f.start_s, f.on_demand, f["factor"]) == ("quad", 1, 1.25, True, 0.2)
    with pytest.raises(ConfigError, match=r"inject\.factor.*1\.5") as err:
        injected_fault(scheds, '{"system": "quad", "kind": "probe_loss", "factor": 1.5}', 0.0)
    assert "1.0" in str(err.value)                                   # the allowed range
    with pytest.raises(ConfigError, match=r"inject\.kind.*probe_loss"):
        injected_fault(scheds, '{"system": "quad", "kind": "nope"}', 0.0)
    with pytest.raises(ConfigError, match=r"inject\.start_s.*present simulated time"):
        injected_fault(scheds, '{"system": "quad", "kind": "probe_loss", "start_s": 0.5}', 1.0)
    with pytest.raises(ConfigError, match=r"inject\.system.*quad"):
        injected_fault(scheds, '{"system": "turbine", "kind": "probe_loss"}', 0.0)
    with pytest.raises(ConfigError, match="not valid JSON"):
        injected_fault(scheds, "{kind: probe_loss", 0.0)


def _probe_node_class():
    from flightwind_ros.nodes.node_base import FlightwindNode

    class ProbeNode(FlightwindNode):
        """Applies the probe fault at 100 Hz steps (what a plant does with its schedule)."""

        NODE_NAME = "probe"
        NAMESPACE = "/quad"
        SCHEMA = ParamSchema("probe", [FAULTS_PARAM])
        PUBLICATIONS = dict(FAULT_EVENTS_PUBLICATION)

        def setup(self):
            self.faults = NodeFaults(self, PROBE)
            self.k = 0
            self.t_prev = None
            self.gain_at = {}       # step time -> the thrust factor the step applied
            self.t0 = None

        def start(self):
            self.t0 = self.now_ns()
            self.rate_timer("step", 100.0, self.step)

        def step(self):
            self.faults.poll()
            self.k += 1
            t = self.k * 0.01
            f = self.faults.schedule.first_active(t, "probe_loss")
            self.gain_at[t] = f["factor"] if f else 1.0
            record_transitions(self.faults.schedule, self.faults.timeline, self.t_prev, t)
            self.t_prev = t
            self.faults.publish_new()
    return ProbeNode


def _spin_until(executor, cond, timeout_s=20.0):
    deadline = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < deadline, "condition not reached within the bound"
        executor.spin_once(timeout_sec=0.02)


def test_inject_on_demand_reaches_the_applying_node(probe_catalogue, tmp_path):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters
    from rclpy.executors import SingleThreadedExecutor
    from std_msgs.msg import String

    from flightwind_ros.nodes.fault_injector import FaultInjectorNode
    from flightwind_ros.nodes.node_base import LATCHED_QOS

    doc = schedules_json({"quad": DECLARED})
    inj_file, probe_file = tmp_path / "inj.yaml", tmp_path / "probe.yaml"
    write_ros_params(inj_file, {"faults": doc, "state_rate_hz": 20.0})
    write_ros_params(probe_file, {"faults": system_part(doc, "quad")})
    rclpy.init(args=[])
    try:
        inj = FaultInjectorNode(cli_args=["--ros-args", "--params-file", str(inj_file)])
        probe = _probe_node_class()(cli_args=["--ros-args", "--params-file", str(probe_file)])
        tool = rclpy.create_node("fault_tool")
        seen = {"schedule": [], "state": [], "events": []}
        tool.create_subscription(String, "/faults/schedule", lambda m: seen["schedule"].append(m.data), LATCHED_QOS)
        tool.create_subscription(DiagnosticArray, "/faults/state", lambda m: seen["state"].append(m), 50)
        tool.create_subscription(DiagnosticArray, "/faults/events",
                                 lambda m: seen["events"].extend(fault_hooks.read_fault_events(m)), 50)
        cli = tool.create_client(SetParameters, "/fault_injector/set_parameters")
        ex = SingleThreadedExecutor()
        for n in (inj, probe, tool):
            ex.add_node(n)
        _spin_until(ex, lambda: seen["schedule"] and cli.service_is_ready())
        assert json.loads(seen["schedule"][0]) == json.loads(doc)

        def set_inject(text):
            req = SetParameters.Request(parameters=[Parameter(name="inject", value=ParameterValue(
                type=ParameterType.PARAMETER_STRING, string_value=text))])
            fut = cli.call_async(req)
            _spin_until(ex, fut.done)
            return fut.result().results[0]

        bad = set_inject('{"system": "quad", "kind": "probe_loss", "factor": 2.0}')
        assert not bad.successful and "inject.factor" in bad.reason and "2.0" in bad.reason
        assert len(seen["schedule"]) == 1                       # a refused value changes nothing
        _spin_until(ex, lambda: probe.k >= 20)                  # the declared fault is over (0.1 s)
        ok = set_inject('{"system": "quad", "kind": "probe_loss", "factor": 0.25}')
        assert ok.successful, ok.reason
        _spin_until(ex, lambda: len(seen["schedule"]) == 2)
        new = PROBE.from_json(system_part(seen["schedule"][-1], "quad"))
        added = new.faults[-1]
        assert (added.label, added.on_demand, added["factor"]) == ("probe_loss#1", True, 0.25)
        assert added.start_s > 0.1
        _spin_until(ex, lambda: any(e.fault == "probe_loss#1" and e.stage == "injected" for e in seen["events"]))
        # the probe applied the injected fault from its first step at or after the requested start, not before
        steps = sorted(probe.gain_at)
        on = [t for t in steps if probe.gain_at[t] == 0.25]
        assert on and all(probe.gain_at[t] == 1.0 for t in steps if 0.1 + 1e-9 < t < on[0])
        # the declared fault acted over [0, 0.1) s only
        assert all(probe.gain_at[t] == 0.3 for t in steps if t < 0.1 - 1e-9)
        assert abs(steps[9] - 0.1) < 1e-12 and probe.gain_at[steps[9]] == 1.0   # over at its end time
        stages = [(e.fault, e.stage) for e in seen["events"]]
        assert ("probe_loss#0", "injected") in stages and ("probe_loss#0", "cleared") in stages
        assert ("probe_loss#1", "note") in stages                  # the injector's own record of the request
        # the state topic says the injected fault is active, with the stage the probe reported
        _spin_until(ex, lambda: any(st.name == "probe_loss#1" and st.message == "active"
                                    and {kv.key: kv.value for kv in st.values}["stage"] == "injected"
                                    for st in seen["state"][-1].status))
        last = {st.name: st for st in seen["state"][-1].status}
        assert last["probe_loss#0"].message == "cleared" and last["probe_loss#0"].level == b"\x00"
        for n in (inj, probe, tool):
            n.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_state_message_phases(probe_catalogue):
    from builtin_interfaces.msg import Time

    from flightwind_ros.nodes.fault_injector import state_msg

    sched = PROBE.parse([{"kind": "probe_loss", "start_s": 1.0, "duration_s": 2.0}])
    phase = [state_msg({"quad": sched}, t, {}, Time()).status[0].message for t in (0.5, 1.0, 2.999, 3.0)]
    assert phase == ["pending", "active", "active", "cleared"]
    vals = {kv.key: kv.value for kv in state_msg({"quad": sched}, 0.0, {"probe_loss#0": "detected"}, Time()).status[0].values}
    assert float(vals["end_s"]) == 3.0 and vals["kind"] == "probe_loss" and vals["stage"] == "detected"


def test_injection_before_the_start_applies_at_zero(probe_catalogue, tmp_path):
    """A request answered while the graph is still starting (lockstep: during discovery) is kept and applied
    when the run starts, from t = 0, so the schedule and the note go out when every reader listens."""
    import rclpy
    from rclpy.parameter import Parameter

    from flightwind_ros.nodes.fault_injector import FaultInjectorNode

    f = tmp_path / "inj.yaml"
    write_ros_params(f, {"faults": schedules_json({"quad": DECLARED})})
    rclpy.init(args=[])
    try:
        node = FaultInjectorNode(cli_args=["--ros-args", "--params-file", str(f)], autostart=False)
        res = node.set_parameters([Parameter("inject", value='{"system": "quad", "kind": "probe_loss"}')])[0]
        assert res.successful, res.reason
        assert len(node.schedules["quad"]) == 1 and node.pub_counts["/faults/schedule"] == 0
        node._begin()
        added = node.schedules["quad"].faults[-1]
        assert (added.label, added.start_s, added.on_demand) == ("probe_loss#1", 0.0, True)
        assert node.pub_counts["/faults/schedule"] == 1 and node.pub_counts["/faults/events"] == 1
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
