"""NREL ROSCO in the loop (turbine/rosco.py): the avrSWAP mapping, steady operating points, turbulence, errors.

Independent facts:

* the Bladed record numbers are checked by ROSCO itself: with ``LoggingLevel = 2`` its debug file
  lists the local variables it read from ``avrSWAP`` (``ReadAvrSWAP``, ReadSetParameters.f90), so a
  value we write to the wrong record, or in the wrong unit, shows up there;
* steady operating points: OpenFAST with the NREL 5-MW rigid model and the baseline DISCON
  (welib ``NREL5MW_Oper_Onshore_Rigid_Discon.csv``, the table of test_turbine_sim.py) wherever ROSCO's
  design and the baseline's agree (region 2 at 8-10 m/s: both track the optimal TSR; region 3:
  rated speed 12.1 rpm, pitch set by the rotor's aerodynamics); elsewhere ROSCO's own published
  schedule in the wheel's ``DISCON.IN``: TSR tracking at ``VS_TSRopt`` between ``VS_MinOMSpd`` and
  rated speed (3-7 m/s, where the baseline has its region 1½ ramp instead) and the peak-shaving
  minimum pitch ``PS_BldPitchMin(V)`` near rated (11 m/s, where the baseline stays at 0°; at 12 m/s
  that minimum, 3.85°, is above the pitch rated power needs, so ROSCO holds 4.90 MW there by design);
* ROSCO on the legacy baseline's schedule (``controller.rosco.schedule: baseline``: PS_Mode 0, VS_MinOMSpd
  670 rpm, PRC_Mode 1 speed lookup from J09's torque law): the same OpenFAST table at every wind 4-25 m/s,
  2 % speed and 1° pitch; its speed lookup checked against J09's torque law written out here.
"""
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from flightwind_ros.core.errors import SimulationError
from flightwind_ros.turbine.controller_study import OPENFAST_RIGID_DISCON
from flightwind_ros.turbine.rosco import (RECORDS, PlantSample, RoscoController, RoscoFiles, discon_value,
                                          fill_swap, override_discon, read_demands, rosco_available, wheel_files,
                                          write_perf_file)

needs_rosco = pytest.mark.skipif(not rosco_available(), reason="ROSCO not installed (pip install --no-deps rosco)")

# wind m/s: (rotor rpm, pitch deg) -- OpenFAST rigid + baseline DISCON, where ROSCO's design agrees with it
OPENFAST_RIGID = {v: OPENFAST_RIGID_DISCON[v][:2] for v in (8, 10, 12, 14, 16, 20, 25)}
FAST_OPENFAST = (8, 14, 25)
FAST_SCHEDULE = (4.0, 11.0)
RADIUS_M = 63.0        # WE_BladeRadius of the wheel's DISCON.IN; ROSCO's TSR is Ω R / V with it


def _sample(**kw):
    base = dict(t_s=1.25, blade_pitch_rad=(0.05, 0.06, 0.07), gen_speed_rad_s=120.5, rotor_speed_rad_s=1.2423,
                gen_torque_nm=41000.0, elec_power_w=4.66e6, hub_wind_m_s=13.5, tower_top_fa_acc_m_s2=0.15,
                azimuth_rad=7.0)
    base.update(kw)
    return PlantSample(**base)


