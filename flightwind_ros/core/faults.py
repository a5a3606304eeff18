"""Fault schedules: a scenario's ``faults:`` list, validated against a catalogue, and the fault timeline.

A scenario declares what fails, when and how::

    faults:
      - kind: motor_loss        # a name from the system's catalogue (``flightwind faults list``)
        start_s: 5.0            # onset, simulated time
        duration_s: 0.0         # 0 = lasts to the end of the run
        rotor: 0                # the kind's own parameters, validated by its schema
        thrust_factor: 0.7

Each system (``quad``, ``turbine``) owns a :class:`FaultCatalogue` of :class:`FaultKind` (name, what it does,
which model applies it, its parameters). :meth:`FaultCatalogue.parse` turns the list into a
:class:`FaultSchedule` of :class:`Fault`; models ask the schedule what is active at a step's time. The
schedule is time-based and carries no state, so the batch runner and every node of a ROS graph (each holding
the same schedule) switch a fault at the same step; that is why ``flightwind sim`` and
``flightwind run --lockstep`` agree. A step at time ``t`` sees a fault when ``start_s <= t < end_s`` (both
compared to 1 ns, so a fault declared on a step boundary starts on that step).

What happens afterwards (detected, protection acted, cleared, recovered) is written by the models that detect
and act into a :class:`FaultTimeline`, which the reports and the ``fault_injector`` node show.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping, Sequence

from flightwind_ros.core.params import ConfigError, Param, ParamSchema

#: tolerance of the step-time comparisons (s)
TIME_TOL_S = 1e-9

#: the stages of a fault's life, in order; a timeline entry names one of them
STAGES = ("injected", "detected", "protection", "cleared", "recovered", "failsafe", "note")

COMMON_PARAMS = (
    Param("start_s", 0.0, "onset (simulated time)", "s", min=0.0),
    Param("duration_s", 0.0, "how long the fault lasts (0 = to the end of the run)", "s", min=0.0),
)


@dataclass(frozen=True)
class FaultKind:
    """One entry of a catalogue.

    ``applies_in`` names the model (and so the graph node) that applies it, e.g. ``plant``, ``sensors``,
    ``controller``, ``grid``; ``params`` are the kind's own parameters (``start_s``/``duration_s`` are common
    to all); ``response`` says what the protection or failsafe does about it (for the catalogue listing).
    """

    name: str
    system: str
    summary: str
    applies_in: str
    params: tuple[Param, ...] = ()
    response: str = ""

    def __post_init__(self):
        clash = {p.name for p in self.params} & {p.name for p in COMMON_PARAMS}
        if clash or "kind" in {p.name for p in self.params}:
            raise ValueError(f"fault kind {self.name}: reserved parameter names {sorted(clash) or ['kind']}")

    @property
    def schema(self) -> ParamSchema:
        return ParamSchema(f"faults.{self.name}", list(COMMON_PARAMS) + list(self.params))


@dataclass(frozen=True)
class Fault:
    """One declared fault: its kind, index in the scenario's list, timing and validated parameters."""

    kind: str
    index: int
    start_s: float
    duration_s: float
    params: Mapping[str, Any] = field(default_factory=dict)
    on_demand: bool = False

    @property
    def label(self) -> str:
        """Unique name in a run: ``<kind>#<index>``."""
        return f"{self.kind}#{self.index}"

    @property
    def end_s(self) -> float:
        """End time (``inf`` for a fault that lasts to the end of the run)."""
        return self.start_s + self.duration_s if self.duration_s > 0 else math.inf

    def active(self, t_s: float) -> bool:
        """True when a step at ``t_s`` sees the fault."""
        return t_s >= self.start_s - TIME_TOL_S and t_s < self.end_s - TIME_TOL_S

    def __getitem__(self, name: str) -> Any:
        return self.params[name]

    def to_dict(self) -> dict:
        out = {"kind": self.kind, "start_s": self.start_s, "duration_s": self.duration_s, **self.params}
        if self.on_demand:
            out["on_demand"] = True
        return out


