"""turbine_plant: rotor aerodynamics, flexible drivetrain, tower fore-aft mode and pitch actuators.

Wraps the turbine core's rotor model (BEM table or unsteady), :class:`TwoMassDrivetrain`,
:class:`TowerForeAft` and :class:`PitchActuator`, built from the node's parameters (``rotor.*``
from the rotor schema; ``drivetrain.*``, ``tower.*``, ``pitch_actuator.*``, ``controller.*`` from
the turbine schema; see :mod:`flightwind_ros.turbine.graph_params`) and initialised at the steady
operating point of ``initial.wind_m_s``, as the batch runner does. Every tick
(the controller step ``controller.dt_s``, 100 Hz) it computes the aerodynamic torque and
thrust from the state at the start of the step, the latest hub wind and the mean blade pitch,
then advances drivetrain, tower and actuators over the step with the latest pitch command and
the generator's electromagnetic torque held (the batch runner's step, in the same order).

With ``wait_for_command`` (default) the physics holds until the first pitch command, re-offering the
start state every tick, as a turbine waits for its controller to boot (real time: the controller
and grid interface act only once their start-up gate has opened, so the recorder hears everything
they publish; in lockstep the first command comes within the first instant, so nothing waits).

Faults (``faults`` parameter, :mod:`flightwind_ros.nodes.fault_hooks`): the plant-side kinds of
:mod:`flightwind_ros.turbine.mechanical_faults` (pitch drive stuck / runaway / slow on one blade, loss of
generator load) act at the same steps as in the batch runner; the supervisor's generator breaker and HSS brake
arrive with ``generator_command`` (names ``breaker_closed``, 1 = closed, and ``brake_torque_nm``), held over
the step like the pitch command. Events go out on ``/faults/events``.

Publishes ``/turbine/shaft``, ``blade_pitch``, ``rotor_loads``, ``tower_loads``, ``status``;
subscribes ``wind``, ``pitch_command``, ``generator_command`` and ``/grid/measurements`` (``torque_em_nm``).
"""
from __future__ import annotations

import math
import sys

from geometry_msgs.msg import Vector3Stamped, WrenchStamped
from sensor_msgs.msg import JointState

from flightwind_ros.core.params import Param, ParamSchema
from flightwind_ros.turbine import graph_params as tr
from flightwind_ros.turbine.faults import TURBINE_FAULTS
from flightwind_ros.turbine.mechanical_faults import PlantFaults

from .fault_hooks import FAULT_EVENTS_PUBLICATION, FAULTS_PARAM, NodeFaults
from .msg_util import diagnostic, stamp_from_ns
from .node_base import COMMAND_QOS, SENSOR_SUB_QOS, FlightwindNode, run_node
from .ros_params import merge_schemas

NODE_SCHEMA = ParamSchema("turbine_plant", [
    Param("status_rate_hz", 2.0, "diagnostics rate", "Hz", min=0.1, max=100.0),
    Param("wait_for_command", True, "hold the physics (time stands still, the start state offered every tick) "
          "until the first pitch command, so the run starts under control"),
    Param("aero_model", "table", "quasi-steady BEM table or the unsteady (dynamic inflow / dynamic stall) model",
          choices=("table", "unsteady")),
    FAULTS_PARAM,
])
SCHEMA = merge_schemas("turbine_plant", [NODE_SCHEMA, tr.INITIAL_SCHEMA, tr.ROTOR_DIR_SCHEMA, tr.rotor_schema(),
                                         tr.MECHANICS_SCHEMA])
BLADES = ["blade_1", "blade_2", "blade_3"]


