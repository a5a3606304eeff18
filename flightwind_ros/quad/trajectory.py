"""Time-parametrised B-spline reference trajectories with feasibility checks.

A :class:`Trajectory` is a vector B-spline ``p(t)`` in world ENU (m) of degree 5
by default (C⁴: position, velocity, acceleration, jerk and snap are continuous,
so the feed-forward acceleration and the attitude rates it implies never jump),
plus a yaw B-spline ``psi(t)`` (rad). It is built with scipy
(``make_interp_spline`` through waypoints, or ``BSpline`` from control points).

Sampling gives position, velocity, acceleration, jerk, snap, yaw and yaw rate,
the curvature ``kappa = |v x a| / |v|^3`` and the Frenet frame
(T = v/|v|, B = v x a/|v x a|, N = B x T; NaN where undefined: at rest or on a
straight segment).

Feasibility (the seed's kinematic limits): the reference acceleration
``|a| <= max_acceleration`` (3 g default), the angular acceleration the vehicle
needs to follow it (differential flatness: the thrust axis ``z = (a + g e3)/|a + g e3|``
must turn with ``z x z''``; yaw adds ``psi''``) ``<= max_angular_acceleration``
(200 deg/s² default), and the centripetal demand ``kappa v² <= max_lateral_acceleration``
(curvature radius >= v²/a_max). Optionally the thrust limit
``|a + g e3| <= max_thrust_accel``. An infeasible reference raises
:class:`InfeasibleTrajectoryError` naming the limit, the value and the time, or
is time-scaled (:meth:`Trajectory.retimed`, :meth:`Trajectory.make_feasible`).
Time scaling by s (t -> s t) divides velocity by s, acceleration by s², jerk
by s³, snap by s⁴ while keeping the geometric path (Hollerbach 1984).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from scipy.interpolate import BSpline, make_interp_spline, make_lsq_spline

from flightwind_ros.core.errors import SimulationError
from flightwind_ros.core.params import ConfigError, Param, ParamSchema, fail

G = 9.80665


class InfeasibleTrajectoryError(SimulationError):
    """A reference exceeds a kinematic limit; ``limit``, ``value``, ``bound`` and ``time_s`` say which."""

    def __init__(self, limit: str, value: float, bound: float, time_s: float, unit: str):
        self.limit, self.value, self.bound, self.time_s, self.unit = limit, value, bound, time_s, unit
        super().__init__(
            f"reference trajectory infeasible: {limit} = {value:.4g} {unit} exceeds the limit "
            f"{bound:.4g} {unit} at t = {time_s:.3f} s (retime it: trajectory.retime: true, "
            f"or slow it down)")


@dataclass(frozen=True)
class KinematicLimits:
    """Limits a reference must respect (SI units)."""

    max_acceleration_m_s2: float = 3.0 * G
    max_angular_acceleration_rad_s2: float = math.radians(200.0)
    max_lateral_acceleration_m_s2: float = 3.0 * G
    max_thrust_accel_m_s2: float | None = None   # |a + g e3| bound from the vehicle's thrust, optional


@dataclass
class ReferenceSample:
    """The reference at one time (arrays of shape (3,) or (N, 3); world ENU, SI)."""

    t_s: np.ndarray
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    acceleration_m_s2: np.ndarray
    jerk_m_s3: np.ndarray
    snap_m_s4: np.ndarray
    yaw_rad: np.ndarray
    yaw_rate_rad_s: np.ndarray
    yaw_accel_rad_s2: np.ndarray
    curvature_1_m: np.ndarray
    tangent: np.ndarray
    normal: np.ndarray
    binormal: np.ndarray


def _unit_rows(v: np.ndarray, eps) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    eps = np.reshape(eps, (-1, 1)) if np.ndim(eps) else eps
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > eps, v / np.where(n > eps, n, 1.0), np.nan)


def thrust_axis_angular_acceleration(acc: np.ndarray, jerk: np.ndarray, snap: np.ndarray,
                                     g: float = G) -> np.ndarray:
    """|z x z''| of the thrust axis z = f/|f|, f = a + g e3 (rad/s², rows of (N,3) inputs).

    With n = |f|: z' = (f' - z (z·f'))/n and z'' follows by differentiating again;
    the thrust axis turns with angular velocity z x z' and angular acceleration z x z''.
    """
    f = np.array(acc, dtype=float, ndmin=2)
    f[:, 2] += g
    f1 = np.array(jerk, dtype=float, ndmin=2)
    f2 = np.array(snap, dtype=float, ndmin=2)
    n = np.linalg.norm(f, axis=1, keepdims=True)
    z = f / n
    zf1 = np.sum(z * f1, axis=1, keepdims=True)
    zd = (f1 - z * zf1) / n
    nd = zf1
    zdd = (f2 - zd * zf1 - z * (np.sum(zd * f1, axis=1, keepdims=True) + np.sum(z * f2, axis=1, keepdims=True))) / n \
        - (f1 - z * zf1) * nd / n ** 2
    return np.linalg.norm(np.cross(z, zdd), axis=1)


class Trajectory:
    """A C² (default degree-5, C⁴) B-spline reference over ``[t_start_s, t_end_s]``; held constant outside."""

    def __init__(self, position: BSpline, yaw: BSpline | None = None, name: str = "custom"):
        if position.c.ndim != 2 or position.c.shape[1] != 3:
            raise ValueError("position spline must be 3-dimensional")
        self.position = position
        self.degree = int(position.k)
        t = position.t
        self.t_start_s = float(t[self.degree])
        self.t_end_s = float(t[-self.degree - 1])
        if yaw is None:
            yaw = BSpline(np.array([self.t_start_s] * 2 + [self.t_end_s] * 2), np.zeros(2), 1)
        self.yaw = yaw
        self.name = name
        # derivatives by evaluation with nu (piecewise; works across repeated knots too)
        self._d = [self._deriv(position, i) for i in range(1, 5)]
        ky = int(yaw.k)
        self._yd = [self._deriv(yaw, i) if i <= ky else None for i in range(1, 3)]

    @staticmethod
    def _deriv(sp: BSpline, nu: int):
        return lambda x: sp(x, nu=nu)

    # -- construction ---------------------------------------------------------------------------
    @classmethod
    def from_waypoints(cls, times_s: Sequence[float], points_m: Sequence[Sequence[float]],
                       degree: int = 5, yaw_rad: Sequence[float] | None = None,
                       start_velocity=(0.0, 0.0, 0.0), end_velocity=(0.0, 0.0, 0.0),
                       name: str = "waypoints") -> "Trajectory":
        """Interpolating spline through ``points_m`` at ``times_s``.

        Degree 5 with velocity given and acceleration zero at both ends (scipy
        ``make_interp_spline`` with ``bc_type``); degree 3 with velocity given.
        """
        t = np.asarray(times_s, dtype=float)
        p = np.asarray(points_m, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3 or len(t) != len(p):
            raise ConfigError("waypoints", p.tolist(), "expected N points of [x, y, z] with N times")
        if len(t) < 2 or np.any(np.diff(t) <= 0):
            raise ConfigError("waypoint_times_s", t.tolist(), "expected >= 2 strictly increasing times")
        if degree not in (3, 5):
            raise ConfigError("degree", degree, "expected 3 or 5")
        v0, v1 = np.asarray(start_velocity, float), np.asarray(end_velocity, float)
        if degree == 5:
            bc = ([(1, v0), (2, np.zeros(3))], [(1, v1), (2, np.zeros(3))])
        else:
            bc = ([(1, v0)], [(1, v1)])
        pos = make_interp_spline(t, p, k=degree, bc_type=bc)
        yaw = None
        if yaw_rad is not None:
            y = np.unwrap(np.asarray(yaw_rad, dtype=float))
            if len(y) != len(t):
                raise ConfigError("yaw_rad", list(yaw_rad), "expected one yaw per waypoint")
            yaw = make_interp_spline(t, y, k=3, bc_type=([(1, 0.0)], [(1, 0.0)])) if len(t) >= 2 else None
        return cls(pos, yaw, name)

    @classmethod
    def from_control_points(cls, control_points_m: Sequence[Sequence[float]], duration_s: float,
                            degree: int = 5, t_start_s: float = 0.0,
                            name: str = "control_points") -> "Trajectory":
        """Clamped uniform B-spline (end knots repeated degree+1 times) over ``duration_s``.

        The curve starts at the first control point and ends at the last, as in the
        seed's uniform-with-repeated-end-knots vector.
        """
        c = np.asarray(control_points_m, dtype=float)
        if c.ndim != 2 or c.shape[1] != 3 or len(c) < degree + 1:
            raise ConfigError("control_points", c.tolist(), f"expected >= {degree + 1} points of [x, y, z]")
        if duration_s <= 0:
            raise ConfigError("duration_s", duration_s, "expected > 0")
        n_inner = len(c) - degree - 1
        inner = np.linspace(0, 1, n_inner + 2)[1:-1]
        knots = np.r_[np.zeros(degree + 1), inner, np.ones(degree + 1)] * duration_s + t_start_s
        return cls(BSpline(knots, c, degree), None, name)

    # -- sampling -------------------------------------------------------------------------------
    def sample(self, t_s) -> ReferenceSample:
        """Reference at time(s) ``t_s`` (scalar or 1-D array); constant hold outside the span."""
        scalar = np.ndim(t_s) == 0
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        tc = np.clip(t, self.t_start_s, self.t_end_s)
        inside = ((t >= self.t_start_s) & (t <= self.t_end_s))[:, None]
        p = self.position(tc)
        d = [np.where(inside, di(tc), 0.0) for di in self._d]
        yaw = self.yaw(tc)
        yd = [np.where(inside[:, 0], y(tc), 0.0) if y is not None else np.zeros_like(tc) for y in self._yd]
        v, a = d[0], d[1]
        speed = np.linalg.norm(v, axis=1)
        vxa = np.cross(v, a)
        nvxa = np.linalg.norm(vxa, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            kappa = np.where(speed > 1e-9, nvxa / np.maximum(speed, 1e-300) ** 3, 0.0)
        tan = _unit_rows(v, 1e-9)
        binorm = _unit_rows(vxa, 1e-9 * np.maximum(speed, 1e-9))
        normal = np.cross(binorm, tan)
        out = ReferenceSample(t, p, v, a, d[2], d[3], yaw, yd[0], yd[1], kappa, tan, normal, binorm)
        if scalar:
            for k, val in vars(out).items():
                setattr(out, k, val[0])
        return out

    def tabulate(self, dt_s: float, t_end_s: float | None = None, t0_s: float = 0.0) -> ReferenceSample:
        """Sample on the grid ``t0, t0+dt, ...`` up to ``t_end_s`` (for a runner's lookup table)."""
        t_end = self.t_end_s if t_end_s is None else t_end_s
        n = int(math.floor((t_end - t0_s) / dt_s + 1e-9)) + 1
        return self.sample(t0_s + dt_s * np.arange(n))

    @property
    def duration_s(self) -> float:
        """Length of the spline's time span, s."""
        return self.t_end_s - self.t_start_s

    # -- feasibility ----------------------------------------------------------------------------
    def _grid(self, dt_s: float | None = None) -> np.ndarray:
        if dt_s is None:
            dt_s = min(0.005, self.duration_s / 2000.0) if self.duration_s > 0 else 1.0
        n = max(2, int(math.ceil(self.duration_s / dt_s)) + 1)
        return np.linspace(self.t_start_s, self.t_end_s, n)

    def limit_report(self, dt_s: float | None = None) -> dict:
        """Peak of each limited quantity and its time: {name: (value, time_s)}."""
        s = self.sample(self._grid(dt_s))
        acc = np.linalg.norm(s.acceleration_m_s2, axis=1)
        ang_tilt = thrust_axis_angular_acceleration(s.acceleration_m_s2, s.jerk_m_s3, s.snap_m_s4)
        ang = np.hypot(ang_tilt, s.yaw_accel_rad_s2)
        lat = s.curvature_1_m * np.sum(s.velocity_m_s ** 2, axis=1)
        f = s.acceleration_m_s2.copy()
        f[:, 2] += G
        thrust = np.linalg.norm(f, axis=1)
        out = {}
        for name, arr in (("acceleration", acc), ("angular_acceleration", ang),
                          ("lateral_acceleration", lat), ("thrust_acceleration", thrust)):
            i = int(np.argmax(arr))
            out[name] = (float(arr[i]), float(s.t_s[i]))
        return out

    def check_feasible(self, limits: KinematicLimits = KinematicLimits(), dt_s: float | None = None) -> dict:
        """Raise :class:`InfeasibleTrajectoryError` on the first violated limit; return the peaks."""
        rep = self.limit_report(dt_s)
        checks = [("acceleration", limits.max_acceleration_m_s2, "m/s^2"),
                  ("angular_acceleration", limits.max_angular_acceleration_rad_s2, "rad/s^2"),
                  ("lateral_acceleration (curvature * v^2)", limits.max_lateral_acceleration_m_s2, "m/s^2"),
                  ("thrust_acceleration |a + g|", limits.max_thrust_accel_m_s2, "m/s^2")]
        for name, bound, unit in checks:
            if bound is None:
                continue
            value, t = rep[name.split(" ")[0]]
            if value > bound * (1 + 1e-9):
                if name.startswith("angular"):
                    raise InfeasibleTrajectoryError(name, math.degrees(value), math.degrees(bound), t, "deg/s^2")
                raise InfeasibleTrajectoryError(name, value, bound, t, unit)
        return rep

    def is_feasible(self, limits: KinematicLimits = KinematicLimits(), dt_s: float | None = None) -> bool:
        """True when :meth:`check_feasible` passes."""
        try:
            self.check_feasible(limits, dt_s)
            return True
        except InfeasibleTrajectoryError:
            return False

    def retimed(self, scale: float) -> "Trajectory":
        """The same path traversed ``scale`` times slower (t -> scale·t about ``t_start_s``)."""
        if not scale > 0:
            raise ValueError(f"time scale must be > 0, got {scale}")
        t0 = self.t_start_s

        def stretch(sp: BSpline) -> BSpline:
            return BSpline(t0 + (sp.t - t0) * scale, sp.c, sp.k)

        return Trajectory(stretch(self.position), stretch(self.yaw), self.name + f"_x{scale:.3g}")

    def make_feasible(self, limits: KinematicLimits = KinematicLimits(), max_scale: float = 100.0,
                      rtol: float = 1e-3) -> tuple["Trajectory", float]:
        """Smallest time scale s >= 1 (bisection) that makes the reference feasible; returns (traj, s)."""
        if self.is_feasible(limits):
            return self, 1.0
        lo, hi = 1.0, 2.0
        while not self.retimed(hi).is_feasible(limits):
            lo, hi = hi, hi * 2.0
            if hi > max_scale:
                # report the violation at the largest scale tried
                self.retimed(max_scale).check_feasible(limits)
        while hi - lo > rtol * lo:
            mid = 0.5 * (lo + hi)
            if self.retimed(mid).is_feasible(limits):
                hi = mid
            else:
                lo = mid
        return self.retimed(hi), hi


# ------------------------------------------------------------------------------------------------
# presets
# ------------------------------------------------------------------------------------------------
def _phase_profile(omega: float, ramp_s: float, hold_s: float, dt: float):
    """Phase phi(t) with angular rate rising smoothly 0 -> omega over ramp_s, held, then falling to 0.

    The rate follows the minimum-jerk smoothstep 10u³-15u⁴+6u⁵, so phi is C⁴ at the joins.
    Returns (t, phi) sampled every dt.
    """
    def ramp_integral(u):  # ∫_0^u smoothstep
        return 2.5 * u ** 4 - 3 * u ** 5 + u ** 6

    total = 2 * ramp_s + hold_s
    t = np.linspace(0, total, int(round(total / dt)) + 1)
    phi = np.empty_like(t)
    for i, tk in enumerate(t):
        if ramp_s > 0 and tk < ramp_s:
            phi[i] = omega * ramp_s * ramp_integral(tk / ramp_s)
        elif tk <= ramp_s + hold_s:
            phi[i] = omega * ramp_s * 0.5 + omega * (tk - ramp_s)
        else:
            u = (tk - ramp_s - hold_s) / ramp_s
            phi[i] = omega * ramp_s * 0.5 + omega * hold_s + omega * ramp_s * (u - ramp_integral(u))
    return t, phi


def _fit_path(t: np.ndarray, pts: np.ndarray, name: str, degree: int = 5) -> Trajectory:
    return Trajectory.from_waypoints(t, pts, degree=degree, name=name)


def hover(position_m=(0.0, 0.0, 1.0), duration_s: float = 10.0, yaw_rad: float = 0.0) -> Trajectory:
    """Constant set-point (a degree-5 spline with all control points equal)."""
    p = np.asarray(position_m, dtype=float)
    knots = np.r_[np.zeros(6), np.full(6, duration_s)]
    yaw = BSpline(np.array([0, 0, duration_s, duration_s], float), np.full(2, yaw_rad), 1)
    return Trajectory(BSpline(knots, np.tile(p, (6, 1)), 5), yaw, "hover")


def step(start_m=(0.0, 0.0, 1.0), end_m=(1.0, 0.0, 2.0), step_time_s: float = 1.0,
         transition_s: float = 0.0, duration_s: float = 10.0) -> Trajectory:
    """Set-point step from ``start_m`` to ``end_m`` at ``step_time_s``.

    ``transition_s = 0`` is an ideal step (position jumps; velocity and acceleration
    references are zero: a set-point change, for rise time / overshoot / settling,
    exempt from the feasibility check). ``transition_s > 0`` is the minimum-jerk
    quintic (a degree-5 Bézier with control points p0,p0,p0,p1,p1,p1).
    """
    p0, p1 = np.asarray(start_m, float), np.asarray(end_m, float)
    if transition_s > 0:
        t0, t1 = step_time_s, step_time_s + transition_s
        if t1 >= duration_s:
            raise ConfigError("trajectory.transition_s", transition_s,
                              f"step must end before duration_s = {duration_s}")
        # the hold-quintic-hold function lies in the degree-5 spline space with triple knots
        # at t0 and t1 (C² joins), so a least-squares fit on dense samples reproduces it exactly
        inner = ([t0] * 3 if t0 > 0 else []) + [t1] * 3
        knots = np.r_[np.zeros(6), inner, np.full(6, duration_s)]
        ts = np.linspace(0.0, duration_s, 40 * len(knots) + 200)
        u = np.clip((ts - t0) / transition_s, 0.0, 1.0)
        sm = u ** 3 * (10 - 15 * u + 6 * u ** 2)
        pts = p0 + sm[:, None] * (p1 - p0)
        return Trajectory(make_lsq_spline(ts, pts, knots, k=5), None, "step")
    # ideal step: degree-0 spline (piecewise constant) wrapped to look like a degree-5 one
    return StepTrajectory(p0, p1, step_time_s, duration_s)


class StepTrajectory(Trajectory):
    """Ideal set-point step (piecewise-constant position, zero derivatives)."""

    def __init__(self, p0, p1, step_time_s: float, duration_s: float):
        knots = np.array([0.0, step_time_s, duration_s])
        pos = BSpline(knots, np.vstack([p0, p1]), 0)
        self.position = pos
        self.degree = 0
        self.t_start_s, self.t_end_s = 0.0, float(duration_s)
        self.yaw = BSpline(np.array([0, 0, duration_s, duration_s], float), np.zeros(2), 1)
        self.name = "step"
        self.step_time_s = float(step_time_s)
        self.start_m, self.end_m = np.asarray(p0, float), np.asarray(p1, float)
        self._d = [lambda x: np.zeros((len(x), 3))] * 4
        self._yd = [None, None]

    def sample(self, t_s) -> ReferenceSample:
        scalar = np.ndim(t_s) == 0
        t = np.atleast_1d(np.asarray(t_s, dtype=float))
        p = np.where((t >= self.step_time_s)[:, None], self.end_m, self.start_m)
        z3 = np.zeros((len(t), 3))
        z1 = np.zeros(len(t))
        nan3 = np.full((len(t), 3), np.nan)
        out = ReferenceSample(t, p, z3, z3.copy(), z3.copy(), z3.copy(), z1, z1.copy(), z1.copy(), z1.copy(),
                              nan3, nan3.copy(), nan3.copy())
        if scalar:
            for k, val in vars(out).items():
                setattr(out, k, val[0])
        return out

    def check_feasible(self, limits: KinematicLimits = KinematicLimits(), dt_s=None) -> dict:
        """A set-point step carries no feed-forward: nothing to check."""
        return {}

    def retimed(self, scale: float) -> "Trajectory":
        return self


def circle(radius_m: float = 2.0, speed_m_s: float = 2.0, altitude_m: float = 1.5, laps: float = 2.0,
           ramp_s: float = 2.0, center_m=(0.0, 0.0), knot_dt_s: float = 0.05) -> Trajectory:
    """Horizontal circle starting at rest at (cx + R, cy, h), counter-clockwise, speed ramped in and out."""
    if radius_m <= 0 or speed_m_s <= 0 or laps <= 0:
        raise ConfigError("circle", dict(radius_m=radius_m, speed_m_s=speed_m_s, laps=laps), "expected > 0")
    omega = speed_m_s / radius_m
    total_phase = 2 * math.pi * laps
    hold = max(0.0, (total_phase - omega * ramp_s) / omega)  # ramps each cover omega*ramp_s/2 of phase
    t, phi = _phase_profile(omega, ramp_s, hold, knot_dt_s)
    pts = np.c_[center_m[0] + radius_m * np.cos(phi), center_m[1] + radius_m * np.sin(phi),
                np.full_like(phi, altitude_m)]
    return _fit_path(t, pts, "circle")


def figure8(size_x_m: float = 3.0, size_y_m: float = 1.5, period_s: float = 8.0, altitude_m: float = 1.5,
            laps: float = 2.0, ramp_s: float = 2.0, knot_dt_s: float = 0.05) -> Trajectory:
    """Lemniscate of Gerono x = A sin(phi), y = B sin(2 phi) through the start point (0, 0, h).

    One lap per ``period_s`` at cruise; the phase rate ramps in and out over ``ramp_s``.
    """
    if size_x_m <= 0 or size_y_m <= 0 or period_s <= 0 or laps <= 0:
        raise ConfigError("figure8", dict(size_x_m=size_x_m, size_y_m=size_y_m, period_s=period_s),
                          "expected > 0")
    omega = 2 * math.pi / period_s
    total_phase = 2 * math.pi * laps
    hold = max(0.0, (total_phase - omega * ramp_s) / omega)
    t, phi = _phase_profile(omega, ramp_s, hold, knot_dt_s)
    pts = np.c_[size_x_m * np.sin(phi), size_y_m * np.sin(2 * phi), np.full_like(phi, altitude_m)]
    return _fit_path(t, pts, "figure8")


GROUND_Z_M = 0.0   # the ground plane of the plant's contact model (ENU z = 0)


def _check_above_ground(v: dict) -> None:
    """Reject reference points below the ground plane (a start in the ground is physically impossible:
    the contact model would launch the vehicle out of it)."""
    pts = []
    if v["preset"] in ("hover", "step"):
        pts.append(("start_m", v["start_m"]))
    if v["preset"] == "step":
        pts.append(("end_m", v["end_m"]))
    for key, p in pts:
        if p[2] < GROUND_Z_M:
            fail(key, p, f"z = {p[2]!r} m is below the ground plane z = {GROUND_Z_M} m (world ENU, z up): "
                         "expected z >= 0")
    if v["preset"] == "waypoints":
        flat = v["waypoints_m"]
        low = [flat[i] for i in range(2, len(flat), 3) if flat[i] < GROUND_Z_M]
        if low:
            fail("waypoints_m", flat, f"waypoint z = {low[0]!r} m is below the ground plane z = {GROUND_Z_M} m: "
                                      "expected every z >= 0")


def check_reference_above_ground(traj: "Trajectory", dt_s: float = 0.01) -> None:
    """Raise ConfigError if the sampled reference dips below the ground plane (e.g. a waypoint spline
    overshooting between points near the ground)."""
    t = traj._grid(dt_s)
    z = np.asarray(traj.sample(t).position_m, float)[:, 2]
    i = int(np.argmin(z))
    if z[i] < GROUND_Z_M - 1e-9:
        raise ConfigError("trajectory", traj.name, f"the reference goes below the ground plane: z = {z[i]:.3f} m "
                                                   f"at t = {t[i]:.2f} s (expected z >= 0 everywhere)")


TRAJECTORY_SCHEMA = ParamSchema("trajectory", [
    Param("preset", "hover", "reference shape", choices=("hover", "step", "circle", "figure8", "waypoints")),
    Param("altitude_m", 1.5, "cruise / hover altitude (ENU z)", "m", min=0.0),
    Param("start_m", [0.0, 0.0, 1.5], "hover point / step start", "m", length=3),
    Param("end_m", [1.0, 0.0, 2.5], "step target", "m", length=3),
    Param("step_time_s", 1.0, "time of the step", "s", min=0.0),
    Param("transition_s", 0.0, "step transition (0 = ideal set-point step)", "s", min=0.0),
    Param("radius_m", 2.0, "circle radius", "m", min=0.0, min_exclusive=True),
    Param("speed_m_s", 2.0, "circle cruise speed", "m/s", min=0.0, min_exclusive=True),
    Param("size_x_m", 3.0, "figure-8 half-width along x", "m", min=0.0, min_exclusive=True),
    Param("size_y_m", 1.5, "figure-8 half-height along y", "m", min=0.0, min_exclusive=True),
    Param("period_s", 8.0, "figure-8 lap time at cruise", "s", min=0.0, min_exclusive=True),
    Param("laps", 2.0, "laps of circle / figure-8", min=0.0, min_exclusive=True),
    Param("ramp_s", 2.0, "speed ramp-in / ramp-out time", "s", min=0.0),
    Param("duration_s", 10.0, "span of hover / step references", "s", min=0.0, min_exclusive=True),
    Param("waypoints_m", [0.0], "flat list x0,y0,z0,x1,... of waypoints (preset waypoints)", "m"),
    Param("waypoint_times_s", [0.0], "times of the waypoints (preset waypoints)", "s"),
    Param("retime", False, "time-scale an infeasible reference until it is feasible instead of rejecting it"),
    Param("max_acceleration_m_s2", 3.0 * G, "reference acceleration limit (seed: 3 g)", "m/s^2",
          min=0.0, min_exclusive=True),
    Param("max_angular_acceleration_deg_s2", 200.0, "angular acceleration limit (seed: 200 deg/s^2)", "deg/s^2",
          min=0.0, min_exclusive=True),
    Param("max_lateral_acceleration_m_s2", 3.0 * G, "centripetal limit: curvature * v^2 <= this", "m/s^2",
          min=0.0, min_exclusive=True),
], checks=(_check_above_ground,))


def limits_from_params(p: Mapping, max_thrust_accel_m_s2: float | None = None) -> KinematicLimits:
    """KinematicLimits from validated trajectory parameters (and an optional vehicle thrust bound)."""
    return KinematicLimits(p["max_acceleration_m_s2"], math.radians(p["max_angular_acceleration_deg_s2"]),
                           p["max_lateral_acceleration_m_s2"], max_thrust_accel_m_s2)


def build_trajectory(p: Mapping, limits: KinematicLimits | None = None) -> tuple[Trajectory, float]:
    """Build the preset named by validated parameters ``p``; check (or retime) it. Returns (traj, scale)."""
    preset = p["preset"]
    if preset == "hover":
        traj = hover(p["start_m"], p["duration_s"])
    elif preset == "step":
        traj = step(p["start_m"], p["end_m"], p["step_time_s"], p["transition_s"], p["duration_s"])
    elif preset == "circle":
        traj = circle(p["radius_m"], p["speed_m_s"], p["altitude_m"], p["laps"], p["ramp_s"])
    elif preset == "figure8":
        traj = figure8(p["size_x_m"], p["size_y_m"], p["period_s"], p["altitude_m"], p["laps"], p["ramp_s"])
    else:
        flat = p["waypoints_m"]
        if len(flat) % 3 or len(flat) < 6:
            raise ConfigError("trajectory.waypoints_m", flat, "expected a flat list of >= 2 [x, y, z] triples")
        traj = Trajectory.from_waypoints(p["waypoint_times_s"], np.reshape(flat, (-1, 3)))
    check_reference_above_ground(traj)
    limits = limits or limits_from_params(p)
    if p["retime"]:
        return traj.make_feasible(limits)
    traj.check_feasible(limits)
    return traj, 1.0
