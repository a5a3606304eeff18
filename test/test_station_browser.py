"""The station in a real headless Chromium, on a lockstep default graph it starts itself (own DDS domain).

One station (``flightwind station --run --foxglove``) serves every test of this module, in order: the page
loads without console errors; the plots advance with simulated time; the quadrotor's position weight set on
the page changes the controller's gain (read back through the node's parameter service by this test, and
in the controller's status line) and the motion; an out-of-range weight shows the schema's message and
changes nothing; a target point moves the vehicle there (this test's own /quad/odometry subscription);
a (negative) gust shows in the hub wind and in the electrical power; Stop ends the run and the report link
opens its report. A Foxglove WebSocket client lists the channels and decodes messages with the advertised
schemas (protobuf FileDescriptorSet, JSON schema). Screenshots go to ``$FLIGHTWIND_ARTEFACTS`` (default: the
test's tmp folder) and are checked to be non-blank. Skips without /usr/bin/chromium or the station extra.
"""
from __future__ import annotations

import json
import os
import random
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

CHROMIUM = "/usr/bin/chromium"
pytestmark = [pytest.mark.skipif(not Path(CHROMIUM).exists(),
                                 reason="chromium not installed (apt-get install chromium)"),
              pytest.mark.timeout(900)]
playwright_api = pytest.importorskip("playwright.sync_api", reason="the station extra is not installed")
pytest.importorskip("nicegui", reason="the station extra is not installed")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def serves(url: str) -> bool:
    import urllib.request

    try:
        with urllib.request.urlopen(url, timeout=5) as r:
            return r.status == 200
    except OSError:
        return False


