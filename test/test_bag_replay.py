"""flightwind replay: a recorded bag is published back on its topics with /clock (real rclpy, loopback DDS)."""
import subprocess
import sys
import time

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

pytestmark = pytest.mark.ros


def test_replay_publishes_every_message_with_clock(tmp_path):
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock

    from flightwind_ros.analysis.series_to_bag import write_series_bag
    from analysis_helpers import quad_run

    t, q = quad_run(duration_s=2.0)
    bag = write_series_bag(tmp_path / "bag", t, quad={"pos_m": q["pos_m"], "ref_pos_m": q["ref_pos_m"]},
                           run_info={"scenario": {"name": "replay"}}, rates={"/quad/odometry": 100.0})
    rclpy.init()
    node = rclpy.create_node("replay_probe")
    got, clocks = [], []
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node.create_subscription(Odometry, "/quad/odometry", lambda m: got.append(m), qos)
    node.create_subscription(Clock, "/clock", lambda m: clocks.append(m.clock.sec + 1e-9 * m.clock.nanosec), qos)
    proc = subprocess.Popen([sys.executable, "-m", "flightwind_ros.cli", "replay", str(bag), "--rate", "4",
                             "--topics", "/quad/odometry", "--wait-subscribers", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        t_end = time.monotonic() + 60
        while proc.poll() is None and time.monotonic() < t_end:
            rclpy.spin_once(node, timeout_sec=0.05)
        for _ in range(40):  # drain what is still queued
            rclpy.spin_once(node, timeout_sec=0.02)
        assert proc.returncode == 0, proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
        node.destroy_node()
        rclpy.try_shutdown()
    assert len(got) == 200  # 2 s at 100 Hz, every message
    xs = np.array([m.pose.pose.position.x for m in got])
    np.testing.assert_allclose(xs, q["pos_m"][::5, 0], atol=1e-12)  # same data, same order
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in got])
    assert np.all(np.diff(stamps) > 0)
    assert len(clocks) >= 190 and clocks[-1] == pytest.approx(stamps[-1], abs=1e-6)  # /clock follows the bag time


def test_replay_of_a_non_bag_is_a_clear_error(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_text("nope")
    proc = subprocess.run([sys.executable, "-m", "flightwind_ros.cli", "replay", str(p)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr and "not a bag" in proc.stderr
