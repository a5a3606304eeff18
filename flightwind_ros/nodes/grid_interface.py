"""grid_interface: DFIG, back-to-back converter, transformer/grid with voltage dips, LVRT.

Wraps the generator model ``model`` names: the averaged
:class:`~flightwind_ros.turbine.grid_interface.GridInterface` (its own electrical sub-steps, kHz),
built from the node's ``dfig.*``, ``rsc.*``, ``gsc.*``, ``dc_link.*``, ``chopper.*``, ``crowbar.*``,
``grid.*`` (incl. the voltage dip ``grid.dip.*``), ``lvrt.*``, ``control.*``, ``sim.*`` parameters
(:data:`~flightwind_ros.turbine.grid_interface.GRID_INTERFACE_SCHEMA`), or the ideal
torque-following generator; reset at ``initial.gen_speed_rad_s`` / ``initial.gen_torque_nm`` (the
steady operating point the turbine nodes start from). One electrical step of ``step_s`` per
``/turbine/generator_command`` (the torque demand), with the latest generator speed from
``/turbine/shaft``. Publishes ``/grid/measurements`` (JointState as a named vector: names with
units, values in ``position``; ``torque_em_nm`` drives the turbine plant) and ``/grid/status``. Live command:
``command.dip_residual_pu`` below 1 starts a balanced dip of ``command.dip_duration_s`` at the next step.
The run's electrical faults (``faults`` parameter, :mod:`~flightwind_ros.turbine.electrical_faults`) act
inside the same model as in the batch runner (``GridInterface.set_faults``); its relays' detections and
actions go out on ``/faults/events``.
"""
from __future__ import annotations

import sys

from sensor_msgs.msg import JointState

from flightwind_ros.core.params import ConfigError, Param, ParamSchema
from flightwind_ros.turbine import graph_params as tr
from flightwind_ros.turbine.electrical_faults import ELECTRICAL_FAULT_KINDS
from flightwind_ros.turbine.grid_interface import GRID_INTERFACE_SCHEMA

from .fault_hooks import FAULT_EVENTS_PUBLICATION, FAULTS_PARAM, NodeFaults, fault_catalogue

from .msg_util import diagnostic, named_vector, ns_from_stamp
from .node_base import COMMAND_QOS, SENSOR_SUB_QOS, FlightwindNode, run_node
from .ros_params import merge_schemas

NODE_SCHEMA = ParamSchema("grid_interface", [
    Param("status_rate_hz", 2.0, "diagnostics rate", "Hz", min=0.1, max=100.0),
    FAULTS_PARAM,
    Param("command.dip_residual_pu", 1.0, "retained source voltage of a commanded balanced dip: a live change "
          "to a value below 1 starts one at the next electrical step (1 = no dip)", "pu", min=0.0, max=1.0),
    Param("command.dip_duration_s", 0.625, "time at the retained voltage of a commanded dip (recovery: a step)",
          "s", min=0.01, max=10.0),
])
SCHEMA = merge_schemas("grid_interface", [NODE_SCHEMA, tr.GENERATOR_SCHEMA, GRID_INTERFACE_SCHEMA])
GRID_NAMES = ("v_grid_pu", "v_rms_pu", "p_grid_w", "q_grid_var", "p_stator_w", "q_stator_var", "i_rotor_pu",
              "i_q_pu", "v_dc_v", "crowbar_on", "chopper_on", "lvrt_active", "tripped", "frequency_hz",
              "v_source_pu", "i_converter_pu", "p_grid_min_w", "p_grid_max_w", "torque_em_min_nm",
              "torque_em_max_nm")


