"""Measured hub-height wind from a CSV file (time, speed), linearly interpolated.

File: two numeric columns ``time_s, wind_m_s`` (an optional header line is skipped; ``#`` starts a
comment). Times must increase strictly. Before the first sample the first value is held, after
the last the last one.
"""
from __future__ import annotations

import math
from bisect import bisect_right
from pathlib import Path

from flightwind_ros.core.params import ConfigError
from flightwind_ros.wind.deterministic import HubWind


class MeasuredWind(HubWind):
    """Wind series read from ``path``."""

    def __init__(self, path):
        self.path = Path(path)
        try:
            lines = self.path.read_text(encoding="utf-8").splitlines()
        except FileNotFoundError:
            raise ConfigError("wind.file", str(path), "file not found") from None
        t, v = [], []
        for no, line in enumerate(lines, 1):
            s = line.split("#", 1)[0].strip()
            if not s:
                continue
            parts = [p for p in s.replace(";", ",").replace("\t", ",").replace(" ", ",").split(",") if p]
            try:
                a, b = float(parts[0]), float(parts[1])
            except (ValueError, IndexError):
                if not t:
                    continue  # header
                raise ConfigError("wind.file", str(path), f"line {no}: expected two numbers 'time_s, wind_m_s'") from None
            if not (math.isfinite(a) and math.isfinite(b)) or b < 0:
                raise ConfigError("wind.file", str(path), f"line {no}: non-finite value or negative speed")
            if t and a <= t[-1]:
                raise ConfigError("wind.file", str(path), f"line {no}: time {a} does not increase")
            t.append(a)
            v.append(b)
        if len(t) < 2:
            raise ConfigError("wind.file", str(path), "need at least two samples")
        self.t, self.v = t, v

    def speed(self, t_s: float) -> float:
        t, v = self.t, self.v
        if t_s <= t[0]:
            return v[0]
        if t_s >= t[-1]:
            return v[-1]
        i = bisect_right(t, t_s) - 1
        return v[i] + (v[i + 1] - v[i]) * (t_s - t[i]) / (t[i + 1] - t[i])

    def mean_speed(self) -> float:
        return sum(self.v) / len(self.v)
