"""The quadrotor graph in lockstep (real nodes, one process, DDS intra-process).

Checks: the lockstep run reproduces the core batch runner (`flightwind sim quad`) on the
same scenario; two runs with the same seed give identical message data; stamps show the
causal order inside each instant; the bag has the expected topics and counts (every
message each node published is in the bag) and reads back with rosbags.
"""
import json

import numpy as np
import pytest

from flightwind_ros.bag.reader import messages_by_topic, read_raw, read_run_info, time_span, topic_summary
from flightwind_ros.graph.runner import run_graph
from flightwind_ros.graph.scenario import load_graph_scenario

DURATION = 3.0


@pytest.fixture(scope="module")
def quad_run(tmp_path_factory):
    plan = load_graph_scenario("graph_quad.yaml", DURATION)
    res = run_graph(plan, tmp_path_factory.mktemp("quad_a"), lockstep=True, echo_logs=False)
    assert res.ok, res.reason
    return plan, res


def _stamp(m):
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


def test_lockstep_matches_batch_runner(quad_run):
    from flightwind_ros.quad.scenario import scenario_from_dict
    from flightwind_ros.quad.sim import QuadSim

    plan, res = quad_run
    quad = plan.systems["quad"]
    batch = QuadSim(scenario_from_dict(quad["document"], quad["scenario_file"])).run(DURATION).data
    msgs = messages_by_topic(res.bag, ["/quad/odometry", "/quad/motor_command"])
    tb = np.round(batch["t_s"], 9)
    xb = np.column_stack([batch["x_m"], batch["y_m"], batch["z_m"]])
    ub = np.column_stack([batch[f"u{i}"] for i in range(1, 5)])
    odo = {round(_stamp(m), 9): m.pose.pose.position for _, m in msgs["/quad/odometry"]}
    cmd = {round(_stamp(m), 9): list(m.effort) for _, m in msgs["/quad/motor_command"]}
    common = [i for i, t in enumerate(tb) if t in odo]
    assert len(common) >= DURATION * 20
    dx = max(max(abs(odo[tb[i]].x - xb[i, 0]), abs(odo[tb[i]].y - xb[i, 1]), abs(odo[tb[i]].z - xb[i, 2]))
             for i in common)
    du = max(np.abs(np.array(cmd[tb[i]]) - ub[i]).max() for i in range(len(tb)) if tb[i] in cmd)
    # same models, same order of operations, and the batch runner reads what the messages carry (battery
    # voltage as float32, GPS through WGS84, velocity through the body-frame twist): the same floats
    ref = np.column_stack([batch["ref_x_m"], batch["ref_y_m"], batch["ref_z_m"]])
    tracking = np.abs(xb - ref).max()
    print(f"graph vs batch: max |du| = {du:.3g}, max |dx| = {dx:.3g} m, tracking error max {tracking:.3g} m")
    assert du <= 1e-12 and dx <= 1e-12
    # and the vehicle does track the figure-8 (the batch runner's own tracking bound)
    assert tracking < 0.5


def test_repeatable_and_ordered(quad_run, tmp_path):
    plan, res = quad_run
    again = run_graph(load_graph_scenario("graph_quad.yaml", DURATION), tmp_path / "b", lockstep=True,
                      echo_logs=False)
    assert again.ok, again.reason
    skip = {"/flightwind/run_info"}  # holds the wall start time and the run folder

    def data(bag):
        out = {}
        for topic, _, raw in read_raw(bag):
            if topic not in skip:
                out.setdefault(topic, []).append(raw)
        return out
    a, b = data(res.bag), data(again.bag)
    assert sorted(a) == sorted(b)
    for topic in a:
        assert a[topic] == b[topic], f"{topic} differs between two runs with the same seed"
    # causal order inside an instant: a command is stamped with the instant of the estimate it used,
    # which is stamped with its IMU sample; the plant applies it over the next tick
    m = messages_by_topic(res.bag, ["/quad/imu", "/quad/estimate", "/quad/motor_command"])
    imu = [_stamp(x) for _, x in m["/quad/imu"]]
    est = [_stamp(x) for _, x in m["/quad/estimate"]]
    cmd = [_stamp(x) for _, x in m["/quad/motor_command"]]
    assert est[0] == 0.0 and est[1:] == imu[: len(est) - 1]
    assert cmd == est[: len(cmd)]
    for series in (imu, est, cmd):
        assert all(b > a for a, b in zip(series, series[1:]))


def test_bag_topics_counts_and_run_info(quad_run):
    plan, res = quad_run
    summary = topic_summary(res.bag)
    expected = {"/quad/imu", "/quad/estimate", "/quad/motor_command", "/quad/odometry", "/quad/reference",
                "/quad/battery", "/quad/gps", "/quad/baro", "/quad/mag", "/quad/path", "/quad/wind",
                "/quad/rotor_state", "/flightwind/run_info"}
    assert expected <= set(summary)
    # rates: 250 Hz IMU/estimate/command, 125 Hz odometry/reference over DURATION s
    assert summary["/quad/imu"]["count"] == round(250 * DURATION)
    assert summary["/quad/reference"]["count"] == round(125 * DURATION) + 1
    # nothing lost: each node's published count equals what the bag holds
    pub = {}
    for name, st in res.stats.items():
        ns = "/quad/" if name.startswith(("quad_", "trajectory")) else ""
        for t, n in st.get("published", {}).items():
            topic = t if t.startswith("/") else ns + t
            pub[topic] = pub.get(topic, 0) + n
    for topic, n in pub.items():
        if n:
            assert summary[topic]["count"] == n, topic
    info = read_run_info(res.bag)
    assert info["lockstep"] is True and info["nodes"]["quad_plant"]["params"]["seed"] == plan.seed
    assert summary["/quad/path"]["qos"][0].durability.name == "TRANSIENT_LOCAL"
    assert json.loads(json.dumps(info))["systems"]["quad"]["scenario_file"].endswith("quad_figure8.yaml")


def test_one_time_base_metadata_matches_the_run(quad_run):
    """Every message, run_info included, is logged at simulated time: the metadata says the bag starts at
    t = 0 and lasts the run (it once said 57 years: run_info was logged at wall-clock time)."""
    _, res = quad_run
    start_ns, duration_ns = time_span(res.bag)
    assert start_ns == 0
    assert duration_ns == pytest.approx(DURATION * 1e9, abs=5e6)   # last instant within one 4 ms tick
    log_times = {t for _, t, _ in read_raw(res.bag, ["/flightwind/run_info", "/quad/path"])}
    assert log_times == {0}
