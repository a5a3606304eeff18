"""A run's quadrotor faults applied to the models at each step: one object shared by the batch runner's two
loops and the ``quad_plant`` node, so every engine switches a fault at the same step.

A step starting at ``t`` sees the plant faults active at ``t`` (:func:`.faults.plant_factors` into
:meth:`.plant.QuadrotorPlant.set_faults`, the gust added to the wind); a sensor sample at ``t`` sees the
sensor faults active at ``t`` (:class:`.sensors.SensorSuite` reads the schedule itself); a position-loop
sample at ``t`` gets no new setpoint while a ``link_loss`` is active. The timeline's ``injected`` /
``cleared`` entries are written at those same instants.
"""
from __future__ import annotations

import math

from flightwind_ros.core.faults import FaultSchedule, FaultTimeline, record_transitions
from flightwind_ros.core.params import ConfigError
from flightwind_ros.quad.faults import (IMU_KINDS, gust_ramping, gust_wind, plant_boundaries, plant_factors)


class QuadFaultEffects:
    """Apply ``schedule`` (a :class:`FaultSchedule` of the quad catalogue) to ``plant`` and ``sensors``.

    ``seed``: the scenario seed (random desync phases); ``cells``: the pack's cell count; ``t_prev_s``: the time
    of the last step already seen (a schedule replaced mid-run records its transitions from there on).
    """

    def __init__(self, schedule: FaultSchedule, seed: int, cells: int, timeline: FaultTimeline | None = None,
                 t_prev_s: float | None = None):
        self.schedule = schedule
        self.seed = int(seed)
        self.cells = int(cells)
        self.timeline = timeline if timeline is not None else FaultTimeline()
        for f in schedule.of_kind("battery_cell_failure"):
            if f["cells_lost"] >= cells:
                raise ConfigError(f"faults[{f.index}].cells_lost", f["cells_lost"],
                                  f"must be below the pack's battery.cells = {cells}")
        self.t_prev_s = t_prev_s
        self._gusts = bool(schedule.of_kind("gust"))

    def __bool__(self) -> bool:
        return bool(self.schedule)

    def at_step(self, t_s: float, plant) -> tuple:
        """Before the plant step starting at ``t_s``: record transitions, set the plant's fault factors;
        returns the gust (world ENU, m/s) to add to the wind over the step."""
        record_transitions(self.schedule, self.timeline, self.t_prev_s, t_s)
        self.t_prev_s = t_s
        plant.set_faults(plant_factors(self.schedule, self.seed, t_s, self.cells))
        return gust_wind(self.schedule, t_s) if self._gusts else (0.0, 0.0, 0.0)

    def setpoint_blocked(self, t_s: float) -> bool:
        """True when the setpoint of a position sample at ``t_s`` does not reach the controller."""
        return bool(self.schedule.active(t_s, "link_loss"))

    def gust_ramping(self, t_s: float) -> bool:
        """True while a gust changes at ``t_s`` (the compiled loop then steps one step at a time)."""
        return self._gusts and any(gust_ramping(f, t_s) for f in self.schedule.of_kind("gust"))

    def event_steps(self, dt_s: float, duration_s: float) -> list[int]:
        """Step indices the event-driven loop must stop at: the first step seeing each plant or schedule
        change, the step before each IMU fault change (its sample closes that step), and the ends of the
        gusts' rises and falls."""
        times = set(self.schedule.boundaries()) | set(plant_boundaries(self.schedule, self.seed, duration_s))
        for f in self.schedule.of_kind("gust"):
            if math.isfinite(f.end_s):
                times.add(max(f.start_s, f.end_s - f["rise_s"]))
            times.add(f.start_s + f["rise_s"])
        steps = {first_step(t, dt_s) for t in times}
        steps |= {first_step(t, dt_s) - 1 for t in self.schedule.boundaries(*IMU_KINDS)}
        n = int(round(duration_s / dt_s))
        return sorted(j for j in steps if 0 < j < n)


def first_step(t_s: float, dt_s: float) -> int:
    """Index of the first step whose time k dt a fault boundary at ``t_s`` applies to (``Fault.active``)."""
    k = int(math.ceil(t_s / dt_s - 1e-6))
    while k * dt_s < t_s - 1e-9:
        k += 1
    while k > 0 and (k - 1) * dt_s >= t_s - 1e-9:
        k -= 1
    return k
