"""The report's fault section: a batch run's faults section and a bag's /faults topics give the same view;
the action times follow from the timeline, the protection rows become verdicts, the figure and tables are
written (schedule spans, stage markers, the traces around the events)."""
import json

import numpy as np

from flightwind_ros.analysis import fault_report
from flightwind_ros.core.faults import (FaultCatalogue, FaultKind, FaultTimeline, faults_section,
                                        protection_row)
from flightwind_ros.core.params import Param

CAT = FaultCatalogue("quad", [FaultKind("probe_loss", "quad", "probe", "plant",
                                        (Param("factor", 0.5, "remaining fraction", min=0.0, max=1.0),))])


def _run():
    sched = CAT.parse([{"kind": "probe_loss", "start_s": 2.0, "duration_s": 1.5, "factor": 0.3}])
    tl = FaultTimeline("probe")
    tl.record(2.0, "probe_loss#0", "injected", "factor 0.3")
    tl.record(2.25, "probe_loss#0", "detected", "asymmetry")
    tl.record(2.5, "probe_loss#0", "failsafe", "land")
    tl.record(3.5, "probe_loss#0", "cleared")
    rows = [protection_row("probe_loss#0", "failsafe.motor", 2.0, 2.5, 0.4, "land within 0.4 s", 2.25),
            protection_row("probe_loss#0", "trip", 2.0, None, None, "no trip", must_act=False)]
    return sched, tl, faults_section(sched, tl, rows)


def test_action_times_and_verdicts():
    _, _, section = _run()
    view = fault_report.view_from_section(json.loads(json.dumps(section)))
    (act,) = fault_report.action_rows(view)
    assert act["t_injected_s"] == 2.0 and act["detected_after_s"] == 0.25 and act["failsafe_after_s"] == 0.5
    assert act["cleared_after_s"] == 1.5 and act["protection_after_s"] is None and act["recovered_after_s"] is None
    assert act["failsafe_by"] == "probe_loss#0"
    # a protection names itself, not the fault: its first entry after the injection counts for the fault
    view.timeline.append({"t_s": 2.3, "fault": "trip_guard", "stage": "protection", "detail": "", "source": ""})
    view.timeline.append({"t_s": 1.0, "fault": "trip_guard", "stage": "recovered", "detail": "", "source": ""})
    (act,) = fault_report.action_rows(view)
    assert abs(act["protection_after_s"] - 0.3) < 1e-12 and act["protection_by"] == "trip_guard"
    assert act["recovered_after_s"] is None          # before the injection: not a response to it
    crit = {c["name"]: c for c in fault_report.criteria(view)}
    motor = crit["probe_loss#0: failsafe.motor"]
    assert (motor["value"], motor["limit"], motor["passed"]) == (0.5, 0.4, False)   # 0.5 s > 0.4 s limit
    assert crit["probe_loss#0: trip"]["passed"] and crit["probe_loss#0: trip"]["reason"] == "did not act"


class _Series:
    def __init__(self, events):
        self.events = events


class _Bag:
    def __init__(self, topics):
        self.topics = topics

    def get(self, name):
        return self.topics.get(name)


def test_bag_view_equals_section_view():
    """What the nodes publish (schedule document, DiagnosticArray events as the bag reader rows them) reads
    back to the batch runner's schedule and timeline."""
    from flightwind_ros.nodes.fault_hooks import schedules_json

    sched, tl, section = _run()
    events = [{"t": ev.t_s, "name": ev.fault, "level": 1, "message": ev.stage,
               "values": {"t_s": repr(ev.t_s), "detail": ev.detail}} for ev in tl.events]
    bag = _Bag({"/faults/schedule": _Series([{"data": schedules_json({"quad": sched})}]),
                "/faults/events": _Series(events)})
    view = fault_report.view_from_bag(bag)
    ref = fault_report.view_from_section(section)
    assert [{k: v for k, v in r.items() if k != "system"} for r in view.schedule] == ref.schedule
    assert view.schedule[0]["system"] == "quad"
    assert [(e["t_s"], e["fault"], e["stage"], e["detail"]) for e in view.timeline] == \
        [(e["t_s"], e["fault"], e["stage"], e["detail"]) for e in ref.timeline]
    assert fault_report.action_rows(view) == fault_report.action_rows(ref)


def test_section_figure_and_tables(tmp_path):
    _, _, section = _run()
    view = fault_report.view_from_section(section)
    t = np.linspace(0.0, 10.0, 1001)
    data = {"t_s": t, "x_m": 0 * t, "y_m": 0 * t, "z_m": 1.5 - 0.1 * (t > 2), "ref_x_m": 0 * t, "ref_y_m": 0 * t,
            "ref_z_m": 1.5 + 0 * t, "qx": 0.05 * (t > 2), "qy": 0 * t, "u1": 0.5 + 0 * t, "u2": 0.5 + 0 * t,
            "u3": 0.5 + 0 * t, "u4": 0.5 + 0 * t}
    traces = fault_report.batch_traces("quad", data)
    assert [p["ylabel"] for p in traces] == ["position error [m]", "tilt [deg]", "motor command [-]",
                                             "altitude [m]"]
    tilt = traces[1]["lines"][0][0][1]
    assert abs(tilt[-1] - np.degrees(np.arccos(1 - 2 * 0.05 ** 2))) < 1e-9
    assert fault_report.event_window(view, 10.0) == (1.0, 6.5)     # 1 s before the first, 3 s after the last
    sec = fault_report.report_section(view, traces, tmp_path, 10.0)
    assert (tmp_path / "fault_timeline.png").stat().st_size > 10_000
    for text in ("Declared faults", "Timeline", "Action times", "Protection", "land within 0.4 s", "FAIL"):
        assert text in sec["html"], text
    assert len(sec["criteria"]) == 2


def test_turbine_traces_from_batch_channels():
    t = np.linspace(0, 1, 11)
    panels = fault_report.batch_traces("turbine", {"t_s": t, "rotor_speed_rad_s": np.full(11, np.pi),
                                                   "pitch_rad": np.zeros(11), "v_dc_v": np.full(11, 1150.0),
                                                   "i_rotor_pu": np.ones(11), "p_grid_w": np.full(11, 5e6)})
    assert [p["ylabel"] for p in panels] == ["rotor speed [rpm]", "pitch [deg]", "DC-link voltage [V]",
                                             "rotor current [pu]", "power [MW]"]
    assert abs(panels[0]["lines"][0][0][1][0] - 30.0) < 1e-12 and panels[-1]["lines"][0][0][1][0] == 5.0
    # the per-blade pitch of a faulted run (turbine.sim FAULT_CHANNELS) is drawn blade by blade
    blades = {f"pitch_blade_{b}_rad": np.full(11, 0.1 * b) for b in (1, 2, 3)}
    (pitch,) = fault_report.batch_traces("turbine", {"t_s": t, "pitch_rad": np.zeros(11), **blades})
    assert [ln[1] for ln in pitch["lines"]] == ["blade 1", "blade 2", "blade 3"]
    assert abs(pitch["lines"][1][0][1][0] - np.degrees(0.2)) < 1e-12
