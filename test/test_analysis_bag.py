"""Bag -> report end to end: clean bag, bag cut short by SIGKILL, bag missing a topic, not-a-bag paths."""
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from flightwind_ros.analysis.analyze import analyze_bag, compare_bags, export_bag
from flightwind_ros.analysis.bag_reader import BagError, load_bag
from analysis_helpers import RUN_INFO, full_analysis, quad_run, write_full_bag

REPO = Path(__file__).resolve().parents[1]
FLIGHTWIND = [sys.executable, "-m", "flightwind_ros.cli"]


@pytest.fixture(scope="module")
def full():
    return full_analysis()


def test_clean_bag_report(full):
    bag, out, res = full
    assert res["systems"] == ["quad", "turbine", "grid"]
    assert not res["truncated"] and res["warnings"] == []
    assert (out / "report.html").is_file() and (out / "metrics.json").is_file()
    on_disk = json.loads((out / "metrics.json").read_text())
    assert on_disk["criteria"] == res["criteria"]
    names = {c["name"] for c in res["criteria"]}
    assert {"altitude error (max |z error|)", "roll oscillation", "LVRT ride-through (trips above the curve)"} <= names
    assert res["passed"] is True
    assert res["scenario"]["name"] == "synthetic_all"
    html = (out / "report.html").read_text()
    assert "synthetic_all" in html and "rotor_radius_m" in html  # scenario and resolved parameters
    assert html.count("data:image/png;base64,") == len(res["figures"]) >= 10
    # the turbine's tower mode is the PSD peak of the tower-base moment
    from analysis_helpers import TOWER_MODE_HZ

    sp = res["turbine"]["spectra"]["tower_moment_nm"]
    assert sp["peak_hz"] == pytest.approx(TOWER_MODE_HZ, abs=sp["resolution_hz"])
    # DELs for m = 3, 4, 10 with the reference stated
    d = res["turbine"]["fatigue"]["tower_moment_nm"]
    assert set(d["del"]) == {"m3", "m4", "m10"} and "1 Hz" in d["basis"]
    # quad: the z dip of 0.1 m, 0.1 s of motor saturation, estimator noise sigma 0.02 m
    q = res["quad"]
    assert q["tracking_max_m"]["z"] == pytest.approx(0.1, rel=1e-3)
    assert q["disturbance"]["onset_s"] == pytest.approx(4.0, abs=0.01)  # found from the /quad/wind step
    # 1 deg at 3 Hz through the metric's 1 Hz 4th-order Butterworth high-pass run forwards and backwards
    # (gain 1 / (1 + 3^-8)); its end padding adds up to ~2 % in the last cycles of a 200 Hz record
    assert q["attitude_oscillation_deg"]["roll"] == pytest.approx(1.0, rel=0.03)
    assert q["motor"]["saturation_time_s"] == pytest.approx(0.1, abs=0.01)
    # 3-D estimator error of N(0, 0.02 m) per axis: RMS 0.02 sqrt(3)
    assert q["estimator_error"]["position_rms_m"] == pytest.approx(0.02 * 3 ** 0.5, rel=0.1)
    assert q["step_response"]["x"]["overshoot_pct"] == pytest.approx(100 * np.exp(-0.7 * np.pi / 0.51 ** 0.5), abs=0.3)
    assert q["min_battery_voltage_v"] == pytest.approx(16.8 - 0.1 * 7.9, abs=1e-5)  # last 10 Hz sample at 7.9 s
    # grid: one dip at 20 s to 0.3 pu for 0.5 s, found on the terminal voltage (not the lagging RMS);
    # first-order reactive current (tau 20 ms) judged on one-cycle means: 90 % of the law after 55 ms at 200 Hz
    from analysis_helpers import rise_time_one_cycle_mean

    g = res["grid"]
    assert len(g["dips"]) == 1 and g["voltage_signals"]["dip_detection"] == "v_grid_pu"
    d = g["dips"][0]
    assert d["t_start_s"] == pytest.approx(20.0, abs=1e-6) and d["duration_s"] == pytest.approx(0.5, abs=1e-6)
    assert d["v_residual_pu"] == pytest.approx(0.3)
    assert d["reactive_current"]["rise_time_s"] == pytest.approx(rise_time_one_cycle_mean(0.02, 0.005), abs=1e-6)
    assert g["lvrt"]["grid_code"] == "GB/T 19963-2011" and g["lvrt"]["ride_through"] is True
    assert "GB/T 19963-2011" in html and "v_grid_pu (terminal voltage (instantaneous))" in html


