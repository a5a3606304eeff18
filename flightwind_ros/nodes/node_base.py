"""Shared machinery of every flightwind node: parameters, QoS, timers, stats, ``main()``.

A node is a subclass of :class:`FlightwindNode` that sets ``NODE_NAME``,
``SCHEMA`` (its core parameters), ``PUBLICATIONS`` (relative topic -> (type,
QoS kind), which also tells the recorder what to record) and implements
:meth:`FlightwindNode.setup` (build the core object, publishers,
subscriptions) and :meth:`FlightwindNode.start` (create the timers). Nodes do
no physics: they turn parameters into core objects, call ``step`` from timers
and callbacks, and publish.

Start-up gate: with ``min_subscribers > 0`` the node starts its timers only
when each of its publishers has that many subscribers (the recorder), so the
first message is not lost to DDS discovery; ``start_timeout_s`` bounds the wait.

Statistics: with ``stats_file`` set, the node writes at exit a JSON file with
its per-topic publish counts, per-timer lateness samples (p50/p99/max), CPU time
and wall time; ``scripts/bench_graph`` and the tests read them. With
``latency_trace`` the nodes of the quadrotor loop also store, per trace point,
the IMU stamp of each sample and the clock time the point was passed
(:meth:`FlightwindNode.trace`); the bench joins them on the stamp for its
per-hop breakdown.
"""
from __future__ import annotations

import gc
import json
import logging
import os
import resource
import sys
import time
from typing import Callable

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

from flightwind_ros.core.errors import SimulationError
from flightwind_ros.core.params import ConfigError, Param, ParamSchema

from .ros_params import declare_schema, merge_schemas, params_file_from_args

# ------------------------------------------------------------------ QoS (REP 2003)
#: Publishers of streams: reliable, so both best-effort subscribers and the reliable recorder match;
#: a deep history (4 s at 250 Hz) keeps a briefly slow recorder from losing samples and keeps
#: ``publish`` from blocking on its acknowledgements (a full reliable history blocks the writer).
STREAM_PUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                            reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: Subscribers of sensor streams: best effort, shallow (newest sample wins).
SENSOR_SUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                            reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
#: Subscribers that act on the newest sample only (a controller's state input, like a flight stack's
#: latest-value topic): best effort, depth 1, so after a stall the stale samples are overwritten, not
#: worked through one by one.
NEWEST_ONLY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                             reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
#: Subscribers that must see every sample of a stream (the estimator integrates each IMU sample):
#: reliable (the publishers are) with a queue that rides out a ~200 ms stall at 250 Hz. Measured with
#: best effort under load: 2-3 % of the IMU samples never reached the estimator.
SENSOR_QUEUE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                              reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: Commands: reliable, depth 10, both sides.
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: Publishers of commands: reliable, keep last 1000. A reliable writer with a full keep-last history drops its
#: oldest unacknowledged sample: with depth 10, a recorder held off the CPU for 40 ms lost motor commands
#: (measured beside a CPU hog: 73 of 3904 in 15 s). The subscribers keep their shallow COMMAND_QOS queues.
COMMAND_PUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                             reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
#: Static data (planned path, run info): reliable, transient local, the last one kept.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)

def lockstep_qos(qos) -> QoSProfile:
    """A subscription QoS for the lockstep loop: reliable, keep last >= 1000, durability kept."""
    if isinstance(qos, int):
        qos = QoSProfile(depth=qos)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(1000, qos.depth),
                      reliability=ReliabilityPolicy.RELIABLE, durability=qos.durability)


#: logged once a node's timers run; the graph runner starts the scenario clock when every node said it
STARTED_MARK = "flightwind node started"
#: logged once a node has built its core objects and warmed up, before it waits at its start-up gate, with the
#: CPU seconds spent so far (imports included) and the set-up / warm-up times (the runner's start-up report)
READY_MARK = "flightwind node ready"
#: starts the warning a node logs while a timer call is at least STALL_WARN_NS late (at most once a second per timer)
STALL_MARK = "real time degraded"
#: a timer call this late (ns) is a stall: logged at once with STALL_MARK and counted in the stats
STALL_WARN_NS = 50_000_000

QOS_KINDS = {"stream": STREAM_PUB_QOS, "command": COMMAND_PUB_QOS, "latched": LATCHED_QOS}

