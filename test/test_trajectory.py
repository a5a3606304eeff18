"""B-spline references: interpolation, derivatives against analytic curves, Frenet frame, feasibility, retiming."""
import math

import numpy as np
import pytest

from flightwind_ros.quad import trajectory as T


def test_waypoint_spline_interpolates_and_is_c2():
    t = [0, 1, 2, 3, 4]
    pts = [[0, 0, 1], [1, 1, 1.5], [2, 0, 2], [3, -1, 1.5], [4, 0, 1]]   # the seed's control points, lifted
    tr = T.Trajectory.from_waypoints(t, pts)
    assert np.allclose(tr.sample(np.array(t, float)).position_m, pts, atol=1e-12)
    # C²: acceleration continuous across every knot (left/right limits agree)
    for tk in tr.position.t[6:-6]:
        a_l = tr.sample(tk - 1e-7).acceleration_m_s2
        a_r = tr.sample(tk + 1e-7).acceleration_m_s2
        assert np.allclose(a_l, a_r, atol=1e-4)
    s0, s1 = tr.sample(0.0), tr.sample(4.0)
    assert np.allclose(s0.velocity_m_s, 0, atol=1e-12) and np.allclose(s1.acceleration_m_s2, 0, atol=1e-9)


def test_circle_matches_analytic_kinematics_and_frenet_frame():
    R, v = 2.0, 2.0
    tr = T.circle(radius_m=R, speed_m_s=v, laps=2, ramp_s=2.0)
    ts = np.linspace(4.0, 8.0, 41)   # cruise segment
    s = tr.sample(ts)
    r = np.linalg.norm(s.position_m[:, :2], axis=1)
    assert np.allclose(r, R, atol=2e-4)
    assert np.allclose(np.linalg.norm(s.velocity_m_s, axis=1), v, rtol=1e-3)
    assert np.allclose(np.linalg.norm(s.acceleration_m_s2, axis=1), v * v / R, rtol=5e-3)   # centripetal v²/R
    assert np.allclose(s.curvature_1_m, 1 / R, rtol=2e-3)
    # normal points to the centre, binormal up (counter-clockwise)
    inward = -s.position_m[:, :2] / r[:, None]
    assert np.allclose(s.normal[:, :2], inward, atol=5e-3)
    assert np.allclose(s.binormal, [0, 0, 1], atol=1e-3)
    assert np.allclose(np.einsum("ij,ij->i", s.tangent, s.normal), 0, atol=1e-9)


def test_thrust_axis_angular_acceleration_matches_finite_differences():
    tr = T.figure8(period_s=5.0)
    ts = np.linspace(3, 6, 7)
    s = tr.sample(ts)
    alpha = T.thrust_axis_angular_acceleration(s.acceleration_m_s2, s.jerk_m_s3, s.snap_m_s4)
    h = 1e-3

    def zaxis(t):
        a = tr.sample(t).acceleration_m_s2.copy()
        a[2] += T.G
        return a / np.linalg.norm(a)

    for t, al in zip(ts, alpha):
        zdd = (zaxis(t + h) - 2 * zaxis(t) + zaxis(t - h)) / h ** 2
        assert al == pytest.approx(np.linalg.norm(np.cross(zaxis(t), zdd)), rel=1e-3, abs=1e-6)


def test_too_fast_figure8_is_rejected_naming_limit_value_and_time():
    fast = T.figure8(period_s=2.0)
    with pytest.raises(T.InfeasibleTrajectoryError) as exc:
        fast.check_feasible()
    e = exc.value
    assert e.limit == "acceleration" and e.value > 3 * T.G and 0 < e.time_s < fast.t_end_s
    assert "acceleration" in str(e) and "29.42" in str(e) and "t =" in str(e)


def test_retimed_figure8_passes_and_keeps_the_path():
    fast = T.figure8(period_s=2.0)
    slow, scale = fast.make_feasible()
    assert scale > 1.0
    rep = slow.check_feasible()       # does not raise
    assert rep["acceleration"][0] <= 3 * T.G
    assert rep["angular_acceleration"][0] <= math.radians(200) * (1 + 1e-9)
    # just above the boundary: the slightly faster one is infeasible (minimal scale)
    assert not fast.retimed(scale * 0.99).is_feasible()
    # same geometric path, slower: position at t*scale equals the original at t; velocity / scale
    t = np.linspace(0.5, 5, 10)
    a, b = fast.sample(t), slow.sample(t * scale)
    assert np.allclose(a.position_m, b.position_m, atol=1e-12)
    assert np.allclose(a.velocity_m_s / scale, b.velocity_m_s, atol=1e-9)
    assert np.allclose(a.acceleration_m_s2 / scale ** 2, b.acceleration_m_s2, atol=1e-9)


def test_curvature_limit_catches_tight_turn():
    tr = T.circle(radius_m=0.5, speed_m_s=3.0, laps=1, ramp_s=1.0)   # v²/R = 18 m/s²
    lim = T.KinematicLimits(max_acceleration_m_s2=100, max_angular_acceleration_rad_s2=1e4,
                            max_lateral_acceleration_m_s2=10.0)
    with pytest.raises(T.InfeasibleTrajectoryError, match="lateral_acceleration"):
        tr.check_feasible(lim)


def test_minimum_jerk_step_and_ideal_step():
    s = T.step((0, 0, 1), (1, 0, 2), step_time_s=1.0, transition_s=2.0, duration_s=5.0)
    x = s.sample(np.array([0.5, 2.0, 3.5])).position_m
    assert np.allclose(x[0], [0, 0, 1], atol=1e-9) and np.allclose(x[1], [0.5, 0, 1.5], atol=1e-9)
    assert np.allclose(x[2], [1, 0, 2], atol=1e-9)
    assert s.sample(2.0).velocity_m_s[0] == pytest.approx(15 / 8 / 2.0, rel=1e-6)   # smoothstep peak 1.875/T
    ideal = T.step(transition_s=0.0)
    assert np.allclose(ideal.sample(0.99).position_m, [0, 0, 1]) and ideal.check_feasible() == {}


def test_bad_waypoints_give_config_error():
    from flightwind_ros.core.params import ConfigError

    with pytest.raises(ConfigError, match="waypoint_times_s"):
        T.Trajectory.from_waypoints([0, 0], [[0, 0, 0], [1, 1, 1]])
