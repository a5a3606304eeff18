"""JSON text of results: numpy arrays and scalars converted, non-finite floats written as null.

Every writer of metrics.json, summaries and ``--json`` output goes through :func:`to_json`, so NaN and
infinity (a metric that does not exist for a run) never produce the invalid JSON tokens ``NaN``/``Infinity``.
"""
from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def jsonable(obj: Any, drop_private: bool = False) -> Any:
    """Plain-Python copy of ``obj`` (dict keys as strings); ``drop_private`` leaves out keys starting
    with ``_`` (series and other bulky internals that ride along in result dicts)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v, drop_private) for k, v in obj.items()
                if not (drop_private and str(k).startswith("_"))}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v, drop_private) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist(), drop_private)
    if isinstance(obj, np.generic):
        return jsonable(obj.item(), drop_private)
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def to_json(obj: Any, drop_private: bool = False, **kw) -> str:
    """JSON text of :func:`jsonable` ``(obj)``; ``kw`` go to :func:`json.dumps`."""
    return json.dumps(jsonable(obj, drop_private), **kw)
