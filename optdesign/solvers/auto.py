"""The ``auto`` strategy: the provably optimal pattern when there is one, else exchange + NLP.

:meth:`AutoMethod.solve` is a linear pipeline of named steps:

1. :func:`try_pattern` -- the seed paper's geometric patterns (planar chains): when a
   pattern satisfies eq. (4) inside the joint limits with the requested number of poses,
   its information matrix is diagonal, so it reaches Hadamard's bound for D *and* for A
   (``(M^-1)_ii >= 1/M_ii`` holds with equality for a diagonal M): the plan is returned at
   once, status ``optimal``.
2. :func:`run_candidate_methods` -- otherwise (Rule 2, another pose count, or a non-planar
   robot) the candidate methods run in turn (``exchange``, then ``relax``), each followed by
   :func:`polish_seeds`: IPOPT from every plan it gives (with the patterns' Rule-2 plan after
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
   screened search of :mod:`optdesign.solvers.auto_search` replaces this step and the next:
   a relaxation bound cached per model, then stages of L-BFGS-B local searches from random
   starts and perturbed winners, the best polished by IPOPT; ``effort`` sets the stages.
3. :func:`random_restarts` -- a few random NLP starts when no joint is narrow.
4. :func:`pick_winner` -- the best plan wins and is certified against the tightest bound
   known (Hadamard, every relaxation's bound: each is valid for every plan of m poses,
   whichever criterion its run optimised). Every efficiency in ``info`` is restated against
   that same bound. ``info`` names the sub-method that produced the winner and every
   sub-method's value and time.

Each step takes the read-only :class:`_Context` and the :class:`Search` so far and returns
a new :class:`Search`. Candidate methods are reached through the registry only.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np

from .. import criteria
from .._progress import note
from .._validation import AnyOf, Bool, Constraint, Instance, Int, NoneOr, Options, Real, Settings, Subset
from ..criteria import Bounds, Criterion
from ..errors import InvalidInputError
from ..evaluation import evaluate
from ..models import KinematicModel
from ..plan import Plan
from ..result import CONVERGED, OPTIMAL, Result
from .base import Method, Problem
from .leaves import LEAF_METHODS
from .multistart import best_result
from .feasibility import feasible_rows, random_start
from .nlp.engine import get_engine
from .nlp.runs import Start
from .auto_search import (EFFORT_NAMES, STAGES, Search, _Context, certify, polish_seeds,
                          refine, screenable, screened_search, screens, start_bound, tighten)
from .leaves import leaf_method
from .seeds import (call_method, initial_seeds, method_seeds, narrow_joints, pattern_seeds,
                    wide_joint_variants)

__all__ = ["AutoMethod", "AutoSettings", "default_sub_options", "narrow_joints",
           "wide_joint_variants"]

_WHERE = "method 'auto'"
#: Random NLP starts after the candidate methods when no joint is narrower than pi.
_EXTRA_STARTS = 2
Seed = tuple[str, np.ndarray]


@dataclass(frozen=True)
class AutoSettings(Settings):
    """Options of the ``auto`` method, with their defaults (the only ones).

    Attributes
    ----------
    methods : tuple of str, default ("exchange", "relax")
        Candidate methods whose plans seed the NLP.
    effort : int in 0..3 or {"fast", "default", "thorough", "exhaustive"}, default 1
        How much search, which alone decides the plan for a given seed (the time budget
        only caps it). Without joints narrower than pi: the stages of :data:`STAGES` run
        (random starts, then restarts from perturbed winners, screened by L-BFGS-B, the best
        polished by IPOPT), and the relaxation that certifies the bound is refined as
        :data:`BOUND_OPTIONS` says (a looser bound is stated with its KW gap). Under Rule 2:
        the default number of wide-joint variants (0, 1, 2, 4), and the same stages after
        the candidate methods, their best plan the first seed (:func:`~.auto_search.refine`).
    n_variants : int, optional
        Per seed, NLP starts that keep the seed's narrow joints (range < pi) and redraw its
        wide ones: see :func:`~optdesign.solvers.seeds.wide_joint_variants` (default by
        ``effort``).
    n_starts : int, optional
        Extra random NLP starts after the seeded polish (default: 0 under Rule 2, 2 when no
        joint that moves M is narrower than pi; at least 1 when nothing else ran).
    time_budget : float or None, default None
        A cap, seconds: no new step of the search starts after it (the certificate of the
        asked criterion and one local search always run). A result the cap cut short has
        status ``user_limit``. None: the effort decides alone.
    max_time : float, optional
        Hard limit, seconds: no new NLP run starts after this and a running one is stopped
        (status ``user_limit``).
    max_iter, tol
        IPOPT settings of the polish.
    initial : Plan or array (m, n), optional
        A plan to start from (e.g. the last plan of a fewest-poses sweep): cut or repeated
        to m poses and polished first, like the pattern's seeds.
    cross_criterion : bool, default True
        For A, also seed the NLP with the first candidate method's D-optimal plan (the
        candidate-method pipeline; the screened search does not use it).
    exchange_options, relax_options : dict, optional
        Passed to those methods (default: :func:`default_sub_options`).
    """

    CONSTRAINTS: ClassVar[dict[str, Constraint]] = {
        "methods": NoneOr(Subset(tuple(LEAF_METHODS), min_size=0)),
        "n_starts": NoneOr(Int(0, None)),
        "n_variants": NoneOr(Int(0, None)),
        "effort": AnyOf(Int(0, len(STAGES) - 1), Options(*EFFORT_NAMES)),
        "max_time": NoneOr(Real(0, None, closed="neither")),
        "time_budget": NoneOr(Real(0, None, closed="neither")),
        "max_iter": Int(1, None),
        "tol": Real(0, None, closed="neither"),
        "cross_criterion": Bool(),
        "exchange_options": NoneOr(Instance(dict, what="a dict of options")),
        "relax_options": NoneOr(Instance(dict, what="a dict of options")),
        "initial": NoneOr(Instance(Plan, np.ndarray, list, tuple, dict,
                                   what="a plan, an (m, n) array, or a list or dict of them")),
    }

    methods: tuple[str, ...] = ("exchange", "relax")
    n_starts: int | None = None
    n_variants: int | None = None
    effort: int | str = 1
    max_time: float | None = None
    time_budget: float | None = None
    max_iter: int = 300
    tol: float = 1e-10
    cross_criterion: bool = True
    exchange_options: dict[str, Any] | None = None
    relax_options: dict[str, Any] | None = None
    initial: Any = None


def default_sub_options(name: str, model: KinematicModel, free: np.ndarray | None = None
                        ) -> dict[str, Any]:
    """Options auto gives a candidate method when the user gives none.

    Under Rule 2 (some joint range narrower than pi) the optimum puts the narrow
    joints at their limits, so candidates at the limit vertices are the ones that
    matter, and the NLP polish supplies the continuous values of the wide joints:
    exchange over a vertex candidate set with two starts finds the paper robot's
    tightened-limit optimum in a fraction of the time of the methods' defaults. The
    relaxation then runs on the full candidate set (grid, vertices, random), which the
    vertex set misses on the tightest ladder cases (x0.3, D: 0.969 -> 0.980).
    Otherwise the method's defaults apply, less its own continuous polish (auto's NLP
    polishes the plan anyway) and with four exchange starts, at the same or better
    efficiency in about half the time on a UR5.
    """
    if name not in ("exchange", "relax"):
        return {}
    if narrow_joints(model, free).any() and name == "exchange":
        return {"candidates": ("vertices",), "starts": 2}
    return {"polish": False, "starts": 4}


def _summary(model: KinematicModel, res: Result | None, secs: float, err: str | None) -> dict[str, Any]:
    d: dict[str, Any] = {"seconds": round(secs, 6), "error": err,
                         "status": None if res is None else res.status}
    ev = None if res is None else res.evaluation
    if ev is None and res is not None and res.plan is not None:
        try:
            ev = evaluate(model, res.plan, res.bounds)
        except InvalidInputError:
            ev = None
    if ev is not None:
        d.update(log_det=ev.log_det, a_value=ev.a_value, d_efficiency=ev.d_efficiency,
                 a_efficiency=ev.a_efficiency)
    if res is not None and "kw_gap" in res.info:
        d["kw_gap"] = float(res.info["kw_gap"])
    return d


def certificate_gap(sub: dict[str, Any], criterion: Criterion, in_cell: bool = False
                    ) -> tuple[dict[str, Any], str]:
    """(info entries, a sentence) for the KW gap that certifies the relaxation bound.

    The smallest gap of the candidate methods run for the asked criterion (keys without a
    ``[criterion]`` suffix): their certificate is the relaxation bound of the result, over
    the joint box, or over the sampled feasible poses of a cell (``in_cell``).
    """
    gaps = [v["kw_gap"] for k, v in sub.items() if "[" not in k and "kw_gap" in v]
    if not gaps:
        return {}, ""
    gap = float(min(gaps))
    over = "the sampled feasible poses of the cell" if in_cell else "the joint box"
    return ({"kw_gap": gap},
            f" Relaxation bound certified to a KW gap of {gap:.1e} over {over} (local search).")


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


def _calls(ctx: _Context) -> list[tuple[str, Criterion]]:
    """(method, criterion) pairs in the order they run."""
    names = [n for n in ctx.settings.methods if n not in ("auto", "nlp", "pattern")]
    calls = [(n, ctx.criterion) for n in names]
    if ctx.criterion is not criteria.D and ctx.settings.cross_criterion and calls:
        # D-optimal plans are good A seeds (and D designs are the cheaper, sturdier search).
        calls.insert(0, (calls[0][0], criteria.D))
    return calls


def _skip_reason(ctx: _Context, search: Search, i: int, name: str, crit: Criterion) -> str | None:
    """Why the i-th candidate method is not run (None: run it)."""
    elapsed = time.perf_counter() - ctx.t_start
    # The budget never skips the last chance of a certificate: without a bound for the asked
    # criterion the result could not say how far it is from the best plan.
    uncertified = not search.certified and crit is ctx.criterion
    if i > 0 and (ctx.capped() or search.stopped) and not uncertified:
        budget = ctx.settings.time_budget
        of = "" if budget is None else f" of {float(budget):g} s"
        return f"time budget ({elapsed:.2f} s{of} used)"
    if search.done:
        return "the bound is already reached"
    if name == "relax" and search.relaxed_by is not None and not ctx.narrow:
        # A candidate method already solved the relaxation and gave its bound: running the
        # relaxation again would cost as much for a rounded plan we already have.
        return f"relaxation bound already known (from {search.relaxed_by})"
    return None


def _sub_options(ctx: _Context, name: str) -> dict[str, Any]:
    user = getattr(ctx.settings, f"{name}_options", None)
    return dict(user) if user is not None else default_sub_options(name, ctx.model, ctx.free)


def run_candidate_methods(ctx: _Context, search: Search) -> Search:
    """Step 2: each candidate method in turn, its plans polished at once (:func:`polish_seeds`)."""
    for i, (name, crit) in enumerate(_calls(ctx)):
        key = name if crit is ctx.criterion else f"{name}[{crit.name}]"
        why = _skip_reason(ctx, search, i, name, crit)
        if why is not None and why.startswith("time budget"):
            search = replace(search, stopped=True)      # the cap cut work the effort asked for
        if why is not None:
            search = search.with_sub(key, {"seconds": 0.0, "error": None, "status": None,
                                           "skipped": why})
            continue
        res, secs, err = call_method(name, ctx.problem.derived(poses=ctx.m, criterion=crit),
                                     _sub_options(ctx, name))
        search = search.with_sub(key, _summary(ctx.model, res, secs, err))
        if res is None:
            continue
        # Every relaxation bound is valid for every plan of m poses, whatever criterion its
        # run optimised: all of them tighten the certificate of every efficiency reported.
        search = replace(search, bounds=criteria.tightest(search.bounds, res.bounds))
        if crit is ctx.criterion and res.bounds is not None:
            search = replace(search, certified=True)
            if res.plan is not None and _relaxation_tightens(ctx, res.bounds):
                search = replace(search, relaxed_by=key)
        new = tuple((lab if crit is ctx.criterion else lab.replace(name, key, 1), q)
                    for lab, q in method_seeds(name, res, ctx.model, ctx.m))
        search = polish_seeds(ctx, replace(search, seeds=search.seeds + new), new + search.pending)
        search = replace(search, pending=())
    return search


def _relaxation_tightens(ctx: _Context, b: Bounds) -> bool:
    """Whether a method's result bound holds a relaxation component tighter than the model's
    closed form (then the relaxation need not run again). Under a prior the relaxation with
    ``M0`` fixed runs for each method that asks for it."""
    if ctx.prior is not None:
        return False
    closed = ctx.problem.closed_form_bounds(ctx.m)
    return any(b.value(n) is not None and (closed is None or closed.value(n) != b.value(n))
               for n in ("D", "A", *b.linear_min))


def random_restarts(ctx: _Context, search: Search) -> Search:
    """Step 3: random NLP starts, cheap insurance against a candidate set too coarse.

    Without narrow joints the NLP landscape is benign (on the paper robot every random start
    reaches the optimum), so a couple of random starts suffice; under Rule 2 none (the
    vertex pattern matters, and random starts miss it); at least one when nothing else ran.
    """
    n = ctx.settings.n_starts
    if n is None:
        n = 0 if ctx.narrow else _EXTRA_STARTS
    if search.done or not (n or not search.runs):
        return search
    if search.runs and ctx.capped():
        return replace(search, stopped=True)     # the budget cuts the restarts asked for
    cold = tuple(Start(random_start(ctx.model, ctx.m, search.rng), f"random[{i}]", "cold")
                 for i in range(max(1, int(n))))
    return polish_seeds(ctx, search, (), cold)


def _restated(model: KinematicModel, summary: dict[str, Any], bounds: Bounds | None) -> dict[str, Any]:
    """A sub-method summary with its efficiencies against the final bounds."""
    if "log_det" not in summary:
        return summary
    p = model.n_params
    return {**summary, "d_efficiency": criteria.D.efficiency(summary["log_det"], bounds, p),
            "a_efficiency": criteria.A.efficiency(summary["a_value"], bounds, p)}


def pick_winner(ctx: _Context, search: Search) -> Result:
    """Step 4: the best plan among all runs and unpolished seeds, certified and named."""
    model = ctx.model
    sub = {k: _restated(model, v, search.bounds) for k, v in search.sub}
    sub["nlp"] = {"seconds": round(search.nlp_seconds, 6), "n_runs": len(search.runs),
                  "runs": [r.summary() for r in search.runs]}
    extra = [(f"{label} (unpolished)", q, CONVERGED) for label, q in search.seeds]
    res = best_result(model, list(search.runs), ctx.criterion, search.bounds, "auto",
                      ctx.t_start, {"sub_methods": sub}, search.stopped, extra, prior=ctx.prior)
    best = str(res.info.get("best_start", ""))
    if best.endswith(" (unpolished)"):
        winner = {"method": best[: -len(" (unpolished)")]}
    elif str(res.info.get("ipopt_status", "")).startswith("not run"):
        winner = {"method": best}     # the seed already reached the bound as it was
    else:
        winner = {"method": "nlp", "seed": best}
    info = dict(res.info)
    info.pop("runs", None)    # already under sub_methods.nlp
    info["winner"] = winner
    if winner["method"] != "nlp":
        src, said = winner["method"], f"the {winner['method']} plan"
    else:
        src = f"nlp<-{best}" if best else "nlp"
        said = f"IPOPT polish of the {best} seed" if best else "IPOPT polish"
    plan = None if res.plan is None else res.plan.replace(source=f"auto:{src}")
    gap_info, gap_said = certificate_gap(sub, ctx.criterion, ctx.model.cell is not None)
    info.update(gap_info)
    return replace(res, plan=plan, info=info, solve_time_s=time.perf_counter() - ctx.t_start,
                   message=f"{res.message}{'' if plan is None else f' Best plan: {said}.'}{gap_said}")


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
