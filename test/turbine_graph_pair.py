"""Run one core turbine scenario twice: as a lockstep ROS graph (the five turbine nodes) and through the
batch runner, for the tests that show both give the same numbers."""
import yaml

from flightwind_ros.core.paths import config_path

TURBINE_NODES = ("bag_recorder", "wind_field", "turbine_plant", "turbine_controller", "grid_interface")


def graph_and_batch(tmp_path, scenario: str, overrides: dict, duration_s: float, topics, name: str = "pair",
                    extra_nodes=()):
    """Returns (graph result, batch series, {topic: [(t_ns, msg)]}) for ``config/scenarios/<scenario>``
    with ``overrides`` deep-merged into it; asserts the graph run ended ok."""
    from flightwind_ros.bag.reader import messages_by_topic
    from flightwind_ros.core.params import read_yaml
    from flightwind_ros.graph.runner import run_graph
    from flightwind_ros.graph.scenario import deep_merge, load_graph_scenario
    from flightwind_ros.turbine.scenario import load_scenario
    from flightwind_ros.turbine.sim import run_scenario

    src = config_path("scenarios", scenario)
    g = tmp_path / f"{name}_graph.yaml"
    nodes = {k: {} for k in TURBINE_NODES + tuple(extra_nodes)}
    g.write_text(yaml.safe_dump({"graph": {"name": name}, "turbine": {"scenario": str(src), "overrides": overrides},
                                 "nodes": nodes}))
    res = run_graph(load_graph_scenario(g, duration_s), tmp_path / f"{name}_run", lockstep=True, echo_logs=False)
    assert res.ok, res.reason
    doc = deep_merge(read_yaml(src), overrides)
    doc["scenario"]["turbine_file"] = str(config_path("turbines", "nrel5mw", "turbine.yaml"))
    s = tmp_path / f"{name}_batch.yaml"
    s.write_text(yaml.safe_dump(doc))
    batch = run_scenario(load_scenario(s), duration_s)["_series"]
    return res, batch, messages_by_topic(res.bag, list(topics))