def test_timing_figures(full):
    _, _, res = full
    tt = res["timing"]["topics"]
    assert tt["/quad/odometry"]["rate_hz"] == pytest.approx(200.0, rel=1e-3)
    assert tt["/turbine/shaft"]["rate_hz"] == pytest.approx(100.0, rel=1e-3)
    assert tt["/turbine/shaft"]["jitter_p99_s"] < 1e-6  # written on its own 10 ms grid
    assert tt["/quad/odometry"]["latency_p50_s"] == pytest.approx(0.0, abs=1e-9)


def test_latency_and_jitter_from_offsets(tmp_path):
    from flightwind_ros.analysis.series_to_bag import MessageFactory, write_bag
    from flightwind_ros.analysis import timing

    f = MessageFactory()
    rng = np.random.default_rng(2)
    t = np.arange(0, 5, 0.01) + rng.uniform(-5e-4, 5e-4, 500)
    msgs = [("/quad/wind", float(x), f.vector3_stamped(float(x), (1, 0, 0))) for x in np.sort(t)]
    bag = write_bag(tmp_path / "b", msgs, log_offset_s={"/quad/wind": 0.003})
    tm = timing.bag_timing(load_bag(bag, progress=False))["topics"]["/quad/wind"]
    assert tm["latency_p50_s"] == pytest.approx(0.003, abs=1e-6)
    assert tm["rate_hz"] == pytest.approx(100.0, rel=0.01)
    assert 2e-4 < tm["jitter_std_s"] < 6e-4  # difference of two U(-0.5, 0.5) ms: sigma 0.41 ms


KILLER = textwrap.dedent("""
    import os, signal, sys
    sys.path.insert(0, {test_dir!r})
    from analysis_helpers import quad_run
    from flightwind_ros.analysis.series_to_bag import MessageFactory, TOPIC_TYPES, quad_messages
    from flightwind_ros.bag.writer import BagWriter
    f = MessageFactory()
    t, q = quad_run()
    msgs = sorted(quad_messages(f, t, q), key=lambda m: m[1])
    w = BagWriter({bag!r}, chunk_interval_s=1000.0)
    for i, (topic, ts, msg) in enumerate(msgs):
        if topic not in w.topics:
            w.add_topic(topic, TOPIC_TYPES[topic])
        w.write(topic, f.ts.serialize_cdr(msg, TOPIC_TYPES[topic]), int(ts * 1e9))
        if i == len(msgs) // 2:
            w.flush()          # the recorder's periodic chunk flush
    print("killing", flush=True)
    os.kill(os.getpid(), signal.SIGKILL)   # the rest is in the open chunk: lost
""")


