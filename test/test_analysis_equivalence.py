"""Metrics from a bag equal the core batch runners' metrics on the same run.

The runner's time series are written to a bag on the TOPICS.md topics (every logged sample, the way
``write_runner_bag`` does), the bag is analyzed like a recorded one, and the figures are compared
with the runner's own metrics.json values (the same pure functions, fed from decoded messages).
"""
import math

import numpy as np
import pytest

from flightwind_ros.analysis.analyze import analyze_bag
from flightwind_ros.analysis.series_to_bag import write_runner_bag
from flightwind_ros.core.paths import config_path


def _close(a, b, rel, path=""):
    if isinstance(b, dict):
        for k, v in b.items():
            if k in a:
                _close(a[k], v, rel, f"{path}.{k}")
        return
    if isinstance(b, (int, float)) and not isinstance(b, bool) and b is not None:
        assert a == pytest.approx(b, rel=rel, abs=1e-12), path
    else:
        assert a == b, path


def test_quad_bag_metrics_equal_runner_metrics(tmp_path):
    from flightwind_ros.quad.sim import run_scenario

    res = run_scenario(config_path("scenarios", "quad_hover.yaml"), duration_s=4.0,
                       overrides={"wind": {"model": "step", "velocity_m_s": [0.5, 0.0, 0.0], "step_time_s": 1.0},
                                  "scenario": {"disturbance_time_s": 1.0}, "estimator": {"enabled": True}})
    run = res.metrics
    bag = write_runner_bag(tmp_path / "bag", quad_log=res.data,
                           run_info={"scenario": {"scenario": dict(res.scenario.scenario)}})
    got = analyze_bag(bag, tmp_path / "out", progress=False)["quad"]
    # position, attitude, reference: float64 in the messages -> equal to rounding
    for key in ("tracking_rms_m", "tracking_max_m", "tracking_rms_3d_m", "mean_abs_z_error_m", "max_tilt_deg",
                "attitude_oscillation_deg", "disturbance", "estimator_error"):
        _close(got[key], run[key], 1e-9, key)
    assert got["disturbance"]["pass"] == run["disturbance"]["pass"]
    # BatteryState carries float32 (sensor_msgs): equal to float32 resolution
    for key in ("min_battery_voltage_v", "energy_used_wh", "charge_used_ah", "final_soc"):
        assert got[key] == pytest.approx(run[key], rel=1e-6), key


def test_turbine_bag_metrics_equal_runner_metrics(tmp_path):
    from flightwind_ros.turbine.scenario import load_scenario
    from flightwind_ros.turbine.sim import run_scenario

    m = run_scenario(load_scenario(config_path("scenarios", "turbine_turbulent.yaml")), duration_s=30.0)
    series = m.pop("_series")
    from flightwind_ros.turbine.sim import load_rotor
    from flightwind_ros.turbine.turbine_params import load_turbine_params

    rotor, _ = load_rotor(load_turbine_params(m["turbine_file"]))
    info = {"scenario": {"name": m["scenario"]},
            "nodes": {"turbine_plant": {"rotor_radius_m": rotor.radius_m, "rho_kg_m3": rotor.rho}}}
    bag = write_runner_bag(tmp_path / "bag", turbine_series=series, run_info=info)
    got = analyze_bag(bag, tmp_path / "out", progress=False)["turbine"]
    assert got["source"].startswith("turbine_metrics")
    for key in ("power_elec_w", "power_aero_w", "cp_mean", "cp_at_mean_wind", "rotor_speed_rpm", "pitch_deg",
                "thrust_max_n", "tower_base_moment_max_nm", "tower_base_del_nm", "wind_m_s",
                "turbulence_intensity"):
        _close(got[key], m[key], 1e-9, key)
    # pitch rate: the runner divides by its step, the bag by the median stamp step (ns-rounded stamps)
    assert got["pitch_rate_max_deg_s"] == pytest.approx(m["pitch_rate_max_deg_s"], rel=1e-7)
    assert got["power_elec_10min_mean_w"] == m["power_elec_10min_mean_w"] == []
    # and the bag-only figures exist: DELs for m = 3, 4, 10 agree with the runner's m = 4 DEL at 1 Hz x T
    dur = series["t_s"][-1] - series["t_s"][0]
    d = got["fatigue"]["tower_moment_nm"]
    assert d["n_eq"] == pytest.approx(dur)
    assert d["del"]["m4"] == pytest.approx(m["tower_base_del_nm"], rel=1e-9)
    assert math.isfinite(got["spectra"]["tower_moment_nm"]["peak_hz"])
