"""Turbine mechanical and control faults, the supervisor's protections and the stop sequences (NREL 5-MW).

Independent facts each test checks against:
- detection timing: a guard acts at the first controller sample at least its configured delay after the
  threshold crossing, which the test finds itself in the recorded series (to one 10 ms step);
- the emergency stop's deceleration: the angular-momentum balance of the drivetrain,
  (J_r + N² J_g) Δω_r = ∫ (Q_aero − T_friction − N T_brake / η) dt, from the recorded torques; and, brake
  alone, the analytic stop time ω_0 (J_r + N² J_g) / (T_c + N T_brake);
- the feathering rate: the slope of the recorded blade pitch against the configured safety rate;
- normal operation: 10 minutes of IEC class B turbulence at rated wind (11.4 m/s) trip nothing.
"""
import math

import numpy as np
import pytest

from flightwind_ros.core.params import ConfigError
from flightwind_ros.core.paths import config_path
from flightwind_ros.turbine.faults import TURBINE_FAULTS
from flightwind_ros.turbine.scenario import load_scenario, scenario_from_doc
from flightwind_ros.turbine.sim import run_scenario
from flightwind_ros.turbine.supervisor import SUPERVISOR_SCHEMA
from flightwind_ros.turbine.turbine_params import load_turbine_params

DT = 0.01
RATED_GEN_RAD_S = 122.9096          # NREL 5-MW PC_RefSpd, 1173.7 rpm [J09 §7.2]
SUP = SUPERVISOR_SCHEMA.defaults()
TURBINE_FILE = str(config_path("turbines", "nrel5mw", "turbine.yaml"))


def _run(doc_or_name, tmp_path=None):
    if isinstance(doc_or_name, str):
        sc = load_scenario(doc_or_name)
    else:
        doc = {"scenario": {"name": "t", "turbine_file": TURBINE_FILE, **doc_or_name.pop("scenario", {})},
               **doc_or_name}
        sc = scenario_from_doc(doc, config_path("scenarios", "generated.yaml"))
    m = run_scenario(sc)
    return m, m["_series"], m["faults"]


def _events(sec, fault, stage):
    return [e["t_s"] for e in sec["timeline"] if e["fault"] == fault and e["stage"] == stage]


def _row(sec, protection):
    return next(r for r in sec["protection"] if r["protection"] == protection)


def _idx(t, t_s):
    return int(np.argmin(np.abs(t - t_s)))


# --------------------------------------------------------------------------- catalogue and validation
def test_catalogue_lists_the_mechanical_kinds_with_units():
    names = set(TURBINE_FAULTS.kinds)
    assert {"pitch_stuck", "pitch_runaway", "pitch_slow", "gen_speed_sensor_loss", "gen_speed_sensor_bias",
            "overspeed", "emergency_stop"} <= names
    assert "three_phase_dip" in names          # the electrical kinds share the catalogue
    rows = {r["kind"]: r for r in TURBINE_FAULTS.rows()}
    units = {p["name"]: p["unit"] for p in rows["pitch_runaway"]["params"]}
    assert units["rate_deg_s"] == "deg/s" and units["start_s"] == "s"
    assert rows["overspeed"]["applies_in"] == "plant" and rows["emergency_stop"]["applies_in"] == "controller"


@pytest.mark.parametrize("faults, key", [
    ([{"kind": "pitch_stuck", "start_s": 12.0}], "faults[0].start_s"),          # after the 10 s run
    ([{"kind": "pitch_stuck", "start_s": 1.0, "blade": 4}], "faults[0].blade"),
    ([{"kind": "pitch_runaway", "start_s": 1.0, "direction": "up"}], "faults[0].direction"),
    ([{"kind": "three_phase_dip", "start_s": 1.0}], "faults[0].kind"),          # needs the electrical model
    ([{"kind": "no_such_fault"}], "faults[0].kind"),
])
def test_scenario_refuses_bad_faults_naming_the_key(faults, key):
    doc = {"scenario": {"duration_s": 10.0, "turbine_file": TURBINE_FILE}, "faults": faults}
    with pytest.raises(ConfigError) as err:
        scenario_from_doc(doc, config_path("scenarios", "generated.yaml"))
    assert err.value.key == key


