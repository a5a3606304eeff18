"""Small message helpers shared by the nodes (stamps, named vectors, raw CDR readers); no physics.

Raw readers: the hot-path subscriptions take the CDR bytes (``raw=True``) and read the few fields they
use with :func:`struct.unpack_from` at offsets computed from the message layout (XCDR1, OMG DDS-XTypes
7.4.3: 4-byte encapsulation header, then every primitive aligned to its size relative to the end of
that header; strings and sequences are a uint32 count followed by the elements). rclpy's
deserialisation builds the whole message tree as Python objects: measured here 92 µs for an
``Odometry`` (two 36-element covariance arrays), 88 µs for a ``BatteryState``, 49 µs for an ``Imu``,
against a few µs for the readers. The values are the same IEEE doubles (test_nodes.py compares every
reader with rclpy's deserialisation), so lockstep runs give the same bytes either way.
"""
from __future__ import annotations

import struct

from builtin_interfaces.msg import Time

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iII")          # header.stamp.sec, .nanosec, frame_id length
_D3 = struct.Struct("<3d")
_POSE_TWIST = struct.Struct("<7d288x6d")   # pose (position, orientation xyzw), 36 covariances, twist
_IMU = struct.Struct("<4d72x3d72x3d")      # orientation xyzw, cov[9], angular velocity, cov[9], accel
_F32 = struct.Struct("<f")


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


# ----------------------------------------------------------------------------- raw CDR readers
class CdrError(ValueError):
    """Bytes that are not a little-endian XCDR1 message of the expected layout."""


def _check(buf) -> None:
    if len(buf) < 16 or buf[0] != 0 or buf[1] != 1:
        raise CdrError(f"not little-endian CDR (encapsulation {bytes(buf[:4]).hex()})")


def _align(off: int, n: int) -> int:
    """``off`` (absolute) rounded up to a multiple of ``n`` counted from the end of the 4-byte encapsulation."""
    return off + (-(off - 4)) % n


def _skip_string(buf, off: int) -> int:
    off = _align(off, 4)
    return off + 4 + _U32.unpack_from(buf, off)[0]


def _header(buf) -> tuple[int, int]:
    """(stamp ns, offset after frame_id) of a message that starts with std_msgs/Header."""
    _check(buf)
    sec, nsec, n = _STAMP.unpack_from(buf, 4)
    return sec * 1_000_000_000 + nsec, 16 + n


def read_odometry(buf) -> tuple:
    """nav_msgs/Odometry -> (stamp ns, px, py, pz, qx, qy, qz, qw, vx, vy, vz, wx, wy, wz).

    Position world (``header.frame_id``), orientation quaternion as in the message (x, y, z, w),
    twist linear/angular as in the message (``child_frame_id``)."""
    t_ns, off = _header(buf)
    off = _align(_skip_string(buf, off), 8)
    return (t_ns, *_POSE_TWIST.unpack_from(buf, off))


def read_stamp(buf) -> int:
    """Header stamp (ns) of any message that starts with std_msgs/Header."""
    return _header(buf)[0]


def read_imu(buf) -> tuple:
    """sensor_msgs/Imu -> (stamp ns, qx, qy, qz, qw, gx, gy, gz, ax, ay, az)."""
    t_ns, off = _header(buf)
    return (t_ns, *_IMU.unpack_from(buf, _align(off, 8)))


def read_battery_voltage(buf) -> tuple[int, float]:
    """sensor_msgs/BatteryState -> (stamp ns, voltage V) (float32 in the message)."""
    t_ns, off = _header(buf)
    return t_ns, _F32.unpack_from(buf, _align(off, 4))[0]


def read_vector3_stamped(buf) -> tuple:
    """geometry_msgs/Vector3Stamped -> (stamp ns, x, y, z)."""
    t_ns, off = _header(buf)
    return (t_ns, *_D3.unpack_from(buf, _align(off, 8)))


def read_joint_effort(buf) -> tuple[int, tuple]:
    """sensor_msgs/JointState -> (stamp ns, effort values) (names, positions, velocities skipped)."""
    t_ns, off = _header(buf)
    off = _align(off, 4)
    n_names = _U32.unpack_from(buf, off)[0]
    off += 4
    for _ in range(n_names):
        off = _skip_string(buf, off)
    for _ in range(2):                      # position, velocity
        off = _align(off, 4)
        n = _U32.unpack_from(buf, off)[0]
        off = _align(off + 4, 8) + 8 * n if n else off + 4
    off = _align(off, 4)
    n = _U32.unpack_from(buf, off)[0]
    off += 4
    if not n:
        return t_ns, ()
    off = _align(off, 8)
    return t_ns, struct.unpack_from(f"<{n}d", buf, off)
