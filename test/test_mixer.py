"""Mixer: geometry allocation reproduces the wrench; desaturation priorities; throttle model."""
import numpy as np
import pytest

from flightwind_ros.quad.mixer import Mixer
from flightwind_ros.quad.vehicle import load_vehicle


@pytest.fixture(scope="module")
def mixer():
    m = Mixer(load_vehicle())
    m.set_voltage(16.0)
    return m


def test_unsaturated_allocation_is_exact(mixer):
    w = (12.0, 0.05, -0.04, 0.01)
    f = mixer.allocate(*w)
    assert not mixer.saturated
    assert np.allclose(mixer.wrench(f), w, atol=1e-12)


def test_yaw_is_sacrificed_first(mixer):
    w = (12.0, 0.0, 0.0, 1.0)      # far more yaw than the rotors can give
    f = mixer.allocate(*w)
    got = mixer.wrench(f)
    assert mixer.saturated and 0 <= mixer.yaw_scale < 1
    assert got[0] == pytest.approx(12.0) and got[1] == pytest.approx(0) and got[2] == pytest.approx(0)
    assert 0 < got[3] < 1.0


def test_roll_pitch_kept_by_shifting_thrust(mixer):
    hi = mixer.f_max
    w = (4 * hi * 0.98, 0.3, 0.0, 0.05)   # near full thrust plus a roll demand
    f = mixer.allocate(*w)
    got = mixer.wrench(f)
    assert got[1] == pytest.approx(0.3, rel=1e-9)   # roll kept
    assert got[0] < w[0]                           # collective given up instead
    assert max(f) <= hi + 1e-12 and min(f) >= mixer.f_min - 1e-12


def test_roll_pitch_scaled_only_when_they_exceed_the_range(mixer):
    f = mixer.allocate(12.0, 5.0, 0.0, 0.0)
    got = mixer.wrench(f)
    assert got[1] < 5.0 and max(f) == pytest.approx(mixer.f_max) and min(f) == pytest.approx(mixer.f_min)


def test_throttle_matches_vehicle_model():
    v = load_vehicle()
    m = Mixer(v)
    m.set_voltage(15.2)
    for t in (0.5, 2.9, 6.0):
        assert m.throttle_for_thrust(t) == pytest.approx(v.throttle_for_thrust(t, 15.2), rel=1e-12)
    assert m.max_rotor_thrust_n(15.2) == pytest.approx(v.max_thrust_per_rotor_n(15.2), rel=1e-12)
