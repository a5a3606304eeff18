"""Weibull fit and AEP against known distributions."""
import math

import numpy as np
import pytest
from scipy import stats

from flightwind_ros.analysis import wind_stats


@pytest.mark.parametrize("k,c", [(2.0, 8.0), (2.4, 11.3), (1.6, 6.5)])
def test_weibull_fit_recovers_parameters(k, c):
    v = stats.weibull_min.rvs(k, scale=c, size=20000, random_state=np.random.default_rng(5))
    kf, cf = wind_stats.weibull_fit(v)
    assert kf == pytest.approx(k, rel=0.03)
    assert cf == pytest.approx(c, rel=0.02)


def test_rayleigh_scale_gives_its_mean():
    c = wind_stats.rayleigh_scale(8.5)
    assert stats.weibull_min.mean(2.0, scale=c) == pytest.approx(8.5, rel=1e-12)


def test_aep_of_constant_power_is_hours_times_probability():
    v = np.arange(4.0, 25.01, 0.5)
    p = np.full(v.size, 2e6)
    res = wind_stats.aep_from_power_curve(v, p, 2.0, 8.0)
    prob = stats.weibull_min.cdf(25, 2, scale=8) - stats.weibull_min.cdf(4, 2, scale=8)
    assert res["aep_wh"] == pytest.approx(8760 * 2e6 * prob, rel=1e-12)
    assert res["coverage"] == pytest.approx(prob)


def test_aep_of_cubic_curve_matches_integral():
    # P = a v^3 for 3..12 m/s: AEP -> 8760 * a * int v^3 f(v) dv (fine bins)
    a = 1000.0
    v = np.linspace(3, 12, 2001)
    res = wind_stats.aep_from_power_curve(v, a * v ** 3, 2.0, 7.0)
    from scipy import integrate

    ref = 8760 * integrate.quad(lambda x: a * x ** 3 * stats.weibull_min.pdf(x, 2, scale=7), 3, 12)[0]
    assert res["aep_wh"] == pytest.approx(ref, rel=1e-5)


def test_binned_power_curve_iec_bins():
    v = np.array([4.9, 5.1, 5.2, 5.6, 5.8, 6.3])
    p = np.array([1.0, 3.0, 5.0, 7.0, 9.0, 11.0])
    pc = wind_stats.binned_power_curve(v, p)
    # bins centred on 5.0 (4.75-5.25), 5.5 (5.25-5.75), 6.0 (5.75-6.25), 6.5
    assert list(pc["n"]) == [3, 1, 1, 1]
    assert pc["p"][0] == pytest.approx(3.0)
    assert math.isclose(pc["edges"][0][0], 4.75)


def test_weibull_fit_of_steady_wind_is_refused():
    with pytest.raises(ValueError, match="steady wind"):
        wind_stats.weibull_fit(np.full(100, 13.0))