def wait_until(cond, timeout_s: float, what: str, period_s: float = 0.25):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        v = cond()
        if v:
            return v
        time.sleep(period_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def check_not_blank(png: Path) -> None:
    """A screenshot with content: many distinct colours, and not one colour over almost all of it."""
    from PIL import Image

    im = Image.open(png).convert("RGB").resize((300, 200))
    colours = im.getcolors(maxcolors=60000)
    assert colours is not None and len(colours) > 50, f"{png}: {len(colours or [])} colours"
    assert max(c for c, _ in colours) < 0.97 * 300 * 200, f"{png} is almost one colour"


@pytest.fixture(scope="module")
def artefacts(tmp_path_factory) -> Path:
    d = Path(os.environ.get("FLIGHTWIND_ARTEFACTS") or tmp_path_factory.mktemp("station_artefacts"))
    d.mkdir(parents=True, exist_ok=True)
    return d


@pytest.fixture(scope="module")
def station(tmp_path_factory, artefacts):
    """The station on its own domain, running the default graph in lockstep; stopped by PID at the end."""
    runs = artefacts / "runs"
    runs.mkdir(exist_ok=True)
    port, fox = free_port(), free_port()
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.SystemRandom().randint(120, 230)),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1")
    env.pop("PYTEST_CURRENT_TEST", None)   # NiceGUI would take the station for its own test harness
    log = open(runs / "station.log", "w", encoding="utf-8")
    proc = subprocess.Popen([sys.executable, "-m", "flightwind_ros.cli", "station", "--run", "--duration", "600",
                             "--port", str(port), "--foxglove", "--foxglove-port", str(fox), "--runs-dir", str(runs)],
                            stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    try:
        wait_until(lambda: "flightwind station: http" in (runs / "station.log").read_text(), 120, "the station")
        wait_until(lambda: serves(f"http://127.0.0.1:{port}/"), 120, "the page to be served")
        yield {"url": f"http://127.0.0.1:{port}/", "foxglove": f"ws://127.0.0.1:{fox}", "env": env, "runs": runs,
               "proc": proc}
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
        log.close()


@pytest.fixture(scope="module")
def ros(station):
    """This test's own rclpy node on the station's domain (parameter readback, odometry, estimate, reference),
    spun in a thread of its own for the whole module, so its subscriptions keep up with the graph."""
    import threading

    os.environ["ROS_DOMAIN_ID"] = station["env"]["ROS_DOMAIN_ID"]
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("station_test_probe", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    from collections import deque

    odom = {}
    estimate: deque = deque(maxlen=60000)     # (t, p) of /quad/estimate: the state the controller flies on
    reference: dict = {}                      # t -> p_ref of /quad/reference
    # reliable and deep (the graph's publishers are reliable): no sample lost to a briefly busy probe
    every = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)

    def stamp(m):
        return round(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec, 4)

    def on_odom(m):
        p = m.pose.pose.position
        odom["t"], odom["p"] = stamp(m), (p.x, p.y, p.z)

    lock = threading.Lock()   # the spin thread writes while the test reads

    def on_estimate(m):
        p = m.pose.pose.position
        with lock:
            estimate.append((stamp(m), (p.x, p.y, p.z)))

    def on_reference(m):
        tr = m.points[0].transforms[0].translation
        with lock:
            if len(reference) > 100_000:
                reference.clear()
            reference[stamp(m)] = (tr.x, tr.y, tr.z)

    def refs() -> dict:
        with lock:
            return dict(reference)

    def ests() -> list:
        with lock:
            return list(estimate)

    node.create_subscription(Odometry, "/quad/odometry", on_odom, qos_profile_sensor_data)
    node.create_subscription(Odometry, "/quad/estimate", on_estimate, every)
    node.create_subscription(MultiDOFJointTrajectory, "/quad/reference", on_reference, every)
    stop = threading.Event()

    def spin_forever():
        while not stop.is_set() and ctx.ok():
            ex.spin_once(timeout_sec=0.05)
    thread = threading.Thread(target=spin_forever, name="probe-spin", daemon=True)
    thread.start()

    def get_param(fqn: str, name: str):
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        cli = node.create_client(GetParameters, f"{fqn}/get_parameters")
        assert cli.wait_for_service(timeout_sec=30.0)
        fut = cli.call_async(GetParameters.Request(names=[name]))
        wait_until(fut.done, 30.0, f"{fqn} to answer", 0.02)
        node.destroy_client(cli)
        return parameter_value_to_python(fut.result().values[0])

    def spin(seconds: float):   # the thread spins: just let the subscriptions catch up
        time.sleep(seconds)
    yield {"get": get_param, "odom": odom, "estimate": estimate, "refs": refs, "ests": ests, "spin": spin}
    stop.set()
    thread.join(5.0)
    ex.shutdown()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


@pytest.fixture(scope="module")
def page(station):
    with playwright_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        pg = browser.new_page(viewport={"width": 1500, "height": 1000})
        pg.set_default_timeout(60_000)
        pg.console_errors = []
        pg.on("console", lambda m: pg.console_errors.append(m.text) if m.type == "error" else None)
        pg.on("pageerror", lambda e: pg.console_errors.append(str(e)))
        pg.goto(station["url"])
        pg.wait_for_selector('[data-testid="sim-time"]')
        yield pg
        browser.close()


def sim_time(pg) -> float:
    m = re.search(r"t = ([0-9.]+) s", pg.inner_text('[data-testid="sim-time"]'))
    return float(m.group(1)) if m else -1.0


def tab(pg, name: str) -> None:
    # generous timeouts: on a loaded 2-core machine the page's round trip can take many seconds
    pg.click(f'[data-testid="tab-{name}"]', timeout=120_000)
    pg.wait_for_selector(f'[data-testid="tab-{name}"][aria-selected="true"]', timeout=120_000)
    pg.wait_for_selector(f'[data-testid="panel-{name}"]', timeout=120_000)   # the panel the server rendered


def fresh_series(pg, plot: str, lag_s: float = 2.0) -> list:
    """A plot's series once the page has redrawn it up to about the present simulated time."""
    def ready():
        s = chart_series(pg, plot)
        return s if s[0] and s[0][-1][0] > sim_time(pg) - lag_s else None
    return wait_until(ready, 60, f"{plot} to be redrawn")


def chart_series(pg, plot: str) -> list:
    """The data arrays of a plot's series, as ECharts holds them in the page."""
    return pg.evaluate(f"""() => {{
        const el = document.querySelector('[data-testid="plot-{plot}"]');
        return getElement(el).chart.getOption().series.map(s => s.data); }}""")


def apply(pg, key: str, text: str, expect: str, timeout_s: float = 60.0) -> str:
    tab(pg, "tuning")
    pg.fill(f'[data-testid="input-{key}"]', text)   # Quasar puts the attribute on the native input
    pg.click(f'[data-testid="apply-{key}"]')
    sel = f'[data-testid="msg-{key}"]'
    return wait_until(lambda: (lambda t: t if expect in t else None)(pg.inner_text(sel)), timeout_s,
                      f"'{expect}' for {key}")


def test_page_loads_and_plots_advance_with_simulated_time(page, artefacts, ros):
    # (ros: the probe subscribes from the start, so the motion test below has the whole flight)
    wait_until(lambda: sim_time(page) > 2.0, 240, "simulated time on the page")
    tab(page, "quadrotor")
    t1 = sim_time(page)
    first = chart_series(page, "quad_alt")[0]
    wait_until(lambda: sim_time(page) > t1 + 1.0, 120, "simulated time to advance")
    later = chart_series(page, "quad_alt")[0]
    assert later and first and later[-1][0] > first[-1][0] + 0.5   # the curve's last sample moved on in time
    page.screenshot(path=str(artefacts / "station_quadrotor.png"))
    check_not_blank(artefacts / "station_quadrotor.png")
    tab(page, "turbine")
    wait_until(lambda: len(chart_series(page, "grid_power")[0]) > 5, 60, "turbine power points")
    page.screenshot(path=str(artefacts / "station_turbine.png"))
    check_not_blank(artefacts / "station_turbine.png")
    tab(page, "topics")
    rows = wait_until(lambda: page.inner_text('[data-testid="topic-table"]') if "/quad/imu" in page.inner_text(
        '[data-testid="topic-table"]') else None, 90, "the topic table")
    assert "/turbine/shaft" in rows and "/clock" in rows
    tab(page, "3-d")
    page.wait_for_timeout(1500)
    page.screenshot(path=str(artefacts / "station_3d.png"))
    check_not_blank(artefacts / "station_3d.png")
    assert page.console_errors == []


def tracking_error_rms(pg, t_from: float) -> float:
    tab(pg, "quadrotor")
    pts = [v for t, v in fresh_series(pg, "quad_err")[0] if t >= t_from]
    assert len(pts) > 10
    return (sum(v * v for v in pts) / len(pts)) ** 0.5


def newest_estimate_s(ros) -> float:
    return ros["estimate"][-1][0] if ros["estimate"] else -1.0


#: the default graph's figure-8 (quad_figure8.yaml) is over by then (2 laps of 8 s, 2 s ramps): the reference holds
FIGURE8_END_S = 18.5
#: the moves: 3 m up or down in 2 s (minimum jerk, peak 4.3 m/s^2), judged over the move and 1 s of hold after it
MOVE_M, MOVE_S, SETTLE_S = 3.0, 2.0, 1.0


def move_error_curve(ros, page, sign: float) -> dict:
    """Command a rest-to-rest move of sign * MOVE_M in z from the held reference point (the page's target entry);
    return the vertical tracking error reference - estimate (the state the controller flies on), times ``sign``,
    on the estimate's stamps from the move's start (simulated s, rounded to 10 ms) to SETTLE_S after its end."""
    import math

    t_cmd = newest_estimate_s(ros)
    r = ros["refs"]()
    hold = r[max(r)]
    target = [hold[0], hold[1], hold[2] + sign * MOVE_M]
    apply(page, "target", ", ".join(f"{x:.6f}" for x in target), "node reads back")

    def started():
        moved = [t for t, p in ros["refs"]().items() if t > t_cmd and math.dist(p, hold) > 1e-6]
        return min(moved) if moved else None
    t0 = wait_until(started, 120, "the move to start")
    wait_until(lambda: newest_estimate_s(ros) > t0 + MOVE_S + SETTLE_S, 120, "the move and its settling")
    ref = ros["refs"]()
    assert math.dist(ref[max(ref)], target) < 1e-6
    curve = {round(t - t0, 2): sign * (ref[t][2] - p[2]) for t, p in ros["ests"]()
             if t0 <= t <= t0 + MOVE_S + SETTLE_S and t in ref}
    assert len(curve) > 150, f"{len(curve)} estimate samples paired with a reference over the move"
    return curve


def mean_curve_rms(curves: list) -> float:
    """RMS over time of the tracking error averaged over moves (aligned on each move's start). The lag behind a
    move is the same in each and adds up; the estimator's corrections are not and average out. (Horizontally
    they are GPS corrections, ~4.5 cm RMS per axis at hold, larger than the lag a gain change makes; vertically
    the barometer's, ~1.7 cm.)"""
    import math

    common = sorted(set.intersection(*(set(c) for c in curves)))
    assert len(common) > 150, f"{len(common)} instants common to the {len(curves)} moves"
    mean = [sum(c[t] for c in curves) / len(curves) for t in common]
    return math.sqrt(sum(e * e for e in mean) / len(mean))


DEFAULT_QP, SOFT_QP = [25.0, 25.0, 1000.0], [25.0, 25.0, 20.0]


def test_position_weight_changes_the_gain_and_the_motion(page, ros):
    """Twelve 3 m rest-to-rest moves in z (2 s, minimum jerk), up and down in turn, six with the default vertical
    position weight (1000) and six with 20, interleaved so that slow drifts (the barometer's bias, the pack's
    sag) fall on both alike and each weight flies two up and two down: the softer loop (kp 40.0 -> 22.0 1/s^2,
    kd 9.49 -> 7.35 1/s, LQR) lags the moves more (the reference's feed-forward is the same). A linear model of
    the loop (those gains, a 20-50 ms thrust lag) predicts 1.70x the error; the batch simulator of the same
    flight, move by move on the same noise, 1.37-1.69x (3 m in 2 s at 16 start times); this test measured
    1.32-1.95x with four moves each. It asks for 1.2x."""
    before = ros["get"]("/quad/quad_controller", "controller.position.q_position")
    assert list(before) == DEFAULT_QP
    wait_until(lambda: newest_estimate_s(ros) > FIGURE8_END_S, 600, "the figure-8 to end")
    assert apply(page, "move_time", str(MOVE_S), "node reads back")
    order = [DEFAULT_QP, SOFT_QP, SOFT_QP, DEFAULT_QP] * 3
    curves: dict = {"default": [], "soft": []}
    weight = DEFAULT_QP
    for i, w in enumerate(order):
        if w != weight:
            msg = apply(page, "q_position", ", ".join(f"{x:g}" for x in w), "node reads back")
            assert str(w) in msg
            assert list(ros["get"]("/quad/quad_controller", "controller.position.q_position")) == w
            if w == SOFT_QP and not curves["soft"]:
                # the gain the controller runs with, from its status line: kp of z 40.0 -> 22.02 (LQR design)
                tab(page, "topics")
                wait_until(lambda: "22.02" in page.inner_text('[data-testid="status-table"]'), 60,
                           "the new gain in the status")
            weight = w
        curves["default" if w == DEFAULT_QP else "soft"].append(move_error_curve(ros, page, 1.0 - 2.0 * (i % 2)))
    err_before, err_after = mean_curve_rms(curves["default"]), mean_curve_rms(curves["soft"])
    print(f"vertical tracking error (reference - estimate) of a 3 m, 2 s move, averaged over 6 moves each: "
          f"{err_before:.4f} m with the default weight, {err_after:.4f} m with the softer loop "
          f"({err_after / err_before:.3f}x)")
    assert err_after > 1.2 * err_before, (err_before, err_after)
    apply(page, "q_position", ", ".join(f"{x:g}" for x in SOFT_QP), "node reads back")   # the later tests' state
    t_change = newest_estimate_s(ros)
    tracking_error_rms(page, t_change - 5.0)   # the page's own error plot carries the run too


def test_out_of_range_weight_shows_the_schema_message_and_changes_nothing(page, ros):
    from flightwind_ros.nodes.quad_controller import QuadControllerNode

    msg = apply(page, "q_position", "-4, 4, 1000", "rejected")
    try:
        QuadControllerNode.full_schema()["controller.position.q_position"].validate([-4.0, 4.0, 1000.0])
    except Exception as exc:   # the schema's own message
        assert str(exc) in msg
    else:
        pytest.fail("the schema accepted a negative weight")
    assert list(ros["get"]("/quad/quad_controller", "controller.position.q_position")) == [25.0, 25.0, 20.0]


@pytest.mark.slow
def test_target_point_moves_the_vehicle_there(page, ros):
    import math

    apply(page, "move_time", "3", "node reads back")
    ros["spin"](0.5)
    p0, (_, e0) = tuple(ros["odom"]["p"]), ros["estimate"][-1]
    apply(page, "target", "1.5, -1, 2", "node reads back")
    t_cmd = sim_time(page)
    wait_until(lambda: sim_time(page) > t_cmd + 9.0, 240, "the move and 6 s of hold")
    ros["spin"](1.0)
    target = (1.5, -1.0, 2.0)
    t_est, est = ros["estimate"][-1]
    p = ros["odom"]["p"]
    # the controller holds its state estimate at the target ...
    assert math.dist(est, target) < 0.15, est
    # ... and the true vehicle (odometry) made the commanded move: the estimate carries the GPS's slowly varying
    # (Gauss-Markov) error, which is the same before and after a 9 s move, so the truth moved by target - e0
    moved = [a - b for a, b in zip(p, p0)]
    wanted = [a - b for a, b in zip(target, e0)]
    assert math.dist(moved, wanted) < 0.3, f"truth moved {moved}, commanded {wanted} (estimate error {math.dist(p, est):.2f} m)"


@pytest.mark.slow
def test_turbine_gust_shows_in_wind_and_power(page):
    tab(page, "turbine")
    t_cmd = sim_time(page)
    wind0 = [v for t, v in fresh_series(page, "turb_wind")[0] if t > t_cmd - 3.0]
    power0 = [v for t, v in fresh_series(page, "grid_power")[0] if t > t_cmd - 3.0]
    apply(page, "gust_duration", "8", "node reads back")
    apply(page, "gust", "-5", "node reads back")
    t_cmd = sim_time(page)
    wait_until(lambda: sim_time(page) > t_cmd + 6.0, 240, "the gust")
    tab(page, "turbine")
    wind = [v for t, v in fresh_series(page, "turb_wind")[0] if t > t_cmd]
    power = [v for t, v in fresh_series(page, "grid_power")[0] if t > t_cmd]
    mean0 = sum(wind0) / len(wind0)
    assert min(wind) < mean0 - 4.0, (mean0, min(wind))        # the 1-cosine dip of 5 m/s at its middle
    assert min(power) < 0.8 * min(power0), (min(power0), min(power))   # below rated: the power falls


def test_tuning_tab_groups_the_nodes_and_retunes_the_turbine(page, ros, artefacts):
    """Controls grouped per node; a pitch gain set on the page reaches the turbine controller (read back through
    its service); the page's schema check and the node's own cross check (the cascade's bandwidth rule) both
    show their message and change nothing."""
    tab(page, "tuning")
    for group in ("quad-quad_controller", "quad-trajectory", "wind_field", "turbine-turbine_controller",
                  "grid-grid_interface"):
        assert page.is_visible(f'[data-testid="group-{group}"]'), group
    page.screenshot(path=str(artefacts / "station_tuning.png"), full_page=True)
    check_not_blank(artefacts / "station_tuning.png")
    msg = apply(page, "pitch_kp", "0.03", "node reads back")
    assert "0.03" in msg
    assert ros["get"]("/turbine/turbine_controller", "controller.pitch.kp_s") == 0.03
    msg = apply(page, "dip_residual", "1.5", "rejected")
    assert "parameter 'command.dip_residual_pu' = 1.5" in msg and "in [0.0, 1.0]" in msg
    msg = apply(page, "att_kp", "40, 40, 60", "rejected")
    assert "bandwidth rule broken" in msg
    assert list(ros["get"]("/quad/quad_controller", "controller.attitude.kp")) == [250.0, 250.0, 60.0]
    assert page.console_errors == []


@pytest.mark.slow
def test_grid_dip_shows_in_grid_voltage_and_reactive_current(page):
    apply(page, "dip_duration", "0.5", "node reads back")
    apply(page, "dip_residual", "0.3", "node reads back")
    t_cmd = sim_time(page)
    wait_until(lambda: sim_time(page) > t_cmd + 3.0, 240, "the dip and its recovery")
    tab(page, "turbine")
    v_rms, i_q = fresh_series(page, "grid_v")
    v = [x for t, x in v_rms if t > t_cmd - 1.0]
    q = [x for t, x in i_q if t > t_cmd - 1.0]
    assert min(v) < 0.6 and v[-1] > 0.9, v       # the source at 0.3 pu for 0.5 s, then back
    assert max(abs(x) for x in q) > 0.3, q       # LVRT: reactive current while the voltage is low


@pytest.mark.slow
def test_trajectory_preset_from_the_page(page, ros):
    """After the target test: preset 'hover' flies (move time 3 s) to the hover point and holds it there."""
    import math

    hover = list(ros["get"]("/quad/trajectory", "trajectory.start_m"))
    tab(page, "tuning")
    page.click('[data-testid="input-preset"]')
    page.click('.q-menu >> text=hover')
    page.click('[data-testid="apply-preset"]')
    wait_until(lambda: "node reads back" in page.inner_text('[data-testid="msg-preset"]'), 60, "the preset answer")
    assert ros["get"]("/quad/trajectory", "command.preset") == "hover"
    t_cmd = newest_estimate_s(ros)
    wait_until(lambda: newest_estimate_s(ros) > t_cmd + 8.0, 240, "the move and 5 s of hover")
    r = ros["refs"]()
    t_ref = max(r)
    assert math.dist(r[t_ref], hover) < 1e-6
    assert math.dist(ros["estimate"][-1][1], hover) < 0.15


def test_foxglove_client_lists_channels_and_decodes_messages(station):
    import asyncio
    import base64
    import struct

    import jsonschema
    import websockets
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    async def session():
        async with websockets.connect(station["foxglove"],
                                      subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]) as ws:
            channels = {}
            deadline = time.monotonic() + 30
            while len(channels) < 4 and time.monotonic() < deadline:
                m = json.loads(await asyncio.wait_for(ws.recv(), 30))
                if m.get("op") == "advertise":
                    channels.update({c["topic"]: c for c in m["channels"]})
            await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                {"id": i, "channelId": channels[t]["id"]} for i, t in enumerate(sorted(channels))]}))
            got = {}
            while len(got) < len(channels) and time.monotonic() < deadline + 30:
                m = await asyncio.wait_for(ws.recv(), 30)
                if isinstance(m, bytes) and m[0] == 1:
                    sub_id, _ = struct.unpack_from("<IQ", m, 1)
                    got.setdefault(sorted(channels)[sub_id], m[13:])
            return channels, got

    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1) as pool:   # Playwright's sync API keeps an event loop running in this thread
        channels, got = pool.submit(asyncio.run, session()).result()
    assert {"/tf", "/scene", "/flightwind/quad", "/flightwind/turbine"} <= set(channels)
    for topic, payload in got.items():
        ch = channels[topic]
        if ch["encoding"] == "json":
            doc = json.loads(payload)
            jsonschema.validate(doc, json.loads(ch["schema"]))
            assert doc["t_s"] > 0
        else:
            assert ch["encoding"] == "protobuf" and ch["schemaEncoding"] == "protobuf"
            fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(ch["schema"]))
            pool = descriptor_pool.DescriptorPool()
            for f in fds.file:
                pool.Add(f)
            msg = message_factory.GetMessageClass(pool.FindMessageTypeByName(ch["schemaName"]))()
            msg.ParseFromString(payload)
            if topic == "/tf":
                assert {"base_link", "nacelle", "rotor", "blade_1"} <= {t.child_frame_id for t in msg.transforms}
            else:
                assert {"quad", "tower", "blade_3"} <= {e.id for e in msg.entities}


