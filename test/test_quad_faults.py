"""Quadrotor faults and the controller's failsafe (issue 9): each fault's effect against a fact, each failsafe's
timing against its configuration, and the two batch engines agreeing with faults."""
from __future__ import annotations

import math

import numpy as np
import pytest

from flightwind_ros.core.params import ConfigError
from flightwind_ros.core.paths import config_path
from flightwind_ros.quad.fault_protection import motor_loss_recoverable, motor_loss_tilt_bound_deg
from flightwind_ros.quad.faults import QUAD_FAULTS, desync_off, gust_velocity, plant_factors
from flightwind_ros.quad.scenario import load_scenario
from flightwind_ros.quad.sim import QuadSim, run_scenario


def scenario(name: str) -> str:
    return str(config_path("scenarios", name + ".yaml"))


def hover(faults, duration_s=6.0, z=2.0, failsafe=True, estimator=True, seed=1, traj=None):
    """A hover scenario dict-built through the loader (overrides) with ``faults``."""
    sc = load_scenario(scenario("quad_hover"), {
        "scenario": {"duration_s": duration_s, "seed": seed},
        "trajectory": traj or {"preset": "hover", "start_m": [0.0, 0.0, z], "duration_s": duration_s},
        "controller": {"overrides": {"failsafe": {"enabled": failsafe}}},
        "estimator": {"enabled": estimator}})
    sc.faults = QUAD_FAULTS.parse(faults, None, duration_s)
    return sc


def tilt_deg(d):
    return np.degrees(np.arccos(np.clip(1 - 2 * (d["qx"] ** 2 + d["qy"] ** 2), -1, 1)))


def yaw(w, x, y, z):
    return np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def events(res, name, stage):
    return [e for e in res.metrics["faults"]["timeline"] if e["fault"] == name and e["stage"] == stage]


# ------------------------------------------------------------------ catalogue and scenario
def test_catalogue_has_every_quadrotor_kind_with_units_and_a_response():
    kinds = {"motor_loss", "esc_desync", "battery_cell_failure", "battery_resistance", "gps_outage", "gps_jump",
             "imu_bias_step", "imu_saturation", "mag_interference", "baro_freeze", "gust", "link_loss"}
    assert set(QUAD_FAULTS.kinds) == kinds
    for row in QUAD_FAULTS.rows():
        assert row["response"] and row["summary"] and row["applies_in"] in ("plant", "sensors", "link")


def test_scenario_faults_are_validated_and_must_start_inside_the_run():
    sc = load_scenario(scenario("quad_fault_motor"))
    assert [f.label for f in sc.faults] == ["motor_loss#0"] and sc.faults.faults[0]["thrust_factor"] == 0.7
    with pytest.raises(ConfigError, match=r"faults\[0\]\.thrust_factor"):
        QUAD_FAULTS.parse([{"kind": "motor_loss", "thrust_factor": 1.5}])
    with pytest.raises(ConfigError, match=r"faults\[0\]\.start_s.*before the end"):
        QUAD_FAULTS.parse([{"kind": "gps_outage", "start_s": 20.0}], None, 10.0)
    with pytest.raises(ConfigError, match=r"cells_lost.*battery.cells = 4"):
        QuadSim(hover([{"kind": "battery_cell_failure", "cells_lost": 4}]))


def test_plant_factors_desync_windows_and_gust_profile():
    sched = QUAD_FAULTS.parse([{"kind": "motor_loss", "start_s": 1.0, "rotor": 2, "thrust_factor": 0.7,
                                "torque_factor": 0.8},
                               {"kind": "esc_desync", "start_s": 0.0, "rotor": 1, "period_s": 0.5,
                                "off_fraction": 0.4, "random_phase": True},
                               {"kind": "battery_cell_failure", "start_s": 2.0, "cells_lost": 1}])
    f = plant_factors(sched, 3, 2.5, 4)
    assert f[2] == 0.7 and f[6] == 0.8 and f[12] == f[13] == 0.75 and f[0] == f[4] == 1.0
    des = sched.faults[0]
    ts = np.arange(0.0, 10.0, 1e-3)
    off = np.array([desync_off(des, 3, t) for t in ts])
    assert off.mean() == pytest.approx(0.4, abs=0.01)          # the configured fraction of every period
    assert [desync_off(des, 3, t) for t in ts[:2000]] == [desync_off(des, 3, t) for t in ts[:2000]]
    g = QUAD_FAULTS.parse([{"kind": "gust", "start_s": 1.0, "duration_s": 4.0, "speed_m_s": 10.0,
                            "direction_enu": [0.0, 1.0, 0.0], "rise_s": 1.0}]).faults[0]
    assert gust_velocity(g, 0.99) == (0.0, 0.0, 0.0) and gust_velocity(g, 1.5)[1] == pytest.approx(5.0)
    assert gust_velocity(g, 3.0)[1] == pytest.approx(10.0) and gust_velocity(g, 4.5)[1] == pytest.approx(5.0)


