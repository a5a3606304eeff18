"""bag_recorder: record topics as raw CDR bytes into a rosbag2 MCAP bag.

Subscriptions are ``raw=True``: the CDR bytes go to the bag untouched, so any
message type records (mcap_ros2's encoder cannot take rclpy messages with
fixed-size arrays such as Imu covariances) and the node costs one copy per
message. Topics come from ``topics`` (``name`` or ``name:pkg/msg/Type`` or
``name:pkg/msg/Type:kind`` with kind stream | command | latched; with a type
the subscription exists from the start, before any publisher) and, with
``discover``, from the graph every ``discovery_period_s``.

Subscription QoS follows the publishers (reliable unless a publisher is best
effort, transient-local when every publisher is), history ``queue_depth``; the
publishers' offered QoS profiles are stored in the bag. Chunks are closed at
least every ``chunk_interval_s`` (see :mod:`flightwind_ros.bag.writer`), the bag
is finalised on SIGINT/SIGTERM. ``run_info_file`` (JSON written by the graph
runner) is stored once on ``/flightwind/run_info`` (std_msgs/String, latched).

One time base: every message is logged at the node clock (simulated time under
lockstep, system time in real time), and ``run_info`` is logged when recording
begins (:meth:`BagRecorder.start`, which the lockstep loop calls at t = 0), never
at the wall-clock instant the node was built; so ``metadata.yaml``'s start and
duration are the run's.

No silent loss: every subscription counts its DDS *message lost* and *requested incompatible QoS* events;
when the recorder stops it first takes what is still queued, then compares the bag's count per topic with
what the publishers say they published (their stats files, beside its own ``stats_file``), and writes the
result (:mod:`flightwind_ros.bag.recording_losses`) into the bag on ``/flightwind/recording_status``, into
``metadata.yaml`` and into its stats (``losses``), where the runner reads it. History ``queue_depth`` 1000 on
both sides (the publishers keep 1000 too): 4 s of the fastest stream (250 Hz IMU), 10 s of the 100 Hz ones.

``wait_for_nodes`` (real-time graph runs): the subscriptions are made only once
each of these nodes publishes at least one listed topic, i.e. once every node has
imported its code and built its core objects. The nodes' start-up gates wait for
these subscriptions, so the nodes' timers start together instead of one by one as
each process finishes importing, and the bag starts when the run does.
"""
from __future__ import annotations

import importlib
import json
import sys
import time
from pathlib import Path

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from flightwind_ros.bag.reader import RUN_INFO_TOPIC
from flightwind_ros.bag.recording_losses import (CUSTOM_DATA_KEY, RECORDING_STATUS_TOPIC, loss_text,
                                                 published_by_topic, read_stats_dir, recording_losses)
from flightwind_ros.bag.writer import BagWriter, normalize_msgtype
from flightwind_ros.core.params import ConfigError, Param, ParamSchema

from .node_base import LATCHED_QOS, FlightwindNode, run_node

PARAMETER_EVENTS_TOPIC = "/parameter_events"
PARAMETER_EVENT_TYPE = "rcl_interfaces/msg/ParameterEvent"
#: never subscribed by discovery (the recorder writes these itself; /parameter_events has its own subscription)
IGNORED = {"/rosout", PARAMETER_EVENTS_TOPIC, RUN_INFO_TOPIC, RECORDING_STATUS_TOPIC}

SCHEMA = ParamSchema("bag_recorder", [
    Param("bag_path", "", "bag folder to create ('' = rosbag2_<date>_<time> in the working directory)"),
    Param("topics", [""], "topics to record: name[:pkg/msg/Type[:stream|command|latched]]; [''] = none listed"),
    Param("discover", True, "also record every other topic that appears in the graph"),
    Param("discovery_period_s", 1.0, "how often the graph is scanned for new topics", "s", min=0.05, max=60.0),
    Param("compression", "zstd", "chunk compression", choices=("zstd", "lz4", "none")),
    Param("chunk_interval_s", 1.0, "longest time a chunk stays open (data at risk on SIGKILL)", "s",
          min=0.01, max=1.0),
    Param("queue_depth", 1000, "subscription history depth (messages buffered per topic; 1000 = 4 s of the "
          "250 Hz IMU, as deep as the publishers' history)", min=1, max=100000),
    Param("run_info_file", "", "JSON file with the run's scenario and parameters ('' = none)"),
    Param("record_clock", True, "record /clock (lockstep runs)"),
    Param("record_parameter_events", True, "record the live parameter changes of the graph's nodes "
          "(/parameter_events carrying changed or deleted parameters; declarations at start-up are not changes)"),
    Param("wait_for_nodes", [""], "subscribe (and store run_info) only once each of these node names publishes "
          "a listed topic, so that gated nodes start together; [''] = at once"),
    Param("wait_timeout_s", 60.0, "with wait_for_nodes: longest wait before recording what is there", "s",
          min=0.0, max=600.0),
])


