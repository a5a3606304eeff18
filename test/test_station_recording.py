"""Live parameter changes recorded in the bag (real time and lockstep) and shown by the report.

Facts checked: a change set through a node's standard parameter service is published on /parameter_events
(rcl_interfaces/msg/ParameterEvent) and recorded once, at simulated time under lockstep (the loop's clock);
declarations at start-up are not changes and are not recorded; the report's table gives time, node,
parameter and old -> new, the old value being the one the run started with (run_info).
"""
from __future__ import annotations

import json

import pytest

rclpy = pytest.importorskip("rclpy")


@pytest.fixture()
def ctx():
    c = rclpy.Context()
    rclpy.init(context=c)
    yield c
    rclpy.try_shutdown(context=c)


def _run_info(tmp_path, target):
    path = tmp_path / "run_info.json"
    path.write_text(json.dumps({"name": "param-test", "nodes": {
        "trajectory": {"executable": "trajectory", "params": {"command.target_m": target}}}}))
    return path


def _recorder(ctx, bag, run_info, autostart: bool):
    from flightwind_ros.nodes.bag_recorder import BagRecorder

    return BagRecorder(context=ctx, autostart=autostart, cli_args=[
        "--ros-args", "-p", f"bag_path:={bag}", "-p", f"run_info_file:={run_info}", "-p", "discover:=false",
        "-p", "compression:=none"])


def _events(bag):
    from flightwind_ros.bag.reader import read_messages

    return [(t, m) for _, t, m in read_messages(bag, ["/parameter_events"])]


def _odometry(t_ns: int, z: float) -> bytes:
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message

    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec = t_ns // 1_000_000_000, t_ns % 1_000_000_000
    m.pose.pose.position.z = z
    m.pose.pose.orientation.w = 1.0
    return serialize_message(m)


def test_real_time_recorder_keeps_changes_set_through_the_service(ctx, tmp_path):
    from rcl_interfaces.srv import SetParameters
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from flightwind_ros.analysis.bag_reader import load_bag
    from flightwind_ros.analysis.parameter_changes import read_parameter_changes
    from flightwind_ros.nodes.trajectory import TrajectoryNode

    bag = tmp_path / "bag"
    rec = _recorder(ctx, bag, _run_info(tmp_path, [0.0, 0.0, 1.0]), autostart=True)
    traj = TrajectoryNode(context=ctx, autostart=False)
    probe = rclpy.create_node("probe", context=ctx)       # its own declarations: not changes
    ex = SingleThreadedExecutor(context=ctx)
    for n in (rec, traj, probe):
        ex.add_node(n)
    try:
        cli = probe.create_client(SetParameters, "/quad/trajectory/set_parameters")
        assert cli.wait_for_service(timeout_sec=10.0)
        for value in ([1.0, 2.0, 3.0], [-1.0, 0.5, 2.0], [1e6, 0.0, 0.0]):   # the last one is out of range
            fut = cli.call_async(SetParameters.Request(parameters=[
                Parameter("command.target_m", value=value).to_parameter_msg()]))
            ex.spin_until_future_complete(fut, timeout_sec=10.0)
        assert not fut.result().results[0].successful
        for _ in range(50):
            ex.spin_once(timeout_sec=0.02)
    finally:
        ex.shutdown()
        rec.finish()
        for n in (probe, traj, rec):
            n.destroy_node()
    ev = _events(bag)
    assert [list(m.changed_parameters[0].value.double_array_value) for _, m in ev] == [[1.0, 2.0, 3.0],
                                                                                      [-1.0, 0.5, 2.0]]
    assert {m.node for _, m in ev} == {"/quad/trajectory"}
    rows = read_parameter_changes(load_bag(bag, progress=False))
    assert [(r["node"], r["parameter"], r["old"], r["new"]) for r in rows] == [
        ("/quad/trajectory", "command.target_m", [0.0, 0.0, 1.0], [1.0, 2.0, 3.0]),
        ("/quad/trajectory", "command.target_m", [1.0, 2.0, 3.0], [-1.0, 0.5, 2.0])]


def test_lockstep_records_changes_at_simulated_time_and_the_report_shows_them(ctx, tmp_path):
    """Composed as under lockstep (clocks set by the loop, no executor): the change is published on
    /parameter_events (a listener hears it) and recorded at the loop's simulated time; the report lists it
    and marks it on the timeline."""
    from rcl_interfaces.msg import ParameterEvent
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.time import Time

    from flightwind_ros.analysis.analyze import analyze_bag
    from flightwind_ros.graph.lockstep import record_parameter_events
    from flightwind_ros.nodes.trajectory import TrajectoryNode

    bag = tmp_path / "bag"
    rec = _recorder(ctx, bag, _run_info(tmp_path, [0.0, 0.0, 1.0]), autostart=False)
    traj = TrajectoryNode(context=ctx, autostart=False)
    heard = []
    listener = rclpy.create_node("listener", context=ctx)
    listener.create_subscription(ParameterEvent, "/parameter_events",
                                 lambda m: heard.append(m) if m.changed_parameters else None, 10)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(listener)
    nodes = [traj, rec]
    try:
        for n in nodes:
            c = n.get_clock()
            c._set_ros_time_is_active(True)
            c.set_ros_time_override(Time(nanoseconds=0, clock_type=c.clock_type))
        assert record_parameter_events(nodes) == 1
        for n in nodes:
            n._begin()
        t_change = 3_500_000_000
        for k in range(0, 6_000_000_001, 100_000_000):     # 6 s of "odometry" at 10 Hz, a change at 3.5 s
            for n in nodes:
                c = n.get_clock()
                c.set_ros_time_override(Time(nanoseconds=k, clock_type=c.clock_type))
            if k == 0:
                rec.writer.add_topic("/quad/odometry", "nav_msgs/msg/Odometry")
            rec.writer.write("/quad/odometry", _odometry(k, 1.0 + k * 1e-10), k)
            if k == t_change:
                assert traj.set_parameters([Parameter("command.target_m", value=[1.0, 2.0, 3.0])])[0].successful
        deadline = 200
        while not heard and deadline:
            ex.spin_once(timeout_sec=0.05)
            deadline -= 1
    finally:
        rec.finish()
        ex.shutdown()
        for n in (listener, traj, rec):
            n.destroy_node()
    assert heard and list(heard[0].changed_parameters[0].value.double_array_value) == [1.0, 2.0, 3.0]
    ev = _events(bag)
    assert len(ev) == 1
    log_ns, m = ev[0]
    assert log_ns == t_change and (m.stamp.sec, m.stamp.nanosec) == (3, 500_000_000)   # simulated time
    res = analyze_bag(bag, tmp_path / "report", progress=False)
    assert res["parameter_changes"] == [{"t_s": 3.5, "node": "/quad/trajectory", "parameter": "command.target_m",
                                         "old": [0.0, 0.0, 1.0], "new": [1.0, 2.0, 3.0], "deleted": False}]
    text = (tmp_path / "report" / "report.html").read_text()
    assert "<h2>Parameter changes</h2>" in text
    assert "command.target_m</td><td>[0, 0, 1] → [1, 2, 3]" in text and "3.500" in text
    assert "figures/parameter_changes.png" in json.dumps(res["figures"])
