"""Attitude PID: identical to core.pid.PID per axis; quaternion error; closed loop on the linear axis model."""
import math

import numpy as np
import pytest

from flightwind_ros.core.pid import PID
from flightwind_ros.core.rotations import from_axis_angle, from_euler
from flightwind_ros.quad.attitude_pid import AttitudePID, quaternion_error
from flightwind_ros.quad.controller import CONTROLLER_SCHEMA


@pytest.mark.parametrize("mode", ["backcalc", "clamp", "none"])
def test_fused_pid_equals_core_pid(mode):
    p = CONTROLLER_SCHEMA.validate({"attitude": {"anti_windup": mode, "max_accel_rad_s2": [30.0, 30.0, 5.0]},
                                    })
    att = AttitudePID({**p, "attitude.gyroscopic_compensation": False}, np.eye(3))
    dt = 1.0 / p["attitude.rate_hz"]
    ref = [PID(p["attitude.kp"][i], p["attitude.ki"][i], p["attitude.kd"][i], dt, p["attitude.tau_d_s"],
               -p["attitude.max_accel_rad_s2"][i], p["attitude.max_accel_rad_s2"][i], anti_windup=mode)
           for i in range(3)]
    rng = np.random.default_rng(0)
    for k in range(2000):
        ang = 0.8 * math.sin(0.01 * k) + 0.05 * rng.standard_normal()   # large errors saturate
        qd = from_euler(ang, -0.5 * ang, 0.2 * ang)
        out = att.step((1, 0, 0, 0), (0, 0, 0), qd)
        e = quaternion_error((1, 0, 0, 0), qd)
        exp = [ref[i].step(e[i]) for i in range(3)]
        assert np.allclose(out, exp, rtol=1e-12, atol=1e-12)


def test_quaternion_error_is_rotation_vector_short_way():
    for axis, ang in [((1, 0, 0), 0.3), ((0, 1, 1), -1.0), ((1, 2, 3), 3.0)]:
        q = from_axis_angle(axis, ang)
        e = np.array(quaternion_error((1, 0, 0, 0), q))
        a = np.asarray(axis, float) / np.linalg.norm(axis)
        assert np.allclose(e, 2 * math.sin(ang / 2) * a, atol=1e-12)
        # q and -q are the same rotation: same error
        assert np.allclose(quaternion_error((1, 0, 0, 0), -q), e, atol=1e-12)


def test_attitude_step_on_linear_axis_model_matches_design():
    """Closed loop: J θ'' = τ with first-order motor lag; the step settles and the overshoot is that of the
    design's phase margin (~48 deg -> < 35 %)."""
    p = CONTROLLER_SCHEMA.validate({})
    J = np.diag([0.02, 0.02, 0.04])
    att = AttitudePID(p, J)
    dt, tau_m = 1e-3, 0.0366
    th, w, tq = 0.0, 0.0, 0.0
    ys = []
    for k in range(3000):
        q = from_euler(th, 0, 0)
        cmd = att.step(q, (w, 0, 0), from_euler(0.2, 0, 0))[0]
        tq += (cmd - tq) * dt / tau_m
        w += tq / J[0, 0] * dt
        th += w * dt
        ys.append(th)
    ys = np.array(ys) / 0.2
    assert abs(ys[-1] - 1) < 0.05          # slow integral tail (zero at ki/kp = 0.2 rad/s)
    assert 0.0 < ys.max() - 1 < 0.35
