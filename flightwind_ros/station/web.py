"""The station's web page (NiceGUI: Vue/Quasar, ECharts and three.js served by the station itself).

One page, tabs: Quadrotor and Turbine (live plots), 3-D (vehicle pose and path; turbine tower, nacelle,
rotor at its azimuth, blades at their pitch), Tuning & commands (ROS parameters of the graph's nodes),
Runs (start / stop / time-limit a scenario, its report and data), Topics (measured rates, status lines).
Plots refresh at ``update_hz`` from the decimated series of :class:`~flightwind_ros.station.state.StationState`;
only the open tab's plots are sent. The page never blocks on ROS: requests are queued to the node's
thread and their answers picked up by the page's timer.
"""
from __future__ import annotations

import math
import shutil
import time
from collections import deque
from pathlib import Path

from flightwind_ros.core.params import ConfigError

from .commands import CONTROLS, NODE_TITLES, CommandValidator
from .runs import RunManager, scenario_files
from .signals import PLOTS

#: the turbine drawn in the 3-D view, m (NREL 5-MW: hub height 90 m, R = 63 m; Jonkman et al. 2009)
HUB_HEIGHT_M = 90.0
ROTOR_RADIUS_M = 63.0


def format_value(v) -> str:
    """A parameter value as the page shows it (``4, 4, 1000``)."""
    return ", ".join(f"{x:g}" for x in v) if isinstance(v, (list, tuple)) else f"{v:g}" if isinstance(
        v, float) else str(v)


def chart_options(title: str, curves: list[tuple[str, str]], xy: bool) -> dict:
    """ECharts options of one plot (no animation: it is redrawn at the update rate)."""
    return {
        "animation": False,
        "title": {"text": title, "textStyle": {"fontSize": 13}},
        "legend": {"top": 20},
        "grid": {"top": 50, "bottom": 30, "left": 50, "right": 15},
        "tooltip": {"trigger": "axis"},
        "xAxis": {"type": "value", "scale": True, "name": "x (m)" if xy else "t (s)"},
        "yAxis": {"type": "value", "scale": True},
        "series": [{"name": label, "type": "line", "showSymbol": False, "data": []} for _, label in curves],
    }


