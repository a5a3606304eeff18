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


def _topic_types(bag, topics) -> dict:
    """{topic: msgtype} of the bag (one pass over the raw records, nothing decoded)."""
    out = {}
    for topic, msgtype, *_ in open_messages(bag, topics)["messages"]:
        out.setdefault(topic, msgtype)
    return out


def replay(bag, rate: float = 1.0, topics=None, loop: bool = False, publish_clock: bool = True,
           start_delay_s: float = 0.5, wait_subscribers: int = 0, wait_timeout_s: float = 10.0) -> int:
    """Publish ``bag``; returns 0 (exit code). Raises BagError for a path that is not a bag.

    Publishers for every topic are created first; playback starts after ``start_delay_s`` or, with
    ``wait_subscribers`` > 0, once that many subscriptions have matched them (at most ``wait_timeout_s``).
    """
    if not rate > 0:
        print(f"flightwind: --rate {rate!r}: must be > 0", file=sys.stderr)
        return 2
    types = _topic_types(bag, topics)  # also fails early (BagError) before ROS starts
    from rosgraph_msgs.msg import Clock

    rclpy.init()
    node = rclpy.create_node("bag_replay")
    pubs = {}
    for topic, msgtype in types.items():
        if topic == "/clock":
            continue
        try:
            cls = message_class(msgtype)
        except (ImportError, AttributeError, ValueError):
            log.warning("%s: message type %s not available in this ROS installation; skipped", topic, msgtype)
            pubs[topic] = None
            continue
        pubs[topic] = node.create_publisher(cls, topic, LATCHED_QOS if topic in LATCHED_TOPICS else STREAM_QOS)
    clock_pub = node.create_publisher(Clock, "/clock", 10) if publish_clock else None
    sent = 0
    try:
        if wait_subscribers > 0:
            deadline = time.monotonic() + wait_timeout_s
            allp = [p for p in pubs.values() if p is not None] + ([clock_pub] if clock_pub else [])
            while sum(p.get_subscription_count() for p in allp) < wait_subscribers and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(0.2)  # matched: give the reliable handshakes a moment
        else:
            time.sleep(start_delay_s)  # let subscribers discover us
        while True:
            src = open_messages(bag, topics)
            first_ns = None
            wall0 = time.monotonic()
            last_clock = -1
            for topic, msgtype, log_ns, raw, _ in src["messages"]:
                pub = pubs.get(topic)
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
    ap.add_argument("--wait-subscribers", type=int, default=0,
                    help="start once this many subscriptions matched the publishers (at most 10 s)")
    args, _ = ap.parse_known_args(argv)
    logging.basicConfig(level=logging.INFO, format="[%(name)s] %(levelname)s: %(message)s", stream=sys.stderr)
    try:
        return replay(args.bag, args.rate, args.topics, args.loop, wait_subscribers=args.wait_subscribers)
    except BagError as exc:
        print(f"bag_replay: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
