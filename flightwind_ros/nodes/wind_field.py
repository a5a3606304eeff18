"""wind_field: the wind of both systems from one seeded source.

Quadrotor side: the core scenario's wind model (``none | constant | step | dryden``,
:func:`flightwind_ros.quad.sim.make_wind`), sampled at ``quad.rate_hz`` at the vehicle's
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

from flightwind_ros.core.params import Param, ParamSchema, subtree
from flightwind_ros.graph.turbine_resolve import turbine_wind_schema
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
])
SCHEMA = merge_schemas("wind_field", [merge_schemas("wind_field", {"": NODE_SCHEMA, "quad": WIND_SCHEMA}),
                                      turbine_wind_schema()])


class WindFieldNode(FlightwindNode):
    """Samples the wind models and publishes them."""

    NODE_NAME = "wind_field"
    SCHEMA = SCHEMA
    PUBLICATIONS = {"/quad/wind": ("geometry_msgs/msg/Vector3Stamped", "stream"),
                    "/turbine/wind": ("geometry_msgs/msg/Vector3Stamped", "stream")}

    def setup(self) -> None:
        from flightwind_ros.quad.sim import make_wind

        p = self.params
        self.position = (0.0, 0.0, 0.0)
        self.quad_wind = None
        if p["quad.enabled"]:
            qp = subtree(p, "quad")
            self.quad_wind = make_wind(qp, p["seed"])
            if self.quad_wind is not None:
                self.quad_wind.reset(p["seed"])
            self.publisher("/quad/wind")
            self.create_subscription(Odometry, "/quad/odometry", self._on_odometry, SENSOR_SUB_QOS, raw=True)
        self.turbine_wind = None
        if p["turbine.enabled"]:
            from flightwind_ros.graph.turbine_resolve import make_turbine_wind

            self.turbine_wind = make_turbine_wind(p)
            self.publisher("/turbine/wind")
        self._msg = Vector3Stamped()
        self._msg.header.frame_id = "map"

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

    def _on_turbine(self) -> None:
        due = (self.now_ns() - self.t0_ns) // int(round(self.t_period_s * 1e9))
        while self.kt < due:
            self.kt += 1
            self._turbine_sample()

    def _turbine_sample(self) -> None:
        t = self.kt * self.t_period_s
        m = self._msg
        m.header.stamp = stamp_from_ns(self.t0_ns + int(round(t * 1e9)))
        m.vector.x, m.vector.y, m.vector.z = (float(c) for c in self.turbine_wind(t))
        self.publish("/turbine/wind", m)


def main(args=None) -> None:
    """Console-script entry point."""
    sys.exit(run_node(WindFieldNode, args))


if __name__ == "__main__":
    main()
