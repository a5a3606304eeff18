"""``flightwind faults list``: the fault catalogue of each system, with every fault's parameters, units,
allowed ranges, which model applies it and what the protection or failsafe does about it."""
from __future__ import annotations

import argparse
import logging

from flightwind_ros.cli import add_json_flag, emit

log = logging.getLogger("flightwind.faults")

SYSTEMS = ("quad", "turbine")


def register(sub, groups) -> None:
    gp = sub.add_parser("faults", help="the fault catalogue (what a scenario's faults: list may declare)",
                        description="Fault injection: the catalogue of each system (docs/faults.md).")
    fsub = gp.add_subparsers(dest="faults_command", metavar="COMMAND")
    gp.set_defaults(func=lambda a, _gp=gp: (_gp.print_help(), 2)[1])
    p = fsub.add_parser("list", help="every fault kind with its parameters, units, allowed ranges and response",
                        description="Print the fault catalogue: per kind its parameters (start_s and duration_s "
                                    "are common to all), units, defaults, allowed ranges and the response.")
    p.add_argument("--system", choices=SYSTEMS, default=None, help="one system only (default: both)")
    add_json_flag(p)
    p.set_defaults(func=_list)


def catalogue_rows(systems=SYSTEMS) -> list[dict]:
    """:meth:`~flightwind_ros.core.faults.FaultCatalogue.rows` of each system's catalogue."""
    from flightwind_ros.nodes.fault_hooks import fault_catalogue

    rows = []
    for system in systems:
        rows += fault_catalogue(system).rows()
    return rows


def catalogue_text(rows: list[dict]) -> str:
    """The catalogue as an aligned text table, one block per fault kind."""
    lines = []
    for r in rows:
        lines.append(f"{r['system']} {r['kind']}  (applied in {r['applies_in']}): {r['summary']}")
        if r["response"]:
            lines.append(f"    response: {r['response']}")
        table = [(p["name"], "" if p["default"] is None else str(p["default"]), p["unit"] or "-",
                  p["allowed"].removeprefix("expected ").replace(f", unit {p['unit']}", ""), p["description"])
                 for p in r["params"]]
        widths = [max(len(row[i]) for row in table + [("parameter", "default", "unit", "allowed", "")])
                  for i in range(4)]
        head = ("parameter", "default", "unit", "allowed")
        lines.append("    " + "  ".join(h.ljust(w) for h, w in zip(head, widths)) + "  description")
        for row in table:
            lines.append("    " + "  ".join(c.ljust(w) for c, w in zip(row[:4], widths)) + "  " + row[4])
        lines.append("")
    return "\n".join(lines) if lines else "no fault kind"


def _list(args: argparse.Namespace) -> int:
    rows = catalogue_rows((args.system,) if args.system else SYSTEMS)
    emit(args, {"faults": rows}, lambda res: catalogue_text(res["faults"]))
    return 0