def test_shortened_run_refuses_a_fault_after_its_end():
    sc = load_scenario("turbine_fault_emergency_stop.yaml")
    with pytest.raises(ConfigError) as err:
        run_scenario(sc, duration_s=4.0)
    assert err.value.key == "faults[0].start_s"


# --------------------------------------------------------------------------- models
def test_pitch_actuator_fault_modes():
    from flightwind_ros.turbine.pitch_actuator import PitchActuator

    act = PitchActuator(5.0, 0.7, 8.0, 0.0, 90.0)
    act.reset(math.radians(10.0))
    act.set_blade_fault(0, ("stuck",))
    act.set_blade_fault(1, ("runaway", -math.radians(4.0)))
    act.set_blade_fault(2, ("slow", 2.0, math.radians(2.0)))
    for _ in range(100):                               # 1 s towards 30 deg
        act.step(DT, math.radians(30.0))
    th = [math.degrees(x) for x in act.theta]
    assert th[0] == pytest.approx(10.0, abs=1e-12)     # stuck
    assert th[1] == pytest.approx(6.0, abs=1e-9)       # 4 deg/s towards fine
    assert 10.0 < th[2] <= 12.0 + 1e-9                 # at most 2 deg/s (0.25 x 8)
    for _ in range(200):
        act.step(DT, math.radians(30.0))
    assert math.degrees(act.theta[1]) == pytest.approx(0.0, abs=1e-12)   # held at the fine stop


def test_hss_brake_stops_the_drivetrain_in_the_analytic_time():
    """Brake alone (no aero, no generator): J_tot dω/dt = −(T_c + N T_b), so t_stop = ω0 J_tot / (T_c + N T_b)."""
    from flightwind_ros.turbine.drivetrain import TwoMassDrivetrain

    p = load_turbine_params()
    d = TwoMassDrivetrain.from_params(p)
    assert d.eta == 1.0                      # the NREL 5-MW file: losses in the generator efficiency
    w0, tb = 1.2, 28116.2
    d.reset(w0)
    d.brake_torque_nm = tb
    t = 0.0
    while d.state.omega_rotor_rad_s > 1e-2 and t < 100.0:
        d.step(DT, 0.0, 0.0, t)
        t += DT
    j_tot = d.total_inertia_lss_kg_m2
    t_analytic = (w0 - 1e-2) * j_tot / (d.t_c + d.n * tb)
    assert t == pytest.approx(t_analytic, rel=0.005)
    for _ in range(500):      # then the brake holds the generator; the rotor creeps in the gear backlash
        d.step(DT, 0.0, 0.0, t)
    assert abs(d.state.omega_gen_rad_s) < 1e-9 and abs(d.state.omega_rotor_rad_s) < 1e-2


