"""Nodes: parameters declared from the core schemas with descriptors; bad files stop them clearly."""
import os
import subprocess
import sys

import pytest
import yaml

from flightwind_ros.graph.scenario import OUR_NODES, node_class

NODES = sorted(OUR_NODES)


def _bad_value(cls):
    """A (parameter, value) the node's schema rejects, and the parameter name to expect in the message."""
    for p in cls.full_schema().params:
        if p.kind is float and not p.is_array and p.min is not None:
            return p.name, p.min - 1.0
    for p in cls.full_schema().params:
        if p.choices:
            return p.name, "no_such_choice"
    raise AssertionError(f"{cls.NODE_NAME}: no bounded parameter to test")


def _available(name):
    try:
        node_class(name)
        return True
    except ImportError:
        return False


@pytest.mark.parametrize("name", NODES)
def test_bad_parameter_file_stops_node_with_message(name, tmp_path):
    if not _available(name):
        pytest.skip(f"{name}: its core is not there yet")
    cls = node_class(name)
    key, value = _bad_value(cls)
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump({"/**": {"ros__parameters": {key: value}}}))
    proc = subprocess.run([sys.executable, "-m", f"flightwind_ros.nodes.{name}", "--ros-args", "--params-file", str(f)],
                          capture_output=True, text=True, timeout=120, env=dict(os.environ))
    assert proc.returncode == 2, proc.stderr[-2000:]
    err = proc.stderr
    assert "configuration error" in err and key in err and str(f) in err
    assert "Traceback" not in err


@pytest.mark.parametrize("name", NODES)
def test_unknown_parameter_rejected(name):
    if not _available(name):
        pytest.skip(f"{name}: its core is not there yet")
    from flightwind_ros.core.params import ConfigError

    with pytest.raises(ConfigError, match="unknown parameter"):
        node_class(name).full_schema().validate({"no_such_parameter_xyz": 1.0})


def test_descriptors_ranges_and_int_for_float(tmp_path):
    """Descriptors carry description, unit and range; an int in the file for a double is accepted."""
    import rclpy
    from rcl_interfaces.msg import ParameterType

    from flightwind_ros.nodes.trajectory import TrajectoryNode

    f = tmp_path / "p.yaml"
    f.write_text("/**:\n  ros__parameters:\n    rate_hz: 125\n    trajectory:\n      altitude_m: 2\n")
    rclpy.init(args=[])
    try:
        node = TrajectoryNode(cli_args=["--ros-args", "--params-file", str(f)], autostart=False)
        try:
            assert node.get_parameter("rate_hz").value == 125.0
            assert node.get_parameter("rate_hz").type_ == rclpy.parameter.Parameter.Type.DOUBLE
            assert node.params["trajectory.altitude_m"] == 2.0
            d = node.describe_parameter("rate_hz")
            assert d.type == ParameterType.PARAMETER_DOUBLE and d.read_only
            assert "Hz" in d.description and d.floating_point_range[0].from_value == 0.1
            assert d.floating_point_range[0].to_value == 2000.0
            d = node.describe_parameter("trajectory.preset")
            assert "figure8" in d.additional_constraints
        finally:
            node.destroy_node()
    finally:
        rclpy.shutdown()


def _odometry(frame_id, child, values):
    from nav_msgs.msg import Odometry

    o = Odometry()
    o.header.frame_id, o.child_frame_id = frame_id, child
    o.header.stamp.sec, o.header.stamp.nanosec = 12, 345_678_901
    pp, tw = o.pose.pose, o.twist.twist
    (pp.position.x, pp.position.y, pp.position.z, pp.orientation.x, pp.orientation.y, pp.orientation.z,
     pp.orientation.w, tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z) = values
    o.pose.covariance = [float(i) for i in range(36)]
    o.twist.covariance = [-float(i) for i in range(36)]
    return o


# frame ids of every length mod 8: the readers' alignment (XCDR1, relative to the encapsulation) is exercised
FRAMES = ["", "m", "ab", "map", "base", "odom_", "base_l", "base_li", "base_link"]


@pytest.mark.parametrize("frame_id", FRAMES)
def test_raw_readers_equal_rclpy_deserialisation(frame_id):
    """The hot-path raw CDR readers return exactly what rclpy's deserialisation gives (bit for bit)."""
    import random

    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import BatteryState, Imu, JointState

    from flightwind_ros.nodes import msg_util as mu

    rng = random.Random(len(frame_id))
    for child in FRAMES[::3]:
        vals = [rng.uniform(-1e3, 1e3) for _ in range(13)]
        raw = serialize_message(_odometry(frame_id, child, vals))
        o = deserialize_message(raw, type(_odometry("", "", vals)))
        got = mu.read_odometry(raw)
        assert got[0] == mu.ns_from_stamp(o.header.stamp) and list(got[1:]) == vals
    imu = Imu()
    imu.header.frame_id = frame_id
    imu.header.stamp.sec = 3
    imu.orientation_covariance[0] = -1.0
    imu.angular_velocity.x, imu.angular_velocity.y, imu.angular_velocity.z = 0.1, -0.2, 0.3
    imu.linear_acceleration.x, imu.linear_acceleration.y, imu.linear_acceleration.z = 1.5, -2.5, 9.80665
    assert mu.read_imu(serialize_message(imu)) == (3_000_000_000, 0.0, 0.0, 0.0, 1.0, 0.1, -0.2, 0.3, 1.5, -2.5,
                                                  9.80665)
    b = BatteryState(voltage=15.123, current=7.0)
    b.header.frame_id = frame_id
    raw = serialize_message(b)
    assert mu.read_battery_voltage(raw)[1] == float(deserialize_message(raw, BatteryState).voltage)  # float32
    for pos in ([], [1.0], [1.0, 2.0, 3.0]):
        j = JointState(name=["rotor_0", frame_id, "r"], position=pos, effort=[0.1, 0.25, 1.0])
        j.header.frame_id = frame_id
        assert mu.read_joint_effort(serialize_message(j))[1] == (0.1, 0.25, 1.0)
    assert mu.read_joint_effort(serialize_message(JointState(name=["a"])))[1] == ()
    v = Vector3Stamped()
    v.header.frame_id = frame_id
    v.vector.x, v.vector.y, v.vector.z = 3.25, -1.0, 1e-300
    assert mu.read_vector3_stamped(serialize_message(v))[1:] == (3.25, -1.0, 1e-300)


def test_raw_reader_rejects_non_cdr():
    from flightwind_ros.nodes.msg_util import CdrError, read_odometry

    with pytest.raises(CdrError):
        read_odometry(b"\x00\x00\x00\x00" + bytes(40))   # big-endian encapsulation: not what rclpy writes