def test_fill_swap_writes_each_record_in_si():
    swap = np.zeros(3300, np.float32)
    m = _sample()
    fill_swap(swap, 1, 0.01, m, individual_pitch=False, infile_size=40, outname_size=20)

    def rec(name):
        return float(swap[RECORDS[name][0] - 1])

    assert rec("status") == 1 and rec("dt") == pytest.approx(0.01)
    assert rec("time") == pytest.approx(1.25)
    assert (rec("blade1_pitch"), rec("blade2_pitch"), rec("blade3_pitch")) == pytest.approx((0.05, 0.06, 0.07))
    assert rec("gen_speed") == pytest.approx(120.5)
    assert rec("rotor_speed") == pytest.approx(1.2423)
    assert rec("gen_torque") == pytest.approx(41000.0)
    assert rec("shaft_power") == pytest.approx(41000.0 * 120.5, rel=1e-6)
    assert rec("elec_power") == pytest.approx(4.66e6, rel=1e-6)
    assert rec("hub_wind") == pytest.approx(13.5)
    assert rec("tower_top_fa_acc") == pytest.approx(0.15)
    assert rec("azimuth") == pytest.approx(7.0 - 2 * math.pi, abs=1e-6)       # wrapped to [0, 2π)
    assert rec("n_blades") == 3 and rec("pitch_actuator_type") == 0 and rec("pitch_control_mode") == 0
    assert (rec("infile_size"), rec("outname_size"), rec("swap_size")) == (40, 20, 3300)
    # the record numbers of the Bladed interface as ROSCO reads them (ReadAvrSWAP) and writes them (Controllers.f90)
    assert {k: RECORDS[k][0] for k in ("gen_speed", "rotor_speed", "gen_torque", "hub_wind", "azimuth",
                                       "collective_pitch_demand", "gen_torque_demand")} == {
        "gen_speed": 20, "rotor_speed": 21, "gen_torque": 23, "hub_wind": 27, "azimuth": 60,
        "collective_pitch_demand": 45, "gen_torque_demand": 47}


def test_read_demands_collective_and_individual():
    swap = np.zeros(3300, np.float32)
    swap[41:44] = (0.1, 0.2, 0.3)
    swap[44] = 0.15
    swap[46] = 42000.0
    assert read_demands(swap, 3, False) == (pytest.approx([0.15] * 3), 42000.0)
    assert read_demands(swap, 3, True)[0] == pytest.approx([0.1, 0.2, 0.3])


def test_override_discon_replaces_values_only():
    text = ("1                   ! LoggingLevel\t- 0: write no debug files\n"
            '"Cp.txt"      ! PerfFileName      - File\n36      26          ! PerfTableSize     - Size\n')
    out = override_discon(text, {"LoggingLevel": "0", "PerfTableSize": "41 41"})
    assert discon_value(out, "LoggingLevel") == "0" and discon_value(out, "PerfTableSize") == "41 41"
    assert discon_value(out, "PerfFileName") == '"Cp.txt"'
    assert "- 0: write no debug files" in out
    with pytest.raises(KeyError, match="NoSuchEntry"):
        override_discon(text, {"NoSuchEntry": "1"})


def test_library_output_becomes_log_lines(caplog):
    from flightwind_ros.turbine.rosco import log_library_output

    text = ("\n" + "-" * 78 + "\nRunning ROSCO-2.10.6\nA wind turbine controller framework for public use\n"
            + "-" * 78 + "\n ROSCO Warning: Did not find correct size F_NotchFreqs in input file.\n"
            " ROSCO Warning: Did not find correct size F_NotchBetaNum in input file.\n \n" + "*" * 60 + "\n"
            "ROSCO Warning: The wind speed estimator is used, but an input has left the bounds.\n"
            "The filtered hub-height wind speed will be used instead.\n" + "*" * 60 + "\n"
            "ROSCO:SetParameters:CheckInputs:VS_ControlMode must be 0, 1, 2, 3 or 4\n")
    with caplog.at_level("INFO", logger="flightwind.rosco"):
        log_library_output(text)
    got = [(r.levelname, r.getMessage()) for r in caplog.records]
    assert got[0] == ("INFO", "Running ROSCO-2.10.6 (NREL ROSCO through the Bladed interface)")
    assert [m for lvl, m in got if lvl == "WARNING"] == [
        "ROSCO Warning: Did not find correct size F_NotchFreqs in input file.",
        "ROSCO Warning: Did not find correct size F_NotchBetaNum in input file.",
        "ROSCO Warning: The wind speed estimator is used, but an input has left the bounds. "
        "The filtered hub-height wind speed will be used instead."]
    assert got[-1] == ("ERROR", "ROSCO:SetParameters:CheckInputs:VS_ControlMode must be 0, 1, 2, 3 or 4")


