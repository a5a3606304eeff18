"""Lockstep: the graph's nodes composed in one process, driven by a clock loop.

Of the two designs for lockstep, (a) a clock master (the runner) that waits for a per-step
acknowledgement from every node process, and (b) the nodes composed into one process as a ROS 2
component container does, driven by a loop that advances the clock, this is (b):

* every node of the scenario is instantiated in one process (as a ROS 2 component
  container does), each with its own resolved parameter file and its simulated clock;
  they still talk only through topics (DDS, intra-process delivery), and the recorder
  records them like in a real-time run;
* the loop advances simulated time to the next timer deadline of any node (an event
  clock: no empty steps), publishes ``/clock``, calls the timers due then (node order), and
  delivers every message published since, and everything its consumers publish in turn
  (:class:`Dispatcher`, a fixed order, no wait sets) before time moves.

Why not (a): on these 2-core machines each lockstep instant would need a round trip
through every process (clock -> plant -> estimator -> controller -> plant -> ack), about
five DDS hops of 0.1-0.5 ms each, plus distributed termination detection to know that
data-triggered chains are complete; 500 instants per simulated second would make the
graph slower than real time. In one process, a chain completes inside one instant and the
order of callbacks within an instant is fixed (timers, then subscriptions in node and
creation order), so two runs with the same seed produce identical message data regardless
of machine load, and the run goes as fast as the CPU allows.

Ordering within an instant (what makes the graph reproduce the batch runner): timers due at
t run first (plant tick: integrate to t and sample the sensors; trajectory; wind), then the
data-triggered chain: estimator (IMU at t, then GPS/baro/mag of t) -> estimate(t) ->
controller -> motor_command(t), which the plant applies over [t, t + T) like the batch
runner's zero-order hold.
"""
from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import time

log = logging.getLogger("flightwind.lockstep")


def _wait_for_matching(nodes, executor, timeout_s: float = 60.0) -> None:
    """Block until DDS has matched every publisher with every subscription of its topic in the process.

    Discovery is asynchronous even within one process: a message published before its
    reader is matched is lost, which would make the first instants differ between runs.
    """
    from collections import Counter

    from flightwind_ros.core.errors import SimulationError

    subs = Counter()
    pubs = Counter()
    for n in nodes:
        for s in n.subscriptions:
            subs[s.topic_name] += 1
        for p in n.publishers:
            pubs[p.topic_name] += 1
    deadline = time.monotonic() + timeout_s
    while True:
        missing = [(n.get_name(), p.topic_name) for n in nodes for p in n.publishers
                   if subs[p.topic_name] and p.get_subscription_count() < subs[p.topic_name]]
        missing += [(n.get_name(), s.topic_name) for n in nodes for s in n.subscriptions
                    if pubs[s.topic_name] and s.get_publisher_count() < pubs[s.topic_name]]
        if not missing:
            return
        if time.monotonic() > deadline:
            raise SimulationError(f"DDS discovery did not match {missing[:5]} within {timeout_s} s")
        executor.spin_once(timeout_sec=0.01)


