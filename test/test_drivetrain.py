"""Two-mass drivetrain against analytic facts: torsional frequency, damping, backlash, breakaway."""
import math

import numpy as np
import pytest

from flightwind_ros.turbine.drivetrain import TwoMassDrivetrain
from flightwind_ros.turbine.turbine_params import default_turbine_params

J_R, J_G, K, C, N = 38759228.0, 534.116, 867637000.0, 6215000.0, 97.0


def make(**kw):
    d = dict(rotor_inertia_kg_m2=J_R, generator_inertia_kg_m2=J_G, shaft_stiffness_nm_per_rad=K,
             shaft_damping_nms_per_rad=C, gearbox_ratio=N)
    d.update(kw)
    return TwoMassDrivetrain(**d)


def test_nrel_numbers_and_analytic_frequency():
    dt = TwoMassDrivetrain.from_params(default_turbine_params())
    # J09 §7.3: drivetrain inertia on the LSS 43,784,725 kg m^2
    assert dt.total_inertia_lss_kg_m2 == pytest.approx(43784725.0, rel=1e-5)
    f = math.sqrt(K * (1 / J_R + 1 / (N * N * J_G))) / (2 * math.pi)
    assert dt.natural_frequency_hz() == pytest.approx(f, rel=1e-12)
    assert f == pytest.approx(2.223, abs=0.001)
    assert dt.damping_ratio() == pytest.approx(0.050, abs=0.001)  # J09: 5 % critical
    # eigenvalues of the linear state matrix: one rigid-body mode (0) and the torsional pair
    lam = np.linalg.eigvals(dt.state_matrix())
    osc = lam[np.abs(lam.imag) > 1e-6]
    wn = abs(osc[0])
    assert wn / (2 * math.pi) == pytest.approx(f, rel=1e-9)


@pytest.mark.parametrize("damping", [0.0, C])
def test_free_vibration_frequency_and_decay(damping):
    dt = make(shaft_damping_nms_per_rad=damping)
    dt.reset(1.0, shaft_torque_nm=2e6)  # wound shaft, released with no external torque
    h = 0.001
    tw = []
    for _ in range(3000):
        dt.step(h, 0.0, 0.0)
        tw.append(dt.state.twist_rad)
    tw = np.array(tw)
    t = h * np.arange(1, tw.size + 1)
    s = np.sign(tw)
    idx = np.nonzero(s[1:] != s[:-1])[0]
    tz = t[idx] - tw[idx] * h / (tw[idx + 1] - tw[idx])
    f_meas = 0.5 / np.mean(np.diff(tz))
    zeta = dt.damping_ratio()
    f_d = dt.natural_frequency_hz() * math.sqrt(1 - zeta ** 2)
    assert f_meas == pytest.approx(f_d, rel=2e-3)
    if damping:
        peaks = [abs(tw[(t > tz[i]) & (t < tz[i + 1])]).max() for i in range(0, 6, 2)]
        delta = math.log(peaks[0] / peaks[1])  # one period apart
        assert delta / math.sqrt(4 * math.pi ** 2 + delta ** 2) == pytest.approx(zeta, rel=0.05)


def test_backlash_dead_zone_static_and_gap_closing_time():
    b = 0.002
    dt = make(backlash_rad=b, shaft_damping_nms_per_rad=0.0)
    for d in np.linspace(-b / 2, b / 2, 11):
        assert dt.shaft_torque(d, 0.0) == 0.0
    assert dt.shaft_torque(b / 2 + 1e-4, 0.0) == pytest.approx(K * 1e-4)
    assert dt.shaft_torque(-b / 2 - 2e-4, 0.0) == pytest.approx(-K * 2e-4)
    # from rest at the middle of the gap, an aero torque T accelerates the rotor alone: the gap
    # (b/2) closes after t = sqrt(2 (b/2) J_r / T)
    dt.reset(0.0)
    T = 2e6
    h = 1e-3
    t = 0.0
    while dt.shaft_torque_nm == 0.0 and t < 5.0:
        dt.step(h, T, 0.0)
        t += h
    assert t == pytest.approx(math.sqrt(2 * (b / 2) * J_R / T), abs=2 * h)


def test_friction_breakaway_and_coulomb():
    kw = dict(breakaway_torque_nm=1500.0, coulomb_torque_nm=1200.0, shaft_damping_nms_per_rad=C)
    dt = make(**kw)
    dt.reset(0.0)
    for _ in range(1000):
        dt.step(0.01, 1000.0, 0.0)  # below breakaway: stays at rest
    assert abs(dt.state.omega_rotor_rad_s) < 1e-6
    dt = make(**kw)
    dt.reset(0.0)
    T = 20000.0
    for _ in range(1000):
        dt.step(0.01, T, 0.0)  # above breakaway: the whole drivetrain accelerates at (T - Tc)/J_total
    expected = (T - 1200.0) * 10.0 / dt.total_inertia_lss_kg_m2
    assert dt.state.omega_rotor_rad_s == pytest.approx(expected, rel=0.02)


def test_gearbox_efficiency_steady_state():
    eta = 0.97
    dt = make(gearbox_efficiency=eta)
    Q = 4e6
    dt.reset(1.2, shaft_torque_nm=Q)
    for _ in range(3000):
        dt.step(0.01, Q, eta * Q / N)  # generator takes eta*Q/N: steady state
    assert dt.state.omega_rotor_rad_s == pytest.approx(1.2, rel=1e-6)
    assert dt.state.twist_rad == pytest.approx(Q / K, rel=1e-4)
