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
from pathlib import Path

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


@pytest.fixture(scope="module")
def lvrt_run(tmp_path_factory):
    """Full turbine (BEM table, drivetrain, tower, pitch, controller, DFIG + converters + grid) through the
    20 % / 625 ms dip of ``turbine_lvrt.yaml`` at 13 m/s (5 MW before the dip)."""
    pytest.importorskip("flightwind_ros.turbine.grid_interface")
    out = tmp_path_factory.mktemp("lvrt")
    sc = load_scenario("config/scenarios/turbine_lvrt.yaml")
    m = run_scenario(sc, duration_s=6.0, out_dir=out)
    return m, m.pop("_series"), out, sc


def test_lvrt_full_turbine_rides_through(lvrt_run):
    m, s, out, sc = lvrt_run
    e, j = m["electrical"], m["lvrt"]
    assert not e["tripped"], e["trip_reason"]
    assert j["ride_through"] and j["curve_compliant"], j
    assert e["v_grid_min_pu"] < 0.3, f"the dip must reach the terminals: min {e['v_grid_min_pu']:.3f} pu"
    after = s["t_s"] > 5.0
    p_after = np.mean(s["power_elec_w"][after])
    assert p_after == pytest.approx(5e6, rel=0.05), f"back to rated after the dip: {p_after / 1e6:.3f} MW"
    saved = json.loads((out / "metrics.json").read_text())
    assert saved["lvrt"]["ride_through"] is True and saved["lvrt"]["response_ok"] is True
    assert (out / "timeseries.npz").exists()


def test_lvrt_full_turbine_reactive_current_follows_law(lvrt_run):
    """Requirement (lvrt.response_time_s = 60 ms, FGW TR3 settling / GB/T 19963 style): from the dip start,
    the one-cycle terminal reactive current reaches >= 90 % of the law and stays within 0.1 pu of it until
    the fault clears, within 60 ms; judged on the grid interface's 4 kHz log, law on the terminal voltage."""
    m, s, _, sc = lvrt_run
    j = m["lvrt"]
    req = j["required_response_time_s"]
    assert req == pytest.approx(0.06)
    assert "event log" in j["reactive_response_from"]
    assert j["rise_time_s"] <= req, f"Iq at >= 90 % of the law only {j['rise_time_s'] * 1e3:.1f} ms after the dip"
    assert j["response_time_s"] <= req, f"Iq within 0.1 pu of the law only {j['response_time_s'] * 1e3:.1f} ms after"
    assert j["response_ok"]
    # the recorded 100 Hz series agrees (one-step resolution) -- the runner's own channels, not the log
    from flightwind_ros.turbine.grid_interface import GridInterface
    from flightwind_ros.turbine.lvrt import judge_ride_through, reactive_current_law

    settings = GridInterface.from_config(None).lvrt_settings
    t0, t1 = sc.grid["dip_start_s"], sc.grid["dip_start_s"] + sc.grid["dip_duration_s"]
    jr = judge_ride_through(s["t_s"] + 0.01, s["v_source_pu"], s["tripped"] > 0.5, s["i_q_pu"], t0, settings,
                            v_law_pu=s["v_grid_pu"], dip_end_s=t1)
    assert jr["response_time_s"] <= req + 0.01, f"recorded series: {jr['response_time_s'] * 1e3:.0f} ms"
    # held through the dip: mean Iq = the law (at its 1 pu cap: V_terminal ~0.3 pu -> 2 (0.9 - 0.3) > 1)
    el = s["t_s"] + 0.01
    held = (el > t0 + 0.1) & (el < t1)
    law = np.array([reactive_current_law(v, settings) for v in s["v_grid_pu"][held]])
    iq = float(np.mean(s["i_q_pu"][held]))
    assert iq == pytest.approx(float(np.mean(law)), abs=0.05), f"mean Iq {iq:.3f} pu vs law {np.mean(law):.3f} pu"


