"""trajectory: the quadrotor's reference — B-spline (or preset) sampled for the position loop.

Wraps :func:`flightwind_ros.quad.trajectory.build_trajectory` (feasibility-checked or
retimed). Publishes ``/quad/reference`` (one MultiDOFJointTrajectory point: position +
yaw quaternion, velocity, acceleration; stamped at the sample time) at ``rate_hz``
(the position-loop rate; sample times ``k * period`` exactly as the batch runner's
table) and the whole planned ``/quad/path`` once (transient local). Live commands (parameters, applied at the
next sample): ``command.target_m`` (a rest-to-rest move there) and ``command.preset`` (a move to the preset's
start point, then the preset). A ``link_loss`` fault of the run's schedule (``faults`` parameter) silences the
reference for the samples whose time it covers, as the batch runner holds its last reference then.
"""
from __future__ import annotations

import math
import sys

from geometry_msgs.msg import Transform, Twist
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from flightwind_ros.core.params import Param, ParamSchema, subtree
from flightwind_ros.quad.trajectory import TRAJECTORY_SCHEMA

from .fault_hooks import FAULT_EVENTS_PUBLICATION, FAULTS_PARAM, NodeFaults
from .msg_util import stamp_from_ns
from .node_base import FlightwindNode, run_node
from .ros_params import merge_schemas

NODE_SCHEMA = ParamSchema("trajectory", [
    Param("rate_hz", 125.0, "reference rate (the controller's position-loop rate)", "Hz", min=0.1, max=2000.0),
    Param("plant_dt_s", 0.001, "plant step: reference sample times are integer multiples of it", "s",
          min=1e-6, max=0.1),
    Param("path_dt_s", 0.05, "sample spacing of the published planned path", "s", min=0.001, max=10.0),
    Param("path_duration_s", 0.0, "span of the published path (0 = the trajectory's own)", "s", min=0.0),
    Param("command.target_m", [0.0, 0.0, 1.0], "target point (world ENU): a live change moves the reference "
          "there rest-to-rest and holds it (the planned trajectory is left)", "m", length=3, min=-1000.0,
          max=1000.0),
    Param("command.move_time_s", 4.0, "duration of a move to a new target point", "s", min=0.1, max=600.0),
    Param("command.preset", "planned", "reference preset: a live change flies rest-to-rest (command.move_time_s) "
          "to the preset's start point, then flies the preset from its start, built with this node's "
          "trajectory.* parameters ('planned' = the scenario's own trajectory)",
          choices=("planned", "hover", "step", "circle", "figure8")),
    FAULTS_PARAM,
])
SCHEMA = merge_schemas("trajectory", {"": NODE_SCHEMA, "trajectory": TRAJECTORY_SCHEMA})


def reference_point(t_from_start_s: float, p, v, a, yaw: float) -> MultiDOFJointTrajectoryPoint:
    """One trajectory point (ENU, SI) with the yaw as a quaternion about z."""
    pt = MultiDOFJointTrajectoryPoint()
    tr = Transform()
    tr.translation.x, tr.translation.y, tr.translation.z = float(p[0]), float(p[1]), float(p[2])
    tr.rotation.w, tr.rotation.z = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    vel, acc = Twist(), Twist()
    vel.linear.x, vel.linear.y, vel.linear.z = float(v[0]), float(v[1]), float(v[2])
    acc.linear.x, acc.linear.y, acc.linear.z = float(a[0]), float(a[1]), float(a[2])
    pt.transforms = [tr]
    pt.velocities = [vel]
    pt.accelerations = [acc]
    ns = int(round(t_from_start_s * 1e9))
    pt.time_from_start.sec, pt.time_from_start.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
    return pt


def fill_reference_point(pt: MultiDOFJointTrajectoryPoint, t_from_start_s: float, p, v, a, yaw: float) -> None:
    """Overwrite a point made by :func:`reference_point` in place (no allocation per sample)."""
    tr, vel, acc = pt.transforms[0], pt.velocities[0].linear, pt.accelerations[0].linear
    tr.translation.x, tr.translation.y, tr.translation.z = float(p[0]), float(p[1]), float(p[2])
    tr.rotation.w, tr.rotation.z = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    vel.x, vel.y, vel.z = float(v[0]), float(v[1]), float(v[2])
    acc.x, acc.y, acc.z = float(a[0]), float(a[1]), float(a[2])
    ns = int(round(t_from_start_s * 1e9))
    pt.time_from_start.sec, pt.time_from_start.nanosec = ns // 1_000_000_000, ns % 1_000_000_000