@needs_rosco
def test_rosco_reads_every_record_as_written(tmp_path):
    """ROSCO's own debug output (LoggingLevel 2) shows the values it took from our avrSWAP."""
    c = RoscoController(0.01, wheel_files(), 97.0, logging_level=2)
    try:
        c.reset(120.0, 40000.0, 0.05, 13.0)
        samples = [_sample(t_s=0.0), _sample(t_s=0.01, gen_speed_rad_s=121.5, rotor_speed_rad_s=1.2526,
                                             gen_torque_nm=41500.0, elec_power_w=4.7e6, hub_wind_m_s=14.0,
                                             tower_top_fa_acc_m_s2=-0.2, azimuth_rad=1.5)]
        outs = []
        for m in samples:
            c.observe(m)
            outs.append(c.step(m.gen_speed_rad_s))
        c.close(keep_files=True)          # ROSCO's last call closes (flushes) its debug files
        lines = next(Path(c.work_dir).glob("*.RO.dbg2")).read_text().splitlines()
    finally:
        shutil.rmtree(c.work_dir, ignore_errors=True)
    names = lines[1].split()
    rows = [dict(zip(names, map(float, ln.split()))) for ln in lines[3:5]]
    for m, row in zip(samples, rows):
        assert row["GenSpeed"] == pytest.approx(m.gen_speed_rad_s, rel=1e-6)          # rad/s HSS
        assert row["RotSpeed"] == pytest.approx(m.rotor_speed_rad_s, rel=1e-5)        # rad/s LSS
        assert row["GenTqMeas"] == pytest.approx(m.gen_torque_nm, rel=1e-6)           # N·m
        assert row["VS_MechGenPwr"] == pytest.approx(m.gen_torque_nm * m.gen_speed_rad_s, rel=1e-5)   # W
        assert row["HorWindV"] == pytest.approx(m.hub_wind_m_s, rel=1e-6)             # m/s
        assert row["FA_Acc_TT"] == pytest.approx(m.tower_top_fa_acc_m_s2, rel=1e-5)   # m/s²
        assert row["Azimuth"] == pytest.approx(m.azimuth_rad % (2 * math.pi), rel=1e-5)   # rad
        assert row["NumBl"] == 3 and row["DT"] == pytest.approx(0.01)
    assert rows[1]["VS_GenPwr"] == pytest.approx(4.7e6, rel=1e-6)                     # W (record 15)
    assert rows[1]["Time"] == pytest.approx(0.01) and rows[1]["iStatus"] == 1
    # first call: ROSCO takes the measured blade pitches (rad), records 4, 33, 34; their mean is its BlPitchCMeas
    assert rows[0]["BlPitch"] == pytest.approx(0.05, rel=1e-5)
    assert rows[0]["BlPitchCMeas"] == pytest.approx(0.06, rel=1e-5)
    # demands back: generator torque (record 47, N·m) and pitch (record 45, rad) are ROSCO's own variables
    for out, row in zip(outs, rows):
        assert out.torque_command_nm == pytest.approx(row["VS_LastGenTrq"], rel=1e-4)
        assert out.pitch_command_rad == pytest.approx(row["PitComAct"], rel=1e-4, abs=1e-6)


@pytest.fixture(scope="module")
def rotor_table():
    from flightwind_ros.turbine.sim import load_rotor
    from flightwind_ros.turbine.turbine_params import load_turbine_params

    return load_rotor(load_turbine_params())


def _rosco_params(**extra):
    from flightwind_ros.turbine.turbine_params import load_turbine_params

    return load_turbine_params(overrides={"controller.type": "rosco", **extra})


def _sweep(rotor_table, winds, **extra):
    from flightwind_ros.turbine.sim import power_curve

    rotor, table = rotor_table
    rows, _ = power_curve(_rosco_params(**extra), table, winds, settle_s=150.0, average_s=20.0,
                          rotor_radius_m=rotor.radius_m)
    return {r["wind_m_s"]: r for r in rows}


def _schedule():
    """ROSCO's design schedule from the wheel's DISCON.IN: TSR tracking within speed limits, min pitch table."""
    text = wheel_files().discon_in.read_text()

    def num(name):
        return [float(x) for x in discon_value(text, name).split()]

    n = num("WE_GearboxRatio")[0]
    w_min, w_max, tsr = num("VS_MinOMSpd")[0] / n, num("VS_RefSpd")[0] / n, num("VS_TSRopt")[0]
    ps_v, ps_min = num("PS_WindSpeeds"), num("PS_BldPitchMin")

    def rpm(v):
        return min(max(tsr * v / RADIUS_M, w_min), w_max) * 30 / math.pi

    def min_pitch_deg(v):
        return math.degrees(float(np.interp(v, ps_v, ps_min)))

    return rpm, min_pitch_deg


