"""The quadrotor's fault catalogue: what can fail on the vehicle, its parameters, and what the controller does.

Every kind names the model that applies it (``applies_in``): ``plant`` (motors, ESCs, battery, the air the
vehicle meets; :meth:`.plant.QuadrotorPlant.set_faults`), ``sensors`` (the measurements;
:meth:`.sensors.SensorSuite.apply_faults`) or ``link`` (the setpoint stream to the controller: the batch
runner holds the last reference, the ``trajectory`` node stops publishing). The controller never reads the
schedule: its failsafe (:mod:`.failsafe`) must notice the fault from what an autopilot measures.

Frames: world ENU, body FLU; field strengths in µT, accelerations in m/s², rates in rad/s.
"""
from __future__ import annotations

import math

import numpy as np

from flightwind_ros.core.faults import Fault, FaultCatalogue, FaultKind
from flightwind_ros.core.params import Param

_ROTOR = Param("rotor", 0, "rotor index (vehicle rotors order, 0..3)", min=0, max=3)

QUAD_FAULTS = FaultCatalogue("quad", [
    FaultKind("motor_loss", "quad", "partial or total loss of one motor/propeller: its thrust and drag torque "
              "scale by the factors (0, 0 = propeller gone)", "plant",
              (_ROTOR,
               Param("thrust_factor", 0.0, "remaining fraction of the rotor's thrust (inflow law K and k2)", "",
                     min=0.0, max=1.0),
               Param("torque_factor", 0.0, "remaining fraction of the rotor's drag torque kq", "",
                     min=0.0, max=1.0)),
              "failsafe.motor: detected from the sustained throttle asymmetry of that rotor against the others "
              "(the attitude loop asks it for more), then land"),
    FaultKind("esc_desync", "quad", "intermittent ESC desync on one rotor: the motor gets no drive (duty 0) for "
              "off_fraction of every period", "plant",
              (_ROTOR,
               Param("period_s", 0.5, "period of the loss pattern", "s", min=0.01, max=60.0),
               Param("off_fraction", 0.3, "fraction of each period without drive", "", min=0.0, max=1.0),
               Param("random_phase", False, "draw the start of each off window within its period from the "
                     "scenario seed (else at the start of the period)")),
              "failsafe.motor (asymmetry) when the losses last long enough, then land"),
    FaultKind("battery_cell_failure", "quad", "cells of the pack shorted: open-circuit voltage and internal "
              "resistance scale by (cells - lost) / cells, a voltage step", "plant",
              (Param("cells_lost", 1, "number of failed cells", min=1, max=11),),
              "failsafe.battery: filtered voltage below the critical per-cell voltage for battery.persist_s, "
              "then land"),
    FaultKind("battery_resistance", "quad", "internal resistance of the pack multiplied (ageing, a bad "
              "connector): more sag under load", "plant",
              (Param("resistance_factor", 3.0, "factor on battery.resistance_ohm", "", min=1.0, max=100.0),),
              "failsafe.battery when the sag reaches the critical voltage"),
    FaultKind("gust", "quad", "a wind gust added to the wind model's: (1 - cos) rise to the peak over rise_s, "
              "held, and the same fall at the end of the fault (a finite duration_s)", "plant",
              (Param("speed_m_s", 25.0, "peak gust speed (the F450 holds station up to about 16 m/s: "
                     "fault_protection.wind_capability_m_s)", "m/s", min=0.0, max=60.0),
               Param("direction_enu", [1.0, 0.0, 0.0], "gust direction (world ENU; normalised)", "",
                     length=3, min=-1.0, max=1.0),
               Param("rise_s", 1.0, "rise (and fall) time", "s", min=0.0, max=60.0)),
              "none: the position loop saturates (tilt limit) and the vehicle is blown off its track"),
    FaultKind("gps_outage", "quad", "no GPS fix is delivered while the fault lasts", "sensors", (),
              "failsafe.gps: no fix for gps.timeout_s -> hold on the dead-reckoned estimate, or descend with "
              "attitude only (gps.action); resumes when fixes return"),
    FaultKind("gps_jump", "quad", "every fix measured during the fault is offset (a multipath or spoofing "
              "jump)", "sensors",
              (Param("offset_enu_m", [5.0, 0.0, 0.0], "position offset of the fixes (world ENU)", "m", length=3,
                     min=-1000.0, max=1000.0),),
              "none: the estimator follows the jump at its GPS gain (the vehicle moves by -offset)"),
    FaultKind("imu_bias_step", "quad", "a step in the accelerometer and/or gyro bias (body FLU)", "sensors",
              (Param("accel_bias_m_s2", [0.0, 0.0, 0.0], "added accelerometer bias", "m/s^2", length=3,
                     min=-50.0, max=50.0),
               Param("gyro_bias_rad_s", [0.0, 0.0, 0.0], "added gyro bias", "rad/s", length=3,
                     min=-5.0, max=5.0)),
              "none: the estimator's gyro-bias integral and GPS aiding absorb it"),
    FaultKind("imu_saturation", "quad", "the IMU's measurement ranges shrink (a mis-set full-scale range)",
              "sensors",
              (Param("accel_range_m_s2", 19.6, "accelerometer range (each axis clips at +-)", "m/s^2",
                     min=0.1, max=1000.0),
               Param("gyro_range_rad_s", 1.0, "gyro range (each axis clips at +-)", "rad/s", min=0.01,
                     max=100.0)),
              "none"),
    FaultKind("mag_interference", "quad", "a field added to the magnetometer reading (body FLU: an onboard "
              "current or magnet)", "sensors",
              (Param("field_ut", [20.0, 0.0, 0.0], "added field (body FLU)", "uT", length=3, min=-1000.0,
                     max=1000.0),),
              "none: the heading error is bounded by the estimator's heading correction (heading_tau_s)"),
    FaultKind("baro_freeze", "quad", "the barometer repeats its last reading", "sensors", (),
              "none: the estimated altitude holds the frozen value; GPS corrects it only through the baro-bias "
              "estimate (estimator.baro_bias_tau_s)"),
    FaultKind("link_loss", "quad", "the controller stops receiving setpoints (trajectory node silent; batch "
              "runner holds the last reference)", "link", (),
              "failsafe.link: no setpoint for link.timeout_s -> hold at the present point, after link.hold_s "
              "land; resumes when setpoints return during the hold"),
])

