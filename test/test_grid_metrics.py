"""Dips, LVRT curve and reactive-current response on waveforms with known timing."""
import math

import numpy as np
import pytest

from flightwind_ros.analysis import grid_metrics as gm
from analysis_helpers import grid_run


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
    dips = gm.find_dips(t, g["v_rms_pu"])
    assert len(dips) == 1
    d = dips[0]
    assert d.t_start == pytest.approx(1.0) and d.duration_s == pytest.approx(0.5, abs=2 * dt)
    assert d.v_residual == pytest.approx(0.3)
    rc = gm.reactive_current_response(t, g["v_rms_pu"], g["i_q_pu"], d)
    # first-order lag reaches 90 % after tau ln 10 = 46.05 ms (to one sample)
    assert rc["response_time_s"] == pytest.approx(tau * math.log(10), abs=1.5 * dt)
    assert rc["compliant"]
    slow = gm.reactive_current_response(*grid_run(3.0, dt, 1.0, 0.5, 0.3, 0.05)[0:1],
                                        grid_run(3.0, dt, 1.0, 0.5, 0.3, 0.05)[1]["v_rms_pu"],
                                        grid_run(3.0, dt, 1.0, 0.5, 0.3, 0.05)[1]["i_q_pu"], d)
    assert slow["response_time_s"] == pytest.approx(0.05 * math.log(10), abs=1.5 * dt)
    assert not slow["compliant"]  # 115 ms > 75 ms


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
    d = gm.find_dips(t, g["v_rms_pu"])[0]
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
    assert grid_analysis.grid_code({})["curve"] == gm.GB_T_19963_LVRT
    t, g = grid_run(duration_s=3.0, dt=0.001, dip_start=1.0, tau_iq=0.022)  # 90 % after 50.7 ms
    g["t"] = t
    strict = grid_analysis.criteria(grid_analysis.metrics(g, info))
    loose = grid_analysis.criteria(grid_analysis.metrics(g, {}))
    resp = lambda rows: next(r for r in rows if "response" in r["name"])  # noqa: E731
    assert resp(loose)["passed"] and resp(loose)["limit"] == pytest.approx(75.0)
    assert resp(strict)["passed"] and resp(strict)["limit"] == pytest.approx(60.0)
    t2, g2 = grid_run(duration_s=3.0, dt=0.001, dip_start=1.0, tau_iq=0.03)  # 69 ms: passes 75, fails 60
    g2["t"] = t2
    assert resp(grid_analysis.criteria(grid_analysis.metrics(g2, {})))["passed"]
    assert not resp(grid_analysis.criteria(grid_analysis.metrics(g2, info)))["passed"]