def message_class(msgtype: str):
    """rclpy message class of ``pkg/msg/Type``."""
    pkg, _, name = normalize_msgtype(msgtype).split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def parse_topic_spec(spec: str) -> tuple[str, str | None, str | None]:
    """``'/quad/imu:sensor_msgs/msg/Imu:stream'`` -> (name, type or None, kind or None)."""
    parts = spec.split(":")
    name = parts[0].strip()
    if not name.startswith("/"):
        raise ConfigError("topics", spec, "topic names must be absolute (start with '/')")
    msgtype = normalize_msgtype(parts[1]) if len(parts) > 1 and parts[1] else None
    kind = parts[2] if len(parts) > 2 and parts[2] else None
    if kind not in (None, "stream", "command", "latched"):
        raise ConfigError("topics", spec, "kind must be stream, command or latched")
    return name, msgtype, kind


def parameter_event_cdr(msg) -> bytes:
    """CDR bytes of an rclpy ``ParameterEvent``, serialized by the bag's own type store (rosbags).

    Not ``rclpy.serialization.serialize_message``: for ParameterValue it returns 8 bytes more than the
    message's CDR (measured here: 108 for a 100-byte event, whose DDS sample is 100), which rosbags refuses
    on reading ("CDR message size mismatch")."""
    import numpy as np

    from flightwind_ros.bag.writer import _typestore

    ts = _typestore()
    types = ts.types
    value_t, param_t = types["rcl_interfaces/msg/ParameterValue"], types["rcl_interfaces/msg/Parameter"]

    def param(p):
        v = p.value
        return param_t(name=p.name, value=value_t(
            type=int(v.type), bool_value=bool(v.bool_value), integer_value=int(v.integer_value),
            double_value=float(v.double_value), string_value=v.string_value,
            byte_array_value=np.frombuffer(b"".join(v.byte_array_value), dtype=np.uint8),
            bool_array_value=np.array(v.bool_array_value, dtype=bool),
            integer_array_value=np.array(v.integer_array_value, dtype=np.int64),
            double_array_value=np.array(v.double_array_value, dtype=np.float64),
            string_array_value=list(v.string_array_value)))
    event = types[PARAMETER_EVENT_TYPE](
        stamp=types["builtin_interfaces/msg/Time"](sec=msg.stamp.sec, nanosec=msg.stamp.nanosec), node=msg.node,
        new_parameters=[param(p) for p in msg.new_parameters],
        changed_parameters=[param(p) for p in msg.changed_parameters],
        deleted_parameters=[param(p) for p in msg.deleted_parameters])
    return bytes(ts.serialize_cdr(event, PARAMETER_EVENT_TYPE))


