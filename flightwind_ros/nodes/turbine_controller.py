"""turbine_controller: generator-torque law (k·ω² / MPPT table) and gain-scheduled collective pitch PI.

Wraps the core :class:`~flightwind_ros.turbine.controller.TurbineController` (NREL baseline
order: speed filter, torque law, pitch PI with gain scheduling and rate limit), built as the
batch runner builds it (:func:`~flightwind_ros.turbine.sim.build_controller`: gain design and MPPT
table from the rotor model) from the node's parameters (``controller.*``, ``drivetrain.*``,
``pitch_actuator.*``, ``tower.*`` of the turbine schema, ``rotor.*`` of the rotor schema) and
initialised at the steady operating point of ``initial.wind_m_s``. One sample per
``/turbine/shaft`` message (the sampled generator speed), with the latest measured pitch and hub wind (the anemometer, used by the MPPT
table mode). Publishes ``pitch_command`` (JointState blade_1..3, ``position`` rad) and
``generator_command`` (JointState generator, ``effort`` N·m HSS), both reliable, and ``status``.
LVRT reactive support is decided inside the grid interface (its converter controller).
Live tuning (``TUNABLE``, applied at the next sample): the pitch PI gains and schedule, the region-2 gain k,
the torque rate limit and the MPPT-table speed PI of the baseline controller.
With ``controller.type: rosco`` the core is NREL ROSCO's DISCON (:mod:`flightwind_ros.turbine.rosco`); a ROSCO
error stops the node (exit code 3) with ROSCO's message.

Faults and supervision (``faults`` parameter, ``supervisor.*``): the controller-side kinds of
:mod:`flightwind_ros.turbine.mechanical_faults` (generator-speed sensor lost or biased, the safety chain) act on
what this node measures, and the :class:`~flightwind_ros.turbine.supervisor.Supervisor` (on when
``supervisor.enabled`` is ``on``, or ``auto`` with faults declared) decides the state from the measured speeds,
blade pitches and the converter's ``tripped`` / ``lvrt_active`` on ``/grid/measurements``; in its stop states
its commands replace the controller's. ``generator_command`` then also carries ``brake_torque_nm`` (HSS) and
``breaker_closed`` (1/0) for the plant; the state is in ``status`` (``supervisor_state``) and every decision on
``/faults/events``, at the same samples as in the batch runner.
"""
from __future__ import annotations

import math
import sys

from geometry_msgs.msg import Vector3Stamped
from sensor_msgs.msg import JointState

from flightwind_ros.core.params import Param, ParamSchema
from flightwind_ros.turbine import graph_params as tr
from flightwind_ros.turbine.faults import TURBINE_FAULTS
from flightwind_ros.turbine.mechanical_faults import SensorFaults
from flightwind_ros.turbine.rosco import PlantSample
from flightwind_ros.turbine.supervisor import Supervisor

from .fault_hooks import FAULT_EVENTS_PUBLICATION, FAULTS_PARAM, NodeFaults
from .msg_util import diagnostic
from .node_base import SENSOR_SUB_QOS, FlightwindNode, run_node
from .ros_params import merge_schemas

NODE_SCHEMA = ParamSchema("turbine_controller", [
    Param("status_rate_hz", 2.0, "diagnostics rate", "Hz", min=0.1, max=100.0),
    FAULTS_PARAM,
])
SCHEMA = merge_schemas("turbine_controller", [NODE_SCHEMA, tr.INITIAL_SCHEMA, tr.ROTOR_DIR_SCHEMA, tr.rotor_schema(),
                                              tr.MECHANICS_SCHEMA, tr.supervisor_schema()])
BLADES = ["blade_1", "blade_2", "blade_3"]


