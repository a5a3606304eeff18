"""Quadrotor plant physics against independent facts (conservation laws, closed forms, formulas)."""
import math

import numpy as np
import pytest

from flightwind_ros.core.errors import SimulationError
from flightwind_ros.core.rotations import angle_between, from_axis_angle, from_euler, to_euler
from flightwind_ros.quad.body import (angular_momentum_world, reference_derivative,
                                     torque_for_angular_acceleration)
from flightwind_ros.quad.environment import ground_effect_factor
from flightwind_ros.quad.plant import QuadrotorPlant, make_rhs
from flightwind_ros.quad.vehicle import load_vehicle, resolve_vehicle_path, vehicle_from_params

G = 9.80665


@pytest.fixture(scope="module")
def f450():
    return load_vehicle()


@pytest.mark.parametrize("name", ["f450", "x500", "f450_pump"])
def test_fast_path_equals_reference_models(name):
    v = load_vehicle(resolve_vehicle_path(name))
    f = make_rhs(v)
    rng = np.random.default_rng(7)
    for _ in range(20):
        q = from_euler(*rng.normal(0, 0.4, 3))
        x = np.concatenate([[0, 0, rng.uniform(-0.05, 0.6)], rng.normal(0, 2, 3), q, rng.normal(0, 2, 3),
                            rng.uniform(0, 900, 4), [rng.uniform(0.05, 1)]])
        u, wind = rng.uniform(0, 1, 4), rng.normal(0, 3, 3)
        np.testing.assert_allclose(f(tuple(x), *u, *wind), reference_derivative(v, x, u, wind),
                                   rtol=1e-10, atol=1e-10)


def test_torque_free_tumbling_conserves_energy_and_momentum(f450):
    p = QuadrotorPlant(f450)
    w0 = (3.0, -1.5, 2.0)   # not about a principal axis: genuine tumbling (Izz > Ixx = Iyy)
    p.reset((0, 0, 5000.0), on_ground=False, omega_body_rad_s=w0, rotor_speed_rad_s=(0, 0, 0, 0))
    I = f450.inertia_kg_m2
    e0 = 0.5 * np.array(w0) @ I @ np.array(w0)
    l0 = angular_momentum_world(p.quaternion_wxyz, I, w0)
    p.run([0, 0, 0, 0], 10.0)
    w = p.omega_body_rad_s
    e1 = 0.5 * w @ I @ w
    l1 = angular_momentum_world(p.quaternion_wxyz, I, w)
    assert abs(e1 - e0) / e0 < 1e-6
    assert np.linalg.norm(l1 - l0) / np.linalg.norm(l0) < 1e-6
    assert np.linalg.norm(w - w0) > 0.5  # it did tumble (body rate precesses)


def test_free_fall_is_half_g_t_squared():
    v = vehicle_from_params({"drag.cda_m2": [0.0, 0.0, 0.0]})
    p = QuadrotorPlant(v)
    p.reset((1.0, 2.0, 200.0), on_ground=False, rotor_speed_rad_s=(0, 0, 0, 0))
    p.run([0, 0, 0, 0], 3.0)
    assert p.position_m[2] == pytest.approx(200.0 - 0.5 * G * 9.0, abs=1e-9)
    assert p.velocity_m_s[2] == pytest.approx(-G * 3.0, abs=1e-9)
    np.testing.assert_allclose(p.specific_force_body_m_s2, 0.0, atol=1e-12)  # weightless accelerometer


def test_loops_through_vertical_pitch_without_singularity(f450):
    """Two full loops about body y (a principal axis): exact solution q(t) = q_y(ω t)."""
    p = QuadrotorPlant(f450)
    rate = 2 * math.pi / 2.0
    p.reset((0, 0, 5000.0), on_ground=False, omega_body_rad_s=(0.0, rate, 0.0), rotor_speed_rad_s=(0, 0, 0, 0))
    pitches = []
    for k in range(1, 4001):
        p.step([0, 0, 0, 0])
        if k % 50 == 0:
            exact = from_axis_angle([0, 1, 0], rate * p.t_s)
            assert angle_between(p.quaternion_wxyz, exact) < 1e-8
            pitches.append(to_euler(p.quaternion_wxyz)[1])
    assert max(pitches) > math.radians(89) and min(pitches) < -math.radians(89)
    np.testing.assert_allclose(p.omega_body_rad_s, [0, rate, 0], atol=1e-10)