def _check_openfast(r, v):
    rpm, pitch = OPENFAST_RIGID[v]
    assert r["rotor_rpm_std"] < 0.01, "not settled"
    assert r["rotor_rpm"] == pytest.approx(rpm, rel=0.02)
    assert r["pitch_deg"] == pytest.approx(pitch, abs=1.0)
    if v >= 12:
        _, min_pitch = _schedule()
        if r["pitch_deg"] < min_pitch(v) + 0.1:     # held at the peak-shaving minimum pitch: below rated power
            assert 4.5e6 < r["power_elec_w"] < 5.0e6 * 1.005
        else:
            assert r["power_elec_w"] == pytest.approx(5.0e6, rel=0.005)


def _check_schedule(r, v):
    rpm, min_pitch = _schedule()
    assert r["rotor_rpm_std"] < 0.01, "not settled"
    assert r["rotor_rpm"] == pytest.approx(rpm(v), rel=0.02)
    assert r["pitch_deg"] == pytest.approx(max(min_pitch(v), 0.0), abs=1.0)


@needs_rosco
def test_rosco_steady_points_fast_subset(rotor_table):
    """ROSCO flies our NREL 5-MW to OpenFAST's operating points (and to its own schedule where designs differ)."""
    curve = _sweep(rotor_table, [float(v) for v in FAST_OPENFAST] + list(FAST_SCHEDULE))
    for v in FAST_OPENFAST:
        _check_openfast(curve[float(v)], v)
    for v in FAST_SCHEDULE:
        _check_schedule(curve[v], v)


@needs_rosco
@pytest.mark.slow
def test_rosco_steady_points_full_sweep(rotor_table):
    schedule_winds = (3.0, 4.0, 5.0, 6.0, 7.0, 9.0, 11.0)
    curve = _sweep(rotor_table, sorted({float(v) for v in OPENFAST_RIGID} | set(schedule_winds)))
    for v in OPENFAST_RIGID:
        _check_openfast(curve[float(v)], v)
    for v in schedule_winds:
        _check_schedule(curve[v], v)


# ----------------------------------------------------------------- ROSCO on the legacy baseline's operating schedule
BASELINE_SCENARIO = "config/scenarios/turbine_rosco_baseline_power_curve.yaml"
#: the winds where ROSCO's own schedule leaves the OpenFAST table (region 1½ and peak shaving) and one in region 3
BASELINE_FAST_WINDS = (4.0, 11.0, 12.0)


def _baseline_schedule_sweep(winds):
    """The shipped baseline-schedule scenario (``rosco_schedule: baseline``), settled 150 s, averaged 20 s."""
    from flightwind_ros.turbine.scenario import load_scenario
    from flightwind_ros.turbine.sim import run_scenario

    sc = load_scenario(BASELINE_SCENARIO)
    sc.power_curve.update(winds_m_s=[float(v) for v in winds], settle_s=150.0, average_s=20.0)
    m = run_scenario(sc)
    return {r["wind_m_s"]: r for r in m["power_curve"]}


def _check_openfast_strict(r, v):
    """Within 2 % speed and 1° pitch of OpenFAST + baseline DISCON, at rated power wherever OpenFAST is."""
    rpm, pitch, p_kw = OPENFAST_RIGID_DISCON[v]
    assert r["rotor_rpm_std"] < 0.01, "not settled"
    assert r["rotor_rpm"] == pytest.approx(rpm, rel=0.02)
    assert r["pitch_deg"] == pytest.approx(pitch, abs=1.0)
    if p_kw >= 5000.0:
        assert r["power_elec_w"] == pytest.approx(5.0e6, rel=0.005)