def rest_to_rest_quintic(p0, v0, a0, p1, duration_s: float):
    """Per-axis quintic coefficients (c0..c5, ascending powers of t) from (p0, v0, a0) to rest at ``p1``.

    The minimum-jerk boundary problem (position, velocity, acceleration fixed at both ends; Flash & Hogan
    1985): c0..c2 from the start state, c3..c5 from the 3x3 end-condition system.
    """
    import numpy as np

    t = duration_s
    m = np.array([[t**3, t**4, t**5], [3 * t**2, 4 * t**3, 5 * t**4], [6 * t, 12 * t**2, 20 * t**3]])
    out = []
    for x0, dx0, ddx0, x1 in zip(p0, v0, a0, p1):
        c345 = np.linalg.solve(m, [x1 - x0 - dx0 * t - 0.5 * ddx0 * t * t, -dx0 - ddx0 * t, -ddx0])
        out.append([x0, dx0, 0.5 * ddx0, *c345.tolist()])
    return out


def eval_quintic(coeffs, t: float) -> tuple:
    """(position, velocity, acceleration) per axis of :func:`rest_to_rest_quintic` coefficients at ``t``."""
    p, v, a = [], [], []
    for c0, c1, c2, c3, c4, c5 in coeffs:
        p.append(c0 + t * (c1 + t * (c2 + t * (c3 + t * (c4 + t * c5)))))
        v.append(c1 + t * (2 * c2 + t * (3 * c3 + t * (4 * c4 + t * 5 * c5))))
        a.append(2 * c2 + t * (6 * c3 + t * (12 * c4 + t * 20 * c5)))
    return p, v, a


