"""``flightwind quad trim|motor|endurance|sensors|report``: figures of the quadrotor plant.

Each command compares the analytic (static) prediction with a simulation of the plant:
hover trim, motor step time constant, thrust margin, hover endurance with and without the
seed's payload (1.8 kg pump, 0.05 m CG offset) and the sensor noise figures.
``demo(args)`` (the main job until the ROS graph exists) prints the ``report``.
"""
from __future__ import annotations

import logging
import math
import sys
import time

import numpy as np

from flightwind_ros.cli import add_json_flag, emit
from flightwind_ros.core.params import ConfigError
from flightwind_ros.quad.endurance import endurance_analytic
from flightwind_ros.quad.plant import QuadrotorPlant
from flightwind_ros.quad.vehicle import SEED_PUMP_PAYLOAD, Vehicle, load_vehicle, resolve_vehicle_path

log = logging.getLogger("flightwind.quad")


def _vehicle(args, payload: bool | None = None) -> Vehicle:
    path = resolve_vehicle_path(getattr(args, "vehicle", None))
    use = getattr(args, "payload", False) if payload is None else payload
    return load_vehicle(path, overrides=SEED_PUMP_PAYLOAD if use else None)


# ----------------------------------------------------------------------------- figures
def trim_figures(v: Vehicle) -> dict:
    """Hover trim: analytic (static inverse with battery sag) vs simulated steady state."""
    a = v.hover_trim()
    p = QuadrotorPlant(v)
    p.reset((0.0, 0.0, 100.0), on_ground=False, rotor_speed_rad_s=(0.0,) * 4)
    p.run(a["throttle"], 2.0)
    s = v.hover_trim(soc=p.battery_soc)  # the analytic figures at the (slightly drained) simulated pack
    w_static = v.steady_omega(a["throttle"], p.battery_voltage_v)  # static inverse at the simulated voltage
    acc = p.derivative()[3:6]
    return {
        "vehicle": v.name, "mass_kg": v.total_mass_kg,
        "analytic": {"throttle": a["throttle"], "omega_rad_s": a["omega_rad_s"], "rpm": a["omega_rad_s"] * 30 / math.pi,
                     "motor_current_a": a["motor_current_a"], "battery_current_a": a["battery_current_a"],
                     "battery_voltage_v": a["battery_voltage_v"], "electrical_power_w": a["electrical_power_w"]},
        "simulated": {"after_s": 2.0, "soc": p.battery_soc, "omega_rad_s": p.rotor_speed_rad_s, "battery_current_a": p.battery_current_a,
                      "battery_voltage_v": p.battery_voltage_v, "vertical_accel_m_s2": float(acc[2]),
                      "omega_rel_error": float(np.max(np.abs(p.rotor_speed_rad_s / w_static - 1))),
                      "thrust_over_weight": float(v.thrust_from_omega(p.rotor_speed_rad_s).sum() / v.weight_n),
                      "current_rel_error": float(p.battery_current_a / s["battery_current_a"] - 1)},
    }


