"""The quadrotor's protection table: what each failsafe did about each fault, judged against its requirement,
with the physical bounds the requirements use.

Bounds (each derived, not tuned):

- :func:`motor_loss_tilt_bound_deg` — the tilt a lost fraction 1 − η of one rotor's hover thrust causes: the
  moment (1 − η) T_h r about the body axes is a step of angular acceleration α = M / I on the attitude loop;
  the linearised loop of :func:`.controller.attitude_axis_plant` (PID, motor lag, 1.5-sample delay) gives the
  peak of θ(s) = α / (s³ (1 + L(s))) (python-control step response). The bound is twice that peak (the motor
  must also spin up to the new trim, and the position loop leans to win back the drift). The loss is only
  survivable with attitude control while η T_max ≥ T_h (:func:`motor_loss_recoverable`): below, the rotor
  cannot make its share of the weight and no tilt bound exists (the vehicle spins or falls).
- :func:`gps_outage_drift_bound_m` — horizontal drift of a position hold on the dead-reckoned estimate over
  an outage of T s. The vehicle holds the estimate, so it drifts by the growth of the estimate's error: the
  estimator starts the outage with a velocity error δv₀ and integrates the acceleration error g δθ + b twice,
  δθ its tilt error (without GPS velocity the tilt is blended toward the accelerometer alone, which settles
  within about a second on a tilt error of a few tenths of a degree: the specific force a multirotor's
  accelerometer reads in hover is not exactly along gravity), so |Δp| ≤ |δv₀| T + ½ (g max|δθ| + 3 b) T² + the
  hold's own tracking error; b is the accelerometer bias the calibration does not know (Gauss–Markov σ plus
  random walk over T, per axis, × √2 for the plane), the tracking error 0.1 m, and δv₀, max|δθ| are read
  from the run (the estimator's own errors at the onset and over the outage): the bound checks that the
  drift is the dead-reckoning integration of what the estimator sees, nothing else.
- :func:`wind_capability_m_s` — the steadiest wind the position loop can hold against: the thrust vector may
  lean ``position.max_tilt_deg``, so the horizontal force it can oppose is m g tan θ_max; the drag the wind
  makes at airspeed v is ½ ρ CdA_x v² + c_rd Σ Ω_h v (body drag and rotor H-force, ``drag.cda_m2``,
  ``rotors.drag_coefficient_n_s_m_rad``, at the hover rotor speeds). A gust above the root is beyond the
  vehicle: it is blown downwind whatever the controller does.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from flightwind_ros.core.faults import FaultSchedule, FaultTimeline, faults_section, protection_row


def motor_loss_recoverable(vehicle, thrust_factor: float) -> bool:
    """True when one rotor at ``thrust_factor`` can still make a quarter of the weight (η T_max ≥ T_h)."""
    return thrust_factor * vehicle.max_thrust_n >= float(np.max(vehicle.hover_rotor_thrusts_n()))


def motor_loss_tilt_bound_deg(ctrl_params: Mapping, vehicle, rotor: int, thrust_factor: float) -> float:
    """Tilt bound (deg) after rotor ``rotor`` loses 1 − ``thrust_factor`` of its hover thrust (module docstring)."""
    import control

    from flightwind_ros.quad.controller import attitude_axis_plant, attitude_law

    t_h = float(vehicle.hover_rotor_thrusts_n()[rotor])
    x, y, _ = (float(c) for c in vehicle.rotor_positions_m[rotor])
    d_t = (1.0 - thrust_factor) * t_h
    inertia = np.asarray(vehicle.inertia_kg_m2, float)
    alpha = (d_t * y / inertia[0, 0], -d_t * x / inertia[1, 1])     # roll, pitch angular accelerations
    law = attitude_law(ctrl_params, vehicle.inertia_kg_m2)
    plant = attitude_axis_plant(ctrl_params, vehicle)
    s = control.tf("s")
    peaks = []
    for axis, a in enumerate(alpha):
        g = control.minreal((1 / s ** 2) / (1 + law.linear_controller(axis) * plant), verbose=False)
        t = np.linspace(0.0, 2.0, 4001)
        resp = control.step_response(g, t).outputs
        peaks.append(abs(a) * float(np.max(np.abs(resp))))
    return 2.0 * math.degrees(math.hypot(*peaks))


#: the hold's own horizontal tracking error added to the dead-reckoning drift (m)
HOLD_TRACKING_M = 0.1


def gps_outage_drift_bound_m(vehicle, outage_s: float, velocity_error_m_s: float, tilt_error_rad: float) -> float:
    """Horizontal drift bound (m) of a dead-reckoned hold over an outage of ``outage_s`` from the estimator's
    horizontal velocity error at the onset and its largest tilt error during the outage (module docstring)."""
    from flightwind_ros.quad.imu import gauss_markov_sigma

    P = vehicle.params
    T = float(outage_s)
    b = math.sqrt(2.0) * (gauss_markov_sigma(P["imu.accelerometer_bias_instability"])
                          + P["imu.accelerometer_random_walk"] * math.sqrt(T))
    return abs(velocity_error_m_s) * T + 0.5 * (vehicle.gravity_m_s2 * abs(tilt_error_rad) + 3.0 * b) * T * T \
        + HOLD_TRACKING_M


def estimator_errors_at(data: Mapping, i: int) -> tuple:
    """(horizontal velocity error m/s, tilt error rad) of the logged estimate at row ``i``."""
    dv = math.hypot(data["est_vx_m_s"][i] - data["vx_m_s"][i], data["est_vy_m_s"][i] - data["vy_m_s"][i])

    def body_z(w, x, y, z):
        return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])

    zt = body_z(data["qw"][i], data["qx"][i], data["qy"][i], data["qz"][i])
    ze = body_z(data["est_qw"][i], data["est_qx"][i], data["est_qy"][i], data["est_qz"][i])
    return float(dv), float(math.acos(min(1.0, float(np.dot(zt, ze)) / float(np.linalg.norm(zt) * np.linalg.norm(ze)))))


def wind_capability_m_s(vehicle, ctrl_params: Mapping) -> float:
    """Largest steady horizontal wind (m/s) the vehicle can hold station in (module docstring)."""
    P = vehicle.params
    a = 0.5 * vehicle.air_density_kg_m3 * float(P["drag.cda_m2"][0])
    b = float(P["rotors.drag_coefficient_n_s_m_rad"]) * float(np.sum(vehicle.omega_from_thrust(
        vehicle.hover_rotor_thrusts_n())))
    f = vehicle.total_mass_kg * vehicle.gravity_m_s2 * math.tan(math.radians(ctrl_params["position.max_tilt_deg"]))
    return (-b + math.sqrt(b * b + 4.0 * a * f)) / (2.0 * a)


def _first_after(timeline: FaultTimeline, name: str, stage: str, t0: float):
    for ev in timeline.events:
        if ev.fault == name and ev.stage == stage and ev.t_s >= t0 - 1e-9:
            return ev.t_s
    return None


def _tilt_deg(data: Mapping, i0: int, i1: int) -> float:
    qx, qy = np.asarray(data["qx"][i0:i1]), np.asarray(data["qy"][i0:i1])
    if qx.size == 0:
        return 0.0
    return float(np.degrees(np.max(np.arccos(np.clip(1.0 - 2.0 * (qx * qx + qy * qy), -1.0, 1.0)))))


def quad_protection_rows(schedule: FaultSchedule, timeline: FaultTimeline, ctrl_params: Mapping, vehicle,
                         data: Mapping) -> list[dict]:
    """Protection rows (:func:`flightwind_ros.core.faults.protection_row`) of a run's motor loss, GPS outage,
    link loss and battery cell failure faults, from its timeline and logged time series."""
    fs = {k[len("failsafe."):]: v for k, v in ctrl_params.items() if k.startswith("failsafe.")}
    if not fs.get("enabled"):
        return []
    pos_dt = 1.0 / ctrl_params["position.rate_hz"]
    t = np.asarray(data["t_s"])
    rows = []
    for f in schedule:
        t0 = f.start_s
        if f.kind == "motor_loss" and fs["motor.action"] != "none":
            limit = fs["motor.persist_s"] + 3.0 * fs["motor.filter_s"] + pos_dt
            t_det = _first_after(timeline, "failsafe.motor", "detected", t0)
            t_act = _first_after(timeline, "failsafe.motor", "failsafe", t0)
            rows.append(protection_row(f.label, f"failsafe.motor -> {fs['motor.action']}", t0, t_act, limit,
                                       f"detect rotor {f['rotor']} and act within persist_s + 3 filter_s + one "
                                       f"position sample = {limit:.2f} s", t_det))
            t_land = _first_after(timeline, "failsafe.land", "note", t0)
            t_contact = _first_after(timeline, "failsafe.ground", "note", t0)     # judged while airborne
            t_end = t_contact if t_contact is not None else t_land
            i0 = int(np.searchsorted(t, t0))
            i1 = int(np.searchsorted(t, t_end)) if t_end is not None else t.size
            tilt = _tilt_deg(data, i0, i1)
            if motor_loss_recoverable(vehicle, f["thrust_factor"]):
                bound = motor_loss_tilt_bound_deg(ctrl_params, vehicle, f["rotor"], f["thrust_factor"])
                req = f"land (motors off) with the tilt in flight below {bound:.1f} deg (2 x the linearised " \
                      f"attitude loop's peak for the lost moment); max tilt {tilt:.1f} deg"
            else:
                bound = 0.0
                req = f"not survivable with attitude control: thrust_factor {f['thrust_factor']:g} x " \
                      f"T_max {vehicle.max_thrust_n:g} N < hover thrust per rotor; max tilt {tilt:.1f} deg"
            row = protection_row(f.label, "failsafe.land", t0, t_land, None, req, t_act)
            row.update(max_tilt_deg=tilt, tilt_bound_deg=bound,
                       passed=bool(row["passed"] and bound > 0 and tilt <= bound))
            rows.append(row)
        elif f.kind == "gps_outage" and fs["gps.action"] != "none":
            limit = fs["gps.timeout_s"] + pos_dt
            t_act = _first_after(timeline, "failsafe.gps", "failsafe", t0)
            t_det = _first_after(timeline, "failsafe.gps", "detected", t0)
            rows.append(protection_row(f.label, f"failsafe.gps -> {fs['gps.action']}", t0, t_act, limit,
                                       f"act within gps.timeout_s + one position sample = {limit:.2f} s", t_det))
            i0, i1 = int(np.searchsorted(t, t0)), int(np.searchsorted(t, f.end_s))
            if math.isfinite(f.end_s) and fs["gps.action"] == "hold" and i0 < i1:
                x, y = np.asarray(data["x_m"][i0:i1]), np.asarray(data["y_m"][i0:i1])
                drift = float(np.max(np.hypot(x - x[0], y - y[0])))
                dv0 = estimator_errors_at(data, i0)[0]
                dth0 = max(estimator_errors_at(data, i)[1] for i in range(i0, i1))
                bound = gps_outage_drift_bound_m(vehicle, f.duration_s, dv0, dth0)
                row = protection_row(f.label, "hold on the estimate", t0, t_act, None,
                                     f"horizontal drift over the {f.duration_s:g} s outage {drift:.2f} m <= "
                                     f"dead-reckoning bound {bound:.2f} m (velocity error at the onset {dv0:.3f} "
                                     f"m/s, tilt error up to {math.degrees(dth0):.2f} deg)", t_det)
                row.update(drift_m=drift, drift_bound_m=bound, onset_velocity_error_m_s=dv0,
                           max_tilt_error_deg=math.degrees(dth0), passed=bool(drift <= bound))
                rows.append(row)
        elif f.kind == "link_loss":
            limit = fs["link.timeout_s"] + pos_dt
            t_det = _first_after(timeline, "failsafe.link", "detected", t0)
            t_hold = _first_after(timeline, "failsafe.link", "failsafe", t0)
            rows.append(protection_row(f.label, "failsafe.link -> hold", t0, t_hold, limit,
                                       f"hold within link.timeout_s + one position sample = {limit:.2f} s", t_det))
            if f.duration_s == 0 or f.duration_s > fs["link.timeout_s"] + fs["link.hold_s"] + pos_dt:
                lim2 = limit + fs["link.hold_s"] + pos_dt
                t_land = None
                for ev in timeline.events:
                    if ev.fault == "failsafe.link" and ev.stage == "failsafe" and ev.t_s > (t_hold or math.inf):
                        t_land = ev.t_s
                        break
                rows.append(protection_row(f.label, "failsafe.link -> land", t0, t_land, lim2,
                                           f"land after link.hold_s: within {lim2:.2f} s", t_det))
        elif f.kind == "battery_cell_failure":
            cells = int(vehicle.params["battery.cells"])
            ocv_cell = vehicle.pack_ocv(float(data["battery_soc"][0])) / cells if len(data["t_s"]) else 0.0
            must = ocv_cell * (cells - f["cells_lost"]) / cells < fs["battery.critical_cell_v"]
            tau_v = ctrl_params["battery_voltage_filter_s"]
            limit = fs["battery.persist_s"] + 3.0 * tau_v + 2.0 * pos_dt
            t_act = _first_after(timeline, "failsafe.battery", "failsafe", t0)
            t_det = _first_after(timeline, "failsafe.battery", "detected", t0)
            rows.append(protection_row(f.label, "failsafe.battery -> land", t0, t_act, limit,
                                       f"land within persist_s + 3 voltage-filter tau + 2 samples = {limit:.2f} s"
                                       if must else "the pack stays above the critical voltage: no landing",
                                       t_det, must_act=must))
    return rows


def quad_faults_section(schedule: FaultSchedule, timeline: FaultTimeline, ctrl_params: Mapping, vehicle,
                        data: Mapping) -> dict:
    """The ``faults`` section of a quadrotor run's metrics (:func:`flightwind_ros.core.faults.faults_section`)."""
    rows = quad_protection_rows(schedule, timeline, ctrl_params, vehicle, data)
    return faults_section(schedule, timeline, rows)
