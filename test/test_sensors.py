"""Sensor models: IMU Allan deviation, GPS latency/noise and WGS84 geodesy, barometer, magnetometer."""
import math

import allantools
import numpy as np
import pytest

from flightwind_ros.quad.baro import isa_pressure_pa, pressure_altitude_m
from flightwind_ros.quad.geodesy import WGS84_A, WGS84_B, LocalFrame, ecef_to_geodetic, geodetic_to_ecef
from flightwind_ros.quad.gps import Gps
from flightwind_ros.quad.imu import GM_AVAR_PEAK_X, Imu, allan_model_fit
from flightwind_ros.quad.magnetometer import field_enu_t
from flightwind_ros.quad.plant import QuadrotorPlant
from flightwind_ros.quad.sensors import SensorSuite
from flightwind_ros.quad.vehicle import load_vehicle


@pytest.fixture(scope="module")
def veh():
    return load_vehicle()


@pytest.mark.parametrize("instrument", ["gyroscope", "accelerometer"])
def test_allan_deviation_recovers_noise_density_and_bias_instability(veh, instrument):
    P = veh.params
    tc = P[f"imu.{instrument}_bias_correlation_time_s"]
    imu = Imu(veh, 42)
    dt = tc / 25.0   # continuous-time densities: a coarse sample time keeps a 2000·T_c record cheap
    y = imu.noise_series(50000, instrument, dt_s=dt)
    taus = np.logspace(math.log10(2 * dt), math.log10(50000 * dt / 8), 30)
    fits = []
    for k in range(3):
        t, ad, _, _ = allantools.oadev(y[:, k], rate=1 / dt, data_type="freq", taus=taus)
        fits.append(allan_model_fit(t, ad, None, tc))
    N, B, _ = np.mean(fits, axis=0)
    assert N == pytest.approx(P[f"imu.{instrument}_noise_density"], rel=0.2)
    assert B == pytest.approx(P[f"imu.{instrument}_bias_instability"], rel=0.2)


def test_allan_at_imu_rate_through_measure(veh):
    """The per-sample path (500 Hz, quantised): ADEV(τ = 1 s) of white noise = noise density."""
    imu = Imu(veh, 7)
    n = 100 * 500
    g = np.array([imu.measure((0.0, 0.0, 9.80665), (0.0, 0.0, 0.0)).gyro_rad_s for _ in range(n)])
    t, ad, _, _ = allantools.oadev(g[:, 0] - g[:, 0].mean(), rate=500.0, data_type="freq", taus=[1.0])
    assert ad[0] == pytest.approx(veh.params["imu.gyroscope_noise_density"], rel=0.2)


def test_imu_turn_on_bias_misalignment_and_quantisation(veh):
    imu = Imu(veh, 3)
    s = imu.measure((0.0, 0.0, 9.80665), (1.0, 0.0, 0.0))
    lsb = veh.params["imu.gyroscope_resolution"]
    assert np.allclose(np.round(s.gyro_rad_s / lsb) * lsb, s.gyro_rad_s)
    m = np.array(imu.gyro.M)
    assert np.allclose(np.diag(m), 1.0) and 0 < np.abs(m - np.eye(3)).max() < 0.03
    other = Imu(veh, 3)
    np.testing.assert_array_equal(other.measure((0.0, 0.0, 9.80665), (1.0, 0.0, 0.0)).gyro_rad_s, s.gyro_rad_s)


def test_gps_latency_is_the_configured_one():
    """Track a ramp x(t) = 10 t: a fix delivered at time t reports the position of t − latency."""
    veh = load_vehicle(overrides={"drag.cda_m2": [0.0, 0.0, 0.0]})
    p = QuadrotorPlant(veh)
    p.reset((0, 0, 1000.0), on_ground=False, rotor_speed_rad_s=(0, 0, 0, 0))
    suite = SensorSuite(veh, seed=1)
    s = p.state
    s[3] = 10.0  # 10 m/s east
    p.set_state(s)
    fixes = []
    for _ in range(3000):
        p.step([0, 0, 0, 0])
        m = suite.update(p)
        for f in m.gps:
            fixes.append((m.t_s, f))
    lat = veh.params["gps.latency_s"]
    period = 1.0 / veh.params["gps.rate_hz"]
    assert lat <= fixes[0][0] <= lat + period + 1e-9
    delays = [t - (f.position_enu_m[0] / 10.0) for t, f in fixes]  # position noise 1 m = 0.1 s
    assert np.mean(delays) == pytest.approx(lat, abs=period)
    for t, f in fixes:
        assert t - f.t_measured_s == pytest.approx(lat, abs=1e-9)