# ------------------------------------------------------------------ failsafes
def test_motor_loss_30pct_in_hover_is_detected_and_the_vehicle_lands_with_bounded_tilt():
    """30 % thrust (and drag torque) lost on rotor 0 at hover: still recoverable (0.7 T_max > T_hover), so the
    tilt transient must match the linearised attitude loop's response to the lost moment (within 2x), the
    failsafe must see the throttle asymmetry within persist + 3 tau, and the vehicle must land, motors off."""
    res = run_scenario(scenario("quad_fault_motor"))
    rows = {r["protection"]: r for r in res.metrics["faults"]["protection"]}
    det = rows["failsafe.motor -> land"]
    assert det["passed"] and det["action_time_s"] <= det["limit_s"]
    assert events(res, "failsafe.motor", "detected")[0]["detail"].startswith("rotor 0")
    land = rows["failsafe.land"]
    assert land["passed"], land["requirement"]
    veh = QuadSim(load_scenario(scenario("quad_fault_motor"))).vehicle
    assert motor_loss_recoverable(veh, 0.7) and not motor_loss_recoverable(veh, 0.0)
    bound = land["tilt_bound_deg"]
    d = res.data
    i0, i1 = np.searchsorted(d["t_s"], [3.0, 3.5])
    peak = float(np.max(tilt_deg(d)[i0:i1]))
    assert 0.5 * bound / 2 <= peak <= bound          # the linear peak is bound / 2
    # landed: on the ground, level, rotors stopped
    assert d["z_m"][-1] < 0.2 and tilt_deg(d)[-1] < 3.0 and np.all(d["rotor1_rad_s"][-10:] < 50.0)
    assert max(d[f"u{k}"][-1] for k in range(1, 5)) == 0.0


def test_total_motor_loss_is_documented_as_beyond_attitude_control():
    sim = QuadSim(load_scenario(scenario("quad_fault_motor")))
    veh = sim.vehicle
    bound = [motor_loss_tilt_bound_deg(sim.ctrl_params, veh, 0, eta) for eta in (0.7, 0.4)]
    assert bound[0] < bound[1]          # more thrust lost, a larger moment step, a larger tilt
    frac = float(np.max(veh.hover_rotor_thrusts_n())) / veh.max_thrust_n
    assert motor_loss_recoverable(veh, frac + 1e-3) and not motor_loss_recoverable(veh, frac - 1e-3)


def test_gps_outage_10s_in_hover_holds_within_the_dead_reckoning_bound():
    res = run_scenario(scenario("quad_fault_gps_outage"))
    rows = {r["protection"]: r for r in res.metrics["faults"]["protection"]}
    act = rows["failsafe.gps -> hold"]
    assert act["passed"] and act["action_time_s"] <= 1.5 + 0.01
    drift = rows["hold on the estimate"]
    assert drift["passed"] and drift["drift_m"] <= drift["drift_bound_m"]
    # the drift is dead reckoning: the estimate's horizontal error grows like its tilt error integrated twice
    d = res.data
    i0, i1 = np.searchsorted(d["t_s"], [5.0, 15.0])
    err = np.hypot(d["est_x_m"] - d["x_m"], d["est_y_m"] - d["y_m"])
    assert err[i1] - err[i0] > 0.3 * drift["drift_m"]
    assert events(res, "failsafe.gps", "recovered")[0]["t_s"] > 15.0
    # and without the fault the same hover never triggers the failsafe
    quiet = QuadSim(hover([], duration_s=10.0)).run()
    assert [e for e in quiet.metrics["faults"]["timeline"] if e["stage"] in ("detected", "failsafe")] == []


def test_link_loss_triggers_hold_within_its_timeout_then_lands():
    res = run_scenario(scenario("quad_fault_link_loss"))
    rows = {r["protection"]: r for r in res.metrics["faults"]["protection"]}
    hold, land = rows["failsafe.link -> hold"], rows["failsafe.link -> land"]
    assert hold["passed"] and 0.5 <= hold["action_time_s"] <= 0.5 + 0.01 + 1e-9
    assert land["passed"] and land["action_time_s"] == pytest.approx(0.5 + 5.0, abs=0.011)
    d = res.data
    assert d["z_m"][-1] < 0.2 and max(d[f"u{k}"][-1] for k in range(1, 5)) == 0.0
    assert events(res, "failsafe.motor", "detected") == []


