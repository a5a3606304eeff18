"""Spectra: Welch power spectral density, dominant peaks, harmonic spectrum and THD.

PSD: ``scipy.signal.welch`` (Hann window, 50 % overlap, linear detrend, one-sided
density in unit²/Hz). Signals recorded at uneven stamps are first put on a uniform
grid at their median sample period (linear interpolation).

Harmonics and THD follow IEC 61000-4-7 (grouping aside): a rectangular window of an
integer number of fundamental cycles (10 cycles = 200 ms at 50 Hz), so harmonic ``h``
falls exactly on FFT bin ``h * n_cycles``; amplitudes are peak values;
``THD = sqrt(sum_{h=2..H} A_h^2) / A_1`` with ``H`` = 50 or the highest order below Nyquist.
"""
from __future__ import annotations

import numpy as np
from scipy import signal


def uniform(t_s, x, dt_s: float | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """(t, x, dt) of ``x`` resampled on a uniform grid (median step unless ``dt_s`` given)."""
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(x, dtype=float)
    ok = np.isfinite(t) & np.isfinite(x)
    t, x = t[ok], x[ok]
    if t.size < 4:
        raise ValueError("need at least 4 finite samples for a spectrum")
    order = np.argsort(t, kind="stable")
    t, x = t[order], x[order]
    keep = np.concatenate(([True], np.diff(t) > 0))
    t, x = t[keep], x[keep]
    dt = float(np.median(np.diff(t))) if dt_s is None else float(dt_s)
    tu = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    return tu, np.interp(tu, t, x), dt


def welch_psd(t_s, x, segment_s: float | None = None, dt_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(f Hz, PSD unit²/Hz) by Welch's method; segments of ``segment_s`` (default: record/4, i.e. 7 averages
    with 50 % overlap, at least 256 samples)."""
    _, xu, dt = uniform(t_s, x, dt_s)
    fs = 1.0 / dt
    n = xu.size
    nper = int(round(segment_s * fs)) if segment_s else max(min(256, n), n // 4)
    nper = max(4, min(nper, n))
    return signal.welch(xu, fs=fs, window="hann", nperseg=nper, noverlap=nper // 2, detrend="linear",
                        scaling="density")


def dominant_peak(f, psd, f_min_hz: float = 0.0) -> tuple[float, float]:
    """(frequency Hz, PSD value) of the largest PSD value above ``f_min_hz`` (DC excluded),
    refined by a parabola through the peak bin and its neighbours (log PSD)."""
    f = np.asarray(f)
    p = np.asarray(psd)
    mask = f > max(f_min_hz, 0.0)
    if not mask.any():
        return float("nan"), float("nan")
    idx = np.flatnonzero(mask)
    k = idx[np.argmax(p[idx])]
    fk = float(f[k])
    if 0 < k < f.size - 1 and np.all(p[k - 1:k + 2] > 0):
        a, b, c = np.log(p[k - 1:k + 2])
        denom = a - 2 * b + c
        if denom < 0:
            fk = float(f[k] + 0.5 * (a - c) / denom * (f[1] - f[0]))
    return fk, float(p[k])


def harmonic_spectrum(t_s, x, f1_hz: float, n_cycles: int = 10, max_order: int = 50) -> dict:
    """Harmonic amplitudes (peak) of ``x`` over its last ``n_cycles`` fundamental cycles.

    Returns ``{'orders', 'amplitudes', 'thd', 'f1_hz', 'window_s', 'max_order'}``; THD is a fraction.
    """
    tu, xu, dt = uniform(t_s, x)
    fs = 1.0 / dt
    n_win = int(round(n_cycles * fs / f1_hz))
    if n_win > xu.size:
        raise ValueError(f"record of {xu.size * dt:.3f} s is shorter than {n_cycles} cycles of {f1_hz} Hz")
    seg = xu[-n_win:]
    spec = np.fft.rfft(seg) / n_win
    amp = 2.0 * np.abs(spec)
    h_max = min(max_order, int((fs / 2.0) / f1_hz - 1e-9))
    if h_max < 1:
        raise ValueError(f"sampling at {fs:.0f} Hz cannot resolve a {f1_hz} Hz fundamental")
    orders = np.arange(1, h_max + 1)
    bins = orders * n_cycles
    a = amp[bins]
    thd = float(np.sqrt(np.sum(a[1:] ** 2)) / a[0]) if a[0] > 0 else float("nan")
    return {"orders": orders, "amplitudes": a, "thd": thd, "f1_hz": float(f1_hz),
            "window_s": n_win * dt, "max_order": int(h_max)}


def thd(t_s, x, f1_hz: float, n_cycles: int = 10, max_order: int = 50) -> float:
    """Total harmonic distortion (fraction) of ``x`` at fundamental ``f1_hz``."""
    return harmonic_spectrum(t_s, x, f1_hz, n_cycles, max_order)["thd"]
