"""The turbine graph in lockstep: produces power and reproduces the core batch runner exactly."""
import numpy as np

from flightwind_ros.bag.reader import messages_by_topic, topic_summary
from flightwind_ros.core.paths import config_path
from flightwind_ros.graph.runner import run_graph
from flightwind_ros.graph.scenario import load_graph_scenario

DURATION = 3.0   # the LVRT scenario's dip starts at 2 s


def test_turbine_graph_produces_power_like_batch(tmp_path):
    from flightwind_ros.turbine.scenario import load_scenario
    from flightwind_ros.turbine.sim import run_scenario

    res = run_graph(load_graph_scenario("graph_turbine.yaml", DURATION), tmp_path / "run", lockstep=True,
                    echo_logs=False)
    assert res.ok, res.reason
    counts = {t: v["count"] for t, v in topic_summary(res.bag).items()}
    for topic in ("/turbine/shaft", "/turbine/blade_pitch", "/turbine/pitch_command", "/turbine/generator_command",
                  "/grid/measurements", "/turbine/wind", "/turbine/rotor_loads", "/turbine/tower_loads"):
        assert counts[topic] == round(100 * DURATION) + 1, topic
    m = messages_by_topic(res.bag, ["/turbine/shaft", "/grid/measurements"])
    grid = [dict(zip(x.name, x.position)) for _, x in m["/grid/measurements"]]
    p = np.array([g["p_grid_w"] for g in grid])
    v = np.array([g["v_rms_pu"] for g in grid])
    # 13 m/s is above rated: 5 MW electrical before the dip (NREL 5-MW rating), the voltage dips after 2 s
    assert abs(p[50:190].mean() - 5.0e6) < 0.05e6
    assert v[:190].min() > 0.95 and v[210:].min() < 0.5
    # the trip flag the LVRT judgement needs: the NREL 5-MW DFIG rides through the 20 % dip
    assert all("tripped" in g for g in grid) and max(g["tripped"] for g in grid) == 0.0
    batch = run_scenario(load_scenario(config_path("scenarios", "turbine_lvrt.yaml")), DURATION)["_series"]
    w = np.array([x.velocity[0] for _, x in m["/turbine/shaft"]])
    n = len(batch["rotor_speed_rad_s"])
    assert len(w) == n
    # same objects, same step order, held inputs: the graph reproduces the batch runner to round-off
    assert np.abs(w - batch["rotor_speed_rad_s"]).max() < 1e-9
    assert np.abs(p - batch["p_grid_w"][:n]).max() < 1e-3


def test_realtime_turbine_graph_records_every_message(tmp_path):
    """Real time, one process per node: the controller and grid interface act only once the recorder hears
    them, the plant waits for the first command, so every message published is in the bag."""
    res = run_graph(load_graph_scenario("graph_turbine.yaml", 2.0), tmp_path / "run", echo_logs=False)
    assert res.ok, res.reason
    summary = topic_summary(res.bag)
    ns = {"turbine_plant": "/turbine/", "turbine_controller": "/turbine/", "grid_interface": "/grid/",
          "wind_field": "", "bag_recorder": ""}
    published = {}
    for node, st in res.stats.items():
        for t, n in st["published"].items():
            topic = t if t.startswith("/") else ns[node] + t
            published[topic] = published.get(topic, 0) + n     # /turbine/status: plant + controller
    assert published["/turbine/generator_command"] > 150 and published["/grid/measurements"] > 150
    for topic, n in published.items():
        assert summary[topic]["count"] == n, topic
    m = messages_by_topic(res.bag, ["/grid/measurements"])
    p = np.array([dict(zip(x.name, x.position))["p_grid_w"] for _, x in m["/grid/measurements"]])
    assert abs(np.median(p) - 5.0e6) < 0.05e6      # 13 m/s, before the 2 s dip: rated