def motor_figures(v: Vehicle, u0: float = 0.5, du: float = 0.02) -> dict:
    """Small throttle step: predicted linearised τ vs the measured 63.2 % rise time (battery sag included)."""
    out = {"vehicle": v.name, "throttle_step": [u0, u0 + du]}
    for dt in (1e-4, v.plant_dt_s):
        p = QuadrotorPlant(v, dt_s=dt)
        vb = v.pack_ocv(1.0)
        # settle at u0 first (including sag), then step
        p.reset((0.0, 0.0, 1000.0), on_ground=False, rotor_speed_rad_s=(v.steady_omega(u0, vb),) * 4)
        p.run([u0] * 4, 0.5)
        w0 = p.rotor_speed_rad_s[0]
        t0 = p.t_s
        probe = QuadrotorPlant(v, dt_s=dt)
        probe.set_state(p.state)
        probe.run([u0 + du] * 4, 1.0)
        w1 = probe.rotor_speed_rad_s[0]
        target = w0 + (1 - math.exp(-1)) * (w1 - w0)
        prev = (p.t_s, w0)
        while True:
            p.step([u0 + du] * 4)
            w = p.rotor_speed_rad_s[0]
            if w >= target:
                tau = prev[0] + (target - prev[1]) / (w - prev[1]) * (p.t_s - prev[0]) - t0
                break
            prev = (p.t_s, w)
        key = "measured_dt_%gs" % dt
        out[key] = {"tau_s": tau, "omega0_rad_s": w0, "omega1_rad_s": w1}
    wm = 0.5 * (out["measured_dt_0.0001s"]["omega0_rad_s"] + out["measured_dt_0.0001s"]["omega1_rad_s"])
    out["predicted_tau_s"] = v.motor_time_constant_s(wm, throttle=u0 + 0.5 * du)
    out["predicted_tau_stiff_supply_s"] = v.motor_time_constant_s(wm)
    out["formula"] = "tau = J / (Kt*Ke/(R + 4 u^2 R_batt) + 2*kq*omega)"
    ht = v.hover_trim()
    out["hover_tau_s"] = v.motor_time_constant_s(float(np.mean(ht["omega_rad_s"])), throttle=float(np.mean(ht["throttle"])))
    return out


def thrust_figures(v: Vehicle) -> dict:
    """Thrust margin at the nominal, full and reserve pack voltage."""
    res = {}
    for label, vb in (("nominal", v.nominal_voltage_v), ("full", v.pack_ocv(1.0)),
                      ("reserve", v.pack_ocv(v.params["battery.reserve_soc"]))):
        t = 4 * v.max_thrust_per_rotor_n(vb)
        res[label] = {"battery_v": vb, "max_thrust_n": t, "thrust_to_weight": t / v.weight_n,
                      "hover_throttle": v.hover_throttle(vb)}
    return {"vehicle": v.name, "mass_kg": v.total_mass_kg, "weight_n": v.weight_n, **res}


def _hover_hold(v: Vehicle, z_ref: float, dt_s: float):
    """A minimal hover holder for the endurance run (not the product's controller): altitude PI on a
    re-trimmed throttle and attitude PD (ωn = 10 rad/s) through the inverse of the rotor geometry."""
    om = v.omega_from_thrust(v.hover_rotor_thrusts_n())
    r, sp, kappa = v.rotor_positions_m, v.rotor_spin, v.torque_per_thrust_m
    alloc_inv = np.linalg.inv(np.vstack([np.ones(4), r[:, 1], -r[:, 0], -sp * kappa]))
    I = v.inertia_kg_m2
    kp, kd = I * 100.0, I * 2 * 0.8 * 10.0
    state = {"integ": 0.0, "ff": None, "slope": None, "k": 0}

    def control(p: QuadrotorPlant):
        if state["k"] % 10 == 0:  # re-trim the feed-forward to the sagging battery every 10 steps
            vb = p.battery_voltage_v
            state["ff"] = v.throttle_for_omega(om, vb)
            du = 1e-3
            t_hi = v.thrust_from_omega(v.steady_omega(state["ff"] + du, vb))
            state["slope"] = (t_hi - v.thrust_from_omega(v.steady_omega(state["ff"], vb))) / du
        state["k"] += 1
        s = p.state_tuple
        ez = z_ref - s[2]
        state["integ"] += ez * dt_s
        sgn = 1.0 if s[6] >= 0 else -1.0
        e = 2.0 * sgn * np.array(s[7:10])
        w = np.array(s[10:13])
        tau = -kp @ e - kd @ w
        d_thrust = alloc_inv @ np.array([v.total_mass_kg * (2.0 * ez + 0.2 * state["integ"] - 2.5 * s[5]),
                                         tau[0], tau[1], tau[2]])
        return state["ff"] + d_thrust / state["slope"]

    return control


