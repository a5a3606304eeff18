"""Tower fore-aft 1-DOF: configured natural frequency, static deflection and base moment."""
import math

import numpy as np
import pytest

from flightwind_ros.turbine.tower import G, TowerForeAft
from flightwind_ros.turbine.turbine_params import default_turbine_params


def test_natural_frequency_equals_configured():
    tw = TowerForeAft.from_params(default_turbine_params())
    assert tw.modal_mass_kg == pytest.approx(350000 + 0.2357 * 347460)
    tw.x_m, tw.v_m_s = 0.1, 0.0
    h = 0.01
    x = []
    for _ in range(6000):
        x.append(tw.step(h, 0.0))
    x = np.array(x)
    f, p = np.fft.rfftfreq(x.size, h), np.abs(np.fft.rfft(x * np.hanning(x.size)))
    t = h * np.arange(1, x.size + 1)
    s = np.sign(x)
    i = np.nonzero(s[1:] != s[:-1])[0]
    tz = t[i] - x[i] * h / (x[i + 1] - x[i])
    f_meas = 0.5 / np.mean(np.diff(tz))
    fd = 0.324 * math.sqrt(1 - 0.01 ** 2)
    assert f_meas == pytest.approx(fd, rel=2e-3)
    assert f[np.argmax(p)] == pytest.approx(0.324, abs=1 / 60)


def test_static_deflection_and_base_moment():
    tw = TowerForeAft.from_params(default_turbine_params())
    F = 8e5
    tw.reset(0.0)
    for _ in range(20000):
        tw.step(0.01, F)  # 200 s, damped out (zeta 1 %: e^-4)
    assert tw.x_m == pytest.approx(F / tw.stiffness_n_m, rel=0.03)
    tw.reset(F)
    assert tw.base_moment_nm() == pytest.approx(F * 90.0 + 350000 * G * F / tw.stiffness_n_m, rel=1e-9)
