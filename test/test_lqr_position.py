"""LQR position loop: gain from the Riccati equation, eigenvalue bound, attitude from the thrust vector."""
import numpy as np
import pytest
from scipy.linalg import solve_continuous_are

from flightwind_ros.core.params import ConfigError
from flightwind_ros.core.rotations import to_matrix
from flightwind_ros.quad import lqr_position as L
from flightwind_ros.quad.controller import CONTROLLER_SCHEMA, load_controller_params


def test_gain_equals_care_solution():
    p = load_controller_params()
    d = L.design(p)
    a, b, q, r = d["A"], d["B"], d["Q"], d["R"]
    P = solve_continuous_are(a, b, q, r)
    assert np.allclose(d["K"], np.linalg.solve(r, b.T @ P), rtol=1e-8, atol=1e-10)
    assert np.all(np.linalg.eigvals(a - b @ d["K"]).real <= p["position.max_real_part"])
    # double integrator with integral: kp² = ... the 1-axis CARE gives ki = sqrt(q_i / r) exactly
    ki_x = d["axis_gains"][0][0]
    assert ki_x == pytest.approx(np.sqrt(p["position.q_integral"][0] / p["position.r_acceleration"][0]), rel=1e-9)


def test_eigenvalue_bound_rejects_slow_design():
    p = CONTROLLER_SCHEMA.validate({"position": {"max_real_part": -3.0}})
    with pytest.raises(ConfigError, match="closed-loop eigenvalue with real part"):
        L.design(p)


@pytest.mark.parametrize("z,yaw", [((0.1, 0, 1), 0.0), ((0, -0.2, 1), 1.0), ((0.3, 0.2, 0.9), -2.5),
                                   ((-0.6, 0.1, 0.2), 3.0)])
def test_quat_from_z_yaw_has_that_body_z(z, yaw):
    z = np.array(z) / np.linalg.norm(z)
    R = to_matrix(L.quat_from_z_yaw(*z, yaw))
    assert np.allclose(R[:, 2], z, atol=1e-12)
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-12)
    # body y is perpendicular to the heading direction (body x in the plane of z and the heading)
    assert R[:, 1] @ np.array([np.cos(yaw), np.sin(yaw), 0]) == pytest.approx(0, abs=1e-12)


def test_tilt_limit_and_thrust_saturation():
    p = load_controller_params()
    c = L.LQRPositionController(p, 1.2, 9.80665, max_total_thrust_n=30.0)
    thrust, qd = c.step((10.0, 0, 1.5), (0, 0, 0), (1, 0, 0, 0), (0, 0, 1.5), (0, 0, 0), (0, 0, 0), 0.0)
    bz = to_matrix(qd)[:, 2]
    assert np.degrees(np.arccos(bz[2])) == pytest.approx(p["position.max_tilt_deg"], abs=1e-6)
    assert c.saturated
    thrust, qd = c.step((0, 0, -20.0), (0, 0, 0), (1, 0, 0, 0), (0, 0, 1.5), (0, 0, 0), (0, 0, 0), 0.0)
    assert thrust == pytest.approx(p["position.thrust_margin"] * 30.0)


def test_braking_curve_limits_closing_speed_and_keeps_lqr_law_for_small_errors():
    """Kinematics: from v = sqrt(2 a d) a constant deceleration a stops in exactly d. At that speed toward a far
    reference the proportional and derivative terms cancel (no further acceleration); small errors keep K."""
    p = load_controller_params()
    m, g = 1.2, 9.80665
    c = L.LQRPositionController(p, m, g, max_total_thrust_n=34.0)
    ki, kp, kd = c.gains[2]
    f = p["position.braking_fraction"]
    a_brake = f * (g - c.f_min / m)                   # climbing: braked by cutting thrust to f_min
    v = np.sqrt(2 * a_brake * 10.0)
    c.step((0, 0, 1.5), (0, 0, v), (1, 0, 0, 0), (0, 0, 11.5), (0, 0, 0), (0, 0, 0), 0.0)
    assert c.a_cmd[2] == pytest.approx(0.0, abs=1e-9)
    assert c.integral[2] == 0.0                        # frozen on the curve (clamp mode)
    c.reset()
    c.step((0, 0, 1.4), (0, 0, 0.1), (1, 0, 0, 0), (0, 0, 1.5), (0, 0, 0), (0, 0, 0), 0.0)
    assert c.a_cmd[2] == pytest.approx(-kp * (-0.1) - kd * 0.1, rel=1e-12)
    # horizontal: one vector limit along the error direction, a_avail = g tan(max_tilt)
    c.reset()
    a_h = f * g * np.tan(np.radians(p["position.max_tilt_deg"]))
    e = np.array([3.0, 4.0])                           # |e| = 5 m
    vh = -np.sqrt(2 * a_h * 5.0) * e / 5.0             # closing at the curve speed
    c.step((e[0], e[1], 1.5), (vh[0], vh[1], 0), (1, 0, 0, 0), (0, 0, 1.5), (0, 0, 0), (0, 0, 0), 0.0)
    assert np.allclose(c.a_cmd[0:2], 0.0, atol=1e-9)
