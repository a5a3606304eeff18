"""The report's fault section: the fault timeline figure, the timeline and action-time tables, the
protection table with pass/fail against the configured requirement.

Sources (one :class:`FaultView` either way):

- a batch run's ``faults`` section of metrics.json (:func:`flightwind_ros.core.faults.faults_section`:
  schedule, timeline, protection rows with their requirement): :func:`view_from_section`;
- a graph run's bag: ``/faults/schedule`` (the last schedule, on-demand injections included) and
  ``/faults/events`` (every node's timeline entries; msg_docs/faults.md): :func:`view_from_bag`. The bag
  carries no requirement, so its protection table holds the measured action times only.

The figure (:func:`timeline_figure`): one row per fault (its declared span as a bar, each stage it reached
as a marker: injected, detected, protection acted, failsafe, cleared, recovered) above the key traces of
the run around the events (quad: position error, tilt, motor commands, altitude; turbine: rotor speed,
pitch, DC-link voltage, rotor current, power; whatever the run recorded), with the event times marked.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from flightwind_ros.core.faults import STAGES, TIME_TOL_S, Fault, FaultSchedule

from . import plots
from .report import table

#: marker and colour of each stage on the timeline
STAGE_STYLE = {"injected": ("v", "C3"), "detected": ("o", "C1"), "protection": ("s", "C0"),
               "failsafe": ("D", "C4"), "cleared": ("^", "C2"), "recovered": ("*", "C2"), "note": ("x", "0.5")}
#: stages whose times are marked on the trace panels
MARKED_STAGES = ("injected", "protection", "failsafe", "cleared")
#: span shown around the events (s before the first, after the last)
WINDOW_BEFORE_S = 1.0
WINDOW_AFTER_S = 3.0


@dataclass
class FaultView:
    """What a run says about its faults: declared schedule rows, timeline rows (``t_s``, ``fault``, ``stage``,
    ``detail``, ``source``) in time order, protection rows (:func:`~flightwind_ros.core.faults.protection_row`)."""

    schedule: list[dict] = field(default_factory=list)
    timeline: list[dict] = field(default_factory=list)
    protection: list[dict] = field(default_factory=list)

    def __bool__(self) -> bool:
        return bool(self.schedule or self.timeline)

    @property
    def labels(self) -> list[str]:
        """Every fault or protection named, declared ones first (in schedule order)."""
        out = [r["label"] for r in self.schedule]
        for ev in self.timeline:
            if ev["fault"] not in out:
                out.append(ev["fault"])
        return out


def view_from_section(section: dict | None) -> FaultView:
    """The view of a metrics.json ``faults`` section (a batch run); empty for None."""
    if not section:
        return FaultView()
    return FaultView(list(section.get("schedule", [])), sorted(section.get("timeline", []), key=lambda e: e["t_s"]),
                     list(section.get("protection", [])))


def schedule_rows(doc: dict) -> list[dict]:
    """Schedule rows (label, kind, system, start_s, end_s, ...) of a ``/faults/schedule`` document
    ``{"quad": <schedule>, "turbine": <schedule>}``; the entries were validated by the node that published them."""
    rows = []
    for system, part in sorted(doc.items()):
        part = json.loads(part) if isinstance(part, str) else part
        faults = []
        for i, e in enumerate(part.get("faults", [])):
            params = {k: v for k, v in e.items() if k not in ("kind", "index", "start_s", "duration_s", "on_demand")}
            faults.append(Fault(e["kind"], int(e.get("index", i)), float(e.get("start_s", 0.0)),
                                float(e.get("duration_s", 0.0)), params, bool(e.get("on_demand", False))))
        rows += [{**r, "system": system} for r in FaultSchedule(faults, system).to_rows()]
    return rows


def view_from_bag(bag) -> FaultView:
    """The view of a graph run's bag (``/faults/schedule``, ``/faults/events``); empty when it has neither."""
    view = FaultView()
    sched = bag.get("/faults/schedule")
    if sched is not None and sched.events:
        view.schedule = schedule_rows(json.loads(sched.events[-1]["data"]))
    events = bag.get("/faults/events")
    if events is not None:
        for ev in events.events:
            vals = ev.get("values", {})
            view.timeline.append({"t_s": float(vals.get("t_s", "nan")), "fault": ev["name"], "stage": ev["message"],
                                  "detail": vals.get("detail", ""), "source": ev.get("hardware_id", "")})
        view.timeline.sort(key=lambda e: e["t_s"])
    return view