@needs_rosco
def test_baseline_schedule_is_written_with_rosco_inputs():
    """The variant is ROSCO's DISCON.IN with documented entries changed; the speed lookup is the baseline law's."""
    from flightwind_ros.turbine.rosco import BASELINE_SCHEDULE_WINDS_M_S, discon_perf_table

    params = _rosco_params(**{"controller.rosco.schedule": "baseline"})
    c = RoscoController.from_params(params)
    try:
        text = c.discon_text
    finally:
        c.close()
    assert (discon_value(text, "PS_Mode"), discon_value(text, "PRC_Mode")) == ("0", "1")
    assert float(discon_value(text, "VS_MinOMSpd")) == pytest.approx(670.0 * math.pi / 30, rel=1e-5)   # rad/s
    # what ROSCO's own file keeps: its gains, its rated speed, its torque mode
    stock = wheel_files().discon_in.read_text()
    for key in ("VS_ControlMode", "VS_RefSpd", "PC_RefSpd", "PC_GS_KP", "VS_KP", "WE_Mode", "PC_FinePit"):
        assert discon_value(text, key) == discon_value(stock, key), key
    winds = [float(x) for x in discon_value(text, "PRC_WindSpeeds").split()]
    gen = np.array([float(x) for x in discon_value(text, "PRC_GenSpeeds").split()])
    assert winds == pytest.approx(BASELINE_SCHEDULE_WINDS_M_S) and int(discon_value(text, "PRC_n")) == len(winds)
    assert np.all(np.diff(gen) >= 0) and gen[-1] == pytest.approx(122.90967, rel=1e-5)
    # below 10 m/s each entry balances ROSCO's CP table (aero torque) against the baseline DISCON's torque law,
    # written out from J09 §7.2 (region 1½ ramp from 670 to 871 rpm, then k·ω²), plus the drivetrain's friction
    cut_in, rgn2, k = 70.16224, 91.21091, 2.332287          # rad/s, rad/s, N·m/(rad/s)² (HSS)

    def j09_torque(w):
        return k * rgn2 ** 2 * (w - cut_in) / (rgn2 - cut_in) if w < rgn2 else k * w * w

    table = discon_perf_table(wheel_files().discon_in)
    checked = 0
    for v, w in zip(winds, gen):
        if v <= 10.0:
            q_aero, _ = table.torque_thrust(v, w / 97.0, 0.0)
            assert 97.0 * j09_torque(w) + params["drivetrain.coulomb_torque_nm"] == pytest.approx(q_aero, rel=1e-3), v
            checked += 1
    assert checked == 15


@needs_rosco
def test_rosco_baseline_schedule_matches_openfast_fast_subset():
    """ROSCO on the baseline schedule (the shipped scenario) at the winds where its own schedule cannot match."""
    curve = _baseline_schedule_sweep(BASELINE_FAST_WINDS)
    for v in BASELINE_FAST_WINDS:
        _check_openfast_strict(curve[v], int(v))
    assert curve[11.0]["pitch_deg"] < 0.05           # no peak shaving: fine pitch below rated power, like OpenFAST's


@needs_rosco
@pytest.mark.slow
def test_rosco_baseline_schedule_matches_openfast_full_sweep(rotor_table):
    """Every OpenFAST point 4-25 m/s within 2 % speed and 1°; 3 m/s (not in the table) on the baseline law's point."""
    from flightwind_ros.turbine.sim import steady_operating_point

    winds = (3.0,) + tuple(float(v) for v in sorted(OPENFAST_RIGID_DISCON))
    curve = _baseline_schedule_sweep(winds)
    for v in sorted(OPENFAST_RIGID_DISCON):
        _check_openfast_strict(curve[float(v)], v)
    params = _rosco_params()
    op = steady_operating_point(rotor_table[1], params, 3.0)      # J09's law on our plant: region 1½
    assert op.region == 1.5 and curve[3.0]["rotor_rpm_std"] < 0.01
    assert curve[3.0]["rotor_rpm"] == pytest.approx(op.omega_rotor_rad_s * 30 / math.pi, rel=0.02)
    assert curve[3.0]["pitch_deg"] == pytest.approx(0.0, abs=1.0)