class FaultSchedule:
    """The faults of one run (immutable); ask it what is active at a step's time."""

    def __init__(self, faults: Sequence[Fault] = (), system: str = ""):
        self.faults = tuple(sorted(faults, key=lambda f: (f.start_s, f.index)))
        self.system = system

    def __len__(self) -> int:
        return len(self.faults)

    def __iter__(self):
        return iter(self.faults)

    def __bool__(self) -> bool:
        return bool(self.faults)

    def of_kind(self, *kinds: str) -> list[Fault]:
        """The declared faults of these kinds (all when none is given)."""
        return [f for f in self.faults if not kinds or f.kind in kinds]

    def active(self, t_s: float, *kinds: str) -> list[Fault]:
        """The faults of these kinds that a step at ``t_s`` sees."""
        return [f for f in self.faults if (not kinds or f.kind in kinds) and f.active(t_s)]

    def first_active(self, t_s: float, *kinds: str) -> Fault | None:
        act = self.active(t_s, *kinds)
        return act[0] if act else None

    def boundaries(self, *kinds: str) -> list[float]:
        """Every start and (finite) end time, sorted: the instants an event-driven loop must stop at."""
        times = set()
        for f in self.of_kind(*kinds):
            times.add(f.start_s)
            if math.isfinite(f.end_s):
                times.add(f.end_s)
        return sorted(times)

    def with_fault(self, fault: Fault) -> "FaultSchedule":
        """A new schedule with ``fault`` added (an on-demand injection)."""
        return FaultSchedule(self.faults + (fault,), self.system)

    def to_json(self) -> str:
        """Compact JSON of the list (a node's ``faults`` string parameter); :func:`schedule_from_json` reads it."""
        return json.dumps({"system": self.system, "faults": [f.to_dict() | {"index": f.index} for f in self.faults]},
                          separators=(",", ":"), sort_keys=True)

    def to_rows(self) -> list[dict]:
        return [{"label": f.label, **f.to_dict(), "end_s": f.end_s if math.isfinite(f.end_s) else None}
                for f in self.faults]


