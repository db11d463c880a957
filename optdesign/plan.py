"""The Plan value: a set of measurement poses (validation, sizes, copies, checks, a table).

No file I/O here: the file formats are :mod:`optdesign.formats.plan_formats`, which
``Plan.to_csv`` / ``from_csv`` and the like call; :func:`optdesign.io.load_plan` and
:func:`optdesign.io.save_plan` are the checked entry points.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import limits
from ._validation import readonly
from .errors import PlanError
from .models.base import LIMIT_TOL

#: The precision of plan files written by the command line (:meth:`Plan.rounded`): radians
#: (and metres) to 1e-6, degrees to 0.001.
FILE_PRECISION_RAD = 1e-6
FILE_PRECISION_DEG = 1e-3

__all__ = ["Plan"]


@dataclass(frozen=True, eq=False)
class Plan:
    """An immutable set of m measurement poses of an n-joint robot.

    Parameters
    ----------
    q : array (m, n)
        Joint positions, radians (metres for prismatic joints).
    joint_names : tuple of str
        One name per column.
    robot : str
        Name of the robot the plan is for ("" if unknown).
    source : str
        Where the plan came from (a method name, a file, ...).
    stations : sequence of int, optional
        The tracker station measuring each pose (0-based, one per pose), for a robot with
        several stations (``[[constraints.tracker]]``); None: each pose from its nearest
        station. Plan files write it as a ``station`` column counted from 1.
    """

    q: NDArray[np.float64]
    joint_names: tuple[str, ...] = field(default=())
    robot: str = ""
    source: str = ""
    stations: Any = None

    def __post_init__(self) -> None:
        if np.iscomplexobj(self.q):  # a float cast would keep the real part with only a warning
            raise PlanError("A plan must hold real numbers; got complex values.")
        try:
            q = np.array(self.q, dtype=float)
        except (TypeError, ValueError):
            raise PlanError("A plan must be an array of numbers.") from None
        if q.ndim != 2 or q.shape[0] == 0 or q.shape[1] == 0:
            raise PlanError(f"A plan must be a non-empty 2-D array (poses x joints); got shape {q.shape}.")
        limits.check_limit(int(q.shape[0]), "MAX_PLAN_ROWS", "the number of poses", "Plan", PlanError)
        if not np.all(np.isfinite(q)):
            k, j = np.argwhere(~np.isfinite(q))[0]
            raise PlanError(f"A plan must hold finite numbers; pose {k + 1}, column {j + 1} is {q[k, j]}.")
        for key in ("robot", "source"):  # printed and compared as names: -1 or nan is no name
            if not isinstance(getattr(self, key), str):
                raise PlanError(f"A plan's {key} must be a string; got {getattr(self, key)!r}.")
        if isinstance(self.joint_names, str):
            raise PlanError(f"A plan's joint names must be a list of strings; got {self.joint_names!r}.")
        try:
            names = tuple(self.joint_names) or tuple(f"q{i + 1}" for i in range(q.shape[1]))
        except TypeError:
            raise PlanError(f"A plan's joint names must be a list of strings; got {self.joint_names!r}.") from None
        if not all(isinstance(n, str) and n for n in names):
            raise PlanError(f"A plan's joint names must be non-empty strings; got {list(names)}.")
        if len(names) != q.shape[1]:
            raise PlanError(f"A plan with {q.shape[1]} columns needs {q.shape[1]} joint names; got {len(names)}.")
        if len(set(names)) != len(names):  # a column could not be told from its twin
            dup = sorted({n for n in names if names.count(n) > 1})
            raise PlanError(f"A plan's joint names must be distinct; {', '.join(dup)} appears twice or more.")
        object.__setattr__(self, "q", readonly(q))
        object.__setattr__(self, "joint_names", names)
        if self.stations is not None:
            object.__setattr__(self, "stations", _stations(self.stations, q.shape[0]))

    @property
    def n_poses(self) -> int:
        """Number of poses m."""
        return int(self.q.shape[0])

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return int(self.q.shape[1])

    def replace(self, **changes: Any) -> "Plan":
        """A copy with some fields changed (new poses of another count drop the stations
        unless they are given too)."""
        kw = dict(q=self.q, joint_names=self.joint_names, robot=self.robot, source=self.source,
                  stations=self.stations)
        if "q" in changes and "stations" not in changes and self.stations is not None and \
                np.shape(changes["q"])[:1] != (self.n_poses,):
            kw["stations"] = None
        kw.update(changes)
        return Plan(**kw)

    def rounded(self, model: Any, degrees: bool = False) -> "Plan":
        """The plan at the precision plan files are written with: 1e-6 rad, or 0.001 deg when
        ``degrees`` (metres stay at 1e-6 m), so that a file reads as numbers, not as 17 digits.

        The rounding never changes a verdict: a value rounded across a joint limit is rounded
        towards the inside instead, and a pose that the model's cell accepts exactly but not
        rounded is kept at full precision. The figures of the plan move by far less than
        what a report prints (the information matrix changes by about the rounding step).
        """
        q = np.asarray(self.q, dtype=float)
        rev = np.array([t == "revolute" for t in getattr(model, "joint_types", ("revolute",) * q.shape[1])])
        step = np.where(rev & degrees, np.radians(FILE_PRECISION_DEG), FILE_PRECISION_RAD)
        r = np.round(q / step) * step
        lo, hi = np.asarray(model.lower, dtype=float), np.asarray(model.upper, dtype=float)
        r = np.where((r < lo) & (q >= lo), np.ceil(q / step) * step, r)   # inward, never across
        r = np.where((r > hi) & (q <= hi), np.floor(q / step) * step, r)
        cell = model.cell
        if cell is not None:
            lost = np.asarray(cell.feasible(model, q), bool) & ~np.asarray(cell.feasible(model, r), bool)
            r[lost] = q[lost]
        if degrees:  # the degree writer rounds to DEGREE_DECIMALS: give it the exact decimals
            r = np.where(rev, np.radians(np.round(np.degrees(r), 3)), r)
            r = np.where(rev & ((r < lo - LIMIT_TOL) | (r > hi + LIMIT_TOL)), q, r)
        return self.replace(q=r)

    def check_for(self, model: Any, where: str = "evaluate", tol: float = LIMIT_TOL) -> NDArray[np.float64]:
        """The poses, checked against ``model``: columns, finite values, joint limits, joint names.

        Parameters
        ----------
        model : KinematicModel
        where : str
            The function or command named in the messages.
        tol : float
            Tolerance on the joint limits (``np.inf`` to skip them).

        Returns
        -------
        ndarray (m, n)
            The poses, radians (metres for prismatic joints).

        Raises
        ------
        PlanError
            Wrong shape, non-finite values, a pose outside the limits, or joint names that
            are neither the robot's nor the default ``q1..qn``.
        """
        # The names first: a plan of another robot is reported as such, not as a pose outside
        # this robot's limits (its columns are checked by check_plan either way).
        default = tuple(f"q{i + 1}" for i in range(model.n_joints))
        if len(self.joint_names) == model.n_joints and \
                self.joint_names not in (tuple(model.joint_names), default):
            other = f" (a plan of robot {self.robot!r})" if self.robot and \
                self.robot != getattr(model, "name", None) else ""
            raise PlanError(f"The plan's joint names {list(self.joint_names)}{other} do not match "
                            f"the robot's {list(model.joint_names)}.")
        return model.check_plan(self.q, where, tol=tol)

    def format_table(self, joint_types: tuple[str, ...] | None = None) -> str:
        """The poses as a readable table: degrees for revolute joints, mm for prismatic ones."""
        types = joint_types or ("revolute",) * self.n_joints
        heads = [f"{n} [{'deg' if t == 'revolute' else 'mm'}]" for n, t in zip(self.joint_names, types)]
        conv = np.array([np.degrees(1.0) if t == "revolute" else 1e3 for t in types])
        vals = self.q * conv[None, :]
        w = max(9, *(len(h) for h in heads))
        st = self.stations
        lines = ["  pose " + " ".join(f"{h:>{w}}" for h in heads) + ("  station" if st is not None else "")]
        for k, row in enumerate(vals, start=1):
            lines.append(f"  {k:>4} " + " ".join(f"{v:>{w}.3f}" for v in row)
                         + (f"  {st[k - 1] + 1:>7}" if st is not None else ""))
        return "\n".join(lines)

    # -- files: one-line delegations to optdesign.formats.plan_formats ----------------------------
    # The formats live in the I/O layer; it does not import this module (its readers are given
    # the class to build), so these delegations make no import cycle.
    def to_csv(self, path: str | Path | None = None, degrees: bool = False) -> str:
        """The plan as CSV (radians, or degrees in ``_deg`` columns); written to ``path`` if given."""
        from .formats.plan_formats import write_csv

        return _written(write_csv(self, degrees), path)

    def to_json(self, path: str | Path | None = None) -> str:
        """The plan as JSON (radians); written to ``path`` (with a final newline) if given."""
        from .formats.plan_formats import write_json

        text = write_json(self)
        _written(text, path)
        return text.removesuffix("\n")

    def to_yaml(self, path: str | Path | None = None) -> str:
        """The plan as FIGAROH calibration configurations (YAML, radians); written to ``path`` if given."""
        from .formats.plan_formats import write_yaml

        return _written(write_yaml(self), path)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict: ``robot``, ``source``, ``joint_names``, ``q`` (radians), and
        ``station`` (counted from 1) when the plan names its tracker stations."""
        d = {"robot": self.robot, "source": self.source,
             "joint_names": list(self.joint_names), "q": self.q.tolist()}
        if self.stations is not None:
            d["station"] = [int(s) + 1 for s in self.stations]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "plan") -> "Plan":
        """Build a plan from a dict with ``q`` (radians) or ``q_deg``."""
        from .formats.plan_formats import plan_from_dict

        return plan_from_dict(d, where, cls)

    @classmethod
    def from_csv(cls, path: str | Path, text: str | None = None) -> "Plan":
        """Read a plan written by :meth:`to_csv` (or any CSV with a joint-name header)."""
        from .formats.plan_formats import read_plan

        return read_plan(path, cls, "csv", text)

    @classmethod
    def from_json(cls, path: str | Path) -> "Plan":
        """Read a plan written by :meth:`to_json` (also accepts ``optdesign solve --json`` output)."""
        from .formats.plan_formats import read_plan

        return read_plan(path, cls, "json")

    @classmethod
    def from_yaml(cls, path: str | Path) -> "Plan":
        """Read FIGAROH calibration configurations (YAML)."""
        from .formats.plan_formats import read_plan

        return read_plan(path, cls, "yaml")


def _stations(val: Any, m: int) -> tuple[int, ...]:
    """A plan's stations as m non-negative ints (0-based), or one line naming what is wrong."""
    try:
        raw = np.asarray(val)
        arr = np.array(raw, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise PlanError("A plan's stations must be whole numbers, one per pose.") from None
    if arr.size != m:
        raise PlanError(f"A plan of {m} poses needs {m} stations; got {arr.size}.")
    bad = ~np.isfinite(arr) | (arr < 0) | (arr != np.round(arr))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise PlanError(f"A plan's stations must be whole numbers >= 0 (0-based); pose {k + 1} has {arr[k]!r}.")
    return tuple(int(v) for v in arr)


def _written(text: str, path: str | Path | None) -> str:
    """``text``, after writing it to ``path`` atomically when a path is given."""
    if path is not None:
        from .formats.files import atomic_write

        atomic_write(path, text)
    return text