def test_bag_cut_short_by_sigkill_gives_a_report(tmp_path):
    bag = tmp_path / "killed"
    proc = subprocess.run([sys.executable, "-c", KILLER.format(test_dir=str(Path(__file__).parent), bag=str(bag))],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == -9, proc.stderr
    assert not (bag / "metadata.yaml").exists()
    res = analyze_bag(bag, tmp_path / "out", progress=False)
    assert res["truncated"] and any("killed" in w for w in res["warnings"])
    assert res["systems"] == ["quad"]
    # about half of the 8 s run survived (the flush came after half of the messages)
    assert 3.0 < res["duration_s"] < 5.0
    assert (tmp_path / "out" / "report.html").is_file()
    # the bag was read, not modified
    assert sorted(p.name for p in bag.iterdir()) == ["killed_0.mcap"]


def test_bag_missing_a_topic_gives_a_report(tmp_path):
    bag = write_full_bag(tmp_path / "b", turbine=False, grid=False, drop_topics=("/quad/reference",))
    res = analyze_bag(bag, tmp_path / "out", progress=False)
    assert res["systems"] == ["quad"]
    assert any("/quad/reference" in w for w in res["warnings"])
    assert "tracking_rms_m" not in res["quad"]
    assert res["quad"]["estimator_error"]["position_rms_m"] > 0
    html = (tmp_path / "out" / "report.html").read_text()
    assert "/quad/reference" in html


@pytest.mark.parametrize("kind", ["missing", "folder", "text", "garbage_mcap", "garbage_bag"])
def test_not_a_bag_is_a_clear_error(tmp_path, kind, capsys):
    if kind == "missing":
        p = tmp_path / "nope"
    elif kind == "folder":
        p = tmp_path
        (p / "readme.txt").write_text("hello")
    elif kind == "text":
        p = tmp_path / "notes.mcap"
        p.write_text("not a bag at all")
    elif kind == "garbage_mcap":
        p = tmp_path / "x.mcap"
        p.write_bytes(os.urandom(5000))
    else:
        p = tmp_path / "bag"
        p.mkdir()
        (p / "metadata.yaml").write_text("rosbag2_bagfile_information: {version: 9, garbage")
        (p / "bag_0.mcap").write_bytes(b"\x89MCAP0\r\n" + os.urandom(3000))
    with pytest.raises(BagError):
        load_bag(p, progress=False)
    argv = ["analyze", str(p), "--out", str(tmp_path / "o")]
    if kind == "garbage_bag":  # the real console path once
        proc = subprocess.run(FLIGHTWIND + argv, capture_output=True, text=True, timeout=60, cwd=REPO)
        rc, err = proc.returncode, proc.stderr
    else:
        from flightwind_ros.cli import main

        rc = main(argv)
        err = capsys.readouterr().err
    assert rc == 2
    assert "Traceback" not in err
    assert str(p) in err.strip().splitlines()[-1]


def test_cli_analyze_json_and_export(full, tmp_path):
    bag, _, _ = full
    proc = subprocess.run(FLIGHTWIND + ["export", str(bag), "--format", "csv", "--topics", "/turbine/shaft",
                                        "/quad/odometry", "--out", str(tmp_path / "csv"), "--json"],
                          capture_output=True, text=True, timeout=120, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)
    assert set(res["files"]) == {"/turbine/shaft", "/quad/odometry"}
    import csv

    rows = list(csv.DictReader(open(res["files"]["/turbine/shaft"])))
    from analysis_helpers import turbine_run

    t, w = turbine_run()
    assert len(rows) == t.size
    assert float(rows[100]["time_s"]) == pytest.approx(t[100], abs=1e-9)
    assert float(rows[100]["rotor.velocity"]) == pytest.approx(w["rotor_speed_rad_s"][100], rel=1e-12)
    pq = export_bag(bag, tmp_path / "pq", "parquet", ["/grid/measurements"], progress=False)
    import pyarrow.parquet as pqt

    tab = pqt.read_table(pq["files"]["/grid/measurements"])
    assert "time_s" in tab.column_names and "v_rms_pu" in tab.column_names
    assert min(tab.column("v_rms_pu").to_pylist()) == pytest.approx(0.3)


def test_compare_two_runs(tmp_path):
    from flightwind_ros.analysis.series_to_bag import write_series_bag

    t, q = quad_run(z_dip_m=0.1)
    a = write_series_bag(tmp_path / "a", t, quad=q, run_info=RUN_INFO)
    t, q = quad_run(z_dip_m=0.4, roll_osc_deg=6.0)
    b = write_series_bag(tmp_path / "b", t, quad=q)
    res = compare_bags([a, b], tmp_path / "cmp", progress=False)
    z = res["metrics"]["quad.tracking_max_m.z"]
    assert z["values"] == pytest.approx([0.1, 0.4], rel=1e-3)
    assert z["differences"][0] == pytest.approx(0.3, rel=1e-3)
    html = (tmp_path / "cmp" / "compare.html").read_text()
    assert "FAIL" in html  # run b breaks both seed criteria
    assert html.count("data:image/png;base64,") >= 1
    second = json.loads((tmp_path / "cmp" / "2_b" / "metrics.json").read_text())
    verdicts = {c["name"]: c for c in second["criteria"]}
    assert verdicts["altitude error (max |z error|)"]["reason"] == "altitude-loop gain too low"
    assert verdicts["roll oscillation"]["reason"] == "attitude-loop bandwidth too low"


def test_switched_model_bag_reports_every_current_spectrum(tmp_path):
    """A bag of `flightwind harmonics --bag` (phase currents only, no voltage): the report shows the
    harmonic spectrum and THD of the stator, rotor and grid currents, equal to the study's own."""
    from flightwind_ros.analysis.grid_analysis import estimate_fundamental_hz
    from flightwind_ros.turbine import harmonics

    r = harmonics.run_study(cycles=2, settle_cycles=2, overrides={"pwm.step_s": 1e-5})   # 6 stator cycles
    harmonics.write_bag(tmp_path / "bag", r)
    res = analyze_bag(tmp_path / "bag", tmp_path / "out", progress=False)
    h = res["grid"]["harmonics"]
    assert set(h["currents"]) == {"i_a_pu", "i_stator_a_pu", "i_rotor_a_pu"}   # i_grid_a_pu = i_a_pu: once
    assert h["currents"]["i_a_pu"]["same_as"] == ["i_grid_a_pu"]
    for name, key in (("i_a_pu", "grid"), ("i_stator_a_pu", "stator"), ("i_rotor_a_pu", "rotor")):
        study, got = r["currents"][key], h["currents"][name]
        assert got["f1_hz"] == pytest.approx(study["f1_hz"], rel=1e-12), name
        assert got["cycles"] == study["cycles"], name
        assert got["thd"] == pytest.approx(study["thd_h50"], rel=1e-3), name
        assert f"figures/grid_harmonics_{name}.png" in res["figures"]
    assert h["currents"]["i_rotor_a_pu"]["f1_source"].startswith("run_info")
    html = (tmp_path / "out" / "report.html").read_text()
    assert "Harmonics of the current waveforms" in html and html.count("data:image/png;base64,") == len(res["figures"])
    # without run_info the rotor (slip) frequency is estimated from its single recorded cycle
    s = r["_series"]
    f_est = estimate_fundamental_hz(s["t_s"], s["phase"]["rotor"][0])
    assert f_est == pytest.approx(r["operating_point"]["rotor_frequency_hz"], rel=1e-3)


def test_export_of_topics_not_in_the_bag_is_an_error(full, tmp_path, capsys):
    from flightwind_ros.cli import main

    bag, _, _ = full
    out = tmp_path / "x"
    assert main(["export", str(bag), "--topics", "/no/such", "/quad/odometry", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "/no/such" in err and "/quad/odometry" in err and "/grid/measurements" in err
    assert not out.exists()                          # nothing written


@pytest.mark.parametrize("command", ["analyze", "compare", "export"])
def test_unwritable_output_folder_is_a_clear_error(full, tmp_path, command, capsys):
    from flightwind_ros.cli import main

    bag, _, _ = full
    blocker = tmp_path / "file"
    blocker.write_text("a file where a folder should be")
    bags = [str(bag), str(bag)] if command == "compare" else [str(bag)]
    for out in ("/proc/nope", str(blocker / "sub"), str(blocker)):
        assert main([command, *bags, "--out", out]) == 2, out
        err = capsys.readouterr().err
        assert "Traceback" not in err and out in err.strip().splitlines()[-1]
