"""Our controller against NREL ROSCO on the same simulated NREL 5-MW: turbulent wind and steady operating points.

* :func:`turbulent_comparison`: one turbine scenario run twice, ``controller.type`` baseline and rosco,
  on the identical wind record (same seed); each run becomes a rosbag2 bag on the graph's topics
  (:func:`~flightwind_ros.analysis.series_to_bag.write_runner_bag`) and the two bags go through
  ``flightwind compare`` (:func:`~flightwind_ros.analysis.analyze.compare_bags`: compare.html/json with
  every metric side by side). The headline figures: mean electrical power, rotor-speed regulation
  (std, max), pitch activity (std, mean |rate|), tower-base and LSS shaft-torque damage-equivalent
  loads (rainflow, Wöhler m = 4, 1 Hz equivalent cycles).
* :func:`steady_comparison`: both controllers' settled operating points (perturbed start, settle,
  average, as ``power_curve``) against the published OpenFAST table :data:`OPENFAST_RIGID_DISCON`.

[OF] E. Branlard, welib ``data/NREL5MW/NREL5MW_Oper_Onshore_Rigid_Discon.csv``: OpenFAST, NREL 5-MW
     onshore, rigid structure, baseline DISCON, slowly stepped steady wind.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from flightwind_ros.analysis import turbine_metrics as tm

#: wind m/s -> (rotor rpm, pitch deg, electrical power kW) [OF]
OPENFAST_RIGID_DISCON = {4: (7.1509, 0.0, 156.48), 6: (7.8777, 0.0, 686.51), 8: (8.9983, 0.0, 1681.27),
                         10: (11.2718, 0.0, 3304.77), 11: (11.8609, 0.0, 4413.66), 12: (12.1, 3.0565, 5000.0),
                         14: (12.1, 8.1264, 5000.0), 16: (12.1, 11.6282, 5000.0), 20: (12.1, 17.0944, 5000.0),
                         25: (12.1003, 23.0499, 5000.0)}
CONTROLLERS = ("baseline", "rosco")
DEL_WOHLER_M = 4.0


def headline_metrics(series: dict, metrics: dict) -> dict:
    """The study's figures of one run (SI; rpm and deg where the key says so)."""
    t = series["t_s"]
    dur = max(float(t[-1] - t[0]), 1.0)
    dt = float(np.median(np.diff(t)))
    pitch_deg = np.degrees(series["pitch_rad"])
    return {"power_elec_mean_w": metrics["power_elec_w"]["mean"],
            "rotor_speed_std_rpm": metrics["rotor_speed_rpm"]["std"],
            "rotor_speed_max_rpm": metrics["rotor_speed_rpm"]["max"],
            "pitch_std_deg": float(np.std(pitch_deg)),
            "pitch_rate_mean_abs_deg_s": float(np.mean(np.abs(np.diff(pitch_deg)))) / dt,
            "tower_base_del_nm": tm.damage_equivalent_load(series["tower_base_moment_nm"], DEL_WOHLER_M, dur),
            "shaft_torque_del_nm": tm.damage_equivalent_load(series["shaft_torque_nm"], DEL_WOHLER_M, dur),
            "gen_torque_std_nm": float(np.std(series["gen_torque_nm"]))}


def _run(scenario_file, controller: str, duration_s: float | None):
    from flightwind_ros.turbine.scenario import load_scenario
    from flightwind_ros.turbine.sim import run_scenario

    sc = load_scenario(scenario_file)
    sc.scenario["controller_type"] = controller
    m = run_scenario(sc, duration_s=duration_s)
    return m, m.pop("_series")


def turbulent_comparison(scenario_file, out_dir, duration_s: float | None = None, bags: bool = True) -> dict:
    """Run ``scenario_file`` with each controller on the same wind; bags + ``flightwind compare`` in ``out_dir``.

    ``bags=False`` (or no ``out_dir``): the headline figures only.

    Returns ``{"runs": {controller: headline}, "difference_percent": {...}, "outputs": {...}}``.
    """
    from flightwind_ros.analysis.series_to_bag import write_runner_bag
    from flightwind_ros.turbine.sim import load_rotor
    from flightwind_ros.turbine.turbine_params import load_turbine_params

    out = Path(out_dir) if out_dir is not None else None
    bags = bags and out is not None
    if bags:
        out.mkdir(parents=True, exist_ok=True)
    runs, bag_paths = {}, []
    for ctrl in CONTROLLERS:
        m, s = _run(scenario_file, ctrl, duration_s)
        runs[ctrl] = headline_metrics(s, m)
        if bags:
            rotor, _ = load_rotor(load_turbine_params(m["turbine_file"]))
            info = {"scenario": {"name": f"{m['scenario']}_{ctrl}", "controller_type": ctrl},
                    "nodes": {"turbine_plant": {"rotor_radius_m": rotor.radius_m, "rho_kg_m3": rotor.rho}}}
            bag_paths.append(str(write_runner_bag(out / f"{ctrl}_bag", turbine_series=s, run_info=info)))
    base, rosco = runs["baseline"], runs["rosco"]
    diff = {k: 100.0 * (rosco[k] - base[k]) / base[k] if base[k] else float("nan") for k in base}
    res = {"scenario": str(scenario_file), "duration_s": duration_s, "runs": runs, "difference_percent": diff,
           "del_wohler_m": DEL_WOHLER_M, "outputs": {"bags": bag_paths}}
    if bags:
        from flightwind_ros.analysis.analyze import compare_bags

        compare_bags(bag_paths, out / "compare", progress=False)
        res["outputs"]["compare"] = str(out / "compare")
    return res


