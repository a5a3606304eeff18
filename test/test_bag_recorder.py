"""bag_recorder node with raw subscriptions, against a real publisher process (DDS on loopback)."""
import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest

from flightwind_ros.bag.reader import messages_by_topic, topic_summary
from flightwind_ros.bag.repair import needs_repair

PUBLISHER = textwrap.dedent("""
    import sys, time, rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import Imu
    from std_msgs.msg import String
    from flightwind_ros.nodes.node_base import STREAM_PUB_QOS, LATCHED_QOS
    rclpy.init()
    n = Node('test_publisher')
    p = n.create_publisher(Imu, '/quad/imu', STREAM_PUB_QOS)
    l = n.create_publisher(String, '/quad/latched', LATCHED_QOS)
    N, rate = int(sys.argv[1]), float(sys.argv[2])
    t_end = time.monotonic() + 30
    while p.get_subscription_count() < 1 and time.monotonic() < t_end:
        rclpy.spin_once(n, timeout_sec=0.01)
    l.publish(String(data='static'))
    cnt = [0]
    def cb():
        if cnt[0] >= N:
            return
        m = Imu(); m.header.stamp = n.get_clock().now().to_msg(); m.angular_velocity.z = float(cnt[0])
        m.orientation_covariance[0] = -1.0
        p.publish(m); cnt[0] += 1
        if cnt[0] % 50 == 0 or cnt[0] == N:
            print('published', cnt[0], flush=True)
    n.create_timer(1.0 / rate, cb)
    while rclpy.ok():
        rclpy.spin_once(n, timeout_sec=0.1)
""")


def _start_recorder(bag, extra=()):
    cmd = [sys.executable, "-m", "flightwind_ros.nodes.bag_recorder", "--ros-args", "-p", f"bag_path:={bag}",
           "-p", "topics:=['/quad/imu:sensor_msgs/msg/Imu:stream']", "-p", "chunk_interval_s:=0.5", *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if "recording to" in line:
            return proc
    proc.kill()
    raise AssertionError("recorder did not start")


def _publisher(n, rate):
    return subprocess.Popen([sys.executable, "-c", PUBLISHER, str(n), str(rate)], stdout=subprocess.PIPE, text=True)


def _wait_published(pub, n, timeout=60):
    deadline = time.monotonic() + timeout
    last = 0
    while time.monotonic() < deadline and last < n:
        line = pub.stdout.readline()
        if line.startswith("published"):
            last = int(line.split()[1])
    return last


def test_recorder_counts_match_and_clean_stop(tmp_path):
    bag = tmp_path / "bag"
    rec = _start_recorder(bag, ["-p", "compression:=lz4"])
    pub = _publisher(400, 200.0)
    try:
        assert _wait_published(pub, 400) == 400
        time.sleep(0.5)
    finally:
        pub.send_signal(signal.SIGINT)
        rec.send_signal(signal.SIGINT)
        rc = rec.wait(30)
        pub.wait(30)
    assert rc == 0
    assert (bag / "metadata.yaml").exists() and not needs_repair(bag)
    s = topic_summary(bag)
    assert s["/quad/imu"]["count"] == 400          # every message published
    assert s["/quad/latched"]["count"] == 1         # discovered topic, transient local matched late
    assert s["/quad/latched"]["qos"][0].durability.name == "TRANSIENT_LOCAL"
    assert s["/quad/imu"]["qos"][0].reliability.name == "RELIABLE"
    vals = [m.angular_velocity.z for _, m in messages_by_topic(bag, ["/quad/imu"])["/quad/imu"]]
    assert vals == [float(i) for i in range(400)]
    from mcap_ros2.reader import read_ros2_messages

    imu = [m for m in read_ros2_messages(str(bag / "bag_0.mcap")) if m.channel.topic == "/quad/imu"]
    assert len(imu) == 400 and imu[-1].ros_msg.orientation_covariance[0] == -1.0


def test_recorder_sigkill_leaves_readable_bag(tmp_path):
    bag = tmp_path / "bag"
    rec = _start_recorder(bag)
    pub = _publisher(100000, 200.0)
    try:
        n_before = _wait_published(pub, 600)       # 3 s of data
        rec.send_signal(signal.SIGKILL)
        rec.wait(10)
    finally:
        pub.send_signal(signal.SIGINT)
        pub.wait(30)
    assert needs_repair(bag)
    vals = [m.angular_velocity.z for _, m in messages_by_topic(bag, ["/quad/imu"])["/quad/imu"]]   # repairs
    # chunks close every 0.5 s: at most ~0.5 s (+ delivery) of the newest data is lost, nothing before it
    assert len(vals) >= n_before - 200 * 0.5 - 50
    assert vals == [float(i) for i in range(len(vals))]