class Dispatcher:
    """Delivers every message published in the composed process, in a fixed order, without wait sets.

    Each publisher of the composed nodes is wrapped: a publish still goes through DDS (the
    subscriptions, QoS, the recorder's raw bytes are the real ones), and also marks every
    subscription of its topic as owing one message. :meth:`deliver` then takes the owed
    messages straight from the subscriptions (``take_message``) and runs their callbacks,
    always serving the owing subscription that comes first in a fixed order (node order, then
    creation order), until none owes anything: the instant is complete.

    This replaces the single-threaded executor's loop, which rebuilt a wait set of every entity
    (about 70) for each wait and spent most of the lockstep run doing so (profiled: 40 % of the
    time in ``_wait_for_ready_callbacks``). Intra-process DDS delivery is not synchronous with
    ``publish`` (measured: a message published in a callback was sometimes not yet takeable), so
    a take that finds nothing waits for that very subscription, and the order of callbacks
    never depends on delivery timing: two runs give identical data.
    """

    def __init__(self, nodes, wait_timeout_s: float = 10.0):
        import heapq
        from collections import defaultdict

        from rclpy.subscription import Subscription

        self._heappush, self._heappop = heapq.heappush, heapq.heappop
        self.subs = []
        by_topic = defaultdict(list)
        for n in nodes:
            for sub in n.subscriptions:
                by_topic[sub.topic_name].append(len(self.subs))
                with_info = sub._callback_type is not Subscription.CallbackType.MessageOnly
                self.subs.append((sub.handle, sub.msg_type, sub.raw, sub.callback, with_info, sub.topic_name))
        self.owed = [0] * len(self.subs)
        self.heap: list[int] = []
        self.delivered = 0
        self.empty_takes = 0
        self.wait_timeout_s = wait_timeout_s
        for n in nodes:
            for pub in n.publishers:
                self._wrap(pub, tuple(by_topic.get(pub.topic_name, ())))

    def _wrap(self, pub, fan_out: tuple) -> None:
        inner = pub.publish
        owed, heap, push = self.owed, self.heap, self._heappush

        def publish(msg, _inner=inner, _fan=fan_out):
            _inner(msg)
            for i in _fan:
                if not owed[i]:
                    push(heap, i)
                owed[i] += 1
        pub.publish = publish

    @property
    def in_flight(self) -> int:
        return sum(self.owed)

    def deliver(self, t_ns: int) -> None:
        """Run callbacks until every message published so far has reached every subscription of its topic."""
        owed, heap, pop, subs = self.owed, self.heap, self._heappop, self.subs
        while heap:
            i = heap[0]
            handle, msg_type, raw, callback, with_info, topic = subs[i]
            got = handle.take_message(msg_type, raw)
            if got is None:
                got = self._wait_take(i, t_ns)
            owed[i] -= 1
            if not owed[i]:
                pop(heap)
            self.delivered += 1
            if with_info:
                callback(*got)
            else:
                callback(got[0])

    def _wait_take(self, i: int, t_ns: int):
        from flightwind_ros.core.errors import SimulationError

        handle, msg_type, raw, _, _, topic = self.subs[i]
        deadline = time.monotonic() + self.wait_timeout_s
        spins = 0
        while True:
            self.empty_takes += 1
            spins += 1
            if spins > 50:
                time.sleep(20e-6)
            got = handle.take_message(msg_type, raw)
            if got is not None:
                return got
            if time.monotonic() > deadline:
                raise SimulationError(f"a message on {topic} published at t = {t_ns * 1e-9:.6f} s was never "
                                      f"delivered within {self.wait_timeout_s} s ({self.in_flight} in flight)")


class ParameterPump:
    """Serves the parameter services of the composed nodes between lockstep instants (live tuning).

    The loop runs no executor, so nobody would answer a ``set_parameters`` request from the station or
    any ROS tool; every ``period_s`` of wall time the pump takes the waiting requests straight from the
    services and answers them (the node's set-parameters callback validates and queues the change, the
    node applies it at its next step). No request, no effect: runs without changes stay identical.
    """

    def __init__(self, nodes, period_s: float = 0.02):
        self.services = [srv for n in nodes if n.TUNABLE for srv in n.services]
        self.period_s = period_s
        self._next = 0.0

    def serve(self) -> int:
        """Answer every waiting request (at most every ``period_s``); return how many."""
        now = time.monotonic()
        if now < self._next:
            return 0
        self._next = now + self.period_s
        served = 0
        for srv in self.services:
            while True:
                request, header = srv.handle.service_take_request(srv.srv_type.Request) or (None, None)
                if header is None:
                    break
                srv.send_response(srv.callback(request, srv.srv_type.Response()), header)
                served += 1
        return served


def record_parameter_events(nodes) -> int:
    """Hand every parameter event the composed nodes publish from now on to the recorder(s) in the process.

    The event still goes out on ``/parameter_events`` (the station and any ROS tool hear it); the recorder
    gets the same message at once, logged at the loop's simulated time, so no DDS delivery (and no backlog
    of the start-up declarations in a subscription queue) stands between a change and its record.
    Returns the number of recorders.
    """
    recorders = [n for n in nodes if callable(getattr(n, "record_parameter_event", None))
                 and n.params.get("record_parameter_events", True)]
    if not recorders:
        return 0
    for n in nodes:
        pub = getattr(n, "_parameter_event_publisher", None)   # rclpy's own publisher of the node's events
        if pub is None:
            continue
        inner = pub.publish

        def publish(msg, _inner=inner):
            _inner(msg)
            for r in recorders:
                r.record_parameter_event(msg)
        pub.publish = publish
    return len(recorders)


