"""The screened search: ``auto``'s strategy for arms without narrow joints.

When no joint that moves M is narrower than pi (no prior, no cell, D or A, the default
methods: :func:`screens`), this replaces the candidate methods:

* :func:`certify` -- the relaxation bound, computed once per model and effort and restated
  for every pose count (:mod:`optdesign.solvers.relax_cache`), started beside the search
  (:func:`start_bound`) and tightened by an earlier run's background relaxation
  (:func:`tighten`);
* :func:`screened_search` -- stages of random starts and restarts from perturbed winners,
  each a cheap L-BFGS-B local search (:mod:`optdesign.solvers.screen`), the best plans of
  each stage polished by IPOPT.

The effort level (``AutoSettings.effort``) decides how many stages run and how tight the
bound is; the time budget only caps the work. Under Rule 2 the same stages follow the
candidate methods (:func:`refine`).
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from ... import criteria
from ...criteria import Criterion
from ...errors import OptdesignError
from ...models import KinematicModel
from ...result import CONVERGED
from ..feasibility import random_start
from ..nlp.engine import get_engine
from ..nlp.runs import Start
from ..relax_cache import PendingRelaxation, relaxation_alongside, relaxation_design
from ..screen import Screened, perturbed, screen
from .state import DEFAULT_METHODS, Search, _Context, polish_seeds

__all__ = ["STAGES", "BOUND_OPTIONS", "screens", "screenable", "start_bound", "certify",
           "screened_search", "tighten", "refine"]

#: The stages of the screened search (wide joints only): (random starts, restarts from
#: perturbed winners) of each; effort e runs stages 0..e, so more effort only adds work.
STAGES = ((8, 16), (8, 56), (16, 96), (32, 192))
#: The stages under Rule 2 (:func:`refine`, after the candidate methods). There the local
#: optima differ by which limit vertices several poses take at once, and an iterated search
#: from the methods' best plan that redraws two poses and runs 40 iterations stayed in that
#: plan's basin at every effort (random tight-limit chains, ``optdesign.bench.tight_chains``:
#: 0.995-0.999 of the best plan of an independent multistart). So: more restarts, 2-4 poses
#: redrawn, restarts run to convergence, and four chains from distinct starts.
RULE2_STAGES = ((8, 24), (8, 160), (16, 320), (32, 640))
#: Under Rule 2, a restart redraws RULE2_REDRAW_MIN..RULE2_REDRAW poses of its chain's plan.
RULE2_REDRAW_MIN, RULE2_REDRAW = 2, 4
#: Under Rule 2, L-BFGS-B iterations of a restart (redrawn poses move far).
RULE2_RESTART_ITER = 200
#: Under Rule 2, plans the restarts perturb: the best of each of the best distinct starts.
RULE2_CHAINS = 4
#: Plans the restarts perturb (the best distinct local optima found so far).
CHAINS = 1
#: L-BFGS-B iterations of a restart (it starts near a local optimum: most poses stay put;
#: 40 finds the same plans as 200 on UR5 and Puma 560 at 12 poses, in less time).
RESTART_ITER = 40
#: IPOPT polishes of the best screened plans, per stage.
POLISH_PER_STAGE = 2
#: Candidate options of the relaxation that certifies the bound, by effort: one round of
#: moving the support (the cheap part of the box refinement, KW gap ~1e-3) by default; at
#: the highest, rounds until a KW gap of 3e-5 over the box (at most 12: UR5, Puma 560 and
#: IRB 120 end at 2e-5 - 1e-4 in 10-20 s), so that the bound is within 1e-4 of the
#: approximate optimum. Below the highest effort that one is computed in the background
#: for the runs after (:func:`tighten`).
BOUND_OPTIONS: tuple[dict[str, Any], ...] = (
    {"box_rounds": 1, "n_candidates": 500, "box_starts": 4, "starts": 1},
    {"box_rounds": 1, "n_candidates": 1000, "starts": 1},
    {"box_rounds": 2, "starts": 1},
    {"starts": 1, "kw_gap": 3e-5, "box_rounds": 12})


def screenable(model: KinematicModel, criterion: Criterion, settings: Any,
               prior: np.ndarray | None) -> bool:
    """What :func:`screens` asks beyond the joints: no prior, no measuring cell, the D or A
    criterion and the default candidate methods."""
    s = settings
    return (prior is None and model.cell is None
            and criterion.name in ("D", "A") and getattr(criterion, "W", None) is None
            and tuple(s.methods) == DEFAULT_METHODS and s.exchange_options is None
            and s.relax_options is None)


def screens(ctx: _Context) -> bool:
    """Whether the screened search runs: no joint narrower than pi (of those that move M) and
    :func:`screenable` (else the method pipeline)."""
    return not ctx.narrow and screenable(ctx.model, ctx.criterion, ctx.settings, ctx.prior)


def start_bound(model: KinematicModel, m: int, criterion: Criterion, effort: int) -> PendingRelaxation:
    """The relaxation bound of :func:`certify`, started beside the search: read from the cache,
    or computed in a forked process on a spare core while the search runs (a first run on a
    robot then takes the longer of the two, not their sum), or when :func:`certify` asks."""
    return relaxation_alongside(model, m, criterion, BOUND_OPTIONS[effort])


def certify(ctx: _Context, search: Search, pending: PendingRelaxation | None = None) -> Search:
    """The relaxation bound for the asked criterion (its run certifies the other criterion's
    bound too), cached per model and effort: one relaxation serves every pose count. Runs
    whatever the budget (without it the result could not state its efficiency). ``pending``:
    the computation :func:`start_bound` started (its wait is the seconds stated)."""
    t0 = time.perf_counter()
    alongside = pending is not None and pending.alongside
    try:
        rel, cached = (pending.result() if pending is not None else
                       relaxation_design(ctx.model, ctx.m, ctx.criterion, BOUND_OPTIONS[ctx.effort]))
    except (OptdesignError, ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
        return search.with_sub("relax", {"seconds": round(time.perf_counter() - t0, 6),
                                         "error": f"{type(e).__name__}: {e}", "status": None})
    search = replace(search, bounds=criteria.tightest(search.bounds, rel.bounds_for(ctx.m)),
                     certified=True, relaxed_by="relax")
    return search.with_sub("relax", {"seconds": round(time.perf_counter() - t0, 6), "error": None,
                                     "status": CONVERGED, "cached": cached, "kw_gap": rel.kw_gap,
                                     "alongside": alongside})


def tighten(ctx: _Context, search: Search) -> Search:
    """The result reported against the tight bound (the highest effort's relaxation) when an
    earlier run's background process stored it; else that process is started for the runs
    after this one. The search is done by now, so its plan depends on the effort alone."""
    from .. import relax_cache

    tight = BOUND_OPTIONS[-1]
    if ctx.effort >= len(BOUND_OPTIONS) - 1 or not search.certified:
        return search
    rel = relax_cache.cached_relaxation(ctx.model, ctx.criterion, tight)
    if rel is None:
        relax_cache.start_background(ctx.model, ctx.m, ctx.criterion, tight)
        return search
    bounds = criteria.tightest(search.bounds, rel.bounds_for(ctx.m))
    if ctx.criterion.bound_of(bounds) == ctx.criterion.bound_of(search.bounds):
        return search                   # not tighter: the effort's own certificate stands
    return replace(search, bounds=bounds).with_sub(
        "relax_tight", {"seconds": 0.0, "error": None, "status": CONVERGED, "cached": True,
                        "kw_gap": rel.kw_gap})


def refine(ctx: _Context, search: Search) -> Search:
    """The screened search's stages after the candidate methods (arms with narrow joints,
    where it does not replace them): random starts and restarts from perturbed winners, the
    methods' and patterns' plans entering as its first seeds, so that more effort visits more
    basins. Not with a measuring cell (the local searches do not see its
    constraints). The search so far is unchanged; what it adds can only win."""
    if (not search.seeds or search.done or search.stopped or ctx.capped()
            or ctx.model.cell is not None):
        return search
    # The methods' plans (the same at every effort), not the NLP's best (which depends on the
    # effort's variants): a higher effort then repeats this work and adds to it.
    return screened_search(ctx, replace(search, pending=search.seeds))


def _best_unpolished(pool: list[Screened], polished: set[str], n: int, criterion: Criterion
                     ) -> list[Screened]:
    left = sorted((r for r in pool if r.label not in polished),
                  key=lambda r: -criterion.score(r.value))
    return left[:n]


def _distinct_best(pool: list[Screened], n: int, criterion: Criterion) -> list[Screened]:
    """The best plan of each of the n best starts (a start and the restarts descending from
    it share its label's first part): chains on plans of one start search one basin."""
    out: dict[str, Screened] = {}
    for r in sorted(pool, key=lambda r: -criterion.score(r.value)):
        if len(out) == n:
            break
        out.setdefault(r.label.split("~")[0], r)
    return list(out.values())


def _stage_starts(ctx: _Context, search: Search, stage: int, rng: np.random.Generator
                  ) -> list[tuple[str, np.ndarray]]:
    n_rand = (RULE2_STAGES if ctx.narrow else STAGES)[stage][0]
    starts = list(search.pending) if stage == 0 else []
    return starts + [(f"random[{stage}.{i}]", random_start(ctx.model, ctx.m, rng))
                     for i in range(n_rand)]


def _restarts(ctx: _Context, eng: Any, chains: list[Screened], stage: int, rng: np.random.Generator
              ) -> tuple[list[Screened], list[Screened], bool]:
    """The stage's restarts from perturbed winners (an iterated local search on each chain:
    a restart that improves on its chain's plan replaces it). Returns (chains, runs, cut)."""
    runs: list[Screened] = []
    n_restarts = (RULE2_STAGES if ctx.narrow else STAGES)[stage][1]
    for i in range(n_restarts):
        j = i % len(chains)
        redraw = int(rng.integers(RULE2_REDRAW_MIN, RULE2_REDRAW + 1)) if ctx.narrow else 2
        x = perturbed(ctx.model, chains[j].q, rng, eng.free_joints, redraw=redraw)
        label = f"{chains[j].label.split('~')[0]}~restart[{stage}.{i}]"
        got, cut = screen(ctx.model, [(label, x)], ctx.criterion, eng,
                          max_iter=RULE2_RESTART_ITER if ctx.narrow else RESTART_ITER,
                          deadline=ctx.nlp_deadline())
        if cut:
            return chains, runs, True
        runs += got
        if got and ctx.criterion.is_better(got[0].value, chains[j].value):
            chains[j] = got[0]
    return chains, runs, False


def screened_search(ctx: _Context, search: Search) -> Search:
    """Stages 0..effort: random starts (stage 0 also the user's and the patterns' seeds), then
    restarts from perturbed winners, each run a cheap L-BFGS-B local search; after each stage
    IPOPT polishes the best plans not polished yet.

    Each stage draws from its own random stream, so a higher effort repeats the lower one's
    work exactly and adds to it: its plan is never worse. The budget stops the stages (the
    first local search always runs); the result then says ``user_limit``.
    """
    model, m, crit = ctx.model, ctx.m, ctx.criterion
    eng = get_engine(model, m, crit, ctx.prior, compile_now=True)   # refine runs it with a prior
    streams = np.random.SeedSequence(ctx.seed).spawn(len(STAGES))
    pool: list[Screened] = []
    chains: list[Screened] = []
    polished: set[str] = set()
    t0 = time.perf_counter()
    stages = 0
    for stage in range(ctx.effort + 1):
        if search.done or search.stopped:
            break
        if pool and ctx.capped():
            search = replace(search, stopped=True)
            break
        rng = np.random.default_rng(streams[stage])
        starts = _stage_starts(ctx, search, stage, rng)
        got: list[Screened] = []
        if not pool:      # one local search always runs
            got, _ = screen(model, starts[:1], crit, eng, deadline=ctx.deadline)
            starts = starts[1:]
        more, cut = screen(model, starts, crit, eng, deadline=ctx.nlp_deadline())
        got += more
        chains = (_distinct_best(chains + got, RULE2_CHAINS, crit) if ctx.narrow
                  else _best_unpolished(chains + got, set(), CHAINS, crit))
        if not cut and chains:
            chains, runs, cut = _restarts(ctx, eng, chains, stage, rng)
            got += runs
        pool += got
        stages += 1
        best = _best_unpolished(pool, polished, POLISH_PER_STAGE, crit)
        polished |= {r.label for r in best}
        search = replace(search, stopped=search.stopped or cut,
                         seeds=search.seeds + tuple((f"{r.label}~lbfgs", r.q) for r in best))
        if best and not ctx.capped():
            search = polish_seeds(ctx, search, (), tuple(Start(r.q, f"{r.label}~lbfgs", "warm")
                                                         for r in best))
        elif best:
            search = replace(search, stopped=True)
    summary = {"seconds": round(time.perf_counter() - t0, 6), "error": None, "status": None,
               "n_runs": len(pool), "stages": stages}
    return replace(search.with_sub("screen", summary), pending=())
