"""The graph runner: what ``ros2 launch`` would do, for a graph scenario.

Real time: every node is its own process (the console script, or ``python -m`` when the
script is not installed) with its resolved parameter file. All processes are started at
once; the recorder subscribes once every node has built its publishers, and every other
node waits (start-up gate) until its publishers have the recorder as subscriber, so the
nodes' timers start together and the bag holds every message. Logs are prefixed
``[node]``; :func:`startup_report` says where the start-up time went. If a node exits
before the end, the others are stopped and the run reports which one and why (exit code,
last log lines). At the end: SIGINT to every node at once, then SIGTERM and SIGKILL after
timeouts, by PID, and the same for the recorder last, so it records the final messages.
Lockstep: one process composes the nodes (:mod:`flightwind_ros.graph.lockstep`).
A run that reached its end is "degraded" when the bag lost messages or real time did not hold
(:mod:`flightwind_ros.graph.run_status`: real-time factor, deadline misses per timer, longest stall).

Every run gets its own ``ROS_DOMAIN_ID`` (unless the user set one) and discovery on
loopback only, so concurrent runs never hear each other.
"""
from __future__ import annotations

import contextlib
import json
import logging
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

from flightwind_ros.bag.recording_losses import read_stats_dir
from flightwind_ros.nodes.node_base import READY_MARK, STALL_MARK, STARTED_MARK

from .run_status import degradation, real_time_report, status_line
from .scenario import GraphPlan, node_class
# DEFAULT_SCHEDULING, RT_CPU_LIMIT_US: re-exported (graph/scheduling.py holds them since the scenario loader
# validates scheduling entries and must not import the runner)
from .scheduling import (DEFAULT_SCHEDULING, RT_CPU_LIMIT_US, STARTUP_SCHEDULING, TIME_SHARED,  # noqa: F401
                         Scheduling, node_scheduling)

log = logging.getLogger("flightwind.run")


@dataclass
class RunResult:
    """Outcome of a graph run."""

    ok: bool
    run_dir: Path
    bag: Path | None
    lockstep: bool
    wall_s: float
    failed_node: str | None = None
    reason: str = ""
    stats: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    #: why a run that reached its end is not "ok" (lost messages, real time not held); see graph/run_status.py
    degraded: list = field(default_factory=list)

    @property
    def status(self) -> str:
        """``ok``, ``degraded`` or ``failed``."""
        return "failed" if not self.ok else ("degraded" if self.degraded else "ok")


def run_environment(env: dict | None = None) -> dict:
    """Environment of the node processes: own ROS domain unless set, discovery on loopback."""
    env = dict(os.environ if env is None else env)
    if "ROS_DOMAIN_ID" not in env:
        env["ROS_DOMAIN_ID"] = str(random.SystemRandom().randint(1, 101))
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("PYTHONUNBUFFERED", "1")
    env.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "0")
    return env


def node_command(executable: str) -> list[str]:
    """Command that starts one of our node executables (the console script next to python)."""
    script = Path(sys.executable).parent / executable
    if script.exists():
        return [str(script)]
    return [sys.executable, "-m", f"flightwind_ros.nodes.{executable}"]


#: what a node is sent at the end, and how long it gets to exit after each signal (s)
STOP_SEQUENCE = ((signal.SIGINT, 10.0), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0))
_WARM_UP = re.compile(r"warm-up (\d+(?:\.\d+)?) ms")
_READY = re.compile(r"CPU (\d+(?:\.\d+)?) s, set-up (\d+(?:\.\d+)?) ms")


