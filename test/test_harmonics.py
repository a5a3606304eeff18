"""Harmonic study of the switched DFIG: agreement with the averaged model, PWM sidebands at their
analytic positions (rotor frame and stator-side images), THD falling with the carrier frequency,
IEC 61000-4-7 grouping, the bag/CLI outputs and bad inputs."""
import json
import math

import numpy as np
import pytest

from flightwind_ros.core.params import ConfigError
from flightwind_ros.turbine import harmonics


@pytest.fixture(scope="module")
def rated():
    return harmonics.run_study()


@pytest.fixture(scope="module")
def rated_4k():
    return harmonics.run_study(carrier_hz=4000.0)


@pytest.fixture(scope="module")
def rsc_only():
    """Slip -0.2 (1200 rpm): rotor frequency 10 Hz, every line on the 5 Hz grid of a 0.2 s window;
    GSC averaged, so only the rotor-side converter switches."""
    return harmonics.run_study(slip=-0.2, overrides={"pwm.gsc": "averaged"})


def test_fundamentals_and_mean_torque_agree_with_the_averaged_model(rated):
    for name in ("stator", "rotor", "grid"):
        c = rated["currents"][name]
        assert abs(c["fundamental_error"]) < 0.005, name
        assert np.isfinite(c["thd_h50"]) and np.isfinite(c["td"]) and c["td"] > 0
    assert abs(rated["torque"]["error"]) < 0.005
    assert rated["torque"]["averaged_nm"] == pytest.approx(43093.55, rel=1e-6)
    assert rated["pwm"]["overmodulated_intervals"] == {"rsc": 0, "gsc": 0}


def _freqs(peaks, k):
    return sorted(round(p["f_hz"], 1) for p in peaks[:k])


def test_rotor_side_sidebands_and_their_stator_images_at_the_analytic_positions(rsc_only):
    """Slip -0.2: the rotor current's fundamental is -10 Hz (negative sequence) in the rotor frame, the rotor
    turns at (1 - s) f_s = 60 Hz. Three-phase carrier PWM: lines m f_c + n f_0 with n != 0 mod 3, positive
    sequence for n = 1 mod 3, negative for n = 2 mod 3 (f_0 = -10 Hz):
      rotor  m = 1: n = +-2 -> 1980, 2020 Hz; n = +-4 -> 1960, 2040 Hz;  m = 2: n = +-1 -> 3990, 4010 Hz
      stator (complex rotor-frame frequency + 60 Hz): -1980 + 60, +2020 + 60, +1960 + 60, -2040 + 60
             -> 1920, 2080, 2020, 1980 Hz;  m = 2: +3990 + 60, -4010 + 60 -> 4050, 3950 Hz (= 2 f_c +- f_s)."""
    c = rsc_only["currents"]
    assert _freqs(c["rotor"]["sidebands"]["m1"], 4) == [1960.0, 1980.0, 2020.0, 2040.0]
    assert _freqs(c["rotor"]["sidebands"]["m2"], 2) == [3990.0, 4010.0]
    assert _freqs(c["stator"]["sidebands"]["m1"], 4) == [1920.0, 1980.0, 2020.0, 2080.0]
    assert _freqs(c["stator"]["sidebands"]["m2"], 2) == [3950.0, 4050.0]
    # the dominant rotor line pair of the first group is f_c +- 2 f_r
    assert _freqs(c["rotor"]["sidebands"]["m1"], 2) == [1980.0, 2020.0]
    for name in ("rotor", "stator"):
        for g in ("m1", "m2"):
            for pk in c[name]["sidebands"][g]:
                assert pk["source"].startswith("rsc") and abs(pk["error_hz"]) < 0.05


def test_off_grid_sidebands_at_rated_slip_within_a_fraction_of_a_bin(rated):
    """Rated slip -0.1737: rotor lines at non-integer frequencies (f_c +- 2 f_r = 1982.63 / 2017.37 Hz...);
    the measured peaks (Hann, 3-bin refinement) sit on the analytic ones within 5 % of the 5 Hz bin; the GSC's
    f_c +- 2 f_s (1900 / 2100 Hz) dominate the grid current's first carrier group."""
    c = rated["currents"]
    for name in ("stator", "rotor", "grid"):
        assert c[name]["sideband_max_error_hz"] < 0.05 * c[name]["sideband_resolution_hz"]
    assert _freqs(c["grid"]["sidebands"]["m1"], 2) == [1900.0, 2100.0]
    m2 = sorted(p["f_hz"] for p in c["rotor"]["sidebands"]["m2"][:2])
    f_r = rated["operating_point"]["rotor_frequency_hz"]              # 2 f_c -+ f_r in the rotor frame
    assert m2 == pytest.approx([4000 - f_r, 4000 + f_r], abs=0.25)


