"""Closed loop (plant + sensors + estimator + controller): the issue's acceptance figures.

Thresholds and why:
- hover, truth in the loop: |error| < 1 cm for 10 s (issue requirement).
- step 1 m (x and z), ideal set-point step: z rise time < 0.6 s, overshoot < 30 % (the 40° phase-margin
  design gives ~20 %), settled to 2 % within 4 s.
- circle R = 2 m at 2 m/s and figure-8: truth in the loop, per-axis RMS < 3 cm, max < 8 cm (feed-forward
  of the reference acceleration; the residue is the attitude-loop lag of ~0.1 s at 2-4 m/s²).
- figure-8 with the estimator in the loop: within 0.2 m RMS per axis of the truth run (GPS 1 m
  horizontal noise, 0.5 s latency, filtered to ~0.1 m position error).
- wind step (seed): z error < 0.3 m, roll oscillation < 5°.
"""
import json

import numpy as np
import pytest

from flightwind_ros.core.params import ConfigError
from flightwind_ros.core.paths import config_path
from flightwind_ros.quad.controller import check_bandwidth_rule, load_controller_params
from flightwind_ros.quad.scenario import load_scenario
from flightwind_ros.quad.sim import run_scenario
from flightwind_ros.quad.trajectory import InfeasibleTrajectoryError
from flightwind_ros.quad.vehicle import load_vehicle


def sc(name):
    return str(config_path("scenarios", name + ".yaml"))


def test_hover_within_1cm_for_10s():
    m = run_scenario(sc("quad_hover"), duration_s=10.0, estimator_enabled=False).metrics
    assert max(m["tracking_max_m"].values()) < 0.01
    assert m["sim_duration_s"] == pytest.approx(10.0)
    assert m["real_time_factor"] > 0


def test_step_response():
    m = run_scenario(sc("quad_step"), duration_s=6.0).metrics
    z = m["step_response"]["z"]
    assert z["rise_time_s"] < 0.6 and z["overshoot_pct"] < 30 and z["settling_time_s"] < 4.0
    assert m["step_response"]["x"]["overshoot_pct"] < 30


@pytest.mark.parametrize("name,duration", [("quad_circle", 10.0), ("quad_figure8", 12.0)])
def test_tracking_truth_in_loop(name, duration):
    m = run_scenario(sc(name), duration_s=duration, estimator_enabled=False).metrics
    assert max(m["tracking_rms_m"].values()) < 0.03, m["tracking_rms_m"]
    assert max(m["tracking_max_m"].values()) < 0.08, m["tracking_max_m"]


def test_estimator_in_loop_figure8_close_to_truth_run():
    truth = run_scenario(sc("quad_figure8"), duration_s=12.0, estimator_enabled=False).metrics
    est = run_scenario(sc("quad_figure8"), duration_s=12.0, estimator_enabled=True).metrics
    for a in "xyz":
        assert est["tracking_rms_m"][a] - truth["tracking_rms_m"][a] < 0.2
    assert est["estimator_error"]["tilt_max_deg"] < 1.0


def test_wind_step_passes_seed_criteria(tmp_path):
    res = run_scenario(sc("quad_wind_step"), duration_s=6.0, out_dir=str(tmp_path))
    d = res.metrics["disturbance"]
    assert d["pass"], d["reasons"]
    assert d["z_error_max_m"] < 0.3 and d["roll_oscillation_deg"] < 5.0
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert set(saved["tracking_rms_m"]) == {"x", "y", "z"} and "real_time_factor" in saved
    data = np.load(tmp_path / "timeseries.npz")
    assert len(data["t_s"]) == 600


def test_anti_windup_prevents_overshoot_of_saturated_altitude_step():
    """10 m altitude set-point step (1.5 -> 11.5 m): thrust saturates for ~1 s, then the braking curve limits the
    climb. Protected integrator (conditional integration + bound): it recovers with little overshoot (<= 10 %);
    unprotected: the integral winds up over the climb and the vehicle overshoots by more than the step (> 100 %).

    Why the protected case used to overshoot 51 %: not the integrator (it was frozen) but the linear LQR law
    itself under asymmetric thrust limits. At full thrust the F450 climbs at +15.6 m/s²; the linear PD switches
    to braking at 13.7 m/s, but cutting thrust to f_min only gives g - f_min/m = 8.8 m/s² of deceleration, so it
    coasts ~5 m past the target. The position loop now limits the closing speed its proportional term asks for
    to the braking curve sqrt(2 f a_avail |e|) (lqr_position.py), which keeps the climb brakeable; small errors
    (< 0.5 m vertically) keep the exact LQR law.
    """
    ov = {"trajectory": {"end_m": [0.0, 0.0, 11.5], "duration_s": 8.0}, "scenario": {"duration_s": 8.0}}
    prot = run_scenario(sc("quad_step"), overrides=ov, controller_overrides={"position.anti_windup": "clamp"})
    raw = run_scenario(sc("quad_step"), overrides=ov, controller_overrides={"position.anti_windup": "none"})
    o_p = prot.metrics["step_response"]["z"]["overshoot_pct"]
    o_r = raw.metrics["step_response"]["z"]["overshoot_pct"]
    assert o_p <= 10.0 and o_r > 100.0, (o_p, o_r)
    assert prot.metrics["step_response"]["z"]["settling_time_s"] < 4.0