@needs_rosco
def test_rosco_baseline_schedule_in_turbulence():
    """10 min of class-B turbulence at 15 m/s without a controller error; without peak shaving more energy."""
    from flightwind_ros.turbine.scenario import load_scenario
    from flightwind_ros.turbine.sim import run_scenario

    runs = {}
    for schedule in ("rosco", "baseline"):
        sc = load_scenario("config/scenarios/turbine_rosco_turbulent.yaml")
        sc.scenario["rosco_schedule"] = schedule
        m = run_scenario(sc)
        s = m.pop("_series")
        assert np.all(np.isfinite(s["pitch_command_rad"])) and np.all(s["torque_command_nm"] >= 0.0)
        runs[schedule] = m
    b = runs["baseline"]
    assert b["rotor_speed_rpm"]["max"] < 1.2 * 12.1 and b["pitch_rate_max_deg_s"] <= 8.0 + 1e-6
    assert b["power_elec_w"]["mean"] == pytest.approx(5e6, rel=0.03)
    # ROSCO's own schedule holds the pitch at PS_BldPitchMin in the lulls and so gives up energy (measured 4.0 %)
    assert b["power_elec_w"]["mean"] > 1.02 * runs["rosco"]["power_elec_w"]["mean"]


def test_rosco_schedule_is_validated_and_reaches_the_graph():
    from flightwind_ros.core.params import ConfigError
    from flightwind_ros.turbine.graph_params import resolve_chain

    with pytest.raises(ConfigError, match="controller.rosco.schedule"):
        _rosco_params(**{"controller.rosco.schedule": "peak_shaving"})
    doc = {"scenario": {"kind": "time", "duration_s": 10.0, "controller_type": "rosco", "rosco_schedule": "baseline"},
           "wind": {"model": "steady", "speed_m_s": 6.0}}
    src = str(Path(BASELINE_SCENARIO).resolve())          # relative paths in doc resolve from its folder
    assert resolve_chain(doc, src).params["controller.rosco.schedule"] == "baseline"
    with pytest.raises(ConfigError, match="rosco_schedule"):
        resolve_chain({"scenario": {"rosco_schedule": "tsr"}}, src)


@needs_rosco
def test_rosco_on_our_own_bem_table(rotor_table):
    """perf_file: model -- ROSCO's wind-speed estimator on the plant's own CP table, written in ROSCO's layout."""
    curve = _sweep(rotor_table, [8.0, 14.0], **{"controller.rosco.perf_file": "model"})
    _check_openfast(curve[8.0], 8)
    _check_openfast(curve[14.0], 14)


@needs_rosco
def test_bem_surface_file_is_accepted(rotor_table, tmp_path):
    """A Cp_Ct_Cq file as ``flightwind bem surface`` writes it (AeroTable.write_rosco) is re-laid out for ROSCO."""
    _, table = rotor_table
    f = tmp_path / "Cp_Ct_Cq.txt"
    table.write_rosco(f)
    curve = _sweep(rotor_table, [14.0], **{"controller.rosco.perf_file": str(f)})
    _check_openfast(curve[14.0], 14)


def test_perf_file_layout_matches_rosco_reader(rotor_table, tmp_path):
    """ReadCpFile reads by line position: pitch vector on line 5, TSR on 7, CP rows from 13, two blanks between."""
    from flightwind_ros.turbine.bem import AeroTable

    _, table = rotor_table
    f = tmp_path / "perf.txt"
    n_pitch, n_tsr = write_perf_file(table, f)
    lines = f.read_text().splitlines()
    assert [float(x) for x in lines[4].split()] == pytest.approx(np.degrees(table.pitch_rad), abs=1e-5)
    assert [float(x) for x in lines[6].split()] == pytest.approx(table.tsr, abs=1e-5)
    cp0 = 12
    ct0 = cp0 + n_tsr + 4
    cq0 = ct0 + n_tsr + 4
    assert np.array([[float(x) for x in ln.split()] for ln in lines[cp0:cp0 + n_tsr]]) == pytest.approx(
        np.nan_to_num(table.cp.T), abs=1e-6)
    assert np.array([[float(x) for x in ln.split()] for ln in lines[cq0:cq0 + n_tsr]]) == pytest.approx(
        np.nan_to_num(table.cq.T), abs=1e-6)
    back = AeroTable.read_rosco(f)
    assert back.cp.shape == (n_pitch, n_tsr)