# --------------------------------------------------------------------------- protections in closed loop
def test_emergency_stop_feathers_at_the_safety_rate_brakes_and_lands():
    m, s, sec = _run("turbine_fault_emergency_stop.yaml")
    t = s["t_s"]
    k0 = _idx(t, 5.0)
    assert _events(sec, "emergency_stop_chain", "protection") == [5.0]
    assert np.all(s["supervisor_state"][:k0] == 0) and s["supervisor_state"][k0] == 3
    assert np.all(s["breaker_closed"][k0:] == 0) and np.all(s["gen_torque_nm"][k0:] == 0.0)
    assert s["gen_torque_nm"][k0 - 1] > 4e4                           # rated torque until then
    # brake: linear over 0.6 s to 28 116.2 N·m (NREL 5-MW ServoDyn HSSBrTqF / HSSBrDT)
    assert s["brake_torque_nm"][_idx(t, 5.3)] == pytest.approx(0.5 * SUP["brake_torque_nm"], rel=1e-9)
    assert np.all(s["brake_torque_nm"][_idx(t, 5.6):] == SUP["brake_torque_nm"])
    # feathering at the safety rate (8 deg/s): the slope of every blade over 2 s of the ramp
    i, j = _idx(t, 6.0), _idx(t, 8.0)
    for b in (1, 2, 3):
        rate = math.degrees(s[f"pitch_blade_{b}_rad"][j] - s[f"pitch_blade_{b}_rad"][i]) / (t[j] - t[i])
        assert rate == pytest.approx(SUP["safety_pitch_rate_deg_s"], rel=0.005)
    # deceleration: angular momentum balance from the recorded torques (brake fully on, 6.6 - 40 s)
    p = load_turbine_params()
    n, eta = p["drivetrain.gearbox_ratio"], p["drivetrain.gearbox_efficiency"]
    j_tot = p["drivetrain.rotor_inertia_kg_m2"] + n * n * p["drivetrain.generator_inertia_kg_m2"] / eta
    i, j = _idx(t, 6.6), _idx(t, 40.0)
    w = s["rotor_speed_rad_s"]
    net = s["aero_torque_nm"] - p["drivetrain.coulomb_torque_nm"] - p["drivetrain.viscous_friction_nms_per_rad"] * w \
        - n * s["brake_torque_nm"] / eta
    predicted = np.sum(net[i:j]) * DT / j_tot
    assert w[j] - w[i] == pytest.approx(predicted, rel=0.01)
    assert w[j] - w[i] < -0.9                                           # most of the 1.27 rad/s
    # landed: parked below 1 rpm within the configured 60 s, speed kept under 1.2 x rated
    row = _row(sec, "rotor landed")
    assert row["passed"] and row["stop_to_park_s"] < SUP["stop_time_limit_s"]
    assert np.all(w[_idx(t, row["t_acted_s"]):] * 30 / math.pi < SUP["park_rotor_rpm"])
    assert sec["all_passed"] and sec["supervisor"]["final_state"] == "parked"


def test_overspeed_guard_acts_after_its_delay_and_keeps_the_peak_under_the_limit():
    """DLC 2.3-like: EOG at rated wind, generator load lost on the gust's rise."""
    m, s, sec = _run("turbine_fault_overspeed.yaml")
    t = s["t_s"]
    n = 97.0
    w_trip = SUP["overspeed_factor"] * RATED_GEN_RAD_S
    over = np.maximum(s["gen_speed_measured_rad_s"], n * s["rotor_speed_rad_s"]) > w_trip
    k_cross = int(np.argmax(over))
    assert over[k_cross] and t[k_cross] > 8.0
    assert _events(sec, "overspeed_guard", "detected")[0] == pytest.approx(t[k_cross], abs=1e-9)
    t_act = _events(sec, "overspeed_guard", "protection")[0]
    assert t[k_cross] + SUP["overspeed_delay_s"] - 1e-9 <= t_act <= t[k_cross] + SUP["overspeed_delay_s"] + DT
    assert _row(sec, "overspeed_guard")["passed"]
    # emergency stop: breaker open at once, feathering at the safety rate
    k = _idx(t, t_act)
    assert s["supervisor_state"][k] == 3 and s["breaker_closed"][k] == 0
    i, j = _idx(t, t_act + 1.0), _idx(t, t_act + 3.0)
    rate = math.degrees(s["pitch_blade_1_rad"][j] - s["pitch_blade_1_rad"][i]) / (t[j] - t[i])
    assert rate == pytest.approx(SUP["safety_pitch_rate_deg_s"], rel=0.005)
    row = _row(sec, "rotor landed")
    assert row["passed"] and row["peak_gen_speed_rpm"] < SUP["max_speed_factor"] * 1173.7
    # the same case without the guard exceeds the limit: the protection is what keeps it under
    doc = {"scenario": {"duration_s": 30.0}, "wind": {"model": "eog", "speed_m_s": 11.4, "t_start_s": 5.0},
           "supervisor": {"overspeed_factor": 1.5},
           "faults": [{"kind": "overspeed", "start_s": 8.0, "torque_factor": 0.0}]}
    _, s2, _ = _run(doc)
    assert s2["gen_speed_rad_s"].max() > SUP["max_speed_factor"] * RATED_GEN_RAD_S