class FaultCatalogue:
    """The fault kinds of one system, and the validation of a ``faults:`` list against them."""

    def __init__(self, system: str, kinds: Iterable[FaultKind]):
        self.system = system
        self.kinds: dict[str, FaultKind] = {}
        for k in kinds:
            if k.name in self.kinds:
                raise ValueError(f"fault catalogue {system}: {k.name} declared twice")
            if k.system != system:
                raise ValueError(f"fault kind {k.name} is for {k.system}, not {system}")
            self.kinds[k.name] = k

    def __contains__(self, name: str) -> bool:
        return name in self.kinds

    def __getitem__(self, name: str) -> FaultKind:
        return self.kinds[name]

    def kind(self, name: Any, key: str = "faults[].kind", source: str | None = None) -> FaultKind:
        if not isinstance(name, str) or name not in self.kinds:
            raise ConfigError(key, name, f"unknown {self.system} fault; one of {', '.join(sorted(self.kinds))} "
                              "(`flightwind faults list`)", source)
        return self.kinds[name]

    def make(self, entry: Any, index: int, source: str | None = None, on_demand: bool = False) -> Fault:
        """Validate one entry (a mapping with ``kind``) into a :class:`Fault`; errors name ``faults[i].key``."""
        key = f"faults[{index}]"
        if not isinstance(entry, Mapping):
            raise ConfigError(key, entry, "expected a mapping {kind: <name>, start_s: ..., <parameters>}", source)
        if "kind" not in entry:
            raise ConfigError(f"{key}.kind", None, f"missing; one of {', '.join(sorted(self.kinds))}", source)
        fk = self.kind(entry["kind"], f"{key}.kind", source)
        values = {k: v for k, v in entry.items() if k not in ("kind", "index", "on_demand")}
        try:
            flat = fk.schema.validate(values)
        except ConfigError as err:
            raise ConfigError(f"{key}.{err.key}", err.value, err.allowed, source) from None
        params = {k: v for k, v in flat.items() if k not in ("start_s", "duration_s")}
        return Fault(fk.name, index, flat["start_s"], flat["duration_s"], params, on_demand)

    def parse(self, entries: Any, source: str | None = None, duration_s: float | None = None) -> FaultSchedule:
        """Validate a scenario's ``faults:`` list (None or [] = no fault).

        With ``duration_s`` (the run's span), a fault starting at or after the end is refused: it would
        never act, which is always a mistake in the file.
        """
        if entries is None:
            return FaultSchedule((), self.system)
        if not isinstance(entries, (list, tuple)):
            raise ConfigError("faults", entries, "expected a list of faults, each {kind: <name>, start_s: ...}",
                              source)
        faults = [self.make(e, i, source) for i, e in enumerate(entries)]
        if duration_s is not None:
            for f in faults:
                if f.start_s >= duration_s - TIME_TOL_S:
                    raise ConfigError(f"faults[{f.index}].start_s", f.start_s,
                                      f"must be before the end of the run ({duration_s!r} s)", source)
        return FaultSchedule(faults, self.system)

    def from_json(self, text: str, source: str | None = None) -> FaultSchedule:
        """Read :meth:`FaultSchedule.to_json` output back (validating every entry again)."""
        try:
            doc = json.loads(text) if text else {"faults": []}
        except json.JSONDecodeError as err:
            raise ConfigError("faults", text[:80], f"not valid JSON ({err.msg})", source) from None
        entries = doc.get("faults", []) if isinstance(doc, Mapping) else doc
        out = []
        for i, e in enumerate(entries):
            idx = int(e.get("index", i)) if isinstance(e, Mapping) else i
            out.append(self.make(e, idx, source, bool(e.get("on_demand", False)) if isinstance(e, Mapping)
                                 else False))
        return FaultSchedule(out, self.system)

    def rows(self) -> list[dict]:
        """One row per kind and parameter, for ``flightwind faults list``."""
        out = []
        for k in sorted(self.kinds.values(), key=lambda k: k.name):
            out.append({"system": self.system, "kind": k.name, "applies_in": k.applies_in, "summary": k.summary,
                        "response": k.response,
                        "params": [{"name": p.name, "default": p.default, "unit": p.unit,
                                    "description": p.description, "allowed": p.allowed()}
                                   for p in list(COMMON_PARAMS) + list(k.params)]})
        return out


@dataclass(frozen=True)
class FaultEvent:
    """One line of the fault timeline: at ``t_s``, ``fault`` (a label, or a protection's name) reached ``stage``."""

    t_s: float
    fault: str
    stage: str
    detail: str = ""
    source: str = ""

    def to_dict(self) -> dict:
        return {"t_s": self.t_s, "fault": self.fault, "stage": self.stage, "detail": self.detail,
                "source": self.source}


class FaultTimeline:
    """What happened to each fault, in time order, written by the models that inject, detect and act."""

    def __init__(self, source: str = ""):
        self.source = source
        self.events: list[FaultEvent] = []

    def record(self, t_s: float, fault: str, stage: str, detail: str = "") -> FaultEvent:
        if stage not in STAGES:
            raise ValueError(f"fault stage {stage!r}: one of {STAGES}")
        ev = FaultEvent(float(t_s), fault, stage, detail, self.source)
        self.events.append(ev)
        return ev

    def extend(self, events: Iterable[FaultEvent]) -> None:
        self.events.extend(events)

    def first(self, fault: str, stage: str) -> FaultEvent | None:
        for ev in self.events:
            if ev.fault == fault and ev.stage == stage:
                return ev
        return None

    def since(self, n: int) -> list[FaultEvent]:
        """Events recorded after the first ``n`` (a node publishes what is new each step)."""
        return self.events[n:]

    def to_rows(self) -> list[dict]:
        return [ev.to_dict() for ev in sorted(self.events, key=lambda e: e.t_s)]

    def action_times(self, fault: str, t_injected: float | None = None) -> dict:
        """Seconds from injection to each later stage's first entry for ``fault`` (None when never reached)."""
        t0 = t_injected
        if t0 is None:
            ev = self.first(fault, "injected")
            t0 = ev.t_s if ev else None
        out: dict[str, float | None] = {}
        for stage in STAGES[1:]:
            ev = self.first(fault, stage)
            out[stage] = None if ev is None or t0 is None else ev.t_s - t0
        return out


