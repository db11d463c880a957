"""The on-disk cache of figures that take seconds to compute (certified bounds, relaxations).

A robot's certified bound depends only on the robot (and its pose count or criterion), not on
the run that asks for it, so it is kept between runs: a second ``optdesign solve`` or
``evaluate`` of the same robot reads it instead of computing it again. One small JSON file
per key, written atomically; a damaged or unreadable file is computed again, an unwritable
folder only costs the recomputation.

Where (the environment variable :data:`CACHE_ENV`):

* unset: the user's cache folder, ``$XDG_CACHE_HOME/optdesign`` (``~/.cache/optdesign``);
* a path: that folder;
* empty, ``0``, ``off`` or ``none``: no disk cache (memory only).

The package version is part of every key, so figures computed by another version are never
read; callers add a version of their own computation for changes between releases.
"""

from __future__ import annotations

import json
import math
import os
from functools import lru_cache
from pathlib import Path
from typing import Any

from ..errors import OptdesignError
from .files import atomic_write

__all__ = ["CACHE_ENV", "cache_dir", "read", "write"]

#: The environment variable naming the cache folder.
CACHE_ENV = "OPTDESIGN_CACHE_DIR"
_OFF = {"", "0", "off", "none", "false", "no"}


def cache_dir() -> Path | None:
    """The cache folder (not created here), or None when the disk cache is off."""
    value = os.environ.get(CACHE_ENV)
    if value is not None:
        return None if value.strip().lower() in _OFF else Path(value).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "optdesign"


@lru_cache(maxsize=1)
def _package_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("optdesign-calib")
    except PackageNotFoundError:
        return "unknown"


def _path(kind: str, key: str) -> Path | None:
    folder = cache_dir()
    return None if folder is None else folder / f"{kind}-{_package_version()}-{key}.json"


def read(kind: str, key: str) -> dict[str, Any] | None:
    """The figures stored under (kind, key), or None (nothing stored, cache off, damaged file)."""
    path = _path(kind, key)
    try:
        if path is None or not path.is_file():
            return None
        data = json.loads(path.read_text(), parse_constant=_constant)
        return data if isinstance(data, dict) else None
    except (OSError, ValueError, TypeError):
        return None


def write(kind: str, key: str, data: dict[str, Any]) -> None:
    """Store ``data`` (JSON values; infinities allowed) under (kind, key); never raises."""
    path = _path(kind, key)
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, json.dumps(data, allow_nan=True))
    except (OSError, ValueError, TypeError, OptdesignError):
        pass


def _constant(name: str) -> float:
    return {"Infinity": math.inf, "-Infinity": -math.inf, "NaN": math.nan}[name]