def test_link_loss_shorter_than_the_hold_resumes_the_reference():
    sc = hover([{"kind": "link_loss", "start_s": 2.0, "duration_s": 2.0}], duration_s=6.0, estimator=False)
    res = QuadSim(sc).run()
    assert [e["stage"] for e in res.metrics["faults"]["timeline"] if e["fault"] == "failsafe.link"] == \
        ["detected", "failsafe", "recovered"]


def test_battery_cell_failure_lands_and_descend_with_attitude_only_stays_level():
    sc = hover([{"kind": "battery_cell_failure", "start_s": 1.0, "cells_lost": 1}], duration_s=4.0,
               estimator=False)
    res = QuadSim(sc).run()
    row = res.metrics["faults"]["protection"][0]
    assert row["passed"] and row["must_act"] and row["action_time_s"] <= row["limit_s"]
    d = res.data
    i = np.searchsorted(d["t_s"], 1.2)
    v4 = d["battery_v"][np.searchsorted(d["t_s"], 0.95)]
    assert d["battery_v"][i] == pytest.approx(0.75 * v4, rel=0.03)       # one cell of four: a 25 % step
    # GPS lost with action descend: the attitude stays level (no position loop) while it descends
    sc = hover([{"kind": "gps_outage", "start_s": 1.0}], duration_s=7.0)
    sc2 = QuadSim(sc, {"failsafe.gps.action": "descend"})
    res = sc2.run()
    d = res.data
    t_act = events(res, "failsafe.gps", "failsafe")[0]["t_s"]
    i0, i1 = np.searchsorted(d["t_s"], [t_act + 0.5, 6.9])
    assert np.max(tilt_deg(d)[i0:i1]) < 2.0
    assert np.mean(d["vz_m_s"][i0:i1]) == pytest.approx(-0.5, abs=0.1)


# ------------------------------------------------------------------ sensor faults
def test_gps_jump_moves_the_vehicle_by_minus_the_offset_at_the_estimator_gain():
    jump = [{"kind": "gps_jump", "start_s": 2.0, "duration_s": 6.0, "offset_enu_m": [3.0, 0.0, 0.0]}]
    a, b = QuadSim(hover(jump, 8.0, failsafe=False)).run(), QuadSim(hover([], 8.0, failsafe=False)).run()
    d, e = a.data, b.data
    i0, i1 = np.searchsorted(d["t_s"], [2.0, 7.99])
    assert np.allclose(d["x_m"][:i0], e["x_m"][:i0], atol=1e-12)         # nothing changes before the jump
    dx = d["x_m"][i1] - e["x_m"][i1]
    # toward -offset at the position filter's GPS gain (1 m fix noise: a slow filter), never beyond it
    assert -3.0 * 1.05 < dx < -0.3 * 3.0


def test_imu_gyro_bias_step_heading_error_bounded_by_the_heading_filter():
    """A yaw-gyro bias b: the magnetometer heading correction (time constant tau_h) holds the heading error
    at or below b tau_h (first-order complementary filter's steady error to a rate bias)."""
    b = 0.05
    res = QuadSim(hover([{"kind": "imu_bias_step", "start_s": 1.0, "gyro_bias_rad_s": [0.0, 0.0, b]}], 12.0,
                        failsafe=False)).run()
    d = res.data
    err = np.degrees(np.abs(yaw(d["est_qw"], d["est_qx"], d["est_qy"], d["est_qz"])
                            - yaw(d["qw"], d["qx"], d["qy"], d["qz"])))
    tau_h = res.scenario.estimator["heading_tau_s"]
    assert np.max(err) <= math.degrees(b * tau_h)
    assert np.max(err) > 0.2 * math.degrees(b * tau_h)


def test_mag_interference_heading_error_follows_the_disturbed_field_direction():
    """A body-fixed 15 uT on the y axis turns the measured field's horizontal direction by delta; the heading
    filter converges on it with its time constant: after T the error is at least 0.7 delta (1 - exp(-T / tau_h))
    and never beyond delta (+10 %)."""
    from flightwind_ros.quad.magnetometer import vehicle_field_enu_t

    res = QuadSim(hover([{"kind": "mag_interference", "start_s": 1.0, "field_ut": [0.0, 15.0, 0.0]}], 7.0,
                        failsafe=False)).run()
    veh = QuadSim(hover([], 7.0)).vehicle
    bw = vehicle_field_enu_t(veh.params)
    delta = math.atan2(bw[1] + 15e-6, bw[0]) - math.atan2(bw[1], bw[0])
    d = res.data
    err = yaw(d["est_qw"], d["est_qx"], d["est_qy"], d["est_qz"]) - yaw(d["qw"], d["qx"], d["qy"], d["qz"])
    i = np.searchsorted(d["t_s"], 6.99)
    expect = delta * (1 - math.exp(-6.0 / res.scenario.estimator["heading_tau_s"]))
    assert 0.7 * abs(expect) <= abs(err[i]) <= 1.1 * abs(delta)