def test_lvrt_full_turbine_rotor_current_within_limits(lvrt_run):
    """Converter current vs its trip limit, crowbar energy vs its rating, winding current vs a short circuit.

    The RSC current (rotor current while the RSC conducts, every 4 kHz control sample) must stay below
    the 2.0 pu IGBT trip; when the crowbar fires it carries the winding current (3.3 pu) and the RSC is
    blocked. The crowbar resistor must absorb the event within its energy rating, and the winding current
    cannot exceed what a three-phase terminal short circuit would drive into a shorted rotor:
    i_r0 + (L_m / L_s) psi_s0 / (L_r - L_m^2 / L_s)."""
    m, s, _, _ = lvrt_run
    e, j = m["electrical"], m["lvrt"]
    assert e["crowbar_firings"] >= 1, "an 80 % dip at rated power needs the crowbar"
    assert e["i_converter_peak_pu"] < e["converter_trip_current_pu"], \
        f"RSC current {e['i_converter_peak_pu']:.2f} pu >= trip {e['converter_trip_current_pu']:.2f} pu"
    assert e["crowbar_energy_j"] <= e["crowbar_energy_rating_j"], \
        f"crowbar energy {e['crowbar_energy_j'] / 1e3:.0f} kJ > rating {e['crowbar_energy_rating_j'] / 1e3:.0f} kJ"
    assert e["crowbar_energy_j"] > 0.0
    assert j["converter_current_within_limit"] and j["crowbar_energy_within_rating"] and j["rotor_current_within_limit"]
    from flightwind_ros.turbine.grid_interface import GridInterface

    p = GridInterface.from_config(None).p
    i_r0 = float(s["i_rotor_pu"][0])
    short_circuit = i_r0 + (p.lm / p.ls) * 1.0 / (p.lr - p.lm ** 2 / p.ls)
    assert e["i_converter_peak_pu"] < e["i_rotor_winding_peak_pu"] < short_circuit, \
        (f"winding peak {e['i_rotor_winding_peak_pu']:.2f} pu, converter peak {e['i_converter_peak_pu']:.2f} pu, "
         f"short-circuit value {short_circuit:.2f} pu")
    assert e["v_dc_max_v"] < 1500.0, f"DC link {e['v_dc_max_v']:.0f} V"


def test_lvrt_full_turbine_rotor_speed_bounded(lvrt_run):
    """Angular momentum: losing all electrical torque for the dip (+150 ms recovery) with the pre-dip
    aerodynamic torque gives the upper bound dw = Q0 (T_dip + 0.15 s) / (J_rotor + N^2 J_gen)."""
    m, s, _, sc = lvrt_run
    params = load_turbine_params()
    n = params["drivetrain.gearbox_ratio"]
    j_tot = params["drivetrain.rotor_inertia_kg_m2"] + n * n * params["drivetrain.generator_inertia_kg_m2"]
    w = s["rotor_speed_rad_s"]
    w0, q0 = float(w[0]), float(s["aero_torque_nm"][0])
    bound = q0 * (sc.grid["dip_duration_s"] + 0.15) / j_tot
    rise = float(np.max(w)) - w0
    assert 0.5 * bound < rise < bound, f"speed rise {rise * 30 / math.pi:.3f} rpm, bound {bound * 30 / math.pi:.3f} rpm"
    assert m["rotor_speed_rpm"]["max"] < 1.1 * 12.1
    late = s["t_s"] > 5.0
    assert np.mean(w[late]) * 30 / math.pi == pytest.approx(12.1, rel=0.01), "speed back at rated"


