"""The measuring cell: floor, walls, the marker's region, the tracker's view, self-collision.

A robot file's optional ``[constraints]`` table (see ``docs/cell.md``) becomes a
:class:`Cell` that the loaded model carries as ``model.cell``. The cell checks poses exactly
(:meth:`Cell.violations`, :meth:`Cell.feasible`, vectorised over poses), draws feasible
poses (:meth:`Cell.sample_feasible`) and gives the NLP smooth, conservative forms of its
constraints (:meth:`Cell.symbolic_constraints`). Only numpy is imported here; CasADi,
pinocchio and coal when their parts are used.
"""

from __future__ import annotations

from .core import Cell, KeepOut, MarkerBox, Plane, SelfCollision, Tracker
from .kinematics import Skeleton, skeleton_of
from .parse import CONSTRAINT_KEYS, parse_constraints
from .report import CellReport, cell_report
from .violations import FEASIBILITY_TOL, Violations

__all__ = ["Cell", "Plane", "KeepOut", "MarkerBox", "Tracker", "SelfCollision", "Skeleton", "skeleton_of",
           "parse_constraints", "CONSTRAINT_KEYS", "Violations", "FEASIBILITY_TOL",
           "CellReport", "cell_report"]
