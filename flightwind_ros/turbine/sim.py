"""Closed-loop turbine batch runner (no ROS): wind → rotor aero → drivetrain/tower/pitch ↔ controller ↔ generator.

One fixed step ``dt_s`` (the controller sample time, 10 ms by default) per loop, inputs held
over the step (the same sampled-data picture as a real controller):

1. hub wind V(t); the rotor sees V − ẋ_tower (aerodynamic damping, switchable);
2. aerodynamic torque and thrust from the rotor model at (V_rel, Ω_rotor, mean pitch): the
   aero engineer's quasi-steady ``AeroTable`` (BEM CP/CT/CQ table) or the unsteady model; with a
   full-field wind (``kaimal_field``) every blade station samples the turbulence box instead
   (:class:`~flightwind_ros.turbine.field_aero.FieldRotorAero`, V(t) stays the hub-point signal);
3. the controller samples the generator speed and blade pitch → torque and pitch commands;
4. the generator: ideal (air-gap torque = command, P_elec = η_gen T ω) or the electrical
   engineer's averaged ``GridInterface`` (DFIG + converter + grid, its own sub-steps);
5. drivetrain, tower and pitch actuators advance ``dt_s`` (RK4 each).

:func:`steady_operating_point` solves the algebraic equilibrium of the same model (torque
balance in regions 1–2½, rated power at the pitch set point in region 3); runs start there
(optionally perturbed) and the power-curve sweep checks that the closed loop settles there.
"""
from __future__ import annotations

import csv
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flightwind_ros.analysis import turbine_metrics as tm
from flightwind_ros.core.errors import SimulationError
from flightwind_ros.turbine.controller import TurbineController, controller_from_params
from flightwind_ros.turbine.drivetrain import TwoMassDrivetrain
from flightwind_ros.turbine.pitch_actuator import PitchActuator
from flightwind_ros.turbine.tower import TowerForeAft

log = logging.getLogger("flightwind.turbine")

CHANNELS = ("t_s", "wind_m_s", "rotor_speed_rad_s", "gen_speed_rad_s", "pitch_rad", "pitch_command_rad",
            "gen_torque_nm", "torque_command_nm", "aero_torque_nm", "shaft_torque_nm", "thrust_n",
            "power_aero_w", "power_elec_w", "tower_top_m", "tower_base_moment_nm", "region",
            "shaft_torque_min_nm", "shaft_torque_max_nm", "gen_torque_min_nm", "gen_torque_max_nm",
            "power_elec_min_w", "power_elec_max_w")
#: each ``*_min_*``/``*_max_*`` channel holds the extreme over the model's steps since the previous record
#: (the electrical ones over every converter control sample): peaks that do not depend on record_every
GRID_CHANNELS = ("v_grid_pu", "v_rms_pu", "p_grid_w", "q_grid_var", "i_rotor_pu", "i_q_pu", "v_dc_v",
                 "crowbar_on", "chopper_on", "lvrt_active", "tripped", "v_source_pu", "i_converter_pu",
                 "e_crowbar_j")
#: recorded with a full-field wind: area-weighted wind over the blade stations, blade-1 flapwise root moment
FIELD_CHANNELS = ("rotor_wind_m_s", "root_flap_moment_nm")
#: recorded with faults or the supervisor: its state code (supervisor.STATE_CODES), what the controller reads
#: as generator speed, the HSS brake torque, the generator breaker (1 closed) and each blade's pitch
FAULT_CHANNELS = ("supervisor_state", "gen_speed_measured_rad_s", "brake_torque_nm", "breaker_closed",
                  "pitch_blade_1_rad", "pitch_blade_2_rad", "pitch_blade_3_rad")


@dataclass
class OperatingPoint:
    """Algebraic steady state of the closed loop at one wind speed (LSS rotor speed, collective pitch)."""

    wind_m_s: float
    omega_rotor_rad_s: float
    pitch_rad: float
    gen_torque_nm: float
    aero_torque_nm: float
    thrust_n: float
    region: float


def steady_operating_point(aero, params, wind_m_s: float) -> OperatingPoint:
    """Equilibrium of aero torque and the generator-torque law (or rated power at the pitch set point).

    ``aero.torque_thrust(V, Ω, θ)`` is the rotor model. Friction (Coulomb) and gearbox efficiency
    are included, so this is the state the time simulation must settle on.
    """
    from scipy.optimize import brentq

    from flightwind_ros.turbine.torque_control import GeneratorTorqueController

    n = params["drivetrain.gearbox_ratio"]
    eta = params["drivetrain.gearbox_efficiency"]
    t_c = params["drivetrain.coulomb_torque_nm"]
    tq = params.section("controller.torque")
    tq["mode"] = "k_omega2"  # the equilibrium of the k·ω² law (an MPPT run starts there too)
    law = GeneratorTorqueController(dt_s=params["controller.dt_s"], gearbox_ratio=n, **tq)
    w_ref = params["controller.pitch.ref_gen_speed_rad_s"] / n
    p_rated = params["controller.torque.rated_power_mech_w"]
    v = float(wind_m_s)

    def balance(w):
        q, _ = aero.torque_thrust(v, w, 0.0)
        return q - t_c - n * law.steady_torque(n * w, 0.0) / eta

    if balance(w_ref) > 0.0:
        # region 3: rated speed, pitch such that the shaft power is rated
        def g(th):
            q, _ = aero.torque_thrust(v, w_ref, th)
            return (q - t_c) * eta * w_ref - p_rated

        hi = math.radians(min(params["controller.pitch.max_deg"], 35.0))
        if g(hi) > 0:
            raise SimulationError(f"steady state at {v} m/s: even {math.degrees(hi):.0f}° pitch gives more than "
                                  "rated power")
        th = brentq(g, 0.0, hi, xtol=1e-7)
        q, thrust = aero.torque_thrust(v, w_ref, th)
        return OperatingPoint(v, w_ref, th, p_rated / (n * w_ref), q, thrust, 3.0)
    w_lo = 0.5 * params["controller.torque.cut_in_gen_speed_rad_s"] / n
    if balance(w_lo) <= 0.0:
        q, thrust = aero.torque_thrust(v, w_lo, 0.0)
        return OperatingPoint(v, w_lo, 0.0, 0.0, q, thrust, 1.0)
    w = brentq(balance, w_lo, w_ref, xtol=1e-9)
    tq = law.steady_torque(n * w, 0.0)
    q, thrust = aero.torque_thrust(v, w, 0.0)
    return OperatingPoint(v, w, 0.0, tq, q, thrust, law.region)


