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
"""
from __future__ import annotations

import importlib
import json
import sys
import time
from pathlib import Path

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from flightwind_ros.bag.reader import RUN_INFO_TOPIC
from flightwind_ros.bag.writer import BagWriter, normalize_msgtype
from flightwind_ros.core.params import ConfigError, Param, ParamSchema

from .node_base import LATCHED_QOS, FlightwindNode, run_node

IGNORED = {"/rosout", "/parameter_events", RUN_INFO_TOPIC}

SCHEMA = ParamSchema("bag_recorder", [
    Param("bag_path", "", "bag folder to create ('' = rosbag2_<date>_<time> in the working directory)"),
    Param("topics", [""], "topics to record: name[:pkg/msg/Type[:stream|command|latched]]; [''] = none listed"),
    Param("discover", True, "also record every other topic that appears in the graph"),
    Param("discovery_period_s", 1.0, "how often the graph is scanned for new topics", "s", min=0.05, max=60.0),
    Param("compression", "zstd", "chunk compression", choices=("zstd", "lz4", "none")),
    Param("chunk_interval_s", 1.0, "longest time a chunk stays open (data at risk on SIGKILL)", "s",
          min=0.01, max=1.0),
    Param("queue_depth", 1000, "subscription history depth (messages buffered per topic)", min=1, max=100000),
    Param("run_info_file", "", "JSON file with the run's scenario and parameters ('' = none)"),
    Param("record_clock", True, "record /clock (lockstep runs)"),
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
        self.subs: dict[str, object] = {}
        self._types: dict[str, str] = {}
        self._kinds: dict[str, str | None] = {}
        for name, msgtype, kind in self.specs:
            if msgtype:
                self._subscribe(name, msgtype, kind)
            else:
                self._kinds[name] = kind
        if p["run_info_file"]:
            self._store_run_info(p["run_info_file"])
        # Chunk deadline and discovery run on the steady clock: they are about the file, not sim time.
        from rclpy.clock import Clock, ClockType

        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(min(0.25, p["chunk_interval_s"] / 2), self.writer.poll, clock=steady)
        if p["discover"] or any(t is None for _, t, _ in self.specs):
            self.create_timer(p["discovery_period_s"], self._discover, clock=steady)
            self._discover()
        self.get_logger().info(f"recording to {self.writer.path} ({len(self.subs)} topics subscribed)")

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
        self.subs[topic] = self.create_subscription(
            cls, topic, lambda data, _t=topic: self._on_message(_t, data), self._qos_for(topic, kind), raw=True)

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

    def _store_run_info(self, path: str) -> None:
        from rclpy.serialization import serialize_message
        from std_msgs.msg import String

        try:
            text = Path(path).read_text(encoding="utf-8")
            json.loads(text)
        except (OSError, ValueError) as exc:
            raise ConfigError("run_info_file", path, f"readable JSON file expected ({exc})") from None
        msg = String(data=text)
        self.writer.add_topic(RUN_INFO_TOPIC, "std_msgs/msg/String", [LATCHED_QOS])
        self.writer.write(RUN_INFO_TOPIC, serialize_message(msg), self.now_ns())
        self.writer.set_custom_data("flightwind_run_info", "topic " + RUN_INFO_TOPIC)
        self.publisher(RUN_INFO_TOPIC)
        self.publish(RUN_INFO_TOPIC, msg)

    def stats(self) -> dict:
        out = super().stats()
        out["recorded"] = dict(self.received)
        out["bag"] = str(self.writer.path)
        out["chunks"] = self.writer.chunks_closed
        return out

    def finish(self) -> None:
        path = self.writer.close()
        self.get_logger().info(f"bag finalised: {path} ({self.writer.message_count} messages)")


def main(args=None) -> None:
    """Console-script entry point."""
    sys.exit(run_node(BagRecorder, args))


if __name__ == "__main__":
    main()
