"""Dips, LVRT curve and reactive-current response on waveforms with known timing."""
import math

import numpy as np
import pytest

from flightwind_ros.analysis import grid_metrics as gm
from analysis_helpers import grid_run, rise_time_one_cycle_mean


def test_lvrt_curve_gb_t_19963():
    assert gm.lvrt_curve([0.0, 0.3, 0.625]) == pytest.approx([0.2, 0.2, 0.2])
    # linear 0.2 -> 0.9 between 0.625 s and 2 s
    assert gm.lvrt_curve(1.3125) == pytest.approx(0.55)
    assert gm.lvrt_curve([2.0, 5.0]) == pytest.approx([0.9, 0.9])


def test_iq_requirement():
    assert gm.iq_required_pu(0.3) == pytest.approx(0.9)
    assert gm.iq_required_pu(0.95) == 0.0
    assert gm.iq_required_pu(0.05) == pytest.approx(1.05)  # floor of the rule at 0.2 pu


def test_dip_detection_and_first_order_response_time():
    dt, tau = 0.001, 0.02
    t, g = grid_run(duration_s=3.0, dt=dt, dip_start=1.0, dip_len=0.5, v_dip=0.3, tau_iq=tau)
    tv = t + dt                                   # the instants the samples describe (end of each step)
    dips = gm.find_dips(tv, g["v_grid_pu"])
    assert len(dips) == 1
    d = dips[0]
    assert d.t_start == pytest.approx(1.0) and d.duration_s == pytest.approx(0.5, abs=1e-9)
    assert d.v_residual == pytest.approx(0.3) and d.v_min == pytest.approx(0.3)
    # the lagging 0.1 s RMS starts the dip late and ends it late: what the analysis no longer uses
    lag = gm.find_dips(tv, g["v_rms_pu"])[0]
    assert lag.t_start - 1.0 > 0.005 and lag.t_end - 1.5 > 0.05
    rc = gm.reactive_current_response(tv, g["v_grid_pu"], g["i_q_pu"], d, settling=False)
    # first-order lag judged on one-cycle means: analytic 56.9 ms for tau = 20 ms (tau ln 10 = 46 ms unfiltered)
    assert rc["rise_time_s"] == pytest.approx(rise_time_one_cycle_mean(tau, dt), abs=1e-9)
    assert rc["rise_time_s"] == pytest.approx(tau * math.log(10 * tau * (math.exp(0.02 / tau) - 1) / 0.02),
                                              abs=1.5 * dt)
    assert rc["response_s"] == rc["rise_time_s"] and rc["compliant"] and rc["law_mean_pu"] == pytest.approx(0.9)
    assert rc["curve_compliant"] and rc["above_curve"]
    t2, g2 = grid_run(3.0, dt, 1.0, 0.5, 0.3, 0.03)
    slow = gm.reactive_current_response(t2 + dt, g2["v_grid_pu"], g2["i_q_pu"], d, settling=False)
    assert slow["rise_time_s"] == pytest.approx(rise_time_one_cycle_mean(0.03, dt), abs=1e-9)  # 80 ms
    assert not slow["compliant"]  # 80 ms > 75 ms
    # a current that never reaches 90 % of the law: rise time infinite, level fails
    weak = gm.reactive_current_response(tv, g["v_grid_pu"], 0.7 * g["i_q_pu"], d, settling=False)
    assert weak["rise_time_s"] == math.inf and not weak["level_ok"] and not weak["compliant"]


