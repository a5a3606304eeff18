"""On-disk cache of the rotor's quasi-steady CP/CT/CQ table (:meth:`BladeElementMomentum.aero_table`).

The table is a pure function of the rotor parameters, the blade and airfoil files they name and the BEM code,
and a graph's turbine nodes would each spend 1.5-2 CPU s on it at start-up (the airfoil spline fits, the numba
kernels and 1 681 BEM solves). The key is a SHA-256 over all of these, so any change to a parameter, a data file
or the model's source gives another file; a file that cannot be read is rebuilt, and a cache folder that cannot
be written is skipped (the table is then computed as before). The folder is ``$FLIGHTWIND_CACHE_DIR``, else
``$XDG_CACHE_HOME/flightwind_ros``, else ``~/.cache/flightwind_ros``; ``FLIGHTWIND_CACHE_DIR=off`` disables it.
"""
from __future__ import annotations

import hashlib
import os
import tempfile
import zipfile
from pathlib import Path
from typing import Callable

import numpy as np

from flightwind_ros.core.paths import resolve

#: the model code the table depends on (its source bytes enter the key)
_MODEL_SOURCES = ("bem.py", "bem_numba.py", "airfoil.py")
_FIELDS = ("tsr", "pitch_rad", "cp", "ct", "cq", "converged")


def cache_dir() -> Path | None:
    """The cache folder, or None when disabled."""
    env = os.environ.get("FLIGHTWIND_CACHE_DIR")
    if env:
        return None if env.lower() in ("off", "0", "none") else Path(env)
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "flightwind_ros"


def table_key(rotor_params: dict, rotor_file: Path) -> str:
    """SHA-256 (hex) of the rotor parameters, the blade and airfoil files they name, and the model's source."""
    h = hashlib.sha256()
    h.update(repr(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in rotor_params.items())).encode())
    files = [rotor_params["blade_file"], *rotor_params["airfoil_files"]]
    here = Path(__file__).resolve().parent
    for f in [resolve(f, rotor_file) for f in files] + [here / s for s in _MODEL_SOURCES]:
        h.update(str(Path(f).name).encode())
        h.update(Path(f).read_bytes())
    return h.hexdigest()


def _load(path: Path):
    from flightwind_ros.turbine.bem import AeroTable

    with np.load(path) as z:
        arrays = {k: np.array(z[k]) for k in _FIELDS}
        return AeroTable(arrays["tsr"], arrays["pitch_rad"], arrays["cp"], arrays["ct"], arrays["cq"],
                         float(z["rho"]), float(z["radius_m"]), arrays["converged"])


def _store(path: Path, table) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".tmp.npz")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, rho=table.rho, radius_m=table.radius_m,
                     **{k: np.asarray(getattr(table, k)) for k in _FIELDS[:-1]},
                     converged=np.ones(np.shape(table.cp), bool) if table.converged is None else table.converged)
        os.replace(tmp, path)   # atomic: two nodes storing at once leave one whole file
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def cached_aero_table(rotor_params: dict, rotor_file: Path, build: Callable[[], object]):
    """The table for these rotor inputs: from the cache when it holds it, else ``build()`` (stored for next time).

    ``rotor_params`` are the validated ``rotor.*`` values, ``rotor_file`` the rotor.yaml their file names are
    relative to."""
    folder = cache_dir()
    if folder is None:
        return build()
    path = folder / f"aero_table-{table_key(rotor_params, rotor_file)[:32]}.npz"
    if path.exists():
        try:
            return _load(path)
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
            pass   # a damaged file: rebuilt and replaced below
    table = build()
    try:
        _store(path, table)
    except OSError:
        pass
    return table
