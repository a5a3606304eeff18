"""Timing figures per topic: achieved rate, stamp jitter, gaps and latency.

* rate: ``(n - 1) / (last stamp - first stamp)`` (Hz), on header stamps (the node clock;
  sim time in lockstep) and on the recorder's receive times;
* jitter: standard deviation and 99th percentile of ``|period - median period|`` of stamps (s);
* gaps: periods longer than 1.5 median periods (lost or late messages);
* latency: receive time - header stamp (s), meaningful only when both come from the same clock;
  reported when their median difference is below 10 s, else marked as different clocks;
* out-of-order: stamps that go backwards in receive order.
"""
from __future__ import annotations

import numpy as np

from .bag_reader import BagData, TopicSeries

SAME_CLOCK_LIMIT_S = 10.0


def topic_timing(s: TopicSeries) -> dict:
    """Timing figures of one topic (see module docstring); NaN where undefined."""
    n = len(s)
    out: dict = {"type": s.msgtype, "count": n}
    log_t = s.log_ns.astype(float) * 1e-9
    stamp = s.stamp_s
    has_stamp = np.isfinite(stamp).all() and (stamp != 0).any()
    ts = stamp if has_stamp else log_t
    out["stamped"] = bool(has_stamp)
    if n >= 2:
        span = ts[-1] - ts[0]
        out["rate_hz"] = float((n - 1) / span) if span > 0 else float("nan")
        lspan = log_t[-1] - log_t[0]
        out["receive_rate_hz"] = float((n - 1) / lspan) if lspan > 0 else float("nan")
        d = np.diff(ts)
        med = float(np.median(d))
        out["period_median_s"] = med
        dev = np.abs(d - med)
        out["jitter_std_s"] = float(np.std(d))
        out["jitter_p99_s"] = float(np.percentile(dev, 99))
        out["period_max_s"] = float(d.max())
        out["gaps"] = int(np.sum(d > 1.5 * med)) if med > 0 else 0
        out["out_of_order"] = int(np.sum(d < 0))
    else:
        for k in ("rate_hz", "receive_rate_hz", "period_median_s", "jitter_std_s", "jitter_p99_s", "period_max_s"):
            out[k] = float("nan")
        out["gaps"] = out["out_of_order"] = 0
    if has_stamp and n:
        lat = log_t - stamp
        med = float(np.median(lat))
        if abs(med) < SAME_CLOCK_LIMIT_S:
            out["latency_mean_s"] = float(lat.mean())
            out["latency_p50_s"] = med
            out["latency_p99_s"] = float(np.percentile(lat, 99))
            out["latency_max_s"] = float(lat.max())
            out["same_clock"] = True
        else:
            out["same_clock"] = False
    return out


def bag_timing(bag: BagData) -> dict:
    """``{'duration_s', 'messages', 'topics': {topic: topic_timing}}`` of a loaded bag."""
    topics = {name: topic_timing(s) for name, s in sorted(bag.topics.items()) if len(s)}
    return {"duration_s": bag.duration_s, "messages": int(sum(len(s) for s in bag.topics.values())),
            "topics": topics}