@dataclass
class RatedPoint:
    """Where the model first reaches rated power in steady wind (see :func:`rated_wind_speed`)."""

    wind_m_s: float
    omega_rotor_rad_s: float
    power_aero_w: float
    power_elec_w: float
    cp: float
    tsr: float


def rated_wind_speed(aero, params, rotor_radius_m: float, air_density: float = 1.225,
                     bracket_m_s: tuple = (5.0, 25.0)) -> RatedPoint:
    """The model's own rated wind speed: the lowest steady wind at which rated power is reached.

    It is the root (``scipy.optimize.brentq``) of the criterion :func:`steady_operating_point` uses
    to enter region 3: at the pitch set-point speed and fine pitch (0) the shaft power after
    friction equals ``controller.torque.rated_power_mech_w`` (5 MW electrical / 0.944). Below it
    the equilibrium is in region 2½ with less than rated power; above it rated power is held by
    pitching. Depends only on the rotor's CP at TSR = Ω_rated R / V, so shear/tilt move it.
    """
    from scipy.optimize import brentq

    n = params["drivetrain.gearbox_ratio"]
    eta = params["drivetrain.gearbox_efficiency"]
    t_c = params["drivetrain.coulomb_torque_nm"]
    w_ref = params["controller.pitch.ref_gen_speed_rad_s"] / n
    p_rated = params["controller.torque.rated_power_mech_w"]

    def g(v):
        q, _ = aero.torque_thrust(v, w_ref, 0.0)
        return (q - t_c) * eta * w_ref - p_rated

    lo, hi = bracket_m_s
    if not (g(lo) < 0.0 < g(hi)):
        raise SimulationError(f"rated wind speed: rated power is not reached at fine pitch between {lo} and {hi} m/s "
                              f"(shaft power margin {g(lo):.3g} / {g(hi):.3g} W)")
    v = brentq(g, lo, hi, xtol=1e-9)
    q, _ = aero.torque_thrust(v, w_ref, 0.0)
    p_aero = q * w_ref
    area = math.pi * rotor_radius_m ** 2
    return RatedPoint(v, w_ref, p_aero, params["drivetrain.generator_efficiency"] * p_rated,
                      p_aero / (0.5 * air_density * area * v ** 3), w_ref * rotor_radius_m / v)


class IdealGenerator:
    """Torque-following generator: air-gap torque = command; P_elec = η_gen · T · ω_gen."""

    def __init__(self, efficiency: float):
        self.eta = efficiency

    def reset(self, omega_gen_rad_s: float, torque_ref_nm: float) -> None:
        pass

    def step(self, dt_s: float, omega_gen_rad_s: float, torque_ref_nm: float, t_s: float):
        return torque_ref_nm, self.eta * torque_ref_nm * omega_gen_rad_s, None


class GridGenerator:
    """Adapter over the electrical engineer's ``GridInterface`` (DFIG + converter + grid, averaged).

    Its ``step`` returns a dict; ``torque_em_nm`` (HSS, generating positive) drives the drivetrain
    and ``p_grid_w`` is the electrical power delivered to the grid.
    """

    def __init__(self, grid):
        self.grid = grid
        self.last = None

    def reset(self, omega_gen_rad_s: float, torque_ref_nm: float) -> None:
        self.last = self.grid.reset(omega_gen_rad_s, torque_ref_nm)

    def step(self, dt_s: float, omega_gen_rad_s: float, torque_ref_nm: float, t_s: float):
        out = self.grid.step(dt_s, omega_gen_rad_s, torque_ref_nm, t_s)
        self.last = out
        return out["torque_em_nm"], out["p_grid_w"], out