def test_averaged_electrical_fast_path_matches_detailed_in_turbulence():
    """The lifted fast path with speed-interpolated matrices against the sample-by-sample detailed path,
    closed loop in 20 s of 15 m/s Kaimal turbulence (generator speed varies over ~1000-1300 rpm).

    Tolerances: 0.1 % of rated power, 0.05 % of rated torque, 5 V DC; measured 2.2 kW, 6.6 N m, 2.5 V (the
    fast path holds the current references over the 10 ms step, the detailed path updates them at 4 kHz)."""
    from flightwind_ros.turbine import grid_interface as gim

    res = {}
    for fast in (True, False):
        sc = load_scenario("config/scenarios/turbine_turbulent.yaml")
        sc.scenario.update(electrical="averaged", record_every=1)
        orig = gim.GridInterface.from_config.__func__

        def fc(cls, path=None, overrides=None, fast=fast):
            return orig(cls, path, dict(overrides or {}, **{"sim.fast_mode": fast}))

        try:
            gim.GridInterface.from_config = classmethod(fc)
            res[fast] = run_scenario(sc, duration_s=20.0).pop("_series")
        finally:
            gim.GridInterface.from_config = classmethod(orig)
    a, b = res[True], res[False]
    span = (a["gen_speed_rad_s"].max() - a["gen_speed_rad_s"].min()) * 30 / math.pi
    assert span > 100.0, f"the speed must really vary: {span:.0f} rpm"
    dp = np.max(np.abs(a["power_elec_w"] - b["power_elec_w"]))
    dt = np.max(np.abs(a["gen_torque_nm"] - b["gen_torque_nm"]))
    dv = np.max(np.abs(a["v_dc_v"] - b["v_dc_v"]))
    dw = np.max(np.abs(a["rotor_speed_rad_s"] - b["rotor_speed_rad_s"]))
    assert dp < 5e3, f"electrical power differs by {dp:.0f} W"
    assert dt < 0.0005 * 43093.55, f"generator torque differs by {dt:.2f} N m"
    assert dv < 5.0, f"DC link differs by {dv:.2f} V"
    assert dw < 1e-4, f"rotor speed differs by {dw:.2e} rad/s"


