"""Flight controller assembly: position loop -> attitude loop -> mixer, each at its own sample time.

``type: cascade`` (default): :class:`~.lqr_position.LQRPositionController` at
``position.rate_hz`` gives collective thrust and desired attitude; the attitude
law (``attitude.law: pid`` -> :class:`~.attitude_pid.AttitudePID`, or
``sliding_mode`` -> :class:`~.sliding_mode.SlidingModeAttitude`) at
``attitude.rate_hz`` gives body torque; :class:`~.mixer.Mixer` gives throttles.
``type: full_state_lqr``: :class:`~.full_state_lqr.FullStateLQR` at the attitude
rate gives thrust and torque directly.

Bandwidth rule (seed: the inner loop must be 3–5× faster than the outer loop):
:func:`loop_analysis` linearises both loops with python-control — inner: the
attitude law on 1/s² behind the motor lag (time constant from the vehicle at hover)
and 1.5 attitude samples of delay (Padé); outer: the LQR axis loop with an ideal
inner loop — and takes their closed-loop −3 dB bandwidths. The inner bandwidth of the
rule is that of the set-point path (attitude command -> attitude), which is what the
position loop drives: with the derivative on the measured rate it has no D term. A configuration whose
roll/pitch bandwidth is below ``bandwidth.min_ratio`` × the horizontal position
bandwidth is rejected with both numbers (:func:`check_bandwidth_rule`).

:meth:`QuadController.step` is the one entry point for the batch runner and for a
ROS node: call it every attitude sample with the state (truth or estimate) and the
reference; it returns the four throttles. No global state.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from flightwind_ros.core.params import ConfigError, Param, ParamSchema, check_multiple
from flightwind_ros.core.paths import config_path
from flightwind_ros.quad.attitude_pid import ATTITUDE_PID_PARAMS, AttitudePID
from flightwind_ros.quad.failsafe import FAILSAFE_PARAMS, Failsafe
from flightwind_ros.quad.full_state_lqr import FULL_STATE_PARAMS, FullStateLQR
from flightwind_ros.quad.lqr_position import LQR_POSITION_PARAMS, LQRPositionController, axis_closed_loop
from flightwind_ros.quad.mixer import Mixer
from flightwind_ros.quad.sliding_mode import SLIDING_MODE_PARAMS, SlidingModeAttitude


def _check_rates(v: dict) -> None:
    ratio = v["attitude.rate_hz"] / v["position.rate_hz"]
    if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6 * ratio:
        raise ConfigError("position.rate_hz", v["position.rate_hz"],
                          f"the position period must be an integer multiple of the attitude period "
                          f"(attitude.rate_hz = {v['attitude.rate_hz']})")


CONTROLLER_SCHEMA = ParamSchema("controller", [
    Param("type", "cascade", "controller structure", choices=("cascade", "full_state_lqr")),
    Param("attitude.law", "pid", "attitude law of the cascade", choices=("pid", "sliding_mode")),
    Param("bandwidth.min_ratio", 3.0, "inner (roll/pitch) / outer (x/y) closed-loop bandwidth must be >= this",
          "", min=1.0),
    Param("bandwidth.enforce", True, "reject a configuration that breaks the bandwidth rule"),
    Param("mixer.min_thrust_fraction", 0.02, "idle thrust per rotor as a fraction of its maximum", "",
          min=0.0, max=0.5),
    Param("battery_voltage_filter_s", 0.1, "time constant of the battery-voltage measurement filter", "s",
          min=0.0),
] + LQR_POSITION_PARAMS + ATTITUDE_PID_PARAMS + SLIDING_MODE_PARAMS + FULL_STATE_PARAMS + FAILSAFE_PARAMS,
    checks=[_check_rates])


def load_controller_params(path=None, overrides: Mapping | None = None, node: str | None = None) -> dict:
    """Validated controller parameters from a ros__parameters file (default config/controllers/cascade.yaml)."""
    path = config_path("controllers", "cascade.yaml") if path is None else path
    return CONTROLLER_SCHEMA.load(path, node=node, overrides=overrides)


def check_sample_times(p: Mapping, plant_dt_s: float) -> None:
    """Controller sample times must be integer multiples of the plant step."""
    check_multiple("attitude.rate_hz", 1.0 / p["attitude.rate_hz"], "plant.dt_s", plant_dt_s, rtol=1e-6)
    check_multiple("position.rate_hz", 1.0 / p["position.rate_hz"], "plant.dt_s", plant_dt_s, rtol=1e-6)


@dataclass
class Reference:
    """Reference at one instant (world ENU, SI)."""

    position_m: Sequence[float] = (0.0, 0.0, 1.0)
    velocity_m_s: Sequence[float] = (0.0, 0.0, 0.0)
    acceleration_m_s2: Sequence[float] = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0


# ------------------------------------------------------------------------------------------------
# linear analysis
# ------------------------------------------------------------------------------------------------
def _pade(delay_s: float):
    import control

    if delay_s <= 0:
        return control.tf([1.0], [1.0])
    return control.tf(*control.pade(delay_s, 2))


GAIN_MARGIN_NOTE = (
    "gain_margin_db is python-control's margin(): of all phase crossovers (-180 deg) the one whose margin is "
    "closest to 0 dB, so it may be a *lower* gain margin (negative dB). The loops with an integrator on 1/s^2 "
    "(PID attitude, PID-like LQR position) have -270 deg of phase at low frequency: they are conditionally "
    "stable, unstable if the loop gain drops by more than gain_margin_lower_db as well as if it rises by more "
    "than gain_margin_upper_db (stability_margins(returnall=True) lists both crossovers). "
    "stability_margin is the smallest distance of the Nyquist curve from -1.")


def _margins(loop) -> dict:
    """Margins of a loop transfer function: python-control's ``margin`` figures plus both gain margins of a
    conditionally stable loop from ``stability_margins(returnall=True)`` (see :data:`GAIN_MARGIN_NOTE`).

    Crossovers above 100× the gain crossover are left out of the upper/lower margins: there the phase of the
    2nd-order Padé delay approximation wraps through -180° again at gains of -100 dB and less (an artefact of
    the approximation, not a property of the loop)."""
    import control

    gm, pm, wg, wc = control.margin(loop)
    gms, pms, sms, wpcs, wgcs, wms = control.stability_margins(loop, returnall=True)
    db = lambda g: float(20 * math.log10(g)) if np.isfinite(g) and g > 0 else None  # noqa: E731
    w_lim = 100.0 * float(wc) if np.isfinite(wc) else np.inf
    gms, wpcs = np.atleast_1d(gms), np.atleast_1d(wpcs)
    keep = np.isfinite(gms) & (gms > 0) & (wpcs <= w_lim)
    up = [(g, w) for g, w in zip(gms[keep], wpcs[keep]) if g > 1]
    lo = [(g, w) for g, w in zip(gms[keep], wpcs[keep]) if g < 1]
    gu = min(up) if up else None          # smallest gain increase that destabilises
    gl = max(lo) if lo else None          # smallest gain decrease that destabilises
    sm = float(np.min(sms)) if np.size(sms) else None
    return {"gain_margin_db": db(gm),
            "phase_margin_deg": float(pm) if np.isfinite(pm) else None,
            "crossover_rad_s": float(wc) if np.isfinite(wc) else None,
            "gain_margin_upper_db": db(gu[0]) if gu else None,
            "gain_margin_upper_rad_s": float(gu[1]) if gu else None,
            "gain_margin_lower_db": db(gl[0]) if gl else None,
            "gain_margin_lower_rad_s": float(gl[1]) if gl else None,
            "conditionally_stable": gl is not None,
            "stability_margin": sm}


def _bw(sys) -> float:
    import control

    b = control.bandwidth(sys)
    return float(b) if np.isfinite(b) else float("inf")


def attitude_law(p: Mapping, inertia, engine: str | None = None):
    """The attitude law object named by ``attitude.law``."""
    return SlidingModeAttitude(p, inertia) if p["attitude.law"] == "sliding_mode" else AttitudePID(p, inertia, engine)


def attitude_loop_transfer_functions(p: Mapping, vehicle) -> dict:
    """Linearised attitude loop transfer functions L(s) = C(s) · motor lag · 1.5-sample delay (Padé) / s²,
    broken at the angular-acceleration command, per axis {roll, pitch, yaw} (python-control ``TransferFunction``)."""
    import control

    plant = attitude_axis_plant(p, vehicle)
    law = attitude_law(p, vehicle.inertia_kg_m2)
    return {name: law.linear_controller(i) * plant for i, name in enumerate(("roll", "pitch", "yaw"))}


def attitude_axis_plant(p: Mapping, vehicle):
    """One attitude axis as the law sees it: motor lag (hover, stiff supply) · 1.5-sample delay (Padé) / s²."""
    import control

    s = control.tf("s")
    om = float(np.mean(vehicle.omega_from_thrust(vehicle.hover_rotor_thrusts_n())))
    motor = 1 / (vehicle.motor_time_constant_s(om) * s + 1)
    return motor * _pade(1.5 / p["attitude.rate_hz"]) / s ** 2


def loop_analysis(p: Mapping, vehicle) -> dict:
    """Bandwidths (rad/s), margins and closed-loop poles of the linearised loops of configuration ``p``."""
    import control

    s = control.tf("s")
    om = float(np.mean(vehicle.omega_from_thrust(vehicle.hover_rotor_thrusts_n())))
    tau_m = vehicle.motor_time_constant_s(om)
    motor = 1 / (tau_m * s + 1)
    ts_att = 1.0 / p["attitude.rate_hz"]
    ts_pos = 1.0 / p["position.rate_hz"]
    out = {"motor_time_constant_s": tau_m, "type": p["type"]}
    if p["type"] == "full_state_lqr":
        fs = FullStateLQR(p, vehicle.total_mass_kg, vehicle.gravity_m_s2, vehicle.inertia_kg_m2, ts_att)
        out["closed_loop_poles"] = np.sort_complex(fs.design["eigenvalues"]).tolist()
        out["K"] = fs.design["K"].tolist()
        return out
    inner = {}
    inner_T = []
    law = attitude_law(p, vehicle.inertia_kg_m2)
    plant = attitude_axis_plant(p, vehicle)
    for i, (name, loop) in enumerate(attitude_loop_transfer_functions(p, vehicle).items()):
        t = control.feedback(loop, 1)
        # what the position loop sees: set-point -> attitude; with the derivative on the measured rate the
        # set-point path has no D term, so it is slower than the complementary sensitivity t
        c_r = law.setpoint_controller(i) if hasattr(law, "setpoint_controller") else law.linear_controller(i)
        t_sp = control.minreal(c_r * plant / (1 + loop), verbose=False)
        inner_T.append(t_sp)
        inner[name] = {"bandwidth_rad_s": _bw(t), "setpoint_bandwidth_rad_s": _bw(t_sp), **_margins(loop),
                       "closed_loop_poles": np.sort_complex(control.poles(t)).tolist()}
    pos = LQRPositionController(p, vehicle.total_mass_kg, vehicle.gravity_m_s2,
                                4 * vehicle.max_thrust_per_rotor_n(vehicle.nominal_voltage_v))
    outer = {}
    for i, name in enumerate(("x", "y", "z")):
        ki, kp, kd = pos.gains[i]
        t_ideal = axis_closed_loop(ki, kp, kd)
        # loop broken at the acceleration command, with the real actuator: the closed attitude
        # loop (x, y) or the motor lag (z), plus 1.5 position samples of delay
        act = (inner_T[1] if i == 0 else inner_T[0] if i == 1 else motor) * _pade(1.5 * ts_pos)
        c = kd * s + kp + ki / s        # a = -(kd s + kp + ki/s) e, and e = p - p_ref with p = a/s²
        loop = c * act / s ** 2
        t_real = control.feedback(loop, 1)
        outer[name] = {"bandwidth_rad_s": _bw(t_ideal), "bandwidth_with_inner_loop_rad_s": _bw(t_real),
                       **_margins(loop),
                       "closed_loop_poles": np.sort_complex(control.poles(t_real)).tolist(),
                       "gains": {"ki": ki, "kp": kp, "kd": kd}}
    out["inner"] = inner
    out["outer"] = outer
    out["lqr_eigenvalues"] = np.sort_complex(pos.design["eigenvalues"]).tolist()
    out["K"] = pos.design["K"].tolist()
    bi = min(inner["roll"]["setpoint_bandwidth_rad_s"], inner["pitch"]["setpoint_bandwidth_rad_s"])
    bo = max(outer["x"]["bandwidth_rad_s"], outer["y"]["bandwidth_rad_s"])
    out["inner_bandwidth_rad_s"] = bi
    out["outer_bandwidth_rad_s"] = bo
    out["bandwidth_ratio"] = bi / bo
    out["z_bandwidth_rad_s"] = outer["z"]["bandwidth_rad_s"]
    out["motor_bandwidth_rad_s"] = 1.0 / tau_m
    return out


def check_bandwidth_rule(p: Mapping, vehicle, analysis: dict | None = None) -> dict:
    """Raise ConfigError unless inner bandwidth >= bandwidth.min_ratio × outer bandwidth; return the analysis."""
    a = analysis or loop_analysis(p, vehicle)
    if p["type"] != "cascade" or not p["bandwidth.enforce"]:
        return a
    ratio = p["bandwidth.min_ratio"]
    if a["inner_bandwidth_rad_s"] < ratio * a["outer_bandwidth_rad_s"]:
        raise ConfigError(
            "attitude.kp", p["attitude.kp"],
            f"bandwidth rule broken: inner (roll/pitch) loop bandwidth {a['inner_bandwidth_rad_s']:.2f} rad/s "
            f"< {ratio:g} x outer (x/y position) loop bandwidth {a['outer_bandwidth_rad_s']:.2f} rad/s "
            f"(ratio {a['bandwidth_ratio']:.2f}); raise the attitude gains or lower position.q_position")
    return a


# ------------------------------------------------------------------------------------------------
# the controller
# ------------------------------------------------------------------------------------------------
class QuadController:
    """The discrete flight controller; :meth:`step` is called every attitude sample.

    Its sample state (filtered battery voltage, collective thrust, desired attitude, torque,
    throttles, sample counter) lives in :attr:`state_array` (layout ``control_kernels.CS_*``) so
    the batch runner's compiled loop and this object share it; the public attributes are views.
    """

    def __init__(self, params: Mapping, vehicle, check_bandwidth: bool = True, engine: str | None = None):
        from flightwind_ros.quad import control_kernels as ck
        from flightwind_ros.quad.jit import check_engine

        self.p = p = dict(params)
        self.vehicle = vehicle
        self.engine = check_engine(engine)
        self.dt_s = 1.0 / p["attitude.rate_hz"]
        self.pos_dt_s = 1.0 / p["position.rate_hz"]
        self.n_pos = int(round(p["attitude.rate_hz"] / p["position.rate_hz"]))
        self.analysis = check_bandwidth_rule(p, vehicle) if check_bandwidth else None
        self.mixer = Mixer(vehicle, p["mixer.min_thrust_fraction"], engine=self.engine)
        self.type = p["type"]
        m, g = vehicle.total_mass_kg, vehicle.gravity_m_s2
        if self.type == "cascade":
            self.position = LQRPositionController(p, m, g, 4 * self.mixer.f_max)
            self.attitude = attitude_law(p, vehicle.inertia_kg_m2, self.engine)
            self.full = None
        else:
            self.position = None
            self.attitude = None
            self.full = FullStateLQR(p, m, g, vehicle.inertia_kg_m2, self.dt_s)
        tau_v = p["battery_voltage_filter_s"]
        self._v_alpha = math.exp(-self.dt_s / tau_v) if tau_v > 0 else 0.0
        self.state_array = np.zeros(ck.CS_N)
        #: True when the attitude sample can run as the compiled kernel (cascade + PID, numba engine)
        self.compiled_inner = (self.engine == "numba" and self.type == "cascade"
                               and isinstance(self.attitude, AttitudePID))
        self._kfilt = ck.controller_filter_voltage
        self._kinner = ck.controller_inner
        #: detection of failures and the hold / land / descend responses (:mod:`.failsafe`), at the position rate
        self.failsafe = Failsafe(p, int(vehicle.params["battery.cells"]), self.pos_dt_s, vehicle.weight_n)
        self.reset()

    # ----- public state (views of state_array)
    @property
    def _k(self) -> int:
        return int(self.state_array[13])

    @_k.setter
    def _k(self, value) -> None:
        self.state_array[13] = value

    @property
    def thrust_n(self) -> float:
        """Collective thrust command (N)."""
        return float(self.state_array[1])

    @thrust_n.setter
    def thrust_n(self, value) -> None:
        self.state_array[1] = value

    @property
    def qd(self) -> tuple:
        """Desired attitude (wxyz) from the position loop."""
        return tuple(self.state_array[2:6].tolist())

    @qd.setter
    def qd(self, value) -> None:
        self.state_array[2:6] = value

    @property
    def torque(self) -> tuple:
        """Body torque command (N m)."""
        return tuple(self.state_array[6:9].tolist())

    @torque.setter
    def torque(self, value) -> None:
        self.state_array[6:9] = value

    @property
    def throttle(self) -> list:
        """The four throttles of the last sample."""
        return self.state_array[9:13].tolist()

    @throttle.setter
    def throttle(self, value) -> None:
        self.state_array[9:13] = value

    @property
    def v_batt(self) -> float:
        """Filtered battery voltage (V)."""
        return float(self.state_array[0])

    @v_batt.setter
    def v_batt(self, value) -> None:
        self.state_array[0] = value

    def reset(self, v_batt_v: float | None = None) -> None:
        """Clear every integrator and the sample counter."""
        self._k = 0
        self.thrust_n = self.vehicle.weight_n
        self.qd = (1.0, 0.0, 0.0, 0.0)
        self.torque = (0.0, 0.0, 0.0)
        self.throttle = [0.0] * 4
        self.v_batt = self.vehicle.nominal_voltage_v if v_batt_v is None else v_batt_v
        self.mixer.set_voltage(self.v_batt)
        for part in (self.position, self.attitude, self.full):
            if part is not None:
                part.reset()
        self.failsafe.reset()

    def position_sample_due(self) -> bool:
        """True when the next :meth:`step` runs the position loop."""
        return self._k % self.n_pos == 0

    def step(self, t_s: float, pos, vel, q, omega, ref: Reference, v_batt_v: float) -> list:
        """One attitude sample at time ``t_s``: state (truth or estimate) + reference -> four throttles.

        ``pos, vel`` world ENU (m, m/s), ``q`` wxyz body->world, ``omega`` body rate (rad/s),
        ``v_batt_v`` the measured battery voltage (V, low-pass filtered here). At a position sample the
        failsafe (:attr:`failsafe`) may replace ``ref``; once it has landed, the throttles are 0.
        """
        fs = self.failsafe
        if fs.enabled:
            if self._k % self.n_pos == 0 and not fs.disarmed:
                ref = fs.update(t_s, pos, vel, self.throttle, self.thrust_n, self.v_batt, ref)
                if fs.attitude_only and self.position is not None:
                    self.position.integral[0] = self.position.integral[1] = 0.0
            if fs.disarmed:
                self._k += 1
                self.throttle = [0.0] * 4
                return self.throttle
        if self.compiled_inner:
            a = self._kfilt(float(v_batt_v), self._v_alpha, self.state_array)
            if self._k % self.n_pos == 0:
                self._position_sample(a, pos, vel, q, ref)
            self._kinner(float(q[0]), float(q[1]), float(q[2]), float(q[3]), float(omega[0]), float(omega[1]),
                         float(omega[2]), self.state_array, self.attitude.params_array, self.attitude.state_array,
                         self.mixer.params_array, self.mixer.state_array)
            return self.throttle
        self.v_batt = a = self._v_alpha * self.v_batt + (1.0 - self._v_alpha) * v_batt_v
        if self.type == "cascade":
            if self._k % self.n_pos == 0:
                self._position_sample(a, pos, vel, q, ref)
            self.torque = self.attitude.step(q, omega, self.qd)
            thrust = self.thrust_n
        else:
            if self._k % self.n_pos == 0:
                self.mixer.set_voltage(a)
            thrust, self.torque = self.full.step(pos, vel, q, omega, ref.position_m, ref.velocity_m_s,
                                                 ref.acceleration_m_s2, ref.yaw_rad, 4 * self.mixer.f_max)
            self.thrust_n = thrust
        self._k += 1
        tx, ty, tz = self.torque
        self.throttle = self.mixer.mix(thrust, tx, ty, tz)
        return self.throttle

    def _position_sample(self, v_filtered: float, pos, vel, q, ref: Reference) -> None:
        self.mixer.set_voltage(v_filtered)
        self.position.set_max_thrust(4 * self.mixer.f_max)
        self.thrust_n, self.qd = self.position.step(pos, vel, q, ref.position_m, ref.velocity_m_s,
                                                    ref.acceleration_m_s2, ref.yaw_rad)
