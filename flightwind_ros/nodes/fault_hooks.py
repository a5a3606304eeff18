"""A node's side of fault injection: the run's schedule, on-demand injections, and the timeline on a topic.

Every node that applies faults (plants, sensors, controllers, grid) owns one :class:`NodeFaults`:

- its ``faults`` string parameter holds the run's schedule for the node's system as JSON
  (:meth:`flightwind_ros.core.faults.FaultSchedule.to_json`, written by ``flightwind run`` from the
  scenario's ``faults:`` list; a node of both systems gets the combined document of :func:`schedules_json`,
  and :func:`system_part` picks a system's part of either); every such node holds the same schedule, so
  each switches a fault at the same step as the batch runner does;
- ``/faults/schedule`` (std_msgs/String JSON ``{"quad": <schedule>, "turbine": <schedule>}``, latched,
  published by the ``fault_injector`` node) replaces it when a fault is injected on demand; the new
  schedule takes effect at the node's next step boundary (:meth:`NodeFaults.poll`);
- what the node's models write into :attr:`NodeFaults.timeline` (injected, detected, protection acted,
  cleared, recovered) goes out on ``/faults/events`` (diagnostic_msgs/DiagnosticArray, one status per event:
  ``name`` the fault's label, ``message`` the stage, ``hardware_id`` the node, values ``t_s`` and
  ``detail``), stamped with the step's time, so the bag holds the timeline (:func:`read_fault_events`).

A node adds :data:`FAULTS_PARAM` to its schema and :data:`FAULT_EVENTS_PUBLICATION` to its PUBLICATIONS, and
builds its :class:`NodeFaults` in ``setup()``.
"""
from __future__ import annotations

import json
from typing import Mapping

from flightwind_ros.core.faults import FaultCatalogue, FaultEvent, FaultSchedule, FaultTimeline
from flightwind_ros.core.params import ConfigError, Param

FAULTS_PARAM = Param("faults", "", "the run's fault schedule for this system (JSON, written by flightwind run "
                     "from the scenario's faults: list; '' = none)")
EVENTS_TOPIC = "/faults/events"
SCHEDULE_TOPIC = "/faults/schedule"
FAULT_EVENTS_PUBLICATION = {EVENTS_TOPIC: ("diagnostic_msgs/msg/DiagnosticArray", "stream")}

#: DiagnosticStatus level of each stage (0 OK, 1 WARN, 2 ERROR)
STAGE_LEVEL = {"injected": 1, "detected": 1, "protection": 2, "failsafe": 2, "cleared": 0, "recovered": 0,
               "note": 0}


#: the system whose schedule a node of this namespace applies (a node elsewhere gets every system's: the
#: ``/faults/schedule`` document, and :func:`system_part` picks its own)
NAMESPACE_SYSTEM = {"/quad": "quad", "/turbine": "turbine", "/grid": "turbine"}

#: system -> a catalogue that :func:`fault_catalogue` returns in place of the system's own (a test's)
CATALOGUE_OVERRIDES: dict[str, FaultCatalogue] = {}


def node_fault_system(node_cls) -> str | None:
    """``quad``/``turbine`` for a node class whose faults belong to one system (``FAULT_SYSTEM``, else its
    namespace); None for a node of both (its ``faults`` parameter then holds the combined document)."""
    return getattr(node_cls, "FAULT_SYSTEM", None) or NAMESPACE_SYSTEM.get(node_cls.NAMESPACE)


def schedules_json(schedules: Mapping[str, FaultSchedule]) -> str:
    """The combined document ``{"quad": <schedule>, "turbine": <schedule>}`` (``/faults/schedule``)."""
    return json.dumps({system: json.loads(s.to_json()) for system, s in sorted(schedules.items())},
                      separators=(",", ":"), sort_keys=True)


def system_part(text: str, system: str) -> str:
    """One system's schedule JSON out of ``text``: a schedule (returned as it is) or the combined document
    of :func:`schedules_json` (its ``system`` entry, '' when it has none)."""
    if not text:
        return ""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError:
        return text          # the catalogue's reader names the error
    if isinstance(doc, Mapping) and "faults" not in doc and set(doc) <= set(NAMESPACE_SYSTEM.values()):
        part = doc.get(system)
        return "" if part is None else (part if isinstance(part, str) else
                                        json.dumps(part, separators=(",", ":"), sort_keys=True))
    return text