def _aggressive_run(v, dt, duration=20.0):
    p = QuadrotorPlant(v, dt_s=dt)
    p.reset((0, 0, 2000.0), on_ground=False)
    u_h = v.hover_throttle(v.pack_ocv(1.0))
    sub = int(round(1e-3 / dt))
    for k in range(int(round(duration / 1e-3))):
        t = k * 1e-3  # throttle sampled at 1 kHz, held (ZOH) for both step sizes
        u = [u_h + 0.12 * math.sin(2 * math.pi * 1.3 * t + ph) + 0.05 * math.sin(2 * math.pi * 4.1 * t)
             for ph in (0.0, 1.9, 3.1, 4.4)]
        for _ in range(sub):
            p.step(u)
    return p


def test_default_step_converged_on_aggressive_run(f450):
    """Halving the default step changes a 20 s aggressive open-loop run by < 1 mm."""
    a = _aggressive_run(f450, f450.plant_dt_s)
    b = _aggressive_run(f450, f450.plant_dt_s / 2)
    assert np.linalg.norm(b.omega_body_rad_s) > 1.0 or np.linalg.norm(b.velocity_m_s) > 5.0  # it is aggressive
    assert np.linalg.norm(a.position_m - b.position_m) < 1e-3
    assert angle_between(a.quaternion_wxyz, b.quaternion_wxyz) < 1e-4


def test_hover_trim_matches_analytic(f450):
    trim = f450.hover_trim()
    # independent closed forms (k2 = 0): Ω = sqrt(mg / 4 k1); u = (Ke Ω + R (kq Ω²/Kt + i0)) / V
    om = math.sqrt(f450.weight_n / (4 * f450.k1))
    assert trim["omega_rad_s"][0] == pytest.approx(om, rel=1e-9)
    i = f450.torque_coefficient * om ** 2 / f450.kt_n_m_a + f450.no_load_current_a
    assert trim["throttle"][0] == pytest.approx((f450.ke_v_s_rad * om + f450.resistance_ohm * i)
                                                / trim["battery_voltage_v"], rel=1e-9)
    p = QuadrotorPlant(f450)
    p.reset((0, 0, 50.0), on_ground=False, rotor_speed_rad_s=(0, 0, 0, 0))
    p.run(trim["throttle"], 1.5)   # spin up from rest: ~40 motor time constants
    np.testing.assert_allclose(p.rotor_speed_rad_s, om, rtol=3e-4)  # battery drained 0.07 %: OCV -4 mV
    now = f450.hover_trim(soc=p.battery_soc)  # the same throttle at the drained pack
    assert p.battery_current_a == pytest.approx(now["battery_current_a"], rel=2e-3)
    assert p.battery_voltage_v == pytest.approx(now["battery_voltage_v"], rel=1e-4)
    z, vz = p.position_m[2], p.velocity_m_s[2]
    p.run(trim["throttle"], 1.0)
    assert abs(p.velocity_m_s[2] - vz) < 0.01   # no net vertical acceleration at trim


def test_hover_trim_with_offset_payload_has_no_rotation():
    v = load_vehicle(resolve_vehicle_path("f450_pump"))
    trim = v.hover_trim()
    p = QuadrotorPlant(v)
    p.reset((0, 0, 50.0), on_ground=False)
    p.run(trim["throttle"], 1.0)
    assert np.linalg.norm(p.omega_body_rad_s) < 2e-3
    assert abs(p.velocity_m_s[2]) < 0.01


