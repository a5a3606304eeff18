"""The station's live tuning and commands, validated before anything is sent (pure: no rclpy).

Every control on the page maps to one ROS parameter of one node (:data:`CONTROLS`, grouped per node on
the page): the quadrotor's LQR weights and attitude PID gains on ``/quad/quad_controller``, the target
point and trajectory preset on ``/quad/trajectory``, the turbine's wind offset and gust on ``/wind_field``,
its pitch PI gains, torque-loop constants and MPPT gain on ``/turbine/turbine_controller``, a grid dip on
``/grid/grid_interface``. A value is checked twice: here against the node's own schema
(:class:`~flightwind_ros.core.params.Param`, the one that loads the files, so the page shows the very
message a file would give) and the station's geofence, then by the node's set-parameters callback,
which is the authority (cross checks such as the LQR design).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from flightwind_ros.core.params import ConfigError, Param, ParamSchema


@dataclass(frozen=True)
class Control:
    """One page control: a parameter of a node."""

    key: str          #: the page's name for it
    node: str         #: fully qualified node name
    param: str        #: parameter name on that node
    label: str
    action: str = "Apply"   #: the button's text


#: the page's groups of controls, one per node, in page order
NODE_TITLES = {
    "/quad/quad_controller": "Quadrotor controller: LQR position loop, PID attitude loop",
    "/quad/trajectory": "Quadrotor reference: target point, trajectory preset",
    "/wind_field": "Wind: hub wind offset and gust (turbine)",
    "/turbine/turbine_controller": "Turbine controller: pitch PI (DISCON form), generator torque",
    "/grid/grid_interface": "Grid: voltage dip",
}

CONTROLS = [
    Control("q_position", "/quad/quad_controller", "controller.position.q_position",
            "LQR position weight Q_p (x, y, z) [1/m^2]"),
    Control("q_velocity", "/quad/quad_controller", "controller.position.q_velocity",
            "LQR velocity weight Q_v (x, y, z) [s^2/m^2]"),
    Control("r_acceleration", "/quad/quad_controller", "controller.position.r_acceleration",
            "LQR input weight R (x, y, z) [s^4/m^2]"),
    Control("att_kp", "/quad/quad_controller", "controller.attitude.kp",
            "attitude PID kp (roll, pitch, yaw) [1/s^2]"),
    Control("att_ki", "/quad/quad_controller", "controller.attitude.ki",
            "attitude PID ki (roll, pitch, yaw) [1/s^3]"),
    Control("att_kd", "/quad/quad_controller", "controller.attitude.kd",
            "attitude PID kd (roll, pitch, yaw) [1/s]"),
    Control("target", "/quad/trajectory", "command.target_m", "target point (x, y, z) [m, ENU]"),
    Control("move_time", "/quad/trajectory", "command.move_time_s", "move time to a target / preset start [s]"),
    Control("preset", "/quad/trajectory", "command.preset", "trajectory preset", "Fly preset"),
    Control("wind_offset", "/wind_field", "command.turbine_offset_m_s", "hub wind offset [m/s]"),
    Control("gust_duration", "/wind_field", "command.gust_duration_s", "gust length [s]"),
    Control("gust", "/wind_field", "command.gust_m_s", "gust peak [m/s]", "Start gust"),
    Control("pitch_kp", "/turbine/turbine_controller", "controller.pitch.kp_s",
            "pitch PI K_P at zero pitch [s]"),
    Control("pitch_ki", "/turbine/turbine_controller", "controller.pitch.ki", "pitch PI K_I at zero pitch [-]"),
    Control("pitch_kk", "/turbine/turbine_controller", "controller.pitch.gain_schedule_kk_deg",
            "gain schedule: pitch doubling the sensitivity θ_K [deg]"),
    Control("torque_k", "/turbine/turbine_controller", "controller.torque.rgn2_k_nm_per_rad2_s2",
            "MPPT gain k of T = k ω² (HSS) [N·m/(rad/s)²]"),
    Control("torque_rate", "/turbine/turbine_controller", "controller.torque.max_rate_nm_s",
            "generator torque rate limit [N·m/s]"),
    Control("mppt_kp", "/turbine/turbine_controller", "controller.torque.mppt_speed_kp_nms",
            "MPPT-table speed PI K_P [N·m·s]"),
    Control("mppt_ki", "/turbine/turbine_controller", "controller.torque.mppt_speed_ki_nm",
            "MPPT-table speed PI K_I [N·m]"),
    Control("dip_duration", "/grid/grid_interface", "command.dip_duration_s", "dip duration [s]"),
    Control("dip_residual", "/grid/grid_interface", "command.dip_residual_pu", "dip retained voltage [pu]",
            "Start dip"),
]
CONTROLS_BY_KEY = {c.key: c for c in CONTROLS}

#: the station's own limits (a safety envelope for commands, tighter than the nodes' schemas)
STATION_SCHEMA = ParamSchema("station", [
    Param("geofence.xy_m", 30.0, "largest |x| and |y| of a commanded target point", "m", min=0.1, max=1000.0),
    Param("geofence.z_min_m", 0.3, "lowest commanded target altitude", "m", min=0.0, max=100.0),
    Param("geofence.z_max_m", 30.0, "highest commanded target altitude", "m", min=0.1, max=1000.0),
])


def parse_value(text: str | Any, param: Param) -> Any:
    """A page entry (``"4, 4, 1000"`` or ``"2.5"``) as the parameter's type; raise ConfigError if it is not one."""
    if not isinstance(text, str):
        return text
    s = text.strip()
    try:
        if param.is_array:
            parts = [x for x in s.strip("[]()").replace(";", ",").split(",") if x.strip()]
            return [param.kind(x.strip()) if param.kind is not bool else x.strip() == "true" for x in parts]
        if param.kind is bool:
            return s.lower() in ("1", "true", "yes", "on")
        if param.kind is str:
            return s
        return param.kind(float(s)) if param.kind is int else float(s)
    except ValueError:
        raise ConfigError(param.name, text, param.allowed()) from None


class CommandValidator:
    """Checks page entries against the node schemas (``schemas``: node name -> ParamSchema) and the geofence."""

    def __init__(self, schemas: Mapping[str, ParamSchema], limits: Mapping[str, Any] | None = None):
        self.schemas = dict(schemas)
        self.limits = STATION_SCHEMA.validate(dict(limits or {}))

    def param_of(self, control: Control) -> Param:
        return self.schemas[control.node][control.param]

    def validate(self, key: str, text: str | Any) -> tuple[Control, Any]:
        """(control, typed value) of a page entry, or ConfigError with the schema's message."""
        if key not in CONTROLS_BY_KEY:
            raise ConfigError(key, text, "unknown control; one of " + ", ".join(CONTROLS_BY_KEY))
        c = CONTROLS_BY_KEY[key]
        if c.node not in self.schemas:
            raise ConfigError(c.param, text, f"node {c.node} is not in this graph")
        p = self.param_of(c)
        value = p.validate(parse_value(text, p))
        if key == "target":
            lim = self.limits
            x, y, z = value
            if abs(x) > lim["geofence.xy_m"] or abs(y) > lim["geofence.xy_m"] or not (
                    lim["geofence.z_min_m"] <= z <= lim["geofence.z_max_m"]):
                raise ConfigError(c.param, value, f"outside the station's geofence |x|, |y| <= "
                                  f"{lim['geofence.xy_m']} m, {lim['geofence.z_min_m']} <= z <= "
                                  f"{lim['geofence.z_max_m']} m")
        return c, value
