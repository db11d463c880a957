"""The robots and plans shipped with the package (``optdesign/data``)."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["list_examples", "example_path", "example_plan_path"]


def _data_dir(sub: str) -> Path:
    return Path(str(resources.files("optdesign") / "data" / sub))


def list_examples() -> dict[str, list[str]]:
    """Names of the shipped example robots, plans and measurement files (which are plans too)."""
    robots = sorted(p.stem for p in _data_dir("robots").glob("*.toml"))
    plans = sorted(p.stem for p in _data_dir("plans").glob("*.csv"))
    measured = sorted(p.stem for p in _data_dir("measurements").glob("*.csv"))
    return {"robots": robots, "plans": plans, "measurements": measured}


def example_path(name: str) -> Path | None:
    """Path of the shipped robot file ``name`` (``None`` if there is none)."""
    p = _data_dir("robots") / f"{name}.toml"
    return p if p.is_file() else None


def example_plan_path(name: str) -> Path | None:
    """Path of the shipped plan ``name`` (``None`` if there is none); a shipped measurement file
    is the plan of its measured poses."""
    for sub in ("plans", "measurements"):
        p = _data_dir(sub) / f"{name}.csv"
        if p.is_file():
            return p
    return None
