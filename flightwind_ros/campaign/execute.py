"""Run a campaign's cases on Dask and persist each result as it finishes.

Executor: a ``distributed.LocalCluster`` (one single-threaded worker process per core by default), or an
existing Dask cluster when a scheduler address is given: both are a ``distributed.Client`` and the rest of
the code path is the same. Cases are submitted in a sliding window (at most ``4 x workers`` in flight, so
a 10 000-case campaign does not sit in the scheduler's memory) and collected with ``as_completed``.

Progress: a tqdm bar (finished/total, cases per second, ETA; done, failed and running this run).

Persistence: ``OUT/cases/case_NNNNN.json`` is written atomically (temporary file + rename) by the client
when a case finishes, done or failed; ``--resume`` reads them back and submits only the cases without one.
A case that raises is recorded as failed with its message (the campaign continues); so is a case whose
worker died (``KilledWorker``).
"""
from __future__ import annotations

import json
import logging
import os
import sys
import time
import traceback
from pathlib import Path

from flightwind_ros.core.jsonio import to_json
from flightwind_ros.core.params import ConfigError


MISSING_DASK = ("the campaign command needs Dask: pip install 'flightwind_ros[campaign]' "
                "(installs dask[distributed] and pyarrow)")


def require_extra() -> None:
    """ConfigError naming the extra to install when Dask or pyarrow is missing."""
    import importlib.util

    missing = [m for m in ("distributed", "pyarrow") if importlib.util.find_spec(m) is None]
    if missing:
        raise ConfigError("campaign", ", ".join(missing), MISSING_DASK)


def run_case(case: dict) -> dict:
    """The task every worker runs: dispatch on the case kind; any exception -> a failed record."""
    t0 = time.perf_counter()
    try:
        if case["kind"] == "quad_dispersion":
            from flightwind_ros.campaign.quad_case import run_quad_case

            result = run_quad_case(case)
        else:
            from flightwind_ros.campaign.turbine_case import run_turbine_case

            result = run_turbine_case(case)
        return {"index": case["index"], "status": "done", "result": result}
    except Exception as err:  # noqa: BLE001 - a case's failure is data, the campaign goes on
        tb = traceback.extract_tb(err.__traceback__)
        where = f" ({Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
        msg = " ".join(str(err).split())            # one line, whatever the exception's layout
        return {"index": case["index"], "status": "failed", "error": f"{type(err).__name__}: {msg}{where}",
                "result": {"timing": {"wall_s": time.perf_counter() - t0}}}



def case_path(out: Path, index: int) -> Path:
    """Where case ``index``'s record lives."""
    return out / "cases" / f"case_{index:05d}.json"


def persist(out: Path, case: dict, record: dict) -> None:
    """Write one finished case (inputs, seed, status, error, compact result) atomically."""
    result = dict(record.get("result") or {})
    series = result.pop("_series", None)
    if series is not None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        import numpy as np

        pq.write_table(pa.table({k: np.asarray(v, dtype=float) for k, v in series.items()}),
                       out / "cases" / f"case_{case['index']:05d}.parquet")
    doc = {"index": case["index"], "seed": case["seed"], "inputs": case["inputs"], **record, "result": result}
    p = case_path(out, case["index"])
    tmp = p.with_suffix(".json.tmp")
    tmp.write_text(to_json(doc), encoding="utf-8")
    os.replace(tmp, p)


def load_finished(out: Path) -> dict:
    """{index: record} of every case already persisted under ``out/cases``."""
    done = {}
    for p in sorted((out / "cases").glob("case_*.json")):
        try:
            rec = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue          # a torn file cannot exist (atomic rename), but never trust the disk blindly
        done[int(rec["index"])] = rec
    return done


