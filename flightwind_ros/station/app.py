"""``flightwind station``: serve the page, join the graph's ROS domain, optionally start a run and Foxglove.

rclpy is spun in a thread started with the web server (NiceGUI's ROS 2 pattern): the station node's
callbacks fill the pure state, the page reads it. Safe by default: binds 127.0.0.1; any other bind
needs the token printed at start on every request and WebSocket (``?token=...`` once, then a cookie).
"""
from __future__ import annotations

import argparse
import logging
import os
import secrets
import sys
import threading
from pathlib import Path

log = logging.getLogger("flightwind.station")

EXTRA_HINT = "flightwind station needs the 'station' extra: pip install -e '.[station]' (nicegui, foxglove-sdk)"
LOCAL_HOSTS = {"127.0.0.1", "localhost", "::1"}


def config_dir() -> Path:
    """The package's config folder (scenarios the Runs tab offers)."""
    from flightwind_ros.core.paths import config_path

    return config_path()


class RosThread:
    """rclpy context + the station node, spun in a daemon thread until :meth:`stop`."""

    def __init__(self, params: dict | None = None):
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        from flightwind_ros.nodes.station_node import StationNode

        # the default context: the EventsExecutor served nothing of a node in a context of its own (measured)
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.context = rclpy.get_default_context()
        overrides = [a for k, v in (params or {}).items() for a in ("-p", f"{k}:={v}")]
        self.node = StationNode(cli_args=["--ros-args", *overrides] if overrides else None)
        try:   # 2-3x the single-threaded executor's throughput (measured on these 2-core machines): less of the GIL taken from the page
            from rclpy.experimental import EventsExecutor
            self.executor = EventsExecutor()
        except ImportError:  # pragma: no cover - older rclpy
            from rclpy.executors import SingleThreadedExecutor
            self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, name="station-ros", daemon=True)

    def _spin(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # one bad message or answer must not end the station's ROS side
                log.exception("station callback failed")

    def start(self) -> None:
        self.thread.start()

    def stop(self) -> None:
        import rclpy

        self._stop.set()
        self.thread.join(2.0)
        self.node.destroy_node()
        rclpy.try_shutdown()


def node_schemas() -> dict:
    """Node name -> full schema, of the nodes the page's controls address."""
    from flightwind_ros.nodes.grid_interface import GridInterfaceNode
    from flightwind_ros.nodes.quad_controller import QuadControllerNode
    from flightwind_ros.nodes.trajectory import TrajectoryNode
    from flightwind_ros.nodes.turbine_controller import TurbineControllerNode
    from flightwind_ros.nodes.wind_field import WindFieldNode

    return {f"{cls.NAMESPACE.rstrip('/')}/{cls.NODE_NAME}": cls.full_schema()
            for cls in (QuadControllerNode, TrajectoryNode, WindFieldNode, TurbineControllerNode, GridInterfaceNode)}


def serve(args: argparse.Namespace) -> int:
    """Run the station until SIGINT/SIGTERM."""
    try:
        from nicegui import app, ui
    except ImportError:
        print(EXTRA_HINT, file=sys.stderr)
        return 2
    from flightwind_ros.graph.runner import run_environment

    from .commands import CommandValidator
    from .runs import RunManager
    from .web import StationPage, TokenGuard, download_response

    if args.run and not 0.0 < args.duration <= RunManager.MAX_DURATION_S:
        print(f"flightwind station: --duration {args.duration:g}: expected a time limit in "
              f"(0, {RunManager.MAX_DURATION_S:g}] simulated s", file=sys.stderr)
        return 2
    env = run_environment()
    os.environ.update({k: env[k] for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")})
    token = None
    if args.host not in LOCAL_HOSTS:
        token = args.token or secrets.token_urlsafe(16)
        app.add_middleware(TokenGuard, token=token)
    runs_dir = Path(args.runs_dir).resolve()
    runs_dir.mkdir(parents=True, exist_ok=True)
    ros = RosThread({"decode_rate_hz": args.decode_rate})
    runs = RunManager(runs_dir, env=dict(os.environ))
    validator = CommandValidator(node_schemas())
    bridge = None
    if args.foxglove:
        from .foxglove_bridge import FoxgloveBridge

        bridge = FoxgloveBridge(ros.node, host=args.host, port=args.foxglove_port)
    app.add_static_files("/runs", str(runs_dir))
    app.get("/download/{what}")(lambda what: download_response(runs, what))

    @ui.page("/")
    def index():
        StationPage(ros.node, runs, validator, config_dir(), args.update_hz).build()

    def started() -> None:
        ros.start()
        if bridge is not None:
            bridge.start()
        if args.run:
            runs.start(args.scenario, args.duration, lockstep=not args.realtime)

    def stopping() -> None:
        runs.shutdown()
        if bridge is not None:
            bridge.stop()
        ros.stop()

    app.on_startup(started)
    app.on_shutdown(stopping)
    url = f"http://{args.host}:{args.port}/" + (f"?token={token}" if token else "")
    print(f"flightwind station: {url}  (ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}"
          + (f", Foxglove ws://{args.host}:{args.foxglove_port}" if args.foxglove else "") + ")", flush=True)
    if token:
        print(f"flightwind station: non-local bind: token {token} required on every request", flush=True)
    ui.run(host=args.host, port=args.port, title="flightwind station", reload=False, show=False,
           show_welcome_message=False, favicon="🛩", uvicorn_logging_level="warning",
           # a loaded machine can take seconds to load the page's scripts: keep its client that long
           reconnect_timeout=30.0)
    return 0


def register(sub, groups) -> None:
    """Add ``flightwind station``."""
    p = sub.add_parser("station", help="live web page for a running graph: plots, tuning, commands, runs",
                       description="Serve the ground station page and join the graph's ROS domain "
                                   "(ROS_DOMAIN_ID, or one chosen and printed): live plots, live tuning through "
                                   "ROS 2 parameters, commands, runs with their reports, a 3-D view; "
                                   "--foxglove also serves the graph to Foxglove. " + EXTRA_HINT + ".")
    p.add_argument("--scenario", default="default.yaml", help="scenario the Runs tab (and --run) starts")
    p.add_argument("--run", action="store_true", help="start a run of --scenario at once")
    p.add_argument("--duration", type=float, default=600.0, help="time limit of --run, simulated s")
    p.add_argument("--realtime", action="store_true", help="--run in real time instead of lockstep")
    p.add_argument("--host", default="127.0.0.1", help="bind address (not local: a token is required)")
    p.add_argument("--port", type=int, default=8080)
    p.add_argument("--token", default=None, help="token for a non-local bind (default: a random one, printed)")
    p.add_argument("--runs-dir", default="runs/station", help="where runs started from the page go")
    p.add_argument("--update-hz", type=float, default=10.0, help="plot refresh rate of the page")
    p.add_argument("--decode-rate", type=float, default=50.0, help="messages decoded per second and topic")
    p.add_argument("--foxglove", action="store_true", help="also serve a Foxglove WebSocket server")
    p.add_argument("--foxglove-port", type=int, default=8765)
    p.set_defaults(func=serve)
