"""Bag analysis entry points: :func:`analyze_bag`, :func:`compare_bags`, :func:`export_bag`.

``analyze_bag(bag, out_dir)`` loads the bag, finds its systems from the topics present, computes
their metrics and pass/fail criteria, writes ``metrics.json``, PNG figures and ``report.html`` into
``out_dir`` and returns the metrics dict (JSON-able). A bag cut short or missing topics still gives
a report (with warnings); a path that is not a bag raises :class:`~.bag_reader.BagError`.
"""
from __future__ import annotations

import json
import logging
import math
import os
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from flightwind_ros.bag.recording_losses import losses_from_metadata, losses_row
from flightwind_ros.core.jsonio import jsonable

from . import fault_report, grid_analysis, parameter_changes, plots, quad_analysis, report, timing, turbine_analysis
from .bag_reader import BagData, BagError, bag_topics, load_bag

log = logging.getLogger("flightwind.analysis")

__all__ = ["analyze_bag", "analyze_loaded", "compare_bags", "export_bag", "BagError", "OutputError", "TopicError"]


class OutputError(RuntimeError):
    """The output folder cannot be created or written (the CLI prints it and exits with code 2)."""


class TopicError(ValueError):
    """Topics asked for are not in the bag (the CLI prints them and the available ones, exit code 2)."""

    def __init__(self, bag, missing, available):
        self.missing, self.available = list(missing), sorted(available)
        super().__init__(f"{bag}: topic(s) not in the bag: {', '.join(self.missing)}; the bag has: "
                         f"{', '.join(self.available) or 'no topic'}")


def _remove_created(created: list[Path]) -> None:
    for d in reversed(created):
        try:
            d.rmdir()
        except OSError:
            break


def prepare_output_dir(path: str | Path) -> tuple[Path, list[Path]]:
    """Create ``path`` (with parents) and check it is a writable folder; returns (path, folders created).

    Raises :class:`OutputError` naming the folder and the reason (nothing is left behind)."""
    p = Path(path)
    missing = []
    q = p
    while not q.exists() and q != q.parent:
        missing.append(q)
        q = q.parent
    created: list[Path] = []
    try:
        for d in reversed(missing):
            d.mkdir()
            created.append(d)
        if not p.is_dir():
            raise OutputError(f"{p}: output path exists and is not a folder")
        probe = p / f".flightwind_write_test_{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        _remove_created(created)
        raise OutputError(f"{p}: cannot write the output folder ({exc.strerror or exc})") from None
    return p, created


def _writing(what: Path):
    """Context: an OSError while writing the outputs becomes an :class:`OutputError`."""
    import contextlib

    @contextlib.contextmanager
    def ctx():
        try:
            yield
        except OSError as exc:
            raise OutputError(f"{what}: cannot write the outputs ({exc.strerror or exc}: "
                              f"{getattr(exc, 'filename', '') or ''})") from None
    return ctx()


def _expected_missing(bag: BagData) -> list[str]:
    from .bag_reader import SYSTEM_TOPICS

    core = {"quad": ("/quad/odometry", "/quad/reference", "/quad/estimate", "/quad/battery", "/quad/motor_command"),
            "turbine": ("/turbine/wind", "/turbine/shaft", "/turbine/blade_pitch", "/turbine/rotor_loads",
                        "/turbine/tower_loads"),
            "grid": ("/grid/measurements",)}
    assert set(core) == set(SYSTEM_TOPICS)
    out = []
    for system in bag.systems:
        miss = [t for t in core[system] if bag.get(t) is None]
        if miss:
            out.append(f"{system}: topic(s) not in the bag: {', '.join(miss)} (their metrics are omitted)")
    return out


def analyze_loaded(bag: BagData, out_dir: str | Path, title: str | None = None) -> dict:
    """Analyze an already loaded bag (see :func:`analyze_bag`)."""
    t_start = time.monotonic()
    out_dir, _ = prepare_output_dir(out_dir)
    with _writing(out_dir):
        return _analyze_loaded(bag, out_dir, title, t_start)


