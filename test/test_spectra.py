"""Welch PSD, peak finding and THD on signals with known content."""
import numpy as np
import pytest

from flightwind_ros.analysis import spectra


def test_psd_of_sine_plus_noise_finds_the_sine():
    fs, f0 = 100.0, 3.7
    t = np.arange(0, 120, 1 / fs)
    rng = np.random.default_rng(0)
    x = 2.0 * np.sin(2 * np.pi * f0 * t) + rng.standard_normal(t.size)
    f, p = spectra.welch_psd(t, x, segment_s=20.0)
    fp, _ = spectra.dominant_peak(f, p)
    assert fp == pytest.approx(f0, abs=0.5 * (f[1] - f[0]))
    # Parseval: the PSD integrates to the variance (sine A^2/2 = 2 plus unit noise)
    assert np.trapezoid(p, f) == pytest.approx(np.var(x), rel=0.05)
    # the white-noise floor: 2 sigma^2 / fs one-sided
    floor = np.median(p[(f > 10) & (f < 40)])
    assert floor == pytest.approx(2.0 / fs, rel=0.15)


def test_psd_on_uneven_stamps():
    rng = np.random.default_rng(1)
    t = np.cumsum(0.01 + 0.001 * rng.uniform(-1, 1, 20000))
    x = np.sin(2 * np.pi * 1.25 * t)
    f, p = spectra.welch_psd(t, x)
    assert spectra.dominant_peak(f, p)[0] == pytest.approx(1.25, abs=f[1] - f[0])


def test_thd_of_known_harmonics():
    f1, fs = 50.0, 10000.0
    t = np.arange(0, 0.4, 1 / fs)
    x = (1.0 * np.sin(2 * np.pi * f1 * t) + 0.04 * np.sin(2 * np.pi * 5 * f1 * t + 0.3)
         + 0.03 * np.sin(2 * np.pi * 7 * f1 * t + 1.1))
    hs = spectra.harmonic_spectrum(t, x, f1)
    assert hs["thd"] == pytest.approx(0.05, rel=1e-6)  # sqrt(0.04^2 + 0.03^2)
    assert hs["amplitudes"][0] == pytest.approx(1.0, rel=1e-6)
    assert hs["amplitudes"][4] == pytest.approx(0.04, rel=1e-6)
    assert hs["window_s"] == pytest.approx(0.2)  # 10 cycles (IEC 61000-4-7)


def test_thd_limits_orders_to_nyquist_and_rejects_short_records():
    t = np.arange(0, 1, 1 / 1000.0)
    hs = spectra.harmonic_spectrum(t, np.sin(2 * np.pi * 50 * t), 50.0)
    assert hs["max_order"] == 9 and hs["thd"] < 1e-9
    with pytest.raises(ValueError):
        spectra.harmonic_spectrum(t[:50], np.zeros(50), 50.0)
