"""The nonlinear-program designer: CasADi + IPOPT over the m x n joint angles.

The decision variables are the joint angles of the m poses, kept inside the joint limits by
IPOPT's bounds (not constraints). The objective is

* D: ``-log det M(q) / p``, with ``M(q) = M0 + sum_k Jw(q_k)^T Jw(q_k)`` (``M0`` the
  problem's prior information, zero by default);
* A: ``log trace(S M(q)^-1 S)``, ``S = diag(param_scales)``.

Both are scale-free (the first is minus the log D-efficiency up to a constant), so one
tolerance fits every robot. ``M`` is never handed to CasADi as a symbolic matrix: automatic
differentiation through a symbolic Cholesky factor costs about 2 ms per Hessian for the
paper's 6-link robot, and a symbolic ``det`` never finishes. Instead CasADi differentiates the
model's *per-pose* weighted Jacobian twice (:mod:`.engine`), and
:mod:`optdesign.criteria.derivatives` assembles the exact gradient and dense Hessian of the
criterion in numpy; IPOPT receives them through CasADi callbacks (:mod:`.ipopt`).

Package layout: :mod:`.engine` (mapped Jacobians, column scaling, free joints), :mod:`.ipopt`
(callbacks, profiles, statuses, the solver cache, Ctrl-C), :mod:`.runs` (one run, a batch of
runs). The multistart strategy around them lives in :mod:`optdesign.solvers.seeds` (where
starts come from) and :mod:`optdesign.solvers.multistart` (the winner).

Seeds: user plans (option ``initial``), the pattern plan and Rule-2 plan, plans of other
registry methods (option ``seed_methods``), then ``n_starts`` seeded random starts. The best
plan over all starts is returned, certified against the tightest bounds available (Hadamard
for planar chains, the relaxation's bounds when it ran, bounds passed in option ``bounds``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, Callable, ClassVar

import numpy as np

from ... import criteria
from ..._validation import (Bool, Constraint, Instance, Int, NoneOr, Options, Real, Settings,
                            Subset)
from ..._validation import Callable as CallableC
from ...criteria import Bounds
from ...errors import InvalidInputError
from ...result import CONVERGED, Result
from ..base import Method, Problem
from ..feasibility import random_start
from ..leaves import LEAF_METHODS
from ...plan import Plan
from ..multistart import best_result
from ..seeds import call_method, initial_seeds, method_seeds, pattern_seeds

__all__ = ["NLPMethod", "NLPSettings"]

_WHERE = "method 'nlp'"


@dataclass(frozen=True)
class NLPSettings(Settings):
    """Options of the ``nlp`` method, with their defaults (the only ones).

    Attributes
    ----------
    n_starts : int, default 10
        Random starts (uniform inside the limits, from ``seed``).
    initial : plan, array (m, n), list or dict of them
        Extra starts, run first (e.g. the plan of another method).
    seed_methods : tuple of str, default ("pattern",)
        Registry methods whose plans seed the NLP: ``"pattern"`` (pattern and Rule-2 plans),
        ``"relax"``, ``"exchange"``. Their certified bounds tighten the certificate.
    bounds : Bounds, optional
        A certified bound to measure against (combined with the model's own).
    max_iter : int, default 300
        IPOPT iterations per run (a run stopped by it says ``user_limit``).
    tol : float, default 1e-10
        IPOPT tolerance on the scale-free objective.
    max_time : float, optional
        Seconds; no new start is run after this, and a running one is stopped (status
        ``user_limit``).
    hessian : {"exact", "limited-memory"}
    profile : {"cold", "warm"}, optional
        IPOPT start profile for seeds (default: "warm" for method seeds and ``initial``
        plans, "cold" for random starts).
    stop_at_bound : bool, default True
        Stop the multistart once a plan reaches the certified bound.
    constraints : callable, optional
        ``constraints(Q) -> (g, lbg, ubg)``: CasADi expressions ``g`` of the symbolic (m, n)
        plan ``Q`` with ``lbg <= g <= ubg``, added to the IPOPT problem. A run whose plan
        violates them never wins.
    """

    CONSTRAINTS: ClassVar[dict[str, Constraint]] = {
        "n_starts": Int(0, None),
        "initial": NoneOr(Instance(Plan, np.ndarray, list, tuple, dict,
                                   what="a plan, an (m, n) array, or a list or dict of them")),
        "seed_methods": NoneOr(Subset(tuple(LEAF_METHODS), min_size=0)),
        "bounds": NoneOr(Instance(Bounds, what="an optdesign.Bounds")),
        "max_iter": Int(1, None),
        "tol": Real(0, None, closed="neither"),
        "max_time": NoneOr(Real(0, None, closed="neither")),
        "hessian": Options("exact", "limited-memory"),
        "profile": NoneOr(Options("cold", "warm")),
        "stop_at_bound": Bool(),
        "constraints": NoneOr(CallableC()),
    }

    n_starts: int = 10
    initial: Any = None
    seed_methods: tuple[str, ...] | None = ("pattern",)
    bounds: Bounds | None = None
    max_iter: int = 300
    tol: float = 1e-10
    max_time: float | None = None
    hessian: str = "exact"
    profile: str | None = None
    stop_at_bound: bool = True
    constraints: Callable[[Any], tuple[Any, Any, Any]] | None = None


def _count_and_pattern_seeds(model: Any, poses: int | None, use_pattern: bool,
                             info: dict[str, Any]) -> tuple[int, list[tuple[str, np.ndarray]]]:
    """The pose count (asked, the pattern's natural one, or the default) and the pattern seeds."""
    m, pattern = poses, []
    if use_pattern:
        pattern, pat_res, secs, count = pattern_seeds(model, m)
        if m is None and count is not None:
            m = count
            pattern, _, _, _ = pattern_seeds(model, m)
        info["sub_methods"]["pattern"] = {"seconds": secs,
                                          "status": getattr(pat_res, "status", None)}
    return (model.default_poses if m is None else m), pattern


def _reached(runs: list[Any], crit: criteria.Criterion, bounds: Bounds | None, p: int,
             stop_at_bound: bool) -> bool:
    """True when the multistart may stop: a feasible run reaches the certified bound."""
    return stop_at_bound and any(r.feasible and crit.reaches(r.value, bounds, p) for r in runs)


class NLPMethod(Method):
    """CasADi/IPOPT over the joint angles of all poses, multistart, best plan certified.

    Without ``poses``, the pattern's natural count is used when the pattern gives one, else
    ``2 ceil(p / r)`` (as the candidate methods do). Options: :class:`NLPSettings`.
    """

    name = "nlp"
    modules = ("casadi",)

    def check_options(self, options: Any) -> None:
        """Raise InvalidInputError for an option of :class:`NLPSettings` that is not one."""
        NLPSettings.from_options(dict(options), _WHERE)

    # long: one linear pass (options, cell rows, seeds, runs, result), each step a call
    def solve(self, problem: Problem) -> Result:
        from .runs import Start, polish

        t_start = time.perf_counter()
        model, crit, prior = problem.model, problem.criterion, problem.prior
        s = NLPSettings.from_options(problem.options, _WHERE)
        seed_methods = tuple(s.seed_methods or ())
        info: dict[str, Any] = {"sub_methods": {}}
        m, pattern = _count_and_pattern_seeds(model, problem.poses, "pattern" in seed_methods, info)
        deadline = None if s.max_time is None else t_start + float(s.max_time)
        seed_profile = s.profile or "warm"
        # The closed-form bound of this problem (with a prior, the form that includes M0).
        bounds = criteria.tightest(problem.closed_form_bounds(m), s.bounds)
        seeds = initial_seeds(s.initial, model, m, _WHERE) + pattern
        runs: list[Any] = []
        stopped = False
        kw = dict(tol=float(s.tol), max_iter=int(s.max_iter), hessian=s.hessian,
                  stop_at_bound=bool(s.stop_at_bound), deadline=deadline, prior=prior,
                  constraints=s.constraints)

        # Cheap seeds first: when one of them reaches the bound, nothing else needs to run.
        new, stopped = polish(model, [Start(q, label, seed_profile) for label, q in seeds], crit,
                              bounds=bounds, **kw)
        runs += new
        finished = stopped or _reached(new, crit, bounds, model.n_params, s.stop_at_bound)
        for name in seed_methods:
            if finished or name == "pattern":
                continue
            res, secs, err = call_method(name, problem.derived(poses=m))
            info["sub_methods"][name] = {"seconds": secs, "error": err,
                                         "status": None if res is None else res.status}
            if res is None:
                continue
            # The seed method ran with the same prior: its bounds are those of this problem.
            bounds = criteria.tightest(bounds, res.bounds)
            for label, q in method_seeds(name, res, model, m):
                seeds.append((label, q))
                new, stopped = polish(model, [Start(q, label, seed_profile)], crit, bounds=bounds,
                                      **kw)
                runs += new
                finished = stopped or _reached(new, crit, bounds, model.n_params, s.stop_at_bound)
        if not finished:
            rng = np.random.default_rng(problem.seed)
            new, stopped = polish(model, [Start(random_start(model, m, rng), f"random[{i}]",
                                                s.profile or "cold") for i in range(int(s.n_starts))],
                                  crit, bounds=bounds, **kw)
            runs += new
        if not runs and not seeds and not stopped:  # a spent time limit is a user_limit result
            raise InvalidInputError("The nlp method has no start: give n_starts >= 1 or an "
                                    "'initial' plan.")
        info["n_seeds"] = len(seeds)
        # A seed is a plan too: polishing must never return something worse than it (unless
        # extra constraints are given: a seed need not satisfy them).
        extra = [] if s.constraints is not None or model.cell is not None else \
            [(f"{label} (unpolished)", q, CONVERGED) for label, q in seeds]
        return best_result(model, runs, crit, bounds, self.name, t_start, info, stopped, extra,
                           prior=prior)