class BagRecorder(FlightwindNode):
    """Records topics (raw CDR) into a rosbag2 MCAP bag."""

    NODE_NAME = "bag_recorder"
    SCHEMA = SCHEMA
    PUBLICATIONS = {RUN_INFO_TOPIC: ("std_msgs/msg/String", "latched")}

    def setup(self) -> None:
        p = self.params
        path = p["bag_path"] or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
        self.specs = [parse_topic_spec(s) for s in p["topics"] if s.strip()]
        self.writer = BagWriter(path, compression=p["compression"], chunk_interval_s=p["chunk_interval_s"])
        self.received: dict[str, int] = {}
        #: topic -> DDS message-lost events; topic -> the QoS policy a publisher was incompatible on
        self.qos_lost: dict[str, int] = {}
        self.incompatible: dict[str, str] = {}
        self.losses: dict | None = None
        self.subs: dict[str, object] = {}
        self._types: dict[str, str] = {}
        self._kinds: dict[str, str | None] = {}
        for name, msgtype, kind in self.specs:
            if not msgtype:
                self._kinds[name] = kind
        self._run_info: str | None = None
        if p["run_info_file"]:
            self._run_info = self._read_run_info(p["run_info_file"])
            self.publisher(RUN_INFO_TOPIC)
        self._recording = False
        # Chunk deadline, waiting and discovery run on the steady clock: they are about the file, not sim time.
        from rclpy.clock import Clock, ClockType

        self._steady = steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(min(0.25, p["chunk_interval_s"] / 2), self.writer.poll, clock=steady)
        self._awaited = {n for n in p["wait_for_nodes"] if n}
        if self._awaited and not self.externally_driven:
            self._wait_deadline = time.monotonic() + p["wait_timeout_s"]
            self._wait_timer = self.create_timer(0.02, self._check_publishers, clock=steady)
        else:
            self._begin_recording()
        self.get_logger().info(f"recording to {self.writer.path} ({len(self.subs)} topics subscribed"
                               + (f", waiting for {len(self._awaited)} nodes)" if not self._recording else ")"))

    def start(self) -> None:
        """Store run_info at the node clock's present instant (lockstep: t = 0, set by the loop)."""
        if self._recording:
            self._store_run_info()

    def _check_publishers(self) -> None:
        publishing = {i.node_name for n, _, _ in self.specs for i in self.get_publishers_info_by_topic(n)}
        missing = sorted(self._awaited - publishing)
        if not missing or time.monotonic() > self._wait_deadline:
            if missing:
                self.get_logger().warning(f"{missing} publish nothing after {self.params['wait_timeout_s']} s; "
                                          "recording what is there")
            self.destroy_timer(self._wait_timer)
            self._begin_recording()
            if self.started:
                self._store_run_info()

    def _begin_recording(self) -> None:
        self._recording = True
        for name, msgtype, kind in self.specs:
            if msgtype:
                self._subscribe(name, msgtype, kind)
        if self.params["record_parameter_events"] and not self.externally_driven:
            # lockstep: the loop hands the composed nodes' events to record_parameter_event (no DDS in between)
            from rcl_interfaces.msg import ParameterEvent
            from rclpy.qos import qos_profile_parameter_events

            self.subs[PARAMETER_EVENTS_TOPIC] = self.create_subscription(
                ParameterEvent, PARAMETER_EVENTS_TOPIC, self.record_parameter_event, qos_profile_parameter_events)
        if self.params["discover"] or any(t is None for _, t, _ in self.specs):
            self.create_timer(self.params["discovery_period_s"], self._discover, clock=self._steady)
            self._discover()

    # ------------------------------------------------------------------ subscriptions
    def _qos_for(self, topic: str, kind: str | None) -> QoSProfile:
        infos = self.get_publishers_info_by_topic(topic)
        reliable = True
        latched = kind == "latched"
        if infos:
            reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
            latched = all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos)
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.params["queue_depth"],
                          reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)

    def _subscribe(self, topic: str, msgtype: str, kind: str | None) -> None:
        if topic in self.subs or topic in IGNORED:
            return
        if topic == "/clock" and not self.params["record_clock"]:
            return
        try:
            cls = message_class(msgtype)
        except (ImportError, AttributeError):
            self.get_logger().warning(f"{topic}: message type {msgtype} not importable; not recorded")
            self.subs[topic] = None
            return
        self._types[topic] = normalize_msgtype(msgtype)
        self.received[topic] = 0
        events = {}
        if not self.externally_driven:   # lockstep: the loop delivers every message (it counts them)
            from rclpy.event_handler import SubscriptionEventCallbacks

            events["event_callbacks"] = SubscriptionEventCallbacks(
                message_lost=lambda info, _t=topic: self._on_lost(_t, info),
                incompatible_qos=lambda info, _t=topic: self._on_incompatible(_t, info), use_default_callbacks=False)
        self.subs[topic] = self.create_subscription(
            cls, topic, lambda data, _t=topic: self._on_message(_t, data), self._qos_for(topic, kind), raw=True,
            **events)

    def _discover(self) -> None:
        listed = {n for n, _, _ in self.specs}
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subs or not types:
                continue
            if topic in listed or self.params["discover"]:
                self._subscribe(topic, types[0], self._kinds.get(topic))

    # ------------------------------------------------------------------ data
    def _on_message(self, topic: str, data: bytes) -> None:
        if topic not in self.writer.topics:
            offered = [i.qos_profile for i in self.get_publishers_info_by_topic(topic)]
            self.writer.add_topic(topic, self._types[topic], offered)
        self.writer.write(topic, data, self.now_ns())
        self.received[topic] += 1

    def record_parameter_event(self, msg) -> None:
        """Write one ``rcl_interfaces/msg/ParameterEvent`` that changes or deletes parameters (a live change),
        at the node clock now (simulated time under lockstep); declarations are left out."""
        if not self._recording or not (msg.changed_parameters or msg.deleted_parameters):
            return
        topic = PARAMETER_EVENTS_TOPIC
        if topic not in self.writer.topics:
            from rclpy.qos import qos_profile_parameter_events

            self.writer.add_topic(topic, PARAMETER_EVENT_TYPE, [qos_profile_parameter_events])
            self._types[topic] = PARAMETER_EVENT_TYPE
            self.received.setdefault(topic, 0)
        self.writer.write(topic, parameter_event_cdr(msg), self.now_ns())
        self.received[topic] += 1

    def _on_lost(self, topic: str, info) -> None:
        self.qos_lost[topic] = int(info.total_count)
        self.get_logger().warning(f"{topic}: {info.total_count_change} messages lost before recording "
                                  f"({info.total_count} so far)")

    def _on_incompatible(self, topic: str, info) -> None:
        from rclpy.qos import qos_policy_name_from_kind

        self.incompatible[topic] = qos_policy_name_from_kind(info.last_policy_kind)
        self.get_logger().error(f"{topic}: a publisher offers a QoS incompatible with the recorder "
                                f"({self.incompatible[topic]}): its messages are not recorded")

    def _drain(self, max_per_topic: int = 100_000) -> int:
        """Take and record what the subscriptions still hold (they stop being served at SIGINT)."""
        taken = 0
        for topic, sub in self.subs.items():
            for _ in range(max_per_topic):
                try:
                    with sub.handle:
                        got = sub.handle.take_message(sub.msg_type, sub.raw)
                except Exception:   # destroyed / shut-down handle: nothing more to take
                    break
                if got is None:
                    break
                if topic == PARAMETER_EVENTS_TOPIC:
                    self.record_parameter_event(got[0])
                else:
                    self._on_message(topic, got[0])
                taken += 1
        return taken

    def _account_losses(self) -> dict:
        """The loss record (see the module docstring): publishers' counts from the stats files beside ours."""
        published, unverified = None, []
        stats_file = self.params["stats_file"]
        if stats_file and not self.externally_driven:
            stats = read_stats_dir(Path(stats_file).parent, exclude=Path(stats_file).stem)
            published = published_by_topic(stats)
            unverified = sorted(self._awaited - set(stats))
        return recording_losses(dict(self.received), published, self.qos_lost, self.incompatible, unverified)

    def _store_losses(self) -> None:
        from rclpy.serialization import serialize_message
        from std_msgs.msg import String

        self.losses = self._account_losses()
        self.writer.add_topic(RECORDING_STATUS_TOPIC, "std_msgs/msg/String", [LATCHED_QOS])
        self.writer.write(RECORDING_STATUS_TOPIC, serialize_message(String(data=json.dumps(self.losses))),
                          self.now_ns())
        self.writer.set_custom_data(CUSTOM_DATA_KEY, json.dumps({k: self.losses[k] for k in ("lost_total", "lost")}))
        text = loss_text(self.losses)
        if text:
            self.get_logger().error(f"recording incomplete: {text}")

    @staticmethod
    def _read_run_info(path: str) -> str:
        try:
            text = Path(path).read_text(encoding="utf-8")
            json.loads(text)
        except (OSError, ValueError) as exc:
            raise ConfigError("run_info_file", path, f"readable JSON file expected ({exc})") from None
        return text

    def _store_run_info(self) -> None:
        """Log run_info once, at the node clock now (the bag's first instant), and publish it latched."""
        from rclpy.serialization import serialize_message
        from std_msgs.msg import String

        if self._run_info is None:
            return
        msg = String(data=self._run_info)
        self._run_info = None
        self.writer.add_topic(RUN_INFO_TOPIC, "std_msgs/msg/String", [LATCHED_QOS])
        self.writer.write(RUN_INFO_TOPIC, serialize_message(msg), self.now_ns())
        self.writer.set_custom_data("flightwind_run_info", "topic " + RUN_INFO_TOPIC)
        self.publish(RUN_INFO_TOPIC, msg)

    def stats(self) -> dict:
        out = super().stats()
        out["recorded"] = dict(self.received)
        out["bag"] = str(self.writer.path)
        out["chunks"] = self.writer.chunks_closed
        if self.losses is not None:
            out["losses"] = self.losses
        return out

    def finish(self) -> None:
        if self._recording and not self.writer.closed:
            self._drain()
            self._store_losses()
        path = self.writer.close()
        self.get_logger().info(f"bag finalised: {path} ({self.writer.message_count} messages)")


def main(args=None) -> None:
    """Console-script entry point."""
    sys.exit(run_node(BagRecorder, args))


if __name__ == "__main__":
    main()
