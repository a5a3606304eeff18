"""wind_field: the wind of both systems from one seeded source.

Quadrotor side: the core scenario's wind model (``none | constant | step | dryden``,
:func:`flightwind_ros.wind.quad_wind.make_quad_wind`), sampled at ``quad.rate_hz`` at the vehicle's
latest true position and published on ``/quad/wind`` (world ENU, m/s), held by the
plant between samples as the batch runner does. Turbine side: the turbine scenario's
hub-height wind from ``turbine.wind.*`` (the turbine scenario's wind schema: steady, step, IEC EOG,
Kaimal/IEC turbulence, measured CSV; built by the turbine core's own factory
:func:`flightwind_ros.turbine.scenario.make_wind`) on ``/turbine/wind`` (x = downwind) at
``turbine.rate_hz``. The models draw from ``seed`` (the quadrotor's) and ``turbine.wind.seed``.
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry

from flightwind_ros.core.params import ConfigError, Param, ParamSchema, subtree
from flightwind_ros.turbine.graph_params import turbine_wind_schema
from flightwind_ros.quad.scenario import WIND_SCHEMA

from .msg_util import read_odometry, stamp_from_ns
from .node_base import SENSOR_SUB_QOS, FlightwindNode, run_node
from .ros_params import merge_schemas

NODE_SCHEMA = ParamSchema("wind_field", [
    Param("seed", 0, "seed of the quadrotor's turbulence", min=0),
    Param("quad.enabled", True, "publish /quad/wind"),
    Param("turbine.enabled", False, "publish /turbine/wind"),
    Param("turbine.rate_hz", 100.0, "hub wind rate", "Hz", min=0.1, max=2000.0),
    Param("turbine.plant_dt_s", 0.01, "turbine step: sample times are integer multiples of it", "s",
          min=1e-5, max=1.0),
    Param("command.turbine_offset_m_s", 0.0, "added to the hub wind from the next sample on (a live change sets "
          "a new mean wind speed)", "m/s", min=-30.0, max=30.0),
    Param("command.gust_m_s", 0.0, "peak of a 1-cosine gust on the hub wind: a live change to a non-zero value "
          "starts one at the next sample", "m/s", min=-20.0, max=20.0),
    Param("command.gust_duration_s", 10.0, "length of a commanded gust", "s", min=0.5, max=120.0),
])
SCHEMA = merge_schemas("wind_field", [merge_schemas("wind_field", {"": NODE_SCHEMA, "quad": WIND_SCHEMA}),
                                      turbine_wind_schema()])


class WindFieldNode(FlightwindNode):
    """Samples the wind models and publishes them."""

    NODE_NAME = "wind_field"
    SCHEMA = SCHEMA
    PUBLICATIONS = {"/quad/wind": ("geometry_msgs/msg/Vector3Stamped", "stream"),
                    "/turbine/wind": ("geometry_msgs/msg/Vector3Stamped", "stream")}
    TUNABLE = ("command.turbine_offset_m_s", "command.gust_m_s", "command.gust_duration_s")

    def setup(self) -> None:
        from flightwind_ros.wind.quad_wind import make_quad_wind

        p = self.params
        self.position = (0.0, 0.0, 0.0)
        self.quad_wind = None
        if p["quad.enabled"]:
            qp = subtree(p, "quad")
            if qp["model"] == "dryden" and qp["angular_span_m"] > 0:
                raise ConfigError("quad.angular_span_m", qp["angular_span_m"], "angular gusts reach the plant in the "
                                  "batch runner only (flightwind sim quad); /quad/wind carries the translational gust")
            self.quad_wind = make_quad_wind(qp, p["seed"])
            if self.quad_wind is not None:
                self.quad_wind.reset(p["seed"])
            self.publisher("/quad/wind")
            self.create_subscription(Odometry, "/quad/odometry", self._on_odometry, SENSOR_SUB_QOS, raw=True)
        self.turbine_wind = None
        if p["turbine.enabled"]:
            from flightwind_ros.turbine.graph_params import make_turbine_wind

            self.turbine_wind = make_turbine_wind(p)
            self.publisher("/turbine/wind")
        self._msg = Vector3Stamped()
        self._msg.header.frame_id = "map"
        #: a commanded gust: (start time s from t0, peak m/s, length s), or None
        self._gust = None

    def start(self) -> None:
        self.t0_ns = self.now_ns()
        p = self.params
        if p["quad.enabled"]:
            self.kq = 0
            self.q_period_ns = int(round(1e9 / p["quad.rate_hz"]))
            self._quad_sample()
            self.rate_timer("quad_wind", p["quad.rate_hz"], self._on_quad)
        if self.turbine_wind is not None:
            self.kt = 0
            dt = p["turbine.plant_dt_s"]
            self.t_period_s = max(1, int(round(1.0 / (p["turbine.rate_hz"] * dt)))) * dt
            self._turbine_sample()
            self.rate_timer("turbine_wind", 1.0 / self.t_period_s, self._on_turbine)

    def _on_odometry(self, data: bytes) -> None:
        self.position = read_odometry(data)[1:4]

    def _on_quad(self) -> None:
        due = (self.now_ns() - self.t0_ns) // self.q_period_ns
        while self.kq < due:   # every missed sample, with its own stamp
            self.kq += 1
            self._quad_sample()

    def _quad_sample(self) -> None:
        t_ns = self.t0_ns + self.kq * self.q_period_ns
        if self.quad_wind is None:
            w = (0.0, 0.0, 0.0)
        else:
            v = self.quad_wind.velocity(t_ns * 1e-9 - self.t0_ns * 1e-9, self.position)
            w = (float(v[0]), float(v[1]), float(v[2]))
        m = self._msg
        m.header.stamp = stamp_from_ns(t_ns)
        m.vector.x, m.vector.y, m.vector.z = w
        self.publish("/quad/wind", m)

    def apply_parameters(self, changed: dict) -> None:
        """A non-zero gust command starts a gust at the next turbine sample (the offset applies by itself)."""
        if "command.gust_m_s" in changed and changed["command.gust_m_s"] != 0.0 and self.turbine_wind is not None:
            self._gust = ((self.kt + 1) * self.t_period_s, changed["command.gust_m_s"],
                          self.params["command.gust_duration_s"])
            self.get_logger().info(f"gust of {self._gust[1]} m/s over {self._gust[2]} s from t = {self._gust[0]} s")

    def commanded_wind_m_s(self, t_s: float) -> float:
        """Wind added by the commands at ``t_s`` (s from the start): the offset plus the 1-cosine gust
        u = A/2 (1 - cos(2 pi tau / T)) for 0 <= tau <= T (the discrete gust shape of MIL-F-8785C)."""
        import math

        u = self.params["command.turbine_offset_m_s"]
        if self._gust is not None:
            t0, peak, length = self._gust
            tau = t_s - t0
            if 0.0 <= tau <= length:
                u += 0.5 * peak * (1.0 - math.cos(2.0 * math.pi * tau / length))
        return u

    def _on_turbine(self) -> None:
        self.apply_pending_parameters()
        due = (self.now_ns() - self.t0_ns) // int(round(self.t_period_s * 1e9))
        while self.kt < due:
            self.kt += 1
            self._turbine_sample()

    def _turbine_sample(self) -> None:
        t = self.kt * self.t_period_s
        m = self._msg
        m.header.stamp = stamp_from_ns(self.t0_ns + int(round(t * 1e9)))
        m.vector.x, m.vector.y, m.vector.z = (float(c) for c in self.turbine_wind(t))
        if self._gust is not None or self.params["command.turbine_offset_m_s"]:
            m.vector.x += self.commanded_wind_m_s(t)
        self.publish("/turbine/wind", m)


def main(args=None) -> None:
    """Console-script entry point."""
    sys.exit(run_node(WindFieldNode, args))


if __name__ == "__main__":
    main()