#: the kinds each model applies
PLANT_KINDS = ("motor_loss", "esc_desync", "battery_cell_failure", "battery_resistance", "gust")
SENSOR_KINDS = ("gps_outage", "gps_jump", "imu_bias_step", "imu_saturation", "mag_interference", "baro_freeze")
IMU_KINDS = ("imu_bias_step", "imu_saturation")
LINK_KINDS = ("link_loss",)


def desync_off_window(fault: Fault, seed: int, n: int) -> tuple[float, float]:
    """(start, end) in s of the ``n``-th off window of an ``esc_desync`` fault.

    With ``random_phase`` the window's start within its period is uniform, drawn from
    ``numpy.random.default_rng((seed, fault.index, n))``: the same for every process holding the schedule.
    """
    period, off = fault["period_s"], fault["off_fraction"] * fault["period_s"]
    t0 = fault.start_s + n * period
    if fault["random_phase"]:
        t0 += float(np.random.default_rng((int(seed), fault.index, n)).random()) * (period - off)
    return t0, t0 + off


def desync_off(fault: Fault, seed: int, t_s: float) -> bool:
    """True when the ESC of an ``esc_desync`` fault gives no drive at ``t_s`` (the fault being active)."""
    if not fault.active(t_s) or fault["off_fraction"] <= 0.0:
        return False
    n = int(math.floor((t_s - fault.start_s) / fault["period_s"] + 1e-9))
    a, b = desync_off_window(fault, seed, n)
    return a - 1e-9 <= t_s < b - 1e-9


