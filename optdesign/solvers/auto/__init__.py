"""The ``auto`` method: the provably optimal pattern when there is one, else one of two strategies.

The package follows the two strategies: the candidate methods seeding the NLP
(:mod:`.methods`: Rule 2, priors, cells, task criteria) and the screened search
(:mod:`.screened`: arms without narrow joints); :mod:`.state` holds the search state and the
steps both share, :mod:`.settings` the options. :meth:`AutoMethod.solve` is a linear
pipeline of named steps:

1. :func:`try_pattern` -- the seed paper's geometric patterns (planar chains): when a
   pattern satisfies eq. (4) inside the joint limits with the requested number of poses,
   its information matrix is diagonal, so it reaches Hadamard's bound for D *and* for A
   (``(M^-1)_ii >= 1/M_ii`` holds with equality for a diagonal M): the plan is returned at
   once, status ``optimal``.
2. :func:`~.methods.run_candidate_methods` -- otherwise (Rule 2, another pose count, or a non-planar
   robot) the candidate methods run in turn (``exchange``, then ``relax``), each followed by
   :func:`~.state.polish_seeds`: IPOPT from every plan it gives (with the patterns' Rule-2 plan after
   the first), plus variants of them with the wide joints redrawn. Under Rule 2 the optimum
   puts the narrow joints at their limits, which makes the problem combinatorial over limit
   vertices: the exchange searches those combinations (on vertex candidates, by default),
   the NLP then moves the wide joints (and any narrow joint that should leave its limit)
   continuously. For A, the exchange's D-optimal plan is polished too (D-optimal plans are
   good A seeds). The search stops as soon as a plan reaches the certified bound; a further
   candidate method starts only while ``time_budget`` is not spent (never skipping the last
   chance of a bound for the asked criterion; a skipped one makes the status ``user_limit``),
   and the relaxation is
   skipped when an earlier method already certified a relaxation bound and no joint is
   narrower than pi (under Rule 2 the relaxation on the full candidate set finds better
   plans than the vertex exchange).
   Without joints narrower than pi (no prior, no cell, D or A, the default methods), the
   screened search of :mod:`.screened` replaces this step and the next:
   a relaxation bound cached per model, then stages of L-BFGS-B local searches from random
   starts and perturbed winners, the best polished by IPOPT; ``effort`` sets the stages.
3. :func:`~.methods.random_restarts` -- a few random NLP starts when no joint is narrow.
4. :func:`~.state.pick_winner` -- the best plan wins and is certified against the tightest bound
   known (Hadamard, every relaxation's bound: each is valid for every plan of m poses,
   whichever criterion its run optimised). Every efficiency in ``info`` is restated against
   that same bound. ``info`` names the sub-method that produced the winner and every
   sub-method's value and time.

Each step takes the read-only :class:`~.state._Context` and the :class:`~.state.Search` so far and returns
a new :class:`~.state.Search`. Candidate methods are reached through the registry only.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from ... import criteria
from ..._progress import note
from ...plan import Plan
from ...result import OPTIMAL, Result
from ..base import Method, Problem
from ..feasibility import feasible_rows
from ..leaves import leaf_method
from ..nlp.engine import get_engine
from ..seeds import initial_seeds, narrow_joints, pattern_seeds, wide_joint_variants
from ...evaluation import evaluate
from . import methods, screened, settings, state
from .methods import default_sub_options, random_restarts, run_candidate_methods
from .screened import BOUND_OPTIONS, STAGES, certify, refine, screenable, screened_search, screens, start_bound, tighten
from .settings import WHERE as _WHERE
from .settings import AutoSettings
from .state import EFFORT_NAMES, Search, _Context, pick_winner, polish_seeds

__all__ = ["AutoMethod", "AutoSettings", "default_sub_options", "narrow_joints",
           "wide_joint_variants", "BOUND_OPTIONS", "STAGES", "EFFORT_NAMES", "methods", "screened",
           "settings", "state"]


def try_pattern(problem: Problem, settings: AutoSettings, t_start: float
                ) -> tuple[_Context, Search]:
    """Step 1: the patterns fix the pose count when none is asked, and may be optimal already.

    With prior information ``M0`` the patterns are seeds only: they are built for the new
    poses alone, and the bound of ``M0 + M`` is not reached by a diagonal ``M``.
    """
    model, poses, criterion, seed, prior = (problem.model, problem.poses, problem.criterion,
                                            problem.seed, problem.prior)
    pseeds, pat, secs, count = pattern_seeds(model, poses)
    m = poses or count or model.default_poses
    if poses is None and count is not None:
        pseeds, _, _, _ = pattern_seeds(model, m)
    pseeds = initial_seeds(settings.initial, model, m, _WHERE) + list(pseeds)   # checked first
    effort = settings.effort
    effort = EFFORT_NAMES[effort] if isinstance(effort, str) else int(effort)
    # The screened search's bound starts now when no joint is narrow and no pattern may be
    # optimal, so that it is computed while the kernels are compiled (next line) and searched.
    pending = None
    if (not narrow_joints(model).any() and getattr(pat, "status", None) != OPTIMAL
            and screenable(model, criterion, settings, prior)):
        pending = start_bound(model, m, criterion, effort)
    try:
        # The kernels' quick stage is built now for a screened search (thousands of kernel
        # calls); for the other paths, in the background while the virtual machine serves.
        free = get_engine(model, m, criterion, compile_now=pending is not None).free_joints
    except BaseException:
        if pending is not None:
            pending.cancel()
        raise
    budget = settings.time_budget
    ctx = _Context(problem, settings, m, free, bool(narrow_joints(model, free).any()), t_start,
                   None if settings.max_time is None else t_start + float(settings.max_time),
                   effort, None if budget is None else t_start + float(budget), pending)
    bounds = problem.closed_form_bounds(m)
    search = Search(bounds, criterion.bound_of(bounds) is not None, np.random.default_rng(seed),
                    pending=tuple(pseeds), seeds=tuple(pseeds))
    summary = {"seconds": round(secs, 6), "status": getattr(pat, "status", None)}
    plan = getattr(pat, "plan", None)
    if (pat is None or pat.status != OPTIMAL or plan is None or plan.q.shape[0] != m
            or prior is not None):
        return ctx, search.with_sub("pattern", summary)
    q = model.check_plan(plan.q, "auto", tol=1e-9)
    if not feasible_rows(model, q).all():     # the cell rejects it: move on to the search
        summary["cell"] = "the pattern plan violates the measuring cell"
        return ctx, search.with_sub("pattern", summary)
    ev = evaluate(model, q, bounds)
    summary.update(log_det=ev.log_det, a_value=ev.a_value, d_efficiency=ev.d_efficiency,
                   a_efficiency=ev.a_efficiency)
    search = search.with_sub("pattern", summary)
    M = criteria.information_matrix(model.weighted_jacobian(q))
    if not criterion.reaches(criterion.value(M, model.param_scales), bounds, model.n_params):
        return ctx, search
    source = bounds.sources.get(criterion.name, bounds.source) if bounds is not None else ""
    win = Result(Plan(q, model.joint_names, model.name, "auto:pattern"), OPTIMAL,
                 f"A geometric pattern satisfies eq. (4) inside the limits: M is diagonal and "
                 f"reaches the {source} bound, so the plan is provably {criterion.name}-optimal.",
                 "auto", criterion.name, ev, bounds, time.perf_counter() - t_start,
                 {"sub_methods": dict(search.sub), "winner": {"method": "pattern"}})
    return ctx, replace(search, winner=win)


class AutoMethod(Method):
    """Pattern if provably optimal; otherwise exchange + relaxation + IPOPT polish; best wins.

    Options: :class:`AutoSettings`.
    """

    name = "auto"
    modules = ("casadi",)

    def check_options(self, options: Any) -> None:
        """Validate auto's options and, eagerly, the options it passes to sub-methods."""
        settings = AutoSettings.from_options(dict(options), _WHERE)
        for name in ("exchange", "relax"):
            sub = getattr(settings, f"{name}_options")
            if sub is not None:
                leaf_method(name).check_options(sub)

    def solve(self, problem: Problem) -> Result:
        t_start = time.perf_counter()
        settings = AutoSettings.from_options(problem.options, _WHERE)
        ctx, search = try_pattern(problem, settings, t_start)
        if ctx.bound is not None and (search.winner is not None or not screens(ctx)):
            ctx.bound.cancel()
        if search.winner is not None:
            return search.winner
        if screens(ctx):
            # The bound is computed beside the search, which does not read it (so its plan is
            # the same whether the bound came from the cache or not); certify waits for it.
            pending = ctx.bound or start_bound(ctx.model, ctx.m, ctx.criterion, ctx.effort)
            note("auto: screened local searches (the bound computed beside them)")
            try:
                search = screened_search(ctx, search)
            except BaseException:
                pending.cancel()
                raise
            return pick_winner(ctx, tighten(ctx, certify(ctx, search, pending)))
        note("auto: candidate methods (" + ", ".join(n for n in ctx.settings.methods
                                                     if n not in ("auto", "nlp", "pattern")) + ")")
        search = run_candidate_methods(ctx, search)
        note(f"auto: polishing the seeds by IPOPT ({len(search.seeds)} so far)")
        search = polish_seeds(ctx, search, () if search.done else search.pending)
        search = random_restarts(ctx, replace(search, pending=()))
        note("auto: refining and certifying the best plan")
        return pick_winner(ctx, refine(ctx, search))
