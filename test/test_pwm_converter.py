"""Switched two-level converter (carrier PWM): the modulator against the analytic PWM spectrum
(Black's Bessel-function solution of naturally sampled SPWM), volt-second exactness, dead-time
voltage loss, the switched DFIG network against the averaged model, and bad inputs."""
import math

import numpy as np
import pytest
from scipy.special import jv

from flightwind_ros.core.params import ConfigError
from flightwind_ros.turbine import pwm_converter as pwm
from flightwind_ros.turbine.grid_interface import GridInterface

VDC = 1000.0
F0 = 50.0
RATED_W = 1173.7 * math.pi / 30.0
RATED_T = 43093.55


def _modulate(m_index, modulation="spwm", sampling="natural", step_s=1e-6, duration=0.2, current=None,
              dead_time_s=0.0):
    st = pwm.PWMSettings.from_values({"pwm.modulation": modulation, "pwm.sampling": sampling,
                                      "pwm.step_s": step_s, "pwm.dead_time_s": dead_time_s})
    ref = lambda t: m_index * VDC / 2 * np.exp(2j * np.pi * F0 * np.asarray(t))  # noqa: E731
    t, fr = pwm.modulate_open_loop(ref, VDC, duration, st, current=current)
    return st, t, fr


def _line(x, f_hz, duration):
    """Complex peak amplitude of the FFT line at f_hz (record = whole number of its periods)."""
    spec = np.fft.rfft(x) / x.size * 2.0
    return spec[int(round(f_hz * duration))]


def test_natural_spwm_fundamental_and_sidebands_match_the_bessel_solution():
    """Naturally sampled SPWM, M = 0.8, f_c/f_0 = 40: the leg voltage has the fundamental M V_dc/2 and
    lines at m f_c + n f_0 of amplitude (2 V_dc / (m pi)) |J_n(m pi M / 2)| |sin((m + n) pi / 2)|
    (Black 1953; Holmes & Lipo 2003, eq. 3.33)."""
    m_index, dur = 0.8, 0.2
    st, t, fr = _modulate(m_index, duration=dur)
    leg = pwm.CarrierModulator.pole_voltages(fr, VDC)[0]
    phase = pwm.CarrierModulator.phase_voltages(fr, VDC)[0]
    assert abs(_line(leg, F0, dur)) == pytest.approx(m_index * VDC / 2, rel=1e-4)
    fc = st.carrier_hz
    for m, n in ((1, 0), (1, 2), (1, -2), (1, 4), (2, 1), (2, -1), (2, 3), (3, 0), (3, 2)):
        expected = 2 * VDC / (m * np.pi) * abs(jv(n, m * np.pi * m_index / 2)) * abs(math.sin((m + n) * np.pi / 2))
        got = abs(_line(leg, m * fc + n * F0, dur))
        assert got == pytest.approx(expected, rel=2e-3, abs=0.05), (m, n)
        # zero-sequence lines (n = 0 mod 3, the carrier itself included) are absent from the phase voltage
        if n % 3 == 0:
            assert abs(_line(phase, m * fc + n * F0, dur)) < 0.05
        else:
            assert abs(_line(phase, m * fc + n * F0, dur)) == pytest.approx(got, rel=1e-3, abs=0.05)


@pytest.mark.parametrize("modulation,sampling,m_index", [
    ("spwm", "natural", 0.5), ("spwm", "regular", 0.5), ("spwm", "regular", 0.95),
    ("svpwm", "natural", 0.9), ("svpwm", "regular", 0.9), ("svpwm", "regular", 1.12)])
def test_fundamental_is_m_vdc_over_2_in_the_linear_region(modulation, sampling, m_index):
    """Phase-voltage fundamental = M V_dc/2 (SPWM linear to M = 1, SVPWM to 2/sqrt 3 = 1.155)."""
    _, _, fr = _modulate(m_index, modulation, sampling)
    v1 = abs(_line(pwm.CarrierModulator.phase_voltages(fr, VDC)[0], F0, 0.2))
    assert v1 == pytest.approx(m_index * VDC / 2, rel=5e-4)


def test_spwm_overmodulates_beyond_m_1_where_svpwm_stays_linear():
    st = pwm.PWMSettings.from_values({"pwm.modulation": "spwm", "pwm.step_s": 2e-6})
    mod = pwm.CarrierModulator(st.steps, st.updates_per_carrier, "spwm")
    mod_sv = pwm.CarrierModulator(st.steps, st.updates_per_carrier, "svpwm")
    refs = pwm.leg_references(1.1 * VDC / 2 * np.exp(1j * np.linspace(0, 2 * np.pi, 40)), VDC)
    for k in range(refs.shape[1]):
        mod.fractions(refs[:, k], k)
        mod_sv.fractions(refs[:, k], k)
    assert mod.overmodulated > 0 and mod_sv.overmodulated == 0


def test_regular_sampling_applies_the_exact_volt_seconds():
    """Each controller interval, each leg's mean voltage equals its held reference exactly (no edge quantisation)."""
    rng = np.random.default_rng(3)
    for upc, steps in ((2, 7), (1, 10)):
        mod = pwm.CarrierModulator(steps, upc, "spwm")
        for k in range(20):
            m = rng.uniform(-1, 1, 3)
            fr = mod.fractions(m, k)
            assert np.allclose(fr.mean(axis=1), (1 + m) / 2, atol=1e-12)