class TurbineSimulation:
    """The closed loop; build with :meth:`from_params`, then :meth:`initialise` and :meth:`run`."""

    def __init__(self, params, aero, wind, generator=None, dt_s: float | None = None, controller=None,
                 unsteady=None, record_every: int = 1, rotor_radius_m: float = 63.0, air_density: float = 1.225,
                 field_aero=None):
        self.params = params
        self.aero = aero
        self.unsteady = unsteady
        # FieldRotorAero: blade stations sample a turbulence box (replaces ``aero``; ``wind`` stays the hub signal)
        self.field_aero = field_aero
        self.wind = wind
        self.dt_s = float(dt_s or params["controller.dt_s"])
        if abs(self.dt_s - params["controller.dt_s"]) > 1e-12:
            raise SimulationError(f"sim dt {self.dt_s} s must equal the controller sample time "
                                  f"{params['controller.dt_s']} s")
        self.drivetrain = TwoMassDrivetrain.from_params(params)
        self.tower = TowerForeAft.from_params(params)
        self.actuator = PitchActuator.from_params(params)
        self.controller = controller or controller_from_params(params, aero)
        self.generator = generator or IdealGenerator(params["drivetrain.generator_efficiency"])
        grid = getattr(self.generator, "grid", None)
        if grid is not None and hasattr(grid, "check_step"):
            # the electrical model advances whole converter control periods (ConfigError otherwise)
            src = getattr(params, "source", None)
            grid.check_step(self.dt_s, "controller.dt_s", str(src) if src else None)
        self.record_every = max(1, int(record_every))
        self.rotor_radius_m = rotor_radius_m
        self.air_density = air_density
        self.t_s = 0.0
        self.wall_s = 0.0
        self.dip_start_s = None
        self.dip_end_s = None          # end of the reactive-current requirement (voltage back above 0.9 pu)
        self.faults = None             # FaultSchedule (configure_faults)
        self.timeline = None
        self.supervisor = None
        self._plant_faults = None
        self._sensor_faults = None

    def configure_faults(self, schedule, supervisor_values: dict | None = None) -> None:
        """Apply ``schedule`` (a turbine :class:`~flightwind_ros.core.faults.FaultSchedule`) in the loop and
        run the :class:`~flightwind_ros.turbine.supervisor.Supervisor` (``supervisor_values``: its section;
        None = no supervisor). Electrical kinds go to the grid model's ``set_faults`` when it has one."""
        from flightwind_ros.core.faults import FaultTimeline
        from flightwind_ros.turbine.mechanical_faults import PlantFaults, SensorFaults
        from flightwind_ros.turbine.supervisor import Supervisor

        self.faults = schedule
        self.timeline = FaultTimeline("turbine")
        self._plant_faults = PlantFaults(schedule, self.timeline, self.actuator)
        self._sensor_faults = SensorFaults(schedule, self.timeline)
        self.supervisor = (Supervisor.from_params(supervisor_values, self.params, self.timeline)
                           if supervisor_values is not None else None)
        grid = getattr(self.generator, "grid", None)
        if grid is not None and hasattr(grid, "set_faults"):
            grid.set_faults(schedule, self.timeline)

    def initialise(self, op: OperatingPoint | None = None, speed_factor: float = 1.0,
                   pitch_offset_rad: float = 0.0) -> OperatingPoint:
        """Start at the steady state of the wind's mean speed (or ``op``), optionally perturbed."""
        if op is None:
            op = steady_operating_point(self.aero, self.params, self.wind.mean_speed())
        n = self.params["drivetrain.gearbox_ratio"]
        w = op.omega_rotor_rad_s * speed_factor
        th = max(op.pitch_rad + pitch_offset_rad, 0.0)
        self.drivetrain.reset(w, op.gen_torque_nm * n / self.params["drivetrain.gearbox_efficiency"])
        self.tower.reset(op.thrust_n)
        self.actuator.reset(th)
        self.controller.reset(n * w, op.gen_torque_nm, th, op.wind_m_s)
        self.generator.reset(n * w, op.gen_torque_nm)
        if self.supervisor is not None:
            self.supervisor.reset(self.actuator.theta, op.gen_torque_nm)
        if self.unsteady is not None and hasattr(self.unsteady, "reset"):
            self.unsteady.reset(op.wind_m_s, w, th)
        self.t_s = 0.0
        return op

    def close_controller(self) -> None:
        """Release the controller's resources (ROSCO: its last call and private library copy); idempotent."""
        close = getattr(self.controller, "close", None)
        if close is not None:
            close()

    def run(self, duration_s: float, progress=None) -> dict:
        """Simulate ``duration_s`` from the current state; returns the recorded channels as arrays."""
        dt = self.dt_s
        nsteps = int(round(duration_s / dt))
        nrec = nsteps // self.record_every + 1
        rec = {k: np.empty(nrec) for k in CHANNELS}
        grid_rec = {}
        dtrain, tower, act, ctrl, gen = self.drivetrain, self.tower, self.actuator, self.controller, self.generator
        wind_speed = self.wind.speed
        aero_tt = self.aero.torque_thrust
        unsteady = self.unsteady
        field = self.field_aero
        field_rec = {k: np.empty(nrec) for k in FIELD_CHANNELS} if field is not None else {}
        st = dtrain.state
        t0 = self.t_s
        plant_f, sensor_f, sup = self._plant_faults, self._sensor_faults, self.supervisor
        with_faults = plant_f is not None
        fault_rec = {k: np.empty(nrec) for k in FAULT_CHANNELS} if with_faults else {}
        load, w_meas, tripped, lvrt = 1.0, 0.0, False, False
        ir = 0
        wall0 = time.perf_counter()
        next_report = wall0 + 5.0
        inf = math.inf
        ext = [inf, -inf, inf, -inf, inf, -inf]     # shaft torque, generator torque, electrical power: lo, hi
        # a Bladed-interface controller (ROSCO) measures more of the plant: previous generator output, tower motion
        observe = getattr(ctrl, "observe", None) if getattr(ctrl, "wants_plant_sample", False) else None
        if observe is not None:
            from flightwind_ros.turbine.rosco import PlantSample

            t_gen, p_elec = ctrl.output.torque_command_nm, 0.0
            v_tower_prev = tower.v_m_s
        for k in range(nsteps + 1):
            t = t0 + k * dt
            v = wind_speed(t)
            v_rel = tower.relative_wind(v)
            w_r = st.omega_rotor_rad_s
            pitch = act.mean_pitch_rad
            if field is not None:
                q_aero, thrust = field.loads(t, w_r, pitch, st.azimuth_rad, v - v_rel)
            elif unsteady is not None:
                q_aero, thrust = unsteady.step(dt, v_rel, w_r, pitch)
            else:
                q_aero, thrust = aero_tt(v_rel, w_r, pitch)
            w_g = st.omega_gen_rad_s
            if with_faults:     # the faults this step sees, then what the controller measures (mechanical_faults)
                load = plant_f.apply(t)
                sensor_f.record(t)
                w_meas = sensor_f.gen_speed(t, w_g)
            else:
                w_meas = w_g
            if observe is not None:
                observe(PlantSample(t, tuple(act.theta), w_meas, w_r, t_gen, p_elec, v,
                                    (tower.v_m_s - v_tower_prev) / dt, st.azimuth_rad))
                v_tower_prev = tower.v_m_s
            if sup is not None:
                sup.step(t, w_meas, w_r, act.theta, tripped or sensor_f.converter_trip_signal(t), lvrt,
                         sensor_f.emergency_stop(t))
                out = sup.output(t, ctrl.step(w_meas, pitch, v) if sup.producing else None)
            else:
                out = ctrl.step(w_meas, pitch, v)
            t_gen, p_elec, gout = gen.step(dt, w_g, out.torque_command_nm, t)
            overridden = False
            if with_faults:
                if sup is not None and not sup.breaker_closed:
                    t_gen = p_elec = 0.0        # generator breaker open: no air-gap torque reaches the shaft
                    overridden = True
                elif load != 1.0:
                    t_gen, p_elec = t_gen * load, p_elec * load
                    overridden = True
                if gout is not None:            # the converter's flags, seen by the supervisor next sample
                    tripped, lvrt = bool(gout.get("tripped", False)), bool(gout.get("lvrt_active", False))
                dtrain.brake_torque_nm = sup.brake_torque_nm if sup is not None else 0.0
            ts_now = dtrain.shaft_torque_nm
            g_lo, g_hi, p_lo, p_hi = ((gout["torque_em_min_nm"], gout["torque_em_max_nm"], gout["p_grid_min_w"],
                                       gout["p_grid_max_w"]) if gout is not None and "p_grid_max_w" in gout
                                      and not overridden else (t_gen, t_gen, p_elec, p_elec))
            ext = [min(ext[0], ts_now), max(ext[1], ts_now), min(ext[2], g_lo), max(ext[3], g_hi),
                   min(ext[4], p_lo), max(ext[5], p_hi)]
            if k % self.record_every == 0:
                rec["t_s"][ir] = t
                rec["wind_m_s"][ir] = v
                rec["rotor_speed_rad_s"][ir] = w_r
                rec["gen_speed_rad_s"][ir] = w_g
                rec["pitch_rad"][ir] = pitch
                rec["pitch_command_rad"][ir] = out.pitch_command_rad
                rec["gen_torque_nm"][ir] = t_gen
                rec["torque_command_nm"][ir] = out.torque_command_nm
                rec["aero_torque_nm"][ir] = q_aero
                rec["shaft_torque_nm"][ir] = dtrain.shaft_torque_nm
                rec["thrust_n"][ir] = thrust
                rec["power_aero_w"][ir] = q_aero * w_r
                rec["power_elec_w"][ir] = p_elec
                rec["tower_top_m"][ir] = tower.x_m
                rec["tower_base_moment_nm"][ir] = tower.base_moment_nm()
                rec["region"][ir] = out.region
                (rec["shaft_torque_min_nm"][ir], rec["shaft_torque_max_nm"][ir], rec["gen_torque_min_nm"][ir],
                 rec["gen_torque_max_nm"][ir], rec["power_elec_min_w"][ir], rec["power_elec_max_w"][ir]) = ext
                ext = [inf, -inf, inf, -inf, inf, -inf]
                if with_faults:
                    fault_rec["supervisor_state"][ir] = sup.code if sup is not None else 0.0
                    fault_rec["gen_speed_measured_rad_s"][ir] = w_meas
                    fault_rec["brake_torque_nm"][ir] = dtrain.brake_torque_nm
                    fault_rec["breaker_closed"][ir] = 1.0 if sup is None or sup.breaker_closed else 0.0
                    for b in range(3):
                        fault_rec[f"pitch_blade_{b + 1}_rad"][ir] = act.theta[b] if b < act.n_blades else math.nan
                if field is not None:
                    field_rec["rotor_wind_m_s"][ir] = field.rotor_wind_m_s
                    field_rec["root_flap_moment_nm"][ir] = field.root_flap_nm[0]
                if gout is not None:
                    for name in GRID_CHANNELS:
                        val = gout.get(name)
                        if val is not None:
                            grid_rec.setdefault(name, np.full(nrec, np.nan))[ir] = float(val)
                ir += 1
            if k == nsteps:
                break
            dtrain.step(dt, q_aero, t_gen, t)
            tower.step(dt, thrust, t)
            act.step(dt, out.actuator_command())
            if progress is not None and (k & 1023) == 0 and time.perf_counter() > next_report:
                next_report = time.perf_counter() + 5.0
                progress(t - t0, duration_s)
        self.wall_s = time.perf_counter() - wall0
        self.t_s = t0 + nsteps * dt
        rec = {k: v[:ir] for k, v in rec.items()}
        rec.update({k: v[:ir] for k, v in grid_rec.items()})
        rec.update({k: v[:ir] for k, v in field_rec.items()})
        rec.update({k: v[:ir] for k, v in fault_rec.items()})
        return rec

    def metrics(self, series: dict, simulated_s: float) -> dict:
        """Run metrics (:func:`~flightwind_ros.analysis.turbine_metrics.turbine_run_metrics`) plus RTF."""
        dt_rec = self.dt_s * self.record_every
        m = tm.turbine_run_metrics(series, self.rotor_radius_m, self.air_density, dt_rec)
        p = self.params
        m["drivetrain_loads"] = tm.drivetrain_load_metrics(
            series["shaft_torque_min_nm"], series["shaft_torque_max_nm"], series["gen_torque_min_nm"],
            series["gen_torque_max_nm"], tm.rated_generator_torque_nm(p["controller.torque.rated_power_mech_w"],
                                                                      p["controller.pitch.ref_gen_speed_rad_s"]),
            p["drivetrain.gearbox_ratio"], p["drivetrain.gearbox_efficiency"])
        m["real_time_factor"] = tm.real_time_factor(simulated_s, self.wall_s)
        m["wall_s"] = self.wall_s
        if "root_flap_moment_nm" in series:    # full-field wind: rotor-average wind, blade loads (Wöhler m = 10)
            flap = series["root_flap_moment_nm"]
            dur = max(float(series["t_s"][-1] - series["t_s"][0]), 1.0)
            m["field_loads"] = {"rotor_wind_std_m_s": float(np.std(series["rotor_wind_m_s"])),
                                "hub_wind_std_m_s": float(np.std(series["wind_m_s"])),
                                "root_flap_moment_max_nm": float(np.max(np.abs(flap))),
                                "root_flap_del_nm": tm.damage_equivalent_load(flap, 10.0, dur),
                                "root_flap_del_m": 10.0}
        if self.faults is not None:
            m["faults"] = self._fault_metrics(series)
        grid = getattr(self.generator, "grid", None)
        if grid is not None and "v_rms_pu" in series:
            m["electrical"] = self._electrical_metrics(series, grid)
            if self.dip_start_s is not None:
                m["lvrt"] = self._lvrt_verdict(series, grid, m)
        return m


    def _fault_metrics(self, series: dict) -> dict:
        """The ``faults`` section: schedule, timeline and protection table (the supervisor's rows,
        :func:`~flightwind_ros.turbine.supervisor.protection_rows`, plus the grid model's when it keeps any)."""
        from flightwind_ros.core.faults import faults_section
        from flightwind_ros.turbine.supervisor import protection_rows

        rows = []
        if self.supervisor is not None:
            rows += protection_rows(self.faults, self.timeline, self.supervisor, series["t_s"],
                                    series["gen_speed_rad_s"])
        grid = getattr(self.generator, "grid", None)
        rows += list(getattr(grid, "protection_rows", lambda: [])()) if grid is not None else []
        sec = faults_section(self.faults, self.timeline, rows)
        if self.supervisor is not None:
            sup = self.supervisor
            sec["supervisor"] = {"final_state": sup.state, "reason": sup.reason, "t_stop_s": sup.t_stop,
                                 "t_parked_s": sup.t_parked, "settings": sup.values}
            if sup.t_stop is not None and sup.t_parked is None:
                left = float(series["t_s"][-1]) - sup.t_stop
                if left < sup.values["stop_time_limit_s"]:
                    sec["supervisor"]["landing"] = (f"not judged: the run ended {left:.2f} s after the stop decision, "
                                                    f"before stop_time_limit_s ({sup.values['stop_time_limit_s']:g} s)")
        return sec

    @staticmethod
    def _electrical_metrics(series: dict, grid) -> dict:
        """Peaks of the electrical run; converter/winding peaks are the grid interface's 4 kHz values."""
        return {"v_grid_min_pu": float(np.min(series["v_grid_pu"])),
                "i_rotor_max_pu": float(np.max(series["i_rotor_pu"])),          # winding, recorded samples
                "i_rotor_winding_peak_pu": grid.peak_rotor_current_pu,           # winding, every control sample
                "i_converter_peak_pu": grid.peak_converter_current_pu,           # RSC while conducting
                "rotor_current_limit_pu": grid.ir_lim,
                "converter_trip_current_pu": grid.ir_trip,
                "crowbar_energy_j": grid.e_crowbar_j,
                "crowbar_energy_rating_j": grid.crowbar_energy_rating_j,
                "crowbar_firings": grid.lvrt.crowbar_firings,
                "v_dc_max_v": float(np.max(series["v_dc_v"])),
                "tripped": bool(np.any(series["tripped"] > 0.5)),
                "trip_reason": grid.trip_reason,
                "crowbar_fired": bool(np.any(series["crowbar_on"] > 0.5)) or grid.lvrt.crowbar_firings > 0,
                # at every converter control sample, not the recorded 10 ms samples (50 Hz ripple)
                "p_grid_max_w": float(np.max(series["power_elec_max_w"])),
                "p_grid_min_w": float(np.min(series["power_elec_min_w"]))}

    def _lvrt_verdict(self, series: dict, grid, m: dict) -> dict:
        """Ride-through judgement of a programmed dip (:func:`~flightwind_ros.turbine.lvrt.judge_ride_through`).

        Curve: the imposed grid-side voltage (``v_source_pu``) against the trip flag over the whole run.
        Reactive current: the grid interface's per-sample event log (4 kHz, one-cycle means) when
        present, else the recorded series; law on the terminal voltage, from the dip start to the
        fault clearance. The recorded electrical outputs of step k are the state at the *end* of
        that step, hence the time shift by one step.
        """
        from flightwind_ros.turbine.lvrt import judge_ride_through

        e = m["electrical"]
        t_el = series["t_s"] + self.dt_s
        v_curve = series["v_source_pu"] if "v_source_pu" in series else series["v_rms_pu"]
        verdict = judge_ride_through(t_el, v_curve, series["tripped"] > 0.5, series["i_q_pu"], self.dip_start_s,
                                     grid.lvrt_settings, v_law_pu=series["v_grid_pu"], dip_end_s=self.dip_end_s)
        log = np.asarray(grid.event_log, float)
        source = "recorded series (one controller step)"
        if log.ndim == 2 and log.shape[0] > 10 and log[0, 0] <= self.dip_start_s:
            tl, vs, vt, iq = log[:, 0], log[:, 1], log[:, 2], log[:, 3]
            hr = judge_ride_through(tl, vs, np.zeros(tl.size, bool), iq, self.dip_start_s, grid.lvrt_settings,
                                    v_law_pu=vt, dip_end_s=self.dip_end_s)
            for k in ("rise_time_s", "response_time_s", "response_ok"):
                verdict[k] = hr[k]
            source = "grid-interface event log (every control sample)"
        verdict["reactive_response_from"] = source
        verdict["converter_current_within_limit"] = bool(e["i_converter_peak_pu"] < grid.ir_trip)
        verdict["crowbar_energy_within_rating"] = bool(e["crowbar_energy_j"] <= grid.crowbar_energy_rating_j)
        verdict["rotor_current_within_limit"] = bool(verdict["converter_current_within_limit"]
                                                     and verdict["crowbar_energy_within_rating"])
        verdict["ride_through"] = bool(verdict["curve_compliant"] and not e["tripped"])
        return verdict