class TrajectoryNode(FlightwindNode):
    """Publishes the reference sampled from the core trajectory (or a move to a commanded target point)."""

    NODE_NAME = "trajectory"
    NAMESPACE = "/quad"
    SCHEMA = SCHEMA
    PUBLICATIONS = {"reference": ("trajectory_msgs/msg/MultiDOFJointTrajectory", "stream"),
                    "path": ("trajectory_msgs/msg/MultiDOFJointTrajectory", "latched"),
                    **FAULT_EVENTS_PUBLICATION}
    TUNABLE = ("command.target_m", "command.move_time_s", "command.preset")

    #: span of one tabulated block of reference samples, s
    BLOCK_S = 1.0

    def setup(self) -> None:
        from flightwind_ros.quad.trajectory import build_trajectory, limits_from_params

        p = self.params
        tp = subtree(p, "trajectory")
        self.traj, self.time_scale = build_trajectory(tp, limits_from_params(tp))
        self.planned = self.traj
        #: sample index at which self.traj's time 0 lies (a preset started live begins later than the run)
        self._traj_k0 = 0
        #: a preset to fly once the move to its start point ends, and the one checked by check_parameters
        self._after = None
        self._checked_preset: tuple | None = None
        dt = p["plant_dt_s"]
        self.period_s = max(1, int(round(1.0 / (p["rate_hz"] * dt)))) * dt
        self.k = 0
        self.publisher("reference")
        self.publisher("path")
        from flightwind_ros.quad.faults import QUAD_FAULTS

        self.faults = NodeFaults(self, QUAD_FAULTS)
        # the reference is tabulated in blocks (one vectorised spline evaluation per block, like the
        # batch runner's table) instead of one scalar evaluation (~0.3 ms) per sample
        self._block_n = max(1, int(round(self.BLOCK_S / self.period_s)))
        self._block_k0 = None
        self._block = None
        self._point = reference_point(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0)
        #: a commanded move: (first sample index, quintic coefficients, duration s, yaw rad), or None
        self._move = None
        self._last = None

    def start(self) -> None:
        self.t0_ns = self.now_ns()
        span = self.params["path_duration_s"] or float(self.traj.duration_s)
        tab = self.traj.tabulate(self.params["path_dt_s"], span)
        path = MultiDOFJointTrajectory()
        path.header.stamp = stamp_from_ns(self.t0_ns)
        path.header.frame_id = "map"
        path.joint_names = ["base_link"]
        path.points = [reference_point(t, pp, v, a, y) for t, pp, v, a, y in zip(
            tab.t_s.tolist(), tab.position_m.tolist(), tab.velocity_m_s.tolist(), tab.acceleration_m_s2.tolist(),
            tab.yaw_rad.tolist())]
        self.publish("path", path)
        self._msg = MultiDOFJointTrajectory()
        self._msg.header.frame_id = "map"
        self._msg.joint_names = ["base_link"]
        self._msg.points = [self._point]
        self._publish_sample()
        self.rate_timer("reference", 1.0 / self.period_s, self._on_timer)

    def preset_trajectory(self, values: dict):
        """The trajectory ``command.preset`` names, built (feasibility-checked or retimed as the scenario's
        is) from the node's ``trajectory.*`` parameters; ConfigError if it cannot be flown."""
        from flightwind_ros.core.errors import SimulationError
        from flightwind_ros.core.params import ConfigError
        from flightwind_ros.quad.trajectory import build_trajectory, limits_from_params

        preset = values["command.preset"]
        if preset == "planned":
            return self.planned
        tp = {**subtree(values, "trajectory"), "preset": preset}
        try:
            return build_trajectory(tp, limits_from_params(tp))[0]
        except SimulationError as exc:   # infeasible with the node's limits and no retiming
            raise ConfigError("command.preset", preset, str(exc)) from None

    def check_parameters(self, values: dict, changed: dict) -> None:
        """A preset must build and pass the feasibility check (kept for :meth:`apply_parameters`)."""
        if "command.preset" in changed:
            self._checked_preset = (changed["command.preset"], self.preset_trajectory(values))

    def apply_parameters(self, changed: dict) -> None:
        """A new target point: a rest-to-rest move from the present reference sample, starting now; a new
        preset: the same move to the preset's start point, then the preset from its time 0."""
        if self._last is None or not ({"command.target_m", "command.preset"} & set(changed)):
            return
        t, p, v, a, yaw = self._last
        dur = self.params["command.move_time_s"]
        if "command.preset" in changed:
            name = changed["command.preset"]
            traj = self._checked_preset[1] if self._checked_preset and self._checked_preset[0] == name else \
                self.preset_trajectory(self.params)
            s0 = traj.sample(0.0)
            goal, self._after = [float(x) for x in s0.position_m], traj
            self.get_logger().info(f"preset {name}: moving to its start {goal} m in {dur} s, then flying it")
        else:
            goal, self._after = self.params["command.target_m"], None
            self.get_logger().info(f"moving to target {goal} m in {dur} s")
        self._move = (self.k, rest_to_rest_quintic(p, v, a, goal, dur), dur, yaw)

    def _on_timer(self) -> None:
        self.apply_pending_parameters()
        due = (self.now_ns() - self.t0_ns) // int(round(self.period_s * 1e9))
        while self.k < due:   # a late timer publishes every missed sample (own stamp); one under lockstep
            self.k += 1
            self._publish_sample()

    def _sample(self, k: int) -> tuple:
        """(t, position, velocity, acceleration, yaw) of sample ``k`` (t = k * period; the trajectory's own
        time (k - its first sample) * period), from the block table."""
        import numpy as np

        j = k - (self._block_k0 if self._block_k0 is not None else k + 1)
        if not 0 <= j < self._block_n:
            self._block_k0, j = k, 0
            ks = np.arange(k, k + self._block_n)
            s = self.traj.sample(self.period_s * (ks - self._traj_k0))
            self._block = list(zip((self.period_s * ks).tolist(), s.position_m.tolist(), s.velocity_m_s.tolist(),
                                   s.acceleration_m_s2.tolist(), s.yaw_rad.tolist()))
        return self._block[j]

    def _publish_sample(self) -> None:
        if self._move is not None and self._after is not None and \
                (self.k - self._move[0]) * self.period_s >= self._move[2] - 1e-9:
            # the move to a preset's start point is complete: fly the preset from its time 0, from this sample
            self.traj, self._traj_k0, self._after, self._move, self._block_k0 = self._after, self.k, None, None, None
        if self._move is None:
            t, p, v, a, yaw = self._sample(self.k)
        else:
            k0, coeffs, dur, yaw = self._move
            t = self.k * self.period_s
            p, v, a = eval_quintic(coeffs, min(dur, (self.k - k0) * self.period_s))
        self._last = (t, p, v, a, yaw)
        self.faults.poll()
        if self.faults.schedule.active(t, "link_loss"):
            return                 # the link is down: this sample never reaches the controller
        m = self._msg
        m.header.stamp = stamp_from_ns(self.t0_ns + int(round(t * 1e9)))
        fill_reference_point(self._point, t, p, v, a, yaw)
        self.publish("reference", m)


def main(args=None) -> None:
    """Console-script entry point."""
    sys.exit(run_node(TrajectoryNode, args))


if __name__ == "__main__":
    main()
