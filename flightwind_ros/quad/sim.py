"""Closed-loop batch runner (no ROS): plant, sensors, estimator, controller and wind at their own rates.

One base step is the plant step ``dt``; every other rate is an integer multiple
(checked at start-up): controller attitude loop every ``n_att`` steps, position loop
inside the controller every ``n_pos`` attitude samples, sensors at their rates
(:class:`~.sensors.SensorSuite`), wind sampled at ``wind.rate_hz`` and held, the
log at ``scenario.log_rate_hz``. The controller is discrete with zero-order hold:
the throttles it computes at ``t_k`` are applied over [t_k, t_k + T_att).

Each piece is a plain object stepped by this loop and nothing else (no globals), so
the ROS nodes wrap the same objects. The hot loop reads the plant's state through
``plant.state_tuple`` (building numpy arrays through the public properties at 1 kHz
would cost more than the controller).

Two engines give the same numbers (``test_quad_kernels``): ``engine="numba"`` (default when
numba is installed) runs the 1 kHz work between events (position sample, wind, log, GPS/baro/mag)
in one compiled call, :func:`.fast_loop.closed_loop_chunk`, built from the same kernels the
objects use; ``engine="python"`` is the readable loop of :meth:`QuadSim._loop_reference`.
"""
from __future__ import annotations

import logging
import math
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from flightwind_ros.core.errors import SimulationError
from flightwind_ros.core.params import ConfigError, check_multiple
from flightwind_ros.core.rotations import velocity_as_odometry_reads
from flightwind_ros.quad.controller import QuadController, Reference, check_sample_times, load_controller_params
from flightwind_ros.quad.estimator import StateEstimator
from flightwind_ros.quad.fault_effects import QuadFaultEffects
from flightwind_ros.quad.plant import NO_FAULTS, QuadrotorPlant
from flightwind_ros.quad.scenario import Scenario, load_scenario
from flightwind_ros.quad.sensors import SensorSuite
from flightwind_ros.quad.trajectory import build_trajectory, limits_from_params
from flightwind_ros.quad.vehicle import load_vehicle
from flightwind_ros.wind.quad_wind import make_quad_wind

log = logging.getLogger("flightwind.sim.quad")

LOG_COLUMNS = ["t_s", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s", "qw", "qx", "qy", "qz",
               "wx_rad_s", "wy_rad_s", "wz_rad_s",
               "ref_x_m", "ref_y_m", "ref_z_m", "ref_vx_m_s", "ref_vy_m_s", "ref_vz_m_s", "ref_yaw_rad",
               "est_x_m", "est_y_m", "est_z_m", "est_vx_m_s", "est_vy_m_s", "est_vz_m_s",
               "est_qw", "est_qx", "est_qy", "est_qz",
               "u1", "u2", "u3", "u4", "rotor1_rad_s", "rotor2_rad_s", "rotor3_rad_s", "rotor4_rad_s",
               "thrust_cmd_n", "battery_v", "battery_a", "battery_soc", "wind_x_m_s", "wind_y_m_s", "wind_z_m_s"]


RTF_NOTE = ("real_time_factor = simulated s / wall s of the simulation loop only (after the numba kernels are "
            "loaded: fast_loop.warm_up runs before the timer); real_time_factor_wall = simulated s / (setup_s + "
            "kernel_load_s + wall_time_s + metrics_s): scenario/vehicle/controller loading, LQR design and "
            "bandwidth check, trajectory build (with the first, lazy imports of numba, python-control and scipy "
            "parts in a fresh process), the kernels' cache load (or first compile) and the metrics — what one "
            "`flightwind sim quad` costs; neither counts interpreter start-up and the imports of the CLI itself")


def battery_reading_v(voltage_v: float) -> float:
    """The pack voltage (V) as the controller reads it: rounded to float32, the width of
    ``sensor_msgs/BatteryState.voltage``, so that this runner and the node graph feed the controller the same value
    (a float64 reading differs by up to 6e-8 relative, enough to make the two runs drift apart by cm over a
    GPS outage)."""
    return float(np.float32(voltage_v))