def record_transitions(schedule: FaultSchedule, timeline: FaultTimeline, t_prev: float | None, t_s: float,
                       kinds: Sequence[str] = ()) -> None:
    """Record ``injected`` / ``cleared`` for the faults whose state changed between the steps at ``t_prev``
    and ``t_s`` (``t_prev`` None: the first step; a fault active there counts as injected).

    Call it once per step from the model that applies the faults; the timeline then holds the schedule's own
    events next to the ones the protection and failsafe logic write.
    """
    for f in schedule.of_kind(*kinds):
        was = f.active(t_prev) if t_prev is not None else False
        now = f.active(t_s)
        if now and not was:
            timeline.record(t_s, f.label, "injected", _describe(f))
        elif was and not now:
            timeline.record(t_s, f.label, "cleared", "end of the declared duration")


def _describe(f: Fault) -> str:
    return ", ".join(f"{k} {v}" for k, v in f.params.items()) if f.params else ""


def protection_row(fault: str, protection: str, t_injected_s: float | None, t_acted_s: float | None,
                   limit_s: float | None, requirement: str, t_detected_s: float | None = None,
                   must_act: bool = True) -> dict:
    """One row of the report's protection table: how long ``protection`` took to act on ``fault`` and
    whether that meets ``requirement`` (act within ``limit_s`` of the injection; with ``must_act`` False,
    the requirement is that it does *not* act, e.g. no trip in normal operation)."""
    action = None if t_acted_s is None or t_injected_s is None else t_acted_s - t_injected_s
    detect = None if t_detected_s is None or t_injected_s is None else t_detected_s - t_injected_s
    if must_act:
        passed = action is not None and (limit_s is None or action <= limit_s + TIME_TOL_S)
    else:
        passed = t_acted_s is None
    return {"fault": fault, "protection": protection, "t_injected_s": t_injected_s, "t_detected_s": t_detected_s,
            "t_acted_s": t_acted_s, "detection_time_s": detect, "action_time_s": action, "limit_s": limit_s,
            "requirement": requirement, "must_act": must_act, "passed": bool(passed)}


def faults_section(schedule: FaultSchedule, timeline: FaultTimeline, protection: Sequence[dict] = ()) -> dict:
    """The ``faults`` section of a run's metrics.json (the report reads it): what was declared, what
    happened, and the protection table (rows from :func:`protection_row`)."""
    rows = list(protection)
    return {"schedule": schedule.to_rows(), "timeline": timeline.to_rows(), "protection": rows,
            "all_passed": all(r["passed"] for r in rows)}


def protection_summary_lines(section: dict | None) -> list[str]:
    """Text lines of a metrics.json ``faults`` section for a command's summary: one per protection row (what
    acted, after how long, against which limit, PASS/FAIL), and the verdict; none without faults."""
    if not section or not section.get("schedule"):
        return []
    rows = section.get("protection") or []
    lines = [f"  faults: {len(section['schedule'])} declared, {len(section.get('timeline') or [])} timeline events; "
             f"protection {'all PASS' if section.get('all_passed') else 'FAIL'} ({len(rows)} checks)"]
    for r in rows:
        if r["must_act"]:
            acted = "did not act" if r["action_time_s"] is None else f"acted after {r['action_time_s']:.4g} s"
            limit = "" if r["limit_s"] is None else f" (limit {r['limit_s']:.4g} s)"
        else:
            acted, limit = ("did not act" if r["t_acted_s"] is None else f"acted at {r['t_acted_s']:.4g} s"), \
                " (must not act)"
        lines.append(f"    {'PASS' if r['passed'] else 'FAIL'} {r['fault']}: {r['protection']} {acted}{limit}")
    return lines
