"""The graph runner: what ``ros2 launch`` would do, for a graph scenario.

Real time: every node is its own process (the console script, or ``python -m`` when the
script is not installed) with its resolved parameter file; the recorder starts first and
every other node waits (start-up gate) until its publishers have a subscriber, so the bag
holds every message. Logs are prefixed ``[node]``. If a node exits before the end, the
others are stopped and the run reports which one and why (exit code, last log lines).
At the end: SIGINT to every node (the recorder last, so it records the final messages),
then SIGTERM and SIGKILL after timeouts, by PID. Lockstep: one process composes the nodes
(:mod:`flightwind_ros.graph.lockstep`).

Every run gets its own ``ROS_DOMAIN_ID`` (unless the user set one) and discovery on
loopback only, so concurrent runs never hear each other.
"""
from __future__ import annotations

import json
import logging
import os
import random
import resource
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path


from .scenario import GraphPlan

log = logging.getLogger("flightwind.run")


# ----------------------------------------------------------------------------- scheduling
@dataclass(frozen=True)
class Scheduling:
    """How the kernel schedules one node process in a real-time run.

    ``policy`` ``fifo`` (SCHED_FIFO, fixed priority 1-99, what a Linux autopilot gives its
    sensor -> estimator -> controller chain), ``rr`` (SCHED_RR) or ``other`` (the normal time-sharing
    scheduler, ``nice`` -20..19); ``cpus`` pins the process to those CPUs (``None`` = all).
    A real-time policy the process may not use (no CAP_SYS_NICE / RLIMIT_RTPRIO) falls back to
    ``nice`` = ``fallback_nice`` with a logged note.
    """

    policy: str = "other"
    priority: int = 0
    nice: int = 0
    cpus: tuple[int, ...] | None = None
    fallback_nice: int = -10

    POLICIES = ("fifo", "rr", "other")

    @classmethod
    def from_dict(cls, d, key: str = "scheduling", source: str | None = None) -> "Scheduling":
        from flightwind_ros.core.params import ConfigError

        if not isinstance(d, dict):
            raise ConfigError(key, d, "expected {policy: fifo|rr|other, priority: 1-99, nice: -20..19, "
                                      "cpus: [..]}", source)
        unknown = set(d) - {"policy", "priority", "nice", "cpus", "fallback_nice"}
        if unknown:
            raise ConfigError(f"{key}.{sorted(unknown)[0]}", d[sorted(unknown)[0]],
                              "scheduling takes policy, priority, nice, cpus, fallback_nice", source)
        policy = str(d.get("policy", "other"))
        if policy not in cls.POLICIES:
            raise ConfigError(f"{key}.policy", policy, f"one of {cls.POLICIES}", source)
        prio = d.get("priority", 50 if policy != "other" else 0)
        if not isinstance(prio, int) or (policy != "other" and not 1 <= prio <= 99):
            raise ConfigError(f"{key}.priority", prio, "integer 1-99 for fifo/rr", source)
        for k in ("nice", "fallback_nice"):
            v = d.get(k, 0 if k == "nice" else -10)
            if not isinstance(v, int) or not -20 <= v <= 19:
                raise ConfigError(f"{key}.{k}", v, "integer -20..19", source)
        cpus = d.get("cpus")
        if cpus is not None:
            n = os.cpu_count() or 1
            if not isinstance(cpus, (list, tuple)) or not cpus or not all(isinstance(c, int) and 0 <= c < n
                                                                          for c in cpus):
                raise ConfigError(f"{key}.cpus", cpus, f"non-empty list of CPU numbers 0..{n - 1}", source)
            cpus = tuple(cpus)
        return cls(policy, prio if policy != "other" else 0, d.get("nice", 0), cpus, d.get("fallback_nice", -10))

    def as_dict(self) -> dict:
        return {"policy": self.policy, "priority": self.priority, "nice": self.nice,
                "cpus": list(self.cpus) if self.cpus else None, "fallback_nice": self.fallback_nice}

    def apply(self, pid: int) -> str:
        """Apply to every thread of ``pid`` (threads created later inherit); return what was applied."""
        tids = [pid]
        try:
            tids = sorted({pid, *(int(t) for t in os.listdir(f"/proc/{pid}/task"))})
        except OSError:
            pass
        applied = self.describe()
        for tid in tids:
            try:
                if self.cpus:
                    os.sched_setaffinity(tid, self.cpus)
                if self.policy == "other":
                    os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
                    if self.nice:
                        os.setpriority(os.PRIO_PROCESS, tid, self.nice)
                else:
                    pol = os.SCHED_FIFO if self.policy == "fifo" else os.SCHED_RR
                    try:
                        if tid == pid:
                            # runaway guard: a real-time thread that computes this long without blocking
                            # gets SIGXCPU (the node then demotes itself to time-sharing, node_base) and,
                            # at the hard limit, is killed; a spinning real-time node starved the machine
                            resource.prlimit(pid, resource.RLIMIT_RTTIME, RT_CPU_LIMIT_US)
                        os.sched_setscheduler(tid, pol, os.sched_param(self.priority))
                    except PermissionError:
                        try:
                            os.setpriority(os.PRIO_PROCESS, tid, self.fallback_nice)
                            applied = f"nice {self.fallback_nice} (SCHED_{self.policy.upper()} not permitted)"
                        except PermissionError:
                            applied = f"default (neither SCHED_{self.policy.upper()} nor nice permitted)"
            except (ProcessLookupError, FileNotFoundError):
                continue   # a thread (or the process) ended meanwhile
        return applied

    def describe(self) -> str:
        what = (f"SCHED_{self.policy.upper()} priority {self.priority}" if self.policy != "other"
                else f"SCHED_OTHER nice {self.nice}")
        return what + (f", CPUs {list(self.cpus)}" if self.cpus else "")