def test_cli_json(tmp_path, capsys):
    from flightwind_ros.cli import main

    rc = main(["sim", "turbine", "--scenario", "config/scenarios/turbine_gust.yaml", "--duration", "5",
               "--out", str(tmp_path), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["scenario"] == "turbine_gust" and out["real_time_factor"] > 0
    assert (tmp_path / "metrics.json").exists()
    # real_time_factor: the loop only; real_time_factor_wall: set-up (tables, controller design) included
    assert out["setup_s"] > 0 and out["real_time_factor_wall"] < out["real_time_factor"]
    assert out["real_time_factor"] == pytest.approx(5.0 / out["wall_s"], rel=1e-9)
    assert out["real_time_factor_wall"] == pytest.approx(5.0 / (out["wall_s"] + out["setup_s"]), rel=1e-9)
    assert "loop only" in out["real_time_factor_note"]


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


# ----------------------------------------------------------------- rated point
# [J09] Table 1-1: rated wind 11.4 m/s, rated rotor speed 12.1 rpm, 5 MW electrical (94.4 % generator).
# Tolerance on the rated wind: at rated power and rated speed V^3 CP(V) is fixed, so a relative CP error e
# moves the rated wind by (1 + e)^(1/3) - 1. The issue accepts the BEM within 0.2 MW of the CCBlade table;
# at the 5.297 MW rated shaft power that is e = 3.8 %, i.e. 1.25 % = 0.142 m/s in the rated wind.
PUBLISHED_RATED_WIND_M_S = 11.4
RATED_WIND_TOL_M_S = PUBLISHED_RATED_WIND_M_S * ((1.0 + 0.2e6 / 5.29661e6) ** (1.0 / 3.0) - 1.0)


@pytest.fixture(scope="module")
def uniform_table():
    """The same rotor without shear and tilt (Jonkman's CP max 0.482 is for uniform inflow, no tilt)."""
    from flightwind_ros.turbine.bem import BladeElementMomentum

    rot = BladeElementMomentum.from_config(None, overrides={"shear_exponent": 0.0, "tilt_deg": 0.0})
    return rot, rot.aero_table()


def test_model_rated_wind_speed_against_the_published_one(rotor_table, uniform_table):
    from flightwind_ros.turbine.sim import rated_wind_speed, steady_operating_point

    params = load_turbine_params()
    out = {}
    for name, (rot, table) in (("shipped", rotor_table), ("uniform", uniform_table)):
        r = rated_wind_speed(table, params, rot.radius_m, rot.rho)
        out[name] = r
        assert r.wind_m_s == pytest.approx(PUBLISHED_RATED_WIND_M_S, abs=RATED_WIND_TOL_M_S), name
        assert r.omega_rotor_rad_s * 30 / math.pi == pytest.approx(12.1, abs=0.001)
        # it is where 5 MW is *first* reached: just below, region 2.5 and less; just above, region 3 and 5 MW
        below = steady_operating_point(table, params, r.wind_m_s - 1e-3)
        above = steady_operating_point(table, params, r.wind_m_s + 1e-3)
        p_el = lambda op: 0.944 * op.gen_torque_nm * op.omega_rotor_rad_s * 97.0  # noqa: E731
        assert below.region < 3 and p_el(below) < 5.0e6 * (1 - 1e-3)
        assert above.region == 3 and p_el(above) == pytest.approx(5.0e6, rel=1e-6)
    # shear 0.2 + 5 deg tilt cost CP at the rated TSR: the shipped rotor reaches rated above 11.4 m/s,
    # the uniform-inflow rotor (Jonkman's CP conditions) at ~11.4 m/s
    assert out["shipped"].wind_m_s > PUBLISHED_RATED_WIND_M_S > out["uniform"].wind_m_s - 0.01
    assert abs(out["uniform"].wind_m_s - PUBLISHED_RATED_WIND_M_S) < abs(out["shipped"].wind_m_s - PUBLISHED_RATED_WIND_M_S)
    # consistency with the power law: same rated shaft power -> V_s / V_u = (CP_u / CP_s(at the shipped TSR))^(1/3)
    rot_u, table_u = uniform_table
    cp_u_at_s = table_u.coefficients(out["shipped"].tsr, 0.0)[0]
    assert out["uniform"].cp * out["uniform"].wind_m_s ** 3 == pytest.approx(out["shipped"].cp * out["shipped"].wind_m_s ** 3,
                                                                             rel=1e-6)
    assert cp_u_at_s > out["shipped"].cp
    # the 4.87 MW the power curve shows at 11.4 m/s is the region-2.5 equilibrium below the model's rated wind
    op = steady_operating_point(rotor_table[1], params, 11.4)
    assert op.region == 2.5 and 0.944 * op.gen_torque_nm * op.omega_rotor_rad_s * 97 == pytest.approx(4.87e6, rel=0.005)


def test_rated_power_held_from_the_model_rated_wind_up(rotor_table):
    """Closed loop from a perturbed start (-5 % speed, -2 deg pitch): 5 MW +- 0.5 % at every wind from the
    model's rated wind (first point 5 mm/s above it) to cut-out."""
    from flightwind_ros.turbine.sim import rated_wind_speed

    rot, table = rotor_table
    params = load_turbine_params()
    vr = rated_wind_speed(table, params, rot.radius_m, rot.rho).wind_m_s
    winds = [vr + 0.005, vr + 0.1, 11.75, 12.5, 13.0, 15.0, 18.0, 22.0, 25.0]
    rows, _ = power_curve(params, table, winds, settle_s=150.0, average_s=20.0, rotor_radius_m=rot.radius_m)
    for r in rows:
        assert r["rotor_rpm_std"] < 0.01, r
        assert r["power_elec_w"] == pytest.approx(5.0e6, rel=0.005), r
        assert 11.95 < r["rotor_rpm"] < 12.11, r


# ----------------------------------------------------------------- outputs, CLI checks
def test_power_curve_scenario_writes_each_operating_point_series(tmp_path):
    p = tmp_path / "pc.yaml"
    p.write_text("scenario:\n  name: pc\n  kind: power_curve\n  turbine_file: "
                 f"{load_turbine_params().source}\npower_curve:\n  winds_m_s: [7.0, 14.0, 20.0]\n  settle_s: 5.0\n"
                 "  average_s: 2.0\n")
    m = run_scenario(load_scenario(p), out_dir=tmp_path / "out")
    files = m["outputs"]["operating_point_series"]
    assert [Path(f).name for f in files] == ["timeseries_v07.00.npz", "timeseries_v14.00.npz", "timeseries_v20.00.npz"]
    saved = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert saved["outputs"]["operating_point_series"] == files
    assert saved["rated_point"]["wind_m_s"] == pytest.approx(11.4, abs=RATED_WIND_TOL_M_S)
    for row, f in zip(saved["power_curve"], files):
        assert row["timeseries"] == Path(f).name
        d = np.load(f)
        assert d["t_s"][-1] == pytest.approx(7.0) and len(d["t_s"]) == 701
        assert np.all(d["wind_m_s"] == row["wind_m_s"])
        # the row is the mean of the series' last average_s
        sel = d["t_s"] >= d["t_s"][-1] - 2.0
        assert row["power_elec_w"] == pytest.approx(float(np.mean(d["power_elec_w"][sel])), rel=1e-12)
    sc = load_scenario(p)
    m = run_scenario(sc, out_dir=tmp_path / "csv", fmt="csv")
    assert all(Path(f).suffix == ".csv" and Path(f).exists() for f in m["outputs"]["operating_point_series"])


@pytest.mark.parametrize("value", ["-4", "nan", "0", "inf", "abc"])
def test_cli_rejects_bad_durations(value, capsys):
    from flightwind_ros.cli import main

    with pytest.raises(SystemExit) as e:
        main(["sim", "turbine", "--scenario", "config/scenarios/turbine_gust.yaml", "--duration", value])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "--duration" in err and "Traceback" not in err


def test_bad_durations_and_outputs_are_config_errors(tmp_path, capsys):
    from flightwind_ros.cli import main

    sc = load_scenario("config/scenarios/turbine_gust.yaml")
    for bad in (0.0, -4.0, float("nan"), 0.001):
        with pytest.raises(ConfigError, match="duration_s"):
            run_scenario(sc, duration_s=bad)
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    rc = main(["sim", "turbine", "--scenario", "config/scenarios/turbine_gust.yaml", "--duration", "1",
               "--out", str(blocker / "sub")])
    assert rc == 2
    err = capsys.readouterr().err
    assert "--out" in err and "Traceback" not in err


def test_controller_step_not_a_multiple_of_the_converter_period_is_rejected():
    from flightwind_ros.turbine.grid_interface import GridInterface
    from flightwind_ros.turbine.sim import GridGenerator
    from flightwind_ros.wind.deterministic import SteadyWind

    params = default_turbine_params({"controller.dt_s": 0.0123})
    with pytest.raises(ConfigError, match=r"controller.dt_s.*0.0123.*integer multiple"):
        TurbineSimulation(params, None, SteadyWind(10.0), generator=GridGenerator(GridInterface.from_config(None)))
    TurbineSimulation(default_turbine_params({"controller.dt_s": 0.0125}), None, SteadyWind(10.0),
                      generator=GridGenerator(GridInterface.from_config(None)))
    TurbineSimulation(params, None, SteadyWind(10.0))           # the ideal generator has no converter period


def test_bench_turbine_runs_on_the_project_venv_when_invoked_directly():
    """Same polyglot header as scripts/bench_bem: with the system python3 first on PATH it must still
    run on .venv/bin/python (numba available) and report the interpreter and BEM backend."""
    import os
    import subprocess

    repo = Path(__file__).resolve().parents[1]
    venv = repo / ".venv" / "bin" / "python"
    if not os.access(venv, os.X_OK):
        pytest.skip("no .venv in this checkout")
    want = subprocess.run([str(venv), "-c", "import sys; print(sys.prefix)"], capture_output=True, text=True,
                          check=True).stdout.strip()
    r = subprocess.run([str(repo / "scripts" / "bench_turbine"), "--which", "--json"], capture_output=True, text=True,
                       env=dict(os.environ, PATH="/usr/bin:/bin"), cwd="/", timeout=120)
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)["runtime"]
    assert info["prefix"] == want and info["backend"] == load_rotor(load_turbine_params())[0].backend
    assert "BEM backend: " + info["backend"] in r.stderr
