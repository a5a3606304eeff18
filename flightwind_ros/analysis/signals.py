"""Small shared helpers: signals as (t, x) pairs, resampling, summary statistics, run_info look-ups."""
from __future__ import annotations

from typing import Any, Iterable

import numpy as np


def stats(x) -> dict:
    """``{mean, std, min, max}`` of the finite values of ``x`` (NaN when none)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if not x.size:
        return {"mean": float("nan"), "std": float("nan"), "min": float("nan"), "max": float("nan")}
    return {"mean": float(x.mean()), "std": float(x.std()), "min": float(x.min()), "max": float(x.max())}


def hold(t_from, x_from, t_to) -> np.ndarray:
    """Zero-order hold of ``x_from`` (sampled at ``t_from``) at times ``t_to`` (NaN before the first sample).

    This is what a controller sees of a topic: the last message received.
    """
    t_from = np.asarray(t_from, float)
    x_from = np.asarray(x_from, float)
    idx = np.searchsorted(t_from, np.asarray(t_to, float), side="right") - 1
    out = x_from[np.clip(idx, 0, None)].astype(float)
    out[idx < 0] = np.nan
    return out


def interp(t_from, x_from, t_to) -> np.ndarray:
    """Linear interpolation, NaN outside the sampled span."""
    t_from = np.asarray(t_from, float)
    return np.interp(t_to, t_from, np.asarray(x_from, float), left=np.nan, right=np.nan)


def find_key(tree: Any, names: Iterable[str], lists: bool = False) -> Any:
    """First value stored under any of ``names`` anywhere in a nested dict/list (None if absent).

    Scalars only, or also lists with ``lists=True``; dotted names (``lvrt.curve_time_s``) also match
    the last part of a key written dotted in the tree."""
    names = set(names)
    stack = [tree]
    while stack:
        node = stack.pop(0)
        if isinstance(node, dict):
            for k, v in node.items():
                key = str(k)
                hit = key in names or key.rsplit(".", 1)[-1] in names
                if hit and not isinstance(v, dict) and (lists or not isinstance(v, list)):
                    return v
            stack.extend(node.values())
        elif isinstance(node, list):
            stack.extend(node)
    return None


def criterion(name: str, value: float, limit: float, passed: bool | None, reason: str, unit: str = "",
              basis: str = "") -> dict:
    """One pass/fail row of the report."""
    return {"name": name, "value": value, "limit": limit, "unit": unit,
            "passed": None if passed is None else bool(passed), "reason": reason, "basis": basis}
