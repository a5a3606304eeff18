"""Generator-torque law against the NREL 5-MW DISCON numbers, rate limit, MPPT table."""
import math

import numpy as np
import pytest

from flightwind_ros.turbine.torque_control import GeneratorTorqueController, optimal_speed_table
from flightwind_ros.turbine.turbine_params import default_turbine_params


@pytest.fixture
def law():
    return GeneratorTorqueController.from_params(default_turbine_params())


def test_regions(law):
    assert law.steady_torque(60.0) == 0.0 and law.region == 1.0
    # region 2: k w^2 with the published constant
    assert law.steady_torque(100.0) == pytest.approx(2.332287 * 100.0 ** 2) and law.region == 2.0
    # region 3 at the pitch set point (1173.7 rpm): the published rated torque 43,093.55 N m [J09]
    assert law.steady_torque(122.9096) == pytest.approx(43093.55, rel=1e-5) and law.region == 3.0
    # region 3 is forced by pitch >= 1 deg whatever the speed
    law.steady_torque(110.0, math.radians(2.0))
    assert law.region == 3.0
    # region 1 1/2 ramps from 0 at cut-in to k w^2 at the region-2 start: continuous
    assert law.steady_torque(91.21091 - 1e-9) == pytest.approx(2.332287 * 91.21091 ** 2, rel=1e-6)
    # the region-2 curve meets the 2 1/2 line at w_trans; the line ends at rated power at rated speed
    wt = law.w_trans
    assert law.k * wt ** 2 == pytest.approx(law.slope25 * (wt - law.w_sync), rel=1e-9)
    assert law.slope25 * (121.6805 - law.w_sync) * 121.6805 == pytest.approx(5296610.0, rel=1e-9)
    assert law.w_sync == pytest.approx(121.6805 / 1.1)


def test_torque_rate_limit(law):
    law.reset(0.0)
    out = [law.step(120.0) for _ in range(100)]  # 1 s at 10 ms asking for ~40 kN m
    assert np.max(np.diff([0.0] + out)) / 0.01 == pytest.approx(15000.0, rel=1e-9)
    assert out[-1] == pytest.approx(15000.0, rel=1e-9)


def test_mppt_table_finds_the_cp_optimum():
    # Independent rotor: CP(λ) = 0.48 exp(-((λ - 7.5)/3)^2), so the optimum TSR is 7.5 at CP 0.48
    R, rho = 63.0, 1.225

    def power(v, w, th):
        lam = w * R / v
        return 0.5 * rho * math.pi * R ** 2 * v ** 3 * 0.48 * math.exp(-((lam - 7.5) / 3.0) ** 2)

    tab = optimal_speed_table(power, [6.0, 8.0, 10.0, 14.0, 3.0], 0.5, 1.27, R)
    assert np.allclose(tab.tsr[:3], 7.5, atol=1e-3)
    assert np.allclose(tab.cp[:3], 0.48, atol=1e-6)
    assert tab.omega_rotor_rad_s[4] == pytest.approx(0.5, abs=1e-3)  # speed-limited below cut-in speed
    assert tab.omega_rotor_rad_s[3] == pytest.approx(1.27, abs=1e-3)  # speed-limited above rated
