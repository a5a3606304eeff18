"""Where the package's shipped files (config/, msg_docs/) live.

In a source checkout (``pip install -e``) they sit beside the package; after
``colcon build`` or a wheel install they are under ``<prefix>/share/flightwind_ros``.
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

PACKAGE = "flightwind_ros"
_SOURCE_ROOT = Path(__file__).resolve().parents[2]


def share_dir() -> Path:
    """The folder that holds ``config/`` and ``msg_docs/``."""
    if (_SOURCE_ROOT / "config").is_dir() and (_SOURCE_ROOT / "package.xml").is_file():
        return _SOURCE_ROOT
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE))
    except Exception:  # ament_index not installed or package not indexed
        return Path(sys.prefix) / "share" / PACKAGE


def config_path(*parts: str) -> Path:
    """Path of a shipped configuration file, e.g. ``config_path('vehicles', 'f450.yaml')``."""
    return share_dir().joinpath("config", *parts)


def resolve(path: str | os.PathLike, base: str | os.PathLike | None = None) -> Path:
    """Resolve ``path``: absolute as is, else relative to ``base`` (a file or folder), else to config/."""
    p = Path(path)
    if p.is_absolute():
        return p
    if base is not None:
        b = Path(base)
        b = b.parent if b.suffix else b
        if (b / p).exists():
            return (b / p).resolve()
    if p.exists():
        return p.resolve()
    return config_path(str(p))


def find_scenario(name: str | os.PathLike) -> Path:
    """A scenario file: ``name`` itself if it exists, else ``config/scenarios/<name>[.yaml]``.

    Returns ``Path(name)`` unchanged when neither exists, so the loader reports that path as missing.
    """
    p = Path(name)
    if p.exists():
        return p
    cand = config_path("scenarios", p.name if p.suffix == ".yaml" else p.name + ".yaml")
    return cand if cand.exists() and len(p.parts) == 1 else p