def check_duration(duration_s, log_rate_hz: float = 100.0, key: str = "--duration", source: str | None = None) -> float:
    """A run length (s) as a float, or ConfigError naming it: finite, positive, at most 36000 s, and at least
    two samples of the log (the metrics need two rows)."""
    from flightwind_ros.quad.scenario import SCENARIO_SCHEMA

    hi = SCENARIO_SCHEMA["duration_s"].max
    lo = 2.0 / float(log_rate_hz)
    try:
        d = float(duration_s)
    except (TypeError, ValueError):
        raise ConfigError(key, duration_s, f"expected a number of simulated seconds in [{lo:g}, {hi:g}]",
                          source) from None
    if not math.isfinite(d) or d < lo - 1e-12 or d > hi:
        raise ConfigError(key, duration_s, f"expected a finite number of simulated seconds in [{lo:g}, {hi:g}] "
                          f"(at least two samples of the {log_rate_hz:g} Hz log)", source)
    return d


def check_output_dir(out_dir, key: str = "--out") -> str:
    """Create ``out_dir`` (if needed) and check it is a writable directory, before a run spends time on it."""
    path = os.fspath(out_dir)
    try:
        os.makedirs(path, exist_ok=True)
        probe = os.path.join(path, f".flightwind-write-test-{os.getpid()}")
        with open(probe, "w", encoding="utf-8"):
            pass
        os.remove(probe)
    except OSError as err:
        why = err.strerror or type(err).__name__
        raise ConfigError(key, path, f"expected a directory that can be created and written ({why})") from None
    return path


@dataclass
class SimResult:
    """Recorded time series (``data[column]`` arrays), metrics and run facts."""

    data: dict
    metrics: dict
    scenario: Scenario | None = None
    info: dict = field(default_factory=dict)

    def save(self, out_dir: str, csv: bool = True) -> dict:
        """Write ``timeseries.npz`` (+ ``timeseries.csv``) and ``metrics.json``; return the paths."""
        os.makedirs(out_dir, exist_ok=True)
        paths = {"npz": os.path.join(out_dir, "timeseries.npz"), "metrics": os.path.join(out_dir, "metrics.json")}
        np.savez_compressed(paths["npz"], **self.data)
        if csv:
            paths["csv"] = os.path.join(out_dir, "timeseries.csv")
            arr = np.column_stack([self.data[c] for c in LOG_COLUMNS])
            np.savetxt(paths["csv"], arr, delimiter=",", header=",".join(LOG_COLUMNS), comments="", fmt="%.9g")
        from flightwind_ros.core.jsonio import to_json

        with open(paths["metrics"], "w", encoding="utf-8") as fh:
            fh.write(to_json(self.metrics, indent=2) + "\n")
        return paths


