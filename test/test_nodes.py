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