def test_distortion_falls_when_the_carrier_frequency_is_raised(rated, rated_4k):
    """Ripple current ~ V_dc / (L f_c): doubling the carrier about halves the total distortion; the IEC
    order range (<= 2.5 kHz) then holds no carrier group at all."""
    for name in ("stator", "rotor", "grid"):
        a, b = rated["currents"][name], rated_4k["currents"][name]
        assert 0.35 < b["td"] / a["td"] < 0.65, name
        assert b["thd_h50"] < a["thd_h50"]
        assert abs(b["fundamental_error"]) < 0.005
    assert abs(rated_4k["torque"]["error"]) < 0.005
    assert rated_4k["torque"]["ripple_pp_nm"] < 0.65 * rated["torque"]["ripple_pp_nm"]


def test_result_does_not_depend_on_the_step(rated):
    """Pulse edges are exact inside a step: 10 us (50 steps per carrier) gives the 5 us figures."""
    coarse = harmonics.run_study(overrides={"pwm.step_s": 1e-5})
    assert coarse["pwm"]["steps_per_carrier"] == 50
    for name in ("stator", "rotor", "grid"):
        assert coarse["currents"][name]["td"] == pytest.approx(rated["currents"][name]["td"], rel=0.01)


def test_iec_groups_keep_interharmonics_that_plain_bins_miss():
    """50 Hz + a 2 % line at 1930 Hz (an interharmonic: between orders 38 and 39) + 3 % 5th harmonic."""
    fs, f1 = 200_000.0, 50.0
    t = np.arange(0, 0.2, 1 / fs)
    x = np.sin(2 * np.pi * f1 * t) + 0.02 * np.sin(2 * np.pi * 1930 * t) + 0.03 * np.sin(2 * np.pi * 250 * t)
    m = harmonics.current_metrics(t, x, f1, 10)
    assert m["thd_h50"] == pytest.approx(0.03, rel=1e-6)                 # plain bins: only the 5th
    assert m["thdg_h50"] == pytest.approx(math.hypot(0.02, 0.03), rel=1e-6)
    assert m["td"] == pytest.approx(math.hypot(0.02, 0.03), rel=1e-6)
    assert m["fundamental_pu"] == pytest.approx(1.0, rel=1e-9)


def test_operating_point_schedule_and_bad_inputs():
    from flightwind_ros.turbine.grid_interface import GridInterface

    gi = GridInterface.from_config(None)
    w, tq = harmonics.schedule_operating_point(gi, slip=0.1)
    assert w == pytest.approx(0.9 * 1000 * math.pi / 30) and tq == pytest.approx(harmonics.K_REGION2 * w * w)
    w, tq = harmonics.schedule_operating_point(gi, torque_nm=20000.0)
    assert harmonics.K_REGION2 * w * w == pytest.approx(20000.0)
    with pytest.raises(ConfigError, match="slip"):
        harmonics.run_study(slip=0.005)                  # 0.25 Hz rotor current: no usable window
    with pytest.raises(ConfigError, match="slip"):
        harmonics.run_study(slip=0.7)
    with pytest.raises(ConfigError, match="cycles"):
        harmonics.run_study(cycles=0)
    with pytest.raises(ConfigError, match="pwm.carrier_hz"):
        harmonics.run_study(carrier_hz=500.0)
    with pytest.raises(ConfigError, match="pwm.step_s"):
        harmonics.run_study(overrides={"pwm.step_s": 4e-5})


def test_cli_writes_csv_png_json_and_a_bag_that_analyze_reads(tmp_path, capsys):
    from flightwind_ros.analysis.analyze import analyze_bag
    from flightwind_ros.cli import main

    out = tmp_path / "h"
    assert main(["harmonics", "--out", str(out), "--json", "--bag", "--cycles", "10"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert set(r["currents"]) == {"stator", "rotor", "grid"}
    csv = np.loadtxt(out / "harmonics_currents.csv", delimiter=",", skiprows=1, max_rows=50)
    header = (out / "harmonics_currents.csv").read_text().splitlines()[0].split(",")
    assert header[0] == "t_s" and "i_grid_a_pu" in header and csv.shape[1] == len(header)
    from PIL import Image

    img = np.asarray(Image.open(out / "harmonics_spectrum.png").convert("L"), float)
    assert img.shape[0] > 500 and img.std() > 10
    m = analyze_bag(out / "bag", tmp_path / "an", progress=False)
    h = m["grid"]["harmonics"]
    assert h["signal"] == "i_a_pu"
    assert h["thd"] == pytest.approx(r["currents"]["grid"]["thd_h50"], rel=1e-3)
