"""Fixed-step integrators: order of accuracy on problems with known solutions."""
import math

import numpy as np
import pytest

from flightwind_ros.core.integrators import euler_step, integrate, rk4_step, rk4_step_list


def _err(step, dt):
    # harmonic oscillator x'' = -x: exact solution cos t
    f = lambda t, x: np.array([x[1], -x[0]])
    _, X = integrate(f, [1.0, 0.0], 2.0, dt, step=step)
    return abs(X[-1, 0] - math.cos(2.0))


def test_rk4_is_fourth_order():
    ratio = _err(rk4_step, 0.02) / _err(rk4_step, 0.01)
    assert ratio == pytest.approx(16.0, rel=0.05)


def test_euler_is_first_order():
    assert _err(euler_step, 0.002) / _err(euler_step, 0.001) == pytest.approx(2.0, rel=0.05)


def test_list_and_array_versions_agree():
    f = lambda t, x: np.array([x[1], -x[0] + math.sin(t)])
    g = lambda t, x: [x[1], -x[0] + math.sin(t)]
    a = rk4_step(f, 0.3, np.array([0.2, -0.1]), 0.05)
    b = rk4_step_list(g, 0.3, [0.2, -0.1], 0.05)
    np.testing.assert_allclose(a, b, rtol=1e-14)


def test_integrate_rejects_non_multiple():
    with pytest.raises(ValueError):
        integrate(lambda t, x: -x, [1.0], 1.0, 0.3)
