"""The station's pure state and the nodes' live parameters (no browser).

Independent facts: the rest-to-rest quintic's boundary conditions and its known midpoint/peak velocity
(x(T/2) = (p0 + p1)/2, v_max = 15/8 (p1 - p0)/T; Flash & Hogan 1985); the 1-cosine gust's peak A at
T/2 and zero slope at both ends; the schema's own ConfigError text for a rejected value.
"""
from __future__ import annotations

import contextlib

import pytest

from flightwind_ros.core.params import ConfigError
from flightwind_ros.station.commands import CONTROLS_BY_KEY, CommandValidator, parse_value
from flightwind_ros.station.series import DecimatedSeries, SeriesStore
from flightwind_ros.station.state import StationState, TopicRates


def test_series_is_bounded_and_decimated_on_simulated_time():
    s = DecimatedSeries(window_s=10.0, max_points=100)   # one point per 0.1 s of simulated time
    for k in range(100_000):                              # 100 s at 1 kHz
        s.add(k * 1e-3, float(k))
    assert len(s.t) == 100
    assert s.offered == 100_000 and 990 <= s.kept <= 1000
    gaps = [b - a for a, b in zip(list(s.t), list(s.t)[1:])]
    assert min(gaps) == pytest.approx(0.1, abs=1.5e-3)
    assert 99.8 < s.t[-1] <= 99.999


def test_series_restarts_when_time_goes_back():
    s = SeriesStore(10.0, 50)
    for k in range(100):
        s.add("x", k * 0.2, 1.0)
    s.add("x", 0.0, 2.0)
    assert s.points("x") == [[0.0, 2.0]]


def test_topic_rates_measure_a_known_rate():
    r = TopicRates(window_s=2.0, buckets=8)
    t = 100.0
    for k in range(3000):        # 3 s at 1 kHz
        r.count("/a", t + k * 1e-3)
    assert r.rate_hz("/a", t + 3.0) == pytest.approx(1000.0, rel=0.01)
    assert r.rate_hz("/a", t + 10.0) == 0.0


def test_state_tracking_error_and_path():
    st = StationState(window_s=10.0, max_points=100, path_points=50)
    st.on_signals(0.0, {"quad.ref_x_m": 1.0, "quad.ref_y_m": 2.0, "quad.ref_z_m": 2.0})
    st.on_signals(0.5, {"quad.ref_x_m": 9.0, "quad.ref_y_m": 9.0, "quad.ref_z_m": 9.0})   # a later one: not paired
    st.on_signals(0.0, {"quad.x_m": 1.0, "quad.y_m": 0.0, "quad.z_m": 2.0, "quad.qw": 1.0, "quad.qx": 0.0,
                        "quad.qy": 0.0, "quad.qz": 0.0})
    assert st.latest["quad.error_m"] == pytest.approx(2.0)
    assert list(st.path) == [(1.0, 0.0, 2.0)]
    assert st.plot_data(["quad.x_m|quad.y_m"])["quad.x_m|quad.y_m"] == [[1.0, 0.0]]


@pytest.fixture(scope="module")
def validator():
    from flightwind_ros.station.app import node_schemas

    return CommandValidator(node_schemas())


def test_rejected_value_carries_the_schema_message(validator):
    c = CONTROLS_BY_KEY["q_position"]
    param = validator.param_of(c)
    with pytest.raises(ConfigError) as page:
        validator.validate("q_position", "-4, 4, 1000")
    with pytest.raises(ConfigError) as schema:
        param.validate([-4.0, 4.0, 1000.0])
    assert str(page.value) == str(schema.value)
    assert "expected list of 3 float, in [0.0, inf]" in str(page.value)
    with pytest.raises(ConfigError, match="expected list of 3 float"):
        validator.validate("q_position", "4, 4")
    assert validator.validate("q_position", "4, 4, 1000")[1] == [4.0, 4.0, 1000.0]


def test_target_geofence_and_gust_limits(validator):
    assert validator.validate("target", "1.5, -1, 2")[1] == [1.5, -1.0, 2.0]
    with pytest.raises(ConfigError, match="geofence"):
        validator.validate("target", "0, 0, 0.1")
    with pytest.raises(ConfigError, match="geofence"):
        validator.validate("target", "31, 0, 2")
    with pytest.raises(ConfigError, match=r"in \[-20.0, 20.0\]"):
        validator.validate("gust", "25")
    with pytest.raises(ConfigError):
        parse_value("abc", validator.param_of(CONTROLS_BY_KEY["gust"]))


