"""quad_controller: LQR position loop -> attitude PID (or sliding mode) -> X mixer.

Wraps :class:`flightwind_ros.quad.controller.QuadController`. Runs one attitude
sample per state message (``/quad/estimate``, or the truth ``/quad/odometry`` with
``state_source: odometry``): the loop is triggered by the sensor data as on a
flight controller, the position loop runs every ``attitude.rate_hz /
position.rate_hz`` samples inside the core. The reference is the latest
``/quad/reference``, the battery voltage the latest ``/quad/battery``. Publishes
``/quad/motor_command`` (JointState rotor_0..3, ``effort`` = throttle 0..1, reliable)
and ``/quad/status``. Sensor-to-actuator latency (state stamp = IMU sample time ->
command publish) is measured per sample and written to the stats file.
"""
from __future__ import annotations

import sys

from nav_msgs.msg import Odometry
from sensor_msgs.msg import BatteryState, JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from flightwind_ros.core.params import ConfigError, Param, ParamSchema, subtree
from flightwind_ros.quad.controller import CONTROLLER_SCHEMA
from flightwind_ros.quad.vehicle import VEHICLE_SCHEMA

from .fault_hooks import FAULT_EVENTS_PUBLICATION, FAULTS_PARAM, NodeFaults
from .msg_util import diagnostic, ns_from_stamp, read_battery_voltage, read_odometry
from .node_base import NEWEST_ONLY_QOS, SENSOR_SUB_QOS, FlightwindNode, percentile_summary, run_node
from .quad_sensors import body_to_world
from .ros_params import merge_schemas

ROTORS = ["rotor_0", "rotor_1", "rotor_2", "rotor_3"]

NODE_SCHEMA = ParamSchema("quad_controller", [
    Param("state_source", "estimate", "state the controller uses", choices=("estimate", "odometry")),
    Param("status_rate_hz", 2.0, "diagnostics rate (in attitude samples)", "Hz", min=0.1, max=100.0),
    Param("check_bandwidth", True, "check the controller's bandwidth rule at start-up (python-control, about "
          "1 CPU s); `flightwind run` checks it once while resolving the scenario and sets this false"),
    FAULTS_PARAM,
])
SCHEMA = merge_schemas("quad_controller", {"": NODE_SCHEMA, "vehicle": VEHICLE_SCHEMA,
                                           "controller": CONTROLLER_SCHEMA})