def endurance_simulated(v: Vehicle, dt_s: float = 0.01, progress: bool = True) -> dict:
    """Hover the plant until the reserve SoC (dt 10 ms: the run spans the battery's time scale)."""
    p = QuadrotorPlant(v, dt_s=dt_s)
    p.reset((0.0, 0.0, 20.0), on_ground=False)
    control = _hover_hold(v, 20.0, dt_s)
    reserve = v.params["battery.reserve_soc"]
    last, t_wall = -60.0, time.time()
    n = 0
    stop = "reserve_soc reached"
    min_v = math.inf
    while p.battery_soc > reserve:
        u = control(p)
        if np.max(u) > 1.0:
            stop = "hover throttle exceeds 1 (voltage sag)"
            break
        p.step(u)
        n += 1
        if n % 100 == 0:
            min_v = min(min_v, p.battery_voltage_v)
        if progress and p.t_s - last >= 60.0:
            last = p.t_s
            print(f"\r[endurance {v.name}] t = {p.t_s / 60:5.1f} min  SoC = {p.battery_soc:5.3f}  "
                  f"V = {p.battery_voltage_v:5.2f} V  I = {p.battery_current_a:5.1f} A", end="", file=sys.stderr, flush=True)
        if p.t_s > 4 * 3600:
            stop = "time limit"
            break
    if progress:
        print(f"\r[endurance {v.name}] done: {p.t_s / 60:.1f} min simulated in {time.time() - t_wall:.1f} s"
              + " " * 20, file=sys.stderr, flush=True)
    return {"minutes": p.t_s / 60, "end_soc": p.battery_soc, "min_voltage_v": min_v, "stop": stop,
            "altitude_error_m": float(20.0 - p.position_m[2]), "tilt_deg": float(np.degrees(
                2 * np.arcsin(min(1.0, np.linalg.norm(p.quaternion_wxyz[1:3]))))), "dt_s": dt_s, "steps": n}


def endurance_figures(args, simulate: bool = True) -> dict:
    """Hover endurance of the vehicle without payload and with the seed's pump payload."""
    path = resolve_vehicle_path(getattr(args, "vehicle", None))
    rows = {}
    cases = [("without_payload", {"payload.mass_kg": 0.0}), ("with_seed_pump", SEED_PUMP_PAYLOAD)]
    for label, over in cases:
        try:
            v = load_vehicle(path, overrides=over)
        except ConfigError as exc:
            rows[label] = {"feasible": False, "reason": exc.allowed}
            continue
        row = {"feasible": True, "vehicle": v.name, "mass_kg": v.total_mass_kg,
               "hover_power_w": v.hover_trim()["electrical_power_w"], "analytic": endurance_analytic(v)}
        if simulate:
            row["simulated"] = endurance_simulated(v)
        rows[label] = row
    if not rows["with_seed_pump"]["feasible"] and getattr(args, "vehicle", None) in (None, "f450", "f450.yaml"):
        v = load_vehicle(resolve_vehicle_path("f450_pump"))
        row = {"feasible": True, "vehicle": v.name, "mass_kg": v.total_mass_kg,
               "note": "F450 with 10 in props (config/vehicles/f450_pump.yaml) carrying the pump",
               "hover_power_w": v.hover_trim()["electrical_power_w"], "analytic": endurance_analytic(v)}
        if simulate:
            row["simulated"] = endurance_simulated(v)
        rows["with_seed_pump_10in_props"] = row
    return rows


