"""What a node costs to start (issue 14: nine processes start together on 2 cores, so every CPU second one of
them spends before "started" delays the whole graph by about half a second).

No node builds with python-control, matplotlib, scipy.signal, the plots/report modules or the quadrotor batch
simulator loaded (each cost a node 0.3-1 CPU s at start-up); the pure replacements agree with the libraries
they replace; the bandwidth rule the quad_controller node no longer checks is checked by the scenario
resolution, with the same message, and still by the node when it is started without the runner.
"""
import json
import subprocess
import sys
import textwrap

import pytest
from scipy.optimize import minimize_scalar

from flightwind_ros.core.params import ConfigError
from flightwind_ros.graph.scenario import load_graph_scenario

#: packages no node may import while it builds and warms up (the runner or the CLI uses them)
HEAVY = ("control", "matplotlib", "scipy.signal", "flightwind_ros.analysis.plots", "flightwind_ros.analysis.report",
         "flightwind_ros.quad.sim")

_BUILD_NODES = textwrap.dedent("""
    import json, sys
    import rclpy
    from flightwind_ros.graph.scenario import node_class

    heavy = tuple(sys.argv[2].split(","))
    rclpy.init()
    found = {}
    for name, exe, files in json.loads(sys.argv[1]):
        before = set(sys.modules)
        args = ["--ros-args", "-r", f"__node:={name}"] + [a for f in files for a in ("--params-file", f)]
        node = node_class(exe)(cli_args=args, autostart=False)      # set-up and warm-up, no timers
        found[name] = sorted(m for m in set(sys.modules) - before
                             if any(m == h or m.startswith(h + ".") for h in heavy))
        node.destroy_node()
    rclpy.shutdown()
    print(json.dumps(found))
""")


def test_nodes_build_without_heavy_imports(tmp_path):
    """Every node of the default graph, built and warmed up in one process, in the order the graph lists
    them: none of them pulls in a HEAVY package (an import a node shares with an earlier one is charged to
    the first, so none may appear at all)."""
    plan = load_graph_scenario("default.yaml", 2.0)
    files = plan.write_param_files(tmp_path)
    nodes = [(n.name, n.executable, files[n.name]) for n in plan.nodes if n.executable != "bag_recorder"]
    assert len(nodes) == 8
    out = subprocess.run([sys.executable, "-c", _BUILD_NODES, json.dumps(nodes), ",".join(HEAVY)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    found = json.loads(out.stdout.strip().splitlines()[-1])
    assert set(found) == {n[0] for n in nodes}
    assert not any(found.values()), found


def test_gauss_markov_peak_equals_scipy_bounded_minimisation():
    """The IMU's Allan-variance peak (pure-Python bisection of the stationarity condition) against
    scipy.optimize.minimize_scalar on the shape itself, which the module used at import before."""
    from flightwind_ros.quad.imu import GM_AVAR_PEAK, GM_AVAR_PEAK_X, gauss_markov_avar_shape

    ref = minimize_scalar(lambda x: -gauss_markov_avar_shape(x), bounds=(0.1, 20.0), method="bounded",
                          options={"xatol": 1e-10})
    assert GM_AVAR_PEAK_X == pytest.approx(ref.x, rel=1e-7)
    assert GM_AVAR_PEAK == pytest.approx(-ref.fun, rel=1e-12)
    assert GM_AVAR_PEAK_X == pytest.approx(1.89, abs=0.01)     # IEEE Std 952: the peak at tau = 1.89 T_c


def test_graph_resolution_checks_the_bandwidth_rule_once(tmp_path):
    """`flightwind run` resolution checks the cascade's bandwidth rule (the node is told so); a broken rule
    fails there, naming the node's parameter, with check_bandwidth_rule's own message."""
    from flightwind_ros.core.params import subtree
    from flightwind_ros.quad.controller import check_bandwidth_rule
    from flightwind_ros.quad.vehicle import Vehicle

    plan = load_graph_scenario("default.yaml", 2.0)
    assert plan.node("quad_controller").params["check_bandwidth"] is False
    bad = tmp_path / "slow_attitude.yaml"
    bad.write_text("graph: {name: slow, duration_s: 2.0}\nquad: {scenario: quad_figure8.yaml}\n"
                   "nodes:\n  quad_controller:\n    params: {controller: {attitude: "
                   "{kp: [4.0, 4.0, 4.0], kd: [3.0, 3.0, 3.0], ki: [0.5, 0.5, 0.5]}}}\n")
    with pytest.raises(ConfigError) as exc:
        load_graph_scenario(bad)
    err = exc.value
    assert err.key == "controller.attitude.kp" and err.source == f"{bad} (node quad_controller)"
    p = dict(plan.node("quad_controller").params)
    p.update({"controller.attitude.kp": [4.0, 4.0, 4.0], "controller.attitude.kd": [3.0, 3.0, 3.0],
              "controller.attitude.ki": [0.5, 0.5, 0.5]})
    with pytest.raises(ConfigError) as direct:
        check_bandwidth_rule(subtree(p, "controller"), Vehicle.from_flat(subtree(p, "vehicle")))
    assert err.allowed == direct.value.allowed and "bandwidth rule broken" in err.allowed


def test_node_started_without_the_runner_still_checks_the_bandwidth_rule(tmp_path):
    """The node's own default (check_bandwidth true): started by hand with a parameter file whose gains break
    the rule, it exits 2 with the rule's message."""
    from flightwind_ros.core.params import write_ros_params

    plan = load_graph_scenario("default.yaml", 2.0)
    p = dict(plan.node("quad_controller").params)
    p.update({"check_bandwidth": True, "controller.attitude.kp": [4.0, 4.0, 4.0],
              "controller.attitude.kd": [3.0, 3.0, 3.0], "controller.attitude.ki": [0.5, 0.5, 0.5]})
    f = tmp_path / "quad_controller.yaml"
    write_ros_params(f, p, node="/**")
    proc = subprocess.run([sys.executable, "-m", "flightwind_ros.nodes.quad_controller", "--ros-args",
                           "--params-file", str(f)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "bandwidth rule broken: inner (roll/pitch) loop bandwidth" in proc.stderr
