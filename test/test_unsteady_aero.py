"""Unsteady rotor aerodynamics (flightwind_ros.turbine.unsteady): dynamic stall, dynamic inflow, low-pass."""
import math

import numpy as np
import pytest

from flightwind_ros.turbine.bem import BladeElementMomentum
from flightwind_ros.turbine.unsteady import ButterworthLowPass, OyeDynamicStall, UnsteadyRotorAero

DU25 = 5                      # airfoil index in the NREL 5-MW set
CHORD = 3.0
W_REL = 50.0


@pytest.fixture(scope="module")
def rotor():
    return BladeElementMomentum.from_config(None)


@pytest.fixture(scope="module")
def flat_rotor():
    """Uniform inflow, no tilt: no 3P ripple, so transients are clean."""
    return BladeElementMomentum.from_config(None, overrides={"shear_exponent": 0.0, "tilt_deg": 0.0})


def _oscillate(rotor, alpha0_deg, amp_deg, k_reduced, cycles=6, n_per_cycle=400):
    ds = OyeDynamicStall(rotor.airfoils, np.array([DU25]), np.array([CHORD]))
    omega = 2.0 * k_reduced * W_REL / CHORD
    period = 2 * math.pi / omega
    dt = period / n_per_cycle
    t = np.arange(cycles * n_per_cycle) * dt
    alpha = np.radians(alpha0_deg + amp_deg * np.sin(omega * t))
    ds.reset(alpha[:1])
    cl_dyn, cl_st = [], []
    for a in alpha:
        st = rotor.airfoils.evaluate(np.array([a]), np.array([DU25]))[0]
        cl_dyn.append(ds.step(dt, np.array([a]), np.array([W_REL]), st)[0])
        cl_st.append(st[0])
    last = slice((cycles - 1) * n_per_cycle, None)
    return alpha[last], np.array(cl_dyn)[last], np.array(cl_st)[last]


def test_dynamic_stall_hysteresis_loop_around_stall(rotor):
    alpha, cl, cl_st = _oscillate(rotor, 12.0, 6.0, k_reduced=0.1)
    area = abs(np.trapezoid(cl, alpha))                   # closed-loop integral of Cl d(alpha)
    assert area > 0.01
    up = np.gradient(alpha) > 0
    assert np.max((cl - cl_st)[up]) > 0.05                # stall delay on the upstroke
    assert np.min((cl - cl_st)[~up]) < -0.05              # delayed reattachment on the downstroke


def test_dynamic_stall_quasi_steady_limit(rotor):
    alpha, cl, cl_st = _oscillate(rotor, 12.0, 6.0, k_reduced=0.0005)
    assert np.max(np.abs(cl - cl_st)) < 0.01


def test_dynamic_stall_separation_lag_is_first_order(rotor):
    """After a step in alpha held constant, f relaxes as exp(-t/tau) with tau = 4 c / W (Oye)."""
    ds = OyeDynamicStall(rotor.airfoils, np.array([DU25]), np.array([CHORD]), time_factor=4.0)
    a_lo, a_hi = np.radians([4.0]), np.radians([20.0])
    ds.reset(a_lo)
    f0, f_st = ds.f.copy(), ds.static_f(a_hi)
    tau = 4.0 * CHORD / W_REL
    n = 50
    for _ in range(n):
        ds.step(tau / n, a_hi, np.array([W_REL]), np.zeros(1))
    assert f0[0] > f_st[0] + 0.3
    assert (ds.f[0] - f_st[0]) / (f0[0] - f_st[0]) == pytest.approx(math.exp(-1.0), rel=1e-9)


def test_constant_inputs_settle_on_steady_bem(rotor):
    aero = UnsteadyRotorAero(rotor)
    wind, omega = 10.0, 1.2
    steady = rotor.solve(wind, omega, 0.0)
    aero.reset(wind, omega, 0.0)
    q, t = [], []
    for _ in range(1500):
        a, b = aero.step(0.01, wind, omega, 0.0)
        q.append(a)
        t.append(b)
    period = int(round(2 * math.pi / omega / 3 / 0.01))     # one 3P period of samples
    assert np.mean(q[-period:]) == pytest.approx(steady.torque_nm, rel=0.005)
    assert np.mean(t[-period:]) == pytest.approx(steady.thrust_n, rel=0.005)
    assert np.ptp(q[-period:]) > 0.0                         # shear + tilt give a 3P ripple