COMMON_SCHEMA = ParamSchema("node", [
    Param("stats_file", "", "write publish counts, timer lateness and CPU time here at exit ('' = off)"),
    Param("min_subscribers", 0, "start timers only once every publisher has this many subscribers",
          min=0, max=100),
    Param("gate_node", "", "with min_subscribers: the subscriber node to wait for on every topic (e.g. the "
          "recorder; '' = any subscribers)"),
    Param("start_timeout_s", 10.0, "longest wait for min_subscribers before starting anyway", "s",
          min=0.0, max=600.0),
    Param("latency_trace", False, "record (stamp, clock time) pairs at the quadrotor loop's trace points "
          "(IMU publish/receive, estimate publish/receive, command publish) into the stats file"),
])


def percentile_summary(samples_ns: list[int]) -> dict:
    """p50/p99/max (ms) and count of a list of nanosecond samples."""
    if not samples_ns:
        return {"count": 0, "p50_ms": None, "p99_ms": None, "max_ms": None}
    s = sorted(samples_ns)
    n = len(s)

    def q(f):
        return s[min(n - 1, int(round(f * (n - 1))))] * 1e-6
    return {"count": n, "p50_ms": q(0.5), "p99_ms": q(0.99), "max_ms": s[-1] * 1e-6}


class RateTimer:
    """A node-clock timer at ``rate_hz`` that records how late each call is (ns).

    Lateness is measured against the rcl timer's own schedule (the call's due time is
    ``now + time_until_next_call - period`` inside the callback), not against the clock time
    read when the timer object was made: the two differ by however long ``create_timer`` took
    (measured: up to 4 ms when a higher-priority process ran in between), which used to show up
    as a constant offset on every call. When rcl skipped calls (a call later than a period),
    the lateness is counted from the first skipped due time.

    Deadline accounting (real time): a *deadline miss* is a call that began after the next call was
    already due (lateness >= one period); *skipped* calls are the due times rcl dropped; a *stall* is a call
    at least :data:`STALL_WARN_NS` late, logged at once (``STALL_MARK``, once a second at most). The
    timer's real-time factor is calls x period over the span of its due times (1.0 = no call lost).
    """

    def __init__(self, node: "FlightwindNode", name: str, rate_hz: float, callback: Callable[[], None]):
        self.name = name
        self.period_ns = int(round(1e9 / rate_hz))
        self.rate_hz = rate_hz
        self.callback = callback
        self.calls = 0
        self.lateness_ns: list[int] = []
        #: clock time the present call was due (its grid time: now minus its lateness)
        self.nominal_ns = 0
        self._last_due: int | None = None
        self._first_due: int | None = None
        self.missed = 0
        self.skipped = 0
        self.stalls = 0
        self.max_late_ns = 0
        self._warned_ns = 0
        self._node = node
        self._clock = node.get_clock()
        self._t0 = self._clock.now().nanoseconds
        # under lockstep the event loop calls _fire() itself at the timer's deadlines (no rcl timer)
        self.timer = None if node.externally_driven else node.create_timer(self.period_ns * 1e-9, self._fire)

    @property
    def origin_ns(self) -> int:
        """Clock time the timer's grid starts from (its calls are due at origin + k * period)."""
        return self._t0

    def due_after_ns(self, t_ns: int) -> int:
        """The first deadline strictly after clock time ``t_ns`` (lockstep: without reading the clock)."""
        return self._t0 + ((t_ns - self._t0) // self.period_ns + 1) * self.period_ns

    def next_deadline_ns(self) -> int:
        """Clock time of the next call."""
        if self.timer is not None:
            tun = self.timer.time_until_next_call()
            if tun is not None:
                return self._clock.now().nanoseconds + tun
        return self.due_after_ns(self._clock.now().nanoseconds)

    def _account(self, due: int, late: int, now: int) -> None:
        """Deadline misses, skipped calls, stalls (real time only: lockstep calls are never late)."""
        if self._first_due is None:
            self._first_due = due
        elif due - self._last_due > self.period_ns:
            self.skipped += int(round((due - self._last_due) / self.period_ns)) - 1
        if late >= self.period_ns:
            self.missed += 1
        self.max_late_ns = max(self.max_late_ns, late)
        if late >= STALL_WARN_NS:
            self.stalls += 1
            if now - self._warned_ns >= 1_000_000_000:
                self._warned_ns = now
                self._node.get_logger().warning(
                    f"{STALL_MARK}: timer {self.name} ({self.rate_hz:g} Hz) ran {late * 1e-6:.0f} ms late; "
                    f"so far {self.missed} deadline misses, {self.skipped} calls skipped")

    def deadline_stats(self) -> dict:
        """Deadline misses, skipped calls, stalls, longest stall (ms) and real-time factor of this timer."""
        span = None if self._first_due is None else self._last_due - self._first_due + self.period_ns
        return {"deadline_misses": self.missed, "skipped_calls": self.skipped, "stalls": self.stalls,
                "longest_stall_ms": self.max_late_ns * 1e-6,
                "real_time_factor": self.calls * self.period_ns / span if span else None}

    def _fire(self) -> None:
        now = self._clock.now().nanoseconds
        tun = self.timer.time_until_next_call() if self.timer is not None else None
        if tun is None:   # driven by the lockstep loop at its deadlines: the grid from the start time
            due = self._t0 + (now - self._t0) // self.period_ns * self.period_ns
            late = now - due
        else:
            due = now + tun - self.period_ns
            first = due if self._last_due is None else min(due, self._last_due + self.period_ns)
            late = now - first
            self._account(due, late, now)
        self._last_due = due
        self.nominal_ns = due
        if len(self.lateness_ns) < 2_000_000:
            self.lateness_ns.append(late)
        self.calls += 1
        if self._node.tracing:
            self._node.trace(f"timer.{self.name}", now - late, now)
            self.callback()
            self._node.trace(f"callback.{self.name}", now, self._clock.now().nanoseconds)
        else:
            self.callback()


class GcWatch:
    """Durations of the garbage collector's pauses (per generation) since :meth:`reset`."""

    def __init__(self):
        self.pauses_ns: dict[int, list[int]] = {0: [], 1: [], 2: []}
        self._t = 0
        if self._cb not in gc.callbacks:
            gc.callbacks.append(self._cb)

    def reset(self) -> None:
        for v in self.pauses_ns.values():
            v.clear()

    def _cb(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t = time.perf_counter_ns()
        else:
            lst = self.pauses_ns[info["generation"]]
            if len(lst) < 100_000:
                lst.append(time.perf_counter_ns() - self._t)

    def summary(self) -> dict:
        return {f"gen{g}": {"count": len(v), "total_ms": sum(v) * 1e-6, "max_ms": max(v) * 1e-6 if v else 0.0}
                for g, v in self.pauses_ns.items()}


#: one per process (the lockstep container composes several nodes in one)
GC_WATCH = GcWatch()


class FlightwindNode(Node):
    """Base of every flightwind node (see the module docstring)."""

    NODE_NAME = "flightwind_node"
    NAMESPACE = ""
    SCHEMA: ParamSchema = ParamSchema("empty", [])
    #: relative topic -> (message type ``pkg/msg/Type``, QoS kind: stream | command | latched)
    PUBLICATIONS: dict[str, tuple[str, str]] = {}
    #: schema parameters the node applies while it runs (writable ROS parameters, see
    #: :meth:`apply_pending_parameters`); every other parameter is read-only
    TUNABLE: tuple[str, ...] = ()

    @classmethod
    def full_schema(cls) -> ParamSchema:
        """The node's schema plus the parameters every node has."""
        return merge_schemas(cls.NODE_NAME, [COMMON_SCHEMA, cls.SCHEMA])

    @classmethod
    def recorded_topics(cls, namespace: str | None = None) -> dict[str, tuple[str, str]]:
        """Absolute topic -> (type, QoS kind) of what this node publishes."""
        ns = (cls.NAMESPACE if namespace is None else namespace).rstrip("/")
        return {(t if t.startswith("/") else f"{ns}/{t}"): v for t, v in cls.PUBLICATIONS.items()}

    def __init__(self, autostart: bool = True, **kwargs):
        #: composed in the lockstep process: its loop calls the timers and delivers every message
        self.externally_driven = not autostart
        kwargs.setdefault("namespace", self.NAMESPACE or None)
        if kwargs["namespace"] is None:
            del kwargs["namespace"]
        super().__init__(self.NODE_NAME, **kwargs)
        source = params_file_from_args(kwargs.get("cli_args") or sys.argv)
        self.params = declare_schema(self, self.full_schema(), source=source, tunable=self.TUNABLE)
        self._pending_params: dict = {}
        if self.TUNABLE:
            self.add_on_set_parameters_callback(self._on_set_parameters)
        self.tracing = bool(self.params.get("latency_trace"))
        self.timers_: list[RateTimer] = []
        self.pubs: dict[str, object] = {}
        self.pub_counts: dict[str, int] = {}
        self.started = False
        self._trace: dict[str, tuple[list[int], list[int]]] | None = None
        self.gc_watch = GC_WATCH
        self._wall0 = time.monotonic()
        self._cpu0 = time.process_time()
        t0 = time.perf_counter()
        self.setup()
        t1 = time.perf_counter()
        # warm up now, while the other processes still import and discovery runs, not once the gate opens:
        # the graph's start-up then ends with the slowest node's set-up instead of set-up + warm-up
        self.warm_up()
        self._warm_up_s = time.perf_counter() - t1
        self._gate_deadline = time.monotonic() + self.params["start_timeout_s"]
        if not autostart:
            pass   # the lockstep loop calls _begin() once every node exists
        elif self.params["min_subscribers"] > 0 and self.pubs:
            self.get_logger().info(f"{READY_MARK} (CPU {time.process_time():.2f} s, set-up {1e3 * (t1 - t0):.0f} ms, "
                                   f"warm-up {1e3 * self._warm_up_s:.0f} ms); waiting for subscribers")
            self._gate = self.create_timer(0.02, self._check_gate, clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self._begin()

    # QoS event handlers (incompatible QoS, liveliness, ...) are not created: each adds entities to
    # every executor wait set, and the lockstep loop waits thousands of times per simulated second.
    def create_subscription(self, *args, **kwargs):
        from rclpy.event_handler import SubscriptionEventCallbacks

        kwargs.setdefault("event_callbacks", SubscriptionEventCallbacks(use_default_callbacks=False))
        if self.externally_driven:
            # lockstep delivers every message of an instant (its loop counts them): nothing may be dropped
            # or overwritten by a shallow or best-effort queue before the loop takes it
            args = list(args)
            qos = kwargs.pop("qos_profile", None) if len(args) < 4 else args.pop(3)
            kwargs["qos_profile"] = lockstep_qos(qos)
        return super().create_subscription(*args, **kwargs)

    def create_publisher(self, *args, **kwargs):
        from rclpy.event_handler import PublisherEventCallbacks

        kwargs.setdefault("event_callbacks", PublisherEventCallbacks(use_default_callbacks=False))
        return super().create_publisher(*args, **kwargs)

    # ------------------------------------------------------------------ to override
    def setup(self) -> None:
        """Build the core object, publishers and subscriptions (called once, in __init__)."""

    def start(self) -> None:
        """Create the timers (called once the start-up gate opens)."""

    def finish(self) -> None:
        """Release resources at shutdown (close files); called before the node is destroyed."""

    def check_parameters(self, values: dict, changed: dict) -> None:
        """Raise :class:`ConfigError` when the validated ``values`` (all parameters, ``changed`` among them)
        cannot be applied (e.g. a controller design without a solution); called before a change is accepted."""

    def apply_parameters(self, changed: dict) -> None:
        """Apply accepted parameter changes (name -> validated value) to the core objects; called at a
        step boundary by :meth:`apply_pending_parameters`. ``self.params`` already holds the new values."""

    def warm_up(self) -> None:
        """Run the hot path once on throwaway copies before the timers start (load compiled kernels,
        first-call imports), so the first real samples do not pay for it; override in hot nodes."""

    # ------------------------------------------------------------------ helpers
    def publisher(self, topic: str):
        """Publisher for a relative topic declared in PUBLICATIONS (QoS from its kind)."""
        import importlib

        msgtype, kind = self.PUBLICATIONS[topic]
        pkg, _, name = msgtype.split("/")
        cls = getattr(importlib.import_module(f"{pkg}.msg"), name)
        pub = self.create_publisher(cls, topic, QOS_KINDS[kind])
        self.pubs[topic] = pub
        self.pub_counts[topic] = 0
        return pub

    def publish(self, topic: str, msg) -> None:
        """Publish on a PUBLICATIONS topic, counting messages for the stats."""
        self.pubs[topic].publish(msg)
        self.pub_counts[topic] += 1

    def rate_timer(self, name: str, rate_hz: float, callback: Callable[[], None]) -> RateTimer:
        """A timer on the node clock (sim time under lockstep) that measures its lateness."""
        t = RateTimer(self, name, rate_hz, callback)
        self.timers_.append(t)
        return t

    def now_ns(self) -> int:
        """Node clock now (ns): simulated time under use_sim_time."""
        return self.get_clock().now().nanoseconds

    def stamp(self):
        """Header stamp from the node clock."""
        return self.get_clock().now().to_msg()

    def trace(self, point: str, stamp_ns: int, now_ns: int | None = None) -> None:
        """Record that the sample stamped ``stamp_ns`` passed ``point`` now (only with ``latency_trace``)."""
        if self._trace is None:
            self._trace = {}
        st, at = self._trace.setdefault(point, ([], []))
        if len(st) < 2_000_000:
            st.append(stamp_ns)
            at.append(self.now_ns() if now_ns is None else now_ns)

    def _on_set_parameters(self, parameters) -> "SetParametersResult":
        """Live tuning: validate a change with the node's schema (range, type, cross checks, and
        :meth:`check_parameters`) and queue it for the next step boundary; a rejection carries the
        schema's message and changes nothing."""
        from rcl_interfaces.msg import SetParametersResult

        changed = {}
        for p in parameters:
            if p.name in self.params:
                v = p.value
                changed[p.name] = list(v) if not isinstance(v, (bool, int, float, str)) else v
        if not changed:
            return SetParametersResult(successful=True)   # use_sim_time and other rclpy parameters
        try:
            values = self.full_schema().validate({**self.params, **self._pending_params, **changed})
            self.check_parameters(values, changed)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self._pending_params.update({k: values[k] for k in changed})
        self.get_logger().info(f"parameters accepted, applied at the next step: {changed}")
        return SetParametersResult(successful=True)

    def apply_pending_parameters(self) -> None:
        """At a step boundary: move the accepted changes into ``self.params`` and :meth:`apply_parameters`."""
        if self._pending_params:
            changed, self._pending_params = self._pending_params, {}
            self.params.update(changed)
            self.apply_parameters(changed)

    def _check_gate(self) -> None:
        need = self.params["min_subscribers"]
        who = self.params["gate_node"]
        if who:
            ok = all(sum(i.node_name == who for i in self.get_subscriptions_info_by_topic(p.topic_name)) >= need
                     for p in self.pubs.values())
        else:
            ok = all(p.get_subscription_count() >= need for p in self.pubs.values())
        if ok or time.monotonic() > self._gate_deadline:
            if not ok:
                self.get_logger().warning(
                    f"start-up gate: not every publisher has {self.params['min_subscribers']} subscriber(s) "
                    f"after {self.params['start_timeout_s']} s; starting anyway")
            self.destroy_timer(self._gate)
            self._begin()

    def _begin(self) -> None:
        if not self.started:
            self.started = True
            # Everything built so far (modules, core objects, kernels) lives to the end: move it out of
            # the collector's reach, so a full collection scans only what the loop allocates (measured:
            # a gen-2 collection over the start-up heap paused a node for ~60 ms).
            gc.collect()
            gc.freeze()
            self.gc_watch.reset()
            self.start()
            self.get_logger().info(f"{STARTED_MARK} (warm-up {1e3 * self._warm_up_s:.0f} ms)")

    def flush_publishers(self, timeout_s: float = 1.0) -> None:
        """Wait until reliable subscribers acknowledged the last messages (the recorder gets the final ones)."""
        from rclpy.duration import Duration

        for p in self.pubs.values():
            try:
                p.wait_for_all_acked(Duration(seconds=timeout_s))
            except Exception:  # best-effort publishers / shut-down contexts: nothing to wait for
                pass

    def stats(self) -> dict:
        """Counts, lateness and CPU figures of this node so far."""
        ru = resource.getrusage(resource.RUSAGE_SELF)
        wall = time.monotonic() - self._wall0
        cpu = time.process_time() - self._cpu0
        return {
            "node": self.get_fully_qualified_name(),
            "pid": os.getpid(),
            "published": dict(self.pub_counts),
            "timers": {t.name: {"rate_hz": t.rate_hz, "calls": t.calls,
                                "lateness": percentile_summary(t.lateness_ns), **t.deadline_stats()}
                       for t in self.timers_},
            "cpu_s": cpu, "wall_s": wall, "cpu_percent": 100.0 * cpu / wall if wall > 0 else None,
            "max_rss_mb": ru.ru_maxrss / 1024.0,
            "gc": self.gc_watch.summary(),
            **({"trace": {k: {"stamp_ns": v[0], "clock_ns": v[1]} for k, v in self._trace.items()}}
               if self._trace else {}),
        }

    def write_stats(self) -> None:
        """Write :meth:`stats` to ``stats_file`` when set."""
        path = self.params.get("stats_file")
        if path:
            tmp = f"{path}.tmp"
            with open(tmp, "w", encoding="utf-8") as fh:
                json.dump(self.stats(), fh, indent=1)
            os.replace(tmp, path)


#: set by SIGINT/SIGTERM in this process (the node's main loop or the lockstep loop); a callback that waits on
#: an outside peer (the MAVLink bridge under lockstep) polls it so a stop is never held up by the wait
_STOP_REQUESTED = [False]


def request_stop() -> None:
    """Mark this process as stopping (signal handlers call it)."""
    _STOP_REQUESTED[0] = True


def stop_requested() -> bool:
    """True once SIGINT/SIGTERM arrived in this process."""
    return _STOP_REQUESTED[0]


class StopFlag:
    """Set by SIGINT/SIGTERM; the spin loop checks it between callbacks."""

    def __init__(self):
        self.stop = False
        self.signal = None

    def install(self) -> None:
        import signal

        def handler(signum, _frame):
            self.stop = True
            self.signal = signal.Signals(signum).name
            request_stop()
        signal.signal(signal.SIGINT, handler)
        signal.signal(signal.SIGTERM, handler)
        signal.signal(signal.SIGXCPU, lambda _s, _f: demote_to_time_sharing())


def demote_to_time_sharing() -> None:
    """SIGXCPU (the runner's RLIMIT_RTTIME guard): this real-time process computed too long without
    blocking; continue under the normal time-sharing scheduler instead of starving the machine."""
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setscheduler(int(tid), os.SCHED_OTHER, os.sched_param(0))
        except OSError:
            pass
    print("real-time CPU budget exceeded (a callback ran >= 0.5 s without blocking): continuing "
          "time-shared (SCHED_OTHER)", file=sys.stderr, flush=True)


def make_executor():
    """EventsExecutor (2-3x the single-threaded executor's throughput here), else single-threaded."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    except ImportError:  # pragma: no cover - older rclpy
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor()


def run_node(cls: type[FlightwindNode], args: list[str] | None = None) -> int:
    """Run one node until SIGINT/SIGTERM; return an exit code.

    rclpy's own signal handlers are not installed: with them, ``EventsExecutor.spin()``
    neither returns on SIGINT nor idles (measured: 90 % CPU for a 10 Hz timer). Instead
    Python handlers set a flag checked between ``spin_once`` calls, so shutdown is clean
    (``finish()`` closes files, stats are written) on SIGINT and SIGTERM alike.
    A bad parameter exits with code 2 and one line naming the file, parameter, value and
    allowed range; a SimulationError exits with code 3.
    """
    from rclpy.signals import SignalHandlerOptions

    logging.basicConfig(level=logging.INFO, stream=sys.stderr)
    flag = StopFlag()
    flag.install()
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    except Exception as exc:  # rcl rejects malformed --ros-args / parameter files here
        print(f"{cls.NODE_NAME}: cannot start: {exc}", file=sys.stderr, flush=True)
        return 2
    node = None
    rc = 0
    try:
        node = cls()
        executor = make_executor()
        executor.add_node(node)
        while not flag.stop and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except ConfigError as exc:
        print(f"{cls.NODE_NAME}: configuration error: {exc}", file=sys.stderr, flush=True)
        rc = 2
    except SimulationError as exc:
        print(f"{cls.NODE_NAME}: simulation stopped: {exc}", file=sys.stderr, flush=True)
        rc = 3
    except KeyboardInterrupt:
        pass
    finally:
        if node is not None:
            try:
                node.finish()
                node.write_stats()
                node.flush_publishers()
            finally:
                node.destroy_node()
        rclpy.try_shutdown()
    return rc