def write_series(path_stem, series: dict, fmt: str = "npz") -> Path:
    """Write one recorded series as ``<stem>.npz`` (numpy arrays by channel) or ``<stem>.csv``."""
    stem = Path(path_stem)
    if fmt == "csv":
        p = stem.with_name(stem.name + ".csv")
        keys = list(series)
        with open(p, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(keys)
            for row in zip(*(series[k] for k in keys)):
                w.writerow([f"{x:.9g}" for x in row])
    else:
        p = stem.with_name(stem.name + ".npz")
        np.savez_compressed(p, **series)
    return p


def write_outputs(out_dir, series: dict, metrics: dict, fmt: str = "npz") -> dict:
    """Write ``timeseries.npz`` (or ``.csv``) and ``metrics.json`` to ``out_dir``; returns the paths."""
    from flightwind_ros.core.jsonio import to_json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"metrics": str(out / "metrics.json")}
    if series:
        paths["timeseries"] = str(write_series(out / "timeseries", series, fmt))
    (out / "metrics.json").write_text(to_json(metrics, indent=2) + "\n", encoding="utf-8")
    return paths


def power_curve_series_name(wind_m_s: float) -> str:
    """File stem of one power-curve operating point's series, e.g. ``timeseries_v11.40`` (m/s)."""
    return f"timeseries_v{wind_m_s:05.2f}"


