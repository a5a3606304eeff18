"""Vehicle schema: shipped files, derived quantities, and a clear error for every bad configuration."""
import math

import numpy as np
import pytest

from flightwind_ros.core.params import ConfigError, write_ros_params
from flightwind_ros.core.paths import config_path
from flightwind_ros.quad.vehicle import (SEED_PUMP_PAYLOAD, VEHICLE_SCHEMA, load_vehicle, resolve_vehicle_path,
                                        vehicle_from_params)


@pytest.mark.parametrize("name", ["f450", "f450_pump", "x500"])
def test_shipped_vehicles_load_and_fly(name):
    v = load_vehicle(config_path("vehicles", name + ".yaml"))
    assert v.thrust_to_weight() >= 1.2
    assert 0.3 < v.hover_throttle() < 0.8
    assert v.rotor_positions_m.shape == (4, 3) and v.rotor_spin.shape == (4,)
    assert v.inertia_kg_m2.shape == (3, 3)


def test_default_f450_matches_spec():
    v = load_vehicle()
    assert v.total_mass_kg == 1.2
    np.testing.assert_allclose(np.diag(v.inertia_kg_m2), [0.02, 0.02, 0.04])
    np.testing.assert_allclose(np.linalg.norm(v.rotor_positions_m[:, :2], axis=1), 0.225, rtol=1e-5)
    assert v.params["battery.cells"] == 4
    assert v.ke_v_s_rad == pytest.approx(60 / (2 * math.pi * 760))
    # spec: thrust-to-weight about 2 at the nominal 4S voltage (3.7 V/cell)
    t_w = 4 * v.max_thrust_per_rotor_n(4 * 3.7) / (v.total_mass_kg * 9.80665)
    assert 2.0 <= t_w <= 2.2


def test_x500_uses_px4_sitl_values():
    v = load_vehicle(resolve_vehicle_path("x500"))
    assert v.k1 == 8.54858e-6 and v.torque_per_thrust_m == pytest.approx(0.016, rel=1e-4)
    assert v.max_thrust_n == pytest.approx(8.54858e-6 * 1000.0 ** 2, rel=1e-5)
    np.testing.assert_allclose(v.rotor_positions_m[:, :2], [[0.174, -0.174], [-0.174, 0.174],
                                                            [0.174, 0.174], [-0.174, -0.174]])


def test_payload_parallel_axis_inertia():
    v = vehicle_from_params({**SEED_PUMP_PAYLOAD, "prop.k1_n_s2": 1.3e-5, "prop.kq_n_m_s2": 2.1e-7,
                             "prop.max_thrust_n": 16.0})
    # independent computation: two point-mass parallel-axis terms about the combined CG
    m_a, m_p, d = 1.2, 1.8, 0.05
    c = m_p * d / (m_a + m_p)
    iyy = 0.02 + m_a * c ** 2 + m_p * (d - c) ** 2
    assert v.inertia_kg_m2[1, 1] == pytest.approx(iyy)
    assert v.inertia_kg_m2[0, 0] == pytest.approx(0.02)
    assert v.cg_offset_m[0] == pytest.approx(c)
    np.testing.assert_allclose(v.rotor_positions_m[0, 0], 0.159099 - c)
    # hover trim with a forward CG: moments balance, front rotors carry more
    t = v.hover_rotor_thrusts_n()
    assert t.sum() == pytest.approx(v.weight_n)
    assert v.rotor_positions_m[:, 0] @ t == pytest.approx(0.0, abs=1e-9)
    assert t[0] > t[1]


def test_static_inverse_motor_prop():
    v = load_vehicle()
    for u in (0.3, 0.6, 0.9):
        w = v.steady_omega(u, 15.0)
        # steady state: motor torque equals drag torque
        i = (u * 15.0 - v.ke_v_s_rad * w) / v.resistance_ohm
        assert v.kt_n_m_a * (i - v.no_load_current_a) == pytest.approx(v.torque_coefficient * w * w, rel=1e-9)
        assert v.throttle_for_thrust(v.thrust_from_omega(w), 15.0) == pytest.approx(u, rel=1e-9)


