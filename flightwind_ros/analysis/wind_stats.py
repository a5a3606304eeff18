"""Wind-speed statistics and annual energy production (AEP).

Weibull fit: ``scipy.stats.weibull_min.fit`` by maximum likelihood with location fixed at 0,
giving shape ``k`` and scale ``c`` (m/s) of ``f(v) = k/c (v/c)^(k-1) exp(-(v/c)^k)``.

Power curve: method of bins of IEC 61400-12-1 (0.5 m/s bins centred on multiples of 0.5 m/s,
bin mean wind and bin mean power). AEP (IEC 61400-12-1 §9.3)::

    AEP = N_h * sum_i [F(V_i) - F(V_{i-1})] * (P_{i-1} + P_i) / 2,   N_h = 8760 h

with ``F`` the cumulative Weibull (or Rayleigh, k = 2) distribution. Only the bins the
run actually covered contribute; the probability mass they cover is returned with the AEP
("coverage"), so an AEP from a short run is never silently extrapolated. The IEC 61400-1
reference sites are Rayleigh with annual mean 10, 8.5, 7.5 m/s (classes I, II, III).
"""
from __future__ import annotations

import math

import numpy as np
from scipy import stats

HOURS_PER_YEAR = 8760.0
IEC_CLASS_MEAN_WIND_M_S = {"I": 10.0, "II": 8.5, "III": 7.5}


def weibull_fit(v_m_s) -> tuple[float, float]:
    """(shape k, scale c m/s) of the wind speeds ``v_m_s`` (positive finite values only)."""
    v = np.asarray(v_m_s, dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    if v.size < 10:
        raise ValueError(f"{v.size} positive wind samples: too few for a Weibull fit")
    if np.std(v) < 1e-6 * np.mean(v):
        raise ValueError(f"steady wind ({np.mean(v):.3g} m/s): no distribution to fit")
    k, _, c = stats.weibull_min.fit(v, floc=0.0)
    return float(k), float(c)


def rayleigh_scale(mean_m_s: float) -> float:
    """Weibull scale c of a Rayleigh (k = 2) distribution of mean ``mean_m_s``: c = 2 v_mean / sqrt(pi)."""
    return 2.0 * mean_m_s / math.sqrt(math.pi)


def binned_power_curve(v_m_s, p_w, bin_width_m_s: float = 0.5, min_samples: int = 1) -> dict:
    """IEC method-of-bins power curve: ``{'v', 'p', 'n', 'edges'}`` (bin means, counts, edges)."""
    v = np.asarray(v_m_s, dtype=float)
    p = np.asarray(p_w, dtype=float)
    ok = np.isfinite(v) & np.isfinite(p)
    v, p = v[ok], p[ok]
    if not v.size:
        return {"v": np.zeros(0), "p": np.zeros(0), "n": np.zeros(0, int), "edges": np.zeros(0)}
    lo = (math.floor(v.min() / bin_width_m_s - 0.5) + 0.5) * bin_width_m_s
    hi = (math.ceil(v.max() / bin_width_m_s + 0.5) - 0.5) * bin_width_m_s
    edges = np.arange(lo, hi + 0.5 * bin_width_m_s, bin_width_m_s)
    idx = np.digitize(v, edges) - 1
    vb, pb, nb, eb = [], [], [], []
    for i in range(edges.size - 1):
        sel = idx == i
        if sel.sum() >= min_samples:
            vb.append(v[sel].mean())
            pb.append(p[sel].mean())
            nb.append(int(sel.sum()))
            eb.append((edges[i], edges[i + 1]))
    return {"v": np.array(vb), "p": np.array(pb), "n": np.array(nb, int), "edges": np.array(eb)}


def aep_from_power_curve(v_bins, p_bins, k: float, c: float) -> dict:
    """AEP (Wh/year) of a binned power curve at Weibull (k, c): ``{'aep_wh', 'coverage', 'k', 'c'}``.

    Trapezoidal IEC sum between consecutive bin centres; coverage = Weibull probability between
    the first and last bin centre (the fraction of the year the curve describes).
    """
    v = np.asarray(v_bins, dtype=float)
    p = np.asarray(p_bins, dtype=float)
    if v.size < 2:
        return {"aep_wh": float("nan"), "coverage": 0.0, "k": k, "c": c}
    order = np.argsort(v)
    v, p = v[order], p[order]
    F = stats.weibull_min.cdf(v, k, scale=c)
    aep = HOURS_PER_YEAR * float(np.sum(np.diff(F) * 0.5 * (p[1:] + p[:-1])))
    return {"aep_wh": aep, "coverage": float(F[-1] - F[0]), "k": float(k), "c": float(c)}


def aep_iec_classes(v_bins, p_bins) -> dict:
    """AEP at the IEC 61400-1 class I/II/III Rayleigh reference sites."""
    return {cls: aep_from_power_curve(v_bins, p_bins, 2.0, rayleigh_scale(vm))
            for cls, vm in IEC_CLASS_MEAN_WIND_M_S.items()}