def sensor_figures(v: Vehicle, seed: int = 0) -> dict:
    """Noise figures recovered from simulated sensor output vs the configured values."""
    import allantools

    from flightwind_ros.quad.gps import Gps
    from flightwind_ros.quad.baro import Barometer
    from flightwind_ros.quad.imu import Imu, allan_model_fit
    from flightwind_ros.quad.magnetometer import Magnetometer

    P = v.params
    ss = np.random.SeedSequence(seed).spawn(4)
    imu = Imu(v, np.random.default_rng(ss[0]))
    out = {"vehicle": v.name, "imu": {}}
    for inst, unit in (("gyroscope", "rad/s"), ("accelerometer", "m/s^2")):
        tc = P[f"imu.{inst}_bias_correlation_time_s"]
        dt = tc / 25.0          # densities are continuous-time: a coarse dt keeps a 2000 T_c record cheap
        n = 2000 * 25
        y = imu.noise_series(n, inst, dt_s=dt)
        taus = np.logspace(math.log10(2 * dt), math.log10(n * dt / 8), 30)
        fits = []
        for k in range(3):
            tt, ad, _, _ = allantools.oadev(y[:, k], rate=1 / dt, data_type="freq", taus=taus)
            fits.append(allan_model_fit(tt, ad, None, tc))
        N, B, K = np.mean(fits, axis=0)
        out["imu"][inst] = {"noise_density": {"configured": P[f"imu.{inst}_noise_density"], "allan_fit": N},
                            "bias_instability": {"configured": P[f"imu.{inst}_bias_instability"], "allan_fit": B},
                            "random_walk": {"configured": P[f"imu.{inst}_random_walk"], "allan_fit": K},
                            "unit": unit, "series_s": n * dt}
    gps = Gps(v, np.random.default_rng(ss[1]))
    for k in range(2000):
        t = k * gps.period_s
        gps.measure(t, (0.0, 0.0, 10.0), (0.0, 0.0, 0.0))
    fixes = gps.poll(math.inf)
    vel = np.array([f.velocity_enu_m_s for f in fixes])
    step = np.diff([f.position_enu_m for f in fixes], axis=0) / gps.period_s
    # the position error is correlated over ~hours: its sigma shows across receivers, not in one short record
    pos = []
    for s in np.random.SeedSequence(int(ss[1].generate_state(1)[0])).spawn(1000):
        g = Gps(v, np.random.default_rng(s))
        g.measure(0.0, (0.0, 0.0, 10.0), (0.0, 0.0, 0.0))
        pos.append(g.poll(math.inf)[0].position_enu_m)
    pos = np.array(pos)
    out["gps"] = {"rate_hz": P["gps.rate_hz"], "latency_s": {"configured": P["gps.latency_s"],
                                                            "measured": fixes[0].t_delivered_s - fixes[0].t_measured_s},
                  "horizontal_sigma_m": {"configured": P["gps.horizontal_noise_m"], "measured": float(pos[:, :2].std())},
                  "vertical_sigma_m": {"configured": P["gps.vertical_noise_m"], "measured": float(pos[:, 2].std())},
                  "velocity_sigma_m_s": {"configured": P["gps.velocity_noise_m_s"], "measured": float(vel.std())},
                  "fix_difference_rms_m_s": float(np.sqrt(np.mean(step[:, :2] ** 2)))}
    baro = Barometer(v, np.random.default_rng(ss[2]))
    alt = np.array([baro.measure(10.0)[1] for _ in range(int(P["baro.rate_hz"] * 10))])
    out["baro"] = {"noise_pa": P["baro.noise_pa"], "altitude_sigma_10s_m": float(alt.std()),
                   "altitude_mean_10s_m": float(alt.mean())}
    mag = Magnetometer(v, np.random.default_rng(ss[3]))
    m = np.array([mag.measure(np.eye(3)) for _ in range(2000)]) * 1e6
    from flightwind_ros.quad.magnetometer import field_elements

    out["mag"] = {"field_model": mag.field_model, "field_enu_ut": mag.field_world_t * 1e6,
                  **field_elements(mag.field_world_t),
                  "noise_ut": {"configured": P["mag.noise_ut"], "measured": float(m.std(axis=0).mean())}}
    return out


# ----------------------------------------------------------------------------- text output
def p_soc(r):
    return r["simulated"]["soc"]