class GridInterfaceNode(FlightwindNode):
    """ROS wrapper of the turbine's electrical side."""

    NODE_NAME = "grid_interface"
    NAMESPACE = "/grid"
    SCHEMA = SCHEMA
    PUBLICATIONS = {"measurements": ("sensor_msgs/msg/JointState", "stream"),
                    "status": ("diagnostic_msgs/msg/DiagnosticArray", "stream"), **FAULT_EVENTS_PUBLICATION}
    TUNABLE = ("command.dip_residual_pu", "command.dip_duration_s")

    def setup(self) -> None:
        p = self.params
        self.gen = tr.generator(p)
        self.dt_s = p["step_s"]
        self.w_g = p["initial.gen_speed_rad_s"]
        self.t0_ns = None
        self.k = 0
        self.n_status = max(1, int(round(1.0 / (self.dt_s * p["status_rate_hz"]))))
        for t in self.PUBLICATIONS:
            self.publisher(t)
        # electrical faults (grid, generator, converter) act inside the averaged model, as in the batch runner
        self.faults = NodeFaults(self, fault_catalogue("turbine"))
        self._apply_faults()
        self.create_subscription(JointState, "/turbine/shaft", self._on_shaft, SENSOR_SUB_QOS)
        self.create_subscription(JointState, "/turbine/generator_command", self._on_command, COMMAND_QOS)

    def check_parameters(self, values: dict, changed: dict) -> None:
        """A dip needs the grid model (``model`` other than the ideal generator)."""
        if getattr(self.gen, "grid", None) is None:
            name = next(iter(changed))
            raise ConfigError(name, changed[name], f"a grid dip needs the DFIG/grid model (model is "
                              f"{values['model']!r})")

    def apply_parameters(self, changed: dict) -> None:
        """A retained voltage below 1 pu starts a balanced dip of the source at the next electrical step."""
        residual = changed.get("command.dip_residual_pu")
        if residual is not None and residual < 1.0:
            t0 = self.k * self.dt_s
            self.gen.grid.grid.add_dip(t0, residual, self.params["command.dip_duration_s"])
            self.get_logger().info(f"grid dip to {residual} pu for {self.params['command.dip_duration_s']} s "
                                   f"from t = {t0:.3f} s")

    def _apply_faults(self) -> None:
        model = getattr(self.gen, "grid", None)
        if model is not None:
            model.set_faults(self.faults.schedule, self.faults.timeline)
        elif self.faults.schedule.of_kind(*(k.name for k in ELECTRICAL_FAULT_KINDS)):
            self.get_logger().warning("electrical faults in the schedule need the DFIG/grid model; "
                                      f"model is {self.params['model']!r}: they are not applied")

    def _on_shaft(self, msg: JointState) -> None:
        self.w_g = msg.velocity[list(msg.name).index("generator")]

    def _on_command(self, msg: JointState) -> None:
        if not self.started:
            return   # start-up gate still closed: the recorder may not hear our measurements yet
        t_ns = ns_from_stamp(msg.header.stamp)
        if self.t0_ns is None:
            self.t0_ns = t_ns
        self.apply_pending_parameters()
        if self.faults.poll():
            self._apply_faults()
        t = self.k * self.dt_s
        torque_em, p_elec, out = self.gen.step(self.dt_s, self.w_g, float(msg.effort[0]), t)
        self.k += 1
        names = ["torque_em_nm", "p_elec_w"]
        vals = [float(torque_em), float(p_elec)]
        if out is not None:
            for n in GRID_NAMES:
                v = out.get(n)
                if v is not None:
                    names.append(n)
                    vals.append(float(v))
        else:
            names += ["p_grid_w"]
            vals += [float(p_elec)]
        self.publish("measurements", named_vector(names, vals, msg.header.stamp))
        self.faults.publish_new(msg.header.stamp)
        if self.k % self.n_status == 0:
            vals_d = dict(zip(names, vals))
            tripped = vals_d.get("tripped", 0.0) > 0.5
            self.publish("status", diagnostic("grid_interface", 2 if tripped else 0,
                                              "tripped" if tripped else ("LVRT" if vals_d.get("lvrt_active", 0) > 0.5
                                                                         else "ok"),
                                              {k: vals_d[k] for k in ("p_grid_w", "v_rms_pu", "lvrt_active")
                                               if k in vals_d}, msg.header.stamp))


def main(args=None) -> None:
    """Console-script entry point."""
    sys.exit(run_node(GridInterfaceNode, args))


if __name__ == "__main__":
    main()