def test_pitch_stuck_at_rated_is_detected_and_stopped_on_the_other_blades():
    m, s, sec = _run("turbine_fault_pitch_stuck.yaml")
    t = s["t_s"]
    k_f = _idx(t, 20.0)
    th2 = s["pitch_blade_2_rad"]
    assert np.all(th2[k_f:] == th2[k_f])                         # seized from the onset
    # the guard compares each blade with the command it was given the sample before
    err = np.abs(th2[1:] - s["pitch_command_rad"][:-1])
    k_det = k_f + int(np.argmax(err[k_f - 1:] > math.radians(SUP["pitch_tracking_error_deg"])))
    assert _events(sec, "pitch_guard", "detected")[0] == pytest.approx(t[k_det], abs=1e-9)
    t_act = _events(sec, "pitch_guard", "protection")[0]
    assert t_act == pytest.approx(t[k_det] + SUP["pitch_fault_delay_s"], abs=DT + 1e-9)
    assert t_act >= t[k_det] + SUP["pitch_fault_delay_s"] - 1e-9
    # normal stop on the two healthy blades, no over-speed on the way down, parked
    assert s["pitch_blade_1_rad"][-1] == pytest.approx(math.pi / 2) and s["pitch_blade_3_rad"][-1] == pytest.approx(
        math.pi / 2)
    assert np.max(s["gen_speed_rad_s"][k_f:]) < SUP["overspeed_factor"] * RATED_GEN_RAD_S
    assert not _events(sec, "overspeed_guard", "protection")
    assert sec["supervisor"]["final_state"] == "parked" and sec["all_passed"]


@pytest.mark.parametrize("fault, wind", [
    ({"kind": "gen_speed_sensor_bias", "bias_rpm": 100.0}, {"model": "steady", "speed_m_s": 13.0}),
    ({"kind": "gen_speed_sensor_loss", "mode": "zero"}, {"model": "steady", "speed_m_s": 13.0}),
    # a frozen reading is found once the true speed moves away from it: the wind drops below rated
    ({"kind": "gen_speed_sensor_loss", "mode": "freeze"},
     {"model": "step", "initial_m_s": 13.0, "final_m_s": 9.0, "t_step_s": 2.0}),
])
def test_speed_sensor_faults_are_found_by_the_plausibility_check(fault, wind):
    m, s, sec = _run({"scenario": {"duration_s": 8.0}, "wind": wind, "faults": [dict(fault, start_s=1.0)]})
    t = s["t_s"]
    dev = np.abs(s["gen_speed_measured_rad_s"] - 97.0 * s["rotor_speed_rad_s"])
    k_det = int(np.argmax(dev > SUP["speed_plausibility_fraction"] * RATED_GEN_RAD_S))
    assert t[k_det] >= 1.0 - 1e-9
    assert _events(sec, "speed_plausibility", "detected")[0] == pytest.approx(t[k_det], abs=1e-9)
    row = _row(sec, "speed_plausibility")
    assert row["passed"] and row["t_acted_s"] - row["t_detected_s"] == pytest.approx(
        SUP["speed_sensor_delay_s"], abs=DT + 1e-9)
    assert s["supervisor_state"][-1] in (2, 4)          # normal stop (or already parked)


def test_pitch_slow_is_detected_when_the_command_moves():
    m, s, sec = _run({"scenario": {"duration_s": 6.0},
                      "wind": {"model": "step", "initial_m_s": 12.0, "final_m_s": 18.0, "t_step_s": 2.0},
                      "faults": [{"kind": "pitch_slow", "start_s": 1.0, "blade": 3, "rate_factor": 0.1}]})
    assert _row(sec, "pitch_guard")["passed"]
    assert "blade 3" in next(e["detail"] for e in sec["timeline"] if e["fault"] == "pitch_guard")


@pytest.mark.slow
def test_converter_trip_stops_the_turbine_with_the_breaker_open_at_once():
    """The averaged DFIG/converter model blocks its gates; the supervisor sees the converter's trip signal at
    the same sample, opens the breaker (no air-gap torque from there on) and feathers at the stop rate."""
    m, s, sec = _run({"scenario": {"duration_s": 4.0, "electrical": "averaged"},
                      "wind": {"model": "steady", "speed_m_s": 13.0},
                      "faults": [{"kind": "converter_trip", "start_s": 1.0}]})
    t = s["t_s"]
    k = _idx(t, 1.0)
    row = _row(sec, "converter_trip_stop")
    assert row["passed"] and row["t_acted_s"] == pytest.approx(1.0, abs=1e-9)
    assert np.all(s["gen_torque_nm"][k:] == 0.0) and s["gen_torque_nm"][k - 1] > 4e4
    i, j = _idx(t, 2.0), _idx(t, 3.5)
    rate = math.degrees(s["pitch_rad"][j] - s["pitch_rad"][i]) / (t[j] - t[i])
    assert rate == pytest.approx(SUP["stop_pitch_rate_deg_s"], rel=0.01)


