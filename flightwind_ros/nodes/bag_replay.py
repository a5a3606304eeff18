"""bag_replay: publish a recorded bag back onto its topics, with the recorded time on /clock.

Thin node: the bag is read by :func:`flightwind_ros.analysis.bag_reader.open_messages` (tolerant of
a bag cut short) and each message's CDR bytes are published unchanged on its topic, at the recorded
pace divided by ``rate``. Before a message whose log time is later than the last published clock,
``/clock`` gets that log time, so nodes run with ``use_sim_time:=true`` see the recorded time line
(``ros2 bag play --clock`` behaves alike). QoS: reliable, depth 100 for streams; transient-local for
``/flightwind/run_info`` and ``/quad/path`` (static data, as recorded).

Usage: ``flightwind replay BAG [--rate R] [--topics ...]`` or ``bag_replay BAG [--rate R]``.
"""
from __future__ import annotations

import argparse
import importlib
import logging
import sys
import time

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from flightwind_ros.analysis.bag_reader import BagError, open_messages

log = logging.getLogger("flightwind.replay")

STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
LATCHED_TOPICS = ("/flightwind/run_info", "/quad/path")


def message_class(msgtype: str):
    """The rclpy message class of ``pkg/msg/Name``."""
    pkg, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def replay(bag, rate: float = 1.0, topics=None, loop: bool = False, publish_clock: bool = True,
           start_delay_s: float = 0.5) -> int:
    """Publish ``bag``; returns 0 (exit code). Raises BagError for a path that is not a bag."""
    if not rate > 0:
        print(f"flightwind: --rate {rate!r}: must be > 0", file=sys.stderr)
        return 2
    open_messages(bag, topics)  # fail early (BagError) before starting ROS
    from rosgraph_msgs.msg import Clock

    rclpy.init()
    node = rclpy.create_node("bag_replay")
    pubs = {}
    clock_pub = node.create_publisher(Clock, "/clock", 10) if publish_clock else None
    sent = 0
    try:
        time.sleep(start_delay_s)  # let subscribers discover us
        while True:
            src = open_messages(bag, topics)
            first_ns = None
            wall0 = time.monotonic()
            last_clock = -1
            for topic, msgtype, log_ns, raw, _ in src["messages"]:
                if topic == "/clock":
                    continue
                if topic not in pubs:
                    try:
                        cls = message_class(msgtype)
                    except (ImportError, AttributeError, ValueError):
                        log.warning("%s: message type %s not available in this ROS installation; skipped",
                                    topic, msgtype)
                        pubs[topic] = None
                        continue
                    qos = LATCHED_QOS if topic in LATCHED_TOPICS else STREAM_QOS
                    pubs[topic] = node.create_publisher(cls, topic, qos)
                pub = pubs[topic]
                if pub is None:
                    continue
                if topic not in LATCHED_TOPICS or log_ns > 0:
                    if first_ns is None:
                        first_ns = log_ns
                    delay = wall0 + (log_ns - first_ns) * 1e-9 / rate - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                if clock_pub is not None and log_ns > last_clock:
                    c = Clock()
                    c.clock.sec, c.clock.nanosec = divmod(int(log_ns), 1_000_000_000)
                    clock_pub.publish(c)
                    last_clock = log_ns
                pub.publish(bytes(raw))
                sent += 1
            for w in src["warnings"]:
                log.warning("%s", w)
            if not loop:
                break
        time.sleep(0.2)  # let the last messages leave
        log.info("replayed %d messages on %d topics", sent, sum(p is not None for p in pubs.values()))
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def main(argv=None) -> int:
    """Console entry point ``bag_replay BAG [--rate R] [--topics ...] [--loop]``."""
    ap = argparse.ArgumentParser(prog="bag_replay", description=__doc__.splitlines()[0])
    ap.add_argument("bag")
    ap.add_argument("--rate", type=float, default=1.0)
    ap.add_argument("--topics", nargs="+", default=None)
    ap.add_argument("--loop", action="store_true")
    args, _ = ap.parse_known_args(argv)
    logging.basicConfig(level=logging.INFO, format="[%(name)s] %(levelname)s: %(message)s", stream=sys.stderr)
    try:
        return replay(args.bag, args.rate, args.topics, args.loop)
    except BagError as exc:
        print(f"bag_replay: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