def test_judgement_is_the_core_judge():
    """With the run's own law the dip is judged by turbine.lvrt.judge_ride_through (rise and settling)."""
    from flightwind_ros.turbine.lvrt import LVRTSettings, judge_ride_through

    dt = 0.002
    t, g = grid_run(duration_s=3.0, dt=dt, dip_start=1.0, dip_len=0.5, v_dip=0.3, tau_iq=0.01)
    tv = t + dt
    s = LVRTSettings(k_factor=1.5, iq_max_pu=1.05)   # the core's law at the GB/T gain: 0.9 pu at 0.3 pu
    tr = np.zeros(t.size)
    tr[np.flatnonzero(tv > 2.0)[0]] = 1.0            # a trip 0.5 s after the clearance: not allowed
    d = gm.find_dips(tv, g["v_grid_pu"])[0]
    rc = gm.reactive_current_response(tv, g["v_grid_pu"], g["i_q_pu"], d, s, tripped=tr)
    core = judge_ride_through(tv, g["v_grid_pu"], tr > 0.5, g["i_q_pu"], 1.0, s, dip_end_s=1.5)
    for k in ("curve_compliant", "above_curve", "min_margin_pu", "rise_time_s", "response_time_s", "response_ok"):
        assert rc[k] == core[k], k
    assert rc["curve_compliant"] is False and rc["settling_judged"]
    assert rc["response_s"] == max(core["rise_time_s"], core["response_time_s"])


@pytest.mark.parametrize("v_dip, trip_after_s, passed, ride_through", [
    (0.3, 0.3, False, False),    # 0.3 pu is above the 0.2 pu curve: a trip 0.3 s in is a violation
    (0.1, 0.3, True, False),     # below the curve the trip is permitted (and stays latched to the end)
    (0.3, None, True, True),     # rode through
])
def test_ride_through_verdict_from_the_trip_signal(v_dip, trip_after_s, passed, ride_through):
    from flightwind_ros.analysis import grid_analysis

    dt = 0.005
    t, g = grid_run(duration_s=6.0, dt=dt, dip_start=1.0, dip_len=0.625, v_dip=v_dip)
    if trip_after_s is not None:
        g["tripped"] = (t + dt >= 1.0 + trip_after_s).astype(float)   # latched, as the protection does
    g["t"] = t
    m = grid_analysis.metrics(g, {})
    row = next(r for r in grid_analysis.criteria(m) if r["name"].startswith("LVRT ride-through"))
    assert row["passed"] is passed and m["lvrt"]["ride_through"] is ride_through
    assert m["dips"][0]["curve"]["above_curve"] is (v_dip >= 0.2)


def test_dips_within_the_hysteresis_band_are_not_lvrt_events():
    t = np.arange(0.0, 2.0, 0.01)
    v = np.ones_like(t)
    v[(t >= 0.5) & (t < 1.0)] = 0.2
    v[(t >= 1.02) & (t < 1.04)] = 0.895      # the terminal voltage's post-clearance swing
    dips = gm.find_dips(t, v)
    assert len(dips) == 1 and dips[0].t_start == pytest.approx(0.5) and dips[0].t_end == pytest.approx(1.0)


def test_lvrt_timeline_flags_trip_above_curve():
    t = np.arange(0, 4, 0.001)
    v = np.where((t >= 1) & (t < 2.5), 0.5, 1.0)  # 0.5 pu: above the curve until 1 + 1.0 s (curve 0.5 at 0.98 s)
    dips = gm.find_dips(t, v)
    tripped = np.zeros_like(t)
    ok = gm.lvrt_timeline(t, v, dips, tripped)
    assert ok["compliant"] is True
    # the curve reaches 0.5 pu at 0.625 + 0.3/0.7*1.375 = 1.214 s after the fault
    t_cross = 0.625 + (0.5 - 0.2) / 0.7 * 1.375
    below = ok["state"] == 2
    assert t[below][0] - 1.0 == pytest.approx(t_cross, abs=0.002)
    early = tripped.copy()
    early[(t > 1.5)] = 1.0  # trips 0.5 s into the dip, while still above the curve
    bad = gm.lvrt_timeline(t, v, dips, early)
    assert bad["compliant"] is False and bad["first_violation_s"] == pytest.approx(1.501, abs=0.002)
    late = tripped.copy()
    late[(t > 1.0 + t_cross + 0.01)] = 1.0  # trips only once below the curve: allowed
    assert gm.lvrt_timeline(t, v, dips, late)["compliant"] is True