def test_dynamic_inflow_pitch_step_overshoot_and_oye_decay(flat_rotor):
    aero = UnsteadyRotorAero(flat_rotor, dynamic_stall="none", torque_filter_hz=0.0)
    wind, omega = 10.0, 1.2
    p_old, p_new = math.radians(4.0), 0.0
    aero.reset(wind, omega, p_old)
    t_old = flat_rotor.solve(wind, omega, p_old).thrust_n
    t_new = flat_rotor.solve(wind, omega, p_new).thrust_n
    dt = 0.02
    thrust = np.array([aero.step(dt, wind, omega, p_new)[1] for _ in range(int(80 / dt))])
    time = dt * np.arange(1, thrust.size + 1)
    excess = thrust - t_new
    assert t_new > t_old
    assert excess[0] > 0.2 * (t_new - t_old)                  # frozen induction: thrust overshoots
    assert abs(excess[-1]) < 0.003 * t_new                     # settles on the new steady BEM thrust
    # e-folding time of the overshoot lies between Oye's tau2 (outboard) and tau1
    a = float(np.mean(flat_rotor.solve(wind, omega, p_new).a))
    tau1 = 1.1 / (1 - 1.3 * a) * flat_rotor.tip_radius_m / wind
    tau2_tip = (0.39 - 0.26) * tau1
    t_e = time[np.argmax(excess < excess[0] / math.e)]
    print(f"overshoot {excess[0] / 1e3:.1f} kN, e-folding {t_e:.2f} s, tau1 {tau1:.2f} s, tau2(tip) {tau2_tip:.2f} s")
    assert tau2_tip < t_e < tau1


def test_dynamic_inflow_off_is_quasi_steady(flat_rotor):
    aero = UnsteadyRotorAero(flat_rotor, dynamic_inflow=False, dynamic_stall="none", torque_filter_hz=0.0)
    aero.reset(10.0, 1.2, math.radians(4.0))
    q, t = aero.step(0.02, 10.0, 1.2, 0.0)
    steady = flat_rotor.solve(10.0, 1.2, 0.0)
    assert t == pytest.approx(steady.thrust_n, rel=1e-6)
    assert q == pytest.approx(steady.torque_nm, rel=1e-6)


def test_butterworth_gain_at_cutoff_is_minus_3db():
    dt, fc = 1e-3, 10.0
    lp = ButterworthLowPass(fc, 2)
    lp.reset(0.0)
    t = np.arange(int(2.0 / dt)) * dt
    y = np.array([lp(dt, math.sin(2 * math.pi * fc * ti)) for ti in t])
    amp = np.ptp(y[t > 1.0]) / 2.0
    assert amp == pytest.approx(1 / math.sqrt(2), rel=0.02)
    lp.reset(3.0)
    assert lp(dt, 3.0) == pytest.approx(3.0, rel=1e-12)      # steady state is kept through reset
    assert ButterworthLowPass(0.0)(dt, 5.0) == 5.0           # 0 Hz = off


def test_torque_filter_delays_a_torque_step(flat_rotor):
    fast = UnsteadyRotorAero(flat_rotor, dynamic_stall="none", torque_filter_hz=0.0)
    slow = UnsteadyRotorAero(flat_rotor, dynamic_stall="none", torque_filter_hz=10.0)
    for aero in (fast, slow):
        aero.reset(10.0, 1.2, math.radians(4.0))
    q_fast = fast.step(0.01, 10.0, 1.2, 0.0)[0]
    q_slow = slow.step(0.01, 10.0, 1.2, 0.0)[0]
    q0 = flat_rotor.solve(10.0, 1.2, math.radians(4.0)).torque_nm
    assert abs(q_slow - q0) < 0.5 * abs(q_fast - q0)


def test_step_rejects_bad_inputs_and_survives_zero_wind(rotor):
    aero = UnsteadyRotorAero(rotor)
    aero.reset(8.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="dt_s"):
        aero.step(0.0, 8.0, 1.0, 0.0)
    with pytest.raises(ValueError):
        aero.step(0.01, float("nan"), 1.0, 0.0)
    for _ in range(20):
        q, t = aero.step(0.01, 0.0, 1.0, 0.0)
    assert math.isfinite(q) and math.isfinite(t)
