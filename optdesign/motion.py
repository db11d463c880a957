"""How fast the robot moves between poses: axis speeds, accelerations, measuring time, home pose.

A robot file may carry a ``[motion]`` table (degrees at the edge, SI inside)::

    [motion]
    max_velocity_deg_s = [180, 180, 180, 180, 180, 180]   # one per joint (mm/s for prismatic ones)
    max_acceleration_deg_s2 = [300, 300, 300, 600, 600, 600]   # optional (mm/s^2 for prismatic)
    measure_time_s = 2.0          # settle + measure at each pose (default 0)
    home_deg = [0, -90, 0, -90, 0, 0]   # optional start and end of the run (mm for prismatic)

For a URDF robot the URDF's ``<limit velocity>`` is the default of
``max_velocity_deg_s``. A move is a synchronous joint-space move: every joint
starts and stops together, along the straight line in joint space, and the
move takes the least time in which no joint exceeds its speed (and its
acceleration, when given: a trapezoidal / triangular profile shared by all joints).

Joints are not wrapped: every joint of a model has finite limits, and a move
between two poses inside them runs the joint through the values between,
which is what the controller of a limited joint does.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._validation import readonly
from .errors import InvalidInputError, RobotFileError

__all__ = ["Motion", "parse_motion", "motion_of", "move_time", "time_matrix", "profile_fraction"]

_KEYS = {"max_velocity_deg_s", "max_acceleration_deg_s2", "measure_time_s", "home_deg"}


@dataclass(frozen=True, eq=False)
class Motion:
    """Axis speeds and the home pose of a robot (SI: rad, rad/s, rad/s^2; m for prismatic joints).

    Parameters
    ----------
    max_velocity : array (n,)
        Top speed of each joint, > 0.
    max_acceleration : array (n,) or None
        Acceleration of each joint, > 0; None: the speed is reached at once.
    measure_time_s : float
        Time spent at each pose (settling, measuring), >= 0.
    home : array (n,) or None
        Where the run starts and ends; None: an open run.
    """

    max_velocity: NDArray[np.float64]
    max_acceleration: NDArray[np.float64] | None = None
    measure_time_s: float = 0.0
    home: NDArray[np.float64] | None = field(default=None)

    def __post_init__(self) -> None:
        v = _positive_vector(self.max_velocity, "max_velocity")
        object.__setattr__(self, "max_velocity", readonly(v))
        if self.max_acceleration is not None:
            a = _positive_vector(self.max_acceleration, "max_acceleration")
            if a.size != v.size:
                raise InvalidInputError(f"Motion: {v.size} speeds but {a.size} accelerations.")
            object.__setattr__(self, "max_acceleration", readonly(a))
        t = float(self.measure_time_s)
        if not np.isfinite(t) or t < 0:
            raise InvalidInputError(f"Motion: measure_time_s must be a finite number >= 0; got {self.measure_time_s!r}.")
        object.__setattr__(self, "measure_time_s", t)
        if self.home is not None:
            h = np.asarray(self.home, dtype=float).reshape(-1)
            if h.size != v.size or not np.all(np.isfinite(h)):
                raise InvalidInputError(f"Motion: the home pose must be {v.size} finite numbers; got {self.home!r}.")
            object.__setattr__(self, "home", readonly(h))

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return int(self.max_velocity.size)

    def replace(self, **changes: Any) -> "Motion":
        """A copy with some fields changed."""
        kw = dict(max_velocity=self.max_velocity, max_acceleration=self.max_acceleration,
                  measure_time_s=self.measure_time_s, home=self.home)
        kw.update(changes)
        return Motion(**kw)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, SI (rad/s, rad/s^2, s, rad)."""
        return {"max_velocity": self.max_velocity.tolist(),
                "max_acceleration": None if self.max_acceleration is None else self.max_acceleration.tolist(),
                "measure_time_s": self.measure_time_s,
                "home": None if self.home is None else self.home.tolist()}