def test_gps_noise_figures(veh):
    g = Gps(veh, 5)
    for k in range(4000):
        g.measure(k * 0.1, (0, 0, 0), (0, 0, 0))
    f = g.poll(1e9)
    pos = np.array([x.position_enu_m for x in f])
    assert pos[:, 0].std() == pytest.approx(1.0, rel=0.1)
    assert pos[:, 2].std() == pytest.approx(1.5, rel=0.1)


def test_wgs84_facts():
    np.testing.assert_allclose(geodetic_to_ecef(0, 0, 0), [WGS84_A, 0, 0])
    np.testing.assert_allclose(geodetic_to_ecef(90, 0, 0), [0, 0, WGS84_B], atol=1e-6)
    for lat, lon, h in [(47.397742, 8.545594, 488.0), (-33.9, 151.2, 30.0), (89.9, -120.0, 5000.0), (0.0, 179.9, -20.0)]:
        la, lo, hh = ecef_to_geodetic(geodetic_to_ecef(lat, lon, h))
        assert la == pytest.approx(lat, abs=1e-11) and lo == pytest.approx(lon, abs=1e-11)
        assert hh == pytest.approx(h, abs=1e-6)
    fr = LocalFrame(47.397742, 8.545594, 488.0)
    lat, lon, alt = fr.to_geodetic((0.0, 1000.0, 0.0))
    # 1 km north = 1000 / M rad of latitude (M: meridian radius of curvature); alt drops by d²/(2R)
    assert math.radians(lat - 47.397742) * fr.meridian_radius_m() == pytest.approx(1000.0, rel=1e-3)
    lat, lon, alt = fr.to_geodetic((1000.0, 0.0, 0.0))
    assert (math.radians(lon - 8.545594) * fr.prime_vertical_radius_m() * math.cos(math.radians(47.397742))
            == pytest.approx(1000.0, rel=1e-3))
    np.testing.assert_allclose(fr.to_enu(*fr.to_geodetic((12.0, -34.0, 5.0))), (12.0, -34.0, 5.0), atol=1e-6)


def test_isa_barometer():
    assert isa_pressure_pa(11000.0) == pytest.approx(22632.0, rel=1e-3)   # ICAO standard atmosphere tropopause
    assert isa_pressure_pa(1000.0) == pytest.approx(89874.6, rel=1e-4)
    assert pressure_altitude_m(isa_pressure_pa(123.4)) == pytest.approx(123.4, abs=1e-9)


def test_barometer_and_magnetometer_in_suite(veh):
    p = QuadrotorPlant(veh)
    p.reset()
    suite = SensorSuite(veh, seed=9)
    alts, mags = [], []
    for _ in range(4000):
        p.step([0, 0, 0, 0])
        m = suite.update(p)
        if m.baro_altitude_m is not None:
            alts.append(m.baro_altitude_m)
        if m.mag_t is not None:
            mags.append(m.mag_t)
    assert len(alts) == 200 and len(mags) == 200
    # 1.2 Pa pressure noise -> ~0.1 m at sea level (dp/dh = -rho g = -12 Pa/m)
    assert np.std(alts) == pytest.approx(1.2 / 12.0, rel=0.3)
    assert np.mean(alts) == pytest.approx(p.position_m[2], abs=0.05)
    b = field_enu_t(48.2, 3.2, 63.6)
    assert np.linalg.norm(b) == pytest.approx(48.2e-6)
    assert math.degrees(math.atan2(-b[2], math.hypot(b[0], b[1]))) == pytest.approx(63.6)
    np.testing.assert_allclose(np.mean(mags, axis=0), b, atol=0.1e-6)  # level, yaw 0: body = world axes


def test_gm_peak_location():
    assert GM_AVAR_PEAK_X == pytest.approx(1.89, abs=0.01)   # IEEE Std 952: Markov peak at τ ≈ 1.89 T_c
