"""The station attached to ``flightwind replay BAG``: the replayed series advance in the station's state.

The station's ROS side (``StationNode``, without the page) runs in this process on the session's domain;
``flightwind replay`` runs as a process of its own (stopped by PID) on a bag written here: /quad/odometry at
50 Hz with z = 1 + 0.1 t and /grid/measurements at 20 Hz with v_rms = 1 - 0.01 t. Checked: the simulated time
the station shows advances with the bag's stamps, and the stored points are the recorded values at their
recorded times (nothing re-timed or re-scaled on the way).
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

rclpy = pytest.importorskip("rclpy")

DURATION_S = 8.0


def _write_bag(path):
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from flightwind_ros.bag.writer import BagWriter

    w = BagWriter(path, compression="none")
    w.add_topic("/quad/odometry", "nav_msgs/msg/Odometry")
    w.add_topic("/grid/measurements", "sensor_msgs/msg/JointState")
    for k in range(int(DURATION_S * 50) + 1):
        t_ns = k * 20_000_000
        m = Odometry()
        m.header.stamp.sec, m.header.stamp.nanosec = t_ns // 1_000_000_000, t_ns % 1_000_000_000
        m.header.frame_id, m.child_frame_id = "map", "base_link"
        m.pose.pose.position.z = 1.0 + 0.1 * t_ns * 1e-9
        m.pose.pose.orientation.w = 1.0
        w.write("/quad/odometry", serialize_message(m), t_ns)
        if k % 5 == 0:
            g = JointState()
            g.header.stamp = m.header.stamp
            g.name, g.position = ["v_rms_pu", "p_grid_w"], [1.0 - 0.01 * t_ns * 1e-9, 5e6]
            w.write("/grid/measurements", serialize_message(g), t_ns)
    return w.close()


def test_station_follows_a_replayed_bag(tmp_path):
    from rclpy.executors import SingleThreadedExecutor

    from flightwind_ros.nodes.station_node import StationNode

    bag = _write_bag(tmp_path / "bag")
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = StationNode(context=ctx, cli_args=["--ros-args", "-p", "discovery_period_s:=0.2"])
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.pop("PYTEST_CURRENT_TEST", None)
    proc = subprocess.Popen([sys.executable, "-m", "flightwind_ros.cli", "replay", str(bag), "--wait-subscribers", "2"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=env, start_new_session=True)
    seen = []                       # (wall s, simulated time the station shows)
    try:
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and proc.poll() is None:
            ex.spin_once(timeout_sec=0.02)
            if not seen or time.monotonic() - seen[-1][0] > 0.5:
                seen.append((time.monotonic(), node.state.sim_time_s))
        assert proc.poll() == 0, proc.stderr.read().decode()[-2000:]
        for _ in range(20):
            ex.spin_once(timeout_sec=0.02)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
            proc.wait(timeout=20)
        ex.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
    times = [t for _, t in seen]
    # the shown time advanced step by step with the replay (real-time pace: ~0.5 s per 0.5 s of wall time)
    assert times[-1] >= DURATION_S - 0.5, times
    rising = [b > a for a, b in zip(times, times[1:]) if 0.0 < a < DURATION_S - 1.0]
    assert len(rising) >= 8 and all(rising), times
    z = node.state.series.points("quad.z_m")
    v = node.state.series.points("grid.v_rms_pu")
    assert len(z) > 20 and len(v) > 10
    assert z[-1][0] > z[0][0] + 5.0
    assert all(abs(val - (1.0 + 0.1 * t)) < 1e-9 for t, val in z)             # recorded value at recorded time
    assert all(abs(val - (1.0 - 0.01 * t)) < 1e-9 for t, val in v)
    assert node.state.rates.totals["/quad/odometry"] > 300