def prepare_out(out: Path, digest: str, n_cases: int, resume: bool, definition: dict) -> dict:
    """Create the output folder; check a resumed campaign is the same; returns the finished records."""
    (out / "cases").mkdir(parents=True, exist_ok=True)
    manifest = out / "campaign.json"
    if manifest.exists():
        old = json.loads(manifest.read_text(encoding="utf-8"))
        if not resume:
            raise ConfigError("--out", str(out), "holds a campaign already: add --resume to continue it, or "
                              "choose another folder")
        if old.get("digest") != digest:
            raise ConfigError("--resume", str(out), "the campaign file changed since this folder was started "
                              "(definition digest differs): use another --out")
    elif resume and any((out / "cases").glob("case_*.json")):
        raise ConfigError("--resume", str(out), "case files without campaign.json: not a campaign folder")
    manifest.write_text(to_json({"digest": digest, "n_cases": n_cases, "definition": definition}, indent=1),
                        encoding="utf-8")
    return load_finished(out) if resume else {}


def progress_bar(total: int, already: int, enabled: bool = True):
    """tqdm bar on stderr: finished/total, throughput and ETA; done/failed/running as its postfix."""
    from tqdm import tqdm

    return tqdm(total=total, initial=already, desc="campaign", unit="case", file=sys.stderr, disable=not enabled,
                mininterval=0.5, dynamic_ncols=True)


def make_client(workers: int | None = None, scheduler: str | None = None):
    """(client, cluster or None): a LocalCluster of single-threaded worker processes, or a remote scheduler."""
    require_extra()
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout="20s"), None
        except (OSError, TimeoutError) as err:
            raise ConfigError("--scheduler", scheduler, f"no Dask scheduler answers there ({err})") from None
    n = workers or os.cpu_count() or 1
    logging.getLogger("distributed").setLevel(logging.WARNING)
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                           scheduler_port=0, silence_logs=logging.ERROR)
    return Client(cluster), cluster


def execute(cases: list[dict], out: Path, client, finished: dict, progress: bool = True) -> dict:
    """Run every case not in ``finished`` on ``client``; persist each.

    Returns ``{'ran', 'failed'}`` (case indices), ``interrupted`` (Ctrl-C), ``workers``, ``execute_s`` (submit to
    last result) and ``client_s_per_case`` (client time per finished case: result fetch, persist, next submit).
    """
    from distributed import as_completed

    todo = [c for c in cases if c["index"] not in finished]
    by_key = {}
    n_workers = max(1, sum(client.nthreads().values()))
    window = 4 * n_workers
    bar = progress_bar(len(cases), len(finished), enabled=progress)
    n_done = n_failed = 0
    ran, failed = [], []
    client_s = 0.0
    it = iter(todo)
    ac = as_completed()

    def submit_next() -> bool:
        case = next(it, None)
        if case is None:
            return False
        fut = client.submit(run_case, case, key=f"case-{case['index']:05d}-{os.getpid()}-{time.time_ns()}",
                            pure=False)
        by_key[fut.key] = (fut, case)
        ac.add(fut)
        return True

    for _ in range(window):
        if not submit_next():
            break
    interrupted = False
    t_start = time.perf_counter()
    try:
        for fut in ac:
            t_c0 = time.perf_counter()
            _, case = by_key.pop(fut.key)
            if fut.status == "finished":
                record = fut.result()
            else:
                try:
                    fut.result()
                    msg = f"future {fut.status}"
                except Exception as err:  # noqa: BLE001 - KilledWorker, CancelledError, ...
                    msg = f"{type(err).__name__}: {err}"
                record = {"index": case["index"], "status": "failed", "error": f"worker lost the case: {msg}",
                          "result": {}}
            persist(out, case, record)
            (ran if record["status"] == "done" else failed).append(case["index"])
            if record["status"] == "failed":
                n_failed += 1
                bar.write(f"case {case['index']} failed: {record['error']}", file=sys.stderr)
            else:
                n_done += 1
            fut.release()
            submit_next()
            client_s += time.perf_counter() - t_c0
            bar.set_postfix(done=n_done, failed=n_failed, running=min(len(by_key), n_workers), refresh=False)
            bar.update(1)
    except KeyboardInterrupt:
        interrupted = True
        for fut, _ in list(by_key.values()):
            fut.cancel()
    finally:
        bar.close()
    n_fin = len(ran) + len(failed)
    return {"ran": ran, "failed": failed, "interrupted": interrupted, "workers": n_workers,
            "execute_s": time.perf_counter() - t_start,
            "client_s_per_case": client_s / n_fin if n_fin else float("nan")}