def run_plan(plan_file: str) -> int:
    """Run a lockstep plan (JSON: nodes with module/class/params file, duration); return an exit code."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from rclpy.time import Time
    from rosgraph_msgs.msg import Clock

    from flightwind_ros.core.errors import SimulationError
    from flightwind_ros.core.params import ConfigError
    from flightwind_ros.graph.scenario import node_class
    from flightwind_ros.nodes.node_base import request_stop

    with open(plan_file, encoding="utf-8") as fh:
        plan = json.load(fh)
    stop = {"flag": False}

    def handler(signum, _frame):
        stop["flag"] = True
        request_stop()
    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    nodes = []
    rc = 0
    executor = SingleThreadedExecutor()
    wall0 = time.monotonic()
    t_end_ns = int(round(float(plan["duration_s"]) * 1e9))
    t_ns = 0
    try:
        for spec in plan["nodes"]:
            cls = node_class(spec["executable"])
            if cls is None:
                raise ConfigError(f"nodes.{spec['name']}.executable", spec["executable"],
                                  "lockstep composes our nodes only (a foreign node needs a real-time run)")
            cli = ["--ros-args", "-r", f"__node:={spec['name']}", "-p", "start_type_description_service:=false"]
            for f in spec["params_files"]:
                cli += ["--params-file", f]
            try:
                # parameter services only on nodes with live-tunable parameters (the loop serves them between
                # instants, ParameterPump); the others need none, and every service is one more entity
                node = cls(cli_args=cli, autostart=False, start_parameter_services=bool(cls.TUNABLE))
            except ConfigError as exc:
                print(f"{spec['name']}: configuration error: {exc}", file=sys.stderr, flush=True)
                return 2
            clock = node.get_clock()
            clock._set_ros_time_is_active(True)
            clock.set_ros_time_override(Time(nanoseconds=0, clock_type=clock.clock_type))
            nodes.append(node)
            executor.add_node(node)
        clock_node = rclpy.create_node("lockstep_clock")
        clock_pub = clock_node.create_publisher(Clock, "/clock", 10)
        executor.add_node(clock_node)
        _wait_for_matching(nodes + [clock_node], executor)
        bus = Dispatcher(nodes + [clock_node])
        pump = ParameterPump(nodes)
        record_parameter_events(nodes)
        for n in nodes:
            n._begin()
        bus.deliver(0)   # what the nodes published on starting (initial states, the planned path)
        timers = [t for n in nodes for t in n.timers_]
        nxt = [t.due_after_ns(0) for t in timers]
        clocks = [(n.get_clock(), n.get_clock().clock_type) for n in nodes]
        msg = Clock()
        loop0 = time.monotonic()
        steps = 0
        next_report = time.monotonic() + 2.0
        while not stop["flag"] and timers:
            t_next = min(nxt)
            if t_next > t_end_ns:
                break
            t_ns = t_next
            for c, ct in clocks:
                c.set_ros_time_override(Time(nanoseconds=t_ns, clock_type=ct))
            msg.clock.sec, msg.clock.nanosec = t_ns // 1_000_000_000, t_ns % 1_000_000_000
            clock_pub.publish(msg)
            # the timers due now, in node order (as the executor served them), then the chains they start
            for k, t in enumerate(timers):
                if nxt[k] == t_ns:
                    t._fire()
                    nxt[k] = t.due_after_ns(t_ns)
            bus.deliver(t_ns)
            if pump.services and pump.serve():
                bus.deliver(t_ns)   # the /parameter_events of the change (to the recorder)
            steps += 1
            if steps % 64 == 0 and time.monotonic() > next_report:
                next_report = time.monotonic() + 2.0
                wall = time.monotonic() - loop0
                print(f"[lockstep] t = {t_ns * 1e-9:7.2f} / {t_end_ns * 1e-9:.2f} s "
                      f"({t_ns * 1e-9 / wall:.2f}x real time)", file=sys.stderr, flush=True)
        wall = time.monotonic() - wall0
        loop = time.monotonic() - loop0
        print(f"[lockstep] done: {t_ns * 1e-9:.3f} s simulated in {loop:.2f} s wall after {wall - loop:.1f} s "
              f"start-up ({t_ns * 1e-9 / max(loop, 1e-9):.2f}x real time, {steps} instants)",
              file=sys.stderr, flush=True)
        if plan.get("summary_file"):
            with open(plan["summary_file"], "w", encoding="utf-8") as fh:
                json.dump({"sim_time_s": t_ns * 1e-9, "loop_wall_s": loop, "startup_wall_s": wall - loop,
                           "instants": steps, "real_time_factor": t_ns * 1e-9 / max(loop, 1e-9),
                           "callbacks": bus.delivered, "empty_takes": bus.empty_takes}, fh)
    except SimulationError as exc:
        print(f"lockstep: simulation stopped at t = {t_ns * 1e-9:.3f} s: {exc}", file=sys.stderr, flush=True)
        rc = 3
    except ConfigError as exc:
        print(f"lockstep: configuration error: {exc}", file=sys.stderr, flush=True)
        rc = 2
    finally:
        for n in nodes:
            try:
                n.finish()
                n.write_stats()
            except Exception as exc:  # keep finalising the others (the bag above all)
                print(f"{n.get_name()}: error at shutdown: {exc}", file=sys.stderr, flush=True)
            n.destroy_node()
        rclpy.try_shutdown()
    return rc


def main(argv: list[str] | None = None) -> int:
    """``python -m flightwind_ros.graph.lockstep PLAN.json``."""
    ap = argparse.ArgumentParser(description="run a resolved graph plan in lockstep (one process)")
    ap.add_argument("plan")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, stream=sys.stderr)
    return run_plan(a.plan)


if __name__ == "__main__":
    sys.exit(main())
