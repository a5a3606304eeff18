"""quad_plant: the quadrotor rigid body, motors and battery, with the airframe's sensors.

Wraps :class:`flightwind_ros.quad.plant.QuadrotorPlant` (RK4 at ``vehicle.plant.dt_s``,
1 kHz by default) and :class:`flightwind_ros.quad.sensors.SensorSuite`. Every tick
(``tick_rate_hz``, 250 Hz) integrates ``tick period / dt`` physics sub-steps with the
last motor command and wind held (zero-order hold, as the batch runner) and samples
each sensor at the sub-step where it is due, like the batch runner does; the sensor
hardware lives here because the IMU model needs the plant's specific force at every
physics step (a separate process would need a 1 kHz truth stream).
The estimator that processes these measurements is the ``quad_sensors`` node.

Publishes (``/quad``): imu, gps + gps/velocity (at delivery, stamped at the epoch of
validity), baro, mag, odometry (truth), battery, rotor_state, status, and ``/faults/events``.
Subscribes: motor_command (throttles), wind (world ENU m/s).

Faults: the ``faults`` parameter (the run's quadrotor schedule) is applied as the batch runner applies it —
:class:`flightwind_ros.quad.fault_effects.QuadFaultEffects` before every physics sub-step (motor, ESC,
battery, gust) and the sensor suite's own schedule for the sensor kinds — so a fault acts at the same step.
"""
from __future__ import annotations

import sys

from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import BatteryState, FluidPressure, Imu, JointState, MagneticField, NavSatFix, NavSatStatus

from flightwind_ros.core.params import ConfigError, Param, ParamSchema, subtree
from flightwind_ros.core.rotations import world_to_body_xyz
from flightwind_ros.quad.vehicle import VEHICLE_SCHEMA

from .fault_hooks import FAULT_EVENTS_PUBLICATION, FAULTS_PARAM, NodeFaults
from .msg_util import diagnostic, read_joint_effort, read_vector3_stamped, stamp_from_ns
from .node_base import COMMAND_QOS, SENSOR_SUB_QOS, FlightwindNode, run_node
from .ros_params import merge_schemas

ROTORS = ["rotor_0", "rotor_1", "rotor_2", "rotor_3"]

NODE_SCHEMA = ParamSchema("quad_plant", [
    Param("seed", 0, "seed of the sensor noise (one stream per sensor)", min=0),
    Param("tick_rate_hz", 250.0, "node timer: physics sub-steps are integrated in batches at this rate", "Hz",
          min=1.0, max=2000.0),
    Param("odometry_rate_hz", 125.0, "truth odometry rate", "Hz", min=0.1, max=2000.0),
    Param("battery_rate_hz", 125.0, "battery state rate (the controller's voltage compensation uses it)", "Hz",
          min=0.1, max=2000.0),
    Param("rotor_state_rate_hz", 50.0, "rotor speed / thrust rate", "Hz", min=0.1, max=2000.0),
    Param("status_rate_hz", 2.0, "diagnostics rate", "Hz", min=0.1, max=100.0),
    Param("initial.position_m", [0.0, 0.0, 0.0], "start position (ENU)", "m", length=3),
    Param("initial.yaw_rad", 0.0, "start heading", "rad"),
    Param("initial.on_ground", True, "start resting on the ground (else trimmed in hover at the position)"),
    Param("wait_for_command", True, "hold the physics (time stands still) until the first motor command"),
    FAULTS_PARAM,
])
SCHEMA = merge_schemas("quad_plant", {"": NODE_SCHEMA, "vehicle": VEHICLE_SCHEMA})


def _every(rate_hz: float, tick_hz: float, key: str) -> int:
    ratio = tick_hz / rate_hz
    if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise ConfigError(key, rate_hz, f"must divide tick_rate_hz = {tick_hz} (integer number of ticks)")
    return int(round(ratio))