def _analyze_loaded(bag: BagData, out_dir: Path, title: str | None, t_start: float) -> dict:
    fig_dir = out_dir / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    warnings = list(bag.warnings) + _expected_missing(bag)
    sections = []
    result: dict = {"bag": str(bag.path), "systems": bag.systems, "duration_s": bag.duration_s,
                    "truncated": bag.truncated, "reader": bag.reader, "warnings": warnings,
                    "scenario": bag.run_info.get("scenario") if bag.run_info else None}
    criteria: list[dict] = []
    series: dict = {}
    if "quad" in bag.systems:
        log.info("quadrotor metrics")
        sig = quad_analysis.extract(bag)
        if sig:
            m = quad_analysis.metrics(sig, bag)
            c = quad_analysis.criteria(m)
            figs = quad_analysis.figures(sig, m, fig_dir)
            result["quad"] = m
            criteria += c
            sections.append({"title": "Quadrotor", "metrics": m, "criteria": c, "figures": figs})
            series["quad"] = quad_analysis.overlay_series(sig)
        else:
            warnings.append("quad: no /quad/odometry in the bag: no quadrotor metrics")
    if "turbine" in bag.systems:
        log.info("turbine metrics")
        sig = turbine_analysis.extract(bag)
        if sig:
            m = turbine_analysis.metrics(sig, turbine_analysis._params(bag))
            c = turbine_analysis.criteria(m)
            figs = turbine_analysis.figures(sig, m, fig_dir)
            result["turbine"] = m
            criteria += c
            sections.append({"title": "Wind turbine", "metrics": m, "criteria": c, "figures": figs})
            series["turbine"] = sig
    if "grid" in bag.systems:
        log.info("grid metrics")
        sig = grid_analysis.extract(bag)
        m = grid_analysis.metrics(sig, bag.run_info)
        c = grid_analysis.criteria(m)
        figs = grid_analysis.figures(sig, m, fig_dir)
        result["grid"] = m
        criteria += c
        sections.append({"title": "Grid interface and LVRT", "metrics": m, "criteria": c, "figures": figs,
                         "html": grid_analysis.html(m)})
        series["grid"] = sig
    changes_section, result["parameter_changes"] = parameter_changes.parameter_changes_section(bag, fig_dir)
    if changes_section is not None:
        sections.append(changes_section)
    faults = fault_report.view_from_bag(bag)
    if faults:
        log.info("fault timeline and protection")
        sec = fault_report.report_section(faults, fault_report.bag_traces(bag), fig_dir, bag.duration_s)
        criteria += sec["criteria"]
        sections.append(sec)
        result["faults"] = fault_report.summary(faults)
    tim = timing.bag_timing(bag)
    result["timing"] = tim
    if tim["topics"]:
        tim["_figures"] = [("Topic rates and stamp jitter",
                            plots.save(plots.timing_plot(tim["topics"]), fig_dir / "timing.png"))]
    result["recording_losses"] = losses_from_metadata(bag.path)
    if (result["recording_losses"] or {}).get("lost_total"):
        warnings.append(f"recording incomplete: {losses_row(result['recording_losses'])}")
    result["criteria"] = criteria
    result["passed"] = all(c["passed"] is not False for c in criteria)
    if not bag.systems:
        warnings.append("no quad, turbine or grid topic in the bag: only timing is reported")
    summary = {"bag": str(bag.path), "systems": ", ".join(bag.systems) or "none",
               "scenario": report.scenario_name(bag.run_info),
               "duration [s]": bag.duration_s, "messages": tim["messages"], "topics": len(tim["topics"]),
               "complete bag": not bag.truncated,
               "recording losses": losses_row(result["recording_losses"]),
               "verdict": "PASS" if result["passed"] else "FAIL"}
    html_text = report.render(title or f"flightwind run report: {bag.path.name}", sections, bag.run_info, summary,
                              tim, warnings)
    (out_dir / "report.html").write_text(html_text, encoding="utf-8")
    result["report"] = str(out_dir / "report.html")
    result["figures"] = sorted(str(p.relative_to(out_dir)) for p in fig_dir.glob("*.png"))
    result["analysis_time_s"] = time.monotonic() - t_start
    clean = jsonable(result, drop_private=True)
    (out_dir / "metrics.json").write_text(json.dumps(clean, indent=2), encoding="utf-8")
    clean["_series"] = series
    return clean