def action_rows(view: FaultView) -> list[dict]:
    """Per fault that was injected: its injection time, and per later stage the delay to its first entry
    (s; None when never reached) and who reached it. A stage is the fault's own entry, else the first entry
    of a protection or failsafe (a label that is not a declared fault, e.g. ``emergency_stop_chain``) at or
    after the injection: the protection logic names itself, not the fault it reacts to."""
    declared = {r["label"] for r in view.schedule} | {e["fault"] for e in view.timeline if e["stage"] == "injected"}
    rows = []
    for label in view.labels:
        inj = next((e["t_s"] for e in view.timeline if e["fault"] == label and e["stage"] == "injected"), None)
        if inj is None:
            continue
        row = {"fault": label, "t_injected_s": inj}
        for stage in STAGES[1:]:
            if stage == "note":
                continue
            own = [e for e in view.timeline if e["fault"] == label and e["stage"] == stage]
            other = [e for e in view.timeline if e["fault"] not in declared and e["stage"] == stage
                     and e["t_s"] >= inj - TIME_TOL_S]
            ev = (own or other or [None])[0]
            row[f"{stage}_after_s"] = None if ev is None else ev["t_s"] - inj
            row[f"{stage}_by"] = None if ev is None else ev["fault"]
        rows.append(row)
    return rows


def criteria(view: FaultView) -> list[dict]:
    """The protection rows as report criteria (name, value, limit, unit, passed, reason, basis)."""
    out = []
    for r in view.protection:
        if r.get("must_act", True):
            value = r.get("action_time_s")
            reason = ("acted after the injection" if value is not None else "never acted")
        else:
            value = r.get("t_acted_s")
            reason = "did not act" if value is None else f"acted at {value:.4g} s"
        out.append({"name": f"{r['fault']}: {r['protection']}", "value": value, "limit": r.get("limit_s"),
                    "unit": "s", "passed": bool(r["passed"]), "reason": reason, "basis": r.get("requirement", "")})
    return out


# --------------------------------------------------------------------------- traces
def _tilt_deg(qx, qy) -> np.ndarray:
    """Angle between body z and world z (deg) of a unit quaternion: cos(tilt) = 1 - 2 (qx^2 + qy^2)."""
    return np.degrees(np.arccos(np.clip(1.0 - 2.0 * (np.asarray(qx) ** 2 + np.asarray(qy) ** 2), -1.0, 1.0)))


def batch_traces(system: str, data: dict) -> list[dict]:
    """Trace panels of a batch run's series (``quad.sim`` LOG_COLUMNS, ``turbine.sim`` CHANNELS/GRID_CHANNELS)."""
    t = np.asarray(data.get("t_s", []))
    if t.size == 0:
        return []
    panels = []
    if system == "quad":
        if all(k in data for k in ("x_m", "ref_x_m")):
            e = np.sqrt(sum((np.asarray(data[f"{a}_m"]) - np.asarray(data[f"ref_{a}_m"])) ** 2 for a in "xyz"))
            panels.append({"ylabel": "position error [m]", "lines": [((t, e), "|p - p_ref|")]})
        if "qx" in data:
            panels.append({"ylabel": "tilt [deg]", "lines": [((t, _tilt_deg(data["qx"], data["qy"])), "tilt")]})
        if "u1" in data:
            panels.append({"ylabel": "motor command [-]",
                           "lines": [((t, np.asarray(data[f"u{i}"])), f"rotor {i}") for i in range(1, 5)]})
        if "z_m" in data:
            lines = [((t, np.asarray(data["z_m"])), "z")]
            if "ref_z_m" in data:
                lines.append(((t, np.asarray(data["ref_z_m"])), "z reference"))
            panels.append({"ylabel": "altitude [m]", "lines": lines})
    else:
        s = {k: (t, np.asarray(v)) for k, v in data.items() if k != "t_s"}
        blades = [k for k in ("pitch_blade_1_rad", "pitch_blade_2_rad", "pitch_blade_3_rad") if k in data]
        if blades:      # a faulted run records each blade (turbine.sim FAULT_CHANNELS)
            s["pitch_rad"] = (t, np.column_stack([np.asarray(data[k]) for k in blades]))
        _turbine_panels(panels, s)
    return panels