def _positive_vector(x: Any, name: str) -> NDArray[np.float64]:
    try:
        v = np.asarray(x, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError(f"Motion: {name} must be numbers, one per joint; got {x!r}.") from None
    if v.size == 0 or not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise InvalidInputError(f"Motion: {name} must be finite numbers > 0, one per joint; got {x!r}.")
    from .limits import check_range

    return check_range(v, name, "Motion", low="MIN_AXIS_SPEED")  # 1/v must be a finite time


# -- the robot-file table -------------------------------------------------------------------------
def _edge_factor(model: Any) -> NDArray[np.float64]:
    """SI units per file unit: radians per degree for revolute joints, metres per mm for prismatic."""
    return np.array([np.pi / 180.0 if t == "revolute" else 1e-3 for t in model.joint_types])


def parse_motion(table: dict[str, Any], model: Any, where: str) -> Motion:
    """The ``[motion]`` table of a robot file as a :class:`Motion` (contract 2 of the loader).

    Parameters
    ----------
    table : dict
        The parsed table: ``max_velocity_deg_s`` (one per joint; default: the URDF's
        ``<limit velocity>`` when the model carries it), ``max_acceleration_deg_s2``,
        ``measure_time_s``, ``home_deg``.
    model : KinematicModel
        The robot the table belongs to (joint count, types, limits, cell).
    where : str
        Names the table in messages.

    Raises
    ------
    RobotFileError
        Unknown keys, missing or non-positive speeds, a wrong count, a home pose outside
        the joint limits or the cell.
    """
    if not isinstance(table, dict):
        raise RobotFileError(f"{where}: 'motion' must be a table.")
    unknown = sorted(set(table) - _KEYS)
    if unknown:
        raise RobotFileError(f"{where}: unknown key(s) {', '.join(unknown)} in [motion]; "
                             f"allowed: {', '.join(sorted(_KEYS))}.")
    n = model.n_joints
    conv = _edge_factor(model)
    if "max_velocity_deg_s" in table:
        vel = _file_list(table["max_velocity_deg_s"], "max_velocity_deg_s", where, n, positive=True) * conv
    elif model.motion is not None:
        vel = np.asarray(model.motion.max_velocity)
    elif getattr(model, "joint_velocity_limits", None) is not None:
        vel = np.asarray(model.joint_velocity_limits)  # the URDF's <limit velocity>
    else:
        raise RobotFileError(f"{where}: missing max_velocity_deg_s (one top speed per joint, deg/s).")
    acc = None
    if "max_acceleration_deg_s2" in table:
        acc = _file_list(table["max_acceleration_deg_s2"], "max_acceleration_deg_s2", where, n, positive=True) * conv
    from . import limits

    for key, v in (("max_velocity_deg_s", vel), ("max_acceleration_deg_s2", acc)):
        slow = np.flatnonzero(v < limits.MIN_AXIS_SPEED) if key in table else []
        if len(slow):  # compared in SI, where the move times are computed: 1/v must be finite
            j = int(slow[0])
            raise RobotFileError(f"{where}: {key} of joint {j + 1} is {table[key][j]!r}, below the limit of "
                                 f"{limits.MIN_AXIS_SPEED:g} rad/s or m/s (per s for accelerations; "
                                 "optdesign.limits.MIN_AXIS_SPEED).")
    t = table.get("measure_time_s", 0.0)
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not np.isfinite(t) or t < 0:
        raise RobotFileError(f"{where}: 'measure_time_s' must be a number >= 0; got {t!r}.")
    home = None
    if "home_deg" in table:
        home = _file_list(table["home_deg"], "home_deg", where, n) * conv
        check_home(model, home, where, RobotFileError)
    return Motion(max_velocity=vel, max_acceleration=acc, measure_time_s=float(t), home=home)


def _file_list(val: Any, key: str, where: str, n: int, positive: bool = False) -> NDArray[np.float64]:
    """One finite number per joint (each > 0 when ``positive``), or a one-line RobotFileError."""
    if (not isinstance(val, list) or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in val)
            or not np.all(np.isfinite(np.array(val, dtype=float)))):
        raise RobotFileError(f"{where}: '{key}' must be a list of finite numbers; got {val!r}.")
    arr = np.array(val, dtype=float)
    if arr.size != n:
        raise RobotFileError(f"{where}: '{key}' must have {n} entries (one per joint); got {arr.size}.")
    if positive and np.any(arr <= 0):
        raise RobotFileError(f"{where}: {key} must all be > 0; got {arr.tolist()}.")
    return arr


def check_home(model: Any, home: NDArray[np.float64], where: str,
               exc: type[InvalidInputError] = InvalidInputError, safe: Any = None) -> None:
    """Raise ``exc`` (one line) when the home pose is outside the joint limits, or unsafe.

    ``safe(model, q) -> bool (m,)``, when given, is the cell's collision check (the home
    pose is not measured: it must be collision-free, not visible to the tracker).
    """
    from .models.base import LIMIT_TOL

    out = np.flatnonzero((home < model.lower - LIMIT_TOL) | (home > model.upper + LIMIT_TOL))
    if out.size:
        j = out[0]
        rev = model.joint_types[j] == "revolute"
        f, unit = (np.degrees, "deg") if rev else ((lambda x: x * 1e3), "mm")
        raise exc(f"{where}: the home pose is outside the joint limits: joint {model.joint_names[j]} = "
                  f"{f(home[j]):.6g} {unit}, limits [{f(model.lower[j]):.6g}, {f(model.upper[j]):.6g}] {unit}.")
    if safe is not None and not bool(np.asarray(safe(model, home[None, :])).reshape(-1)[0]):
        raise exc(f"{where}: the home pose violates the measuring cell's constraints (a collision).")