class TurbinePlantNode(FlightwindNode):
    """ROS wrapper of the turbine's mechanical plant."""

    NODE_NAME = "turbine_plant"
    NAMESPACE = "/turbine"
    SCHEMA = SCHEMA
    PUBLICATIONS = {"shaft": ("sensor_msgs/msg/JointState", "stream"),
                    "blade_pitch": ("sensor_msgs/msg/JointState", "stream"),
                    "rotor_loads": ("geometry_msgs/msg/WrenchStamped", "stream"),
                    "tower_loads": ("geometry_msgs/msg/WrenchStamped", "stream"),
                    "status": ("diagnostic_msgs/msg/DiagnosticArray", "stream"),
                    **FAULT_EVENTS_PUBLICATION}

    def setup(self) -> None:
        p = self.params
        self.sim = sim = tr.mechanical_simulation(p, unsteady=p["aero_model"] == "unsteady")
        self.dt_s = sim.dt_s
        self.n_status = max(1, int(round(1.0 / (self.dt_s * p["status_rate_hz"]))))
        self.wind = p["initial.wind_m_s"]   # until the first /turbine/wind sample
        self.pitch_cmd = sim.controller.output.pitch_command_rad
        self.t_gen = sim.controller.output.torque_command_nm
        # the t = 0 message: the quasi-steady table (an unsteady model's state advances once per step only)
        self.q_aero, self.thrust = sim.aero.torque_thrust(sim.tower.relative_wind(self.wind),
                                                          sim.drivetrain.state.omega_rotor_rad_s,
                                                          sim.actuator.mean_pitch_rad)
        self.k = 0
        self.commanded = False
        for t in self.PUBLICATIONS:
            self.publisher(t)
        self._setup_faults()
        self.create_subscription(Vector3Stamped, "wind", self._on_wind, SENSOR_SUB_QOS)
        self.create_subscription(JointState, "pitch_command", self._on_pitch, COMMAND_QOS)
        self.create_subscription(JointState, "/grid/measurements", self._on_grid, SENSOR_SUB_QOS)
        self.create_subscription(JointState, "generator_command", self._on_generator_command, COMMAND_QOS)

    def _setup_faults(self) -> None:
        """The run's fault schedule (plant-side kinds) and the supervisor's breaker and brake, closed/off."""
        self.faults = NodeFaults(self, TURBINE_FAULTS)
        self.plant_faults = PlantFaults(self.faults.schedule, self.faults.timeline, self.sim.actuator)
        self.breaker_closed = True
        self.brake_nm = 0.0
        self.t_gen_in = self.t_gen      # the generator's torque before breaker / load faults

    def _on_generator_command(self, msg: JointState) -> None:
        names = list(msg.name)
        if "breaker_closed" in names:
            self.breaker_closed = msg.effort[names.index("breaker_closed")] > 0.5
        if "brake_torque_nm" in names:
            self.brake_nm = float(msg.effort[names.index("brake_torque_nm")])

    def _step_faults(self, t_s: float) -> None:
        """At the start of the step at ``t_s``: actuator faults set, the generator torque as the drivetrain
        gets it (breaker open: none; load fault: scaled) and the brake (the batch runner's order)."""
        if self.faults.poll():
            t_prev = self.plant_faults.t_prev
            self.plant_faults = PlantFaults(self.faults.schedule, self.faults.timeline, self.sim.actuator)
            self.plant_faults.t_prev = t_prev
        load = self.plant_faults.apply(t_s)
        self.t_gen = 0.0 if not self.breaker_closed else self.t_gen_in * load
        self.sim.drivetrain.brake_torque_nm = self.brake_nm

    def _aero(self):
        sim = self.sim
        v_rel = sim.tower.relative_wind(self.wind)
        w_r = sim.drivetrain.state.omega_rotor_rad_s
        pitch = sim.actuator.mean_pitch_rad
        if sim.unsteady is not None:
            return sim.unsteady.step(self.dt_s, v_rel, w_r, pitch)
        return sim.aero.torque_thrust(v_rel, w_r, pitch)

    def start(self) -> None:
        self.t0_ns = self.now_ns()
        self._publish(self.t0_ns)
        self.rate_timer("mechanics", 1.0 / self.dt_s, self._tick)

    def _on_wind(self, msg: Vector3Stamped) -> None:
        self.wind = msg.vector.x

    def _on_pitch(self, msg: JointState) -> None:
        if msg.position:
            # one demand per blade (a stop sequence starts each blade from its own angle), else collective
            pos = [float(x) for x in msg.position]
            self.pitch_cmd = pos if len(pos) == self.sim.actuator.n_blades else pos[0]
            self.commanded = True

    def _on_grid(self, msg: JointState) -> None:
        try:
            self.t_gen_in = self.t_gen = msg.position[list(msg.name).index("torque_em_nm")]
        except ValueError:
            pass

    def _tick(self) -> None:
        if not self.commanded and self.params["wait_for_command"]:
            # no controller yet (real time: still starting): time stands still, keep offering the start state
            self.t0_ns = self.now_ns()
            self._publish(self.t0_ns, status=False)
            return
        period_ns = int(round(self.dt_s * 1e9))
        due = (self.now_ns() - self.t0_ns) // period_ns
        while self.k < due:
            sim, dt = self.sim, self.dt_s
            t = self.k * dt
            self._step_faults(t)
            # aero of the step from the state at its start, the latest wind and pitch (batch order)
            self.q_aero, self.thrust = self._aero()
            sim.drivetrain.step(dt, self.q_aero, self.t_gen, t)
            sim.tower.step(dt, self.thrust, t)
            sim.actuator.step(dt, self.pitch_cmd)
            self.k += 1
            self._publish(self.t0_ns + self.k * period_ns)
            self.faults.publish_new(stamp_from_ns(self.t0_ns + self.k * period_ns))

    def _publish(self, t_ns: int, status: bool = True) -> None:
        sim = self.sim
        st = sim.drivetrain.state
        stamp = stamp_from_ns(t_ns)
        j = JointState()
        j.header.stamp = stamp
        n_gb = sim.params["drivetrain.gearbox_ratio"]
        j.name = ["rotor", "generator", "shaft"]
        j.position = [float(st.azimuth_rad), float(st.azimuth_rad * n_gb), float(st.twist_rad)]
        j.velocity = [float(st.omega_rotor_rad_s), float(st.omega_gen_rad_s),
                      float(st.omega_rotor_rad_s - st.omega_gen_rad_s / n_gb)]
        j.effort = [float(self.q_aero), float(self.t_gen), float(sim.drivetrain.shaft_torque_nm)]
        self.publish("shaft", j)
        b = JointState()
        b.header.stamp = stamp
        b.name = BLADES
        b.position = [float(x) for x in sim.actuator.theta]
        b.velocity = [float(x) for x in sim.actuator.rate]
        self.publish("blade_pitch", b)
        w = WrenchStamped()
        w.header.stamp = stamp
        w.header.frame_id = "shaft"
        w.wrench.force.x, w.wrench.torque.x = float(self.thrust), float(self.q_aero)
        self.publish("rotor_loads", w)
        tl = WrenchStamped()
        tl.header.stamp = stamp
        tl.header.frame_id = "tower_base"
        tl.wrench.torque.y = float(sim.tower.base_moment_nm())
        tl.wrench.force.x = float(self.thrust)
        self.publish("tower_loads", tl)
        if status and self.k % self.n_status == 0:
            self.publish("status", diagnostic("turbine_plant", 0, "ok", {
                "rotor_rpm": st.omega_rotor_rad_s * 30.0 / math.pi, "pitch_deg": math.degrees(sim.actuator.mean_pitch_rad),
                "power_aero_w": self.q_aero * st.omega_rotor_rad_s, "tower_top_m": sim.tower.x_m}, stamp))


def main(args=None) -> None:
    """Console-script entry point."""
    sys.exit(run_node(TurbinePlantNode, args))


if __name__ == "__main__":
    main()