def test_dead_time_voltage_loss_matches_td_fc_vdc():
    """With the current in phase with the voltage, each leg loses t_d V_dc per switching period against the
    current sign: a square wave of t_d f_c V_dc whose fundamental (4/pi) t_d f_c V_dc opposes the current."""
    m_index, td = 0.8, 4e-6
    cur = lambda t: np.exp(2j * np.pi * F0 * np.asarray(t))  # noqa: E731
    st, _, fr = _modulate(m_index, "spwm", "regular", current=cur, dead_time_s=td)
    assert st.dead_time_s == pytest.approx(td)
    v1 = _line(pwm.CarrierModulator.phase_voltages(fr, VDC)[0], F0, 0.2)
    _, _, fr0 = _modulate(m_index, "spwm", "regular")
    v1_ideal = _line(pwm.CarrierModulator.phase_voltages(fr0, VDC)[0], F0, 0.2)
    loss = (v1_ideal - v1).real          # in phase with the current (cos reference)
    assert loss == pytest.approx(4 / np.pi * td * st.carrier_hz * VDC, rel=0.03)


def test_analytic_sideband_positions_and_sequences():
    lines = pwm.analytic_sidebands(2000.0, 50.0, m_max=2, n_max=4)
    got = {(d["m"], d["n"]): (d["f_hz"], d["sequence"]) for d in lines}
    assert (1, 0) not in got and (2, 3) not in got                 # zero sequence: no current
    assert got[(1, -2)] == (1900.0, "positive") and got[(1, 2)] == (2100.0, "negative")
    assert got[(2, 1)] == (4050.0, "positive") and got[(2, -1)] == (3950.0, "negative")
    # rotor side at slip -0.2 (f_0 = -10 Hz) seen from the stator (+60 Hz): 2 f_c +- f_r lands on 2 f_c +- f_s
    st = {(d["m"], d["n"]): d["f_hz"] for d in pwm.analytic_sidebands(2000.0, -10.0, 60.0, 2, 4)}
    assert (st[(1, -2)], st[(1, 2)], st[(2, 1)], st[(2, -1)]) == (2080.0, 1920.0, 4050.0, 3950.0)


@pytest.fixture(scope="module")
def switched_pair():
    return pwm.SwitchedGridInterface.from_config(None)


def test_averaged_converters_reproduce_the_averaged_model_exactly():
    """pwm.rsc = pwm.gsc = averaged: the switched model's plant/controller/frame code stays on the
    GridInterface steady state (only the PWM then differs)."""
    sw, gi = pwm.SwitchedGridInterface.from_config(None, {"pwm.rsc": "averaged", "pwm.gsc": "averaged"})
    r = sw.run(RATED_W, RATED_T, 0.05, 0.02)
    av = r["averaged"]
    for k in ("i_s", "i_r", "i_f"):
        assert np.max(np.abs(r[k] - av[k])) < 1e-10
    assert -np.mean(r["torque_pu"]) * gi.p.t_base_nm == pytest.approx(RATED_T, rel=1e-10)


def test_switched_voltage_fundamental_equals_the_averaged_command(switched_pair):
    """The switched rotor voltage's fundamental (rotor frame, slip frequency) equals the averaged model's
    rotor-voltage command, turned into rotor volts."""
    sw, gi = switched_pair
    r = sw.run(RATED_W, RATED_T, 0.35, 0.23)           # 2 rotor cycles of 8.685 Hz after settling
    f_r = abs(gi.p.slip(RATED_W)) * gi.p.f_hz
    n = int(round(2 / f_r / r["step_s"]))
    v = r["v_r_rotor"][-n:]
    # positive/negative sequence fundamental at the complex frequency s f_s of the rotor frame
    t = r["t_s"][-n:]
    v1 = np.mean(v * np.exp(-1j * gi.p.slip(RATED_W) * gi.p.omega_b * t))
    assert abs(v1) == pytest.approx(abs(r["averaged"]["v_r"]), rel=2e-3)


def test_bad_inputs_give_config_errors():
    with pytest.raises(ConfigError, match="pwm.step_s.*20 needed"):
        pwm.PWMSettings.from_values({"pwm.step_s": 3e-5})
    with pytest.raises(ConfigError, match="pwm.carrier_hz.*20 x the 50 Hz"):
        pwm.SwitchedGridInterface.from_config(None, {"pwm.carrier_hz": 600.0})
    with pytest.raises(ConfigError, match="pwm.dead_time_s"):
        pwm.PWMSettings.from_values({"pwm.dead_time_s": 1e-6, "pwm.step_s": 5e-6})
    with pytest.raises(ConfigError, match="pwm.modulation"):
        pwm.PWMSettings.from_values({"pwm.modulation": "hysteresis"})
    with pytest.raises(ConfigError, match="grid.dip.enabled"):
        pwm.SwitchedGridInterface.from_config(None, {"grid.dip.enabled": True})
    gi = GridInterface.from_config(None)                       # 4 kHz controller
    with pytest.raises(ConfigError, match="pwm.carrier_hz.*must be 2000"):
        pwm.SwitchedGridInterface(gi, pwm.PWMSettings.from_values({"pwm.carrier_hz": 3000.0}))