def desync_boundaries(fault: Fault, seed: int, t_end_s: float) -> list[float]:
    """Every start/end of an off window of an ``esc_desync`` fault before ``t_end_s`` (event-driven loops)."""
    out = []
    end = min(fault.end_s, t_end_s)
    n = 0
    while fault.start_s + n * fault["period_s"] < end:
        a, b = desync_off_window(fault, seed, n)
        out += [t for t in (a, b) if t < end]
        n += 1
    return out


def gust_velocity(fault: Fault, t_s: float) -> tuple:
    """Gust velocity (world ENU, m/s) of a ``gust`` fault at ``t_s``: 1 - cos rise from the start, held, and
    the mirror fall over the last ``rise_s`` of a finite fault (0 outside)."""
    if not fault.active(t_s):
        return (0.0, 0.0, 0.0)
    rise = fault["rise_s"]
    s = 1.0
    if rise > 0:
        s = min(s, _cos_ramp((t_s - fault.start_s) / rise))
        if math.isfinite(fault.end_s):
            s = min(s, _cos_ramp((fault.end_s - t_s) / rise))
    d = fault["direction_enu"]
    n = math.sqrt(sum(c * c for c in d)) or 1.0
    v = fault["speed_m_s"] * s / n
    return (v * d[0], v * d[1], v * d[2])


def _cos_ramp(x: float) -> float:
    return 1.0 if x >= 1.0 else 0.0 if x <= 0.0 else 0.5 * (1.0 - math.cos(math.pi * x))


def gust_ramping(fault: Fault, t_s: float) -> bool:
    """True while a ``gust`` changes at ``t_s`` (its rise or fall): an event-driven loop steps it every step."""
    if not fault.active(t_s) or fault["rise_s"] <= 0:
        return False
    return t_s < fault.start_s + fault["rise_s"] - 1e-9 or (math.isfinite(fault.end_s)
                                                            and t_s >= fault.end_s - fault["rise_s"] - 1e-9)


def plant_factors(schedule, seed: int, t_s: float, cells: int) -> tuple:
    """The plant's fault factors at a step starting at ``t_s`` (layout of :data:`.plant.NO_FAULTS`): thrust,
    drag torque and drive per rotor, then the pack's OCV and resistance factors (``cells`` in the pack).
    Several faults of one kind multiply."""
    f = [1.0] * 14
    for fault in schedule.active(t_s, *PLANT_KINDS):
        if fault.kind == "motor_loss":
            f[fault["rotor"]] *= fault["thrust_factor"]
            f[4 + fault["rotor"]] *= fault["torque_factor"]
        elif fault.kind == "esc_desync":
            if desync_off(fault, seed, t_s):
                f[8 + fault["rotor"]] = 0.0
        elif fault.kind == "battery_cell_failure":
            left = max(cells - fault["cells_lost"], 0) / cells
            f[12] *= left
            f[13] *= left      # the shorted cells' resistance leaves the series string too
        elif fault.kind == "battery_resistance":
            f[13] *= fault["resistance_factor"]
    return tuple(f)


def gust_wind(schedule, t_s: float) -> tuple:
    """Sum of the active gusts (world ENU, m/s) at ``t_s``."""
    gx = gy = gz = 0.0
    for fault in schedule.active(t_s, "gust"):
        x, y, z = gust_velocity(fault, t_s)
        gx, gy, gz = gx + x, gy + y, gz + z
    return (gx, gy, gz)


def plant_boundaries(schedule, seed: int, t_end_s: float) -> list[float]:
    """Times at which the plant's fault factors may change (fault starts/ends and every desync window edge)."""
    times = set(schedule.boundaries(*PLANT_KINDS))
    for fault in schedule.of_kind("esc_desync"):
        times.update(desync_boundaries(fault, seed, t_end_s))
    return sorted(times)
