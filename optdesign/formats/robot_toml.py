"""Reading the values of a parsed robot file (TOML tables): each check gives a one-line error.

Every function takes ``where`` (e.g. ``"robot file 'arm.toml'"``) to name the file in its
:class:`~optdesign.errors.RobotFileError`. Angles in files are in degrees (``*_deg``) or
radians (``*_rad``), lengths in metres (``*_m``); the values returned are SI.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import RobotFileError

__all__ = ["table", "check_keys", "number", "number_list", "joint_limits", "joint_names", "flag",
           "integer", "angles", "MAX_RAD_LIMIT"]

#: Largest |joint limit| in radians a file may give under ``joint_limits_rad``: a few turns.
#: Beyond it the numbers are almost surely degrees written under the wrong key.
MAX_RAD_LIMIT = 4 * math.pi


def table(cfg: dict[str, Any], key: str, where: str, required: bool = True) -> dict[str, Any]:
    """The sub-table ``[key]`` of ``cfg``, checked to be a table (``{}`` when absent and optional)."""
    val = cfg.get(key)
    if val is None:
        if required:
            raise RobotFileError(f"{where}: missing [{key}] table.")
        return {}
    if not isinstance(val, dict):
        raise RobotFileError(f"{where}: '{key}' must be a table.")
    return val


def check_keys(tab: dict[str, Any], allowed: set[str], where: str, name: str) -> None:
    """Reject unknown keys (they are typos more often than not)."""
    unknown = sorted(set(tab) - allowed)
    if unknown:
        raise RobotFileError(f"{where}: unknown key(s) {', '.join(unknown)} in [{name}]; "
                             f"allowed: {', '.join(sorted(allowed))}.")


def number_list(val: Any, key: str, where: str, length: int | None = None,
                per: str = "one per joint") -> NDArray[np.float64]:
    """A flat list of finite numbers (``length`` of them when given; ``per`` says what they are)."""
    if not isinstance(val, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                            for v in val):
        raise RobotFileError(f"{where}: '{key}' must be a list of numbers.")
    arr = np.array(val, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise RobotFileError(f"{where}: '{key}' holds non-finite numbers ({val}).")
    if length is not None and arr.size != length:
        raise RobotFileError(f"{where}: '{key}' must have {length} entries ({per}); "
                             f"got {arr.size}.")
    return _length_scale(arr, key, where)


def _length_scale(value: Any, key: str, where: str) -> Any:
    """A length (a key in ``_m`` or ``_mm``) within optdesign.limits.MAX_LENGTH_M: a tracker at
    1e300 m overflowed its squared distance (a numpy warning, then a misleading error)."""
    from ..limits import check_range

    if key.endswith("_m"):
        check_range(value, f"'{key}'", where, high="MAX_LENGTH_M", magnitude=True, error=RobotFileError)
    elif key.endswith("_mm"):
        check_range(np.asarray(value, dtype=float) * 1e-3, f"'{key}' (in m)", where, high="MAX_LENGTH_M",
                    magnitude=True, error=RobotFileError)
    return value


def number(val: Any, key: str, where: str, positive: bool = False) -> float:
    """A finite number (> 0 when ``positive``)."""
    if not isinstance(val, (int, float)) or isinstance(val, bool) or not math.isfinite(val):
        raise RobotFileError(f"{where}: '{key}' must be a finite number; got {val!r}.")
    if positive and val <= 0:
        raise RobotFileError(f"{where}: '{key}' must be > 0; got {val!r}.")
    return float(_length_scale(float(val), key, where))


def flag(tab: dict[str, Any], key: str, default: bool, where: str, name: str) -> bool:
    """``tab[key]`` as a TOML boolean (``default`` when absent)."""
    v = tab.get(key, default)
    if not isinstance(v, bool):
        raise RobotFileError(f"{where}: '{key}' in [{name}] must be true or false; got {v!r}.")
    return v


def integer(tab: dict[str, Any], key: str, default: int, minimum: int, where: str, name: str) -> int:
    """``tab[key]`` as an integer >= ``minimum`` (``default`` when absent)."""
    v = tab.get(key, default)
    if isinstance(v, bool) or not isinstance(v, int) or v < minimum:
        raise RobotFileError(f"{where}: '{key}' in [{name}] must be an integer >= {minimum}; got {v!r}.")
    return v


def angles(tab: dict[str, Any], stem: str, n: int, where: str, required: bool) -> NDArray[np.float64]:
    """``<stem>_deg`` or ``<stem>_rad``: n angles -> radians (zeros when absent and optional)."""
    deg, rad = f"{stem}_deg", f"{stem}_rad"
    if deg in tab and rad in tab:
        raise RobotFileError(f"{where}: give {deg} or {rad}, not both.")
    if deg in tab:
        return np.radians(number_list(tab[deg], deg, where, n))
    if rad in tab:
        return number_list(tab[rad], rad, where, n)
    if required:
        raise RobotFileError(f"{where}: missing {deg} in [robot].")
    return np.zeros(n)


def joint_limits(tab: dict[str, Any], n: int, where: str,
                 default_deg: tuple[float, float] | None = (-180.0, 180.0)
                 ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``joint_limits_deg`` or ``joint_limits_rad``: n pairs [lower, upper] -> radians.

    Radian limits beyond :data:`MAX_RAD_LIMIT` are rejected: they are degrees under the
    wrong key (a plan would otherwise hold q1 = -169.6 rad without a word).
    """
    has_deg, has_rad = "joint_limits_deg" in tab, "joint_limits_rad" in tab
    if has_deg and has_rad:
        raise RobotFileError(f"{where}: give joint_limits_deg or joint_limits_rad, not both.")
    if not (has_deg or has_rad):
        if default_deg is None:
            raise RobotFileError(f"{where}: missing joint_limits_deg.")
        return np.full(n, math.radians(default_deg[0])), np.full(n, math.radians(default_deg[1]))
    key = "joint_limits_deg" if has_deg else "joint_limits_rad"
    val = tab[key]
    if not isinstance(val, list) or not all(isinstance(p, list) for p in val):
        raise RobotFileError(f"{where}: '{key}' must be a list of [lower, upper] pairs.")
    if len(val) != n:
        raise RobotFileError(f"{where}: '{key}' has {len(val)} pairs for {n} joints.")
    pairs = np.array([number_list(p, key, where, 2) for p in val]) if n else np.zeros((0, 2))
    bad = np.flatnonzero(pairs[:, 0] > pairs[:, 1])
    if bad.size:
        j = bad[0]
        raise RobotFileError(f"{where}: lower joint limit above upper for joint {j + 1} "
                             f"({pairs[j, 0]:g} > {pairs[j, 1]:g} in '{key}').")
    if has_rad:
        wide = np.flatnonzero(np.max(np.abs(pairs), axis=1) > MAX_RAD_LIMIT) if n else []
        if len(wide):
            j = wide[0]
            raise RobotFileError(f"{where}: joint {j + 1} limits [{pairs[j, 0]:g}, {pairs[j, 1]:g}] in "
                                 f"'joint_limits_rad' are more than {MAX_RAD_LIMIT / (2 * math.pi):g} "
                                 "turns; if they are degrees, write them under joint_limits_deg.")
    else:
        pairs = np.radians(pairs)
    return pairs[:, 0].copy(), pairs[:, 1].copy()


def joint_names(tab: dict[str, Any], n: int, where: str) -> tuple[str, ...]:
    """Optional ``joint_names``: n distinct strings (default q1..qn)."""
    names = tab.get("joint_names")
    if names is None:
        return tuple(f"q{i + 1}" for i in range(n))
    if (not isinstance(names, list) or len(names) != n or not all(isinstance(s, str) and s for s in names)
            or len(set(names)) != n):
        raise RobotFileError(f"{where}: 'joint_names' must be {n} distinct non-empty strings.")
    return tuple(names)