def test_bandwidth_rule_rejects_slow_attitude_loop():
    veh = load_vehicle()
    p = load_controller_params(overrides={"attitude": {"kp": [4.0, 4.0, 4.0], "kd": [3.0, 3.0, 3.0],
                                                       "ki": [0.5, 0.5, 0.5]}})
    with pytest.raises(ConfigError) as exc:
        check_bandwidth_rule(p, veh)
    msg = str(exc.value)
    assert "inner (roll/pitch) loop bandwidth" in msg and "outer (x/y position) loop bandwidth" in msg
    good = check_bandwidth_rule(load_controller_params(), veh)
    assert good["bandwidth_ratio"] >= 3.0


def test_sample_time_must_be_multiple_of_plant_step():
    with pytest.raises(ConfigError, match="integer multiple of plant.dt_s"):
        run_scenario(sc("quad_hover"), duration_s=0.1, controller_overrides={"attitude.rate_hz": 400.0,
                                                                             "position.rate_hz": 100.0},
                     overrides={"vehicle": {"plant_dt_s": 0.001}})


def test_infeasible_reference_rejected_and_retimed():
    ov = {"trajectory": {"period_s": 2.0}}
    with pytest.raises(InfeasibleTrajectoryError):
        run_scenario(sc("quad_figure8"), duration_s=0.1, overrides=ov)
    ov["trajectory"]["retime"] = True
    m = run_scenario(sc("quad_figure8"), duration_s=0.1, overrides=ov).metrics
    assert m["trajectory_time_scale"] > 1


def test_unknown_sections_ignored_and_bad_values_named(tmp_path):
    text = open(sc("quad_hover")).read() + "\nnodes:\n  plant: {rate_hz: 1000}\n"
    f = tmp_path / "s.yaml"
    f.write_text(text.replace("../vehicles/f450.yaml", str(config_path("vehicles", "f450.yaml")))
                 .replace("../controllers/cascade.yaml", str(config_path("controllers", "cascade.yaml"))))
    s = load_scenario(f)
    assert "nodes" in s.extra
    f.write_text(f.read_text().replace("duration_s: 10.0\n  seed", "duration_s: -1.0\n  seed"))
    with pytest.raises(ConfigError, match="scenario.duration_s"):
        load_scenario(f)


@pytest.mark.parametrize("ctrl", [{"type": "full_state_lqr"}, {"attitude.law": "sliding_mode"}])
def test_alternative_controllers_fly_the_figure8(ctrl):
    m = run_scenario(sc("quad_figure8"), duration_s=8.0, estimator_enabled=False, controller_overrides=ctrl).metrics
    assert max(m["tracking_rms_m"].values()) < 0.05, m["tracking_rms_m"]


def test_cli_json(capsys):
    from flightwind_ros.cli import main

    assert main(["sim", "quad", "--scenario", "quad_hover", "--duration", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["sim_duration_s"] == pytest.approx(1.0) and "tracking_max_m" in out
    assert main(["tune", "quad", "--json"]) == 0
    t = json.loads(capsys.readouterr().out)
    assert t["bandwidth_rule"]["pass"] and t["inner"]["roll"]["phase_margin_deg"] > 30


def test_payload_endurance_equals_analytic_hover_endurance_short_pack():
    """The seed pump (3.0 kg) hovering until the reserve on a 0.25 Ah pack (~22 s instead of 7.4 min): the
    closed-loop hover time and energy equal the quasi-static integral of `flightwind quad endurance`,
    ∫ dQ / I_hover(SoC) with battery sag (independent: static hover trim per SoC, no controller, no dynamics)."""
    ov = {"vehicle": {"overrides": {"battery": {"capacity_ah": 0.25}}}, "scenario": {"duration_s": 120.0}}
    m = run_scenario(sc("quad_payload_endurance"), overrides=ov).metrics
    e = m["endurance"]
    assert e["reached_reserve"] and e["capacity_ah"] == 0.25 and m["final_soc"] == pytest.approx(0.2, abs=5e-3)  # last 10 Hz log row
    assert 15.0 < e["hover_time_s"] < 30.0
    assert e["hover_time_min"] == pytest.approx(e["analytic_hover_time_min"], rel=0.01)
    assert e["energy_used_wh"] == pytest.approx(e["analytic_energy_wh"], rel=0.01)
    assert e["min_battery_voltage_v"] < 14.5 and e["mean_power_w"] == pytest.approx(472.0, rel=0.03)


@pytest.mark.slow
def test_payload_endurance_runs_to_reserve():
    m = run_scenario(sc("quad_payload_endurance")).metrics
    assert m["stopped"] and m["final_soc"] <= 0.21 and max(m["tracking_max_m"].values()) < 0.05
    e = m["endurance"]
    assert e["hover_time_min"] == pytest.approx(e["analytic_hover_time_min"], rel=0.01)