def steady_comparison(winds_m_s=tuple(sorted(OPENFAST_RIGID_DISCON)), settle_s: float = 150.0,
                      average_s: float = 20.0, turbine_file=None, rosco_schedule: str = "rosco") -> list[dict]:
    """Both controllers' steady operating points next to [OF] (rows per wind speed; rpm, deg, W);
    ``rosco_schedule`` is ROSCO's ``controller.rosco.schedule`` (``rosco`` or ``baseline``)."""
    from flightwind_ros.turbine.sim import load_rotor, power_curve
    from flightwind_ros.turbine.turbine_params import load_turbine_params

    curves = {}
    for ctrl in CONTROLLERS:
        over = {"controller.type": ctrl}
        if ctrl == "rosco":
            over["controller.rosco.schedule"] = rosco_schedule
        params = load_turbine_params(turbine_file, over)
        rotor, table = load_rotor(params)
        rows, _ = power_curve(params, table, [float(v) for v in winds_m_s], settle_s, average_s,
                              rotor_radius_m=rotor.radius_m, air_density=rotor.rho)
        curves[ctrl] = {r["wind_m_s"]: r for r in rows}
    out = []
    for v in winds_m_s:
        row = {"wind_m_s": float(v)}
        ref = OPENFAST_RIGID_DISCON.get(int(v)) if float(v).is_integer() else None
        if ref:
            row.update(openfast_rpm=ref[0], openfast_pitch_deg=ref[1], openfast_power_w=ref[2] * 1e3)
        for ctrl in CONTROLLERS:
            r = curves[ctrl][float(v)]
            row.update({f"{ctrl}_rpm": r["rotor_rpm"], f"{ctrl}_pitch_deg": r["pitch_deg"],
                        f"{ctrl}_power_w": r["power_elec_w"]})
            if ref:
                row[f"{ctrl}_rpm_error_percent"] = 100.0 * (r["rotor_rpm"] / ref[0] - 1.0)
                row[f"{ctrl}_pitch_error_deg"] = r["pitch_deg"] - ref[1]
        out.append(row)
    return out


def format_turbulent(res: dict) -> str:
    """Text table of :func:`turbulent_comparison`."""
    lines = [f"{'metric':<28}{'baseline':>14}{'rosco':>14}{'diff %':>9}"]
    for k, b in res["runs"]["baseline"].items():
        r = res["runs"]["rosco"][k]
        lines.append(f"{k:<28}{b:>14.5g}{r:>14.5g}{res['difference_percent'][k]:>9.1f}")
    return "\n".join(lines)


def format_steady(rows: list[dict]) -> str:
    """Text table of :func:`steady_comparison`."""
    lines = [f"{'V m/s':>6} {'rpm OF':>8} {'base':>8} {'rosco':>8} {'pitch OF':>9} {'base':>7} {'rosco':>7} "
             f"{'P base MW':>10} {'P rosco MW':>11}"]
    for r in rows:
        of_rpm = f"{r['openfast_rpm']:.3f}" if "openfast_rpm" in r else "-"
        of_p = f"{r['openfast_pitch_deg']:.2f}" if "openfast_pitch_deg" in r else "-"
        lines.append(f"{r['wind_m_s']:>6.1f} {of_rpm:>8} {r['baseline_rpm']:>8.3f} {r['rosco_rpm']:>8.3f} "
                     f"{of_p:>9} {r['baseline_pitch_deg']:>7.2f} {r['rosco_pitch_deg']:>7.2f} "
                     f"{r['baseline_power_w'] / 1e6:>10.3f} {r['rosco_power_w'] / 1e6:>11.3f}")
    return "\n".join(lines)

