"""A whole campaign: load -> generate cases -> run on Dask (persisting each) -> reduce -> tables and report.

Output folder::

    campaign.json            definition, its digest (a resume must match), number of cases
    cases/case_NNNNN.json    one per finished case: seed, inputs, status, error, compact result
    cases/case_NNNNN.parquet time series (--keep-series)
    results.parquet          one row per case (inputs, status, error, scalar results, DELs, damage sums)
    stats10min.parquet       turbine: 10-minute statistics of every channel of every case
    summary.json             campaign figures (lifetime DEL, Markov matrices, Weibull, AEP / pass rate, sensitivity)
    report.html, figures/    the report
"""
from __future__ import annotations

import time
from pathlib import Path

from flightwind_ros.campaign.definition import Campaign, load_campaign
from flightwind_ros.campaign.execute import execute, load_finished, make_client, persist, prepare_out, \
    require_extra, run_case
from flightwind_ros.campaign.generate import generate_cases
from flightwind_ros.core.jsonio import to_json


def run_serial(cases: list[dict], out: Path) -> None:
    """Reference executor for tests and debugging: every case in this process, index order, persisted."""
    for case in cases:
        persist(out, case, run_case(case))


def finalize(campaign: Campaign, out: Path, run_info: dict | None = None, report: bool = True) -> dict:
    """Tables, campaign summary and report from the persisted case records (whatever executor wrote them)."""
    from flightwind_ros.campaign import reduce

    records = load_finished(out)
    rows = reduce.results_rows(records)
    reduce.write_parquet(rows, out / "results.parquet")
    info = dict(run_info or {}, definition=campaign.to_dict())
    n_done = sum(1 for r in records.values() if r["status"] == "done")
    if campaign.kind == "quad_dispersion":
        summary = reduce.quad_summary(campaign, records)
    else:
        stats_rows = [dict(case=i, **s) for i, r in sorted(records.items()) if r["status"] == "done"
                      for s in r["result"].get("stats10", [])]
        if stats_rows:
            reduce.write_parquet(stats_rows, out / "stats10min.parquet")
        summary = reduce.turbine_summary(campaign, records) if n_done else {}
    summary.update({"campaign": campaign.name, "kind": campaign.kind, "cases": len(records), "done": n_done,
                    "failed": len(records) - n_done})
    (out / "summary.json").write_text(to_json(summary, indent=1), encoding="utf-8")
    if report and n_done:
        from flightwind_ros.campaign import report as rep

        builder = rep.quad_report if campaign.kind == "quad_dispersion" else rep.turbine_report
        summary["report"] = str(builder(campaign, records, summary, out, info))
    return summary


def run_campaign(path, out=None, workers: int | None = None, scheduler: str | None = None,
                 resume: bool = False, keep_series: bool | None = None, progress: bool = True,
                 report: bool = True, max_cases: int | None = None) -> dict:
    """Run (or resume) the campaign file ``path``; returns the summary with the execution facts."""
    require_extra()
    campaign = path if isinstance(path, Campaign) else load_campaign(path)
    if keep_series is not None:
        campaign.campaign["keep_series"] = bool(keep_series)
    out = Path(out or Path("runs") / f"campaign-{campaign.name}")
    cases = generate_cases(campaign)
    if max_cases:
        cases = cases[:max_cases]
    finished = prepare_out(out, campaign.digest(), len(cases), resume, campaign.to_dict())
    t0 = time.perf_counter()
    client, cluster = make_client(workers, scheduler)
    try:
        facts = execute(cases, out, client, finished, progress)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    facts["wall_s"] = time.perf_counter() - t0          # incl. cluster start-up and shutdown
    facts["resumed_with"] = len(finished)
    facts["scheduler"] = scheduler or f"LocalCluster({facts['workers']} worker processes)"
    if facts["interrupted"]:
        left = len(cases) - len(load_finished(out))
        return {"interrupted": True, "out": str(out), "unfinished": left, "execution": facts}
    summary = finalize(campaign, out, {"execution": facts}, report)
    summary["execution"] = facts
    summary["out"] = str(out)
    return summary
