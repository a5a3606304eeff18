"""Grid source, RMS detection, reactive-current laws, grid-code curve, and the 20 % / 625 ms
LVRT ride-through of the DFIG with an inertia-only mechanical stand-in."""
import math

import numpy as np
import pytest

from flightwind_ros.turbine.grid import Grid
from flightwind_ros.turbine.grid_interface import GridInterface
from flightwind_ros.turbine.lvrt import (LVRTSettings, SlidingRMS, curve_voltage, judge_ride_through,
                                         reactive_current_law)

RATED_W = 1173.7 * math.pi / 30.0
RATED_T = 43093.55
# NREL 5-MW inertia referred to the HSS: rotor 38,759,227 + hub 115,926 kg m^2 over 97^2, plus generator 534.116
J_HSS = (38759227.0 + 115926.0) / 97.0 ** 2 + 534.116


def test_dip_profile_and_frequency_phase():
    g = Grid(voltage_pu=1.0)
    g.add_dip(1.0, 0.2, 0.625, recovery_s=2.0)
    assert g.magnitude_pu(0.99) == 1.0
    assert g.magnitude_pu(1.3) == 0.2
    assert g.magnitude_pu(1.625 + 1.0) == pytest.approx(0.6)       # halfway up the ramp
    assert g.magnitude_pu(3.7) == 1.0
    assert not g.is_quiet(0.9, 1.01) and g.is_quiet(0.0, 0.99) and g.is_quiet(3.7, 4.0)
    from flightwind_ros.turbine.grid import FrequencyEvent
    ev = FrequencyEvent(0.5, -0.5, rocof_hz_per_s=1.0)
    t = np.linspace(0, 3, 30001)
    dev = np.array([ev.deviation_hz(x) for x in t])
    phase_num = 2 * math.pi * np.trapezoid(dev, t)
    assert ev.phase_rad(3.0) == pytest.approx(phase_num, rel=1e-4)


def test_sliding_rms_matches_analytic_window():
    r = SlidingRMS(0.1, initial=1.0)
    dt = 1e-3
    for _ in range(30):                      # 30 ms at 0.2 pu after 1.0 pu
        r.push(0.2, dt)
    assert r.value == pytest.approx(math.sqrt((0.07 * 1.0 + 0.03 * 0.04) / 0.1), rel=1e-9)
    for _ in range(200):
        r.push(0.2, dt)
    assert r.value == pytest.approx(0.2)


@pytest.mark.parametrize("law,v,expected", [
    ("seed", 0.6, 0.6), ("seed", 0.95, 0.075), ("seed", 0.2, 1.0),       # 1.5 (1 - V), capped at 1 pu
    ("grid_code", 0.6, 0.6), ("grid_code", 0.95, 0.0), ("grid_code", 0.2, 1.0),   # 2 (0.9 - V)
])
def test_reactive_current_laws(law, v, expected):
    assert reactive_current_law(v, LVRTSettings(law=law)) == pytest.approx(expected)


def test_grid_code_curve_points():
    s = LVRTSettings()
    assert curve_voltage(0.0, s) == 0.2 and curve_voltage(0.625, s) == 0.2
    assert curve_voltage(0.625 + 2.375 / 2, s) == pytest.approx(0.55)
    assert curve_voltage(3.0, s) == pytest.approx(0.9) and curve_voltage(10.0, s) == pytest.approx(0.9)


def run_dip(residual, overrides=None, duration=0.625, t_end=2.4, dt=0.002, dip_start=0.5):
    """Constant aerodynamic torque (= rated) on the NREL HSS inertia, torque reference held at rated."""
    gi = GridInterface.from_config(None, overrides=overrides)
    gi.grid.add_dip(dip_start, residual, duration)
    w = RATED_W
    gi.reset(w, RATED_T)
    rec = {k: [] for k in ("t", "v", "vs", "iq", "ir", "trip", "w", "cb", "vdc")}
    t = 0.0
    while t < t_end - 1e-9:
        out = gi.step(dt, w, RATED_T, t)
        t += dt
        w += dt * (RATED_T - out["torque_em_nm"]) / J_HSS
        rec["t"].append(t)
        rec["v"].append(out["v_grid_pu"])
        rec["iq"].append(out["i_q_pu"])
        rec["ir"].append(out["i_rotor_pu"])
        rec["trip"].append(out["tripped"])
        rec["w"].append(w)
        rec["cb"].append(out["crowbar_on"])
        rec["vdc"].append(out["v_dc_v"])
        rec["vs"].append(out["v_source_pu"])
    return gi, {k: np.array(v) for k, v in rec.items()}


