"""``flightwind optimize quad``: LQR weights and attitude gains searched under simulated constraints."""
from __future__ import annotations

DEFAULT_CONSTRAINTS = ("peak_vertical_accel_g<=1.5", "bandwidth_ratio>=3")


def register(sub, groups) -> None:
    """Add ``optimize quad`` to the CLI."""
    from flightwind_ros.cli import add_json_flag, command_group
    from flightwind_ros.quad.optimize import FIGURES, SEARCH_SPACE

    os_ = command_group(sub, groups, "optimize", "search controller weights under constraints evaluated by simulation",
                        "Search controller weights with a global optimiser under constraints evaluated by simulation.")
    q = os_.add_parser("quad", help="LQR weights + attitude gains on the landing scenario (differential evolution)",
                       description="Minimise one figure of a simulated scenario (default: the landing) over the "
                                   "LQR weights and attitude gains (log10 search space) with "
                                   "scipy.optimize.differential_evolution, under constraints on other figures; "
                                   "print the best weights, the improvement over the default and every "
                                   f"constraint margin; write the controller file. Figures: {', '.join(FIGURES)}.")
    q.add_argument("--scenario", default="quad_landing.yaml", help="quadrotor scenario (default: quad_landing.yaml)")
    q.add_argument("--objective", default="peak_vertical_accel_g", help="figure to minimise")
    q.add_argument("--constraint", action="append", default=None, metavar="FIGURE<=V|FIGURE>=V",
                   help=f"repeatable (default: {' and '.join(DEFAULT_CONSTRAINTS)}); 'tracking_rms_m<=+5%%' "
                        "bounds a figure relative to the default design")
    q.add_argument("--vary", default=",".join(SEARCH_SPACE),
                   help=f"comma-separated search variables (default: all of {', '.join(SEARCH_SPACE)})")
    q.add_argument("--popsize", type=int, default=4, help="population per variable (differential evolution)")
    q.add_argument("--maxiter", type=int, default=6, help="generations")
    q.add_argument("--seed", type=int, default=0, help="seed of the search (the simulations are deterministic)")
    q.add_argument("--out", default="optimized_controller.yaml", help="controller file to write")
    add_json_flag(q)
    q.set_defaults(func=_optimize)


def _constraints(texts, default_figures):
    import re

    from flightwind_ros.quad.optimize import Constraint

    out = []
    for t in texts:
        m = re.fullmatch(r"\s*([a-z_0-9]+)\s*(<=|>=)\s*([-+]?[0-9.]+)%\s*", t)
        if m and m.group(1) in default_figures:   # relative to the default: tracking_rms_m<=+5%
            base = default_figures[m.group(1)]
            out.append(Constraint(m.group(1), m.group(2), base * (1.0 + float(m.group(3)) / 100.0)))
        else:
            out.append(Constraint.parse(t))
    return out


def _optimize(args) -> int:
    from flightwind_ros.cli import emit
    from flightwind_ros.quad.optimize import LandingEvaluator, optimize, write_controller

    ev = LandingEvaluator(args.scenario)
    cons = _constraints(args.constraint or DEFAULT_CONSTRAINTS, ev.figures({}))
    res = optimize(ev, args.objective, cons, [v.strip() for v in args.vary.split(",") if v.strip()],
                   args.popsize, args.maxiter, args.seed)
    write_controller(args.out, ev, res)
    doc = res.as_dict()
    doc["out"] = args.out
    emit(args, doc, lambda d: _text(res, args.out))
    return 0 if res.feasible else 1


def _text(res, out) -> str:
    lines = [f"objective {res.objective}: default {res.default_figures[res.objective]:.4g} -> best "
             f"{res.best_figures[res.objective]:.4g} (improvement {res.improvement:.4g}), {res.evaluations} "
             f"simulations", "", "best search values (log10) and controller parameters:"]
    for k, v in res.best_log10.items():
        lines.append(f"  {k:16s} {v:7.3f}  ({10 ** v:.4g})")
    for k, v in res.best_overrides.items():
        lines.append(f"  {k} = {[round(x, 4) for x in v]}")
    lines += ["", f"{'constraint':34s} {'default margin':>15s} {'best margin':>12s}"]
    dm = res.margins(res.default_figures)
    for c, m in res.margins().items():
        lines.append(f"{c:34s} {dm[c]:15.4g} {m:12.4g}")
    lines += ["", f"{'figure':24s} {'default':>10s} {'best':>10s}"]
    for k, v in res.best_figures.items():
        if isinstance(v, float):
            lines.append(f"{k:24s} {res.default_figures[k]:10.4g} {v:10.4g}")
    lines.append(("every constraint met" if res.feasible else "NOT every constraint met: widen the search "
                  "(--popsize/--maxiter) or relax a constraint") + f"; controller file: {out}")
    return "\n".join(lines)