def _bad(tmp_path, **changes):
    flat = {k: v for k, v in changes.items()}
    path = tmp_path / "bad.yaml"
    write_ros_params(path, flat)
    return path


BAD_CASES = [
    ({"mas_kg": 1.0}, "mas_kg", "unknown parameter"),
    ({"mass_kg": "heavy"}, "mass_kg", "expected float"),
    ({"mass_kg": -1.0}, "mass_kg", "(0.0, inf]"),
    ({"inertia_kg_m2": [0.02, 0, 0, 0, -0.02, 0, 0, 0, 0.04]}, "inertia_kg_m2", "positive definite"),
    ({"inertia_kg_m2": [0.02, 0.01, 0, 0, 0.02, 0, 0, 0, 0.04]}, "inertia_kg_m2", "symmetric"),
    ({"inertia_kg_m2": [0.02, 0, 0, 0, 0.02, 0, 0, 0, 0.09]}, "inertia_kg_m2", "triangle"),
    ({"inertia_kg_m2": [0.02, 0, 0]}, "inertia_kg_m2", "9"),
    ({"rotors.spin": [1, 0, -1, -1]}, "rotors.spin", "+1 (CCW) or -1"),
    ({"payload.mass_kg": 1.8}, "payload.mass_kg", "thrust-to-weight"),
    ({"motor.kv_rpm_per_v": 300.0}, "prop.k1_n_s2", "thrust-to-weight"),
    ({"imu.rate_hz": 300.0}, "imu.rate_hz", "integer multiple of plant.dt_s"),
    ({"gps.rate_hz": 7.0}, "gps.rate_hz", "integer multiple of plant.dt_s"),
    ({"gps.latency_s": 0.5004}, "gps.latency_s", "integer multiple of plant.dt_s"),
    ({"plant.dt_s": 0.0}, "plant.dt_s", "[1e-05, 0.01]"),
    ({"battery.cell_ocv_v": [4.2, 3.0]}, "battery.cell_ocv_v", "same length"),
    ({"battery.cell_ocv_v": [3.27, 3.61, 3.69, 3.73, 3.77, 3.79, 3.82, 3.87, 3.92, 3.98, 4.06, 3.9]},
     "battery.cell_ocv_v", "must not decrease"),
    ({"battery.cells": 2.5}, "battery.cells", "expected int"),
    ({"payload.mass_kg": 0.2, "payload.offset_m": [0.3, 0.0, 0.0]}, "payload.offset_m", "inside the rotor polygon"),
    ({"ground_effect.enabled": "yes"}, "ground_effect.enabled", "expected bool"),
    ({"mass_kg": float("nan")}, "mass_kg", "finite"),
]


@pytest.mark.parametrize("changes, key, words", BAD_CASES, ids=[c[1] + ":" + c[2][:20] for c in BAD_CASES])
def test_bad_configuration_gives_clear_error(tmp_path, changes, key, words):
    path = _bad(tmp_path, **changes)
    with pytest.raises(ConfigError) as exc:
        load_vehicle(path)
    msg = str(exc.value)
    assert exc.value.key == key, msg
    assert words in msg, msg
    assert str(path) in msg  # names the file


def test_missing_file_and_bad_yaml(tmp_path):
    with pytest.raises(ConfigError, match="file not found"):
        load_vehicle(tmp_path / "none.yaml")
    p = tmp_path / "broken.yaml"
    p.write_text("/**:\n  ros__parameters:\n    mass_kg: [1.2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_vehicle(p)
    with pytest.raises(ConfigError, match="shipped vehicles"):
        resolve_vehicle_path("no_such_vehicle")


def test_every_parameter_documented():
    for p in VEHICLE_SCHEMA.params:
        assert p.description, p.name
