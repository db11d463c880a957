"""The ``[constraints]`` table of a robot file -> :class:`~optdesign.cell.Cell`.

All parts are optional; SI units, degrees only in ``_deg`` keys. Every mistake is one
:class:`~optdesign.errors.RobotFileError` line naming the key; see ``docs/cell.md``.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidInputError, RobotFileError
from ..formats.robot_toml import number, number_list
from .core import Cell, MarkerBox, Plane, SelfCollision, Tracker
from .keepout import KeepOut
from .kinematics import has_end_rotation, skeleton_of

__all__ = ["parse_constraints", "CONSTRAINT_KEYS"]

#: The keys each table accepts.
CONSTRAINT_KEYS: dict[str, set[str]] = {
    "constraints": {"joint_margin_deg", "joint_margin_m", "link_radius_m", "plane", "marker_box",
                    "tracker", "self_collision", "box", "cylinder"},
    "box": {"name", "min_m", "max_m", "clearance_m"},
    "cylinder": {"name", "base_m", "axis", "radius_m", "length_m", "clearance_m"},
    "plane": {"name", "point_m", "normal", "clearance_m", "applies_to"},
    "marker_box": {"min_m", "max_m"},
    "tracker": {"position_m", "range_m", "max_incidence_deg", "incidence_margin_deg", "marker_axis",
                "line_of_sight"},
    "self_collision": {"skip_adjacent", "use_collision_geometry", "srdf", "urdf", "package_dirs"},
}


# Small readers of TOML values (the cell sits below the robot-file layer and keeps its own).
def _keys(tab: dict[str, Any], name: str, where: str) -> None:
    allowed = CONSTRAINT_KEYS[name]
    unknown = sorted(set(tab) - allowed)
    if unknown:
        title = "constraints" if name == "constraints" else f"constraints.{name}"
        raise RobotFileError(f"{where}: unknown key(s) {', '.join(unknown)} in [{title}]; "
                             f"allowed: {', '.join(sorted(allowed))}.")


def _sub(tab: dict[str, Any], key: str, where: str) -> dict[str, Any] | None:
    val = tab.get(key)
    if val is None:
        return None
    if not isinstance(val, dict):
        raise RobotFileError(f"{where}: 'constraints.{key}' must be a table ([constraints.{key}]).")
    _keys(val, key, where)
    return val


def _vec3(val: Any, key: str, where: str) -> NDArray[np.float64]:
    if not isinstance(val, list) or len(val) != 3:
        raise RobotFileError(f"{where}: '{key}' must be 3 numbers [x, y, z]; got {val!r}.")
    return number_list(val, key, where, 3, per="x, y, z")


def _per(val: Any, key: str, count: int, what: str, where: str, *, minimum: float = 0.0) -> NDArray[np.float64]:
    """A number or a list of ``count`` numbers, each >= ``minimum``."""
    if isinstance(val, list):
        if len(val) != count:
            raise RobotFileError(f"{where}: '{key}' has {len(val)} entries but there are {count} {what}.")
        arr = number_list(val, key, where)
    else:
        arr = np.full(count, number(val, key, where))
    if np.any(arr < minimum):
        raise RobotFileError(f"{where}: '{key}' must be >= {minimum:g}; got {val!r}.")
    return arr


def _radii(val: Any, seg: list[str], where: str) -> NDArray[np.float64]:
    """``link_radius_m``: a number, a list (one per segment), or a table by segment name with an
    optional ``default`` (``{ "J1-column" = 0.09, default = 0.05 }``)."""
    if not isinstance(val, dict):
        return _per(val, "link_radius_m", len(seg), f"segments ({', '.join(seg)})", where)
    unknown = sorted(set(val) - set(seg) - {"default"})
    if unknown:
        raise RobotFileError(f"{where}: 'link_radius_m' names no segment {', '.join(map(repr, unknown))}; "
                             f"the segments: {', '.join(seg)} (or default).")
    missing = [s for s in seg if s not in val]
    if missing and "default" not in val:
        raise RobotFileError(f"{where}: 'link_radius_m' gives no radius for {', '.join(missing)}; "
                             "add them or a default.")
    return np.concatenate([_per(val.get(s, val.get("default")), f"link_radius_m {s}", 1, "segment", where)
                           for s in seg])


def _margin(tab: dict[str, Any], model: Any, where: str) -> NDArray[np.float64] | None:
    n = model.n_joints
    rev = np.array([t == "revolute" for t in model.joint_types])
    if "joint_margin_deg" not in tab and "joint_margin_m" not in tab:
        return None
    out = np.zeros(n)
    if "joint_margin_deg" in tab:
        out[rev] = np.radians(_per(tab["joint_margin_deg"], "joint_margin_deg", n, "joints", where))[rev]
    if "joint_margin_m" in tab:
        out[~rev] = _per(tab["joint_margin_m"], "joint_margin_m", n, "joints", where)[~rev]
    width = np.asarray(model.upper) - np.asarray(model.lower)
    bad = np.flatnonzero(2 * out > width)
    if bad.size:
        j = bad[0]
        f, unit = (math.degrees, "deg") if rev[j] else ((lambda v: v), "m")
        raise RobotFileError(f"{where}: the joint margin of {model.joint_names[j]} ({f(out[j]):.6g} {unit} "
                             f"on each side) is wider than half its range ({f(width[j]):.6g} {unit}).")
    return out


def _plane(tab: Any, k: int, where: str) -> Plane:
    if not isinstance(tab, dict):
        raise RobotFileError(f"{where}: each [[constraints.plane]] must be a table.")
    _keys(tab, "plane", where)
    name = tab.get("name", f"plane {k + 1}")
    if not isinstance(name, str) or not name:
        raise RobotFileError(f"{where}: plane 'name' must be a non-empty string.")
    for key in ("point_m", "normal"):
        if key not in tab:
            raise RobotFileError(f"{where}: plane {name!r} needs '{key}'.")
    point = _vec3(tab["point_m"], "point_m", where)
    normal = _vec3(tab["normal"], "normal", where)
    nrm = float(np.linalg.norm(normal))
    if nrm < 1e-12:
        raise RobotFileError(f"{where}: plane {name!r} has a zero normal; give the direction of the allowed side.")
    clearance = number(tab.get("clearance_m", 0.0), "clearance_m", where)
    if clearance < 0:
        raise RobotFileError(f"{where}: plane {name!r}: 'clearance_m' must be >= 0; got {clearance:g}.")
    applies = tab.get("applies_to", "robot")
    if applies not in ("robot", "marker"):
        raise RobotFileError(f"{where}: plane {name!r}: 'applies_to' must be \"robot\" or \"marker\"; "
                             f"got {applies!r}.")
    return Plane(name=name, point=point, normal=normal / nrm, clearance=clearance, applies_to=applies)


def _marker_box(tab: dict[str, Any], where: str) -> MarkerBox:
    for key in ("min_m", "max_m"):
        if key not in tab:
            raise RobotFileError(f"{where}: [constraints.marker_box] needs '{key}'.")
    lo, hi = _vec3(tab["min_m"], "min_m", where), _vec3(tab["max_m"], "max_m", where)
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        c = "xyz"[bad[0]]
        raise RobotFileError(f"{where}: [constraints.marker_box] min_m is above max_m in {c} "
                             f"({lo[bad[0]]:g} > {hi[bad[0]]:g}).")
    return MarkerBox(lower=lo, upper=hi)


def _tracker(tab: dict[str, Any], model: Any, where: str) -> Tracker:
    if "position_m" not in tab:
        raise RobotFileError(f"{where}: [constraints.tracker] needs 'position_m'.")
    pos = _vec3(tab["position_m"], "position_m", where)
    rng = None
    if "range_m" in tab:
        val = tab["range_m"]
        if not isinstance(val, list) or len(val) != 2:
            raise RobotFileError(f"{where}: 'range_m' must be [nearest, farthest] in metres; got {val!r}.")
        lo, hi = number_list(val, "range_m", where, 2, per="nearest, farthest")
        if lo < 0 or lo > hi:
            raise RobotFileError(f"{where}: 'range_m' must be [nearest, farthest] with 0 <= nearest <= "
                                 f"farthest; got {val!r}.")
        rng = (float(lo), float(hi))
    inc = None
    if "incidence_margin_deg" in tab and "max_incidence_deg" not in tab:
        raise RobotFileError(f"{where}: 'incidence_margin_deg' needs max_incidence_deg.")
    if "max_incidence_deg" in tab:
        deg = number(tab["max_incidence_deg"], "max_incidence_deg", where)
        if not 0 < deg <= 180:
            raise RobotFileError(f"{where}: 'max_incidence_deg' must be in (0, 180]; got {deg:g}.")
        if not has_end_rotation(model):
            raise RobotFileError(f"{where}: robot {model.name!r} has no end frame for max_incidence_deg.")
        margin = number(tab.get("incidence_margin_deg", 0.0), "incidence_margin_deg", where)
        if not 0 <= margin < deg:
            raise RobotFileError(f"{where}: 'incidence_margin_deg' must be >= 0 and below max_incidence_deg "
                                 f"({deg:g}); got {margin:g}.")
        inc = math.radians(deg - margin)  # the poses keep the margin inside the tracker's limit
    axis = _vec3(tab.get("marker_axis", [0.0, 0.0, 1.0]), "marker_axis", where)
    if np.linalg.norm(axis) < 1e-12:
        raise RobotFileError(f"{where}: 'marker_axis' is a zero vector; give the reflector's axis.")
    los = tab.get("line_of_sight", False)
    if not isinstance(los, bool):
        raise RobotFileError(f"{where}: 'line_of_sight' must be true or false; got {los!r}.")
    return Tracker(position=pos, range_m=rng, max_incidence=inc, marker_axis=axis / np.linalg.norm(axis),
                   line_of_sight=los)


def _keepout(tab: Any, kind: str, k: int, where: str) -> KeepOut:
    if not isinstance(tab, dict):
        raise RobotFileError(f"{where}: each [[constraints.{kind}]] must be a table.")
    _keys(tab, kind, where)
    name = tab.get("name", f"{kind} {k + 1}")
    if not isinstance(name, str) or not name:
        raise RobotFileError(f"{where}: {kind} 'name' must be a non-empty string.")
    need = ("min_m", "max_m") if kind == "box" else ("base_m", "radius_m", "length_m")
    for key in need:
        if key not in tab:
            raise RobotFileError(f"{where}: {kind} {name!r} needs '{key}'.")
    clearance = number(tab.get("clearance_m", 0.0), "clearance_m", where)
    if clearance < 0:
        raise RobotFileError(f"{where}: {kind} {name!r}: 'clearance_m' must be >= 0; got {clearance:g}.")
    if kind == "box":
        lo, hi = _vec3(tab["min_m"], "min_m", where), _vec3(tab["max_m"], "max_m", where)
        if np.any(lo >= hi):
            c = "xyz"[int(np.flatnonzero(lo >= hi)[0])]
            raise RobotFileError(f"{where}: box {name!r}: min_m must be below max_m in {c}.")
        return KeepOut(name=name, kind="box", clearance=clearance, lower=lo, upper=hi)
    axis = _vec3(tab.get("axis", [0.0, 0.0, 1.0]), "axis", where)
    if np.linalg.norm(axis) < 1e-12:
        raise RobotFileError(f"{where}: cylinder {name!r} has a zero axis.")
    radius, length = number(tab["radius_m"], "radius_m", where), number(tab["length_m"], "length_m", where)
    if radius <= 0 or length <= 0:
        raise RobotFileError(f"{where}: cylinder {name!r}: 'radius_m' and 'length_m' must be > 0.")
    return KeepOut(name=name, kind="cylinder", clearance=clearance, base=_vec3(tab["base_m"], "base_m", where),
                   axis=axis / np.linalg.norm(axis), radius=radius, length=length)


def _keepouts(table: dict[str, Any], taken: list[str], where: str) -> tuple[KeepOut, ...]:
    out = []
    for kind in ("box", "cylinder"):
        val = table.get(kind, [])
        for k, tab in enumerate([val] if isinstance(val, dict) else val if isinstance(val, list) else [None]):
            out.append(_keepout(tab, kind, k, where))
    names = taken + [v.name for v in out]
    dup = next((n for n in names if names.count(n) > 1), None)
    if dup is not None:
        raise RobotFileError(f"{where}: two planes or keep-out volumes are named {dup!r}.")
    return tuple(out)


def _robot_file(where: str, robot_file: str | Path | None) -> Path | None:
    if robot_file is not None:
        return Path(robot_file)
    for token in re.findall(r"[^\s'\"]+\.toml", where):  # the loader names the file in `where`
        if Path(token).is_file():
            return Path(token)
    return None


def _self_collision(tab: dict[str, Any], model: Any, where: str,
                    robot_file: Path | None) -> SelfCollision:
    skip = tab.get("skip_adjacent", 1)
    if isinstance(skip, bool) or not isinstance(skip, int) or skip < 0:
        raise RobotFileError(f"{where}: 'skip_adjacent' must be an integer >= 0; got {skip!r}.")
    use = tab.get("use_collision_geometry", False)
    if not isinstance(use, bool):
        raise RobotFileError(f"{where}: 'use_collision_geometry' must be true or false; got {use!r}.")
    if not use:
        for key in ("srdf", "urdf", "package_dirs"):
            if key in tab:
                raise RobotFileError(f"{where}: '{key}' needs use_collision_geometry = true.")
        return SelfCollision(skip_adjacent=skip)
    from .collision import collision_from_table

    return SelfCollision(skip_adjacent=skip,
                         meshes=collision_from_table(tab, model, where, robot_file, skip))


def parse_constraints(table: dict[str, Any], model: Any, where: str, *,
                      robot_file: str | Path | None = None) -> Cell:
    """Parse a ``[constraints]`` table for ``model`` into a :class:`Cell`.

    Parameters
    ----------
    table : dict
        The parsed TOML table.
    model : KinematicModel
        The robot the cell is for (its joints, limits and arm points).
    where : str
        Where the table comes from, for messages (``"robot file 'x.toml' [constraints]"``).
    robot_file : path, optional
        The robot file, against which ``srdf``/``urdf`` paths are resolved (and whose
        ``[robot] urdf`` is the default collision URDF). Found in ``where`` if not given.

    Raises
    ------
    RobotFileError
        One line naming the bad key: unknown keys (the allowed ones listed), a zero normal,
        ``min_m`` above ``max_m``, a margin wider than a joint's range, ``range_m`` reversed.
    """
    if not isinstance(table, dict):
        raise RobotFileError(f"{where}: 'constraints' must be a table ([constraints]).")
    _keys(table, "constraints", where)
    try:
        skel = skeleton_of(model)
    except InvalidInputError as e:  # a model without arm points: say where the cell came from
        raise RobotFileError(f"{where}: {e}") from None
    seg = skel.segment_names()
    radius = _radii(table.get("link_radius_m", 0.0), seg, where)
    planes_val = table.get("plane", [])
    if isinstance(planes_val, dict):
        planes_val = [planes_val]
    if not isinstance(planes_val, list):
        raise RobotFileError(f"{where}: 'plane' must be tables [[constraints.plane]].")
    planes = tuple(_plane(p, k, where) for k, p in enumerate(planes_val))
    names = [p.name for p in planes]
    if len(set(names)) != len(names):
        raise RobotFileError(f"{where}: two planes are named {next(n for n in names if names.count(n) > 1)!r}.")
    keepouts = _keepouts(table, names, where)
    box = _sub(table, "marker_box", where)
    trk_val = table.get("tracker")
    trks = [_tracker_table(t, where) for t in trk_val] if isinstance(trk_val, list) else \
        [] if trk_val is None else [_sub(table, "tracker", where)]
    trackers = [_tracker(t, model, where) for t in trks]
    sc = _sub(table, "self_collision", where)
    cell = Cell(skeleton=skel, link_radius=radius, joint_margin=_margin(table, model, where),
                planes=planes, keepouts=keepouts, marker_box=None if box is None else _marker_box(box, where),
                tracker=trackers[0] if trackers else None, stations=tuple(trackers[1:]),
                self_collision=None if sc is None else _self_collision(
                    sc, model, where, _robot_file(where, robot_file)))
    if cell.self_collision is not None and cell.self_collision.meshes is not None:
        try:  # the shapes' frame and kinds, checked once here rather than at the first pose
            cell.violations(model, np.asarray(model.lower, dtype=float)[None, :])
        except InvalidInputError as e:
            raise RobotFileError(f"{where}: {e}") from None
    return cell


def _tracker_table(val: Any, where: str) -> dict[str, Any]:
    """One table of ``[[constraints.tracker]]`` (several tracker stations)."""
    if not isinstance(val, dict):
        raise RobotFileError(f"{where}: each [[constraints.tracker]] must be a table.")
    _keys(val, "tracker", where)
    return val