class QuadPlantNode(FlightwindNode):
    """ROS wrapper of QuadrotorPlant + SensorSuite."""

    NODE_NAME = "quad_plant"
    NAMESPACE = "/quad"
    SCHEMA = SCHEMA
    PUBLICATIONS = {
        "gps": ("sensor_msgs/msg/NavSatFix", "stream"),
        "gps/velocity": ("geometry_msgs/msg/TwistStamped", "stream"),
        "baro": ("sensor_msgs/msg/FluidPressure", "stream"),
        "mag": ("sensor_msgs/msg/MagneticField", "stream"),
        "imu": ("sensor_msgs/msg/Imu", "stream"),
        "battery": ("sensor_msgs/msg/BatteryState", "stream"),
        "odometry": ("nav_msgs/msg/Odometry", "stream"),
        "rotor_state": ("sensor_msgs/msg/JointState", "stream"),
        "status": ("diagnostic_msgs/msg/DiagnosticArray", "stream"),
        **FAULT_EVENTS_PUBLICATION,
    }

    def setup(self) -> None:
        from flightwind_ros.quad.plant import QuadrotorPlant
        from flightwind_ros.quad.sensors import SensorSuite
        from flightwind_ros.quad.vehicle import Vehicle

        p = self.params
        self.vehicle = veh = Vehicle.from_flat(subtree(p, "vehicle"))
        self.dt_s = dt = veh.plant_dt_s
        self.dt_ns = int(round(dt * 1e9))
        tick = p["tick_rate_hz"]
        ratio = 1.0 / (tick * dt)
        if abs(ratio - round(ratio)) > 1e-6 * ratio or round(ratio) < 1:
            raise ConfigError("tick_rate_hz", tick, f"the tick period must be an integer multiple of "
                                                    f"vehicle.plant.dt_s = {dt}")
        self.n_sub = int(round(ratio))
        self.n_odom = _every(p["odometry_rate_hz"], tick, "odometry_rate_hz")
        self.n_batt = _every(p["battery_rate_hz"], tick, "battery_rate_hz")
        self.n_rotor = _every(p["rotor_state_rate_hz"], tick, "rotor_state_rate_hz")
        self.n_status = _every(p["status_rate_hz"], tick, "status_rate_hz")
        self.plant = QuadrotorPlant(veh, dt, p["seed"])
        self.sensors = SensorSuite(veh, p["seed"], dt)
        self.plant.reset(p["initial.position_m"], p["initial.yaw_rad"], on_ground=p["initial.on_ground"])
        self.throttle = [0.0, 0.0, 0.0, 0.0]
        self.wind = (0.0, 0.0, 0.0)
        self.ticks = 0
        self.commanded = False
        self._waiting = 0
        for t in self.PUBLICATIONS:
            self.publisher(t)
        from flightwind_ros.quad.faults import QUAD_FAULTS

        self.faults = NodeFaults(self, QUAD_FAULTS)
        self._apply_schedule()
        # raw CDR read by msg_util: no message tree per command / wind sample
        self.create_subscription(JointState, "motor_command", self._on_command, COMMAND_QOS, raw=True)
        self.create_subscription(Vector3Stamped, "wind", self._on_wind, SENSOR_SUB_QOS, raw=True)
        self._imu = Imu()
        self._imu.header.frame_id = "base_link"
        self._imu.orientation_covariance[0] = -1.0
        # messages reused every tick (filled in place: no allocation per sample)
        self._cap_ah = cap = float(veh.params["battery.capacity_ah"])
        self._batt = BatteryState(capacity=cap, design_capacity=cap, present=True,
                                  power_supply_technology=BatteryState.POWER_SUPPLY_TECHNOLOGY_LIPO,
                                  power_supply_status=BatteryState.POWER_SUPPLY_STATUS_DISCHARGING)
        self._odom = Odometry()
        self._odom.header.frame_id = "map"
        self._odom.child_frame_id = "base_link"
        self._rotors = JointState()
        self._rotors.name = ROTORS
        self._baro = FluidPressure(variance=0.0)
        self._baro.header.frame_id = "base_link"
        self._mag = MagneticField()
        self._mag.header.frame_id = "base_link"

    def _apply_schedule(self) -> None:
        from flightwind_ros.quad.fault_effects import QuadFaultEffects

        sched = self.faults.schedule
        self.sensors.faults = sched
        prev = getattr(self, "fx", None)
        # transitions continue from the last step, not from a first one
        self.fx = QuadFaultEffects(sched, self.params["seed"], int(self.vehicle.params["battery.cells"]),
                                   self.faults.timeline, t_prev_s=prev.t_prev_s if prev is not None else None)

    def warm_up(self) -> None:
        """One simulated second of hover on copies of the plant and sensors: loads every kernel and
        reaches the first GPS fix, baro and mag sample, so the first real ticks pay for none of it."""
        import copy

        plant, sensors = copy.deepcopy(self.plant), copy.deepcopy(self.sensors)
        sensors.faults = type(sensors.faults)()      # no fault in the warm-up
        seen = set()
        for _ in range(int(round(1.0 / self.dt_s))):
            plant.step([0.5, 0.5, 0.5, 0.5], (0.0, 0.0, 0.0))
            m = sensors.update(plant)
            seen.update(k for k, v in (("gps", m.gps), ("baro", m.baro_pressure_pa), ("mag", m.mag_t),
                                       ("imu", m.imu)) if v is not None and (k != "gps" or v))
            if len(seen) == 4:
                break
        plant._outputs()
        plant.rotor_thrust_n()

    def start(self) -> None:
        self.timer = self.rate_timer("physics", self.params["tick_rate_hz"], self._tick)
        # samples on the timer's own grid: a tick that runs early never stamps a sample later than it is published
        self.t0_ns = self.timer.origin_ns
        self._publish_state(self.t0_ns, force=True)

    # ------------------------------------------------------------------ inputs
    def _on_command(self, data: bytes) -> None:
        effort = read_joint_effort(data)[1]
        if len(effort) == 4:
            self.throttle = list(effort)
            self.commanded = True

    def _on_wind(self, data: bytes) -> None:
        self.wind = read_vector3_stamped(data)[1:]

    # ------------------------------------------------------------------ physics tick
    def _tick(self) -> None:
        now = self.now_ns()
        if not self.commanded and self.params["wait_for_command"]:
            # no controller yet: the vehicle's time stands still; keep offering the state to align on.
            # The time grid is the timer's (when the tick was due, not when it ran): a sample is never
            # stamped later than it is published.
            now = self.timer.nominal_ns
            self.t0_ns = now
            self._waiting += 1
            if self._waiting % self.n_odom == 0:
                self._publish_state(now, force=True, rotors=False)
            return
        period_ns = self.n_sub * self.dt_ns
        due = (now - self.t0_ns) // period_ns - self.ticks   # catch up a missed tick in real time
        for _ in range(max(1, int(due))):
            self._one_tick(self.t0_ns + (self.ticks + 1) * period_ns)

    def _one_tick(self, t_end_ns: int) -> None:
        if self.faults.poll():
            self._apply_schedule()     # an on-demand injection, from this tick on
        plant, sensors, fx = self.plant, self.sensors, self.fx
        imu_samples = []
        for j in range(self.n_sub):
            if fx:
                gx, gy, gz = fx.at_step(plant.t_s, plant)
                w = self.wind
                plant.step(self.throttle, (w[0] + gx, w[1] + gy, w[2] + gz))
            else:
                plant.step(self.throttle, self.wind)
            m = sensors.update(plant)
            t_ns = t_end_ns - (self.n_sub - 1 - j) * self.dt_ns
            for fix in m.gps:
                self._publish_gps(fix, t_ns)
            if m.baro_pressure_pa is not None:
                msg = self._baro
                msg.fluid_pressure = float(m.baro_pressure_pa)
                msg.header.stamp = stamp_from_ns(t_ns)
                self.publish("baro", msg)
            if m.mag_t is not None:
                msg = self._mag
                msg.header.stamp = stamp_from_ns(t_ns)
                mx, my, mz = m.mag_t.tolist()
                msg.magnetic_field.x, msg.magnetic_field.y, msg.magnetic_field.z = mx, my, mz
                self.publish("mag", msg)
            if m.imu is not None:
                imu_samples.append((t_ns, m.imu))
        # IMU last: the estimator applies the other sensors of the same instant after its IMU update
        for t_ns, s in imu_samples:
            msg = self._imu
            msg.header.stamp = stamp_from_ns(t_ns)
            a = s.accel_m_s2.tolist()
            g = s.gyro_rad_s.tolist()
            msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z = a
            msg.angular_velocity.x, msg.angular_velocity.y, msg.angular_velocity.z = g
            self.publish("imu", msg)
            if self.tracing:
                self.trace("imu_publish", t_ns)
        self.ticks += 1
        self._publish_state(t_end_ns)
        self.faults.publish_new(stamp_from_ns(t_end_ns))

    def _publish_gps(self, fix, t_ns: int) -> None:
        from geometry_msgs.msg import TwistStamped

        t_meas_ns = self.t0_ns + int(round(fix.t_measured_s * 1e9))
        msg = NavSatFix(latitude=float(fix.lat_deg), longitude=float(fix.lon_deg), altitude=float(fix.alt_m))
        msg.header.stamp = stamp_from_ns(t_meas_ns)
        msg.header.frame_id = "gps"
        msg.status.status = NavSatStatus.STATUS_FIX
        msg.status.service = NavSatStatus.SERVICE_GPS
        P = self.vehicle.params
        sh, sv = P["gps.horizontal_noise_m"], P["gps.vertical_noise_m"]
        msg.position_covariance = [sh * sh, 0.0, 0.0, 0.0, sh * sh, 0.0, 0.0, 0.0, sv * sv]
        msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
        self.publish("gps", msg)
        vel = TwistStamped()
        vel.header.stamp = msg.header.stamp
        vel.header.frame_id = "map"
        vx, vy, vz = (float(c) for c in fix.velocity_enu_m_s)
        vel.twist.linear.x, vel.twist.linear.y, vel.twist.linear.z = vx, vy, vz
        self.publish("gps/velocity", vel)

    def _publish_state(self, t_ns: int, force: bool = False, rotors: bool = True) -> None:
        k = self.ticks if self.commanded or not self.params["wait_for_command"] else -1   # -1: no periodic ones
        plant = self.plant
        stamp = stamp_from_ns(t_ns)
        if force or (k >= 0 and k % self.n_batt == 0):
            out = plant._outputs()
            v_batt, i_batt = out[0], out[1]
            b = self._batt
            b.voltage, b.current = float(v_batt), float(i_batt)
            b.charge, b.percentage = float(plant.battery_soc * self._cap_ah), float(plant.battery_soc)
            b.header.stamp = stamp
            self.publish("battery", b)
        if force or (k >= 0 and k % self.n_odom == 0):
            s = plant.state_tuple
            o = self._odom
            o.header.stamp = stamp
            pp = o.pose.pose
            pp.position.x, pp.position.y, pp.position.z = s[0], s[1], s[2]
            qw, qx, qy, qz = s[6], s[7], s[8], s[9]
            pp.orientation.w, pp.orientation.x, pp.orientation.y, pp.orientation.z = qw, qx, qy, qz
            # world velocity -> body FLU (R^T v), as REP 147 / nav_msgs/Odometry define the twist
            tl = o.twist.twist.linear
            tl.x, tl.y, tl.z = world_to_body_xyz(qw, qx, qy, qz, s[3], s[4], s[5])
            ta = o.twist.twist.angular
            ta.x, ta.y, ta.z = s[10], s[11], s[12]
            self.publish("odometry", o)
        if (force and rotors) or (k >= 0 and k % self.n_rotor == 0):
            j = self._rotors
            j.header.stamp = stamp
            j.velocity = [float(w) for w in plant.state_tuple[13:17]]
            j.effort = [float(f) for f in plant.rotor_thrust_n()]
            self.publish("rotor_state", j)
        if k > 0 and k % self.n_status == 0 and not force:
            sat = plant.motor_saturated.tolist()
            self.publish("status", diagnostic(
                "quad_plant", 0 if not any(sat) else 1, "saturated" if any(sat) else "ok",
                {"t_sim_s": plant.t_s, "on_ground": plant.on_ground, "soc": plant.battery_soc,
                 "saturated": ",".join(str(int(x)) for x in sat)}, stamp))


def main(args=None) -> None:
    """Console-script entry point."""
    sys.exit(run_node(QuadPlantNode, args))


if __name__ == "__main__":
    main()
