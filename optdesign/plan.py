"""The Plan value: a set of measurement poses, and its CSV / JSON I/O (YAML in :mod:`optdesign.export`).

CSV layout: optional ``# key: value`` metadata lines (``robot``, ``source``),
then a header of joint names, then one row per pose, radians. A header whose
names all end in ``_deg`` means degrees (written by ``to_csv(degrees=True)``).
"""

from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._validation import readonly
from .errors import PlanError
from .models.base import LIMIT_TOL

__all__ = ["Plan", "load_plan", "read_plan_text"]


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
    """

    q: NDArray[np.float64]
    joint_names: tuple[str, ...] = field(default=())
    robot: str = ""
    source: str = ""

    def __post_init__(self) -> None:
        try:
            q = np.array(self.q, dtype=float)
        except (TypeError, ValueError):
            raise PlanError("A plan must be an array of numbers.") from None
        if q.ndim != 2 or q.shape[0] == 0 or q.shape[1] == 0:
            raise PlanError(f"A plan must be a non-empty 2-D array (poses x joints); got shape {q.shape}.")
        if not np.all(np.isfinite(q)):
            k, j = np.argwhere(~np.isfinite(q))[0]
            raise PlanError(f"A plan must hold finite numbers; pose {k + 1}, column {j + 1} is {q[k, j]}.")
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

    @property
    def n_poses(self) -> int:
        """Number of poses m."""
        return int(self.q.shape[0])

    @property
    def n_joints(self) -> int:
        """Number of joints n."""
        return int(self.q.shape[1])

    def replace(self, **changes: Any) -> "Plan":
        """A copy with some fields changed."""
        kw = dict(q=self.q, joint_names=self.joint_names, robot=self.robot, source=self.source)
        kw.update(changes)
        return Plan(**kw)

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
        q = model.check_plan(self.q, where, tol=tol)
        default = tuple(f"q{i + 1}" for i in range(model.n_joints))
        if self.joint_names not in (tuple(model.joint_names), default):
            raise PlanError(f"The plan's joint names {list(self.joint_names)} do not match the robot's "
                            f"{list(model.joint_names)}.")
        return q

    def format_table(self, joint_types: tuple[str, ...] | None = None) -> str:
        """The poses as a readable table: degrees for revolute joints, mm for prismatic ones."""
        types = joint_types or ("revolute",) * self.n_joints
        heads = [f"{n} [{'deg' if t == 'revolute' else 'mm'}]" for n, t in zip(self.joint_names, types)]
        conv = np.array([np.degrees(1.0) if t == "revolute" else 1e3 for t in types])
        vals = self.q * conv[None, :]
        w = max(9, *(len(h) for h in heads))
        lines = ["  pose " + " ".join(f"{h:>{w}}" for h in heads)]
        for k, row in enumerate(vals, start=1):
            lines.append(f"  {k:>4} " + " ".join(f"{v:>{w}.3f}" for v in row))
        return "\n".join(lines)

    # -- CSV ---------------------------------------------------------------------------
    def to_csv(self, path: str | Path | None = None, degrees: bool = False) -> str:
        """Write the plan as CSV (radians, or degrees with ``_deg`` column names); return the text."""
        buf = io.StringIO()
        if self.robot:
            buf.write(f"# robot: {self.robot}\n")
        if self.source:
            buf.write(f"# source: {self.source}\n")
        w = csv.writer(buf, lineterminator="\n")
        w.writerow([f"{n}_deg" for n in self.joint_names] if degrees else self.joint_names)
        vals = np.degrees(self.q) if degrees else self.q
        for row in vals:
            w.writerow([repr(float(v)) for v in row])
        text = buf.getvalue()
        if path is not None:
            Path(path).write_text(text)
        return text

    @classmethod
    def from_csv(cls, path: str | Path, text: str | None = None) -> "Plan":
        """Read a plan written by :meth:`to_csv` (or any CSV with a joint-name header)."""
        where = str(path)
        if text is None:
            text = read_plan_text(path)
        text = text.removeprefix("\ufeff")  # the byte-order mark spreadsheet programs put first
        meta: dict[str, str] = {}
        lines = []
        for line in text.splitlines():
            s = line.strip()
            if not s:
                continue
            if s.startswith("#"):
                key, _, val = s[1:].partition(":")
                meta[key.strip()] = val.strip()
            else:
                lines.append(s)
        if not lines:
            raise PlanError(f"Plan file {where} has no header line of joint names.")
        # Spreadsheets in many locales separate with ';' (the comma being the decimal mark there).
        delimiter = ";" if ";" in lines[0] and "," not in lines[0] else ","
        rows = list(csv.reader(lines, delimiter=delimiter))
        header = [h.strip() for h in rows[0]]
        if all(_is_number(h) for h in header):
            raise PlanError(f"Plan file {where} must start with a header of joint names; "
                            f"its first line is numbers.")
        data = []
        for i, r in enumerate(rows[1:], start=2):
            if len(r) != len(header):
                raise PlanError(f"Plan file {where}, data row {i - 1}: {len(r)} values for "
                                f"{len(header)} columns.")
            try:
                data.append([float(v) for v in r])
            except ValueError:
                raise PlanError(f"Plan file {where}, data row {i - 1}: not a number in {r}.") from None
        if not data:
            raise PlanError(f"Plan file {where} has no poses.")
        q = np.array(data)
        degrees = all(h.endswith("_deg") for h in header)
        if degrees:
            header = [h[:-4] for h in header]
            q = np.radians(q)
        elif any(h.endswith("_deg") for h in header):
            raise PlanError(f"Plan file {where} mixes degree (_deg) and radian columns.")
        try:
            return cls(q, tuple(header), robot=meta.get("robot", ""), source=meta.get("source", where))
        except PlanError as e:
            raise PlanError(f"Plan file {where}: {e}") from None

    # -- JSON --------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict: ``robot``, ``source``, ``joint_names``, ``q`` (radians)."""
        return {"robot": self.robot, "source": self.source,
                "joint_names": list(self.joint_names), "q": self.q.tolist()}

    def to_json(self, path: str | Path | None = None) -> str:
        """Write the plan as JSON; return the text."""
        text = json.dumps(self.to_dict(), indent=2)
        if path is not None:
            Path(path).write_text(text + "\n")
        return text

    @classmethod
    def from_dict(cls, d: dict[str, Any], where: str = "plan") -> "Plan":
        """Build a plan from a dict with ``q`` (radians) or ``q_deg``."""
        if "q" in d:
            q = d["q"]
        elif "q_deg" in d:
            try:
                q = np.radians(np.array(d["q_deg"], dtype=float))
            except (TypeError, ValueError):
                raise PlanError(f"{where}: 'q_deg' must be a list of lists of numbers.") from None
        else:
            raise PlanError(f"{where}: a JSON plan needs a 'q' key (radians) or 'q_deg'.")
        try:
            return cls(q, d.get("joint_names", ()), robot=str(d.get("robot", "")),
                       source=str(d.get("source", where)))
        except PlanError as e:
            raise PlanError(f"{where}: {e}") from None

    # -- YAML (FIGAROH) ------------------------------------------------------------------
    def to_yaml(self, path: str | Path | None = None) -> str:
        """Write the plan as FIGAROH calibration configurations (YAML, radians); return the text.

        See :func:`optdesign.export.plan_to_yaml`.
        """
        from .export import plan_to_yaml

        return plan_to_yaml(self, path)

    @classmethod
    def from_yaml(cls, path: str | Path) -> "Plan":
        """Read FIGAROH calibration configurations (YAML); see :func:`optdesign.export.plan_from_yaml`."""
        from .export import plan_from_yaml

        return plan_from_yaml(path)

    @classmethod
    def from_json(cls, path: str | Path) -> "Plan":
        """Read a plan written by :meth:`to_json` (also accepts ``optdesign solve --json`` output)."""
        where = str(path)
        text = read_plan_text(path)
        try:
            d = json.loads(text)
        except json.JSONDecodeError as e:
            raise PlanError(f"Plan file {where} is not valid JSON: {e.msg} (line {e.lineno}).") from None
        if not isinstance(d, dict):
            raise PlanError(f"Plan file {where} must hold a JSON object.")
        return cls.from_dict(d, where)


def read_plan_text(path: str | Path) -> str:
    """The text of a plan file; :class:`PlanError` (one line) when it cannot be read as text."""
    try:
        return Path(path).read_text()
    except OSError as e:
        raise PlanError(f"Cannot read plan file {path}: {e.strerror or e}.") from None
    except UnicodeDecodeError:
        raise PlanError(f"Plan file {path} is not a text file.") from None


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def load_plan(path: str | Path) -> Plan:
    """Read a plan from ``.csv``, ``.json`` or ``.yaml`` (by suffix), or a shipped example plan by name."""
    p = Path(path)
    if not p.exists():
        from .robots import example_plan_path

        shipped = example_plan_path(str(path))
        if shipped is None:
            raise PlanError(f"Plan file {path} does not exist (and no shipped plan has that name; "
                            "see `optdesign examples`).")
        p = shipped
    if p.suffix.lower() == ".json":
        return Plan.from_json(p)
    if p.suffix.lower() in (".yaml", ".yml"):
        return Plan.from_yaml(p)
    return Plan.from_csv(p)