class _Proc:
    """One node process: its log pump (echo with a ``[name]`` prefix, last lines kept) and start-up times."""

    def __init__(self, name: str, cmd: list[str], env: dict, log_tail: int = 30, echo: bool = True):
        self.name = name
        self.cmd = cmd
        self.tail: deque = deque(maxlen=log_tail)
        self.started = threading.Event()
        #: monotonic instants (s): spawned, first log line, "ready" line (built and warmed up, waiting at its
        #: gate), "started" line; the CPU seconds and set-up it reported when ready; its warm-up (ms)
        self.t_spawn = time.monotonic()
        self.t_first_line: float | None = None
        self.t_ready: float | None = None
        self.ready_cpu_s: float | None = None
        self.setup_ms: float | None = None
        self.t_started: float | None = None
        self.warm_up_ms: float | None = None
        #: "real time degraded" warnings the node logged (timer stalls)
        self.stall_warnings = 0
        self.p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  bufsize=1, start_new_session=True)
        self.echo = echo
        self.sched: Scheduling | None = None
        #: called by the log pump the moment the "started" line arrives (the runner applies the scheduling there)
        self.on_started = None
        self.t = threading.Thread(target=self._pump, daemon=True)
        self.t.start()

    def _pump(self) -> None:
        for line in self.p.stdout:
            line = line.rstrip("\n")
            self.tail.append(line)
            if self.t_first_line is None:
                self.t_first_line = time.monotonic()
            if READY_MARK in line:
                self.t_ready = time.monotonic()
                m = _READY.search(line)
                if m:
                    self.ready_cpu_s, self.setup_ms = float(m.group(1)), float(m.group(2))
            if STARTED_MARK in line:
                self.t_started = time.monotonic()
                m = _WARM_UP.search(line)
                self.warm_up_ms = float(m.group(1)) if m else None
                if self.on_started is not None:
                    self.on_started(self)
                self.started.set()
            if STALL_MARK in line:
                self.stall_warnings += 1
                if not self.echo:
                    log.warning("[%s] %s", self.name, line)
            if self.echo:
                sys.stderr.write(f"[{self.name}] {line}\n")
                sys.stderr.flush()

    def poll(self):
        return self.p.poll()

    def signal(self, sig) -> None:
        if self.p.poll() is None:
            try:
                self.p.send_signal(sig)
            except ProcessLookupError:
                pass

    def stop(self, sig_timeouts=STOP_SEQUENCE) -> int:
        return stop_together([self], sig_timeouts)[self.name]


def stop_together(procs: list[_Proc], sig_timeouts=STOP_SEQUENCE) -> dict[str, int]:
    """Send each signal of ``sig_timeouts`` to every process still running at once, wait for them together
    (at most that signal's timeout), escalate; return name -> exit code."""
    for sig, timeout in sig_timeouts:
        alive = [pr for pr in procs if pr.poll() is None]
        if not alive:
            break
        for pr in alive:
            pr.signal(sig)
        deadline = time.monotonic() + timeout
        for pr in alive:
            try:
                pr.p.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("%s (pid %d) did not stop on %s", pr.name, pr.p.pid, sig.name)
    out = {}
    for pr in procs:
        out[pr.name] = pr.p.wait()
        pr.t.join(2.0)
    return out


def startup_report(procs: list[_Proc]) -> dict:
    """Where start-up time went: per node, seconds from the first spawn to its first log line, to its "ready"
    line (built and warmed up: the rest is the wait at its gate) and to its "started" line, the CPU seconds it
    had spent when ready (imports included), its set-up and its warm-up; ``all_started_s`` = the last node's
    "started" line, ``all_ready_s`` the last "ready" line."""
    if not procs:
        return {}
    t0 = min(pr.t_spawn for pr in procs)

    def rel(t):
        return None if t is None else round(t - t0, 3)
    nodes = {pr.name: {"spawned_s": rel(pr.t_spawn), "first_line_s": rel(pr.t_first_line),
                       "ready_s": rel(pr.t_ready), "started_s": rel(pr.t_started),
                       "cpu_at_ready_s": pr.ready_cpu_s,
                       "set_up_s": None if pr.setup_ms is None else pr.setup_ms * 1e-3,
                       "warm_up_s": None if pr.warm_up_ms is None else pr.warm_up_ms * 1e-3} for pr in procs}
    started = [pr.t_started for pr in procs if pr.t_started is not None]
    ready = [pr.t_ready for pr in procs if pr.t_ready is not None]
    return {"all_started_s": rel(max(started)) if started else None,
            "all_ready_s": rel(max(ready)) if ready else None, "nodes": nodes}


def _describe_exit(rc: int) -> str:
    if rc < 0:
        try:
            return f"killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"killed by signal {-rc}"
    return {2: "exit code 2 (configuration error)", 3: "exit code 3 (simulation stopped)"}.get(rc, f"exit code {rc}")