def test_dip_metrics_pre_and_during():
    t, g = grid_run(duration_s=3.0, dt=0.001, dip_start=1.0, dip_len=0.5, v_dip=0.3, p_w=4e6)
    d = gm.find_dips(t, g["v_grid_pu"])[0]
    m = gm.dip_metrics(t, {"p_grid_w": g["p_grid_w"], "v_rms_pu": g["v_rms_pu"]}, d)
    assert m["p_grid_w"]["pre"] == pytest.approx(4e6)
    assert m["p_grid_w"]["min"] == pytest.approx(1.2e6)
    assert m["p_recovery_s"] == pytest.approx(0.0, abs=0.002)


def test_curve_and_limit_from_run_info():
    from flightwind_ros.analysis import grid_analysis

    info = {"nodes": {"grid_interface": {"lvrt.curve_time_s": [0.0, 0.625, 3.0],
                                         "lvrt.curve_voltage_pu": [0.2, 0.2, 0.9], "lvrt.response_time_s": 0.06}}}
    code = grid_analysis.grid_code(info)
    assert code["curve"] == ((0.0, 0.2), (0.625, 0.2), (3.0, 0.9)) and code["response_limit_s"] == 0.06
    assert code["name"] == "the run's LVRT curve (run_info)"
    # the run states a curve but no law: the LVRT model's defaults (k = 2, knee 0.9, cap 1.0 pu)
    assert code["settings"].k_factor == 2.0 and "defaults" in code["sources"]["law"]
    gb = grid_analysis.grid_code({})
    assert gb["curve"] == gm.GB_T_19963_LVRT and gb["response_limit_s"] == 0.075 and gb["name"] == "GB/T 19963-2011"
    assert gb["law"] == "Iq = min(1.5 (0.9 - Ut), 1.05) pu" and not gb["settling"]
    # nested ros__parameters layout and the law from run_info
    nested = grid_analysis.grid_code({"nodes": {"g": {"params": {"lvrt": {"k_factor": 1.5, "iq_max_pu": 1.05}}}}})
    assert nested["settings"].k_factor == 1.5 and nested["sources"]["law"] == "the run's lvrt.* (run_info)"
    assert nested["name"] == "GB/T 19963-2011"                     # no curve stated: the default curve

    def judged(tau, run_info):
        t, g = grid_run(duration_s=3.0, dt=0.001, dip_start=1.0, tau_iq=tau)
        g["t"] = t
        m = grid_analysis.metrics(g, run_info)
        assert m["sample_time"].startswith("stamp + 1 ms")        # averaged-model convention
        assert m["dips"][0]["t_start_s"] == pytest.approx(1.0)
        return next(r for r in grid_analysis.criteria(m) if "response" in r["name"])

    # k = 1.5, cap 1.05: the same law as GB/T for this dip (0.9 pu at 0.3 pu), different limits
    info_law = {"nodes": {"grid_interface": dict(info["nodes"]["grid_interface"], **{"lvrt.k_factor": 1.5,
                                                                                     "lvrt.iq_max_pu": 1.05})}}
    fast = 0.015                                  # 45.6 ms analytic (one-cycle means)
    assert judged(fast, {})["passed"] and judged(fast, {})["limit"] == pytest.approx(75.0)
    assert judged(fast, info_law)["passed"] and judged(fast, info_law)["limit"] == pytest.approx(60.0)
    mid = 0.025                                   # 68.2 ms: passes 75, fails 60
    r = judged(mid, {})
    assert r["passed"] and r["value"] == pytest.approx(1e3 * rise_time_one_cycle_mean(mid, 0.001), abs=1e-6)
    assert not judged(mid, info_law)["passed"]
