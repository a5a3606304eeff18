"""Airfoil polars: read AeroDyn tables, interpolate Cl/Cd/Cm in angle of attack.

Readers
-------
* :func:`read_aerodyn13` -- AeroDyn v13 airfoil file (the set CCBlade's NREL 5-MW test uses):
  14 header lines (3 title lines, number of tables, Re [millions], control setting, stall angle,
  zero-Cn angle, Cn slope, Cn at +/- stall, alpha at min Cd, min Cd), then rows
  ``alpha[deg] Cl Cd Cm`` up to ``EOT``. Only the first table is used.
* :func:`read_airfoilinfo` -- AeroDyn 15 AirfoilInfo v1.01 file: ``value name ! comment`` lines,
  the 30 Beddoes-Leishman unsteady-aero (UA) constants when ``InclUAdata`` is True, ``NumAlf`` and
  the table. UA constants are returned in :attr:`Polar.ua` with their file names (angles in deg
  as in the file, ``C_nalpha`` in 1/rad).
* :func:`read_polar` detects the format.

Interpolation (a modelling choice, see docs/turbine_aero.md)
------------------------------------------------------------
``smoothing="ccblade"`` (default) fits, like CCBlade's ``CCAirfoil``, a smoothing bicubic/linear
``scipy.interpolate.RectBivariateSpline`` over (alpha [rad], two identical Re columns) with
``s = 0.1`` for Cl and ``s = 0.001`` for Cd (Cm: ``s = 0.001``); the smoothing removes spurious
multiple BEM solutions that kinks in the tables create. ``smoothing="linear"`` interpolates the
raw table linearly (what AeroDyn does with ``InterpOrd = 1``). With linear interpolation the BEM
lands just outside CCBlade's own NREL 5-MW tolerance at 14 m/s; we ship the spline as default.

For speed every polar is sampled once on a uniform alpha grid (:data:`GRID_STEP_DEG`); evaluation
is then a vectorised linear lookup on that grid (error < 1e-6 in Cl against the spline itself).
:class:`AirfoilSet` stacks several polars on the same grid so the BEM evaluates all blade elements,
each with its own airfoil, in one gather.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flightwind_ros.core.params import ConfigError

GRID_STEP_DEG = 0.02
SMOOTHING_CHOICES = ("ccblade", "linear")
CCBLADE_SMOOTHING = {"cl": 0.1, "cd": 0.001, "cm": 0.001}


@dataclass
class Polar:
    """One airfoil table: alpha [deg], Cl, Cd, Cm (-), and optional UA constants."""

    name: str
    alpha_deg: np.ndarray
    cl: np.ndarray
    cd: np.ndarray
    cm: np.ndarray
    re_million: float = float("nan")
    ua: dict = field(default_factory=dict)
    source: str = ""
    header: dict = field(default_factory=dict)


def _bad(path, what):
    return ConfigError("<airfoil file>", str(path), what)


def _table_rows(lines, start, path, stop_at_eot=True, count=None):
    rows = []
    for raw in lines[start:]:
        text = raw.split("!")[0].strip()
        if not text:
            continue
        if stop_at_eot and text.upper().startswith("EOT"):
            break
        parts = text.split()
        try:
            vals = [float(p) for p in parts[:4]]
        except ValueError:
            break
        if len(vals) < 3:
            raise _bad(path, f"table row {raw.strip()!r} needs alpha, Cl, Cd[, Cm]")
        if len(vals) == 3:
            vals.append(0.0)
        rows.append(vals)
        if count is not None and len(rows) == count:
            break
    return rows


def _finish(name, rows, path, **kw) -> Polar:
    if len(rows) < 2:
        raise _bad(path, "airfoil table needs at least 2 rows")
    arr = np.asarray(rows, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise _bad(path, "airfoil table has non-finite values")
    # the AD13 DU25_A17 file repeats its -13 deg row verbatim: drop exact duplicates only
    dup = np.r_[False, np.all(arr[1:] == arr[:-1], axis=1)]
    arr = arr[~dup]
    if np.any(np.diff(arr[:, 0]) <= 0):
        raise _bad(path, "airfoil table alpha must be strictly increasing")
    if arr[0, 0] > -180.0 + 1e-9 or arr[-1, 0] < 180.0 - 1e-9:
        # a partial table cannot be evaluated at the angles a parked or stalled rotor sees
        raise _bad(path, f"airfoil table must span -180..180 deg (has {arr[0, 0]}..{arr[-1, 0]})")
    return Polar(name=name, alpha_deg=arr[:, 0], cl=arr[:, 1], cd=arr[:, 2], cm=arr[:, 3],
                 source=str(path), **kw)


def read_aerodyn13(path: str | os.PathLike) -> Polar:
    """Read an AeroDyn v13 airfoil file (first table only)."""
    lines = _read_lines(path)
    if len(lines) < 16:
        raise _bad(path, "too short for an AeroDyn v13 airfoil file")
    header = {}
    names = ["n_tables", "re_million", "control", "stall_deg", "zero_cn_deg", "cn_slope",
             "cn_stall_pos", "cn_stall_neg", "alpha_cd_min_deg", "cd_min"]
    for i, key in enumerate(names):
        try:
            header[key] = float(lines[3 + i].split()[0])
        except (ValueError, IndexError):
            raise _bad(path, f"line {4 + i}: expected a number for {key}") from None
    rows = _table_rows(lines, 13, path)
    return _finish(Path(path).stem, rows, path, re_million=header["re_million"], header=header)


def read_airfoilinfo(path: str | os.PathLike) -> Polar:
    """Read an AeroDyn 15 AirfoilInfo v1.01 file (first table and its UA constants)."""
    lines = _read_lines(path)
    values: dict[str, str] = {}
    table_start = None
    for i, raw in enumerate(lines):
        text = raw.split("!")[0].strip()
        parts = text.split()
        if len(parts) >= 2 and not _is_number_row(parts):
            values.setdefault(parts[1], parts[0])
            if parts[1] == "NumAlf":
                table_start = i + 1
                break
    if table_start is None:
        raise _bad(path, "no NumAlf line: not an AirfoilInfo v1.01 file")
    try:
        n_alf = int(float(values["NumAlf"]))
    except ValueError:
        raise _bad(path, f"NumAlf = {values['NumAlf']!r} is not a number") from None
    rows = _table_rows(lines, table_start, path, stop_at_eot=False, count=n_alf)
    if len(rows) != n_alf:
        raise _bad(path, f"NumAlf = {n_alf} but {len(rows)} table rows")
    ua = {}
    if values.get("InclUAdata", "False").strip('"').lower() == "true":
        for key, val in values.items():
            try:
                ua[key] = float(val)
            except ValueError:
                ua[key] = val.strip('"')
    re_m = float(values.get("Re", "nan"))
    return _finish(Path(path).stem, rows, path, re_million=re_m, ua=ua, header=dict(values))


def read_polar(path: str | os.PathLike) -> Polar:
    """Read an AeroDyn v13 or AirfoilInfo v1.01 (AD15) file, detecting the format."""
    lines = _read_lines(path)
    if any("NumAlf" in ln for ln in lines[:120]):
        return read_airfoilinfo(path)
    return read_aerodyn13(path)


def _is_number_row(parts):
    try:
        float(parts[0]), float(parts[1])
        return True
    except ValueError:
        return False


def _read_lines(path):
    try:
        with open(path, "r", encoding="utf-8", errors="replace") as fh:
            return fh.read().splitlines()
    except FileNotFoundError:
        raise _bad(path, "file not found") from None
    except IsADirectoryError:
        raise _bad(path, "is a directory, expected an airfoil file") from None


class Airfoil:
    """Cl, Cd, Cm of one polar as functions of alpha [rad], vectorised.

    ``smoothing``: ``"ccblade"`` (smoothing spline as CCBlade) or ``"linear"`` (raw table).
    """

    def __init__(self, polar: Polar, smoothing: str = "ccblade"):
        if smoothing not in SMOOTHING_CHOICES:
            raise ConfigError("polar_smoothing", smoothing, f"one of {SMOOTHING_CHOICES}")
        self.polar = polar
        self.name = polar.name
        self.smoothing = smoothing
        self.alpha_grid_deg = np.linspace(-180.0, 180.0, int(round(360.0 / GRID_STEP_DEG)) + 1)
        grid_rad = np.radians(self.alpha_grid_deg)
        self.cl_grid = self._fit(polar.cl, "cl")(grid_rad)
        self.cd_grid = self._fit(polar.cd, "cd")(grid_rad)
        self.cm_grid = self._fit(polar.cm, "cm")(grid_rad)

    def _fit(self, values, which):
        a = np.radians(self.polar.alpha_deg)
        if self.smoothing == "linear" or len(a) < 3:
            return lambda x: np.interp(x, a, values)
        from scipy.interpolate import RectBivariateSpline

        kx = min(len(a) - 1, 3)
        spl = RectBivariateSpline(a, [1e1, 1e15], np.c_[values, values], kx=kx, ky=1,
                                  s=CCBLADE_SMOOTHING[which])
        return lambda x: spl.ev(x, np.full_like(x, 1e6))

    def evaluate(self, alpha_rad):
        """(cl, cd, cm) at ``alpha_rad`` (any shape; wrapped into [-pi, pi))."""
        return _lookup(self.alpha_grid_deg[0], np.asarray(alpha_rad, dtype=float),
                       self.cl_grid[None], self.cd_grid[None], self.cm_grid[None], 0)


def _wrap_deg(alpha_rad):
    deg = np.degrees(alpha_rad)
    return (deg + 180.0) % 360.0 - 180.0


def _lookup(a0_deg, alpha_rad, cl, cd, cm, row):
    x = (_wrap_deg(alpha_rad) - a0_deg) * (1.0 / GRID_STEP_DEG)
    i = np.minimum(x.astype(np.intp), cl.shape[1] - 2)
    w = x - i
    c0 = cl[row, i]
    d0 = cd[row, i]
    m0 = cm[row, i]
    return (c0 + w * (cl[row, i + 1] - c0), d0 + w * (cd[row, i + 1] - d0),
            m0 + w * (cm[row, i + 1] - m0))


class AirfoilSet:
    """Several airfoils sampled on one alpha grid, evaluated per element in one gather."""

    def __init__(self, airfoils: list[Airfoil]):
        if not airfoils:
            raise ConfigError("airfoil_files", [], "at least one airfoil file")
        self.airfoils = list(airfoils)
        self.names = [a.name for a in airfoils]
        self.a0_deg = airfoils[0].alpha_grid_deg[0]
        self.cl = np.vstack([a.cl_grid for a in airfoils])
        self.cd = np.vstack([a.cd_grid for a in airfoils])
        self.cm = np.vstack([a.cm_grid for a in airfoils])

    @classmethod
    def from_files(cls, paths, smoothing: str = "ccblade") -> "AirfoilSet":
        return cls([Airfoil(read_polar(p), smoothing) for p in paths])

    def __len__(self):
        return len(self.airfoils)

    def evaluate(self, alpha_rad, af_index):
        """(cl, cd, cm) for element airfoil indices ``af_index`` (broadcast with ``alpha_rad``)."""
        return _lookup(self.a0_deg, alpha_rad, self.cl, self.cd, self.cm, af_index)


def zero_lift_alpha_and_slope(airfoil: Airfoil, window_deg: float = 4.0):
    """(alpha0 [rad], dCl/dalpha [1/rad]) of the attached-flow lift line.

    Taken from the AD15 UA constants (alpha0, C_nalpha) when the polar has them, else fitted to the
    static table between alpha0 - window and alpha0 + window by least squares.
    """
    ua = airfoil.polar.ua
    if ua and isinstance(ua.get("C_nalpha"), float) and ua["C_nalpha"] > 0:
        return math.radians(ua["alpha0"]), float(ua["C_nalpha"])
    a = airfoil.alpha_grid_deg
    cl = airfoil.cl_grid
    band = (a > -20) & (a < 20)
    if not np.any(band) or np.ptp(cl[band]) < 1e-6:
        return 0.0, 0.0
    idx = np.where(band)[0]
    sign_change = idx[:-1][np.sign(cl[idx[:-1]]) != np.sign(cl[idx[1:]])]
    if len(sign_change) == 0:
        return 0.0, 0.0
    k = sign_change[np.argmin(np.abs(a[sign_change]))]
    a0 = a[k] - cl[k] * (a[k + 1] - a[k]) / (cl[k + 1] - cl[k])
    sel = (a > a0 - window_deg) & (a < a0 + window_deg)
    slope = np.polyfit(np.radians(a[sel] - a0), cl[sel], 1)[0]
    return math.radians(a0), float(slope)
