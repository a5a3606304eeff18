"""Turbine nodes: every core parameter declared individually, bad files stopped clearly, batch start state.

The turbine nodes get the parameters of the core schemas they use (``rotor.*``, the turbine file's
``drivetrain.*``/``tower.*``/``pitch_actuator.*``/``controller.*``, the electrical ``dfig.*``/``grid.*``/
``lvrt.*``..., the scenario's wind as ``turbine.wind.*``) one ROS parameter each, written by the graph
resolver; from them they build the batch runner's objects at its operating point.
"""
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import yaml
from turbine_graph_pair import graph_and_batch

from flightwind_ros.core.params import write_ros_params
from flightwind_ros.core.paths import config_path

# (node, parameter, bad value, text of the allowed range the message must name)
BAD = [
    ("turbine_plant", "rotor.rho_kg_m3", 5.0, "in (0.0, 2.0]"),
    ("turbine_plant", "drivetrain.gearbox_efficiency", 1.5, "in [0.5, 1.0]"),
    ("turbine_controller", "controller.pitch.max_rate_deg_s", -8.0, "in (0.0, inf]"),
    ("grid_interface", "lvrt.response_time_s", 2.0, "in [0.005, 1.0]"),
    ("grid_interface", "model", "superconducting", "one of 'ideal', 'averaged'"),
    ("wind_field", "turbine.wind.turbulence_intensity", 1.5, "in [-1.0, 0.99]"),
]


def _run_node(name, files):
    args = [sys.executable, "-m", f"flightwind_ros.nodes.{name}", "--ros-args"]
    for f in files:
        args += ["--params-file", str(f)]
    return subprocess.run(args, capture_output=True, text=True, timeout=120, env=dict(os.environ))


@pytest.mark.parametrize("name,key,value,allowed", BAD, ids=[f"{b[0]}:{b[1]}" for b in BAD])
def test_bad_core_parameter_stops_node_naming_parameter_value_and_range(name, key, value, allowed, tmp_path):
    f = tmp_path / "bad.yaml"
    write_ros_params(f, {key: value})
    proc = _run_node(name, [f])
    err = proc.stderr
    assert proc.returncode == 2, err[-2000:]
    assert "Traceback" not in err
    assert f"{name}: configuration error: {f}: parameter '{key}' = {value!r}: expected" in err, err[-1000:]
    assert allowed in err, err[-1000:]


def test_cross_field_check_of_the_rotor_schema_stops_the_plant(tmp_path):
    f = tmp_path / "bad.yaml"
    write_ros_params(f, {"rotor.tip_radius_m": 1.0})   # inside the 1.5 m hub
    proc = _run_node("turbine_plant", [f])
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "parameter 'rotor.tip_radius_m' = 1.0: must exceed hub_radius_m = 1.5" in proc.stderr
    assert "Traceback" not in proc.stderr


def _plan(duration=2.0):
    from flightwind_ros.graph.scenario import load_graph_scenario

    return load_graph_scenario("graph_turbine.yaml", duration)


@pytest.fixture(scope="module")
def plan_files(tmp_path_factory):
    plan = _plan()
    files = plan.write_param_files(tmp_path_factory.mktemp("params"))
    return plan, files


@pytest.fixture
def ros():
    import rclpy

    rclpy.init(args=[])
    yield rclpy
    rclpy.shutdown()


def _node(cls, files):
    args = ["--ros-args"]
    for f in files:
        args += ["--params-file", str(f)]
    return cls(cli_args=args, autostart=False)


def test_resolved_parameter_files_hold_individual_core_parameters(plan_files):
    from flightwind_ros.turbine.bem import ROTOR_SCHEMA
    from flightwind_ros.turbine.grid_interface import GRID_INTERFACE_SCHEMA

    plan, files = plan_files
    plant = plan.node("turbine_plant").params
    assert not any("scenario_yaml" in k for k in plant)
    assert {f"rotor.{p.name}" for p in ROTOR_SCHEMA.params} <= set(plant)
    assert plant["drivetrain.shaft_stiffness_nm_per_rad"] == 867637000.0     # NREL 5-MW, J09 Table 5-1
    assert os.path.isabs(plant["rotor.blade_file"]) and all(os.path.isabs(f) for f in plant["rotor.airfoil_files"])
    grid = plan.node("grid_interface").params
    assert {p.name for p in GRID_INTERFACE_SCHEMA.params} <= set(grid)
    # the scenario's dip became the electrical model's dip, as in the batch runner
    assert grid["grid.dip.enabled"] and grid["grid.dip.start_s"] == 2.0 and grid["grid.dip.residual_pu"] == 0.2
    with open(files["grid_interface"][-1]) as fh:
        doc = yaml.safe_load(fh)["/**"]["ros__parameters"]
    assert doc["lvrt"]["curve_time_s"] == [0.0, 0.625, 3.0] and doc["dfig"]["lm_pu"] == 2.9


