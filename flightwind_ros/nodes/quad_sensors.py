"""quad_sensors: sensor processing of the quadrotor — the state estimator over IMU, GPS, baro, mag.

Wraps :class:`flightwind_ros.quad.estimator.StateEstimator` (complementary attitude
filter + delayed-fix position filter). The sensor *models* are sampled inside
``quad_plant`` at the physics sub-step where each is due (see that node); this node
gets their messages, applies them in the batch runner's order (per instant: IMU,
then GPS, baro, mag) and publishes ``/quad/estimate`` (nav_msgs/Odometry, same
layout as the truth odometry, stamped with the IMU sample time) after every IMU
sample. It aligns once on the first truth odometry (pre-flight alignment at a known
state, as the batch runner does at t = 0) and publishes the aligned estimate then.

The IMU factory calibration the estimator uses comes from the same seeded
SensorSuite as the plant's (``seed`` must match the plant's).
"""
from __future__ import annotations

import sys
from types import SimpleNamespace

from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import FluidPressure, Imu, MagneticField, NavSatFix

from flightwind_ros.core.params import Param, ParamSchema, subtree
from flightwind_ros.core.rotations import body_to_world_xyz as body_to_world, world_to_body_xyz
from flightwind_ros.quad.estimator import ESTIMATOR_SCHEMA
from flightwind_ros.quad.vehicle import VEHICLE_SCHEMA

from .msg_util import ns_from_stamp, read_imu, read_odometry, step_time, stamp_from_ns
from .node_base import SENSOR_QUEUE_QOS, SENSOR_SUB_QOS, FlightwindNode, run_node
from .ros_params import merge_schemas

NODE_SCHEMA = ParamSchema("quad_sensors", [
    Param("seed", 0, "seed of the sensor suite (must equal quad_plant's: IMU calibration)", min=0),
])
SCHEMA = merge_schemas("quad_sensors", {"": NODE_SCHEMA, "vehicle": VEHICLE_SCHEMA, "estimator": ESTIMATOR_SCHEMA})

RANK = {"gps": 1, "baro": 2, "mag": 3}


def odometry_world_velocity(o: Odometry) -> tuple:
    """World-frame velocity of an Odometry whose twist is in the body frame (child_frame_id)."""
    q = o.pose.pose.orientation
    v = o.twist.twist.linear
    return body_to_world(q.w, q.x, q.y, q.z, v.x, v.y, v.z)


def fill_odometry(o: Odometry, p, v_world, q_wxyz, omega) -> None:
    """Fill pose + body-frame twist of ``o`` from world position/velocity, attitude and body rate."""
    pp = o.pose.pose
    pp.position.x, pp.position.y, pp.position.z = float(p[0]), float(p[1]), float(p[2])
    qw, qx, qy, qz = (float(c) for c in q_wxyz)
    pp.orientation.w, pp.orientation.x, pp.orientation.y, pp.orientation.z = qw, qx, qy, qz
    tl = o.twist.twist.linear
    tl.x, tl.y, tl.z = world_to_body_xyz(qw, qx, qy, qz, *(float(c) for c in v_world))
    ta = o.twist.twist.angular
    ta.x, ta.y, ta.z = (float(c) for c in omega)


