"""The result of a design, and the one status vocabulary every method maps onto."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .criteria import Bounds
from .evaluation import Evaluation
from .plan import Plan

__all__ = ["Result", "status_for", "STATUSES", "OPTIMAL", "CONVERGED", "RULE2", "INFEASIBLE", "USER_LIMIT",
           "SOLVER_ERROR"]

#: Proven optimal: the plan reaches a certified bound (to solver tolerance).
OPTIMAL = "optimal"
#: The method converged (a local optimum, or the best found); optimality is not proven:
#: read the efficiency against the certified bound.
CONVERGED = "converged"
#: Joint limits make the seed paper's eq. (4) unsatisfiable by its patterns (its Rule 2);
#: the plan is the Rule-2 plan (narrow joints at their limits), a seed for numerical methods.
RULE2 = "rule2"
#: No plan satisfies the request (e.g. a pose count no construction reaches).
INFEASIBLE = "infeasible"
#: An iteration or time limit stopped the method; the plan is the best found so far.
USER_LIMIT = "user_limit"
#: The solver failed; the plan, if any, is not to be trusted.
SOLVER_ERROR = "solver_error"

STATUSES = {
    OPTIMAL: "proven optimal: reaches the certified bound",
    CONVERGED: "a local optimum or the best found; optimality not proven, read the efficiency",
    RULE2: "joint limits make the paper's patterns infeasible, its Rule 2; the plan is the Rule-2 seed",
    INFEASIBLE: "no plan satisfies the request",
    USER_LIMIT: "stopped by an iteration or time limit; best plan so far",
    SOLVER_ERROR: "the solver failed",
}


def status_for(efficiency: float | None, *, kind: str | None = "proven", hit_limit: bool = False,
               converged: bool = True, failed: bool = False) -> str:
    """The status of a plan, decided in one place for every method.

    Parameters
    ----------
    efficiency : float or None
        The plan's efficiency against a certified bound (None: no bound known).
    kind : {"proven", "estimate"} or None
        The kind of that bound (:data:`optdesign.criteria.PROVEN` or ``ESTIMATE``): only a
        proven bound reached to tolerance makes a plan ``optimal``.
    hit_limit : bool
        An iteration, swap or time cap stopped the method.
    converged : bool
        The method's own convergence test passed.
    failed : bool
        The solver failed (the plan, if any, is not to be trusted).

    Returns
    -------
    str
        ``solver_error`` when failed; else ``optimal`` when the efficiency proves optimality
        (:func:`optdesign.criteria.is_optimal`: a certificate outranks any cap); else
        ``user_limit`` when a cap stopped it or it did not converge (the best plan so far);
        else ``converged``.
    """
    from .criteria import is_optimal

    if failed:
        return SOLVER_ERROR
    if kind == "proven" and is_optimal(efficiency):
        return OPTIMAL
    if hit_limit or not converged:
        return USER_LIMIT
    return CONVERGED


@dataclass(frozen=True)
class Result:
    """What :func:`optdesign.design` returns (in the spirit of ``scipy.optimize.OptimizeResult``).

    Attributes
    ----------
    plan : Plan or None
        The poses found (None only when nothing usable was produced).
    status : str
        One of :data:`STATUSES`.
    message : str
        A human-readable account of the status.
    method : str
        The method that produced the plan.
    criterion : str
        ``"D"`` or ``"A"``.
    evaluation : Evaluation or None
        Std, criteria and efficiencies of the plan.
    bounds : Bounds or None
        The best certified bounds known for plans of this size.
    solve_time_s : float
        Wall-clock time of the solve, seconds.
    info : dict
        Method-specific details (decomposition, iterations, seeds, weights, ...).
    """

    plan: Plan | None
    status: str
    message: str
    method: str
    criterion: str = "D"
    evaluation: Evaluation | None = None
    bounds: Bounds | None = None
    solve_time_s: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        """True when the plan is usable as an answer (``optimal`` or ``converged``)."""
        return self.status in (OPTIMAL, CONVERGED)

    @property
    def x(self) -> NDArray[np.float64] | None:
        """The poses (m, n), radians, as in ``scipy.optimize``."""
        return None if self.plan is None else self.plan.q

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: the keys of the evaluation plus ``method``, ``status``, ... ."""
        d: dict[str, Any] = self.evaluation.to_dict() if self.evaluation is not None else (
            {"q": None if self.plan is None else self.plan.q.tolist()})
        d.update(method=self.method, status=self.status, message=self.message,
                 criterion=self.criterion, solve_time_s=self.solve_time_s,
                 info=_jsonable(self.info))
        return d


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, Plan):
        return x.to_dict()
    return x