#: RLIMIT_RTTIME (soft, hard) of a real-time node, µs of CPU without a blocking call: at the soft limit the
#: node gets SIGXCPU and continues time-shared (a callback longer than 0.5 s is a bug in a real-time node),
#: at the hard limit the kernel kills it
RT_CPU_LIMIT_US = (500_000, 5_000_000)

#: Default scheduling of our executables in real-time runs (a scenario's ``nodes.<name>.scheduling``
#: replaces it). The quadrotor's sensor -> estimator -> controller chain gets the highest fixed
#: priorities, downstream above upstream so a sample goes through the chain before its producer
#: continues with slower work, as a Linux autopilot schedules its IMU driver, estimator and rate
#: controller; the other nodes come next in rate-monotonic order (125 Hz trajectory and wind, then the
#: 100 Hz turbine chain), so that they hold their rates ahead of unrelated time-sharing work. The
#: recorder gets the lowest real-time priority: it runs whenever the nodes are idle, and is never
#: starved by time-shared work. Time-shared, it was (measured at start-up,
#: with the other nodes still importing): its reliable readers stopped acknowledging, the publishers'
#: histories filled, and their ``publish`` blocked for up to 330 ms: priority inversion through DDS
#: flow control.
DEFAULT_SCHEDULING: dict[str, Scheduling] = {
    "quad_controller": Scheduling("fifo", 82),      # 250 Hz chain
    "quad_sensors": Scheduling("fifo", 81),
    "quad_plant": Scheduling("fifo", 80),
    "trajectory": Scheduling("fifo", 70),           # 125 Hz timers (rate-monotonic: above the 100 Hz chain)
    "wind_field": Scheduling("fifo", 70),
    "grid_interface": Scheduling("fifo", 63),       # 100 Hz turbine chain, downstream above upstream
    "turbine_controller": Scheduling("fifo", 62),
    "turbine_plant": Scheduling("fifo", 61),
    "bag_recorder": Scheduling("fifo", 20),
}


#: what every node returns to at the end of the scenario window
TIME_SHARED = Scheduling("other", 0)


def node_scheduling(spec) -> Scheduling | None:
    """The scheduling of one node: the scenario's ``scheduling`` entry, else the default of its executable."""
    if spec.scheduling is not None:
        return Scheduling.from_dict(spec.scheduling)
    return DEFAULT_SCHEDULING.get(spec.executable)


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


class _Proc:
    def __init__(self, name: str, cmd: list[str], env: dict, log_tail: int = 30, echo: bool = True):
        self.name = name
        self.cmd = cmd
        self.tail: deque = deque(maxlen=log_tail)
        self.ready = threading.Event()
        self.started = threading.Event()
        self.p = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                  bufsize=1, start_new_session=True)
        self.echo = echo
        self.sched: Scheduling | None = None
        self.t = threading.Thread(target=self._pump, daemon=True)
        self.t.start()

    def _pump(self) -> None:
        for line in self.p.stdout:
            line = line.rstrip("\n")
            self.tail.append(line)
            if "recording to" in line:
                self.ready.set()
            if "flightwind node started" in line:
                self.started.set()
            if self.echo:
                sys.stderr.write(f"[{self.name}] {line}\n")
                sys.stderr.flush()

    def poll(self):
        return self.p.poll()

    def stop(self, sig_timeouts=((signal.SIGINT, 10.0), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0))) -> int:
        for sig, timeout in sig_timeouts:
            if self.p.poll() is not None:
                break
            try:
                self.p.send_signal(sig)
            except ProcessLookupError:
                break
            try:
                self.p.wait(timeout)
            except subprocess.TimeoutExpired:
                log.warning("%s (pid %d) did not stop on %s", self.name, self.p.pid, sig.name)
        rc = self.p.wait()
        self.t.join(2.0)
        return rc


def _describe_exit(rc: int) -> str:
    if rc < 0:
        try:
            return f"killed by {signal.Signals(-rc).name}"
        except ValueError:
            return f"killed by signal {-rc}"
    return {2: "exit code 2 (configuration error)", 3: "exit code 3 (simulation stopped)"}.get(rc, f"exit code {rc}")