class QuadSim:
    """Everything a scenario needs, built and cross-checked; :meth:`run` simulates it."""

    def __init__(self, scenario: Scenario, controller_overrides: Mapping | None = None,
                 estimator_enabled: bool | None = None, engine: str | None = None):
        from flightwind_ros.quad.jit import check_engine

        t_setup0 = time.perf_counter()
        self.engine = engine = check_engine(engine)
        self.scenario = sc = scenario
        src = sc.path
        v_over = dict(sc.vehicle_overrides)
        if sc.vehicle["plant_dt_s"] > 0:
            v_over["plant.dt_s"] = sc.vehicle["plant_dt_s"]
        self.vehicle = veh = load_vehicle(sc.vehicle_path(), v_over)
        self.dt_s = dt = veh.plant_dt_s
        c_over = dict(sc.controller_overrides)
        if controller_overrides:
            c_over.update(controller_overrides)
        self.ctrl_params = load_controller_params(sc.controller_path(), c_over)
        try:
            check_sample_times(self.ctrl_params, dt)
            check_multiple("scenario.log_rate_hz", 1.0 / sc.scenario["log_rate_hz"], "plant.dt_s", dt, rtol=1e-6)
            check_multiple("wind.rate_hz", 1.0 / sc.wind["rate_hz"], "plant.dt_s", dt, rtol=1e-6)
        except ConfigError as err:
            raise err.with_source(src or "scenario") from None
        self.controller = QuadController(self.ctrl_params, veh, engine=engine)
        seed = sc.scenario["seed"]
        max_thrust = 4 * veh.max_thrust_per_rotor_n(veh.nominal_voltage_v) / veh.total_mass_kg
        limits = limits_from_params(sc.trajectory, max_thrust_accel_m_s2=None)
        self.trajectory, self.time_scale = build_trajectory(sc.trajectory, limits)
        self.wind = make_quad_wind(sc.wind, seed)
        self.estimator_enabled = sc.estimator["enabled"] if estimator_enabled is None else estimator_enabled
        self.plant = QuadrotorPlant(veh, dt, seed, engine=engine)
        self.sensors = SensorSuite(veh, seed, dt, engine=engine)
        #: the scenario's faults (quad/faults.py), applied by QuadFaultEffects; the sensors read them too
        self.faults = self.sensors.faults = sc.faults
        try:
            QuadFaultEffects(sc.faults, seed, int(veh.params["battery.cells"]))
        except ConfigError as err:
            raise err.with_source(src or "scenario") from None
        self.estimator = StateEstimator(sc.estimator, veh, self.sensors.imu, engine=engine)
        self.max_thrust_accel_m_s2 = max_thrust
        #: seconds spent building this object (added to the first run's real_time_factor_wall); a caller that
        #: also loaded the scenario file adds its time here (see run_scenario)
        self.setup_s = time.perf_counter() - t_setup0
        self._setup_pending = True
        self._runs = 0

    def run(self, duration_s: float | None = None, progress: bool = False) -> SimResult:
        """Simulate; returns the time series and metrics."""
        from flightwind_ros.analysis.quad_metrics import compute_metrics

        t_run0 = time.perf_counter()
        sc = self.scenario
        if duration_s is None:
            dur = sc.scenario["duration_s"]
        else:
            dur = check_duration(duration_s, sc.scenario["log_rate_hz"])
            for key in ("metrics_start_s", "disturbance_time_s"):
                if sc.scenario[key] >= dur:
                    raise ConfigError("--duration", duration_s, f"the run must outlast scenario.{key} = "
                                      f"{sc.scenario[key]!r} s (the window it starts)", sc.path)
        dt = self.dt_s
        veh = self.vehicle
        if self._runs:
            # every random stream restarts from the seed: the sensors (noise, turn-on biases, GPS queue, baro
            # drift) are rebuilt (0.5 ms) and the estimator takes the new IMU's calibration; plant, controller,
            # estimator and wind are reset below
            self.sensors = SensorSuite(veh, sc.scenario["seed"], dt, engine=self.engine)
            self.sensors.faults = self.faults
            if sc.estimator["use_imu_calibration"]:
                self.estimator.set_calibration(self.sensors.imu)
        self._runs += 1
        ctrl = self.controller
        plant = self.plant
        n_steps = int(round(dur / dt))
        n_att = int(round(ctrl.dt_s / dt))
        n_pos = n_att * ctrl.n_pos
        n_log = int(round(1.0 / (sc.scenario["log_rate_hz"] * dt)))
        n_wind = int(round(1.0 / (sc.wind["rate_hz"] * dt)))
        pos_dt = n_pos * dt
        # reference table at the position-loop rate
        tab = self.trajectory.tabulate(pos_dt, dur + pos_dt)
        refs = [Reference(tuple(p), tuple(v), tuple(a), float(y)) for p, v, a, y in
                zip(tab.position_m.tolist(), tab.velocity_m_s.tolist(), tab.acceleration_m_s2.tolist(),
                    tab.yaw_rad.tolist())]
        r0 = refs[0]
        if sc.scenario["start_on_ground"]:
            plant.reset((r0.position_m[0], r0.position_m[1], 0.0), r0.yaw_rad, on_ground=True)
        else:
            plant.reset(r0.position_m, r0.yaw_rad, on_ground=False)
        plant.set_faults(NO_FAULTS)
        s = plant._s
        ctrl.reset(battery_reading_v(plant.battery_voltage_v))
        fx = QuadFaultEffects(self.faults, sc.scenario["seed"], int(veh.params["battery.cells"]))
        ctrl.failsafe.timeline = fx.timeline
        use_est = self.estimator_enabled
        est = self.estimator
        est.reset(0.0, s[0:3], s[3:6], s[6:10])
        wind_model = self.wind
        if wind_model is not None:
            wind_model.reset(sc.scenario["seed"])
        wind = (0.0, 0.0, 0.0)
        stop_reserve = sc.scenario["stop_at_battery_reserve"]
        reserve = veh.params["battery.reserve_soc"]
        rows = []
        append = rows.append
        thr = ctrl.throttle
        v_batt = battery_reading_v(plant.battery_voltage_v)
        i_batt = plant.battery_current_a
        ref = r0
        ctx = dict(dur=dur, dt=dt, n_steps=n_steps, n_att=n_att, n_pos=n_pos, n_log=n_log, n_wind=n_wind,
                   refs=refs, use_est=use_est, stop_reserve=stop_reserve, reserve=reserve, append=append,
                   thr=thr, v_batt=v_batt, i_batt=i_batt, ref=ref, wind=wind, progress=progress, fx=fx)
        fast = self.engine == "numba"
        t_k0 = time.perf_counter()
        if fast:
            from flightwind_ros.quad.fast_loop import warm_up

            warm_up()
        kernel_load = time.perf_counter() - t_k0
        wall0 = time.perf_counter()
        k, stopped = (self._loop_fast if fast else self._loop_reference)(ctx)
        wall = time.perf_counter() - wall0
        if progress:
            sys.stderr.write("\n")
        sim_t = (k + 1) * dt if stopped is None else k * dt
        data = {c: np.array(col) for c, col in zip(LOG_COLUMNS, zip(*rows))} if rows else \
            {c: np.zeros(0) for c in LOG_COLUMNS}
        info = {"wall_time_s": wall, "sim_duration_s": sim_t, "stopped": stopped,
                "time_scale": self.time_scale, "estimator_in_loop": use_est}
        t_m0 = time.perf_counter()
        metrics = compute_metrics(data, scenario=sc.scenario, trajectory=self.trajectory,
                                  gravity_m_s2=veh.gravity_m_s2)
        t_end = time.perf_counter()
        setup = (self.setup_s if self._setup_pending else 0.0) + (t_k0 - t_run0)   # + reference table, resets
        self._setup_pending = False
        total = setup + kernel_load + wall + (t_end - t_m0)
        metrics.update({"real_time_factor": sim_t / wall if wall > 0 else None, "sim_duration_s": sim_t,
                        "real_time_factor_wall": sim_t / total if total > 0 else None,
                        "setup_s": setup, "kernel_load_s": kernel_load, "metrics_s": t_end - t_m0,
                        "real_time_factor_note": RTF_NOTE,
                        "wall_time_s": wall, "scenario": sc.name, "estimator_in_loop": use_est,
                        "controller": f"{ctrl.type}/{self.ctrl_params['attitude.law']}",
                        "plant_dt_s": dt, "attitude_rate_hz": 1.0 / ctrl.dt_s,
                        "position_rate_hz": self.ctrl_params["position.rate_hz"],
                        "trajectory_time_scale": self.time_scale, "stopped": stopped, "engine": self.engine})
        if stop_reserve:
            metrics["endurance"] = self.endurance_figures(metrics, sim_t, stopped is not None)
        if fx or ctrl.failsafe.enabled:
            from flightwind_ros.quad.fault_protection import quad_faults_section

            metrics["faults"] = quad_faults_section(self.faults, fx.timeline, self.ctrl_params, veh, data)
        return SimResult(data, metrics, sc, info)

    def endurance_figures(self, metrics: Mapping, sim_t: float, reached_reserve: bool) -> dict:
        """Endurance figure of a run that hovers until the battery reserve, next to the analytic hover endurance.

        The analytic value is the quasi-static integral ∫ dQ / I_hover(SoC) of ``flightwind quad endurance``
        (out of ground effect, steady hover trim with battery sag at every state of charge).
        """
        from flightwind_ros.quad.endurance import endurance_analytic

        veh = self.vehicle
        e_wh = metrics.get("energy_used_wh") or 0.0
        ana = endurance_analytic(veh)
        out = {"hover_time_s": sim_t, "hover_time_min": sim_t / 60.0, "reached_reserve": reached_reserve,
               "from_soc": float(veh.params["battery.initial_soc"]), "to_soc": float(veh.params["battery.reserve_soc"]),
               "capacity_ah": float(veh.params["battery.capacity_ah"]), "total_mass_kg": veh.total_mass_kg,
               "min_battery_voltage_v": metrics.get("min_battery_voltage_v"), "energy_used_wh": e_wh,
               "mean_power_w": e_wh * 3600.0 / sim_t if sim_t > 0 else None,
               "analytic_hover_time_min": ana["minutes"], "analytic_energy_wh": ana["energy_wh"],
               "analytic_stop": ana["stop"]}
        if reached_reserve and ana["minutes"] > 0:
            out["time_error_pct"] = 100.0 * (sim_t / 60.0 / ana["minutes"] - 1.0)
        return out

    def _loop_reference(self, c: dict):
        """The readable runner loop: every object stepped by its own method, one plant step at a time."""
        dur, dt, n_steps, n_att, n_pos, n_log, n_wind = (c[k] for k in ("dur", "dt", "n_steps", "n_att", "n_pos",
                                                                         "n_log", "n_wind"))
        refs, use_est, stop_reserve, reserve, append = (c[k] for k in ("refs", "use_est", "stop_reserve", "reserve",
                                                                      "append"))
        thr, v_batt, i_batt, ref, wind, progress = (c[k] for k in ("thr", "v_batt", "i_batt", "ref", "wind",
                                                                   "progress"))
        plant, ctrl, est, sensors, wind_model = self.plant, self.controller, self.estimator, self.sensors, self.wind
        gusty = getattr(wind_model, "angular_rate_tuple", None) is not None and self.scenario.wind["angular_span_m"] > 0
        fx = c["fx"]
        fs = ctrl.failsafe
        gust = (0.0, 0.0, 0.0)
        next_progress = time.perf_counter() + 2.0
        stopped = None
        k = 0
        for k in range(n_steps):
            t = k * dt
            if fx:
                gust = fx.at_step(t, plant)
            s = plant._s
            if k % n_att == 0:
                if k % n_pos == 0:
                    if not (fx and fx.setpoint_blocked(t)):
                        ref = refs[k // n_pos]
                        fs.setpoint_received(t)
                    aux = plant._outputs()   # battery voltage measured at the position rate
                    v_batt, i_batt = battery_reading_v(aux[0]), aux[1]
                    if stop_reserve and s[17] <= reserve:
                        stopped = f"battery reached the reserve state of charge {reserve:.2f} at t = {t:.1f} s"
                        break
                # at a position sample the velocity as the graph's controller reads it (Odometry round trip)
                if use_est:
                    ep, ev, eq, ew = est.state
                    thr = ctrl.step(t, ep, ev if k % n_pos else velocity_as_odometry_reads(eq, ev), eq, ew, ref,
                                    v_batt)
                else:
                    thr = ctrl.step(t, s[0:3], s[3:6] if k % n_pos else velocity_as_odometry_reads(s[6:10], s[3:6]),
                                    s[6:10], s[10:13], ref, v_batt)
            if wind_model is not None and k % n_wind == 0:
                wind = wind_model.velocity_tuple(t, s[0:3])
                if gusty:
                    plant.set_angular_gust(wind_model.angular_rate_tuple(t, s[0:3]))
            air = (wind[0] + gust[0], wind[1] + gust[1], wind[2] + gust[2]) if fx else wind
            if k % n_log == 0:
                ep, ev, eq, _ = est.state
                append((t,) + tuple(s[0:13]) + tuple(ref.position_m) + tuple(ref.velocity_m_s) + (ref.yaw_rad,)
                       + ep + ev + eq + tuple(thr) + tuple(s[13:17]) + (ctrl.thrust_n, v_batt, i_batt, s[17])
                       + air)
            plant.step(thr, air)
            m = sensors.update(plant)
            if m.imu is not None:
                est.update_imu(m.t_s, m.imu.accel_m_s2.tolist(), m.imu.gyro_rad_s.tolist())
            for fix in m.gps:
                est.update_gps(fix)
                fs.gps_received(fix.t_measured_s)
            if m.baro_altitude_m is not None:
                est.update_baro(m.baro_altitude_m)
            if m.mag_t is not None:
                est.update_mag(m.mag_t.tolist())
            if progress and (k & 1023) == 0 and time.perf_counter() > next_progress:
                next_progress = time.perf_counter() + 2.0
                sys.stderr.write(f"\r[flightwind.sim.quad] t = {t:7.1f} / {dur:.1f} s")
                sys.stderr.flush()
        return k, stopped

    def _loop_fast(self, c: dict):
        """The same loop with the 1 kHz work between events in :func:`.fast_loop.closed_loop_chunk`.

        At every *event* step (position sample, wind sample, log row, GPS/baro/mag sample, GPS delivery)
        this runs exactly the body of :meth:`_loop_reference` except the plant step and the IMU; the
        compiled chunk then does the plant step of that event step (without repeating its controller
        sample) and every step up to the next event.
        """
        from flightwind_ros.quad.fast_loop import IO_STATUS, IO_STEP, IO_ZI, closed_loop_chunk

        dur, dt, n_steps, n_att, n_pos, n_log, n_wind = (c[k] for k in ("dur", "dt", "n_steps", "n_att", "n_pos",
                                                                         "n_log", "n_wind"))
        refs, use_est, stop_reserve, reserve, append = (c[k] for k in ("refs", "use_est", "stop_reserve", "reserve",
                                                                      "append"))
        thr, v_batt, i_batt, ref, wind, progress = (c[k] for k in ("thr", "v_batt", "i_batt", "ref", "wind",
                                                                   "progress"))
        plant, ctrl, est, sensors, wind_model = self.plant, self.controller, self.estimator, self.sensors, self.wind
        gusty = getattr(wind_model, "angular_rate_tuple", None) is not None and self.scenario.wind["angular_span_m"] > 0
        imu = sensors.imu
        d = sensors.decimation
        d_imu, d_gps, d_baro, d_mag = d["imu"], d["gps"], d["baro"], d["mag"]
        periods = [n_pos, n_log, d_gps, d_baro, d_mag]
        if wind_model is not None:
            periods.append(n_wind)
        if not ctrl.compiled_inner:
            periods.append(n_att)     # attitude law without a kernel: every sample in Python
        periods = sorted(set(periods))
        att, pe = ctrl.attitude, est.position
        pa, cs = plant.params_array, ctrl.state_array
        ap, as_ = (att.params_array, att.state_array) if ctrl.compiled_inner else (np.zeros(1), np.zeros(1))
        ms, mp = ctrl.mixer.state_array, ctrl.mixer.params_array
        ca, cp = est.attitude.state_array, est.attitude.params_array
        io = np.zeros(3)
        x = plant.x
        xn, work = plant._xn, plant._work
        gq = sensors.gps._queue
        fx = c["fx"]
        fs = ctrl.failsafe
        gust = (0.0, 0.0, 0.0)
        fault_steps = fx.event_steps(dt, dur) if fx else []
        next_progress = time.perf_counter() + 2.0
        stopped = None
        j = 0
        while j < n_steps:
            # ---- post-step sensors of step j-1 (GPS, baro, mag at time j dt; the IMU ran in the chunk)
            if j > 0:
                self._sensors_slow(j)
            t = j * dt
            if fx:
                # faults of the steps up to the next event (every change is an event), and of their IMU samples
                gust = fx.at_step(t, plant)
                sensors.apply_imu_faults((j + 1) * dt)
            s = plant.state_tuple
            # ---- pre-step events of step j (same as the reference loop)
            ctrl_here = j % n_att == 0
            if ctrl_here:
                if j % n_pos == 0:
                    if not (fx and fx.setpoint_blocked(t)):
                        ref = refs[j // n_pos]
                        fs.setpoint_received(t)
                    aux = plant._outputs()
                    v_batt, i_batt = battery_reading_v(aux[0]), aux[1]
                    if stop_reserve and s[17] <= reserve:
                        stopped = f"battery reached the reserve state of charge {reserve:.2f} at t = {t:.1f} s"
                        break
                # at a position sample the velocity as the graph's controller reads it (Odometry round trip)
                if use_est:
                    ep, ev, eq, ew = est.state
                    thr = ctrl.step(t, ep, ev if j % n_pos else velocity_as_odometry_reads(eq, ev), eq, ew, ref,
                                    v_batt)
                else:
                    thr = ctrl.step(t, s[0:3], s[3:6] if j % n_pos else velocity_as_odometry_reads(s[6:10], s[3:6]),
                                    s[6:10], s[10:13], ref, v_batt)
            if wind_model is not None and j % n_wind == 0:
                wind = wind_model.velocity_tuple(t, s[0:3])
                if gusty:
                    plant.set_angular_gust(wind_model.angular_rate_tuple(t, s[0:3]))
            air = (wind[0] + gust[0], wind[1] + gust[1], wind[2] + gust[2]) if fx else wind
            if j % n_log == 0:
                ep, ev, eq, _ = est.state
                append((t,) + tuple(s[0:13]) + tuple(ref.position_m) + tuple(ref.velocity_m_s) + (ref.yaw_rad,)
                       + ep + ev + eq + tuple(thr) + tuple(s[13:17]) + (ctrl.thrust_n, v_batt, i_batt, s[17])
                       + air)
            # ---- next event
            j1 = n_steps
            for n in periods:
                e = (j // n + 1) * n
                if e < j1:
                    j1 = e
            if fs.disarmed:
                j1 = min(j1, (j // n_att + 1) * n_att)    # motors off: every attitude sample in Python
            if fx:
                if fx.gust_ramping(t):
                    j1 = j + 1
                while fault_steps and fault_steps[0] <= j:
                    fault_steps.pop(0)
                if fault_steps and fault_steps[0] < j1:
                    j1 = fault_steps[0]
            if gq:
                jd = int(round(gq[0].t_delivered_s / dt))
                while jd * dt + 1e-9 < gq[0].t_delivered_s:
                    jd += 1
                while (jd - 1) * dt + 1e-9 >= gq[0].t_delivered_s:
                    jd -= 1
                if j < jd < j1:
                    j1 = jd
            imu.reserve((j1 - j) // d_imu + 1)
            io[IO_ZI] = imu.noise_index
            zb = imu.noise_buffer
            closed_loop_chunk(j, j1, ctrl_here, n_att, d_imu, use_est, dt, air[0], air[1], air[2],
                              float(v_batt), x, xn, pa, work, plant.esc.state_array, plant._duty,
                              cs, ctrl._v_alpha, ap, as_, mp, ms,
                              zb, imu.accel.params_array, imu.accel.state_array, imu.gyro.params_array,
                              imu.gyro.state_array, imu.mount.params_array, imu.mount.state_array, est.params_array,
                              est.state_array, cp, ca, pe.params_array, pe.state_array, pe._ht, pe._hx, io)
            imu.noise_index = int(io[IO_ZI])
            u = tuple(cs[9:13].tolist())
            plant._u = plant.esc.output if plant.esc.enabled else tuple(min(max(v, 0.0), 1.0) for v in u)
            plant._wind = air
            plant._clipped = (False,) * 4
            status = int(io[IO_STATUS])
            if status:
                kf = int(io[IO_STEP])
                plant.set_time(kf * dt, kf)
                if status == 3:
                    raise SimulationError(f"throttle {list(u)} is not finite at t = {plant.t_s:.6f} s")
                n = xn.tolist()
                plant._fail(n, math.sqrt(sum(v * v for v in n[6:10])))
            plant.set_time(j1 * dt, j1)
            thr = ctrl.throttle
            j = j1
            if progress and time.perf_counter() > next_progress:
                next_progress = time.perf_counter() + 2.0
                sys.stderr.write(f"\r[flightwind.sim.quad] t = {j * dt:7.1f} / {dur:.1f} s")
                sys.stderr.flush()
        if stopped is None and n_steps > 0:
            self._sensors_slow(n_steps)
            return n_steps - 1, None
        return j, stopped

    def _sensors_slow(self, j: int) -> None:
        """GPS / barometer / magnetometer samples due at step ``j`` fed to the estimator (IMU excluded)."""
        est = self.estimator
        m = self.sensors.update(self.plant, include_imu=False)
        for fix in m.gps:
            est.update_gps(fix)
            self.controller.failsafe.gps_received(fix.t_measured_s)
        if m.baro_altitude_m is not None:
            est.update_baro(m.baro_altitude_m)
        if m.mag_t is not None:
            est.update_mag(m.mag_t.tolist())


def run_scenario(path, duration_s: float | None = None, out_dir: str | None = None,
                 overrides: Mapping | None = None, controller_overrides: Mapping | None = None,
                 estimator_enabled: bool | None = None, progress: bool = False,
                 engine: str | None = None) -> SimResult:
    """Load, run and (optionally) save a scenario (``engine``: see :class:`QuadSim`)."""
    t0 = time.perf_counter()
    if out_dir:
        check_output_dir(out_dir)
    sc = load_scenario(path, overrides)
    if duration_s is not None:
        check_duration(duration_s, sc.scenario["log_rate_hz"])
    t_load = time.perf_counter() - t0
    sim = QuadSim(sc, controller_overrides, estimator_enabled, engine)
    sim.setup_s += t_load
    res = sim.run(duration_s, progress)
    if out_dir:
        try:
            res.info["paths"] = res.save(out_dir)
        except OSError as err:
            raise ConfigError("--out", str(out_dir), f"could not write the results ({err.strerror or err})") from None
    return res