@pytest.mark.parametrize("k2", [0.0, 1.8e-4])
def test_motor_step_time_constant(k2):
    """Measured 63.2 % rise time of a small throttle step = J / (Kt Ke / R + 2 kq Ω)."""
    v = vehicle_from_params({"battery.resistance_ohm": 0.0, "prop.k2_n_s": k2})
    vb = v.pack_ocv(1.0)
    u0, u1 = 0.50, 0.52
    w0, w1 = v.steady_omega(u0, vb), v.steady_omega(u1, vb)
    p = QuadrotorPlant(v, dt_s=1e-4)
    p.reset((0, 0, 1000.0), on_ground=False, rotor_speed_rad_s=(w0,) * 4)
    target = w0 + (1 - math.exp(-1)) * (w1 - w0)
    prev_t, prev_w = 0.0, w0
    while True:
        p.step([u1] * 4)
        w = p.rotor_speed_rad_s[0]
        if w >= target:
            tau_meas = prev_t + (target - prev_w) / (w - prev_w) * (p.t_s - prev_t)
            break
        prev_t, prev_w = p.t_s, w
    tau_pred = v.motor_time_constant_s(0.5 * (w0 + w1))
    assert tau_meas == pytest.approx(tau_pred, rel=0.01)
    p.run([u1] * 4, 0.5)
    # and the steady state is the static inverse (at the slightly drained pack voltage)
    assert p.rotor_speed_rad_s[0] == pytest.approx(v.steady_omega(u1, v.pack_ocv(p.battery_soc)), rel=3e-5)


@pytest.mark.parametrize("height_over_r", [0.3, 0.6, 1.0, 1.5, 2.5])
def test_ground_effect_ratio_matches_cheeseman_bennett(f450, height_over_r):
    R = f450.rotor_radius_m
    rotor_z = f450.rotor_positions_m[0, 2]
    f = make_rhs(f450)

    def thrust_at(rotor_height):
        x = [0, 0, rotor_height - rotor_z, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 700, 700, 700, 700, 1.0]
        return (f(tuple(x), .5, .5, .5, .5, 0, 0, 0)[5] + G) * f450.total_mass_kg

    clipped = max(height_over_r, 0.5)
    expected = 1.0 / (1.0 - (1.0 / (4.0 * clipped)) ** 2)
    # feet (0.14 m below the rotors) touch below 1.4 R: compare with the formula function only there
    ratio = ground_effect_factor(height_over_r * R, R) if height_over_r * R < 0.15 else \
        thrust_at(height_over_r * R) / thrust_at(100.0)
    assert ratio == pytest.approx(expected, rel=1e-9)


def test_rests_on_ground_for_60_s(f450):
    p = QuadrotorPlant(f450)
    p.reset((3.0, -2.0, 0.0), yaw_rad=0.7, on_ground=True)
    z0, q0 = p.position_m[2], p.quaternion_wxyz
    p.run([0, 0, 0, 0], 60.0)
    assert p.on_ground
    assert abs(p.position_m[2] - z0) < 1e-6
    np.testing.assert_allclose(p.position_m[:2], [3.0, -2.0], atol=1e-6)
    assert angle_between(p.quaternion_wxyz, q0) < 1e-6
    np.testing.assert_allclose(p.specific_force_body_m_s2, [0, 0, G], atol=1e-6)  # accelerometer reads +1 g


def test_takeoff_hard_landing_and_rest(f450):
    p = QuadrotorPlant(f450)
    p.reset()
    p.run([0.75] * 4, 1.0)
    assert not p.on_ground and p.position_m[2] > 1.0
    p.run([0.0] * 4, 0.01)
    p.reset((0, 0, 3.0), on_ground=False, rotor_speed_rad_s=(0, 0, 0, 0))   # drop: ~7.7 m/s impact
    lowest = 1.0
    for _ in range(4000):
        p.step([0, 0, 0, 0])
        lowest = min(lowest, p.position_m[2])
    assert p.on_ground
    assert lowest > 0.0   # the body never reached the ground plane (feet 0.1 m below the CG)
    assert abs(p.velocity_m_s[2]) < 1e-3 and np.linalg.norm(p.omega_body_rad_s) < 1e-3