def _fmt_trim(r):
    a, s = r["analytic"], r["simulated"]
    return (f"hover trim  {r['vehicle']}  (mass {r['mass_kg']:.3f} kg)\n"
            f"  analytic : throttle {np.round(a['throttle'], 4).tolist()}  omega {np.round(a['omega_rad_s'], 1).tolist()} rad/s"
            f"  ({np.round(a['rpm'], 0).tolist()} rpm)\n"
            f"             battery {a['battery_current_a']:.2f} A at {a['battery_voltage_v']:.3f} V"
            f" = {a['electrical_power_w']:.1f} W, motor current {np.round(a['motor_current_a'], 2).tolist()} A\n"
            f"  simulated: omega {np.round(s['omega_rad_s'], 1).tolist()} rad/s after {s['after_s']} s,"
            f" battery {s['battery_current_a']:.2f} A at {s['battery_voltage_v']:.3f} V\n"
            f"             omega vs static inverse at that voltage {s['omega_rel_error']:.1e}, current"
            f" {s['current_rel_error']:.1e}; thrust/weight {s['thrust_over_weight']:.5f}"
            f" (pack drained {1 - p_soc(r):.4f} in 2 s)")


def _fmt_motor(r):
    lines = [f"motor step {r['throttle_step']}  {r['vehicle']}",
             f"  predicted tau {r['predicted_tau_s'] * 1e3:.2f} ms   ({r['formula']}; "
             f"{r['predicted_tau_stiff_supply_s'] * 1e3:.2f} ms without battery sag)"]
    for k, m in r.items():
        if k.startswith("measured"):
            lines.append(f"  {k}: tau {m['tau_s'] * 1e3:.2f} ms  (omega {m['omega0_rad_s']:.1f} -> {m['omega1_rad_s']:.1f} rad/s)")
    lines.append(f"  at hover: tau {r['hover_tau_s'] * 1e3:.2f} ms")
    return "\n".join(lines)


def _fmt_thrust(r):
    lines = [f"thrust margin  {r['vehicle']}  weight {r['weight_n']:.2f} N"]
    for k in ("nominal", "full", "reserve"):
        x = r[k]
        lines.append(f"  {k:8s} {x['battery_v']:6.2f} V: max thrust {x['max_thrust_n']:6.2f} N, "
                     f"T/W {x['thrust_to_weight']:.2f}, hover throttle {x['hover_throttle']:.3f}")
    return "\n".join(lines)


def _fmt_endurance(rows):
    lines = ["hover endurance (to reserve SoC)"]
    for label, r in rows.items():
        if not r["feasible"]:
            lines.append(f"  {label:26s}: cannot hover - {r['reason']}")
            continue
        s = r.get("simulated")
        sim = f", simulated {s['minutes']:.1f} min ({s['stop']})" if s else ""
        lines.append(f"  {label:26s}: {r['vehicle']} {r['mass_kg']:.2f} kg, {r['hover_power_w']:.0f} W:"
                     f" analytic {r['analytic']['minutes']:.1f} min{sim}")
    return "\n".join(lines)


def _fmt_sensors(r):
    lines = [f"sensors  {r['vehicle']}"]
    for inst, x in r["imu"].items():
        lines.append(f"  {inst:13s} noise density {x['noise_density']['configured']:.3e} -> Allan {x['noise_density']['allan_fit']:.3e};"
                     f" bias instability {x['bias_instability']['configured']:.3e} -> {x['bias_instability']['allan_fit']:.3e} {x['unit']}"
                     f"  ({x['series_s'] / 3600:.1f} h series)")
    g = r["gps"]
    lines.append(f"  gps {g['rate_hz']:g} Hz: latency {g['latency_s']['measured']:.3f} s (configured {g['latency_s']['configured']}),"
                 f" horizontal sigma {g['horizontal_sigma_m']['measured']:.3f} m (configured {g['horizontal_sigma_m']['configured']}),"
                 f" velocity sigma {g['velocity_sigma_m_s']['measured']:.3f} m/s,"
                 f" fix-to-fix position change {g['fix_difference_rms_m_s']:.3f} m/s RMS")
    lines.append(f"  baro: altitude sigma {r['baro']['altitude_sigma_10s_m']:.3f} m over 10 s")
    mg = r["mag"]
    lines.append(f"  mag : {mg['field_model']} field ENU {np.round(mg['field_enu_ut'], 2).tolist()} uT "
                 f"(F {mg['intensity_ut']:.1f} uT, D {mg['declination_deg']:+.1f} deg, I {mg['inclination_deg']:.1f} deg), "
                 f"noise {mg['noise_ut']['measured']:.3f} uT")
    return "\n".join(lines)