class QuadSensorsNode(FlightwindNode):
    """ROS wrapper of the StateEstimator."""

    NODE_NAME = "quad_sensors"
    NAMESPACE = "/quad"
    SCHEMA = SCHEMA
    PUBLICATIONS = {"estimate": ("nav_msgs/msg/Odometry", "stream")}

    def setup(self) -> None:
        from flightwind_ros.quad.baro import pressure_altitude_m
        from flightwind_ros.quad.estimator import StateEstimator
        from flightwind_ros.quad.geodesy import LocalFrame
        from flightwind_ros.quad.sensors import SensorSuite
        from flightwind_ros.quad.vehicle import Vehicle

        p = self.params
        veh = Vehicle.from_flat(subtree(p, "vehicle"))
        self.dt_s = veh.plant_dt_s
        suite = SensorSuite(veh, p["seed"], self.dt_s)
        self.est = StateEstimator(subtree(p, "estimator"), veh, suite.imu)
        P = veh.params
        self.frame = LocalFrame(P["gps.origin_lat_deg"], P["gps.origin_lon_deg"], P["gps.origin_alt_m"])
        self._p0, self._t0k = float(P["baro.ground_pressure_pa"]), float(P["baro.ground_temperature_k"])
        self._alt = pressure_altitude_m
        self.origin_ns = None
        self.imu_seen = False
        self.pending: list[tuple[int, int, int, object]] = []   # (time ns, rank, seq, payload)
        self._seq = 0
        self._gps_pos: dict[int, NavSatFix] = {}
        self._gps_vel: dict[int, TwistStamped] = {}
        self.publisher("estimate")
        self._out = Odometry()
        self._out.header.frame_id = "map"
        self._out.child_frame_id = "base_link"
        self.latency_ns: list[int] = []
        # Creation order matters under lockstep: messages of one instant are delivered together and the
        # executor serves subscriptions in creation order, so the IMU (the trigger) comes last.
        # raw CDR (msg_util readers) on the two 125-250 Hz inputs: no message tree built per sample
        self._odom_sub = self.create_subscription(Odometry, "odometry", self._on_odometry, SENSOR_SUB_QOS, raw=True)
        self.create_subscription(NavSatFix, "gps", self._on_gps, SENSOR_QUEUE_QOS)
        self.create_subscription(TwistStamped, "gps/velocity", self._on_gps_velocity, SENSOR_QUEUE_QOS)
        self.create_subscription(FluidPressure, "baro", self._on_baro, SENSOR_QUEUE_QOS)
        self.create_subscription(MagneticField, "mag", self._on_mag, SENSOR_QUEUE_QOS)
        self.create_subscription(Imu, "imu", self._on_imu, SENSOR_QUEUE_QOS, raw=True)

    def warm_up(self) -> None:
        """Every estimator update once on a copy (IMU, GPS, baro, mag) and one message conversion: loads
        the compiled kernels before the first real IMU sample (measured: ~150 ms on the first one)."""
        import copy

        est = copy.deepcopy(self.est)
        est.reset(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))
        for k in range(1, 4):
            est.update_imu(k * self.dt_s, [0.0, 0.0, 9.81], [0.0, 0.0, 0.0])
        enu = self.frame.to_enu(*self.frame.to_geodetic((0.0, 0.0, 0.0)))
        est.update_gps(SimpleNamespace(t_measured_s=2 * self.dt_s, position_enu_m=enu,
                                       velocity_enu_m_s=(0.0, 0.0, 0.0)))
        est.update_baro(self._alt(self._p0, self._p0, self._t0k))
        est.update_mag([2e-5, 0.0, -4e-5])
        p, v, q, w = est.state
        fill_odometry(Odometry(), p, v, q, w)

    # ------------------------------------------------------------------ helpers
    def _t(self, t_ns: int) -> float:
        return step_time(t_ns - self.origin_ns, self.dt_s)[1]

    def _push(self, t_ns: int, kind: str, payload) -> None:
        self._seq += 1
        self.pending.append((t_ns, RANK[kind], self._seq, (kind, payload)))

    def _apply(self, item) -> None:
        kind, payload = item[3]
        if kind == "gps":
            self.est.update_gps(payload)
        elif kind == "baro":
            self.est.update_baro(payload)
        else:
            self.est.update_mag(payload)

    # ------------------------------------------------------------------ callbacks
    def _on_odometry(self, data: bytes) -> None:
        if self.imu_seen:
            # aligned and flying: the truth is not needed any more; in real time drop the subscription
            # (125 deliveries/s less in this high-priority process); lockstep keeps its entities fixed
            if not self.externally_driven and self._odom_sub is not None:
                self.destroy_subscription(self._odom_sub)
                self._odom_sub = None
            return
        t_ns, px, py, pz, qx, qy, qz, qw, vx, vy, vz, *_ = read_odometry(data)
        if self.origin_ns is not None:
            # aligned but the plant waits for a first command: keep offering the aligned estimate
            self._publish(t_ns)
            return
        self.origin_ns = t_ns
        self.est.reset(0.0, (px, py, pz), body_to_world(qw, qx, qy, qz, vx, vy, vz), (qw, qx, qy, qz))
        self._publish(t_ns)

    def _on_gps(self, msg: NavSatFix) -> None:
        self._gps_pos[ns_from_stamp(msg.header.stamp)] = msg
        self._pair_gps()

    def _on_gps_velocity(self, msg: TwistStamped) -> None:
        self._gps_vel[ns_from_stamp(msg.header.stamp)] = msg
        self._pair_gps()

    def _pair_gps(self) -> None:
        if self.origin_ns is None:
            return
        for t_ns in sorted(set(self._gps_pos) & set(self._gps_vel)):
            fix, vel = self._gps_pos.pop(t_ns), self._gps_vel.pop(t_ns).twist.linear
            enu = self.frame.to_enu(fix.latitude, fix.longitude, fix.altitude)
            payload = SimpleNamespace(t_measured_s=self._t(t_ns), position_enu_m=enu,
                                      velocity_enu_m_s=(vel.x, vel.y, vel.z))
            # a fix is fused when it is delivered (receive time), after the IMU sample of that instant
            self._push(self.now_ns(), "gps", payload)

    def _on_baro(self, msg: FluidPressure) -> None:
        self._push(ns_from_stamp(msg.header.stamp), "baro", self._alt(msg.fluid_pressure, self._p0, self._t0k))

    def _on_mag(self, msg: MagneticField) -> None:
        m = msg.magnetic_field
        self._push(ns_from_stamp(msg.header.stamp), "mag", [m.x, m.y, m.z])

    def _on_imu(self, data: bytes) -> None:
        if self.origin_ns is None:
            return
        self.imu_seen = True
        t_ns, _, _, _, _, gx, gy, gz, ax, ay, az = read_imu(data)
        if self.tracing:
            self.trace("imu_receive", t_ns)
        pend = sorted(self.pending)
        before = [it for it in pend if it[0] < t_ns]
        same = [it for it in pend if it[0] == t_ns]
        self.pending = [it for it in pend if it[0] > t_ns]
        for it in before:
            self._apply(it)
        self.est.update_imu(self._t(t_ns), [ax, ay, az], [gx, gy, gz])
        for it in same:
            self._apply(it)
        self._publish(t_ns)
        if self.tracing:
            self.trace("estimate_publish", t_ns)

    def _publish(self, t_ns: int) -> None:
        p, v, q, w = self.est.state
        o = self._out
        o.header.stamp = stamp_from_ns(t_ns)
        fill_odometry(o, p, v, q, w)
        self.publish("estimate", o)


def main(args=None) -> None:
    """Console-script entry point."""
    sys.exit(run_node(QuadSensorsNode, args))


if __name__ == "__main__":
    main()