@needs_rosco
def test_rosco_turbulent_run_without_controller_error():
    from flightwind_ros.turbine.scenario import load_scenario
    from flightwind_ros.turbine.sim import run_scenario

    m = run_scenario(load_scenario("config/scenarios/turbine_rosco_turbulent.yaml"), duration_s=120.0)
    s = m.pop("_series")
    assert m["controller"]["type"] == "rosco"
    assert m["turbulence_intensity"] > 0.1
    assert m["rotor_speed_rpm"]["max"] < 1.2 * 12.1
    assert m["power_elec_w"]["mean"] == pytest.approx(5e6, rel=0.06)
    assert np.all(np.isfinite(s["pitch_command_rad"])) and np.all(s["torque_command_nm"] >= 0.0)
    assert m["pitch_rate_max_deg_s"] <= 8.0 + 1e-6        # our actuator's limit (ROSCO asks up to 10°/s)


def _edited_discon(tmp_path, values):
    files = wheel_files()
    text = files.discon_in.read_text()
    perf = files.discon_in.parent / discon_value(text, "PerfFileName").strip('"')
    f = tmp_path / "DISCON.IN"
    f.write_text(override_discon(text, {**values, "PerfFileName": f'"{perf}"'}))
    return RoscoFiles(files.library, f)


@needs_rosco
def test_individual_pitch_is_announced_in_record_28(tmp_path):
    """ROSCO refuses IPC unless the simulator says (record 28 = 1) it pitches blades individually."""
    files = _edited_discon(tmp_path, {"IPC_ControlMode": "1"})
    c = RoscoController(0.01, files, 97.0, individual_pitch=False)
    c.reset(122.9, 43000.0, 0.1, 15.0)
    with pytest.raises(SimulationError, match="IPC enabled"):
        c.step(122.9)
    c = RoscoController(0.01, files, 97.0, individual_pitch=True)
    try:
        c.reset(122.9, 43000.0, 0.1, 15.0)
        for k in range(5):
            c.observe(_sample(t_s=0.01 * k, gen_speed_rad_s=122.9, hub_wind_m_s=15.0, azimuth_rad=0.3 * k))
            out = c.step(122.9)
    finally:
        c.close()
    assert len(out.blade_pitch_commands_rad) == 3 and out.actuator_command() == out.blade_pitch_commands_rad


@needs_rosco
def test_rosco_error_stops_the_run_with_its_message(tmp_path):
    c = RoscoController(0.01, _edited_discon(tmp_path, {"VS_ControlMode": "9"}), 97.0)
    c.reset(120.0, 40000.0, 0.05, 13.0)
    with pytest.raises(SimulationError, match=r"ROSCO stopped the run at t = 0\.000 s: .*VS_ControlMode"):
        c.step(120.0)
    assert c.closed and not Path(c.work_dir).exists()


def test_missing_rosco_gives_one_install_line(monkeypatch, tmp_path):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "rosco" else real(name, *a))
    with pytest.raises(SimulationError, match=r"pip install --no-deps 'rosco"):
        wheel_files()
    with pytest.raises(SimulationError, match="not found"):
        RoscoController(0.01, RoscoFiles(tmp_path / "libdiscon.so", tmp_path / "DISCON.IN"), 97.0)


def test_controller_type_is_validated():
    from flightwind_ros.core.params import ConfigError

    with pytest.raises(ConfigError, match="controller.type"):
        _rosco_params(**{"controller.type": "discon"})
    with pytest.raises(ConfigError, match="controller.rosco.logging_level"):
        _rosco_params(**{"controller.rosco.logging_level": 5})


