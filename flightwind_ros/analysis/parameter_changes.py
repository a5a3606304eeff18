"""Live parameter changes of a run: the recorded ``/parameter_events``, as a table and as markers on a timeline.

Each ``rcl_interfaces/msg/ParameterEvent`` the recorder kept (changed or deleted parameters, see
``nodes/bag_recorder.py``) becomes one row per parameter: time (the event's stamp, the changing node's clock:
simulated time under lockstep, relative to the bag's first stamp like the other figures), node, parameter,
old value, new value. The old value is the previous recorded value of that parameter, else the value the run
started with (the node's resolved parameters in ``/flightwind/run_info``).
"""
from __future__ import annotations

import html
import math
from pathlib import Path

import numpy as np

PARAMETER_EVENTS_TOPIC = "/parameter_events"

# rcl_interfaces/msg/ParameterType codes -> the ParameterValue field holding the value
_VALUE_FIELDS = {1: "bool_value", 2: "integer_value", 3: "double_value", 4: "string_value",
                 5: "byte_array_value", 6: "bool_array_value", 7: "integer_array_value",
                 8: "double_array_value", 9: "string_array_value"}


def parameter_value(value) -> object:
    """The Python value of a decoded ``rcl_interfaces/msg/ParameterValue`` (None when not set)."""
    field = _VALUE_FIELDS.get(int(value.type))
    if field is None:
        return None
    v = getattr(value, field)
    if isinstance(v, np.ndarray):
        return v.tolist()
    return list(v) if isinstance(v, (list, tuple)) else v


def _initial_value(run_info: dict, node: str, name: str):
    """The value ``node`` (fully qualified) started with, from run_info's resolved node parameters."""
    nodes = (run_info or {}).get("nodes") or {}
    spec = nodes.get(node.rstrip("/").rsplit("/", 1)[-1]) or {}
    return (spec.get("params") or {}).get(name)


def read_parameter_changes(bag) -> list[dict]:
    """Rows ``{t_s, node, parameter, old, new, deleted}`` of every parameter change recorded in ``bag`` (a
    loaded :class:`~.bag_reader.BagData`), in time order."""
    from flightwind_ros.bag.reader import read_messages

    if PARAMETER_EVENTS_TOPIC not in bag.topics:
        return []
    last: dict[tuple[str, str], object] = {}
    rows = []
    for _, log_ns, m in read_messages(bag.path, [PARAMETER_EVENTS_TOPIC]):
        t = m.stamp.sec + 1e-9 * m.stamp.nanosec
        t = (t if t > 0 else log_ns * 1e-9) - bag.t0_s
        for p, deleted in [(p, False) for p in m.changed_parameters] + [(p, True) for p in m.deleted_parameters]:
            key = (m.node, p.name)
            old = last[key] if key in last else _initial_value(bag.run_info, m.node, p.name)
            new = None if deleted else parameter_value(p.value)
            last[key] = new
            rows.append({"t_s": float(t), "node": m.node, "parameter": p.name, "old": old, "new": new,
                         "deleted": deleted})
    rows.sort(key=lambda r: r["t_s"])
    return rows


def _text(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_text(x) for x in v) + "]"
    return str(v)


def changes_table_html(rows: list[dict]) -> str:
    """The report's table: #, time, node, parameter, old → new."""
    if not rows:
        return "<p>No parameter was changed during the run.</p>"
    out = ["<table><tr><th>#</th><th>time [s]</th><th>node</th><th>parameter</th><th>old → new</th></tr>"]
    for i, r in enumerate(rows, 1):
        new = "deleted" if r["deleted"] else _text(r["new"])
        out.append(f'<tr><td class="num">{i}</td><td class="num">{r["t_s"]:.3f}</td><td>{html.escape(r["node"])}'
                   f'</td><td>{html.escape(r["parameter"])}</td><td>{html.escape(_text(r["old"]))} → '
                   f"{html.escape(new)}</td></tr>")
    out.append("</table>")
    return "\n".join(out)


def _timeline_signals(bag) -> list[tuple[str, np.ndarray, list[tuple[np.ndarray, str]]]]:
    """(y label, t, [(y, label)]) of the signals the markers are drawn on: the systems present."""
    t0 = bag.t0_s
    out = []
    od = bag.get("/quad/odometry")
    if od is not None and len(od):
        out.append(("position [m]", od.time_s(t0), [(od.col(f"p{a}"), f"{a} flown") for a in "xyz"]))
    g = bag.get("/grid/measurements")
    if g is not None and len(g) and g.has("p_grid_w"):
        out.append(("grid power [MW]", g.time_s(t0), [(g.col("p_grid_w") * 1e-6, "P grid")]))
        if g.has("v_rms_pu"):
            out.append(("grid voltage [pu]", g.time_s(t0), [(g.col("v_rms_pu"), "V rms")]))
    sh = bag.get("/turbine/shaft")
    if sh is not None and len(sh) and sh.has("generator.velocity"):
        out.append(("generator speed [rad/s]", sh.time_s(t0), [(sh.col("generator.velocity"), "ω gen (HSS)")]))
    return out


def timeline_figure(bag, rows: list[dict], path: Path) -> Path | None:
    """Time plots of the run's main signals with a numbered vertical marker at each change (None: nothing)."""
    from . import plots

    panels = _timeline_signals(bag)
    if not rows or not panels:
        return None
    fig, axes = plots.figure(len(panels))
    for ax, (ylabel, t, lines) in zip(axes, panels):
        for y, label in lines:
            ax.plot(t, y, label=label, lw=0.9)
        for i, r in enumerate(rows, 1):
            if math.isfinite(r["t_s"]):
                ax.axvline(r["t_s"], color="C3", ls="--", lw=0.8)
                ax.annotate(f"#{i}", (r["t_s"], 1.0), xycoords=("data", "axes fraction"), xytext=(2, -2),
                            textcoords="offset points", fontsize=7, color="C3", ha="left", va="top")
        ax.set_ylabel(ylabel)
        ax.legend(loc="best", ncols=min(3, len(lines)))
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title("Parameter changes (#, see the table) on the run's signals")
    return plots.save(fig, path)


def parameter_changes_section(bag, fig_dir: Path) -> tuple[dict | None, list[dict]]:
    """The report section (None when the bag holds no change) and the rows, for metrics.json."""
    rows = read_parameter_changes(bag)
    if not rows:
        return None, []
    fig = timeline_figure(bag, rows, Path(fig_dir) / "parameter_changes.png")
    return ({"title": "Parameter changes", "html": changes_table_html(rows),
             "figures": [("Parameter changes on the timeline", fig)] if fig else []}, rows)