MAX_RECORDED_SAMPLES = 5_000_000   # ~16-30 channels x 8 B: 0.6-1.2 GB of arrays; use record_every beyond


def check_output_dir(out_dir) -> Path:
    """Create ``out_dir`` and make sure a file can be written there; ConfigError (``--out``) otherwise."""
    from flightwind_ros.core.params import ConfigError

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / ".flightwind_write_test"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as err:
        raise ConfigError("--out", str(out_dir), f"output folder cannot be written: {err.strerror or err}") from None
    return out


def check_duration(duration_s, dt_s: float, record_every: int = 1, key: str = "duration_s") -> float:
    """A run length must be finite, > 0, at least one step and fit in memory; ConfigError otherwise."""
    from flightwind_ros.core.params import ConfigError

    try:
        d = float(duration_s)
    except (TypeError, ValueError):
        raise ConfigError(key, duration_s, "simulated time must be a number of seconds") from None
    if not math.isfinite(d) or d <= 0.0:
        raise ConfigError(key, duration_s, "simulated time must be a finite number of seconds > 0")
    if d < dt_s:
        raise ConfigError(key, duration_s, f"simulated time must be at least one controller step ({dt_s} s)")
    n = int(round(d / dt_s)) // max(1, record_every) + 1
    if n > MAX_RECORDED_SAMPLES:
        raise ConfigError(key, duration_s, f"would record {n} samples (at most {MAX_RECORDED_SAMPLES}); raise "
                          "scenario.record_every or shorten the run")
    return d


