"""``flightwind calibrate turbine``: fit turbine parameters to measured power (speed, pitch) vs wind."""
from __future__ import annotations

import logging

log = logging.getLogger("flightwind.calibrate")

DEFAULT_FIT = "cp_scale,drivetrain.gearbox_efficiency,copper_loss_rated_w"


def register(sub, groups) -> None:
    """Add ``calibrate turbine`` to the CLI."""
    from flightwind_ros.cli import add_json_flag, command_group

    cs = command_group(sub, groups, "calibrate", "fit model parameters to measured data",
                       "Fit model parameters to measured data (least squares, multi-start).")
    t = cs.add_parser("turbine", help="fit Cp scale, efficiencies, copper loss, ... to a measured power curve",
                      description="Fit turbine parameters to measured steady power (and rotor speed, pitch) vs "
                                  "wind with scipy.optimize.least_squares; print the fitted values with 95 % "
                                  "confidence intervals and the power error before/after at each wind speed; "
                                  "write the fitted parameter file. Measured CSV columns: wind_m_s, power_w "
                                  "[, rotor_speed_rpm | rotor_speed_rad_s] [, pitch_deg].")
    t.add_argument("--measured", required=True, help="CSV of measured bin averages")
    t.add_argument("--turbine", default=None, help="turbine.yaml of the model (default: the shipped NREL 5-MW)")
    t.add_argument("--fit", default=DEFAULT_FIT,
                   help=f"comma-separated parameters to fit: cp_scale, pitch_offset_deg, copper_loss_rated_w or "
                        f"any numeric turbine parameter (default: {DEFAULT_FIT})")
    t.add_argument("--bounds", action="append", default=[], metavar="NAME=LO:HI",
                   help="fit bounds of one parameter (default: its declared range); repeatable")
    t.add_argument("--start", action="append", default=[], metavar="NAME=VALUE",
                   help="first start of one parameter (default: the model's value); repeatable")
    t.add_argument("--starts", type=int, default=1, help="number of starts: the first + Latin-hypercube points")
    t.add_argument("--seed", type=int, default=0, help="seed of the Latin-hypercube starts")
    t.add_argument("--workers", type=int, default=0,
                   help="run the starts on a Dask LocalCluster of this many workers (the campaigns' executor; "
                        "0 = in this process)")
    t.add_argument("--scheduler", default=None, help="run the starts on this Dask scheduler (tcp://HOST:PORT)")
    t.add_argument("--sigma-power-w", type=float, default=25e3, help="power measurement std (residual weight), W")
    t.add_argument("--sigma-speed-rpm", type=float, default=0.05, help="rotor speed std, rpm")
    t.add_argument("--sigma-pitch-deg", type=float, default=0.1, help="pitch std, deg")
    t.add_argument("--out", default="calibrated_turbine.yaml", help="fitted parameter file to write")
    add_json_flag(t)
    t.set_defaults(func=_calibrate)


def _pairs(items, key: str, n: int):
    from flightwind_ros.core.params import ConfigError

    out = {}
    for it in items:
        name, sep, val = it.partition("=")
        parts = val.split(":")
        try:
            if not sep or len(parts) != n:
                raise ValueError
            out[name.strip()] = tuple(float(p) for p in parts) if n > 1 else float(parts[0])
        except ValueError:
            raise ConfigError(key, it, "expected NAME=LO:HI" if n > 1 else "expected NAME=VALUE") from None
    return out


def _calibrate(args) -> int:
    import math

    from flightwind_ros.cli import emit
    from flightwind_ros.core.params import ConfigError
    from flightwind_ros.turbine.calibration import (Sigmas, SteadyStateModel, calibrate, read_measured,
                                                    write_fitted)
    from flightwind_ros.turbine.sim import load_rotor
    from flightwind_ros.turbine.turbine_params import DEFAULT_TURBINE_FILE, load_turbine_params

    if args.starts < 1:
        raise ConfigError("--starts", args.starts, "must be >= 1")
    for key, v in (("--sigma-power-w", args.sigma_power_w), ("--sigma-speed-rpm", args.sigma_speed_rpm),
                   ("--sigma-pitch-deg", args.sigma_pitch_deg)):
        if not v > 0:
            raise ConfigError(key, v, "must be > 0")
    data = read_measured(args.measured)
    params = load_turbine_params(args.turbine)
    _, table = load_rotor(params)
    model = SteadyStateModel(params, table)
    names = [n.strip() for n in args.fit.split(",") if n.strip()]
    sig = Sigmas(args.sigma_power_w, args.sigma_speed_rpm * math.pi / 30.0, args.sigma_pitch_deg)
    client = cluster = None
    map_fn = map
    if args.workers or args.scheduler:
        from flightwind_ros.campaign.execute import make_client

        client, cluster = make_client(args.workers or None, args.scheduler)
        map_fn = lambda f, xs: client.gather(client.map(f, xs, pure=False))  # noqa: E731
    try:
        res = calibrate(model, data, names, _pairs(args.bounds, "--bounds", 2), _pairs(args.start, "--start", 1),
                        args.starts, args.seed, sig, map_fn)
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    out = write_fitted(args.out, res, args.turbine or DEFAULT_TURBINE_FILE, args.measured)
    doc = res.as_dict()
    doc["out"] = str(out)
    emit(args, doc, _text(res, out))
    return 0


def _text(res, out) -> str:
    lines = [f"fit of {len(res.names)} parameter(s) from {len(res.fits)} start(s); best cost {res.cost:.4g}", "",
             f"{'parameter':34s} {'nominal':>12s} {'fitted':>12s}   95 % confidence interval"]
    for n, a, b, (lo, hi) in zip(res.names, res.nominal, res.fitted, res.ci95):
        lines.append(f"{n:34s} {a:12.6g} {b:12.6g}   [{lo:.6g}, {hi:.6g}]")
    strong = [(res.names[i], res.names[j], res.correlation[i][j]) for i in range(len(res.names))
              for j in range(i + 1, len(res.names)) if abs(res.correlation[i][j]) > 0.95]
    for a, b, c in strong:
        lines.append(f"  note: {a} and {b} are correlated ({c:+.3f}): the data fix mostly a combination of them; "
                     "leave one out of --fit for physical values")
    if len(res.fits) > 1:
        costs = sorted(f.cost for f in res.fits)
        lines.append(f"  starts: costs {', '.join(f'{c:.4g}' for c in costs)}")
    lines += ["", f"{'wind m/s':>9s} {'error before %':>15s} {'error after %':>14s}"]
    for v, e0, e1 in zip(res.winds_m_s, res.power_error_before_pct, res.power_error_after_pct):
        lines.append(f"{v:9.2f} {e0:15.2f} {e1:14.2f}")
    lines += [f"mean |power error|: {res.mean_abs_error_before_pct:.2f} % before, "
              f"{res.mean_abs_error_after_pct:.2f} % after", f"fitted parameter file: {out}"]
    return "\n".join(lines)