@pytest.mark.slow
def test_stop_ends_the_run_and_the_report_opens(page, artefacts):
    tab(page, "runs")
    assert "running" in page.inner_text('[data-testid="run-state"]')
    page.click('[data-testid="run-stop"]')
    wait_until(lambda: page.is_visible('[data-testid="report-link"]'), 300, "the report link")
    assert "stopped" in page.inner_text('[data-testid="run-state"]')
    page.screenshot(path=str(artefacts / "station_runs.png"))
    with page.context.expect_page() as new:
        page.click('[data-testid="report-link"]')
    report = new.value
    report.wait_for_load_state()
    content = report.content()
    assert "metrics" in content.lower()
    # the weight changed on the page during the run is on the report's timeline: time, node, old -> new
    assert "<h2>Parameter changes</h2>" in content and "/quad/quad_controller" in content
    assert "controller.position.q_position</td><td>[25, 25, 1000] → [25, 25, 20]" in content
    report.screenshot(path=str(artefacts / "station_report.png"))
    check_not_blank(artefacts / "station_report.png")


@pytest.mark.slow
def test_start_a_time_limited_run_from_the_page(page):
    """After the stop above: a 3 s run of the default scenario started on the page ends by its time limit."""
    tab(page, "runs")
    page.fill('[data-testid="run-duration"]', "3")
    page.click('[data-testid="run-start"]')
    wait_until(lambda: "running" in page.inner_text('[data-testid="run-state"]'), 60, "the run to start")
    wait_until(lambda: "finished" in page.inner_text('[data-testid="run-state"]'), 600, "the run to finish")
    assert page.is_visible('[data-testid="report-link"]')