def power_curve(params, aero, winds_m_s, settle_s: float = 150.0, average_s: float = 20.0,
                speed_factor: float = 0.95, pitch_offset_deg: float = -2.0, progress=None,
                rotor_radius_m: float = 63.0, air_density: float = 1.225, generator_factory=None,
                series_sink=None) -> tuple[list, dict]:
    """Closed-loop steady points: start each wind speed off its equilibrium, settle, average.

    Every run starts at ``speed_factor`` x the equilibrium rotor speed and the equilibrium pitch
    + ``pitch_offset_deg`` (clipped at 0), so the closed loop must find the operating point
    itself. Returns (rows, per-wind algebraic equilibria). ``series_sink(wind_m_s, series, row)``,
    when given, receives each operating point's recorded time series (the runner writes them).
    """
    from flightwind_ros.wind.deterministic import SteadyWind

    rows, equilibria = [], {}
    for i, v in enumerate(winds_m_s):
        v = float(v)
        gen = generator_factory() if generator_factory else None
        sim = TurbineSimulation(params, aero, SteadyWind(v), generator=gen, rotor_radius_m=rotor_radius_m,
                                air_density=air_density)
        op = sim.initialise(speed_factor=speed_factor, pitch_offset_rad=math.radians(pitch_offset_deg))
        try:
            s = sim.run(settle_s + average_s)
        finally:
            sim.close_controller()
        t = s["t_s"]
        sel = t >= t[-1] - average_s
        w = s["rotor_speed_rad_s"][sel]
        row = {"wind_m_s": v,
               "rotor_rpm": float(np.mean(w)) * 30.0 / math.pi,
               "pitch_deg": math.degrees(float(np.mean(s["pitch_rad"][sel]))),
               "power_elec_w": float(np.mean(s["power_elec_w"][sel])),
               "power_aero_w": float(np.mean(s["power_aero_w"][sel])),
               "thrust_n": float(np.mean(s["thrust_n"][sel])),
               "gen_torque_nm": float(np.mean(s["gen_torque_nm"][sel])),
               "cp": float(np.mean(s["power_aero_w"][sel])) / (0.5 * air_density * math.pi * rotor_radius_m ** 2 * v ** 3),
               "rotor_rpm_std": float(np.std(w)) * 30.0 / math.pi,
               "real_time_factor": tm.real_time_factor(settle_s + average_s, sim.wall_s),
               "wall_s": sim.wall_s}
        rows.append(row)
        if series_sink is not None:
            series_sink(v, s, row)
        equilibria[v] = {"rotor_rpm": op.omega_rotor_rad_s * 30 / math.pi, "pitch_deg": math.degrees(op.pitch_rad),
                         "region": op.region}
        if progress:
            progress(i + 1, len(winds_m_s), row)
    return rows, equilibria