def analyze_bag(bag_path: str | Path, out_dir: str | Path, progress: bool = True) -> dict:
    """Analyze ``bag_path``; write ``metrics.json``, figures and ``report.html`` to ``out_dir``; return the metrics.

    Raises :class:`BagError` if the path is not a readable bag, :class:`OutputError` if ``out_dir`` cannot
    be written (checked before the bag is read).
    """
    _, created = prepare_output_dir(out_dir)
    try:
        bag = load_bag(bag_path, progress=progress)
    except BagError:
        _remove_created(created)
        raise
    res = analyze_loaded(bag, out_dir)
    res.pop("_series", None)
    return res


# --------------------------------------------------------------------------- compare
def _numeric_leaves(d, prefix=""):
    out = {}
    if isinstance(d, dict):
        for k, v in d.items():
            if str(k).startswith("_") or k in ("timing", "criteria", "warnings", "figures", "parameters"):
                continue
            key = f"{prefix}.{k}" if prefix else str(k)
            if isinstance(v, dict):
                out.update(_numeric_leaves(v, key))
            elif isinstance(v, (int, float)) and not isinstance(v, bool):
                out[key] = float(v)
    return out


def compare_bags(bag_paths: Sequence[str | Path], out_dir: str | Path, progress: bool = True) -> dict:
    """Analyze every bag (into ``out_dir/<i>_<name>/``), then tabulate their metrics side by side with
    differences to the first bag, overlay their signals, and write ``compare.json`` and ``compare.html``."""
    out_dir, created = prepare_output_dir(out_dir)
    try:
        bags = [load_bag(p, progress=progress) for p in bag_paths]
    except BagError:
        _remove_created(created)
        raise
    with _writing(out_dir):
        return _compare_loaded(bag_paths, bags, out_dir)


def _compare_loaded(bag_paths, bags, out_dir: Path) -> dict:
    runs = []
    for i, (p, bag) in enumerate(zip(bag_paths, bags)):
        label = f"{i + 1}: {Path(p).name}"
        res = analyze_loaded(bag, out_dir / f"{i + 1}_{Path(p).name}")
        runs.append((label, res))
    leaves = [_numeric_leaves({k: v for k, v in r.items() if k in ("quad", "turbine", "grid", "duration_s")})
              for _, r in runs]
    keys = [k for k in leaves[0] if all(k in lv for lv in leaves[1:])]
    keys += [k for lv in leaves[1:] for k in lv if k not in keys]
    table_rows = []
    for k in keys:
        vals = [lv.get(k, float("nan")) for lv in leaves]
        diffs = [v - vals[0] for v in vals[1:]]
        table_rows.append((k, *vals, *diffs))
    fig_dir = out_dir / "figures"
    figs = []
    quad_runs = [(lab, *r["_series"]["quad"]) for lab, r in runs if "quad" in r.get("_series", {})]
    if len(quad_runs) >= 1:
        figs.append(("Quadrotor: overlaid position error and attitude",
                     plots.save(plots.overlay_panels("Quadrotor runs compared", quad_runs,
                                                     [("err_x", "e_x [m]"), ("err_y", "e_y [m]"), ("err_z", "e_z [m]"),
                                                      ("roll_deg", "roll [deg]")]),
                                fig_dir / "compare_quad.png")))
    turb_runs = []
    for lab, r in runs:
        sig = r.get("_series", {}).get("turbine")
        if sig and "rotor_speed_rad_s" in sig:
            t = sig["rotor_speed_rad_s"][0]
            data = {"rotor_rpm": sig["rotor_speed_rad_s"][1] * 30 / math.pi}
            for k, scale, name in (("pitch_rad", 180 / math.pi, "pitch_deg"), ("tower_moment_nm", 1e-6, "tower_mnm")):
                if k in sig:
                    data[name] = np.interp(t, sig[k][0], sig[k][1]) * scale
            if "power_w" in sig:
                data["power_mw"] = np.interp(t, sig["power_w"][0], sig["power_w"][1]) / 1e6
            turb_runs.append((lab, t, data))
    if turb_runs:
        figs.append(("Turbine: overlaid rotor speed, pitch, power and tower moment",
                     plots.save(plots.overlay_panels("Turbine runs compared", turb_runs,
                                                     [("rotor_rpm", "rotor speed [rpm]"), ("pitch_deg", "pitch [deg]"),
                                                      ("power_mw", "power [MW]"), ("tower_mnm", "tower M_y [MN·m]")]),
                                fig_dir / "compare_turbine.png")))
    labels = [lab for lab, _ in runs]
    header = ["metric", *labels, *[f"{lab} − {labels[0]}" for lab in labels[1:]]]
    crit_rows = []
    for lab, r in runs:
        for c in r.get("criteria", []):
            crit_rows.append({**c, "name": f"[{lab}] {c['name']}"})
    sections = [{"title": "Metrics side by side", "html": report.table(table_rows, header), "figures": figs,
                 "criteria": crit_rows}]
    summary = {f"run {lab}": r["bag"] for lab, r in runs}
    html_text = report.render("flightwind comparison", sections, {}, summary, {}, [])
    (out_dir / "compare.html").write_text(html_text, encoding="utf-8")
    result = {"bags": [str(p) for p in bag_paths], "labels": labels,
              "metrics": {k: {"values": [lv.get(k) for lv in leaves],
                              "differences": [lv.get(k, float("nan")) - leaves[0].get(k, float("nan"))
                                              for lv in leaves[1:]]} for k in keys},
              "reports": [r["report"] for _, r in runs], "report": str(out_dir / "compare.html")}
    clean = jsonable(result, drop_private=True)
    (out_dir / "compare.json").write_text(json.dumps(clean, indent=2), encoding="utf-8")
    return clean