def prepare(plan: GraphPlan, run_dir: Path, bag: Path | None, lockstep: bool,
            start_timeout_s: float = 120.0) -> dict:
    """Write param files, run_info.json and the recorder's settings into ``run_dir``; return paths.

    Real time: the recorder subscribes once every node has its publishers (``wait_for_nodes``) and
    every other node waits for the recorder (start-up gate), so the nodes start together; both waits
    are bounded by ``start_timeout_s``. The copy of the parameters in ``run_info.json`` names the run
    folder's files (and the bag) relative to the run folder: two identical runs differ there only in
    ``wall_start_time``.
    """
    run_dir.mkdir(parents=True, exist_ok=True)
    stats_dir = run_dir / "stats"
    stats_dir.mkdir(exist_ok=True)
    has_recorder = any(n.executable == "bag_recorder" for n in plan.nodes)
    info_path = run_dir / "run_info.json"
    for n in plan.nodes:
        if not n.ours:
            continue
        n.params["stats_file"] = str(stats_dir / f"{n.name}.json")
        if n.executable == "bag_recorder":
            n.params["bag_path"] = str(bag)
            n.params["run_info_file"] = str(info_path)
            if plan.record_topics:
                n.params["topics"] = list(plan.record_topics)
            n.params["discover"] = not lockstep
            n.params["wait_for_nodes"] = (publishing_nodes(plan) if not lockstep else []) or [""]
            n.params["wait_timeout_s"] = float(start_timeout_s)
        elif has_recorder and not lockstep:
            n.params["min_subscribers"] = 1
            n.params["gate_node"] = next(m.name for m in plan.nodes if m.executable == "bag_recorder")
            n.params["start_timeout_s"] = float(start_timeout_s)
    info = relative_to_run(plan.run_info(), run_dir, bag)
    info["lockstep"] = lockstep
    info_path.write_text(json.dumps(info, indent=1, default=str), encoding="utf-8")
    files = plan.write_param_files(run_dir / "params")
    return {"params": files, "stats_dir": stats_dir, "run_info": info_path}


def publishing_nodes(plan: GraphPlan) -> list[str]:
    """Names of our nodes (recorder aside) that publish a topic the plan records."""
    recorded = {t.split(":")[0] for t in plan.record_topics}
    out = []
    for n in plan.nodes:
        cls = node_class(n.executable)
        if cls is not None and n.executable != "bag_recorder" and set(cls.recorded_topics(n.namespace)) & recorded:
            out.append(n.name)
    return out


def relative_to_run(doc, run_dir: Path, bag: Path | None):
    """``doc`` with every string that is a path inside ``run_dir`` or ``bag`` made relative to ``run_dir``."""
    roots = [Path(run_dir).resolve()] + ([Path(bag).resolve()] if bag is not None else [])

    def conv(v):
        if isinstance(v, dict):
            return {k: conv(x) for k, x in v.items()}
        if isinstance(v, list):
            return [conv(x) for x in v]
        if isinstance(v, str) and os.sep in v:
            full = Path(v).resolve()
            if any(full == r or r in full.parents for r in roots):
                return os.path.relpath(full, roots[0])
        return v
    return conv(doc)


def collect_stats(stats_dir: Path) -> dict:
    """Node name -> the stats its process wrote at exit."""
    return read_stats_dir(stats_dir)