def test_baro_freeze_holds_the_estimated_altitude_so_a_climb_flies_away():
    """This estimator takes its altitude from the barometer (GPS only re-estimates the baro bias, tau 300 s):
    frozen before a 1 m climb, the estimate stays put and the vehicle keeps climbing past the target."""
    traj = {"preset": "step", "start_m": [0.0, 0.0, 2.0], "end_m": [0.0, 0.0, 3.0], "step_time_s": 2.0,
            "transition_s": 1.0, "duration_s": 6.0}
    res = QuadSim(hover([{"kind": "baro_freeze", "start_s": 1.0}], 6.0, failsafe=False, traj=traj)).run()
    d = res.data
    i0, i1 = np.searchsorted(d["t_s"], [1.0, 5.99])
    assert abs(d["est_z_m"][i1] - d["est_z_m"][i0]) < 1.0
    assert d["z_m"][i1] > 3.0 + 1.0


def test_imu_saturation_clips_the_gyro():
    traj = {"preset": "step", "start_m": [0.0, 0.0, 2.0], "end_m": [2.0, 0.0, 2.0], "step_time_s": 1.5,
            "transition_s": 0.0, "duration_s": 3.0}
    sim = QuadSim(hover([{"kind": "imu_saturation", "start_s": 1.0, "gyro_range_rad_s": 0.3}], 3.0,
                        failsafe=False, traj=traj))
    seen = []
    orig = sim.estimator.update_imu
    sim.estimator.update_imu = lambda t, a, g: (seen.append(max(abs(x) for x in g)), orig(t, a, g))[1]
    sim.engine = "python"      # the per-object loop: every IMU sample passes through update_imu
    sim.run()
    assert max(seen) == pytest.approx(0.3) and max(seen[:200]) < 0.3


# ------------------------------------------------------------------ engines agree
def test_compiled_and_reference_runners_agree_with_faults():
    faults = [{"kind": "motor_loss", "start_s": 0.3015, "rotor": 1, "thrust_factor": 0.8, "torque_factor": 0.9},
              {"kind": "esc_desync", "start_s": 0.5, "duration_s": 0.6, "rotor": 2, "period_s": 0.2,
               "off_fraction": 0.25, "random_phase": True},
              {"kind": "gust", "start_s": 0.4, "duration_s": 0.8, "speed_m_s": 4.0, "rise_s": 0.2},
              {"kind": "imu_bias_step", "start_s": 0.6005, "duration_s": 0.5, "accel_bias_m_s2": [0.2, 0.0, 0.0],
               "gyro_bias_rad_s": [0.0, 0.01, 0.0]},
              {"kind": "gps_jump", "start_s": 0.2, "offset_enu_m": [1.0, 0.0, 0.0]},
              {"kind": "baro_freeze", "start_s": 0.7},
              {"kind": "battery_resistance", "start_s": 0.9, "resistance_factor": 4.0},
              {"kind": "link_loss", "start_s": 1.0}]
    out = {}
    for eng in ("numba", "python"):
        out[eng] = QuadSim(hover(faults, 1.6, z=1.5), engine=eng).run()
    a, b = out["numba"], out["python"]
    for col in a.data:
        assert np.allclose(a.data[col], b.data[col], rtol=1e-9, atol=1e-9), col
    assert a.metrics["faults"]["timeline"] == b.metrics["faults"]["timeline"]
    assert any(e["fault"] == "failsafe.link" for e in a.metrics["faults"]["timeline"])


# ------------------------------------------------------------------ the ROS graph agrees
@pytest.fixture(scope="module")
def graph_fault_run(tmp_path_factory):
    from flightwind_ros.graph.runner import run_graph
    from flightwind_ros.graph.scenario import load_graph_scenario

    plan = load_graph_scenario("graph_quad_faults.yaml")
    res = run_graph(plan, tmp_path_factory.mktemp("quad_faults"), lockstep=True, echo_logs=False)
    assert res.ok, res.reason
    return plan, res