def prepare(plan: GraphPlan, run_dir: Path, bag: Path | None, lockstep: bool) -> dict:
    """Write param files, run_info.json and the recorder's settings into ``run_dir``; return paths."""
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
        elif has_recorder and not lockstep:
            n.params["min_subscribers"] = 1
            n.params["gate_node"] = next(m.name for m in plan.nodes if m.executable == "bag_recorder")
    info = plan.run_info()
    info["lockstep"] = lockstep
    info_path.write_text(json.dumps(info, indent=1, default=str), encoding="utf-8")
    files = plan.write_param_files(run_dir / "params")
    return {"params": files, "stats_dir": stats_dir, "run_info": info_path}


def collect_stats(stats_dir: Path) -> dict:
    out = {}
    for f in sorted(Path(stats_dir).glob("*.json")):
        try:
            out[f.stem] = json.loads(f.read_text())
        except (OSError, ValueError):
            pass
    return out


def run_graph(plan: GraphPlan, run_dir: str | os.PathLike, bag: str | os.PathLike | None = None,
              lockstep: bool = False, echo_logs: bool = True, env: dict | None = None,
              start_timeout_s: float = 60.0, realtime_scheduling: bool = True) -> RunResult:
    """Run ``plan`` (real time or lockstep) for ``plan.duration_s``; leave a finished bag.

    In real time every node gets its :func:`node_scheduling` (``realtime_scheduling=False``: all
    time-shared, as before).
    """
    run_dir = Path(run_dir)
    has_recorder = any(n.executable == "bag_recorder" for n in plan.nodes)
    bag = Path(bag) if bag is not None else (run_dir / "bag" if has_recorder else None)
    if bag is not None and bag.exists():
        if any(bag.iterdir()):
            from flightwind_ros.core.params import ConfigError
            raise ConfigError("--bag", str(bag), "the bag folder exists and is not empty: choose another "
                              "(a bag is never overwritten)")
        bag.rmdir()
    paths = prepare(plan, run_dir, bag, lockstep)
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
    try:
        order = sorted(plan.nodes, key=lambda n: n.executable != "bag_recorder")
        for n in order:
            cmd = node_command(n.executable) + ["--ros-args", "-r", f"__node:={n.name}"]
            for f in paths["params"][n.name]:
                cmd += ["--params-file", f]
            pr = _Proc(n.name, cmd, env, echo=echo_logs)
            procs.append(pr)
            # applied once the node has started (below): its imports, set-up and warm-up run time-shared,
            # so seconds of start-up work at a real-time priority cannot starve the nodes already running
            pr.sched = node_scheduling(n) if realtime_scheduling else None
            if n.executable == "bag_recorder":
                if not pr.ready.wait(start_timeout_s):
                    failed, reason = n.name, "did not report 'recording to' in time"
                    break
        # the scenario's time starts when every node runs its timers (start-up gates open)
        t_wait = time.monotonic() + start_timeout_s

        def apply_scheduling() -> None:
            for pr in procs:
                if pr.sched is not None and pr.name not in sched_report and pr.started.is_set() \
                        and pr.poll() is None:
                    applied = pr.sched.apply(pr.p.pid)
                    sched_report[pr.name] = applied
                    (log.info if applied == pr.sched.describe() else log.warning)("%s: %s", pr.name, applied)
        while failed is None and time.monotonic() < t_wait and not all(
                pr.started.is_set() for pr, n in zip(procs, order) if n.ours):
            apply_scheduling()
            for pr in procs:
                if pr.poll() is not None:
                    failed = pr.name
                    reason = f"{pr.name} exited at start-up ({_describe_exit(pr.poll())}); last log lines:\n  " + \
                        "\n  ".join(list(pr.tail)[-8:])
                    break
            time.sleep(0.05)
        apply_scheduling()
        t_start = time.monotonic()
        scenario_start_ns = time.time_ns()   # ROS time of real-time nodes = system clock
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
        # the recorder last: it records until everything else has stopped
        for pr in sorted(procs, key=lambda p: p.name == "bag_recorder" or "recorder" in p.name):
            rc = pr.stop()
            if failed is None and rc not in (0, -signal.SIGINT, 130):
                failed, reason = pr.name, f"{pr.name} failed at shutdown ({_describe_exit(rc)})"
    wall = time.monotonic() - wall0
    if failed:
        log.error("run stopped: %s", reason)
    return RunResult(failed is None, run_dir, bag, False, wall, failed, reason, collect_stats(paths["stats_dir"]),
                     {"scheduling": sched_report, "scenario_start_ns": scenario_start_ns,
                      "scenario_end_ns": scenario_end_ns})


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
    return RunResult(ok, run_dir, bag, True, wall, None if ok else "lockstep", reason,
                     collect_stats(paths["stats_dir"]), summ)