class QuadControllerNode(FlightwindNode):
    """ROS wrapper of QuadController."""

    NODE_NAME = "quad_controller"
    NAMESPACE = "/quad"
    SCHEMA = SCHEMA
    PUBLICATIONS = {"motor_command": ("sensor_msgs/msg/JointState", "command"),
                    "status": ("diagnostic_msgs/msg/DiagnosticArray", "stream"), **FAULT_EVENTS_PUBLICATION}
    #: the LQR position-loop weights (a change recomputes the gain) and the attitude PID gains, applied at the
    #: next attitude sample
    TUNABLE = ("controller.position.q_position", "controller.position.q_velocity",
               "controller.position.q_integral", "controller.position.r_acceleration",
               "controller.attitude.kp", "controller.attitude.ki", "controller.attitude.kd")

    def setup(self) -> None:
        from flightwind_ros.quad.controller import QuadController, Reference
        from flightwind_ros.quad.vehicle import Vehicle

        p = self.params
        veh = Vehicle.from_flat(subtree(p, "vehicle"))
        cp = subtree(p, "controller")
        self.ctrl = QuadController(cp, veh, check_bandwidth=p["check_bandwidth"])
        self.Reference = Reference
        self.ref = None
        self.v_batt = None
        self.t_first_ns = None
        self.samples = 0
        self.n_status = max(1, int(round(cp["attitude.rate_hz"] / p["status_rate_hz"])))
        self.latency_ns: list[int] = []
        self.publisher("motor_command")
        self.publisher("status")
        self._cmd = JointState()
        self._cmd.name = ROTORS
        # battery and reference before the trigger: under lockstep the executor serves them first
        # battery and state as raw CDR read by msg_util (no message tree per sample)
        self.create_subscription(BatteryState, "battery", self._on_battery, SENSOR_SUB_QOS, raw=True)
        self.create_subscription(MultiDOFJointTrajectory, "reference", self._on_reference, SENSOR_SUB_QOS)
        # the failsafe (quad/failsafe.py): its decisions go out on /faults/events; its clocks are the stamps (ns)
        # of the last setpoint and of the last GPS fix
        from flightwind_ros.quad.faults import QUAD_FAULTS

        self.faults = NodeFaults(self, QUAD_FAULTS)
        self.ctrl.failsafe.timeline = self.faults.timeline
        self._ref_ns = self._gps_ns = None
        if cp["failsafe.enabled"]:
            from sensor_msgs.msg import NavSatFix

            self.create_subscription(NavSatFix, "gps", self._on_gps, SENSOR_SUB_QOS)
        # the trigger: the newest state only (a stale one is overwritten, not worked off after a stall)
        self.create_subscription(Odometry, p["state_source"], self._on_state, NEWEST_ONLY_QOS, raw=True)

    def warm_up(self) -> None:
        """Two samples (position + attitude loop) on a copy of the controller: loads its kernels."""
        import copy

        c = copy.deepcopy(self.ctrl)
        v = c.vehicle.nominal_voltage_v
        c.reset(v)
        ref = self.Reference((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
        for k in range(2 * c.n_pos):
            c.step(k * 0.004, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), ref, v)

    def check_parameters(self, values: dict, changed: dict) -> None:
        """A new weight must give a stabilising LQR within the eigenvalue bound (the design raises otherwise);
        new attitude gains need the PID attitude law; either must keep the cascade's bandwidth rule."""
        from flightwind_ros.quad.attitude_pid import AttitudePID
        from flightwind_ros.quad.controller import check_bandwidth_rule
        from flightwind_ros.quad.lqr_position import design

        name = next(iter(changed))
        if self.ctrl.position is None:
            raise ConfigError(name, changed[name], "live gains apply to controller.type 'cascade' only")
        cp = subtree(values, "controller")
        if any(k.startswith("controller.position.") for k in changed):
            design(cp)
        if any(k.startswith("controller.attitude.") for k in changed) and not isinstance(self.ctrl.attitude,
                                                                                           AttitudePID):
            raise ConfigError(name, changed[name], "attitude gains apply to controller.attitude.law 'pid' only")
        check_bandwidth_rule(cp, self.ctrl.vehicle)

    def apply_parameters(self, changed: dict) -> None:
        """Recompute the LQR gain from new weights, or load new attitude PID gains (integrator states kept)."""
        from flightwind_ros.quad.lqr_position import design

        inner = {k[len("controller."):]: v for k, v in changed.items()}
        if any(k.startswith("attitude.") for k in inner):
            self.ctrl.attitude.set_gains(inner)
            self.get_logger().info(f"attitude gains: kp {self.ctrl.attitude.kp}, ki {self.ctrl.attitude.ki}, "
                                   f"kd {self.ctrl.attitude.kd}")
        pos_changes = {k: v for k, v in inner.items() if k.startswith("position.")}
        if pos_changes:
            pos = self.ctrl.position
            pos.p.update(pos_changes)
            pos.design = design(pos.p)
            pos.gains = pos.design["axis_gains"]
            self.get_logger().info(f"LQR gain recomputed: per-axis (ki, kp, kd) = {pos.gains}")

    def position_gains(self) -> list:
        """The position loop's present per-axis (ki, kp, kd) gains."""
        return [list(g) for g in self.ctrl.position.gains] if self.ctrl.position is not None else []

    def _on_battery(self, data: bytes) -> None:
        self.v_batt = read_battery_voltage(data)[1]

    def _on_gps(self, msg) -> None:
        self._gps_ns = ns_from_stamp(msg.header.stamp)

    def _on_reference(self, msg: MultiDOFJointTrajectory) -> None:
        import math

        if not msg.points:
            return
        self._ref_ns = ns_from_stamp(msg.header.stamp)
        pt = msg.points[0]
        tr, v, a = pt.transforms[0], pt.velocities[0].linear, pt.accelerations[0].linear
        yaw = 2.0 * math.atan2(tr.rotation.z, tr.rotation.w)
        self.ref = self.Reference((tr.translation.x, tr.translation.y, tr.translation.z), (v.x, v.y, v.z),
                                  (a.x, a.y, a.z), yaw)

    def _on_state(self, data: bytes) -> None:
        if self.ref is None or self.v_batt is None:
            return   # not armed before a reference and a battery reading exist
        self.apply_pending_parameters()
        t_ns, px, py, pz, qx, qy, qz, qw, vx, vy, vz, wx, wy, wz = read_odometry(data)
        if self.tracing:
            self.trace("estimate_receive", t_ns)
        if self.t_first_ns is None:
            self.t_first_ns = t_ns
            self.ctrl.reset(self.v_batt)
        fs = self.ctrl.failsafe
        if fs.enabled:      # stamps on the controller's clock (0 = its first state sample)
            if self._ref_ns is not None:
                fs.setpoint_received((self._ref_ns - self.t_first_ns) * 1e-9)
            if self._gps_ns is not None:
                fs.gps_received((self._gps_ns - self.t_first_ns) * 1e-9)
        thr = self.ctrl.step((t_ns - self.t_first_ns) * 1e-9, (px, py, pz),
                             body_to_world(qw, qx, qy, qz, vx, vy, vz), (qw, qx, qy, qz), (wx, wy, wz), self.ref,
                             self.v_batt)
        cmd = self._cmd
        cmd.header.stamp = self.get_clock().now().to_msg()
        cmd.effort = [float(u) for u in thr]
        self.publish("motor_command", cmd)
        if fs.enabled:
            self.faults.publish_new(cmd.header.stamp)
        if len(self.latency_ns) < 2_000_000:
            self.latency_ns.append(ns_from_stamp(cmd.header.stamp) - t_ns)
        if self.tracing:
            self.trace("command_publish", t_ns, ns_from_stamp(cmd.header.stamp))
        self.samples += 1
        if self.samples % self.n_status == 0:
            sat = [u <= 0.0 or u >= 1.0 for u in cmd.effort]
            self.publish("status", diagnostic(
                "quad_controller", 1 if any(sat) else 0, "saturated" if any(sat) else "ok",
                {"type": self.ctrl.type, "thrust_n": float(self.ctrl.thrust_n), "samples": self.samples,
                 "position_gains": self.position_gains()},
                cmd.header.stamp))

    def stats(self) -> dict:
        out = super().stats()
        out["sensor_to_actuator"] = percentile_summary(self.latency_ns)
        return out


def main(args=None) -> None:
    """Console-script entry point."""
    sys.exit(run_node(QuadControllerNode, args))


if __name__ == "__main__":
    main()
