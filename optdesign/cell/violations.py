"""How far each pose of a plan is from satisfying each constraint of its cell."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import readonly

__all__ = ["Violations", "FEASIBILITY_TOL"]

#: Amounts (m or rad) at or below this count as satisfied: a micrometre or microradian is far
#: below anything a cell means, and above the bound relaxation of interior-point solvers
#: (IPOPT leaves active constraints violated by about 1e-8).
FEASIBILITY_TOL = 1e-6


@dataclass(frozen=True, eq=False)
class Violations:
    """Per pose and per named constraint, the amount (SI) by which it is violated; 0 if satisfied.

    Attributes
    ----------
    names : tuple of str (c,)
        Constraint names: ``joint_margin <joint>``, the planes' names, ``marker_box``,
        ``tracker_range``, ``incidence``, ``line_of_sight``, ``self_collision``.
    units : tuple of str (c,)
        ``"m"`` or ``"rad"``, the unit of each column.
    amounts : ndarray (m, c)
        Violation amounts, >= 0 (values within :data:`FEASIBILITY_TOL` are set to 0).
    where_index : ndarray of int (m, c)
        For each pose and column, the index into ``labels[column]`` of what is at fault
        (the link, the pair of links), -1 when there is nothing more to say.
    labels : tuple of tuple of str (c,)
        The names of the parts each column can blame (``"shoulder_lift-elbow"``).
    """

    names: tuple[str, ...]
    units: tuple[str, ...]
    amounts: NDArray[np.float64]
    where_index: NDArray[np.int64]
    labels: tuple[tuple[str, ...], ...]

    def __post_init__(self) -> None:
        a = np.array(self.amounts, dtype=float)
        # (m, 0) for a cell of joint margins or radii alone: reshape(-1, 0) cannot say m
        a = a.reshape(a.shape[0] if a.ndim == 2 else -1, len(self.names))
        a[~(a > FEASIBILITY_TOL)] = 0.0  # NaN (a failed check) must not read as satisfied
        a[np.isnan(np.asarray(self.amounts, dtype=float).reshape(a.shape))] = np.inf
        object.__setattr__(self, "amounts", readonly(a))
        object.__setattr__(self, "where_index", readonly(np.asarray(self.where_index, dtype=int)))

    def where(self, pose_index: int, column: int) -> str:
        """What is at fault for column ``column`` at pose ``pose_index`` (``""`` if nothing named)."""
        i = int(self.where_index[pose_index, column])
        return self.labels[column][i] if 0 <= i < len(self.labels[column]) else ""

    @property
    def n_poses(self) -> int:
        """Number of poses m."""
        return self.amounts.shape[0]

    @property
    def feasible(self) -> NDArray[np.bool_]:
        """True for each pose that satisfies every constraint, (m,)."""
        return ~np.any(self.amounts > 0, axis=1)

    @property
    def all_feasible(self) -> bool:
        """True when every pose is feasible."""
        return bool(np.all(self.feasible))

    def counts(self) -> dict[str, int]:
        """Number of poses violating each constraint (only the violated ones)."""
        c = np.count_nonzero(self.amounts > 0, axis=0)
        return {n: int(k) for n, k in zip(self.names, c) if k}

    def worst(self) -> tuple[int, str, float] | None:
        """``(pose index, constraint name, amount)`` of the largest violation, or None.

        Amounts in metres and radians are compared as they are (1 rad counts as 1 m: the
        angles concerned are joint margins and incidences, seldom beside a metre of error).
        """
        if not self.amounts.size or not np.any(self.amounts > 0):
            return None
        k, j = np.unravel_index(int(np.argmax(self.amounts)), self.amounts.shape)
        return int(k), self.names[j], float(self.amounts[k, j])

    def _entries(self, k: int) -> list[tuple[str, float, str, str]]:
        return [(n, float(self.amounts[k, j]), self.units[j], self.where(k, j))
                for j, n in enumerate(self.names) if self.amounts[k, j] > 0]

    def describe(self, pose_index: int) -> str:
        """One line on pose ``pose_index`` (0-based): ``"pose 3: floor by 12.0 mm (elbow-wrist_1)"``."""
        parts = []
        for name, amount, unit, at in self._entries(pose_index):
            shown = f"{math.degrees(amount):.3g} deg" if unit == "rad" else f"{amount * 1e3:.3g} mm"
            parts.append(f"{name} by {shown}" + (f" ({at})" if at else ""))
        return f"pose {pose_index + 1}: " + ("; ".join(parts) if parts else "feasible")

    def lines(self) -> list[str]:
        """:meth:`describe` of every infeasible pose."""
        return [self.describe(k) for k in np.flatnonzero(~self.feasible)]

    def to_dict(self) -> dict[str, Any]:
        """Plain data for ``--json``: ``feasible`` (bool per pose) and ``violations`` (a list).

        Each violation: ``pose`` (1-based), ``constraint``, ``amount`` (SI), ``unit``, ``where``.
        """
        return {"feasible": [bool(f) for f in self.feasible],
                "violations": [{"pose": int(k) + 1, "constraint": n, "amount": a, "unit": u, "where": w}
                               for k in range(self.n_poses) for n, a, u, w in self._entries(k)]}
