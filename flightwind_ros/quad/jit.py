"""Compiled kernels for the quadrotor hot loops: numba ``@njit(cache=True)`` with safe fall-backs.

Every kernel of ``quad/*_kernels.py`` is decorated with :func:`kernel`. It compiles with
numba when available (``cache=True``: compiled once per machine, loaded in ~ms afterwards).
If the package directory is read-only, numba's cache falls back to the user cache directory;
if no cache location is writable at all, the kernel is compiled without a cache (one
compile per process). Without numba — or with ``FLIGHTWIND_NO_JIT=1`` — the kernels run as
plain Python functions (same results, ~100× slower), so nothing else in the package depends
on numba being present.

:data:`ENABLED` tells whether the kernels are compiled; the objects pick their default
``engine`` from it (``"numba"`` or ``"python"``: the readable reference implementations).
"""
from __future__ import annotations

import logging
import os

log = logging.getLogger("flightwind.quad.jit")

try:  # pragma: no cover - depends on the environment
    if os.environ.get("FLIGHTWIND_NO_JIT", "") not in ("", "0"):
        raise ImportError("disabled by FLIGHTWIND_NO_JIT")
    import numba as _numba

    ENABLED = True
except ImportError as _err:  # pragma: no cover
    _numba = None
    ENABLED = False
    log.debug("numba kernels disabled: %s", _err)


def kernel(fn):
    """``numba.njit(cache=True)`` if possible, else ``njit`` without cache, else the Python function."""
    if not ENABLED:
        return fn
    try:
        return _numba.njit(cache=True, error_model="numpy")(fn)
    except RuntimeError as err:   # no writable cache locator (read-only install, no user cache dir)
        log.debug("numba cache unavailable for %s: %s", fn.__name__, err)
        return _numba.njit(cache=False, error_model="numpy")(fn)


def default_engine() -> str:
    """``"numba"`` when the kernels are compiled, else ``"python"``."""
    return "numba" if ENABLED else "python"


def check_engine(engine: str | None) -> str:
    """Validate an ``engine`` argument (None = default)."""
    if engine is None:
        return default_engine()
    if engine not in ("numba", "python"):
        raise ValueError(f"engine must be 'numba' or 'python', got {engine!r}")
    return engine
