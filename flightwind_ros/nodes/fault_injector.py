"""fault_injector: the run's fault schedule and state on topics, and faults injected on demand.

- ``/faults/schedule`` (std_msgs/String, latched): the schedule of every system as JSON
  ``{"quad": <schedule>, "turbine": <schedule>}`` (:func:`~flightwind_ros.nodes.fault_hooks.schedules_json`);
  the nodes that apply faults (:class:`~flightwind_ros.nodes.fault_hooks.NodeFaults`) take a new one at
  their next step boundary.
- ``/faults/state`` (diagnostic_msgs/DiagnosticArray, ``state_rate_hz``): one status per declared fault,
  ``name`` its label (``kind#i``), ``hardware_id`` its system, level 1 while it is active at the simulated
  time (0 otherwise), ``message`` ``pending | active | cleared``, values ``kind``, ``start_s``, ``end_s``
  (``inf`` = to the end), ``on_demand`` and ``stage`` (the last timeline stage seen on ``/faults/events``).
- ``/faults/events``: a ``note`` for each fault injected on demand (what the nodes then record about it
  arrives on the same topic from them).

Injection on demand: set the string parameter ``inject`` to a JSON mapping ``{"system": "quad" |
"turbine", "kind": ..., "start_s": ..., "duration_s": ..., <the kind's parameters>}`` with the
set-parameters service (``ros2 param set /fault_injector inject '{...}'``, docs/faults.md). It is
validated by the system's catalogue; a bad value is refused with the schema's message (parameter, value,
allowed range) and changes nothing. Without ``start_s`` the fault starts at the present simulated time, so
every node applies it from its next step (a request answered before the run started: from t = 0); a
``start_s`` in the past is refused. The fault gets the next
free index of its system (label ``kind#i``) and the schedule is republished at once.

Times are scenario time: simulated time since the node started (lockstep: the clock from 0).
"""
from __future__ import annotations

import json
import math
import sys
from typing import Mapping

from flightwind_ros.core.faults import TIME_TOL_S, FaultSchedule, FaultTimeline
from flightwind_ros.core.params import ConfigError, Param, ParamSchema

from .fault_hooks import (EVENTS_TOPIC, FAULT_EVENTS_PUBLICATION, FAULTS_PARAM, SCHEDULE_TOPIC, fault_catalogue,
                          fault_events_msg, read_fault_events, schedules_json)
from .node_base import SENSOR_QUEUE_QOS, FlightwindNode, run_node

STATE_TOPIC = "/faults/state"

SCHEMA = ParamSchema("fault_injector", [
    FAULTS_PARAM,
    Param("state_rate_hz", 2.0, "rate of /faults/state", "Hz", min=0.1, max=100.0),
    Param("inject", "", "a fault to inject now or later: JSON {system, kind, start_s (omitted: now), duration_s, "
          "<its parameters>}; a live change adds it to the schedule ('' = none)"),
])


def parse_schedules(text: str) -> dict[str, FaultSchedule]:
    """System -> schedule of the combined document (each system's entries validated by its catalogue)."""
    if not text:
        return {}
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise ConfigError("faults", text[:80], f"not valid JSON ({err.msg})") from None
    if not isinstance(doc, Mapping):
        raise ConfigError("faults", text[:80], 'expected {"quad": <schedule>, "turbine": <schedule>}')
    out = {}
    for system, part in doc.items():
        cat = fault_catalogue(system)
        try:
            out[system] = cat.from_json(part if isinstance(part, str) else json.dumps(part))
        except ConfigError as err:
            raise ConfigError(f"faults.{system} ({err.key})", err.value, err.allowed) from None
    return out


def injected_fault(schedules: Mapping[str, FaultSchedule], text: str, now_s: float):
    """(system, Fault) of an ``inject`` value at scenario time ``now_s``; ConfigError naming ``inject.<key>``."""
    try:
        entry = json.loads(text)
    except json.JSONDecodeError as err:
        raise ConfigError("inject", text[:80], f"not valid JSON ({err.msg}); expected "
                          '{"system": "quad", "kind": ..., "start_s": ..., <parameters>}') from None
    if not isinstance(entry, dict):
        raise ConfigError("inject", text[:80], 'expected a JSON mapping {"system": ..., "kind": ..., ...}')
    system = entry.pop("system", None)
    if system not in schedules:
        raise ConfigError("inject.system", system, f"one of this run's systems: {', '.join(sorted(schedules))}")
    start = entry.setdefault("start_s", now_s)
    if isinstance(start, (int, float)) and start < now_s - TIME_TOL_S:
        raise ConfigError("inject.start_s", start, f"must be >= the present simulated time {now_s:.6g} s "
                          "(or omitted: now)")
    sched = schedules[system]
    index = max((f.index for f in sched), default=-1) + 1
    try:
        fault = fault_catalogue(system).make(entry, index, on_demand=True)
    except ConfigError as err:
        raise ConfigError(f"inject.{err.key.split('.', 1)[1] if '.' in err.key else err.key}", err.value,
                          err.allowed) from None
    return system, fault