class TurbineControllerNode(FlightwindNode):
    """ROS wrapper of TurbineController."""

    NODE_NAME = "turbine_controller"
    NAMESPACE = "/turbine"
    SCHEMA = SCHEMA
    PUBLICATIONS = {"pitch_command": ("sensor_msgs/msg/JointState", "command"),
                    "generator_command": ("sensor_msgs/msg/JointState", "command"),
                    "status": ("diagnostic_msgs/msg/DiagnosticArray", "stream"),
                    **FAULT_EVENTS_PUBLICATION}
    #: pitch PI gains and schedule (DISCON form), torque-loop constants and the region-2 (MPPT) gain k; applied
    #: at the next controller sample
    TUNABLE = ("controller.pitch.kp_s", "controller.pitch.ki", "controller.pitch.gain_schedule_kk_deg",
               "controller.torque.rgn2_k_nm_per_rad2_s2", "controller.torque.max_rate_nm_s",
               "controller.torque.mppt_speed_kp_nms", "controller.torque.mppt_speed_ki_nm")

    def setup(self) -> None:
        p = self.params
        sim = tr.mechanical_simulation(p, controller=True)
        self.ctrl = sim.controller
        self.wind = p["initial.wind_m_s"]   # until the first /turbine/wind sample
        self.pitch = sim.actuator.mean_pitch_rad
        self.blade_pitch = list(sim.actuator.theta)
        # controller.type rosco: the plant sample of the Bladed interface (rotor speed, torque, power, azimuth);
        # tower-top acceleration is not on the graph's topics and goes to ROSCO as 0 (its tower damper is off)
        self.observe = getattr(self.ctrl, "observe", None) if getattr(self.ctrl, "wants_plant_sample", False) else None
        self.gearbox_ratio = p["drivetrain.gearbox_ratio"]
        self.generator_efficiency = p["drivetrain.generator_efficiency"]
        self.t0_s = None   # stamp of the first shaft sample: ROSCO's time 0
        self.n_status = max(1, int(round(1.0 / (sim.dt_s * p["status_rate_hz"]))))
        self.samples = 0
        for t in self.PUBLICATIONS:
            self.publisher(t)
        self._setup_supervision(sim)
        # wind and pitch before the trigger (shaft): served first within an instant under lockstep
        self.create_subscription(Vector3Stamped, "wind", self._on_wind, SENSOR_SUB_QOS)
        self.create_subscription(JointState, "blade_pitch", self._on_pitch, SENSOR_SUB_QOS)
        self.create_subscription(JointState, "shaft", self._on_shaft, SENSOR_SUB_QOS)

    def check_parameters(self, values: dict, changed: dict) -> None:
        """Live gains need the baseline controller; pitch gains its DISCON form (a designed gain table is not
        these parameters) and K_I > 0 (the integral term holds the present pitch: the change is bumpless)."""
        from flightwind_ros.core.params import ConfigError
        from flightwind_ros.turbine.controller import TurbineController

        name = next(iter(changed))
        if not isinstance(self.ctrl, TurbineController):
            raise ConfigError(name, changed[name], "live gains apply to controller.type 'baseline' only")
        if any(k.startswith("controller.pitch.") for k in changed) and self.ctrl.pitch.table is not None:
            raise ConfigError(name, changed[name], "pitch gains apply to controller.pitch.gain_design 'nrel' only "
                              f"(this graph runs the designed {values['controller.pitch.gain_design']!r} table)")
        if "controller.pitch.ki" in changed and changed["controller.pitch.ki"] <= 0.0:
            raise ConfigError("controller.pitch.ki", changed["controller.pitch.ki"],
                              "must be > 0 while running (the integral term holds the present pitch)")

    def apply_parameters(self, changed: dict) -> None:
        """Load the new gains into the pitch PI (bumpless) and the torque law (curve points recomputed)."""
        p = self.params
        if any(k.startswith("controller.pitch.") for k in changed):
            self.ctrl.pitch.set_gains(p["controller.pitch.kp_s"], p["controller.pitch.ki"],
                                      p["controller.pitch.gain_schedule_kk_deg"])
        t = "controller.torque."
        if any(k.startswith(t) for k in changed):
            self.ctrl.torque.set_constants(p[t + "rgn2_k_nm_per_rad2_s2"], p[t + "max_rate_nm_s"],
                                           p[t + "mppt_speed_kp_nms"], p[t + "mppt_speed_ki_nm"])
        self.get_logger().info(f"controller gains applied: {changed}")

    def _setup_supervision(self, sim) -> None:
        """Fault schedule, sensor faults and the supervisor, initialised as the batch runner's."""
        self.dt_s = sim.dt_s
        self.faults = NodeFaults(self, TURBINE_FAULTS)
        self.sensors = SensorFaults(self.faults.schedule, self.faults.timeline)
        self.supervisor = None
        self.torque0_nm = sim.controller.output.torque_command_nm
        self.theta0 = list(sim.actuator.theta)
        self._make_supervisor()
        self.tripped = self.lvrt = False
        self.create_subscription(JointState, "/grid/measurements", self._on_grid, SENSOR_SUB_QOS)

    def _make_supervisor(self) -> None:
        mode = self.params["supervisor.enabled"]
        if self.supervisor is None and (mode == "on" or (mode == "auto" and bool(self.faults.schedule))):
            values = {k[len("supervisor."):]: v for k, v in self.params.items() if k.startswith("supervisor.")}
            self.supervisor = Supervisor.from_params(values, tr.turbine_params(self.params), self.faults.timeline)
            self.supervisor.reset(self.theta0, self.torque0_nm)

    def _on_grid(self, msg: JointState) -> None:
        vals = dict(zip(msg.name, msg.position))
        self.tripped = vals.get("tripped", 0.0) > 0.5
        self.lvrt = vals.get("lvrt_active", 0.0) > 0.5

    def _supervised_step(self, t_s: float, w_g: float, w_r: float):
        """One sample through the supervisor (the batch runner's order); the controller's output without one."""
        sup = self.supervisor
        if sup is None:
            return self.ctrl.step(w_g, self.pitch, self.wind)
        sup.step(t_s, w_g, w_r, self.blade_pitch, self.tripped or self.sensors.converter_trip_signal(t_s), self.lvrt,
                 self.sensors.emergency_stop(t_s))
        return sup.output(t_s, self.ctrl.step(w_g, self.pitch, self.wind) if sup.producing else None)

    def _on_wind(self, msg: Vector3Stamped) -> None:
        self.wind = msg.vector.x

    def _on_pitch(self, msg: JointState) -> None:
        if msg.position:
            self.pitch = sum(msg.position) / len(msg.position)
            self.blade_pitch = list(msg.position)

    def finish(self) -> None:
        close = getattr(self.ctrl, "close", None)   # ROSCO: its last call, private library copy removed
        if close is not None:
            close()
        super().finish()

    def _on_shaft(self, msg: JointState) -> None:
        if not self.started:
            return   # start-up gate still closed: the recorder may not hear our commands yet
        names = list(msg.name)
        t_sample = self.samples * self.dt_s
        if self.faults.poll():         # an on-demand injection: from this sample on
            self.sensors = SensorFaults(self.faults.schedule, self.faults.timeline)
            self.sensors.t_prev = t_sample - self.dt_s if self.samples else None
            self._make_supervisor()
        self.sensors.record(t_sample)
        w_rotor = msg.velocity[names.index("rotor")] if "rotor" in names else None
        # what the generator-speed sensor reads (a sensor fault acts here)
        w_g = self.sensors.gen_speed(t_sample, msg.velocity[names.index("generator")])
        self.apply_pending_parameters()
        if self.observe is not None:   # ROSCO: the Bladed interface's fuller plant sample
            stamp_s = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
            self.t0_s = stamp_s if self.t0_s is None else self.t0_s
            t_s = stamp_s - self.t0_s
            t_gen = msg.effort[names.index("generator")] if "generator" in names and msg.effort else 0.0
            w_r = msg.velocity[names.index("rotor")] if "rotor" in names else w_g / self.gearbox_ratio
            az = msg.position[names.index("rotor")] if "rotor" in names and msg.position else 0.0
            self.observe(PlantSample(t_s, tuple(self.blade_pitch), w_g, w_r, t_gen,
                                     self.generator_efficiency * t_gen * w_g, self.wind, 0.0, az))
        out = self._supervised_step(t_sample, w_g, w_g / self.gearbox_ratio if w_rotor is None else w_rotor)
        stamp = msg.header.stamp if self.get_clock().ros_time_is_active else self.stamp()
        pc = JointState()
        pc.header.stamp = stamp
        pc.name = BLADES
        pc.position = [float(x) for x in out.blade_pitch_commands_rad] or [float(out.pitch_command_rad)] * 3
        self.publish("pitch_command", pc)
        gc = JointState()
        gc.header.stamp = stamp
        names, effort = ["generator"], [float(out.torque_command_nm)]
        if self.supervisor is not None:
            names += ["brake_torque_nm", "breaker_closed"]
            effort += [float(self.supervisor.brake_torque_nm), 1.0 if self.supervisor.breaker_closed else 0.0]
        gc.name, gc.effort = names, effort
        self.publish("generator_command", gc)
        self.faults.publish_new(stamp)
        self.samples += 1
        if self.samples % self.n_status == 0:
            values = {"region": float(out.region), "torque_command_nm": float(out.torque_command_nm),
                      "pitch_command_deg": math.degrees(out.pitch_command_rad)}
            level, text = 0, f"region {out.region:g}"
            sup = self.supervisor
            if sup is not None:
                values["supervisor_state"] = float(sup.code)
                if not sup.producing:
                    level, text = 2, f"{sup.state}: {sup.reason}"
            self.publish("status", diagnostic("turbine_controller", level, text, values, stamp))


def main(args=None) -> None:
    """Console-script entry point."""
    sys.exit(run_node(TurbineControllerNode, args))


if __name__ == "__main__":
    main()
