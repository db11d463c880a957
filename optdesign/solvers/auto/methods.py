"""The candidate-method strategy of ``auto``: exchange and relax seed the NLP.

Under Rule 2 (a joint narrower than pi), with a prior, a cell, a task criterion or methods
the user names, the candidate methods run in turn (:func:`run_candidate_methods`), each
followed by IPOPT from every plan it gives (:func:`~.state.polish_seeds`), then a few random
NLP starts when no joint is narrow (:func:`random_restarts`). The options each method gets
by default: :func:`default_sub_options`.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from ... import criteria
from ...criteria import Bounds, Criterion
from ...models import KinematicModel
from ..feasibility import random_start
from ..nlp.runs import Start
from ..seeds import call_method, method_seeds, narrow_joints
from .state import Search, _Context, polish_seeds, summary

__all__ = ["default_sub_options", "run_candidate_methods", "random_restarts"]

#: Random NLP starts after the candidate methods when no joint is narrower than pi.
_EXTRA_STARTS = 2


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
    """Step 2: each candidate method in turn, its plans polished at once (:func:`~.state.polish_seeds`)."""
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
        search = search.with_sub(key, summary(ctx.model, res, secs, err))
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