def _turbine_panels(panels: list, s: dict) -> None:
    """Turbine panels from ``name -> (t, y)`` (names of turbine.sim CHANNELS / msg_docs/grid.md)."""
    if "rotor_speed_rad_s" in s:
        t, y = s["rotor_speed_rad_s"]
        panels.append({"ylabel": "rotor speed [rpm]", "lines": [((t, y * 30 / math.pi), "rotor")]})
    if "pitch_rad" in s:
        t, y = s["pitch_rad"]
        y = np.asarray(y)
        lines = ([((t, np.degrees(y[:, i])), f"blade {i + 1}") for i in range(y.shape[1])] if y.ndim == 2
                 else [((t, np.degrees(y)), "pitch")])
        panels.append({"ylabel": "pitch [deg]", "lines": lines})
    for key, label, scale in (("v_dc_v", "DC-link voltage [V]", 1.0), ("i_rotor_pu", "rotor current [pu]", 1.0)):
        if key in s and np.isfinite(s[key][1]).any():
            t, y = s[key]
            panels.append({"ylabel": label, "lines": [((t, np.asarray(y) * scale), key)]})
    for key in ("p_grid_w", "power_elec_w", "power_w"):
        if key in s:
            t, y = s[key]
            panels.append({"ylabel": "power [MW]", "lines": [((t, np.asarray(y) / 1e6), key)]})
            break


def bag_traces(bag) -> list[dict]:
    """Trace panels from a graph run's bag (the analysis extractors of each system present)."""
    from . import grid_analysis, quad_analysis, turbine_analysis

    panels = []
    if "quad" in bag.systems:
        sig = quad_analysis.extract(bag)
        if sig:
            t = sig["t"]
            if "ref_pos" in sig:
                panels.append({"ylabel": "position error [m]",
                               "lines": [((t, np.linalg.norm(sig["pos"] - sig["ref_pos"], axis=1)), "|p - p_ref|")]})
            q = sig["quat_xyzw"]
            panels.append({"ylabel": "tilt [deg]", "lines": [((t, _tilt_deg(q[:, 0], q[:, 1])), "tilt")]})
            if "motor" in sig:
                m = sig["motor"]
                panels.append({"ylabel": "motor command [-]",
                               "lines": [((m["t"], m["throttle"][:, i]), f"rotor {i + 1}") for i in range(4)]})
            lines = [((t, sig["pos"][:, 2]), "z")]
            if "ref_pos" in sig:
                lines.append(((t, sig["ref_pos"][:, 2]), "z reference"))
            panels.append({"ylabel": "altitude [m]", "lines": lines})
    series = {}
    if "turbine" in bag.systems:
        series.update(turbine_analysis.extract(bag) or {})
    if "grid" in bag.systems:
        g = grid_analysis.extract(bag)
        if g:
            series.update({k: (g["t"], v) for k, v in g.items() if k != "t"})
    if series:
        if "pitch_blades_rad" in series:
            series["pitch_rad"] = series["pitch_blades_rad"]
        _turbine_panels(panels, series)
    return panels


# --------------------------------------------------------------------------- figure and tables
def event_window(view: FaultView, t_end_s: float | None = None) -> tuple[float, float] | None:
    """(start, end) of the span shown: the events with WINDOW_BEFORE_S before and WINDOW_AFTER_S after."""
    times = [e["t_s"] for e in view.timeline if math.isfinite(e["t_s"])]
    times += [r["start_s"] for r in view.schedule]
    if not times:
        return None
    lo, hi = max(0.0, min(times) - WINDOW_BEFORE_S), max(times) + WINDOW_AFTER_S
    return lo, (min(hi, t_end_s) if t_end_s is not None and t_end_s > lo else hi)


