"""The winner of a multistart: the best plan among IPOPT runs and unpolished seeds, certified.

Runs are read through :class:`RunLike` (what :class:`optdesign.solvers.nlp.runs.RunRecord`
provides), so this module does not depend on the NLP backend.
"""

from __future__ import annotations

import time
from typing import Any, Protocol, Sequence

import numpy as np
from numpy.typing import NDArray

from ..criteria import A, Bounds, Criterion, D, information_matrix, is_optimal
from ..errors import NotIdentifiableError
from ..evaluation import default_bounds, evaluate
from ..prior import Prior
from ..models import KinematicModel
from ..plan import Plan
from .feasibility import feasible_rows
from ..result import CONVERGED, OPTIMAL, SOLVER_ERROR, USER_LIMIT, Result, status_for

__all__ = ["RunLike", "best_result", "model_bounds", "plan_figures", "result_message"]

Array = NDArray[np.float64]


class RunLike(Protocol):
    """One finished run: its plan, criterion value and how it ended."""

    label: str
    q: Array
    value: float
    status: str
    ipopt_status: str
    feasible: bool

    def summary(self) -> dict[str, Any]: ...


def model_bounds(model: KinematicModel, m: int) -> Bounds | None:
    """The model's closed-form bounds for m poses without a prior (Hadamard for planar
    chains), or None (:func:`optdesign.evaluation.default_bounds`)."""
    return default_bounds(model, m)


def plan_figures(model: KinematicModel, q: Array, criterion: Criterion,
                 prior: Array | None = None) -> tuple[float, float, float]:
    """``(criterion value, log det M, A-value)`` of plan q; the prior information (SI) is added
    to M when given."""
    M = information_matrix(model.weighted_jacobian(q))
    if prior is not None:
        M = M + prior
    s = model.param_scales
    return criterion.value(M, s), D.value(M, s), A.value(M, s)


def best_result(model: KinematicModel, runs: Sequence[RunLike], criterion: Criterion,
                bounds: Bounds | None, method: str, t_start: float, info: dict[str, Any],
                stopped_by_time: bool = False,
                extra: list[tuple[str, Array, str]] | None = None,
                prior: Array | None = None) -> Result:
    """The best of the runs (and of ``extra``: label, plan, status) as a Result.

    Runs marked infeasible (an extra constraint violated) never win.
    """
    cands: list[tuple[float, str, Array, str, str]] = []   # value, label, q, status, detail
    for r in runs:
        if r.feasible:
            cands.append((r.value, r.label, r.q, r.status, r.ipopt_status))
    for label, q, status in extra or []:
        if not feasible_rows(model, q).all():   # a seed that violates the cell never wins
            continue
        cands.append((plan_figures(model, q, criterion, prior)[0], label, q, status, "-"))
    finite = [c for c in cands if np.isfinite(criterion.score(c[0]))]
    elapsed = time.perf_counter() - t_start
    info = dict(info)
    info["runs"] = [r.summary() for r in runs]
    info["n_runs"] = len(runs)
    if not finite and not cands and stopped_by_time:
        # Nothing ran: a failure of the time limit, not of the solver, and it must say so.
        return Result(None, USER_LIMIT, f"The time limit ran out after {elapsed:.1f} s, before any "
                      "start produced a plan; give it more time.", method, criterion.name, None,
                      bounds, elapsed, info)
    if not finite:
        return Result(None, SOLVER_ERROR, "IPOPT produced no plan with a non-singular information "
                      "matrix from any start.", method, criterion.name, None, bounds, elapsed, info)
    best = finite[0]
    for c in finite[1:]:
        if criterion.is_better(c[0], best[0]):
            best = c
    value, label, q, status, detail = best
    plan = Plan(q, model.joint_names, model.name, method)
    try:
        ev = evaluate(model, plan, bounds, prior=None if prior is None else Prior(prior, None, "prior"))
    except NotIdentifiableError:
        ev = None       # reported by the facade, which evaluates every result once
    info.update(best_start=label, ipopt_status=detail)
    M = information_matrix(model.weighted_jacobian(q))
    if prior is not None:
        M = M + prior         # the bounds of an augmentation problem are those of M0 + M
    eff = criterion.efficiency(criterion.value(M, model.param_scales), bounds, model.n_params)
    # A plan that reaches the certified bound is optimal whatever IPOPT said of its run: the
    # certificate does not depend on the solver. The time limit outranks a failed last run.
    failed = status == SOLVER_ERROR and not stopped_by_time and not is_optimal(eff)
    final = status_for(eff, kind=None if bounds is None else bounds.kind_of(criterion.name),
                       hit_limit=stopped_by_time or status == USER_LIMIT, failed=failed)
    msg = result_message(final, criterion, bounds, eff, len(runs), label, detail, stopped_by_time)
    return Result(plan, final, msg, method, criterion.name, ev, bounds, elapsed, info)


def result_message(status: str, criterion: Criterion, bounds: Bounds | None, eff: float | None,
                   n_runs: int, label: str, detail: str, stopped_by_time: bool) -> str:
    """One sentence saying what the winner is and how far it is proven to be from the best."""
    source = bounds.sources.get(criterion.name, bounds.source) if bounds is not None else ""
    if status == OPTIMAL:
        return (f"Reaches the certified {source} bound: provably {criterion.name}-optimal (best "
                f"of {n_runs} IPOPT run(s), from {label}).")
    if status == USER_LIMIT and stopped_by_time:
        return f"Stopped by the time limit after {n_runs} run(s); best plan so far (from {label})."
    if status == CONVERGED:
        cert = "no bound known" if eff is None else \
            f"{criterion.name}-efficiency {eff:.6f} against the {source} bound"
        return f"Converged (local optimum; best of {n_runs} IPOPT run(s), from {label}); {cert}."
    if status == USER_LIMIT:
        return f"IPOPT stopped at its iteration limit ({detail}); best plan so far (from {label})."
    return f"IPOPT failed ({detail}) on the best start ({label}); the plan is not to be trusted."
