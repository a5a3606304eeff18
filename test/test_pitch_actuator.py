"""Pitch actuator: linear second-order step response, rate limit, end stops."""
import math

import numpy as np
import pytest

from flightwind_ros.turbine.pitch_actuator import PitchActuator


def run(act, cmd, t_end, h=0.01):
    out = []
    for _ in range(int(t_end / h)):
        out.append(list(act.step(h, cmd)))
    return np.array(out)


def test_small_step_matches_second_order():
    act = PitchActuator(1.0, 0.7, 8.0, 0.0, 90.0)
    act.reset(math.radians(5.0))
    step = math.radians(0.2)  # 0.2 deg: peak rate 0.2*wn*0.6 = 0.75 deg/s, far from the 8 deg/s limit
    y = run(act, math.radians(5.0) + step, 3.0, 0.001)[:, 0] - math.radians(5.0)
    zeta = 0.7
    overshoot = math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2))
    assert y.max() / step - 1 == pytest.approx(overshoot, abs=0.002)
    tp = (np.argmax(y) + 1) * 0.001
    assert tp == pytest.approx(math.pi / (2 * math.pi * math.sqrt(1 - zeta ** 2)), rel=0.01)


def test_rate_limit_and_stops():
    act = PitchActuator(5.0, 0.7, 8.0, 0.0, 90.0)
    act.reset(0.0)
    y = np.degrees(run(act, math.radians(20.0), 4.0))
    rate = np.diff(y[:, 0]) / 0.01
    assert rate.max() == pytest.approx(8.0, rel=1e-6)  # ramps at exactly the limit
    t20 = (np.argmax(y[:, 0] > 19.9) + 1) * 0.01
    assert t20 == pytest.approx(20.0 / 8.0, abs=0.15)
    assert np.allclose(y[:, 0], y[:, 2])
    act.reset(math.radians(89.0))
    y = np.degrees(run(act, math.radians(120.0), 2.0))
    assert y.max() <= 90.0 + 1e-12
    act.reset(math.radians(1.0))
    y = np.degrees(run(act, math.radians(-30.0), 2.0))
    assert y.min() >= 0.0


def test_individual_commands():
    act = PitchActuator(5.0, 0.7, 8.0, 0.0, 90.0)
    act.reset(0.0)
    act.step(0.01, [0.0, 0.01, 0.02])
    assert act.theta[0] == 0.0 and 0 < act.theta[1] < act.theta[2]