# --------------------------------------------------------------------------- scenario level
_ROTOR_CACHE: dict = {}
RTF_NOTE = ("real_time_factor = simulated s / wall s of the time-stepping loop only; real_time_factor_wall "
            "also counts the run's set-up (setup_s: parameter files, BEM rotor + aero-table build and numba "
            "kernel load unless cached in this process, controller design, generator/grid construction, wind "
            "synthesis); neither counts interpreter start-up and package imports")


def load_rotor(params):
    """(BEM rotor, its cached AeroTable) for the turbine's ``rotor_file`` (cached per process)."""
    from flightwind_ros.turbine.bem import BladeElementMomentum

    path = params.linked_file("rotor_file")
    key = str(path)
    if key not in _ROTOR_CACHE:
        rotor = BladeElementMomentum.from_config(path if path.exists() else None)
        _ROTOR_CACHE[key] = (rotor, rotor.aero_table())
    return _ROTOR_CACHE[key]


def aero_power_function(table):
    """P(V, Ω, θ) = Q·Ω from an aero table (for gain design and MPPT tables)."""
    def p(v, w, th):
        return table.torque_thrust(v, w, th)[0] * w
    return p


def build_controller(params, table, rotor_radius_m: float):
    """Controller with the gains and torque table the parameter file asks for; returns (controller, info)."""
    from flightwind_ros.turbine.pitch_control import design_pitch_gains
    from flightwind_ros.turbine.torque_control import optimal_speed_table

    info = {}
    if params["controller.type"] == "rosco":     # NREL ROSCO's DISCON: its own gains and tables (turbine/rosco.py)
        ctrl = controller_from_params(params, table)
        info["controller"] = {"type": "rosco", "discon_file": str(ctrl.source_discon),
                              "library": str(ctrl.source_library),
                              "perf_file": params["controller.rosco.perf_file"] or "the one DISCON.IN names"}
        return ctrl, info
    gains = design_pitch_gains(params, aero_power_function(table))
    info["pitch_gains"] = {"design": gains.design, "kp_s": gains.kp_s, "ki": gains.ki, "kk_deg": gains.kk_deg}
    mppt = None
    if params["controller.torque.mode"] == "mppt_table":
        n = params["drivetrain.gearbox_ratio"]
        mppt = optimal_speed_table(aero_power_function(table), np.arange(2.0, 14.01, 0.5),
                                   params["controller.torque.cut_in_gen_speed_rad_s"] / n,
                                   params["controller.torque.rated_gen_speed_rad_s"] / n, rotor_radius_m,
                                   table.rho)
        info["mppt_table"] = {"wind_m_s": mppt.wind_m_s, "omega_rotor_rad_s": mppt.omega_rotor_rad_s,
                              "cp": mppt.cp, "tsr": mppt.tsr}
    return TurbineController.from_params(params, gains, mppt), info