@needs_rosco
def test_two_instances_are_independent():
    """ROSCO keeps its state in SAVE variables: every controller loads its own library copy.

    Interleaved with another instance fed different inputs, a controller gives exactly what it gives alone.
    """
    def feed(c, k, w):
        c.observe(_sample(t_s=0.01 * k, gen_speed_rad_s=w, hub_wind_m_s=15.0))
        return c.step(w).pitch_command_rad, c.output.torque_command_nm

    speed_a = [122.9 + 0.1 * k for k in range(100)]
    a, b = RoscoController(0.01, wheel_files(), 97.0), RoscoController(0.01, wheel_files(), 97.0)
    try:
        for c in (a, b):
            c.reset(122.9, 43000.0, 0.1, 15.0)
        out_a, out_b = [], []
        for k, w in enumerate(speed_a):
            out_a.append(feed(a, k, w))
            out_b.append(feed(b, k, 110.0))
    finally:
        a.close()
        b.close()
    alone = RoscoController(0.01, wheel_files(), 97.0)
    try:
        alone.reset(122.9, 43000.0, 0.1, 15.0)
        out_alone = [feed(alone, k, w) for k, w in enumerate(speed_a)]
    finally:
        alone.close()
    assert out_a == out_alone
    assert out_a[-1][0] > out_b[-1][0] + 0.01       # the overspeeding one pitches more



@needs_rosco
def test_side_by_side_study_figures():
    """Both controllers on the identical wind; both controllers' steady point next to OpenFAST's."""
    from flightwind_ros.turbine.controller_study import steady_comparison, turbulent_comparison

    res = turbulent_comparison("config/scenarios/turbine_turbulent.yaml", None, duration_s=20.0, bags=False)
    base, rosco = res["runs"]["baseline"], res["runs"]["rosco"]
    assert all(np.isfinite(v) and v > 0 for r in (base, rosco) for v in r.values())
    assert base["pitch_std_deg"] != rosco["pitch_std_deg"]            # two different controllers flew it
    assert res["difference_percent"]["pitch_std_deg"] == pytest.approx(
        100 * (rosco["pitch_std_deg"] / base["pitch_std_deg"] - 1))
    row, = steady_comparison([14.0])
    assert abs(row["rosco_rpm_error_percent"]) < 2.0 and abs(row["rosco_pitch_error_deg"]) < 1.0
    assert abs(row["baseline_rpm_error_percent"]) < 2.0 and abs(row["baseline_pitch_error_deg"]) < 1.0


@needs_rosco
@pytest.mark.slow
def test_side_by_side_study_writes_bags_and_compare(tmp_path):
    """`flightwind rosco compare`: two bags on the graph's topics through `flightwind compare`."""
    import json

    from flightwind_ros.turbine.controller_study import turbulent_comparison

    res = turbulent_comparison("config/scenarios/turbine_turbulent.yaml", tmp_path, duration_s=30.0)
    doc = json.loads((tmp_path / "compare" / "compare.json").read_text())
    assert [Path(b).name for b in doc["bags"]] == ["baseline_bag", "rosco_bag"]
    # the bag analysis (rainflow on the recorded tower-base moment) reproduces the study's figures of each run
    m = doc["metrics"]
    for key, head in (("turbine.power_elec_w.mean", "power_elec_mean_w"),
                      ("turbine.tower_base_del_nm", "tower_base_del_nm")):
        assert m[key]["values"] == pytest.approx([res["runs"][c][head] for c in ("baseline", "rosco")], rel=1e-9)


@needs_rosco
def test_rosco_steady_cli_schedule_option(monkeypatch, capsys):
    """`flightwind rosco steady --schedule baseline` hands the schedule to ROSCO's parameters (and only ROSCO's);
    an unknown schedule is refused by the parser."""
    from flightwind_ros import cli
    from flightwind_ros.turbine import controller_study, sim

    seen = []

    def fake_power_curve(params, table, winds, settle_s, average_s, **kw):
        seen.append((params["controller.type"], params["controller.rosco.schedule"]))
        return [{"wind_m_s": v, "rotor_rpm": 12.1, "pitch_deg": 8.5, "power_elec_w": 5e6} for v in winds], None

    monkeypatch.setattr(sim, "power_curve", fake_power_curve)
    monkeypatch.setattr(sim, "load_rotor", lambda params: (type("R", (), {"radius_m": 63.0, "rho": 1.225})(), None))
    assert cli.main(["rosco", "steady", "--winds", "14", "--schedule", "baseline", "--json"]) == 0
    assert seen == [("baseline", "rosco"), ("rosco", "baseline")]
    assert '"rosco_schedule": "baseline"' in capsys.readouterr().out
    assert controller_study.steady_comparison.__defaults__[-1] == "rosco"
    with pytest.raises(SystemExit):
        cli.main(["rosco", "steady", "--schedule", "fast"])
