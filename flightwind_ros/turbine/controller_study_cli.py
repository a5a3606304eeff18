"""``flightwind rosco compare|steady``: our controller against NREL ROSCO on the same simulated turbine."""
from __future__ import annotations

import sys


def register(sub, groups) -> None:
    """Add ``flightwind rosco compare`` and ``flightwind rosco steady``."""
    from flightwind_ros.cli import add_json_flag

    r = sub.add_parser("rosco", help="our turbine controller against NREL ROSCO (compiled DISCON, Bladed interface)",
                       description="Side-by-side studies of controller.type baseline and rosco (needs "
                                   "pip install --no-deps rosco).")
    rsub = r.add_subparsers(dest="rosco_command", metavar="ACTION")
    r.set_defaults(func=lambda a: (r.print_help(), 2)[1])

    c = rsub.add_parser("compare", help="both controllers on the same turbulent wind: bags + flightwind compare",
                        description="Run a turbine scenario with each controller on the identical wind, write "
                                    "each run as a bag and compare them (compare.html/json).")
    c.add_argument("--scenario", default="config/scenarios/turbine_turbulent.yaml",
                   help="turbine scenario (default %(default)s)")
    c.add_argument("--duration", type=float, default=None, metavar="S", help="simulated seconds (default: the "
                                                                               "scenario's)")
    c.add_argument("--out", default="runs/rosco_compare", metavar="DIR", help="output folder (default %(default)s)")
    add_json_flag(c)
    c.set_defaults(func=_compare)

    s = rsub.add_parser("steady", help="both controllers' steady operating points against OpenFAST's table",
                        description="Settled operating points (perturbed start, 150 s settle, 20 s mean) of both "
                                    "controllers next to OpenFAST rigid + DISCON.")
    s.add_argument("--winds", default=None, metavar="V,V,...", help="wind speeds in m/s (default: the table's)")
    s.add_argument("--schedule", default="rosco", choices=("rosco", "baseline"),
                   help="ROSCO's operating schedule (controller.rosco.schedule): its own DISCON.IN TSR tracking "
                        "and peak shaving, or the legacy baseline's speed/pitch schedule (default %(default)s)")
    add_json_flag(s)
    s.set_defaults(func=_steady)


def _compare(args) -> int:
    from flightwind_ros.cli import emit
    from flightwind_ros.core.params import ConfigError
    from flightwind_ros.turbine.controller_study import format_turbulent, turbulent_comparison

    if args.duration is not None and not args.duration > 0:
        raise ConfigError("--duration", args.duration, "simulated seconds must be > 0")
    print("[flightwind.rosco] running baseline and rosco ...", file=sys.stderr, flush=True)
    res = turbulent_comparison(args.scenario, args.out, args.duration)
    emit(args, res, lambda d: format_turbulent(d) + f"\nwrote {d['outputs'].get('compare')}")
    return 0


def _steady(args) -> int:
    from flightwind_ros.cli import emit
    from flightwind_ros.core.params import ConfigError
    from flightwind_ros.turbine.controller_study import OPENFAST_RIGID_DISCON, format_steady, steady_comparison

    winds = sorted(OPENFAST_RIGID_DISCON)
    if args.winds:
        try:
            winds = [float(x) for x in args.winds.split(",")]
        except ValueError:
            raise ConfigError("--winds", args.winds, "comma-separated wind speeds in m/s") from None
        if not all(0.5 <= v <= 40.0 for v in winds):
            raise ConfigError("--winds", args.winds, "each wind speed in [0.5, 40] m/s")
    rows = steady_comparison(winds, rosco_schedule=args.schedule)
    emit(args, {"operating_points": rows, "rosco_schedule": args.schedule}, lambda d: format_steady(d["operating_points"]))
    return 0