def test_rest_to_rest_quintic():
    from flightwind_ros.nodes.trajectory import eval_quintic, rest_to_rest_quintic

    T = 4.0
    c = rest_to_rest_quintic((0.0, 1.0, 2.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (2.0, 1.0, 3.0), T)
    p, v, a = eval_quintic(c, T)
    assert p == pytest.approx([2.0, 1.0, 3.0], abs=1e-12) and v == pytest.approx([0.0] * 3, abs=1e-12)
    assert a == pytest.approx([0.0] * 3, abs=1e-12)
    p, v, a = eval_quintic(c, T / 2)
    assert p[0] == pytest.approx(1.0) and v[0] == pytest.approx(15.0 / 8.0 * 2.0 / T)
    # from a moving start: the start state is matched
    c = rest_to_rest_quintic((0.0,), (1.5,), (-0.7,), (0.0,), 2.0)
    p, v, a = eval_quintic(c, 0.0)
    assert (p[0], v[0], a[0]) == pytest.approx((0.0, 1.5, -0.7))
    assert eval_quintic(c, 2.0)[1][0] == pytest.approx(0.0, abs=1e-12)


# ---------------------------------------------------------------- nodes with in-process rclpy
@pytest.fixture()
def ros():
    rclpy = pytest.importorskip("rclpy")
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def _set(node, name, value):
    from rclpy.parameter import Parameter

    return node.set_parameters([Parameter(name, value=value)])[0]


def test_quad_controller_retunes_its_lqr_at_the_next_sample(ros):
    from flightwind_ros.core.params import subtree
    from flightwind_ros.nodes.quad_controller import QuadControllerNode
    from flightwind_ros.quad.lqr_position import design

    node = QuadControllerNode(context=ros, autostart=False)
    try:
        before = node.position_gains()
        res = _set(node, "controller.position.q_position", [4.0, 4.0, 1000.0])
        assert res.successful, res.reason
        assert node.position_gains() == before          # queued: applied at a step boundary only
        node.apply_pending_parameters()
        expect = design({**subtree(node.params, "controller"), "position.q_position": [4.0, 4.0, 1000.0]})
        assert node.position_gains() == [list(g) for g in expect["axis_gains"]]
        assert node.position_gains()[0][1] < before[0][1]   # a lower position weight: a lower kp
        # out of range: the schema's message, nothing changes (neither the parameter nor the gain)
        res = _set(node, "controller.position.q_position", [-4.0, 4.0, 1000.0])
        assert not res.successful
        assert "parameter 'controller.position.q_position' = [-4.0, 4.0, 1000.0]: expected list of 3 float" in \
            res.reason
        # a weight the design rejects (slower than position.max_real_part): rejected with the design's reason
        res = _set(node, "controller.position.q_position", [100.0, 100.0, 1000.0])
        assert not res.successful and "max_real_part" in res.reason
        node.apply_pending_parameters()
        assert list(node.get_parameter("controller.position.q_position").value) == [4.0, 4.0, 1000.0]
        assert node.position_gains() == [list(g) for g in expect["axis_gains"]]
        # a parameter that is not tunable stays read-only
        assert not _set(node, "controller.position.rate_hz", 50.0).successful
    finally:
        node.destroy_node()


def test_wind_field_gust_is_a_one_minus_cosine(ros):
    from flightwind_ros.nodes.wind_field import WindFieldNode

    node = WindFieldNode(context=ros, autostart=False)
    try:
        node.turbine_wind = object()        # a turbine wind exists (the gust needs one); not sampled here
        node.kt, node.t_period_s = 99, 0.01
        assert _set(node, "command.gust_duration_s", 8.0).successful
        assert _set(node, "command.gust_m_s", 4.0).successful
        node.apply_pending_parameters()
        t0 = 1.0                               # starts at the next sample
        f = node.commanded_wind_m_s
        assert f(t0 - 0.01) == 0.0 and f(t0) == pytest.approx(0.0, abs=1e-12)
        assert f(t0 + 4.0) == pytest.approx(4.0)                     # the peak at half the length
        assert f(t0 + 2.0) == pytest.approx(2.0)                     # A/2 (1 - cos(pi/2))
        assert f(t0 + 8.0) == pytest.approx(0.0, abs=1e-12) and f(t0 + 8.1) == 0.0
        assert not _set(node, "command.gust_m_s", 25.0).successful
    finally:
        node.destroy_node()


def test_lockstep_pump_serves_parameter_services(ros):
    """The lockstep loop's pump answers a SetParameters request from another node; no request, no change."""
    import time

    import rclpy
    from rcl_interfaces.srv import SetParameters
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter

    from flightwind_ros.graph.lockstep import ParameterPump
    from flightwind_ros.nodes.trajectory import TrajectoryNode

    node = TrajectoryNode(context=ros, autostart=False)
    pump = ParameterPump([node], period_s=0.0)
    client_node = rclpy.create_node("probe", context=ros)
    executor = SingleThreadedExecutor(context=ros)
    executor.add_node(client_node)
    try:
        assert pump.serve() == 0 and node._pending_params == {}
        cli = client_node.create_client(SetParameters, "/quad/trajectory/set_parameters")
        assert cli.wait_for_service(timeout_sec=10.0)
        fut = cli.call_async(SetParameters.Request(parameters=[
            Parameter("command.target_m", value=[1.0, 2.0, 3.0]).to_parameter_msg()]))
        deadline = time.monotonic() + 10.0
        served = 0
        while not fut.done() and time.monotonic() < deadline:
            served += pump.serve()
            executor.spin_once(timeout_sec=0.01)
        assert served == 1 and fut.result().results[0].successful
        assert node._pending_params == {"command.target_m": [1.0, 2.0, 3.0]}
    finally:
        executor.shutdown()
        client_node.destroy_node()
        node.destroy_node()


# ---------------------------------------------------------------- live gains and commands through the services
class ParamProbe:
    """A client node that sets and reads a node's parameters through its standard services (as the station)."""

    def __init__(self, ctx, target):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.node = rclpy.create_node("probe", context=ctx)
        self.ex = SingleThreadedExecutor(context=ctx)
        self.ex.add_node(self.node)
        self.ex.add_node(target)
        self.fqn = target.get_fully_qualified_name()

    def _call(self, srv, kind, request):
        cli = self.node.create_client(srv, f"{self.fqn}/{kind}_parameters")
        assert cli.wait_for_service(timeout_sec=10.0)
        fut = cli.call_async(request)
        self.ex.spin_until_future_complete(fut, timeout_sec=10.0)
        self.node.destroy_client(cli)
        return fut.result()

    def set(self, name, value):
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        return self._call(SetParameters, "set", SetParameters.Request(
            parameters=[Parameter(name, value=value).to_parameter_msg()])).results[0]

    def get(self, name):
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        v = parameter_value_to_python(self._call(GetParameters, "get", GetParameters.Request(names=[name])).values[0])
        return list(v) if not isinstance(v, (bool, int, float, str)) else v

    def close(self):
        self.ex.shutdown()
        self.node.destroy_node()


@contextlib.contextmanager
def probed(ctx, node):
    """A ParamProbe on ``node``; on exit the probe is closed and the node destroyed."""
    probe = ParamProbe(ctx, node)
    try:
        yield probe
    finally:
        probe.close()
        node.destroy_node()


def _roll_step_overshoot(att, step_rad=0.05, t_end_s=0.6) -> float:
    """Peak overshoot (fraction) of the roll angle of a rigid axis (theta'' = commanded alpha) after a step of
    the desired roll; the PID's angular-acceleration command (alpha_cmd) drives the axis (inertia-free gains)."""
    import math

    att.reset()
    dt = att.dt_s
    th = w = 0.0
    qd = (math.cos(step_rad / 2), math.sin(step_rad / 2), 0.0, 0.0)
    peak = 0.0
    for _ in range(int(t_end_s / dt)):
        att.step((math.cos(th / 2), math.sin(th / 2), 0.0, 0.0), (w, 0.0, 0.0), qd)
        w += att.alpha_cmd[0] * dt        # semi-implicit Euler at the loop's own sample time
        th += w * dt
        peak = max(peak, th)
    return peak / step_rad - 1.0


def test_attitude_pid_gains_retune_live_and_give_the_second_order_overshoot(ros):
    """kp, kd set through the service; the roll loop's step overshoot then matches the second-order formula
    exp(-pi zeta / sqrt(1 - zeta^2)), zeta = kd / (2 sqrt(kp)) (derivative on the rate: no zero)."""
    import math

    from flightwind_ros.nodes.quad_controller import QuadControllerNode

    def overshoot_of(kp, kd):
        z = kd / (2.0 * math.sqrt(kp))
        return math.exp(-math.pi * z / math.sqrt(1.0 - z * z))

    node = QuadControllerNode(context=ros, autostart=False)
    with probed(ros, node) as probe:
        att = node.ctrl.attitude
        before = _roll_step_overshoot(att)
        assert before == pytest.approx(overshoot_of(250.0, 20.0), abs=0.02)          # 7.6 %
        for name, value in (("controller.attitude.kp", [400.0, 400.0, 60.0]),
                            ("controller.attitude.ki", [0.0, 0.0, 2.0])):
            res = probe.set(name, value)
            assert res.successful, res.reason
        assert probe.get("controller.attitude.kp") == [400.0, 400.0, 60.0]
        assert list(att.kp) == [250.0, 250.0, 60.0]          # queued: applied at a step boundary only
        node.apply_pending_parameters()
        assert list(att.kp) == [400.0, 400.0, 60.0] and list(att.ki) == [0.0, 0.0, 2.0]
        after = _roll_step_overshoot(att)
        assert after == pytest.approx(overshoot_of(400.0, 20.0), abs=0.02)           # zeta 0.5: 16.3 %
        # out of range: the schema's message; a gain that breaks the cascade's bandwidth rule: the rule's
        for value, text in (([-1.0, 400.0, 60.0], "parameter 'controller.attitude.kp' = [-1.0, 400.0, 60.0]: "
                             "expected list of 3 float, in [0.0, inf]"),
                            ([40.0, 40.0, 60.0], "bandwidth rule broken")):
            res = probe.set("controller.attitude.kp", value)
            assert not res.successful and text in res.reason, res.reason
        node.apply_pending_parameters()
        assert probe.get("controller.attitude.kp") == [400.0, 400.0, 60.0] and list(att.kp) == [400.0, 400.0, 60.0]
        assert _roll_step_overshoot(att) == pytest.approx(after, abs=1e-12)


@pytest.fixture(scope="module")
def turbine_files(tmp_path_factory):
    """Resolved parameter files of the turbine graph (NREL 5-MW, averaged DFIG/grid), its scheduled dip off."""
    from flightwind_ros.graph.scenario import load_graph_scenario

    d = tmp_path_factory.mktemp("turbine_params")
    files = load_graph_scenario("graph_turbine.yaml", 2.0).write_param_files(d)
    (d / "no_dip.yaml").write_text("/**:\n  ros__parameters:\n    grid:\n      dip:\n        enabled: false\n")
    files["grid_interface"].append(str(d / "no_dip.yaml"))
    return files


def _turbine_node(cls, files, ctx):
    args = ["--ros-args"]
    for f in files:
        args += ["--params-file", str(f)]
    return cls(cli_args=args, autostart=False, context=ctx)


def _capture(node) -> list:
    """The node's publications (topic, a copy of the message: nodes refill one message per topic) from now on."""
    from rclpy.serialization import deserialize_message, serialize_message

    out = []
    node.publish = lambda topic, msg: out.append((topic, deserialize_message(serialize_message(msg), type(msg))))
    return out


def _shaft(w_gen_rad_s: float):
    from sensor_msgs.msg import JointState

    m = JointState()
    m.name, m.velocity, m.effort = ["generator"], [float(w_gen_rad_s)], [0.0]
    return m


def test_turbine_torque_constants_retune_live(ros, turbine_files):
    """New region-2 gain k and torque rate limit through the service: the torque command then ramps at the new
    rate and settles on the region-2 law T = k w^2 with the new k (Jonkman et al. 2009, sec. 7.1)."""
    from flightwind_ros.nodes.turbine_controller import TurbineControllerNode

    node = _turbine_node(TurbineControllerNode, turbine_files["turbine_controller"], ros)
    with probed(ros, node) as probe:
        node.started = True
        out = _capture(node)
        w = 100.0                       # rad/s HSS: inside region 2 (91.2 < w < w_trans)
        for _ in range(1500):           # 15 s: the pitch is at fine pitch, the 0.25 Hz speed filter settled
            node._on_shaft(_shaft(w))
        torque = [m.effort[0] for t, m in out if t == "generator_command"]
        assert torque[-1] == pytest.approx(2.332287 * w * w, rel=1e-4)
        for name, value in (("controller.torque.rgn2_k_nm_per_rad2_s2", 2.0), ("controller.torque.max_rate_nm_s", 5000.0)):
            res = probe.set(name, value)
            assert res.successful, res.reason
            assert probe.get(name) == value
        res = probe.set("controller.torque.rgn2_k_nm_per_rad2_s2", -1.0)
        assert not res.successful and "parameter 'controller.torque.rgn2_k_nm_per_rad2_s2' = -1.0" in res.reason
        assert probe.get("controller.torque.rgn2_k_nm_per_rad2_s2") == 2.0
        del out[:]
        for _ in range(200):
            node._on_shaft(_shaft(w))
        torque = [m.effort[0] for t, m in out if t == "generator_command"]
        steps = [a - b for a, b in zip(torque[1:], torque)]
        assert steps[5] == pytest.approx(-5000.0 * node.ctrl.dt_s, rel=1e-9)   # the new rate limit, N·m per sample
        assert torque[-1] == pytest.approx(2.0 * w * w, rel=1e-6)


def test_turbine_pitch_gains_retune_live_and_bumplessly(ros, turbine_files):
    """A new K_P through the service: the integral term holds the present pitch (bumpless), and one sample of
    speed error e then commands GK(theta) (K_P e + K_I I) of the DISCON law with the new K_P."""
    import copy

    from flightwind_ros.nodes.turbine_controller import TurbineControllerNode

    node = _turbine_node(TurbineControllerNode, turbine_files["turbine_controller"], ros)
    with probed(ros, node) as probe:
        node.started = True
        out = _capture(node)
        pitch = node.ctrl.pitch
        w_ref = pitch.w_ref
        theta0 = pitch.command_rad
        assert theta0 > 0.05                          # 13 m/s: region 3, pitched
        old = copy.deepcopy(pitch)
        assert probe.set("controller.pitch.kp_s", 2 * 0.01882681).successful
        res = probe.set("controller.pitch.gain_schedule_kk_deg", 0.0)
        assert not res.successful and "controller.pitch.gain_schedule_kk_deg" in res.reason
        res = probe.set("controller.pitch.ki", 0.0)
        assert not res.successful and "the integral term holds the present pitch" in res.reason
        assert probe.get("controller.pitch.kp_s") == 2 * 0.01882681
        node.ctrl.speed_filter.reset(w_ref + 0.05)
        node._on_shaft(_shaft(w_ref + 0.05))          # the change is applied first, then this sample
        new_cmd = [m.position[0] for t, m in out if t == "pitch_command"][-1]
        assert pitch.kp == 2 * 0.01882681
        assert pitch.gain_factor(theta0) * pitch.ki * pitch.int_err == pytest.approx(
            old.gain_factor(theta0) * old.ki * (old.int_err + 0.05 * old.dt_s), rel=1e-9)   # I term carried over
        gk = 1.0 / (1.0 + theta0 / pitch.kk)
        e = node.ctrl.output.gen_speed_filtered_rad_s - w_ref
        assert new_cmd == pytest.approx(gk * (2 * 0.01882681 * e + pitch.ki * pitch.int_err), rel=1e-9)
        old_cmd = old.step(w_ref + e)
        assert new_cmd - old_cmd == pytest.approx(gk * 0.01882681 * e, rel=1e-6)


def test_grid_dip_command_shows_in_voltage_and_reactive_current(ros, turbine_files):
    """A commanded dip to 0.2 pu for 0.3 s: the grid voltage falls, LVRT injects reactive current, and both
    recover after it; a retained voltage above 1 pu is rejected with the schema's message."""
    from flightwind_ros.nodes.grid_interface import GridInterfaceNode

    node = _turbine_node(GridInterfaceNode, turbine_files["grid_interface"], ros)
    with probed(ros, node) as probe:
        node.started = True
        out = _capture(node)
        from sensor_msgs.msg import JointState

        cmd = JointState()
        cmd.name, cmd.effort = ["generator"], [float(node.params["initial.gen_torque_nm"])]

        def run(n):
            del out[:]
            for _ in range(n):
                node._on_command(cmd)
            return [dict(zip(m.name, m.position)) for t, m in out if t == "measurements"]
        before = run(50)
        assert min(s["v_rms_pu"] for s in before) > 0.95
        res = probe.set("command.dip_residual_pu", 1.5)
        assert not res.successful and "parameter 'command.dip_residual_pu' = 1.5" in res.reason
        assert probe.set("command.dip_duration_s", 0.3).successful
        assert probe.set("command.dip_residual_pu", 0.2).successful
        assert probe.get("command.dip_residual_pu") == 0.2
        during = run(30)
        v_src = [s["v_source_pu"] for s in during]
        assert v_src[0] == pytest.approx(0.2) and v_src[-1] == pytest.approx(1.0)   # the source: 0.3 s at 0.2 pu
        assert min(s["v_grid_pu"] for s in during) < 0.45                          # the terminal voltage sags
        iq0 = abs(before[-1]["i_q_pu"])
        assert max(abs(s["i_q_pu"]) for s in during[5:25]) > iq0 + 0.3              # LVRT reactive current
        after = run(100)
        assert after[-1]["v_rms_pu"] > 0.95


def test_trajectory_preset_flies_to_its_start_then_the_preset(ros):
    """command.preset 'circle' through the service: a rest-to-rest move to the circle's start point, then the
    circle itself: at cruise the reference is R = 2 m from the centre at the set speed 2 m/s."""
    import math

    from flightwind_ros.nodes.trajectory import TrajectoryNode

    node = TrajectoryNode(context=ros, autostart=False)
    with probed(ros, node) as probe:
        node.start()
        out = _capture(node)
        period = node.period_s

        def advance(n):
            for _ in range(n):
                node.k += 1
                node._publish_sample()
        advance(10)
        res = probe.set("command.preset", "spiral")
        assert not res.successful and "parameter 'command.preset' = 'spiral'" in res.reason
        assert probe.set("command.move_time_s", 2.0).successful
        assert probe.set("command.preset", "circle").successful
        assert probe.get("command.preset") == "circle"
        node.apply_pending_parameters()
        del out[:]
        k_cmd = node.k
        advance(int(round(2.0 / period)) + int(round(8.0 / period)))
        pts = [(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, m.points[0]) for t, m in out if t == "reference"]
        stamps = [s for s, _ in pts]
        assert all(b - a == pytest.approx(period, abs=1e-6) for a, b in zip(stamps, stamps[1:]))   # no jump in time

        def pv(pt):
            tr, v = pt.transforms[0].translation, pt.velocities[0].linear
            return (tr.x, tr.y, tr.z), (v.x, v.y, v.z)
        n_move = int(round(2.0 / period))
        p_start, v_start = pv(pts[n_move - 1][1])
        assert p_start == pytest.approx((2.0, 0.0, 1.5), abs=1e-9) and v_start == pytest.approx((0.0, 0.0, 0.0),
                                                                                                abs=1e-9)
        assert node.traj.name == "circle" and node._traj_k0 == k_cmd + n_move
        for i in range(n_move + int(round(3.0 / period)), len(pts), 50):   # cruise: after the 2 s speed ramp
            p, v = pv(pts[i][1])
            assert math.hypot(p[0], p[1]) == pytest.approx(2.0, abs=2e-3) and p[2] == pytest.approx(1.5)
            assert math.hypot(v[0], v[1]) == pytest.approx(2.0, abs=5e-3)


@pytest.mark.parametrize("duration", ["0", "100000"])
def test_station_refuses_a_run_length_out_of_range_before_serving(duration):
    """`flightwind station --run --duration D` outside (0, 3600] s: one line naming the option and the range,
    exit 2, and no server or graph started."""
    import subprocess
    import sys

    pytest.importorskip("nicegui", reason="the station extra is not installed")
    out = subprocess.run([sys.executable, "-m", "flightwind_ros.cli", "station", "--run", "--duration", duration,
                          "--port", "1"], capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr[-2000:]
    assert out.stderr.strip().splitlines()[-1] == (f"flightwind station: --duration {float(duration):g}: expected a "
                                                   "time limit in (0, 3600] simulated s")
