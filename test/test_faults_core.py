"""The fault framework (core/faults.py): validation of a scenario's faults: list, step timing, JSON round
trip, the timeline and the protection table."""
import math

import pytest

from flightwind_ros.core.faults import (FaultCatalogue, FaultKind, FaultTimeline, faults_section, protection_row,
                                        record_transitions)
from flightwind_ros.core.params import ConfigError, Param

KINDS = [
    FaultKind("motor_loss", "demo", "one rotor loses thrust", "plant",
              (Param("rotor", 0, "which rotor", min=0, max=3),
               Param("thrust_factor", 0.7, "thrust left", min=0.0, max=1.0))),
    FaultKind("gps_outage", "demo", "no GPS fix", "sensors"),
]
CAT = FaultCatalogue("demo", KINDS)


def test_parse_validates_each_entry_and_names_the_key():
    s = CAT.parse([{"kind": "motor_loss", "start_s": 2.0, "duration_s": 1.0, "rotor": 3},
                   {"kind": "gps_outage", "start_s": 1.0}], "s.yaml", duration_s=10.0)
    assert [f.label for f in s] == ["gps_outage#1", "motor_loss#0"]     # time order, labels keep list index
    f = s.of_kind("motor_loss")[0]
    assert f["rotor"] == 3 and f["thrust_factor"] == 0.7 and f.end_s == 3.0
    assert math.isinf(s.of_kind("gps_outage")[0].end_s)
    bad = [([{"kind": "motor_loss", "rotor": 4}], "faults[0].rotor"),
           ([{"kind": "gps_outage", "start_s": -1.0}], "faults[0].start_s"),
           ([{"kind": "motor_los"}], "faults[0].kind"),
           ([{"start_s": 1.0}], "faults[0].kind"),
           ([{"kind": "gps_outage", "colour": 1}], "faults[0].colour"),
           ([{"kind": "gps_outage", "start_s": 10.0}], "faults[0].start_s"),
           ({"kind": "gps_outage"}, "faults")]
    for entries, key in bad:
        with pytest.raises(ConfigError) as err:
            CAT.parse(entries, "s.yaml", duration_s=10.0)
        assert err.value.key == key and err.value.source == "s.yaml", str(err.value)
    assert "motor_loss" in str(pytest.raises(ConfigError, CAT.parse, [{"kind": "x"}]).value)


def test_step_timing_boundaries_and_json_round_trip():
    s = CAT.parse([{"kind": "motor_loss", "start_s": 0.3, "duration_s": 0.2}])
    dt = 0.1
    on = [round(k * dt, 9) for k in range(10) if s.active(k * dt)]
    assert on == [0.3, 0.4]          # 3 * 0.1 = 0.30000000000000004 still starts on its step; 0.5 is clear
    assert s.boundaries() == [0.3, 0.5]
    back = CAT.from_json(s.to_json())
    assert back.to_json() == s.to_json() and back.faults[0].params == s.faults[0].params
    added = s.with_fault(CAT.make({"kind": "gps_outage", "start_s": 1.0}, 5, on_demand=True))
    assert CAT.from_json(added.to_json()).of_kind("gps_outage")[0].on_demand
    with pytest.raises(ConfigError):
        CAT.from_json('{"faults": [{"kind": "motor_loss", "rotor": 9}]}')


def test_timeline_transitions_action_times_and_protection_table():
    s = CAT.parse([{"kind": "motor_loss", "start_s": 0.2, "duration_s": 0.3}])
    tl = FaultTimeline("test")
    prev = None
    for k in range(8):
        t = k * 0.1
        record_transitions(s, tl, prev, t)
        if k == 4:
            tl.record(t, "motor_loss#0", "detected", "rotor 0 saturated")
        prev = t
    stages = [(round(e.t_s, 9), e.stage) for e in tl.events]
    assert stages == [(0.2, "injected"), (0.4, "detected"), (0.5, "cleared")]
    at = tl.action_times("motor_loss#0")
    assert at["detected"] == pytest.approx(0.2) and at["cleared"] == pytest.approx(0.3) and at["failsafe"] is None
    ok = protection_row("motor_loss#0", "motor failure detection", 0.2, 0.4, 0.25, "detect within 0.25 s")
    late = protection_row("motor_loss#0", "motor failure detection", 0.2, 0.5, 0.25, "detect within 0.25 s")
    never = protection_row("motor_loss#0", "motor failure detection", 0.2, None, 0.25, "detect within 0.25 s")
    quiet = protection_row("-", "no trip in normal operation", 0.0, None, None, "no trip", must_act=False)
    assert ok["passed"] and ok["action_time_s"] == pytest.approx(0.2)
    assert not late["passed"] and not never["passed"] and quiet["passed"]
    sec = faults_section(s, tl, [ok, late])
    assert not sec["all_passed"] and sec["schedule"][0]["end_s"] == pytest.approx(0.5)
    assert [r["stage"] for r in sec["timeline"]] == ["injected", "detected", "cleared"]
    with pytest.raises(ValueError):
        tl.record(0.0, "x", "exploded")


def test_protection_summary_lines_say_what_acted_against_its_limit():
    """The lines `flightwind sim` prints under its summary: one per protection row, PASS/FAIL, and the verdict."""
    from flightwind_ros.core.faults import protection_summary_lines

    rows = [protection_row("motor_loss#0", "failsafe.motor -> land", 3.0, 3.5, 0.91, "act within 0.91 s"),
            protection_row("motor_loss#0", "crowbar", 3.0, 4.0, 0.5, "act within 0.5 s"),
            protection_row("none", "overspeed_guard", None, None, None, "no trip", must_act=False)]
    lines = protection_summary_lines({"schedule": [{"kind": "motor_loss", "start_s": 3.0}], "timeline": [],
                                      "protection": rows, "all_passed": all(r["passed"] for r in rows)})
    assert lines == ["  faults: 1 declared, 0 timeline events; protection FAIL (3 checks)",
                     "    PASS motor_loss#0: failsafe.motor -> land acted after 0.5 s (limit 0.91 s)",
                     "    FAIL motor_loss#0: crowbar acted after 1 s (limit 0.5 s)",
                     "    PASS none: overspeed_guard did not act (must not act)"]
    assert protection_summary_lines(None) == [] and protection_summary_lines({"schedule": []}) == []