def test_nodes_declare_descriptors_and_start_at_the_batch_operating_point(plan_files, ros):
    from flightwind_ros.nodes.grid_interface import GridInterfaceNode
    from flightwind_ros.nodes.turbine_controller import TurbineControllerNode
    from flightwind_ros.nodes.turbine_plant import TurbinePlantNode
    from flightwind_ros.turbine.scenario import load_scenario
    from flightwind_ros.turbine.sim import load_rotor, steady_operating_point
    from flightwind_ros.turbine.turbine_params import load_turbine_params

    plan, files = plan_files
    plant = _node(TurbinePlantNode, files["turbine_plant"])
    ctrl = _node(TurbineControllerNode, files["turbine_controller"])
    grid = _node(GridInterfaceNode, files["grid_interface"])
    try:
        d = plant.describe_parameter("rotor.rho_kg_m3")
        assert d.read_only and "air density" in d.description and "kg/m^3" in d.description
        assert d.floating_point_range[0].from_value == 0.0 and d.floating_point_range[0].to_value == 2.0
        d = ctrl.describe_parameter("controller.pitch.kp_s")
        assert "PC_KP" in d.description
        d = grid.describe_parameter("lvrt.law")
        assert "grid_code" in d.additional_constraints
        # the batch runner's steady operating point of the scenario (13 m/s: region 3)
        sc = load_scenario(config_path("scenarios", "turbine_lvrt.yaml"))
        params = load_turbine_params(sc.turbine_file)
        op = steady_operating_point(load_rotor(params)[1], params, 13.0)
        st = plant.sim.drivetrain.state
        assert st.omega_rotor_rad_s == op.omega_rotor_rad_s
        assert plant.sim.actuator.mean_pitch_rad == pytest.approx(op.pitch_rad, abs=1e-15)
        assert op.region == 3.0 and math.degrees(op.pitch_rad) > 1.0
        assert ctrl.ctrl.output.torque_command_nm == op.gen_torque_nm
        assert grid.w_g == st.omega_gen_rad_s
        assert grid.params["initial.gen_torque_nm"] == op.gen_torque_nm
        # the electrical steady state at the rated point: 5 MW to the grid (NREL 5-MW rating)
        assert grid.gen.last["p_grid_w"] == pytest.approx(5.0e6, rel=0.01)
    finally:
        for n in (plant, ctrl, grid):
            n.destroy_node()


def test_grid_interface_takes_the_shipped_electrical_file_directly(ros):
    from flightwind_ros.nodes.grid_interface import GridInterfaceNode

    node = _node(GridInterfaceNode, [config_path("turbines", "nrel5mw", "dfig.yaml")])
    try:
        assert node.params["lvrt.curve_voltage_pu"] == [0.2, 0.2, 0.9]
        assert node.get_parameter("dfig.pole_pairs").value == 3
        assert node.gen.grid.p.f_hz == 50.0
    finally:
        node.destroy_node()


def test_run_info_gives_the_analysis_rotor_radius_and_the_grid_code():
    from flightwind_ros.analysis.grid_analysis import grid_code
    from flightwind_ros.analysis.signals import find_key

    info = _plan().run_info()
    # swept radius R = R_tip cos(precone) = 63 cos 2.5° (the BEM model's and the batch runner's CP)
    assert find_key(info, ("rotor_radius_m",)) == pytest.approx(63.0 * math.cos(math.radians(2.5)), rel=1e-12)
    assert find_key(info, ("rho_kg_m3",)) == 1.225
    assert find_key(info, ("rated_rotor_speed_rpm",)) == pytest.approx(12.1, abs=0.01)
    code = grid_code(info)
    assert code["name"] == "the run's LVRT curve (run_info)"
    assert code["curve"] == ((0.0, 0.2), (0.625, 0.2), (3.0, 0.9)) and code["response_limit_s"] == 0.06


def test_turbulent_unsteady_mppt_graph_reproduces_batch(tmp_path):
    """Kaimal wind, unsteady aerodynamics, MPPT torque table, ideal generator: lockstep == batch runner."""
    duration = 2.0
    over = {"scenario": {"record_every": 1, "aero_model": "unsteady", "torque_mode": "mppt_table"}}
    res, batch, m = graph_and_batch(tmp_path, "turbine_turbulent.yaml", over, duration,
                                    ["/turbine/shaft", "/turbine/wind", "/grid/measurements"], "turbulent")
    v = np.array([x.vector.x for _, x in m["/turbine/wind"]])
    w = np.array([x.velocity[0] for _, x in m["/turbine/shaft"]])
    p = np.array([dict(zip(x.name, x.position))["p_grid_w"] for _, x in m["/grid/measurements"]])
    n = len(batch["t_s"])
    assert len(v) == len(w) == len(p) == n
    assert np.std(v) > 0.3                      # turbulent: 15 m/s, class B
    assert np.abs(v - batch["wind_m_s"]).max() == 0.0
    assert np.abs(w - batch["rotor_speed_rad_s"]).max() < 1e-12
    assert np.abs(p - batch["power_elec_w"]).max() < 1e-6
