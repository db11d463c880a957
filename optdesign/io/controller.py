"""The robot controller's joint convention, and plans written in it for the robot program.

A controller may count a joint the other way round, or from another zero, than the
kinematic model (DH or URDF) the plan is designed with. A robot file's optional table

```toml
[controller]
joint_sign = [1, -1, -1, 1, -1, 1]        # +1 or -1 per joint
controller_offset_deg = [0, 90, 0, 0, 0, 0]  # per revolute joint (controller_offset_m: prismatic)
```

states it: ``q_controller = joint_sign * q + controller_offset``. :func:`controller_csv`
writes a plan in that convention (degrees and metres), its header naming it, with columns
``<joint>_controller_deg`` (or ``_controller_m``) that optdesign never reads back as its
own joints.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import readonly
from ..formats.robot_toml import check_keys
from ..errors import InvalidInputError, RobotFileError

__all__ = ["Controller", "parse_controller", "controller_csv", "save_controller_plan"]

_KEYS = {"joint_sign", "controller_offset_deg", "controller_offset_m"}


@dataclass(frozen=True, eq=False)
class Controller:
    """``sign`` (n,) of +-1 and ``offset`` (n,) in rad or m: ``q_controller = sign * q + offset``."""

    sign: NDArray[np.float64]
    offset: NDArray[np.float64]
    joint_types: tuple[str, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "sign", readonly(np.asarray(self.sign, dtype=float)))
        object.__setattr__(self, "offset", readonly(np.asarray(self.offset, dtype=float)))

    def to_controller(self, q: Any) -> NDArray[np.float64]:
        """Poses (m, n) in the model's convention -> the controller's (SI)."""
        return np.atleast_2d(np.asarray(q, dtype=float)) * self.sign + self.offset

    def from_controller(self, q: Any) -> NDArray[np.float64]:
        """Poses (m, n) in the controller's convention (SI) -> the model's."""
        return (np.atleast_2d(np.asarray(q, dtype=float)) - self.offset) * self.sign


def _list(tab: dict[str, Any], key: str, n: int, where: str) -> NDArray[np.float64] | None:
    val = tab.get(key)
    if val is None:
        return None
    if not isinstance(val, list) or len(val) != n or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in val):
        raise RobotFileError(f"{where}: '{key}' must be a list of {n} numbers (one per joint); got {val!r}.")
    return np.asarray(val, dtype=float)


def parse_controller(table: dict[str, Any], model: Any, where: str) -> Controller:
    """The ``[controller]`` table of a robot file (one-line RobotFileError on a bad key or value)."""
    if not isinstance(table, dict):
        raise RobotFileError(f"{where}: 'controller' must be a table ([controller]).")
    check_keys(table, _KEYS, where, "controller")
    n, types = model.n_joints, tuple(model.joint_types)
    sign = _list(table, "joint_sign", n, where)
    if sign is None:
        sign = np.ones(n)
    if not np.all(np.abs(sign) == 1):
        raise RobotFileError(f"{where}: 'joint_sign' entries must be 1 or -1; got {table['joint_sign']!r}.")
    rev = np.array([t == "revolute" for t in types])
    offset = np.zeros(n)
    for key, mask, scale in (("controller_offset_deg", rev, math.pi / 180), ("controller_offset_m", ~rev, 1.0)):
        val = _list(table, key, n, where)
        if val is not None:
            if np.any(val[~mask] != 0):
                kind = "prismatic" if key.endswith("_deg") else "revolute"
                raise RobotFileError(f"{where}: '{key}' must be 0 for the {kind} joints.")
            offset[mask] = val[mask] * scale
    return Controller(sign=sign, offset=offset, joint_types=types)


def controller_csv(plan: Any, controller: Controller) -> str:
    """The plan's poses in the controller's convention as CSV text (degrees, metres), header named."""
    if controller.sign.size != len(plan.joint_names):
        raise InvalidInputError(f"The controller convention has {controller.sign.size} joints; "
                                f"the plan has {len(plan.joint_names)}.")
    q = controller.to_controller(plan.q)
    rev = np.array([t == "revolute" for t in controller.joint_types])
    vals = np.where(rev, np.round(np.degrees(q), 9), q) + 0.0
    buf = io.StringIO()
    buf.write("# convention: controller (q_controller = joint_sign * q + controller_offset), not the model's\n")
    buf.write(f"# joint_sign: {controller.sign.astype(int).tolist()}\n")
    buf.write("# controller_offset: " + ", ".join(
        f"{math.degrees(o):.9g} deg" if r else f"{o:.9g} m" for o, r in zip(controller.offset, rev)) + "\n")
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([f"{n}_controller_{'deg' if r else 'm'}" for n, r in zip(plan.joint_names, rev)])
    for row in vals:
        w.writerow([repr(float(v)) for v in row])
    return buf.getvalue()


def save_controller_plan(plan: Any, model: Any, path: str | Path) -> Path:
    """Write ``plan`` for the robot program in the controller's convention of ``model`` (atomically)."""
    from ..formats.files import atomic_write

    controller = getattr(model, "controller", None)
    if controller is None:
        raise InvalidInputError(f"Robot {model.name!r} states no controller convention ([controller] table).")
    return atomic_write(path, controller_csv(plan, controller))
