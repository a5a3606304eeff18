"""Fatigue: rainflow cycle counting (ASTM E1049-85) and damage-equivalent loads (DEL).

Cycle counting is done by the maintained ``rainflow`` package (ASTM E1049-85 §5.4.4
four-point rules; residual half cycles counted as 0.5), never by hand.

Damage-equivalent load (Palmgren-Miner, linear S-N curve of slope ``-1/m``; MLife,
Hayman 2012, NREL/TP-5000-54953, eq. 3; IEC 61400-13)::

    DEL_m = ( sum_i n_i * S_i**m / N_eq ) ** (1/m)

``S_i`` = load range of cycle ``i`` (peak-to-peak, no mean correction: MLife's default
"fixed mean"), ``n_i`` = its count (1 or 0.5). The reference cycle count ``N_eq`` is stated
with every result: by default the short-term "1 Hz DEL" of MLife, ``N_eq = f_eq * T`` with
``f_eq = 1 Hz`` and ``T`` the record duration, so the DEL is the range of a 1 Hz sine that
does the same damage in the same time. Pass ``n_eq=1e7`` for the 10^7-cycle convention.
Wöhler exponents: 3 and 4 (welded steel: tower, shaft), 10 (glass-fibre composite: blades).
"""
from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np
import rainflow

WOHLER_EXPONENTS = (3, 4, 10)


def rainflow_cycles(series: Sequence[float]) -> np.ndarray:
    """(K, 3) array of (range, mean, count) of every counted cycle (count 1.0 or 0.5)."""
    x = np.asarray(series, dtype=float)
    x = x[np.isfinite(x)]
    if x.size < 3:
        return np.zeros((0, 3))
    rows = [(rng, mean, count) for rng, mean, count, _, _ in rainflow.extract_cycles(x)]
    return np.asarray(rows, dtype=float).reshape(-1, 3)


def cycle_table(series: Sequence[float], ndigits: int | None = None) -> list[tuple[float, float]]:
    """(range, total count) sorted by range, as the ASTM E1049 tables list them."""
    return [(float(r), float(c)) for r, c in rainflow.count_cycles(np.asarray(series, float), ndigits=ndigits)]


def damage_equivalent_load(series: Sequence[float], m: float, n_eq: float) -> float:
    """DEL (same unit as ``series``) for Wöhler exponent ``m`` at ``n_eq`` reference cycles."""
    if not n_eq > 0:
        raise ValueError(f"n_eq = {n_eq!r}: the reference cycle count must be > 0")
    cyc = rainflow_cycles(series)
    if not cyc.size:
        return 0.0
    return float((np.sum(cyc[:, 2] * cyc[:, 0] ** m) / n_eq) ** (1.0 / m))


def miner_damage(series: Sequence[float], m: float, s_ref: float, n_ref: float) -> float:
    """Miner damage sum D = sum n_i / N_i with the S-N curve N(S) = n_ref * (s_ref / S)**m."""
    cyc = rainflow_cycles(series)
    if not cyc.size:
        return 0.0
    return float(np.sum(cyc[:, 2] * (cyc[:, 0] / s_ref) ** m) / n_ref)


def del_table(series: Sequence[float], duration_s: float, exponents: Iterable[float] = WOHLER_EXPONENTS,
              f_eq_hz: float = 1.0, n_eq: float | None = None) -> dict:
    """DELs for each exponent, with the reference stated: ``{'n_eq', 'f_eq_hz', 'basis', 'del': {m: value}}``.

    ``n_eq`` defaults to ``f_eq_hz * duration_s`` (MLife short-term DEL).
    """
    f_used = None
    if n_eq is None:
        f_used = float(f_eq_hz)
        if not duration_s > 0:
            raise ValueError(f"duration_s = {duration_s!r}: must be > 0 to set N_eq = f_eq * T")
        n_eq = f_eq_hz * duration_s
        basis = f"N_eq = {f_eq_hz:g} Hz x {duration_s:.1f} s = {n_eq:.0f} cycles"
    else:
        basis = f"N_eq = {n_eq:.3g} cycles"
    cyc = rainflow_cycles(series)
    out = {}
    for m in exponents:
        out[f"m{m:g}"] = float((np.sum(cyc[:, 2] * cyc[:, 0] ** m) / n_eq) ** (1.0 / m)) if cyc.size else 0.0
    return {"n_eq": float(n_eq), "f_eq_hz": f_used, "basis": basis,
            "cycles": float(cyc[:, 2].sum()) if cyc.size else 0.0,
            "max_range": float(cyc[:, 0].max()) if cyc.size else 0.0, "del": out}