@pytest.mark.slow
def test_lockstep_graph_matches_batch_runner_with_faults(graph_fault_run):
    """Gust, IMU bias, GPS jump, motor loss -> failsafe landing, link loss: `flightwind run --lockstep` and
    `flightwind sim` fly the same path and write the same fault timeline."""
    from flightwind_ros.bag.reader import messages_by_topic
    from flightwind_ros.nodes.fault_hooks import read_fault_events
    from flightwind_ros.quad.scenario import scenario_from_dict

    plan, res = graph_fault_run
    quad = plan.systems["quad"]
    batch = QuadSim(scenario_from_dict(quad["document"], quad["scenario_file"])).run()
    msgs = messages_by_topic(res.bag, ["/quad/odometry", "/faults/events"])
    stamp = lambda m: round(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, 9)   # noqa: E731
    odo = {stamp(m): m.pose.pose.position for _, m in msgs["/quad/odometry"]}
    tb = np.round(batch.data["t_s"], 9)
    common = [i for i, t in enumerate(tb) if t in odo]
    assert len(common) > 100
    dx = np.array([max(abs(odo[tb[i]].x - batch.data["x_m"][i]), abs(odo[tb[i]].y - batch.data["y_m"][i]),
                       abs(odo[tb[i]].z - batch.data["z_m"][i])) for i in common])
    # the same floats: the batch runner reads what the messages carry (battery voltage as float32, GPS through
    # WGS84, velocity through the body-frame twist), so nothing differs to round-off
    assert dx.max() <= 1e-12, dx.max()
    graph_events = sorted((round(e.t_s, 6), e.fault, e.stage) for _, m in msgs["/faults/events"]
                          for e in read_fault_events(m) if e.source in ("quad_plant", "quad_controller"))
    batch_events = sorted((round(e["t_s"], 6), e["fault"], e["stage"]) for e in batch.metrics["faults"]["timeline"])
    assert graph_events == batch_events


def test_gust_beyond_the_tilt_limited_drag_balance_blows_the_vehicle_away():
    """Below the capability (m g tan(max tilt) = body + rotor drag) the vehicle holds station leaning at the
    drag-balance angle; above it, it leans at the limit and is carried downwind."""
    from flightwind_ros.quad.fault_protection import wind_capability_m_s

    sim = QuadSim(hover([], 10.0, estimator=False))
    veh, vmax = sim.vehicle, wind_capability_m_s(sim.vehicle, sim.ctrl_params)
    runs = {}
    for k in (0.8, 1.3):
        g = [{"kind": "gust", "start_s": 1.0, "speed_m_s": k * vmax, "rise_s": 1.0}]
        runs[k] = QuadSim(hover(g, 10.0, failsafe=False, estimator=False)).run().data
    d = runs[0.8]
    v = 0.8 * vmax
    drag = 0.5 * veh.air_density_kg_m3 * veh.params["drag.cda_m2"][0] * v * v + \
        veh.params["rotors.drag_coefficient_n_s_m_rad"] * np.sum(veh.omega_from_thrust(veh.hover_rotor_thrusts_n())) * v
    lean = math.degrees(math.atan(drag / (veh.total_mass_kg * veh.gravity_m_s2)))
    assert tilt_deg(d)[-1] == pytest.approx(lean, abs=3.0) and abs(d["x_m"][-1]) < 1.5
    d = runs[1.3]
    assert tilt_deg(d)[-1] == pytest.approx(sim.ctrl_params["position.max_tilt_deg"], abs=0.5)
    assert d["x_m"][-1] > 20.0 and d["vx_m_s"][-1] > 2.0


def test_battery_resistance_sag_is_the_ohmic_drop_of_the_extra_resistance():
    """Terminal voltage v = OCV − k R_b I: after the factor k the sag grows by k R_b I₁ − R_b I₀ (SoC barely
    moves in 1 s of hover)."""
    k = 3.0
    res = QuadSim(hover([{"kind": "battery_resistance", "start_s": 1.0, "resistance_factor": k}], 2.5,
                        estimator=False)).run()
    d = res.data
    i0, i1 = np.searchsorted(d["t_s"], [0.99, 2.0])
    rb = QuadSim(hover([], 2.5)).vehicle.params["battery.resistance_ohm"]
    expect = k * rb * d["battery_a"][i1] - rb * d["battery_a"][i0]
    assert d["battery_v"][i0] - d["battery_v"][i1] == pytest.approx(expect, rel=0.05)
    assert res.metrics["faults"]["protection"] == []       # no battery failsafe row: no cell failed