def timeline_figure(view: FaultView, traces: Sequence[dict], title: str = "Fault timeline",
                    t_end_s: float | None = None):
    """The timeline (one row per fault: declared span, stage markers) above the trace panels."""
    labels = view.labels
    fig, axes = plots.figure(1 + len(traces), height_in=0.35 * len(labels) + 1.2 + 1.6 * len(traces))
    ax = axes[0]
    window = event_window(view, t_end_s)
    for i, row in enumerate(view.schedule):
        end = row["end_s"] if row.get("end_s") is not None else (window[1] if window else row["start_s"] + 1.0)
        ax.barh(i, end - row["start_s"], left=row["start_s"], height=0.5, color="C3", alpha=0.2)
    y_of = {lab: i for i, lab in enumerate(labels)}
    seen = set()
    for ev in view.timeline:
        marker, colour = STAGE_STYLE.get(ev["stage"], ("x", "k"))
        ax.plot(ev["t_s"], y_of[ev["fault"]], marker, color=colour, ms=7,
                label=ev["stage"] if ev["stage"] not in seen else None)
        seen.add(ev["stage"])
    ax.set_yticks(range(len(labels)), labels)
    ax.set_ylim(len(labels) - 0.5, -0.5)
    ax.set_ylabel("fault")
    if seen:    # above the rows, so that no marker hides behind it
        ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncols=min(6, len(seen)), frameon=False)
    marks = [e["t_s"] for e in view.timeline if e["stage"] in MARKED_STAGES]
    for ax_p, p in zip(axes[1:], traces):
        for (t, y), label in p["lines"]:
            t, y = np.asarray(t), np.asarray(y)
            if window is not None:
                sel = (t >= window[0]) & (t <= window[1])
                t, y = t[sel], y[sel]
            ax_p.plot(t, y, label=label, lw=1.0)
        for tm in marks:
            ax_p.axvline(tm, color="0.4", ls=":", lw=0.8)
        ax_p.set_ylabel(p["ylabel"])
        if len(p["lines"]) > 1:
            ax_p.legend(loc="best", ncols=min(4, len(p["lines"])))
    if window is not None:
        axes[-1].set_xlim(*window)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(title)
    return fig


def html_tables(view: FaultView) -> str:
    """Declared faults, the timeline, action times and the protection table (HTML)."""
    parts = []
    if view.schedule:
        parts.append("<h3>Declared faults</h3>" + table(
            [(r["label"], r.get("system", ""), r["start_s"], r.get("end_s"), "yes" if r.get("on_demand") else "no",
              ", ".join(f"{k} {v}" for k, v in r.items()
                        if k not in ("label", "kind", "system", "start_s", "duration_s", "end_s", "on_demand", "index")))
             for r in view.schedule], ["fault", "system", "start [s]", "end [s]", "on demand", "parameters"]))
    if view.timeline:
        sources = any(e.get("source") for e in view.timeline)
        parts.append("<h3>Timeline</h3>" + table(
            [(e["t_s"], e["fault"], e["stage"], e.get("detail", ""), *([e.get("source", "")] if sources else []))
             for e in view.timeline],
            ["t [s]", "fault / protection", "stage", "detail", *(["recorded by"] if sources else [])]))
    acts = action_rows(view)
    if acts:
        stages = [s for s in STAGES[1:] if s != "note"]
        parts.append("<h3>Action times (from the injection)</h3>" + table(
            [(r["fault"], r["t_injected_s"],
              *[None if r[f"{s}_after_s"] is None else f"{r[f'{s}_after_s']:.4g} ({r[f'{s}_by']})" for s in stages])
             for r in acts],
            ["fault", "injected at [s]", *[f"{s} after [s] (by)" for s in stages]]))
    if view.protection:
        rows = [(r["fault"], r["protection"], r.get("t_injected_s"), r.get("t_detected_s"), r.get("t_acted_s"),
                 r.get("action_time_s"), r.get("limit_s"), r.get("requirement", ""),
                 "PASS" if r["passed"] else "FAIL") for r in view.protection]
        cls = ["pass" if r["passed"] else "fail" for r in view.protection]
        parts.append("<h3>Protection</h3>" + table(rows, ["fault", "protection", "injected [s]", "detected [s]",
                                                         "acted [s]", "action time [s]", "limit [s]",
                                                         "requirement", "verdict"], cls))
    elif acts:
        parts.append("<p>The bag carries no protection requirement: the action times above are measured; the "
                     "batch run's metrics.json holds the protection table with limits and verdicts.</p>")
    return "\n".join(parts)


def report_section(view: FaultView, traces: Sequence[dict], fig_dir: Path, t_end_s: float | None = None) -> dict:
    """A section for :func:`flightwind_ros.analysis.report.render` (title, html, figures, criteria)."""
    fig = plots.save(timeline_figure(view, traces, t_end_s=t_end_s), Path(fig_dir) / "fault_timeline.png")
    caption = ("Fault timeline: declared span (bar) and stages reached (markers), with the key traces around the "
               "events (dotted: injected, protection, failsafe, cleared)")
    return {"title": "Faults and protection", "html": html_tables(view), "figures": [(caption, fig)],
            "criteria": criteria(view)}


def summary(view: FaultView) -> dict:
    """The ``faults`` entry of an analysis' metrics.json."""
    return {"schedule": view.schedule, "timeline": view.timeline, "actions": action_rows(view),
            "protection": view.protection, "all_passed": all(r["passed"] for r in view.protection)}
