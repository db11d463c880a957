"""What ``evaluate`` says about the cell: per pose, each violated constraint and by how much."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .violations import Violations

__all__ = ["CellReport", "cell_report"]


@dataclass(frozen=True, eq=False)
class CellReport:
    """The cell check of a plan: ``violations`` (None when the robot has no cell)."""

    violations: Violations | None

    @property
    def feasible(self) -> bool:
        """True when every pose satisfies every constraint (or there is no cell)."""
        return self.violations is None or self.violations.all_feasible

    def lines(self) -> list[str]:
        """Text lines for the ``evaluate`` report."""
        v = self.violations
        if v is None:
            return []
        if v.all_feasible:
            return [f"cell: all {v.n_poses} poses satisfy every constraint"]
        bad = int(np.count_nonzero(~v.feasible))
        counts = ", ".join(f"{name} {k}" for name, k in v.counts().items())
        return [f"cell: {bad} of {v.n_poses} poses violate a constraint ({counts})"] + \
            ["  " + line for line in v.lines()]

    def to_dict(self) -> dict[str, Any]:
        """``{"feasible": bool, "feasible_poses": [...], "violations": [...]}`` for ``--json``."""
        if self.violations is None:
            return {"feasible": True, "feasible_poses": None, "violations": []}
        d = self.violations.to_dict()
        return {"feasible": self.feasible, "feasible_poses": d["feasible"], "violations": d["violations"]}


def cell_report(model: Any, q: Any, cell: Any = None) -> CellReport:
    """Check the poses ``q`` (m, n) against ``cell`` (default ``model.cell``).

    One call for ``evaluate`` and the CLI: ``rep.lines()`` for the text report,
    ``rep.to_dict()`` for ``--json``; both empty/feasible when there is no cell.
    """
    cell = model.cell if cell is None else cell
    if cell is None:
        return CellReport(None)
    return CellReport(cell.violations(model, np.atleast_2d(np.asarray(q, dtype=float))))
