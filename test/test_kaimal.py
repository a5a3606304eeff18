"""Kaimal turbulence (PSD, turbulence intensity), IEC EOG shape, measured CSV wind."""

import numpy as np
import pytest
from scipy.signal import welch

from flightwind_ros.core.params import ConfigError
from flightwind_ros.wind.iec_gust import ExtremeOperatingGust, eog_gust_amplitude
from flightwind_ros.wind.kaimal import (KaimalTurbulence, expected_record_variance, kaimal_psd,
                                        longitudinal_scale_m, ntm_sigma)
from flightwind_ros.wind.measured import MeasuredWind


def test_iec_constants():
    assert longitudinal_scale_m(90.0) == pytest.approx(8.1 * 42.0)
    assert ntm_sigma(15.0, "A") == pytest.approx(0.16 * (0.75 * 15 + 5.6))
    assert ntm_sigma(15.0, "C") == pytest.approx(0.12 * (0.75 * 15 + 5.6))


def test_psd_matches_kaimal_within_band():
    v = 12.0
    p_all = []
    for seed in range(8):
        k = KaimalTurbulence(v, "B", duration_s=1200.0, dt_s=0.1, seed=seed, scale_to_sigma=False)
        f, p = welch(k.fluctuation, fs=10.0, nperseg=2048)
        p_all.append(p)
    p = np.mean(p_all, axis=0)
    ref = kaimal_psd(f, v, ntm_sigma(v, "B"), longitudinal_scale_m(90.0))
    # log-spaced bands between 0.01 and 1 Hz: band-averaged PSD within +-15 % of the spectrum
    edges = np.logspace(-2, 0, 9)
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (f >= lo) & (f < hi)
        ratio = p[sel].mean() / ref[sel].mean()
        assert 0.85 < ratio < 1.15, (lo, hi, ratio)


def test_turbulence_intensity():
    v = 11.4
    sig = ntm_sigma(v, "B")
    # raw spectral records: variance = the spectrum's integral over the record's band (expected value)
    var = [KaimalTurbulence(v, "B", 600.0, 0.05, seed=s, scale_to_sigma=False).fluctuation.var() for s in range(30)]
    exp = expected_record_variance(sig, v, longitudinal_scale_m(90.0), 600.0, 0.05)
    assert np.mean(var) == pytest.approx(exp, rel=0.10)  # 30 records: std of the mean ~5 %
    # IEC-scaled record: 10-minute TI = I_ref (0.75 V + 5.6)/V exactly; seeded and reproducible
    k1 = KaimalTurbulence(v, "B", 600.0, 0.05, seed=4)
    k2 = KaimalTurbulence(v, "B", 600.0, 0.05, seed=4)
    series = np.array(k1.series)
    assert series.std() / series.mean() == pytest.approx(0.14 * (0.75 * v + 5.6) / v, rel=1e-3)
    assert k1.series == k2.series
    assert k1.speed(12.345) == k2.speed(12.345)


def test_eog_shape_iec():
    # class I-B, V_hub 11.4 m/s, D 126 m, hub 90 m: V_gust = 3.3 sigma1/(1 + 0.1 D/Λ1) (the smaller term)
    sigma1 = 0.14 * (0.75 * 11.4 + 5.6)
    vg = 3.3 * sigma1 / (1 + 0.1 * 126 / 42)
    assert eog_gust_amplitude(11.4, "I", "B", 126.0, 90.0) == pytest.approx(vg)
    assert vg == pytest.approx(5.029, abs=1e-3)
    g = ExtremeOperatingGust(11.4, t_start_s=10.0)
    assert g.speed(9.99) == 11.4 and g.speed(10.0) == pytest.approx(11.4) and g.speed(20.5) == pytest.approx(11.4)
    assert g.speed(10.0 + 5.25) == pytest.approx(11.4 + 0.74 * vg)  # peak at T/2
    t = np.linspace(10.0, 20.5, 2001)
    v = np.array([g.speed(x) for x in t])
    assert v.max() == pytest.approx(11.4 + 0.74 * vg, rel=1e-6)
    first = t < 15.25
    assert v[first].min() < 11.4 - 0.1 * vg  # the dip precedes the rise
    assert np.allclose(v, v[::-1], atol=1e-9)  # symmetric about T/2


def test_measured_csv(tmp_path):
    p = tmp_path / "w.csv"
    p.write_text("time_s,wind_m_s\n0,5\n10,7\n20,6\n")
    w = MeasuredWind(p)
    assert w.speed(5.0) == pytest.approx(6.0) and w.speed(-1) == 5 and w.speed(99) == 6
    assert w.velocity(15.0, None)[0] == pytest.approx(6.5)
    p.write_text("0,5\n0,7\n")
    with pytest.raises(ConfigError, match="does not increase"):
        MeasuredWind(p)
    with pytest.raises(ConfigError, match="not found"):
        MeasuredWind(tmp_path / "none.csv")