def motion_of(model: Any, motion: Motion | None = None, where: str = "order_plan") -> Motion:
    """``motion`` if given, else the model's; one-line InvalidInputError when there is none."""
    m = motion if motion is not None else model.motion
    if m is None and getattr(model, "joint_velocity_limits", None) is not None:
        m = Motion(max_velocity=model.joint_velocity_limits)  # a URDF robot without [motion]
    if m is None:
        raise InvalidInputError(f"{where}: robot {model.name!r} has no axis speeds; add a [motion] table "
                                "with max_velocity_deg_s to its robot file (or pass motion=Motion(...)).")
    if not isinstance(m, Motion):
        raise InvalidInputError(f"{where}: motion must be an optdesign.motion.Motion; got {type(m).__name__}.")
    if m.n_joints != model.n_joints:
        raise InvalidInputError(f"{where}: the motion has {m.n_joints} joint speeds for the "
                                f"{model.n_joints} joints of {model.name!r}.")
    return m


# -- move times -----------------------------------------------------------------------------------
def _sync_times(d: NDArray[np.float64], motion: Motion) -> NDArray[np.float64]:
    """Least time (s) of the synchronous straight-line move over joint distances ``d`` (..., n) >= 0.

    Along ``q(s) = qa + s (qb - qa)`` joint j needs ``|s'| d_j <= v_j`` and ``|s''| d_j <= a_j``,
    so the path parameter s (0 -> 1) runs at most ``1 / n1`` fast and accelerates at most
    ``1 / n2``, with ``n1 = max_j d_j / v_j`` and ``n2 = max_j d_j / a_j``: a trapezoid in s
    of time ``n1 + n2 / n1`` when ``n1^2 >= n2`` (the top speed is reached), else a triangle
    of time ``2 sqrt(n2)``. When one axis sets both maxima this is that axis's own
    minimum time; otherwise it is longer than every single axis's time.
    """
    v = motion.max_velocity
    n1 = (d / v).max(axis=-1)
    if motion.max_acceleration is None:
        return n1
    n2 = (d / motion.max_acceleration).max(axis=-1)
    root = np.sqrt(n2)
    coast = n1 + n2 / np.where(n1 > 0, n1, 1.0)
    return np.where(n1 >= root, coast, 2.0 * root)


def move_time(qa: Any, qb: Any, motion: Motion) -> float:
    """Duration (s) of the synchronous joint-space move from ``qa`` to ``qb``.

    Every joint starts and stops together on the straight line in joint space, no joint
    above its speed or acceleration: the least time of that move (see :func:`time_matrix`).
    """
    d = np.abs(np.asarray(qb, dtype=float) - np.asarray(qa, dtype=float))
    return float(_sync_times(d, motion)) if d.size else 0.0


def time_matrix(qa: Any, motion: Motion, qb: Any = None) -> NDArray[np.float64]:
    """Move times (s) between every pose of ``qa`` (k, n) and every pose of ``qb`` (l, n; default ``qa``).

    Returns a (k, l) array, vectorised over all pairs. Without accelerations a move takes
    ``max_j |dq_j| / v_j`` (the slowest axis at full speed); with them, the least time of
    the synchronous straight-line move, which is at least the slowest axis's own
    trapezoidal time ``d/v + v/a`` (or ``2 sqrt(d/a)``). The times obey the triangle
    inequality, so a move through a via pose never takes less than the straight one.
    """
    A = np.atleast_2d(np.asarray(qa, dtype=float))
    B = A if qb is None else np.atleast_2d(np.asarray(qb, dtype=float))
    d = np.abs(A[:, None, :] - B[None, :, :])
    return _sync_times(d, motion)


def profile_fraction(t: NDArray[np.float64], qa: Any, qb: Any, motion: Motion) -> NDArray[np.float64]:
    """Fraction s(t) in [0, 1] of the way from ``qa`` to ``qb`` at times ``t`` of the move (for traces).

    Every joint is at ``qa + s (qb - qa)``; s follows the least-time profile of
    :func:`move_time` (constant speed, or a trapezoid / triangle), within every joint's
    speed and acceleration.
    """
    qa, qb = np.asarray(qa, dtype=float), np.asarray(qb, dtype=float)
    T = move_time(qa, qb, motion)
    t = np.clip(np.asarray(t, dtype=float), 0.0, T)
    if T <= 0:
        return np.ones_like(t)
    if motion.max_acceleration is None:
        return t / T
    d = np.abs(qb - qa)
    v = 1.0 / float(np.max(d / motion.max_velocity))   # top speed of s
    a = 1.0 / float(np.max(d / motion.max_acceleration))  # top acceleration of s
    if v * v / a <= 1.0:
        ta = v / a
        pos = np.where(t < ta, 0.5 * a * t ** 2,
                       np.where(t <= T - ta, 0.5 * a * ta ** 2 + v * (t - ta), 1.0 - 0.5 * a * (T - t) ** 2))
    else:
        pos = np.where(t < T / 2, 0.5 * a * t ** 2, 1.0 - 0.5 * a * (T - t) ** 2)
    return np.clip(pos, 0.0, 1.0)