def test_sliding_friction_decelerates_at_mu_g(f450):
    p = QuadrotorPlant(f450)
    p.reset()
    s = p.state
    s[3] = 2.0
    p.set_state(s)
    p.run([0, 0, 0, 0], 0.1)
    mu = f450.params["ground.friction_coefficient"]
    assert p.velocity_m_s[0] == pytest.approx(2.0 - mu * G * 0.1, abs=0.02)


def test_battery_sag_and_drain(f450):
    p = QuadrotorPlant(f450)
    p.reset((0, 0, 50.0), on_ground=False)
    p.run([0.6] * 4, 0.5)
    i = p.battery_current_a
    assert p.battery_voltage_v == pytest.approx(f450.pack_ocv(p.battery_soc) - 0.03 * i, rel=1e-9)
    assert p.battery_soc == pytest.approx(1.0 - i * 0.5 / 18000.0, rel=1e-4)  # ~constant current drain


def test_saturation_flags(f450):
    p = QuadrotorPlant(f450)
    p.reset((0, 0, 50.0), on_ground=False)
    p.step([1.3, 0.5, -0.1, 0.5])
    np.testing.assert_array_equal(p.motor_saturated, [True, False, True, False])
    np.testing.assert_allclose(p.throttle, [1.0, 0.5, 0.0, 0.5])


def test_divergence_guard_names_state_and_time(f450):
    p = QuadrotorPlant(f450)
    p.reset((0, 0, 50.0), on_ground=False, omega_body_rad_s=(3e4, 0.0, 0.0))
    with pytest.raises(SimulationError, match=r"quaternion norm .* t = 0\.001000 s"):
        p.step([0.5] * 4)
    p.reset((0, 0, 50.0), on_ground=False)
    with pytest.raises(SimulationError, match="throttle .* not finite"):
        p.step([float("nan"), 0.5, 0.5, 0.5])
    s = p.state
    s[4] = float("inf")
    with pytest.raises(SimulationError, match="velocity_y_m_s = inf"):
        p.set_state(s)


def test_yaw_torque_from_spin_directions(f450):
    """Speeding up the CCW rotors (1, 2) yaws the body clockwise (reaction torque)."""
    p = QuadrotorPlant(f450)
    p.reset((0, 0, 50.0), on_ground=False)
    u = f450.hover_trim()["throttle"]
    p.run([u[0] + 0.05, u[1] + 0.05, u[2], u[3]], 0.2)
    assert p.omega_body_rad_s[2] < -0.1
    assert abs(p.omega_body_rad_s[0]) < 1e-6 and abs(p.omega_body_rad_s[1]) < 1e-6


def test_wind_produces_drag_toward_the_wind(f450):
    p = QuadrotorPlant(f450)
    p.reset((0, 0, 50.0), on_ground=False)
    u = f450.hover_trim()["throttle"]
    p.run(u, 0.5, wind_world_m_s=(5.0, 0.0, 0.0))
    assert p.velocity_m_s[0] > 0.05


def test_torque_for_angular_acceleration_inverts_euler_equation():
    # Euler: J dω/dt = τ - ω × Jω, so τ(α) fed back into the equation must return α.
    J = np.array([[0.02, 0.001, 0.0], [0.001, 0.025, 0.0], [0.0, 0.0, 0.04]])
    alpha, omega = np.array([1.5, -2.0, 0.7]), np.array([3.0, -1.0, 5.0])
    tau = np.array(torque_for_angular_acceleration(J.tolist(), alpha, omega))
    np.testing.assert_allclose(np.linalg.solve(J, tau - np.cross(omega, J @ omega)), alpha, rtol=1e-12)
    np.testing.assert_allclose(torque_for_angular_acceleration(J.tolist(), alpha, omega, False), J @ alpha)