def run_graph(plan: GraphPlan, run_dir: str | os.PathLike, bag: str | os.PathLike | None = None,
              lockstep: bool = False, echo_logs: bool = True, env: dict | None = None,
              start_timeout_s: float = 120.0, realtime_scheduling: bool = True) -> RunResult:
    """Run ``plan`` (real time or lockstep) for ``plan.duration_s``; leave a finished bag.

    In real time every node gets its :func:`node_scheduling` (``realtime_scheduling=False``: all
    time-shared, as before), and every node must have started within ``start_timeout_s`` of the spawn
    (measured: 6-10 s on an idle 2-core machine, 50 s with four other graphs and test suites running).
    """
    with _sigterm_as_interrupt():
        return _run_graph(plan, run_dir, bag, lockstep, echo_logs, env, start_timeout_s, realtime_scheduling)


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """SIGTERM (``timeout``, systemd, a container stop) stops a run like Ctrl-C: the nodes are stopped and the bag
    finalised, never left running as orphans of a killed runner."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(_signum, _frame):
        raise KeyboardInterrupt
    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _run_graph(plan, run_dir, bag, lockstep, echo_logs, env, start_timeout_s, realtime_scheduling) -> RunResult:
    run_dir = Path(run_dir)
    has_recorder = any(n.executable == "bag_recorder" for n in plan.nodes)
    bag = Path(bag) if bag is not None else (run_dir / "bag" if has_recorder else None)
    if bag is not None and bag.exists():
        if any(bag.iterdir()):
            from flightwind_ros.core.params import ConfigError
            raise ConfigError("--bag", str(bag), "the bag folder exists and is not empty: choose another "
                              "(a bag is never overwritten)")
        bag.rmdir()
    paths = prepare(plan, run_dir, bag, lockstep, start_timeout_s)
    env = run_environment(env)
    log.info("run %s: %s, %.1f s, ROS_DOMAIN_ID=%s, folder %s", plan.name, "lockstep" if lockstep else "real time",
             plan.duration_s, env["ROS_DOMAIN_ID"], run_dir)
    wall0 = time.monotonic()
    if lockstep:
        return _run_lockstep(plan, run_dir, bag, paths, env, echo_logs, wall0)
    procs: list[_Proc] = []
    sched_report: dict[str, str] = {}
    scenario_start_ns = None
    failed = None
    reason = ""
    spawn_ns = time.time_ns()
    try:
        # every process at once: they import and build their core objects in parallel; the recorder's
        # wait for publishers and the nodes' start-up gates then start their timers together
        for n in plan.nodes:
            cmd = node_command(n.executable) + ["--ros-args", "-r", f"__node:={n.name}"]
            for f in paths["params"][n.name]:
                cmd += ["--params-file", f]
            pr = _Proc(n.name, cmd, env, echo=echo_logs)
            procs.append(pr)
            # applied once the node has started (below): its imports, set-up and warm-up run time-shared,
            # so seconds of start-up work at a real-time priority cannot starve the nodes already running;
            # until then at STARTUP_SCHEDULING's nice -10, ahead of unrelated time-shared work
            pr.sched = node_scheduling(n) if realtime_scheduling else None
            if pr.sched is not None:
                STARTUP_SCHEDULING.apply(pr.p.pid)
        # the scenario's time starts when every node runs its timers (start-up gates open)
        t_wait = time.monotonic() + start_timeout_s
        ours = [pr for pr, n in zip(procs, plan.nodes) if n.ours]

        lock = threading.Lock()

        def apply_one(pr: _Proc) -> None:
            with lock:
                if pr.sched is not None and pr.name not in sched_report and pr.poll() is None:
                    applied = pr.sched.apply(pr.p.pid)
                    sched_report[pr.name] = applied
                    (log.info if applied == pr.sched.describe() else log.warning)("%s: %s", pr.name, applied)

        def apply_scheduling() -> None:
            for pr in procs:
                if pr.started.is_set():
                    apply_one(pr)
        # at once from the log pump: a node's first ticks run at its real-time priority, not time-shared until
        # this loop's next poll (measured under load: 50-80 ms stalls of the plants at the scenario's start)
        for pr in procs:
            pr.on_started = apply_one
        while failed is None and not all(pr.started.is_set() for pr in ours):
            apply_scheduling()
            for pr in procs:
                if pr.poll() is not None:
                    failed = pr.name
                    reason = f"{pr.name} exited at start-up ({_describe_exit(pr.poll())}); last log lines:\n  " + \
                        "\n  ".join(list(pr.tail)[-8:])
                    break
            if failed is None and time.monotonic() > t_wait:
                late = [pr.name for pr in ours if not pr.started.is_set()]
                failed, reason = late[0], f"{', '.join(late)} did not start within {start_timeout_s:g} s"
            time.sleep(0.02)
        apply_scheduling()
        t_start = time.monotonic()
        scenario_start_ns = time.time_ns()   # ROS time of real-time nodes = system clock
        startup = startup_report(procs)
        if startup.get("all_started_s") is not None:
            log.info("all %d nodes started %.2f s after the first was spawned", len(ours), startup["all_started_s"])
        while failed is None and time.monotonic() - t_start < plan.duration_s:
            for pr in procs:
                rc = pr.poll()
                if rc is not None:
                    failed = pr.name
                    reason = f"{pr.name} exited early ({_describe_exit(rc)}); last log lines:\n  " + \
                        "\n  ".join(list(pr.tail)[-8:])
                    break
            time.sleep(0.05)
    finally:
        scenario_end_ns = time.time_ns()
        # real time only for the scenario window: shutdown and finalisation run time-shared, so a node
        # that misbehaves while stopping cannot hold a CPU at a real-time priority
        for pr in procs:
            if pr.sched is not None and pr.name in sched_report and pr.poll() is None:
                TIME_SHARED.apply(pr.p.pid)
        # every node at once, then the recorder: it records until everything else has stopped
        t_stop = time.monotonic()
        is_rec = [pr.name == "bag_recorder" or "recorder" in pr.name for pr in procs]
        codes = stop_together([pr for pr, r in zip(procs, is_rec) if not r])
        codes.update(stop_together([pr for pr, r in zip(procs, is_rec) if r]))
        stop_s = time.monotonic() - t_stop
        stopped_ns = time.time_ns()
        for pr in procs:
            rc = codes[pr.name]
            if failed is None and rc not in (0, -signal.SIGINT, 130):
                failed, reason = pr.name, f"{pr.name} failed at shutdown ({_describe_exit(rc)})"
    wall = time.monotonic() - wall0
    if failed:
        log.error("run stopped: %s", reason)
    startup = startup_report(procs)
    startup["stop_s"] = round(stop_s, 3)
    stats = collect_stats(paths["stats_dir"])
    real_time = real_time_report(stats)
    real_time["stall_warnings"] = {pr.name: pr.stall_warnings for pr in procs if pr.stall_warnings}
    losses = _recording_losses(stats)
    degraded = degradation(real_time, losses) if failed is None else []
    if degraded:
        log.warning("run %s", status_line(True, degraded))
    return RunResult(failed is None, run_dir, bag, False, wall, failed, reason, stats,
                     {"scheduling": sched_report, "spawn_ns": spawn_ns, "scenario_start_ns": scenario_start_ns,
                      "scenario_end_ns": scenario_end_ns, "stopped_ns": stopped_ns, "startup": startup,
                      "real_time": real_time, "recording": losses}, degraded)


def _recording_losses(stats: dict) -> dict | None:
    """The recorder's loss record (its stats' ``losses``; None without a recorder)."""
    return next((st["losses"] for st in stats.values() if "losses" in st), None)


def _run_lockstep(plan: GraphPlan, run_dir: Path, bag: Path | None, paths: dict, env: dict, echo: bool,
                  wall0: float) -> RunResult:
    plan_file = run_dir / "lockstep_plan.json"
    summary = run_dir / "lockstep_summary.json"
    plan_file.write_text(json.dumps({
        "duration_s": plan.duration_s, "summary_file": str(summary),
        "nodes": [{"name": n.name, "executable": n.executable, "params_files": paths["params"][n.name]}
                  for n in plan.nodes]}, indent=1), encoding="utf-8")
    pr = _Proc("lockstep", [sys.executable, "-m", "flightwind_ros.graph.lockstep", str(plan_file)], env, echo=echo)
    try:
        rc = pr.p.wait()
    except KeyboardInterrupt:
        rc = pr.stop()
    pr.t.join(2.0)
    wall = time.monotonic() - wall0
    ok = rc == 0
    reason = "" if ok else f"lockstep process {_describe_exit(rc)}; last log lines:\n  " + "\n  ".join(list(pr.tail)[-8:])
    summ = json.loads(summary.read_text()) if summary.exists() else {}
    if not ok:
        log.error("run stopped: %s", reason)
    stats = collect_stats(paths["stats_dir"])
    summ["recording"] = _recording_losses(stats)
    degraded = degradation(None, summ["recording"]) if ok else []
    return RunResult(ok, run_dir, bag, True, wall, None if ok else "lockstep", reason, stats, summ, degraded)
