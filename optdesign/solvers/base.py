"""What every design method is: the :class:`Problem` it solves and the :class:`Method` it is.

Kept apart from the registry (:mod:`optdesign.solvers`), so that a method module imports
this and never the registry that names it: the import graph stays one-way.
"""

from __future__ import annotations

import importlib.util
from abc import ABC, abstractmethod
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from ..criteria import D, Bounds, Criterion
from ..models import KinematicModel
from ..models.base import poses_needed
from ..result import Result

__all__ = ["Method", "Problem", "CRITERIA", "poses_needed", "closed_form_bounds", "bound_scope"]

CRITERIA = ("D", "A", "I")

@dataclass(frozen=True)
class Problem:
    """A design problem, built once by :func:`optdesign._augment.build_problem`.

    Every method receives it and nothing else: the robot, count, criterion and seed are
    checked, the prior resolved, the options validated before any method runs.

    Attributes
    ----------
    model : KinematicModel
        The robot, with its measuring cell (``model.cell``) when it has one.
    poses : int or None
        Number of poses m (None: the method's natural count, e.g. the pattern's).
    criterion : Criterion
        Always an object (the task criterion I carries its W).
    seed : int or None
        Seed for every random choice; the same seed gives the same plan.
    options : dict
        Method-specific options (validated once by :meth:`Method.check_options`).
    prior : ndarray (p, p) or None
        Information known before the new poses (``M0``, SI units: measured poses, prior
        tolerances, the robot file's ``[prior]``); every method then optimises ``M0 + M(new)``.
    prior_info : Prior or None
        The same prior with its source and std, for the report.
    task_w : ndarray (p, p) or None
        ``W`` of the task poses a D or A plan's report states its RMS task error over.
    method : str
        The registry name of the method asked for.
    """

    model: KinematicModel
    poses: int | None = None
    criterion: Criterion = D
    seed: int | None = None
    options: dict[str, Any] = field(default_factory=dict)
    prior: Any = None
    prior_info: Any = None
    task_w: Any = None
    method: str = ""

    @property
    def cell(self) -> Any:
        """The model's measuring cell (None: none)."""
        return self.model.cell

    def derived(self, **changes: Any) -> "Problem":
        """The same problem with some fields changed (a sub-method's count, criterion, options)."""
        return replace(self, **changes)

    def closed_form_bounds(self, m: int) -> Bounds | None:
        """The model's closed-form bounds for ``m`` poses of this problem (Hadamard for planar
        chains; with a prior, its augmentation form that includes ``M0``), or None."""
        from ..evaluation import default_bounds

        return default_bounds(self.model, m, self.prior)

    def merged_options(self, defaults: Mapping[str, Any], method: str) -> dict[str, Any]:
        """The method's ``defaults`` updated by the user's options.

        Parameters
        ----------
        defaults : mapping
            Every option the method knows, with its default.
        method : str
            The method's name, for the message.

        Returns
        -------
        dict

        Raises
        ------
        InvalidInputError
            An option the method does not know (a typo must not be ignored silently).
        """
        from ..errors import InvalidInputError

        unknown = sorted(set(self.options) - set(defaults))
        if unknown:
            raise InvalidInputError(f"Unknown option(s) {', '.join(unknown)} for method {method!r}; "
                                    f"allowed: {', '.join(sorted(defaults)) or 'none'}.")
        return {**defaults, **self.options}


def bound_scope(model: KinematicModel, m: int, prior: Any = None, criterion: Any = None) -> str:
    """A digest naming what a bound bounds: the model (kinematics, noise, limits, cell),
    ``m``, ``M0`` and, for a task criterion, its W (:attr:`optdesign.criteria.Bounds.scope`)."""
    import hashlib

    from ..models.base import model_fingerprint

    h = hashlib.sha256(model_fingerprint(model, int(m)).encode())
    if prior is not None:
        h.update(np.ascontiguousarray(np.round(np.asarray(prior, dtype=float), 12)).tobytes())
    W = getattr(criterion, "W", None)
    if W is not None:
        h.update(np.ascontiguousarray(np.round(np.asarray(W, dtype=float), 12)).tobytes())
    return h.hexdigest()[:32]


class Method(ABC):
    """A design method backend."""

    #: Registry name (``--method NAME``).
    name: str = ""
    #: Top-level modules this method imports (checked by :meth:`is_installed`).
    modules: tuple[str, ...] = ()
    #: Criteria it optimises.
    criteria: tuple[str, ...] = CRITERIA
    #: Whether it optimises ``Problem.prior + M(new)`` (measured poses, tolerances).
    supports_prior: bool = True

    def check_options(self, options: Mapping[str, Any]) -> None:
        """Raise InvalidInputError for an option this method does not accept (before it runs)."""

    def is_installed(self) -> bool:
        """True when every module this method needs can be imported (without importing it)."""
        return all(importlib.util.find_spec(m) is not None for m in self.modules)

    @abstractmethod
    def solve(self, problem: Problem) -> Result:
        """Design a plan for ``problem``; never raise for non-convergence (use the status)."""