@pytest.fixture(scope="module")
def dip20():
    return run_dip(0.2)


def test_lvrt_20pc_625ms_ridden_through(dip20):
    gi, r = dip20
    s = gi.lvrt_settings
    # curve on the grid-side voltage (the dip imposed by the test), law on the terminal voltage
    j = judge_ride_through(r["t"], r["vs"], r["trip"], r["iq"], 0.5, s, v_law_pu=r["v"], dip_end_s=0.5 + 0.625)
    assert not r["trip"].any(), gi.trip_reason
    assert j["curve_compliant"] and j["above_curve"]
    # reactive current reaches the law (here its 1 pu cap) within the required 60 ms and holds it
    assert j["response_time_s"] <= s.response_time_s, j
    assert j["response_ok"]
    during = (r["t"] > 0.5 + 0.1) & (r["t"] < 1.1)
    assert np.mean(r["iq"][during]) == pytest.approx(1.0, abs=0.05)


def test_lvrt_rotor_current_and_dc_link_within_limits(dip20):
    gi, r = dip20
    assert gi.lvrt.crowbar_firings >= 1                        # the 80 % dip needs the crowbar
    assert gi.peak_converter_current_pu < gi.ir_trip           # converter never above its 2 pu trip
    assert np.max(r["vdc"]) < gi.vdc_trip
    assert gi.peak_rotor_current_pu > gi.ir_trip               # the winding current the crowbar took over
    # crowbar resistor energy = integral of R_cb |i_r|^2 over the crowbar samples of the 4 kHz event log
    log = np.array(gi.event_log, float)
    cb = log[:, 5] > 0.5
    e_log = gi.r_cb * gi.p.s_base_va * np.sum(log[cb, 4] ** 2) * gi.ts
    assert gi.e_crowbar_j == pytest.approx(e_log, rel=0.05)
    assert 0.0 < gi.e_crowbar_j < gi.crowbar_energy_rating_j
    # after the dip: back to normal operation, crowbar off, torque reference held again
    assert not r["cb"][-1]
    assert r["v"][-1] == pytest.approx(1.0, abs=0.01)


def test_lvrt_rotor_speed_bounded(dip20):
    _, r = dip20
    # inertia-only stand-in with the full aerodynamic torque kept: the unbalance during the dip
    # (~0.8 x rated torque for ~0.7 s on 4650 kg m^2) gives an analytic upper bound of the speed rise
    bound = RATED_W + 0.9 * RATED_T * 0.8 / J_HSS
    assert np.max(r["w"]) < bound
    assert np.max(r["w"]) < 1.06 * RATED_W
    assert abs(r["w"][-1] - r["w"][-50]) / RATED_W < 1e-3     # settled again at the end


def test_shallow_dip_follows_unsaturated_law():
    gi, r = run_dip(0.6, t_end=1.3)
    j = judge_ride_through(r["t"], r["vs"], r["trip"], r["iq"], 0.5, gi.lvrt_settings, v_law_pu=r["v"],
                           dip_end_s=1.125)
    assert not r["trip"].any()
    assert j["response_ok"], j
    during = (r["t"] > 0.65) & (r["t"] < 1.1)
    law = np.array([reactive_current_law(v, gi.lvrt_settings) for v in r["v"]])
    assert np.all(law[during] < 0.99)                          # law not at its cap: the gain matters
    assert np.mean(r["iq"][during]) == pytest.approx(np.mean(law[during]), abs=0.05)


def test_law_window_response():
    """With the seed's 0.1 s RMS window in the law the reactive response is too slow (documented choice)."""
    gi, r = run_dip(0.6, overrides={"lvrt.control_window_s": 0.1}, t_end=1.3)
    j = judge_ride_through(r["t"], r["vs"], r["trip"], r["iq"], 0.5, gi.lvrt_settings, v_law_pu=r["v"],
                           dip_end_s=1.125)
    assert j["response_time_s"] > gi.lvrt_settings.response_time_s


def test_chopper_alone_cannot_ride_through_deep_dip():
    """Without the crowbar the RSC saturates on the natural-flux EMF and trips on over-current."""
    gi, r = run_dip(0.2, overrides={"lvrt.protection": "chopper"}, t_end=0.6)
    assert r["trip"].any() and "over-current" in gi.trip_reason
    j = judge_ride_through(r["t"], r["vs"], r["trip"], r["iq"], 0.5, gi.lvrt_settings, v_law_pu=r["v"])
    assert not j["curve_compliant"]
