"""Closed-loop NREL 5-MW: published steady operating points, gust, LVRT with the grid model, bad files.

Reference operating points: OpenFAST with the NREL 5-MW onshore model, rigid structure and the
baseline DISCON controller, slowly stepped steady wind (E. Branlard, welib,
``data/NREL5MW/NREL5MW_Oper_Onshore_Rigid_Discon.csv``; rigid = the same degrees of freedom as
ours except the tower). Jonkman 2009 (NREL/TP-500-38060) Table 7-1 gives the same rated speed,
12.1 rpm, and region-3 pitch within ~0.5° of these (computed with flexible blades).

Tolerances: the two BEM codes differ by up to a few % in power at one operating point (CCBlade's
own NREL 5-MW test allows 0.2 MW); in region 2 the k·ω² equilibrium gives ω ∝ sqrt(Q_aero), so
4 % in torque is 2 % in rotor speed and ~6 % in power; in region 3 dP/dθ is 17–100 MW/rad, so a
2 % (0.1 MW) power difference moves the pitch by 0.1–0.4°, we allow 1.0°. Region 3 power is set by
the controller: 5 MW ± 0.5 %.
"""
import json
import math

import numpy as np
import pytest

from flightwind_ros.core.params import ConfigError
from flightwind_ros.turbine.scenario import load_scenario
from flightwind_ros.turbine.sim import TurbineSimulation, load_rotor, power_curve, run_scenario
from flightwind_ros.turbine.turbine_params import default_turbine_params, load_turbine_params

# wind m/s: (rotor rpm, pitch deg, electrical power kW)  -- OpenFAST rigid + DISCON
OPENFAST_RIGID = {4: (7.1509, 0.0, 156.48), 6: (7.8777, 0.0, 686.51), 8: (8.9983, 0.0, 1681.27),
                  10: (11.2718, 0.0, 3304.77), 11: (11.8609, 0.0, 4413.66), 12: (12.1, 3.0565, 5000.0),
                  14: (12.1, 8.1264, 5000.0), 16: (12.1, 11.6282, 5000.0), 20: (12.1, 17.0944, 5000.0),
                  25: (12.1003, 23.0499, 5000.0)}


@pytest.fixture(scope="module")
def rotor_table():
    return load_rotor(load_turbine_params())


@pytest.fixture(scope="module")
def curve(rotor_table):
    rotor, table = rotor_table
    rows, _ = power_curve(load_turbine_params(), table, sorted(OPENFAST_RIGID), settle_s=150.0, average_s=20.0,
                          rotor_radius_m=rotor.radius_m)
    return {r["wind_m_s"]: r for r in rows}


@pytest.mark.parametrize("v", sorted(OPENFAST_RIGID))
def test_steady_operating_points_match_openfast(curve, v):
    rpm, pitch, p_kw = OPENFAST_RIGID[v]
    r = curve[v]
    assert r["rotor_rpm_std"] < 0.01, "not settled"
    assert r["rotor_rpm"] == pytest.approx(rpm, rel=0.02)
    assert r["pitch_deg"] == pytest.approx(pitch, abs=1.0)
    if v >= 12:
        assert r["power_elec_w"] == pytest.approx(5.0e6, rel=0.005)
    else:
        assert r["power_elec_w"] / 1e3 == pytest.approx(p_kw, rel=0.06, abs=20.0)


def test_rated_point_and_cp(curve):
    assert curve[12]["rotor_rpm"] == pytest.approx(12.1, abs=0.01)
    assert 0.44 < curve[8]["cp"] < 0.50  # near the CP optimum (BEM max ~0.46-0.48)


def test_gust_and_turbulent_runs_stay_bounded():
    m = run_scenario(load_scenario("config/scenarios/turbine_gust.yaml"), duration_s=40.0)
    assert m["rotor_speed_rpm"]["max"] < 1.2 * 12.1
    assert m["thrust_max_n"] > 8e5  # the gust loads the rotor beyond its steady rated thrust (~7 e5 N)
    m = run_scenario(load_scenario("config/scenarios/turbine_turbulent.yaml"), duration_s=120.0)
    s = m.pop("_series")
    assert m["rotor_speed_rpm"]["max"] < 1.2 * 12.1
    assert m["power_elec_w"]["mean"] == pytest.approx(5e6, rel=0.05)
    assert m["pitch_rate_max_deg_s"] <= 8.0 + 1e-6
    assert m["turbulence_intensity"] > 0.1


def _step_run(design):
    sc = load_scenario("config/scenarios/turbine_gust.yaml")
    sc.scenario["pitch_gain_design"] = design
    sc.wind.update(model="step", initial_m_s=14.0, final_m_s=18.0, t_step_s=5.0, ramp_s=0.0)
    m = run_scenario(sc, duration_s=60.0)
    return m, m.pop("_series")