def fault_catalogue(system: str) -> FaultCatalogue:
    """The fault catalogue of ``quad`` or ``turbine`` (``quad/faults.py`` ``QUAD_FAULTS``,
    ``turbine/faults.py`` ``TURBINE_FAULTS``)."""
    if system in CATALOGUE_OVERRIDES:
        return CATALOGUE_OVERRIDES[system]
    if system == "quad":
        from flightwind_ros.quad.faults import QUAD_FAULTS

        return QUAD_FAULTS
    if system == "turbine":
        from flightwind_ros.turbine.faults import TURBINE_FAULTS

        return TURBINE_FAULTS
    raise ConfigError("system", system, "quad or turbine")


def fault_events_msg(events: list[FaultEvent], stamp, node_name: str):
    """DiagnosticArray with one status per timeline event."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    arr = DiagnosticArray()
    arr.header.stamp = stamp
    for ev in events:
        st = DiagnosticStatus(level=bytes([STAGE_LEVEL.get(ev.stage, 1)]), name=ev.fault, message=ev.stage,
                              hardware_id=ev.source or node_name)
        st.values = [KeyValue(key="t_s", value=repr(ev.t_s)), KeyValue(key="detail", value=ev.detail)]
        arr.status.append(st)
    return arr


def read_fault_events(msg) -> list[FaultEvent]:
    """The timeline events in one ``/faults/events`` message (inverse of :func:`fault_events_msg`)."""
    out = []
    for st in msg.status:
        vals = {kv.key: kv.value for kv in st.values}
        out.append(FaultEvent(float(vals.get("t_s", "nan")), st.name, st.message, vals.get("detail", ""),
                              st.hardware_id))
    return out


class NodeFaults:
    """The schedule a node applies, its timeline, and their ROS plumbing (see the module docstring)."""

    def __init__(self, node, catalogue: FaultCatalogue):
        from std_msgs.msg import String

        from .node_base import LATCHED_QOS

        self.node = node
        self.catalogue = catalogue
        try:
            self.schedule: FaultSchedule = catalogue.from_json(system_part(node.params["faults"],
                                                                           catalogue.system))
        except ConfigError as err:
            raise ConfigError(f"faults ({err.key})", err.value, err.allowed) from None
        self.timeline = FaultTimeline(node.get_name())
        self._published = 0
        self._pending: FaultSchedule | None = None
        self.changed = False
        if EVENTS_TOPIC not in node.pubs:
            node.publisher(EVENTS_TOPIC)     # declared in the node's PUBLICATIONS (FAULT_EVENTS_PUBLICATION)
        node.create_subscription(String, SCHEDULE_TOPIC, self._on_schedule, LATCHED_QOS)

    def _on_schedule(self, msg) -> None:
        try:
            doc = json.loads(msg.data)
            text = doc.get(self.catalogue.system)
            if text is None:
                return
            sched = self.catalogue.from_json(text if isinstance(text, str) else json.dumps(text))
        except (ValueError, ConfigError, AttributeError) as err:
            self.node.get_logger().error(f"ignored a fault schedule on {SCHEDULE_TOPIC}: {err}")
            return
        if sched.to_json() != self.schedule.to_json():
            self._pending = sched

    def poll(self) -> bool:
        """At a step boundary: take an on-demand schedule if one arrived; True when the schedule changed."""
        if self._pending is None:
            return False
        self.schedule, self._pending = self._pending, None
        self.node.get_logger().warning(f"fault schedule updated on demand: {len(self.schedule)} fault(s)")
        return True

    def publish_new(self, stamp=None) -> int:
        """Publish the timeline events written since the last call; returns how many."""
        new = self.timeline.since(self._published)
        if not new:
            return 0
        self._published = len(self.timeline.events)
        self.node.publish(EVENTS_TOPIC, fault_events_msg(new, stamp or self.node.stamp(), self.node.get_name()))
        return len(new)