# --------------------------------------------------------------------------- export
def export_bag(bag_path: str | Path, out_dir: str | Path, fmt: str = "csv",
               topics: Sequence[str] | None = None, progress: bool = True) -> dict:
    """Write one table per topic (``csv`` or ``parquet``): columns ``time_s`` (header stamp, s since the
    bag origin), ``log_time_ns`` and the flat message fields. Returns ``{topic: file}``."""
    if fmt not in ("csv", "parquet"):
        raise ValueError(f"format {fmt!r}: expected csv or parquet")
    if topics:
        available = bag_topics(bag_path)
        missing = [t for t in topics if t not in available]
        if missing:
            raise TopicError(bag_path, missing, available)
    out_dir, created = prepare_output_dir(out_dir)
    try:
        bag = load_bag(bag_path, topics=topics, progress=progress)
    except BagError:
        _remove_created(created)
        raise
    with _writing(out_dir):
        return _export_loaded(bag, out_dir, fmt, topics)


def _export_loaded(bag: BagData, out_dir: Path, fmt: str, topics) -> dict:
    t0 = bag.t0_s
    files = {}
    for name, s in sorted(bag.topics.items()):
        if topics and name not in topics:
            continue
        cols = {"time_s": s.time_s(t0), "log_time_ns": s.log_ns}
        cols.update(s.data)
        if len(cols) <= 2 and not s.data:
            if not s.events:
                continue
        fname = name.strip("/").replace("/", "__") or "root"
        if fmt == "csv":
            path = out_dir / f"{fname}.csv"
            keys = list(cols)
            arr = [np.asarray(cols[k]) for k in keys]
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(",".join(keys) + "\n")
                for i in range(len(s)):
                    fh.write(",".join(repr(int(a[i])) if a.dtype.kind == "i" else f"{a[i]:.17g}" for a in arr) + "\n")
        else:
            import pyarrow as pa
            import pyarrow.parquet as pq

            path = out_dir / f"{fname}.parquet"
            pq.write_table(pa.table({k: np.asarray(v) for k, v in cols.items()}), path)
        files[name] = str(path)
    missing = [t for t in (topics or []) if t not in bag.topics]
    return {"bag": str(bag.path), "format": fmt, "files": files, "missing_topics": missing,
            "warnings": bag.warnings}
