"""Small message helpers shared by the nodes (stamps, named vectors); no physics."""
from __future__ import annotations

from builtin_interfaces.msg import Time


def stamp_from_ns(t_ns: int) -> Time:
    """builtin_interfaces/Time of an integer nanosecond time."""
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def ns_from_stamp(stamp) -> int:
    """Integer nanoseconds of a header stamp."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def step_time(t_ns: int, dt_s: float) -> tuple[int, float]:
    """(step index, step time k*dt) of a clock time: the exact float the batch runner uses."""
    dt_ns = int(round(dt_s * 1e9))
    k = (int(t_ns) + dt_ns // 2) // dt_ns
    return k, k * dt_s


def diagnostic(node_name: str, level: int, message: str, values: dict, stamp) -> "DiagnosticArray":
    """DiagnosticArray with one status (key/value strings)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    st = DiagnosticStatus(level=bytes([level]), name=node_name, message=message, hardware_id="flightwind")
    st.values = [KeyValue(key=str(k), value=(f"{v:.6g}" if isinstance(v, float) else str(v))) for k, v in values.items()]
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    arr.status = [st]
    return arr


def named_vector(names: list[str], values: list[float], stamp, frame_id: str = "") -> "JointState":
    """sensor_msgs/JointState used as a stamped named vector (values in ``position``)."""
    from sensor_msgs.msg import JointState

    m = JointState()
    m.header.stamp = stamp
    m.header.frame_id = frame_id
    m.name = list(names)
    m.position = [float(v) for v in values]
    return m
