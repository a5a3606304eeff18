"""Unit quaternions (scalar first, ``wxyz``) and rotation matrices.

Convention: a quaternion ``q`` maps body FLU coordinates to world ENU,
``v_world = rotate(q, v_body) = q ⊗ (0, v_body) ⊗ q*`` (Hamilton product).
The matrix of the same rotation is ``R = to_matrix(q)`` with ``v_world = R @ v_body``.

Euler angles (ZYX: yaw ψ about world z, then pitch θ about the new y, then roll φ
about the body x) are for display and configuration only; the dynamics never use them.
"""
from __future__ import annotations

import math

import numpy as np

IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


def mul(p, q) -> np.ndarray:
    """Hamilton product ``p ⊗ q`` of two wxyz quaternions."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array([
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ])


def conj(q) -> np.ndarray:
    """Conjugate (the inverse rotation for a unit quaternion)."""
    return np.array([q[0], -q[1], -q[2], -q[3]], dtype=float)


def normalize(q) -> np.ndarray:
    """``q / |q|``; raises ValueError for a zero or non-finite quaternion."""
    q = np.asarray(q, dtype=float)
    n = math.sqrt(float(q @ q))
    if not math.isfinite(n) or n == 0.0:
        raise ValueError(f"cannot normalise quaternion {q.tolist()}")
    return q / n


def rotate(q, v) -> np.ndarray:
    """Rotate 3-vector ``v`` (body) by unit quaternion ``q`` into the world frame."""
    w, x, y, z = q
    vx, vy, vz = v
    # v' = v + 2w (u × v) + 2 u × (u × v), u = (x, y, z)
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return np.array([
        vx + w * tx + (y * tz - z * ty),
        vy + w * ty + (z * tx - x * tz),
        vz + w * tz + (x * ty - y * tx),
    ])


def rotate_inverse(q, v) -> np.ndarray:
    """Rotate world vector ``v`` into the body frame (``R.T @ v``)."""
    return rotate(conj(q), v)


def world_to_body_xyz(qw: float, qx: float, qy: float, qz: float, vx: float, vy: float, vz: float) -> tuple:
    """R(q)^T v of a world vector, in scalar arithmetic (q = body -> world, wxyz): the body-frame twist of
    ``nav_msgs/Odometry`` (REP 105). The batch runner reads velocities through this and
    :func:`body_to_world_xyz`, as the graph's controller does, so both get the same floats."""
    return (
        (1 - 2 * (qy * qy + qz * qz)) * vx + 2 * (qx * qy + qw * qz) * vy + 2 * (qx * qz - qw * qy) * vz,
        2 * (qx * qy - qw * qz) * vx + (1 - 2 * (qx * qx + qz * qz)) * vy + 2 * (qy * qz + qw * qx) * vz,
        2 * (qx * qz + qw * qy) * vx + 2 * (qy * qz - qw * qx) * vy + (1 - 2 * (qx * qx + qy * qy)) * vz,
    )


def body_to_world_xyz(qw: float, qx: float, qy: float, qz: float, bx: float, by: float, bz: float) -> tuple:
    """R(q) b of a body vector, in scalar arithmetic (q = body -> world, wxyz)."""
    return (
        (1 - 2 * (qy * qy + qz * qz)) * bx + 2 * (qx * qy - qw * qz) * by + 2 * (qx * qz + qw * qy) * bz,
        2 * (qx * qy + qw * qz) * bx + (1 - 2 * (qx * qx + qz * qz)) * by + 2 * (qy * qz - qw * qx) * bz,
        2 * (qx * qz - qw * qy) * bx + 2 * (qy * qz + qw * qx) * by + (1 - 2 * (qx * qx + qy * qy)) * bz,
    )


def velocity_as_odometry_reads(q, v) -> tuple:
    """World velocity ``v`` after the round trip through the body-frame twist of an Odometry message."""
    qw, qx, qy, qz = (float(c) for c in q)
    return body_to_world_xyz(qw, qx, qy, qz, *world_to_body_xyz(qw, qx, qy, qz, *(float(c) for c in v)))


def to_matrix(q) -> np.ndarray:
    """3×3 rotation matrix (body -> world) of unit quaternion ``q``."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def from_matrix(m) -> np.ndarray:
    """Unit quaternion (w >= 0) of a rotation matrix (Shepperd's method, stable for all angles)."""
    m = np.asarray(m, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = normalize(q)
    return -q if q[0] < 0 else q


def from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> np.ndarray:
    """Quaternion of ZYX Euler angles (yaw, then pitch, then roll)."""
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return np.array([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ])


def to_euler(q) -> np.ndarray:
    """ZYX Euler angles ``(roll, pitch, yaw)`` in rad, for display only (singular at pitch = ±90°)."""
    w, x, y, z = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    sp = max(-1.0, min(1.0, 2 * (w * y - z * x)))
    pitch = math.asin(sp)
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


def from_axis_angle(axis, angle_rad: float) -> np.ndarray:
    """Quaternion of a rotation by ``angle_rad`` about unit ``axis``."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    s = math.sin(0.5 * angle_rad)
    return np.array([math.cos(0.5 * angle_rad), a[0] * s, a[1] * s, a[2] * s])


def yaw_of(q) -> float:
    """Heading (rad, ENU: 0 = body x along east, CCW positive) of the body x axis."""
    w, x, y, z = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def angle_between(p, q) -> float:
    """Rotation angle (rad, in [0, π]) taking ``p`` to ``q``."""
    d = mul(conj(p), q)
    return 2.0 * math.atan2(math.sqrt(d[1] * d[1] + d[2] * d[2] + d[3] * d[3]), abs(d[0]))


def derivative(q, omega_body) -> np.ndarray:
    """``q̇ = ½ q ⊗ (0, ω_body)`` for body angular rate ``omega_body`` (rad/s, FLU)."""
    return 0.5 * mul(q, (0.0, omega_body[0], omega_body[1], omega_body[2]))


def exp_body(q, omega_body, dt_s: float) -> np.ndarray:
    """Exact attitude after rotating at constant body rate for ``dt_s``: ``q ⊗ exp(½ ω dt)``."""
    w = np.asarray(omega_body, dtype=float)
    n = float(np.linalg.norm(w))
    if n * dt_s < 1e-12:
        return normalize(q)
    return normalize(mul(q, from_axis_angle(w / n, n * dt_s)))