# ----------------------------------------------------------------------------- handlers
def cmd_trim(args):
    emit(args, trim_figures(_vehicle(args)), _fmt_trim)


def cmd_motor(args):
    emit(args, motor_figures(_vehicle(args)), _fmt_motor)


def cmd_endurance(args):
    rows = endurance_figures(args, simulate=not args.analytic_only)
    emit(args, rows, _fmt_endurance)


def cmd_sensors(args):
    emit(args, sensor_figures(_vehicle(args), seed=args.seed), _fmt_sensors)


def report_figures(args) -> dict:
    v = _vehicle(args)
    log.info("report: trim, motor, thrust, endurance, sensors for %s", v.name)
    return {"vehicle": v.name, "source": v.source, "plant_dt_s": v.plant_dt_s,
            "trim": trim_figures(v), "motor": motor_figures(v), "thrust": thrust_figures(v),
            "endurance": endurance_figures(args, simulate=not getattr(args, "analytic_only", False)),
            "sensors": sensor_figures(v, seed=getattr(args, "seed", 0))}


def _fmt_report(r):
    return "\n\n".join([_fmt_trim(r["trim"]), _fmt_motor(r["motor"]), _fmt_thrust(r["thrust"]),
                        _fmt_endurance(r["endurance"]), _fmt_sensors(r["sensors"])])


def cmd_report(args):
    emit(args, report_figures(args), _fmt_report)


def demo(args) -> int:
    """Main job until the ROS graph exists: print the plant report (``args.json`` respected)."""
    for name, default in (("vehicle", None), ("payload", False), ("seed", 0), ("analytic_only", False)):
        if not hasattr(args, name):
            setattr(args, name, default)
    emit(args, report_figures(args), _fmt_report)
    return 0


def register(sub, groups) -> None:
    """Add ``flightwind quad ...``."""
    quad = sub.add_parser("quad", help="quadrotor plant figures: trim, motor, endurance, sensors, report",
                          description="Figures of the quadrotor plant model: analytic predictions vs simulation.")
    qs = quad.add_subparsers(dest="quad_command", metavar="FIGURES")
    quad.set_defaults(func=lambda a: (quad.print_help(), 2)[1])

    def common(p):
        p.add_argument("--vehicle", default=None,
                       help="vehicle file or shipped name (f450, f450_pump, x500; default f450)")
        p.add_argument("--payload", action="store_true",
                       help="add the seed's payload (1.8 kg pump, CG 0.05 m forward) to the vehicle")
        add_json_flag(p)

    for name, func, text in (("trim", cmd_trim, "hover trim: analytic throttle, rotor speed, currents vs simulation"),
                             ("motor", cmd_motor, "motor step response: predicted vs measured time constant"),
                             ("endurance", cmd_endurance, "hover endurance with and without the seed's payload"),
                             ("sensors", cmd_sensors, "sensor noise figures recovered from simulated output"),
                             ("report", cmd_report, "all of the above")):
        p = qs.add_parser(name, help=text, description=text)
        common(p)
        if name in ("endurance", "report"):
            p.add_argument("--analytic-only", action="store_true", help="skip the simulated endurance runs")
        if name in ("sensors", "report"):
            p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
        p.set_defaults(func=func)
    if "thrust" not in qs.choices:
        p = qs.add_parser("thrust", help="thrust margin and thrust-to-weight", description="thrust margin")
        common(p)
        p.set_defaults(func=lambda a: emit(a, thrust_figures(_vehicle(a)), _fmt_thrust))
