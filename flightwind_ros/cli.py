"""The ``flightwind`` command.

Subcommands are contributed by the domain packages: each module listed in
:data:`COMMAND_MODULES` exposes ``register(sub, groups)`` where ``sub`` is the
top-level subparsers object and ``groups`` maps a group name (``sim``,
``tune``) to that group's subparsers. A handler is set with
``parser.set_defaults(func=...)`` and returns an exit code (or None for 0).

Every command that prints figures takes ``--json``; :func:`emit` prints one
JSON object on stdout in that case and human text otherwise. Logs go to stderr.
"""
from __future__ import annotations

import argparse
import importlib
import logging
import sys
from typing import Callable

from flightwind_ros import __version__
from flightwind_ros.core.errors import SimulationError
from flightwind_ros.core.jsonio import to_json
from flightwind_ros.core.params import ConfigError

COMMAND_MODULES = [
    "flightwind_ros.quad.plant_cli",        # flightwind quad trim|motor|endurance|sensors|report
    "flightwind_ros.quad.sim_cli",          # flightwind sim quad, tune quad
    "flightwind_ros.turbine.bem_cli",       # flightwind bem point|surface
    "flightwind_ros.turbine.electrical_cli",  # flightwind tune grid
    "flightwind_ros.turbine.harmonics_cli",   # flightwind harmonics (switched-PWM study)
    "flightwind_ros.turbine.sim_cli",       # flightwind sim turbine, tune turbine
    "flightwind_ros.turbine.controller_study_cli",  # flightwind rosco compare|steady (ours vs NREL ROSCO)
    "flightwind_ros.graph.cli",             # flightwind run
    "flightwind_ros.analysis.cli",          # flightwind analyze|replay|compare|export
    "flightwind_ros.campaign.cli",          # flightwind campaign (Dask load-case / Monte-Carlo campaigns)
    "flightwind_ros.wind.field_cli",        # flightwind wind field (full-field turbulence box figures)
    "flightwind_ros.station.app",           # flightwind station (live web page, tuning, Foxglove)
    "flightwind_ros.turbine.calibration_cli",  # flightwind calibrate turbine (fit to measured power curve)
    "flightwind_ros.quad.optimize_cli",     # flightwind optimize quad (LQR weights under landing constraints)
    "flightwind_ros.faults_cli",            # flightwind faults list (the fault catalogue of each system)
]

GROUPS = {
    "sim": "run a closed-loop simulation without ROS, as fast as possible",
    "tune": "print loop bandwidths, margins and poles of a configuration",
}

log = logging.getLogger("flightwind")


def add_json_flag(parser: argparse.ArgumentParser) -> None:
    """Give a figure-printing command its ``--json`` flag."""
    parser.add_argument("--json", action="store_true",
                        help="print one JSON object on stdout instead of text (logs stay on stderr)")


def emit(args: argparse.Namespace, result: dict, text: str | Callable[[dict], str]) -> None:
    """Print ``result`` as JSON when ``args.json`` is set, else ``text`` (a string or a formatter)."""
    if getattr(args, "json", False):
        sys.stdout.write(to_json(result) + "\n")
    else:
        sys.stdout.write((text(result) if callable(text) else text).rstrip("\n") + "\n")
    sys.stdout.flush()


def command_group(sub, groups: dict, name: str, help_text: str, description: str | None = None):
    """A ``flightwind NAME SYSTEM ...`` command (``sim quad``, ``optimize quad``): its SYSTEM sub-parsers,
    created once and kept in ``groups``; the bare command prints its help and exits 2."""
    if name not in groups:
        gp = sub.add_parser(name, help=help_text, description=description or help_text)
        groups[name] = gp.add_subparsers(dest="target", metavar="SYSTEM")
        gp.set_defaults(func=lambda a, _gp=gp: (_gp.print_help(), 2)[1])
    return groups[name]


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser with every available subcommand."""
    parser = argparse.ArgumentParser(
        prog="flightwind",
        description=(
            "Quadrotor flight-control and wind-turbine simulation: batch runs without ROS "
            "(sim), the ROS 2 node graph recorded to a rosbag2 bag (run), and bag analysis "
            "(analyze, compare, export, replay)."),
        epilog="Each subcommand has its own --help. Figures go to stdout (--json for one JSON object), logs to stderr.",
    )
    parser.add_argument("--version", action="version", version=f"flightwind_ros {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging on stderr")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    groups = {}
    for name, help_text in GROUPS.items():
        command_group(sub, groups, name, help_text)
    demo = sub.add_parser("demo", help="the main job: default scenario, recorded to a bag, with its report",
                          description="Run the default scenario (recorded to a bag) and write its report.")
    demo.add_argument("--out", default=None,
                      help="output folder for the bag, run files and report (default: runs/demo-<date>-<time>)")
    demo.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the scenario's)")
    add_json_flag(demo)
    demo.set_defaults(func=_demo)
    for modname in COMMAND_MODULES:
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as exc:
            if exc.name == modname:
                continue  # that domain has no commands yet
            raise
        mod.register(sub, groups)
    return parser


def _demo(args: argparse.Namespace) -> int:
    demo = None
    for modname in ("flightwind_ros.graph.cli", "flightwind_ros.quad.plant_cli"):
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as exc:
            if exc.name == modname:
                continue
            raise
        demo = getattr(mod, "demo", None)
        if demo is not None:
            break
    if demo is None:
        log.error("nothing to run yet")
        return 1
    return demo(args)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``flightwind`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="[%(name)s] %(levelname)s: %(message)s", stream=sys.stderr)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        rc = args.func(args)
    except ConfigError as exc:
        print(f"flightwind: configuration error: {exc}", file=sys.stderr)
        return 2
    except SimulationError as exc:
        print(f"flightwind: simulation stopped: {exc}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print("flightwind: interrupted", file=sys.stderr)
        return 130
    return int(rc or 0)


if __name__ == "__main__":
    sys.exit(main())