class StationPage:
    """Builds the page for one browser client; :meth:`refresh` runs at the update rate."""

    def __init__(self, node, runs: RunManager, validator: CommandValidator, config_dir: Path, update_hz: float):
        self.node = node
        self.state = node.state
        self.runs = runs
        self.validator = validator
        self.config_dir = config_dir
        self.update_hz = update_hz
        self.answers: dict[str, tuple] = {}
        self.sent_at: dict[str, float] = {}
        self.readback: dict[str, object] = {}
        self.initial: dict[str, object] = {}
        self.refreshes = 0
        self._ticks: deque[float] = deque(maxlen=4 * int(update_hz) + 1)

    # ------------------------------------------------------------------ layout
    def build(self) -> None:
        from nicegui import ui

        with ui.header().classes("items-center"):
            ui.label("flightwind station").classes("text-lg")
            self.sim_label = ui.label("t = - s").props('data-testid="sim-time"')
            self.link_label = ui.label("waiting for a graph").props('data-testid="graph-state"')
            self.rate_label = ui.label("").props('data-testid="update-rate"')
        with ui.tabs() as self.tabs:
            for name in ("Quadrotor", "Turbine", "3-D", "Tuning & commands", "Runs", "Topics"):
                ui.tab(name).props(f'data-testid="tab-{name.split()[0].lower()}"')
        self.tabs.value = "Quadrotor"
        self.charts: dict[str, tuple] = {}
        with ui.tab_panels(self.tabs, value="Quadrotor").classes("w-full"):
            with ui.tab_panel("Quadrotor").props('data-testid="panel-quadrotor"'):
                self._plots([k for k in PLOTS if k.startswith("quad")])
            with ui.tab_panel("Turbine").props('data-testid="panel-turbine"'):
                self._plots([k for k in PLOTS if not k.startswith("quad")])
            with ui.tab_panel("3-D").props('data-testid="panel-3-d"'):
                self._scenes()
            with ui.tab_panel("Tuning & commands").props('data-testid="panel-tuning"'):
                self._controls()
            with ui.tab_panel("Runs").props('data-testid="panel-runs"'):
                self._runs_panel()
            with ui.tab_panel("Topics").props('data-testid="panel-topics"'):
                self.topic_table = ui.table(columns=[
                    {"name": "topic", "label": "topic", "field": "topic", "align": "left"},
                    {"name": "rate_hz", "label": "rate (Hz)", "field": "rate_hz"},
                    {"name": "count", "label": "messages", "field": "count"}], rows=[], row_key="topic"
                ).props('data-testid="topic-table" dense')
                self.status_table = ui.table(columns=[
                    {"name": "node", "label": "node", "field": "node", "align": "left"},
                    {"name": "level", "label": "level", "field": "level"},
                    {"name": "message", "label": "status", "field": "message", "align": "left"},
                    {"name": "values", "label": "values", "field": "values", "align": "left"}],
                    rows=[], row_key="node").props('data-testid="status-table" dense')
        ui.timer(1.0 / self.update_hz, self.refresh)

    def _plots(self, ids: list[str]) -> None:
        from nicegui import ui

        with ui.grid(columns=3).classes("w-full"):
            for pid in ids:
                title, curves = PLOTS[pid]
                ch = ui.echart(chart_options(title, curves, pid.endswith("_xy"))).classes("h-64").props(
                    f'data-testid="plot-{pid}"')
                self.charts[pid] = (ch, curves)

    def _scenes(self) -> None:
        from nicegui import ui

        with ui.row():
            with ui.scene(480, 360).props('data-testid="scene-quad"') as self.quad_scene:
                self.quad_body = ui.scene.box(0.45, 0.45, 0.08).material("#1565c0")
                self.quad_path = ui.scene.point_cloud([[0.0, 0.0, 0.0]], point_size=0.05).material("#e65100")
            self.quad_scene.move_camera(x=-6, y=-6, z=5, look_at_z=1)
            with ui.scene(480, 360).props('data-testid="scene-turbine"') as self.turb_scene:
                ui.scene.cylinder(2.0, 3.0, HUB_HEIGHT_M).rotate(math.pi / 2, 0, 0).move(z=HUB_HEIGHT_M / 2)
                ui.scene.box(12.0, 4.0, 4.0).move(x=4.0, z=HUB_HEIGHT_M).material("#9e9e9e")
                with ui.scene.group().move(x=-3.0, z=HUB_HEIGHT_M) as self.rotor:
                    ui.scene.sphere(2.0).material("#616161")
                    self.blades = []
                    for k in range(3):
                        with ui.scene.group().rotate(2 * math.pi * k / 3, 0, 0):
                            self.blades.append(ui.scene.box(0.5, 3.5, ROTOR_RADIUS_M).move(
                                z=ROTOR_RADIUS_M / 2).material("#eeeeee"))
            self.turb_scene.move_camera(x=-160, y=-120, z=110, look_at_z=70)

    def _controls(self) -> None:
        """One card per node of the graph (:data:`~.commands.NODE_TITLES`), a row per parameter."""
        from nicegui import ui

        self.inputs = {}
        self.messages = {}
        with ui.grid(columns=2).classes("w-full gap-2"):
            for node, title in NODE_TITLES.items():
                controls = [c for c in CONTROLS if c.node == node]
                if node not in self.validator.schemas or not controls:
                    continue
                with ui.card().classes("w-full").props(f'data-testid="group-{node.strip("/").replace("/", "-")}"'):
                    ui.label(title).classes("text-subtitle1")
                    ui.label(node).classes("text-caption text-grey-7")
                    for c in controls:
                        self._control_row(c)

    def _control_row(self, c) -> None:
        from nicegui import ui

        param = self.validator.param_of(c)
        with ui.row().classes("items-center w-full no-wrap"):
            if param.choices:
                inp = ui.select(list(param.choices), value=param.default, label=c.label)
            else:
                inp = ui.input(c.label, value=format_value(param.default))
            inp.classes("w-72").props(f'data-testid="input-{c.key}" dense')
            # the node's present value replaces the schema default when it answers
            self.node.request_get(c.node, c.param, lambda ok, v, _k=c.key: ok and self.initial.__setitem__(_k, v))
            ui.button(c.action, on_click=lambda _e, _k=c.key: self.apply(_k)).props(
                f'data-testid="apply-{c.key}" dense')
        self.messages[c.key] = ui.label("").classes("text-caption").props(f'data-testid="msg-{c.key}"')
        self.inputs[c.key] = inp

    def _runs_panel(self) -> None:
        from nicegui import ui

        scen = scenario_files(self.config_dir)
        with ui.row().classes("items-center"):
            self.run_scenario = ui.select(scen, value="default.yaml" if "default.yaml" in scen else (scen or [None])[0],
                                          label="scenario").classes("w-64").props('data-testid="run-scenario"')
            self.run_duration = ui.number("time limit (s, simulated)", value=10.0, min=0.1,
                                          max=RunManager.MAX_DURATION_S).props('data-testid="run-duration"')
            self.run_lockstep = ui.checkbox("lockstep", value=True)
            ui.button("Start run", on_click=self.start_run).props('data-testid="run-start"')
            ui.button("Stop", on_click=self.stop_run).props('data-testid="run-stop"')
        self.run_state = ui.label("no run started from this station").props('data-testid="run-state"')
        with ui.row():
            self.report_link = ui.link("open the report", "#", new_tab=True).props('data-testid="report-link"')
            self.bag_link = ui.link("bag (.zip)", "/download/bag")
            self.metrics_link = ui.link("metrics.json", "/download/metrics")
            self.csv_link = ui.link("CSV (.zip)", "/download/csv")
        for el in (self.report_link, self.bag_link, self.metrics_link, self.csv_link):
            el.set_visibility(False)

    # ------------------------------------------------------------------ actions
    def apply(self, key: str) -> None:
        """Validate a control's entry; send it, or show the schema's message and send nothing."""
        text = self.inputs[key].value
        try:
            c, value = self.validator.validate(key, text)
        except ConfigError as exc:
            self.messages[key].set_text(f"rejected: {exc}")
            return
        self.messages[key].set_text("sent…")
        self.sent_at[key] = time.monotonic()
        self.answers.pop(key, None)

        def done(ok, reason, _k=key, _c=c):
            self.answers[_k] = (ok, reason, time.monotonic() - self.sent_at[_k])
            if ok:
                self.node.request_get(_c.node, _c.param, lambda ok2, v, _kk=_k: self.readback.__setitem__(_kk, v))
        self.node.request_set(c.node, c.param, value, done)

    def start_run(self) -> None:
        try:
            self.runs.start(self.run_scenario.value, float(self.run_duration.value or 0.0), self.run_lockstep.value)
        except ConfigError as exc:
            self.run_state.set_text(f"not started: {exc}")

    def stop_run(self) -> None:
        if not self.runs.stop():
            self.run_state.set_text("no run to stop")

    # ------------------------------------------------------------------ updates
    def update_rate_hz(self) -> float:
        """Measured refresh rate of this page (over the last few seconds)."""
        t = self._ticks
        return (len(t) - 1) / (t[-1] - t[0]) if len(t) > 1 and t[-1] > t[0] else 0.0

    def refresh(self) -> None:
        st = self.state
        self.refreshes += 1
        self._ticks.append(time.monotonic())
        if self.refreshes % max(1, int(self.update_hz)) == 0:
            self.rate_label.set_text(f"page updates {self.update_rate_hz():.1f} Hz")
        alive = time.monotonic() - self.node.last_message_wall_s < 3.0
        self.sim_label.set_text(f"t = {st.sim_time_s:.2f} s (simulated)")
        self.link_label.set_text("graph live" if alive else "no data from a graph")
        tab = self.tabs.value
        if tab in ("Quadrotor", "Turbine"):
            for pid, (ch, curves) in self.charts.items():
                if pid.startswith("quad") != (tab == "Quadrotor"):
                    continue
                data = st.plot_data([s for s, _ in curves])
                for i, (s, _) in enumerate(curves):
                    ch.options["series"][i]["data"] = data[s]
                ch.update()
        elif tab == "3-D" and self.refreshes % 2 == 0:
            self._refresh_scene()
        elif tab == "Topics" and self.refreshes % max(1, int(self.update_hz)) == 0:
            self.topic_table.rows = st.topic_table()
            self.topic_table.update()
            with st.lock:
                lines = list(st.status.values())
            self.status_table.rows = [{"node": s.node, "level": s.level, "message": s.message,
                                       "values": ", ".join(f"{k}={v}" for k, v in s.values.items())} for s in lines]
            self.status_table.update()
        for key in list(self.initial):
            self.inputs[key].value = format_value(self.initial.pop(key))
        for key, (ok, reason, dt) in list(self.answers.items()):
            rb = self.readback.get(key)
            if ok:
                self.messages[key].set_text(f"accepted in {1e3 * dt:.0f} ms" + (f"; node reads back {rb}"
                                                                                  if rb is not None else ""))
            else:
                self.messages[key].set_text(f"rejected: {reason}")
            if not ok or rb is not None:
                del self.answers[key]
                self.readback.pop(key, None)
        self._refresh_run()

    def _refresh_scene(self) -> None:
        st = self.state
        with st.lock:
            lt = dict(st.latest)
            path = list(st.path)
        if "quad.x_m" in lt:
            self.quad_body.move(lt["quad.x_m"], lt["quad.y_m"], lt["quad.z_m"])
            w, x, y, z = lt["quad.qw"], lt["quad.qx"], lt["quad.qy"], lt["quad.qz"]
            self.quad_body.rotate_R([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
            if path:
                self.quad_path.set_points([list(p) for p in path])
        if "turbine.azimuth_rad" in lt:
            self.rotor.rotate(lt["turbine.azimuth_rad"] % (2 * math.pi), 0, 0)
            pitch = math.radians(lt.get("turbine.pitch_deg", 0.0))
            for b in self.blades:
                b.rotate(0, 0, pitch)

    def _refresh_run(self) -> None:
        run = self.runs.current
        if run is None:
            return
        self.run_state.set_text(f"{run.scenario}: {run.state}" + (f" ({run.detail})" if run.detail else "")
                                + f" — {run.folder}")
        done = self.runs.last is run and run.report.exists()
        if done and not self.report_link.visible:
            rel = run.report.relative_to(self.runs.runs_dir).as_posix()
            self.report_link.props(f'href="/runs/{rel}"')
            for el in (self.report_link, self.bag_link, self.metrics_link, self.csv_link):
                el.set_visibility(True)


def download_response(runs: RunManager, what: str):
    """The last run's bag (zipped), metrics.json or CSV tables (zipped) as a file response."""
    from fastapi import HTTPException
    from fastapi.responses import FileResponse

    run = runs.last
    if run is None:
        raise HTTPException(404, "no finished run")
    if what == "metrics":
        if not run.metrics.exists():
            raise HTTPException(404, "the run has no metrics.json")
        return FileResponse(run.metrics, filename="metrics.json")
    src = {"bag": run.bag, "csv": run.csv_dir}.get(what)
    if src is None or not src.exists():
        raise HTTPException(404, f"nothing to download as {what!r}")
    archive = run.folder / f"{what}.zip"
    if not archive.exists():
        shutil.make_archive(str(archive.with_suffix("")), "zip", root_dir=src)
    return FileResponse(archive, filename=f"{run.folder.name}-{what}.zip")


class TokenGuard:
    """ASGI middleware: every HTTP request and WebSocket needs the token (query ``token=`` or its cookie)."""

    COOKIE = "flightwind_station_token"

    def __init__(self, app, token: str):
        self.app = app
        self.token = token

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        from urllib.parse import parse_qs

        query = parse_qs(scope.get("query_string", b"").decode())
        cookies = {}
        for k, v in scope.get("headers", []):
            if k == b"cookie":
                for part in v.decode().split(";"):
                    if "=" in part:
                        a, b = part.strip().split("=", 1)
                        cookies[a] = b
        given = query.get("token", [None])[0]
        if given != self.token and cookies.get(self.COOKIE) != self.token:
            if scope["type"] == "websocket":
                await send({"type": "websocket.close", "code": 4401})
                return
            await send({"type": "http.response.start", "status": 401,
                        "headers": [(b"content-type", b"text/plain")]})
            await send({"type": "http.response.body", "body": b"flightwind station: token required\n"})
            return
        if given == self.token and scope["type"] == "http":
            async def send_with_cookie(msg):
                if msg["type"] == "http.response.start":
                    msg.setdefault("headers", [])
                    msg["headers"] = list(msg["headers"]) + [
                        (b"set-cookie", f"{self.COOKIE}={self.token}; HttpOnly; SameSite=Strict; Path=/".encode())]
                await send(msg)
            return await self.app(scope, receive, send_with_cookie)
        return await self.app(scope, receive, send)