def run_scenario(sc, duration_s: float | None = None, out_dir=None, fmt: str = "npz", progress=None) -> dict:
    """Run a :class:`~flightwind_ros.turbine.scenario.TurbineScenario`; returns the metrics dict.

    Writes ``timeseries.npz``/``.csv`` and ``metrics.json`` to ``out_dir`` when given; a power-curve
    sweep writes one ``timeseries_vWW.WW.npz``/``.csv`` per operating point (wind in m/s) and lists
    them in ``metrics.json`` (``outputs.operating_point_series``, and ``timeseries`` in each row).
    ``duration_s`` (None = the scenario's) must be finite and > 0 (:class:`ConfigError`); ``out_dir``
    is checked for writing before the run. Metrics ``real_time_factor`` (loop only),
    ``real_time_factor_wall`` (incl. ``setup_s``): see :data:`RTF_NOTE`.
    """
    from flightwind_ros.turbine.scenario import make_wind
    from flightwind_ros.turbine.turbine_params import load_turbine_params

    wall_start = time.perf_counter()       # set-up (parameters, BEM table, numba load, controller design) starts
    s = sc.scenario
    overrides = {}
    if s["pitch_gain_design"]:
        overrides["controller.pitch.gain_design"] = s["pitch_gain_design"]
    if s["torque_mode"]:
        overrides["controller.torque.mode"] = s["torque_mode"]
    if s["controller_type"]:
        overrides["controller.type"] = s["controller_type"]
    if s["rosco_schedule"]:
        overrides["controller.rosco.schedule"] = s["rosco_schedule"]
    params = load_turbine_params(sc.turbine_file, overrides)
    if s["kind"] != "power_curve":      # fail fast, before the BEM table is built
        dur = s["duration_s"] if duration_s is None else duration_s
        dur = check_duration(dur, params["controller.dt_s"], s["record_every"],
                             "duration_s" if duration_s is not None else "scenario.duration_s")
        from flightwind_ros.turbine.scenario import check_faults_within

        check_faults_within(sc.faults, dur, str(sc.source) if sc.source else None)
    if out_dir:
        check_output_dir(out_dir)
    rotor, table = load_rotor(params)
    radius, rho = rotor.radius_m, rotor.rho

    def generator_factory():
        if s["electrical"] == "ideal":
            return None
        from flightwind_ros.turbine.grid_interface import GridInterface

        g = sc.grid
        efile = sc.resolve(g["electrical_file"]) if g["electrical_file"] else params.linked_file("electrical_file")
        ov = {}
        if g["dip_enabled"]:
            ov = {"grid.dip.enabled": True, "grid.dip.start_s": g["dip_start_s"],
                  "grid.dip.residual_pu": g["dip_retained_pu"], "grid.dip.duration_s": g["dip_duration_s"],
                  "grid.dip.recovery_s": g["dip_recovery_s"]}
        return GridGenerator(GridInterface.from_config(efile if efile.exists() else None, ov))

    meta = {"scenario": s["name"], "kind": s["kind"], "source": str(sc.source) if sc.source else None,
            "turbine_file": str(sc.turbine_file), "generator": s["electrical"], "aero_model": s["aero_model"]}
    if s["kind"] == "power_curve":
        pc = sc.power_curve
        winds = pc["winds_m_s"]
        if len(winds) == 2 and winds[1] - winds[0] > 2:
            winds = list(np.arange(winds[0], winds[1] + 1e-9, 1.0))
        if duration_s is not None:
            log.warning("--duration is ignored by a power-curve scenario (settle_s + average_s per wind speed)")
        series_files = []
        sink = None
        if out_dir:
            out = Path(out_dir)

            def sink(v, series, row):
                p = write_series(out / power_curve_series_name(v), series, fmt)
                row["timeseries"] = p.name
                series_files.append(str(p))
        setup_s = time.perf_counter() - wall_start
        wall0 = time.perf_counter()
        rows, eq = power_curve(params, table, winds, pc["settle_s"], pc["average_s"], pc["speed_factor"],
                               pc["pitch_offset_deg"], progress=progress, rotor_radius_m=radius, air_density=rho,
                               generator_factory=generator_factory, series_sink=sink)
        wall = time.perf_counter() - wall0
        sim_s = len(winds) * (pc["settle_s"] + pc["average_s"])
        loop_s = sum(r["wall_s"] for r in rows)          # time-stepping loops only
        rp = rated_wind_speed(table, params, radius, rho)
        rated = {"wind_m_s": rp.wind_m_s, "rotor_rpm": rp.omega_rotor_rad_s * 30 / math.pi, "cp": rp.cp, "tsr": rp.tsr,
                 "power_elec_w": rp.power_elec_w, "published_wind_m_s": 11.4,
                 "note": "the model's own rated wind: lowest steady wind reaching rated power at fine pitch "
                         "(docs/turbine_control.md, Rated point)"}
        metrics = dict(meta, power_curve=rows, equilibria=[dict(wind_m_s=k, **v) for k, v in eq.items()],
                       rated_point=rated,
                       real_time_factor=tm.real_time_factor(sim_s, loop_s), wall_s=loop_s,
                       setup_s=setup_s + (wall - loop_s),
                       real_time_factor_wall=tm.real_time_factor(sim_s, time.perf_counter() - wall_start),
                       real_time_factor_note=RTF_NOTE, simulated_s=sim_s)
        if out_dir:
            metrics["outputs"] = {"metrics": str(Path(out_dir) / "metrics.json"),
                                  "operating_point_series": series_files}
            write_outputs(out_dir, {}, metrics, fmt)
        return metrics
    wind = make_wind(sc, dur)
    controller, info = build_controller(params, table, radius)
    unsteady = None
    if s["aero_model"] == "unsteady":
        from flightwind_ros.turbine.unsteady import UnsteadyRotorAero

        unsteady = UnsteadyRotorAero(rotor)
    field_aero = None
    if sc.wind["model"] == "kaimal_field":
        from flightwind_ros.turbine.field_aero import FieldRotorAero

        # 'hub': the box's hub-point series everywhere, through the same blade-resolved aero (a fair baseline)
        box = wind if sc.wind["field_sampling"] == "rotor" else wind.uniform_copy()
        field_aero = FieldRotorAero(rotor, box)
    sim = TurbineSimulation(params, table, wind, generator=generator_factory(), controller=controller,
                            unsteady=unsteady, record_every=s["record_every"], rotor_radius_m=radius,
                            air_density=rho, field_aero=field_aero)
    if sc.grid["dip_enabled"]:
        g = sc.grid
        sim.dip_start_s = g["dip_start_s"]
        # the law asks for reactive current while V < 0.9 pu: the dip plus the part of the recovery ramp below it
        r = g["dip_retained_pu"]
        ramp_below = g["dip_recovery_s"] * max(0.0, 0.9 - r) / (1.0 - r) if r < 1.0 else 0.0
        sim.dip_end_s = g["dip_start_s"] + g["dip_duration_s"] + ramp_below
    if sc.faults or sc.supervisor_enabled:
        sim.configure_faults(sc.faults, sc.supervisor if sc.supervisor_enabled else None)
    op = sim.initialise(speed_factor=s["initial_speed_factor"],
                        pitch_offset_rad=math.radians(s["initial_pitch_offset_deg"]))
    setup_s = time.perf_counter() - wall_start
    try:
        series = sim.run(dur, progress=progress)
    finally:
        sim.close_controller()
    metrics = dict(meta, **sim.metrics(series, dur))
    metrics["setup_s"] = setup_s
    metrics["real_time_factor_wall"] = tm.real_time_factor(dur, setup_s + sim.wall_s)
    metrics["real_time_factor_note"] = RTF_NOTE
    metrics["initial_operating_point"] = {"wind_m_s": op.wind_m_s, "rotor_rpm": op.omega_rotor_rad_s * 30 / math.pi,
                                          "pitch_deg": math.degrees(op.pitch_rad), "region": op.region}
    metrics.update(info)
    metrics.pop("mppt_table", None)
    if out_dir:
        metrics["outputs"] = write_outputs(out_dir, series, metrics, fmt)
    metrics["_series"] = series
    return metrics