def test_designed_gains_regulate_speed():
    m, s = _step_run("pole_placement")
    late = s["t_s"] > 40.0
    assert np.mean(s["rotor_speed_rad_s"][late]) * 30 / math.pi == pytest.approx(12.1, abs=0.05)
    assert m["rotor_speed_rpm"]["max"] < 1.15 * 12.1
    # Ziegler-Nichols (the seed's method) gives ~10x the gains: with the 8 deg/s rate limit the loop
    # limit-cycles; it must at least be visibly worse than the pole-placement design
    mz, sz = _step_run("ziegler_nichols")
    assert np.std(sz["rotor_speed_rad_s"][late]) > 3 * np.std(s["rotor_speed_rad_s"][late])


def test_mppt_table_mode_tracks_the_optimum(rotor_table):
    sc = load_scenario("config/scenarios/turbine_gust.yaml")
    sc.scenario["torque_mode"] = "mppt_table"
    sc.scenario["initial_speed_factor"] = 0.9
    # 9 m/s: the optimal speed (TSR 7.5 -> 1.07 rad/s) lies inside region 2 (871-1137 rpm generator)
    sc.wind.update(model="steady", speed_m_s=9.0)
    m = run_scenario(sc, duration_s=150.0)
    s = m.pop("_series")
    rotor, table = rotor_table
    cp_max, tsr_opt, _ = table.max_cp()
    tsr = s["rotor_speed_rad_s"][-500:].mean() * rotor.radius_m / 9.0
    assert tsr == pytest.approx(tsr_opt, abs=0.3)
    assert m["cp_at_mean_wind"] == pytest.approx(cp_max, abs=0.01)


def test_lvrt_full_turbine(tmp_path):
    pytest.importorskip("flightwind_ros.turbine.grid_interface")
    m = run_scenario(load_scenario("config/scenarios/turbine_lvrt.yaml"), duration_s=6.0, out_dir=tmp_path)
    s = m.pop("_series")
    assert m["lvrt"]["ride_through"] and m["lvrt"]["curve_compliant"]
    assert not m["electrical"]["tripped"]
    assert m["electrical"]["v_grid_min_pu"] < 0.3  # the dip reached the terminals
    assert m["rotor_speed_rpm"]["max"] < 1.1 * 12.1  # rotor speed bounded through the dip
    after = s["t_s"] > 5.0
    assert np.mean(s["power_elec_w"][after]) == pytest.approx(5e6, rel=0.05)  # back to rated
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert saved["lvrt"]["ride_through"] is True
    assert (tmp_path / "timeseries.npz").exists()


def test_cli_json(tmp_path, capsys):
    from flightwind_ros.cli import main

    rc = main(["sim", "turbine", "--scenario", "config/scenarios/turbine_gust.yaml", "--duration", "5",
               "--out", str(tmp_path), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scenario"] == "turbine_gust" and out["real_time_factor"] > 0
    assert (tmp_path / "metrics.json").exists()


# ----------------------------------------------------------------- bad files
def test_bad_turbine_file(tmp_path):
    p = tmp_path / "t.yaml"
    p.write_text("/**:\n  ros__parameters:\n    drivetrain:\n      shaft_stiffness_nm_per_rad: -5.0\n")
    with pytest.raises(ConfigError, match="shaft_stiffness_nm_per_rad.*-5.0") as e:
        load_turbine_params(p)
    assert str(p) in str(e.value)
    p.write_text("/**:\n  ros__parameters:\n    drivetrain:\n      stiffnes: 1.0\n")
    with pytest.raises(ConfigError, match="unknown parameter"):
        load_turbine_params(p)
    p.write_text("/**:\n  ros__parameters:\n    controller:\n      pitch:\n        min_deg: 50.0\n        max_deg: 40.0\n")
    with pytest.raises(ConfigError, match="min_deg"):
        load_turbine_params(p)
    with pytest.raises(ConfigError, match="rgn2_start"):
        default_turbine_params({"controller.torque.rgn2_start_gen_speed_rad_s": 130.0})


def test_scenario_loader(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("scenario:\n  name: x\nwind:\n  model: steady\n  speed_m_s: 9\nnodes:\n  anything: [1, 2]\n")
    sc = load_scenario(p)
    assert sc.ignored_sections == ["nodes"] and sc.wind["speed_m_s"] == 9.0
    p.write_text("scenario:\n  name: x\nwind:\n  model: hurricane\n")
    with pytest.raises(ConfigError, match="wind.model.*hurricane"):
        load_scenario(p)
    p.write_text("scenario:\n  name: x\n  electrical: ideal\ngrid:\n  dip_enabled: true\n")
    with pytest.raises(ConfigError, match="averaged"):
        load_scenario(p)
    p.write_text("scenario:\n  duration_s: -3\n")
    with pytest.raises(ConfigError, match="scenario.duration_s"):
        load_scenario(p)