@pytest.mark.slow
def test_voltage_dip_is_ridden_through_not_stopped():
    """The LVRT scenario (20 % for 625 ms from 2 s, averaged model): ride-through while the converter's LVRT
    mode is active, back to production after, no protective stop of the supervisor."""
    sc = load_scenario("turbine_lvrt.yaml")
    sc.supervisor["enabled"] = "on"
    m = run_scenario(sc, 4.0)
    s, sec = m["_series"], m["faults"]
    t = s["t_s"]
    ride = t[s["supervisor_state"] == 1]
    assert ride.size and 2.0 <= ride[0] < 2.05 and ride[-1] < 3.5
    assert np.all(np.isin(s["supervisor_state"], (0, 1))) and s["supervisor_state"][-1] == 0
    assert _row(sec, "supervisor")["passed"]


def test_no_trip_in_ten_minutes_of_rated_wind_turbulence():
    m, s, sec = _run({"scenario": {"duration_s": 600.0, "record_every": 2},
                      "wind": {"model": "kaimal", "speed_m_s": 11.4, "turbulence_class": "B", "seed": 1},
                      "supervisor": {"enabled": "on"}})
    assert not [e for e in sec["timeline"] if e["stage"] in ("detected", "protection")]
    assert sec["protection"][0]["must_act"] is False and sec["all_passed"]
    assert np.all(s["supervisor_state"] == 0)
    assert s["gen_speed_rad_s"].max() < SUP["overspeed_factor"] * RATED_GEN_RAD_S


# --------------------------------------------------------------------------- graph agreement
def test_lockstep_graph_reproduces_the_batch_run_with_faults(tmp_path):
    """Pitch runaway (normal stop) then the safety chain (emergency stop, breaker, brake): same steps."""
    from flightwind_ros.bag.reader import messages_by_topic
    from flightwind_ros.graph.runner import run_graph
    from flightwind_ros.graph.scenario import load_graph_scenario
    from flightwind_ros.nodes.fault_hooks import read_fault_events

    core = config_path("scenarios", "turbine_fault_pitch_estop.yaml")
    g = tmp_path / "graph_turbine_fault.yaml"
    g.write_text(f"graph:\n  name: graph_turbine_fault\nturbine:\n  scenario: {core}\nnodes:\n  bag_recorder: {{}}\n"
                 "  wind_field: {}\n  turbine_plant: {}\n  turbine_controller: {}\n  grid_interface: {}\n"
                 "record:\n  topics: auto\n", encoding="utf-8")
    res = run_graph(load_graph_scenario(g), tmp_path / "run", lockstep=True, echo_logs=False)
    assert res.ok, res.reason
    m = messages_by_topic(res.bag, ["/turbine/shaft", "/turbine/blade_pitch", "/faults/events"])
    batch, s, sec = _run("turbine_fault_pitch_estop.yaml")
    w = np.array([x.velocity[0] for _, x in m["/turbine/shaft"]])
    th = np.array([list(x.position) for _, x in m["/turbine/blade_pitch"]])
    assert len(w) == len(s["rotor_speed_rad_s"]), (len(w), len(s["rotor_speed_rad_s"]), res.summary)
    assert np.abs(w - s["rotor_speed_rad_s"]).max() < 1e-9
    for b in range(3):
        assert np.abs(th[:, b] - s[f"pitch_blade_{b + 1}_rad"]).max() < 1e-9
    graph_events = sorted((e.t_s, e.fault, e.stage) for _, msg in m["/faults/events"] for e in read_fault_events(msg))
    batch_events = sorted((e["t_s"], e["fault"], e["stage"]) for e in sec["timeline"])
    assert graph_events == batch_events
    assert ("emergency_stop_chain", "protection") in {(e[1], e[2]) for e in graph_events}
    assert sec["supervisor"]["landing"].startswith("not judged")        # 4 s: too short to judge the landing