def state_msg(schedules: Mapping[str, FaultSchedule], t_s: float, stages: Mapping[str, str], stamp):
    """``/faults/state``: one DiagnosticStatus per declared fault at scenario time ``t_s``."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    arr = DiagnosticArray()
    arr.header.stamp = stamp
    for system, sched in sorted(schedules.items()):
        for f in sched:
            active = f.active(t_s)
            phase = "active" if active else ("pending" if t_s < f.start_s - TIME_TOL_S else "cleared")
            st = DiagnosticStatus(level=bytes([1 if active else 0]), name=f.label, message=phase,
                                  hardware_id=system)
            st.values = [KeyValue(key="kind", value=f.kind), KeyValue(key="start_s", value=repr(f.start_s)),
                         KeyValue(key="end_s", value=repr(f.end_s) if math.isfinite(f.end_s) else "inf"),
                         KeyValue(key="on_demand", value=str(f.on_demand).lower()),
                         KeyValue(key="stage", value=stages.get(f.label, ""))]
            arr.status.append(st)
    return arr


class FaultInjectorNode(FlightwindNode):
    """Publishes the schedule (latched) and the fault state; adds faults on demand (``inject``)."""

    NODE_NAME = "fault_injector"
    SCHEMA = SCHEMA
    PUBLICATIONS = {SCHEDULE_TOPIC: ("std_msgs/msg/String", "latched"),
                    STATE_TOPIC: ("diagnostic_msgs/msg/DiagnosticArray", "stream"), **FAULT_EVENTS_PUBLICATION}
    TUNABLE = ("inject",)

    def setup(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray

        self.schedules = parse_schedules(self.params["faults"])
        self.timeline = FaultTimeline(self.get_name())
        self._published_events = 0
        #: fault label -> the last stage seen on /faults/events
        self.stages: dict[str, str] = {}
        self.t0_ns: int | None = None
        #: injections accepted before the run started (a request served during start-up): applied at t = 0
        self._before_start: list[str] = []
        for topic in self.PUBLICATIONS:
            self.publisher(topic)
        self.create_subscription(DiagnosticArray, EVENTS_TOPIC, self._on_events, SENSOR_QUEUE_QOS)
        self.add_post_set_parameters_callback(lambda _params: self.apply_pending_parameters())

    def start(self) -> None:
        self.t0_ns = self.now_ns()
        for text in self._before_start:
            self._inject(text, 0.0)
        self._publish_schedule()
        self._publish_events()
        self.rate_timer("state", self.params["state_rate_hz"], self._publish_state)

    def scenario_time_s(self) -> float:
        """Simulated time since the start (s); 0 before the timers started."""
        return 0.0 if self.t0_ns is None else (self.now_ns() - self.t0_ns) * 1e-9

    # ------------------------------------------------------------------ on demand
    def check_parameters(self, values: dict, changed: dict) -> None:
        if changed.get("inject"):
            injected_fault(self.schedules, changed["inject"], self.scenario_time_s())

    def apply_parameters(self, changed: dict) -> None:
        text = changed.get("inject")
        if not text:
            return
        if self.t0_ns is None:
            self._before_start.append(text)
            return
        self._inject(text, self.scenario_time_s())
        self._publish_schedule()
        self._publish_events()

    def _inject(self, text: str, t: float) -> None:
        """Add the fault of an ``inject`` value at scenario time ``t`` (s) and note it in the timeline."""
        system, fault = injected_fault(self.schedules, text, t)
        self.schedules[system] = self.schedules[system].with_fault(fault)
        self.timeline.record(t, fault.label, "note", f"injected on demand ({system}), starts at {fault.start_s:.6g} s")
        self.get_logger().warning(f"fault {fault.label} ({system}) injected on demand from {fault.start_s:.6g} s")

    # ------------------------------------------------------------------ topics
    def _publish_schedule(self) -> None:
        from std_msgs.msg import String

        self.publish(SCHEDULE_TOPIC, String(data=schedules_json(self.schedules)))

    def _publish_events(self) -> None:
        new = self.timeline.since(self._published_events)
        if new:
            self._published_events = len(self.timeline.events)
            self.publish(EVENTS_TOPIC, fault_events_msg(new, self.stamp(), self.get_name()))

    def _publish_state(self) -> None:
        self.publish(STATE_TOPIC, state_msg(self.schedules, self.scenario_time_s(), self.stages, self.stamp()))

    def _on_events(self, msg) -> None:
        for ev in read_fault_events(msg):
            if ev.stage != "note":
                self.stages[ev.fault] = ev.stage


def main(args=None) -> int:
    return run_node(FaultInjectorNode, args)


if __name__ == "__main__":
    sys.exit(main())
