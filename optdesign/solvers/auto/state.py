"""The state of an ``auto`` search and the steps both of its strategies share.

:class:`_Context` (what every step reads) and :class:`Search` (the search so far, each step
returns a new one); :func:`polish_seeds` (IPOPT from seeds), which both the candidate-method
strategy (:mod:`.methods`) and the screened search (:mod:`.screened`) end their steps with;
:func:`pick_winner`, the last step of both: the best plan, certified and named.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ... import criteria
from ...criteria import Bounds, Criterion
from ...errors import InvalidInputError
from ...evaluation import evaluate
from ...models import KinematicModel
from ...result import CONVERGED, Result
from ..base import Problem
from ..multistart import best_result
from ..nlp.runs import RunRecord, Start, polish
from ..relax_cache import PendingRelaxation
from ..seeds import wide_joint_variants

__all__ = ["Search", "polish_seeds", "pick_winner", "certificate_gap", "summary", "DEFAULT_METHODS",
           "EFFORT_NAMES"]

Seed = tuple[str, np.ndarray]
#: The candidate methods auto runs by default (the screened search replaces them).
DEFAULT_METHODS = ("exchange", "relax")
#: The named effort levels.
EFFORT_NAMES = {"fast": 0, "default": 1, "thorough": 2, "exhaustive": 3}


@dataclass(frozen=True)
class _Context:
    """What every step reads: the problem, the settings and facts derived from them once."""

    problem: Problem
    settings: Any                             # AutoSettings
    m: int
    free: np.ndarray
    narrow: bool
    t_start: float
    deadline: float | None                    # max_time: a running NLP run is stopped
    effort: int = 1
    cap: float | None = None                  # time_budget: no new step starts after it
    bound: PendingRelaxation | None = None    # the screened search's bound, started early

    @property
    def model(self) -> KinematicModel:
        return self.problem.model

    @property
    def criterion(self) -> Criterion:
        return self.problem.criterion

    @property
    def seed(self) -> int | None:
        return self.problem.seed

    @property
    def prior(self) -> np.ndarray | None:
        """``M0`` (SI): measured poses, tolerances; None without a prior."""
        return self.problem.prior

    def capped(self) -> bool:
        """Whether the time budget is spent (no new step may start)."""
        return self.cap is not None and time.perf_counter() > self.cap

    def nlp_deadline(self) -> float | None:
        """When the NLP must stop: the earlier of the hard limit and the budget."""
        ends = [t for t in (self.deadline, self.cap) if t is not None]
        return min(ends) if ends else None

    @property
    def n_variants(self) -> int:
        n = self.settings.n_variants
        return (0, 1, 2, 4)[self.effort] if n is None else int(n)



@dataclass(frozen=True)
class Search:
    """The search so far; each step returns a new one.

    ``bounds`` is the tightest bound known for every criterion; ``certified`` says whether the
    asked criterion's bound comes from the model or from a run for that criterion (a
    cross-criterion run's bound for it is valid but loose).
    """

    bounds: Bounds | None
    certified: bool
    rng: np.random.Generator
    pending: tuple[Seed, ...] = ()            # pattern seeds, polished after the first method
    seeds: tuple[Seed, ...] = ()
    runs: tuple[RunRecord, ...] = ()
    sub: tuple[tuple[str, dict[str, Any]], ...] = ()
    done: bool = False                        # a plan reached the bound: nothing more to run
    stopped: bool = False                     # the hard time limit stopped the NLP
    nlp_seconds: float = 0.0
    relaxed_by: str | None = None
    winner: Result | None = None              # set when the pattern is already optimal

    def with_sub(self, key: str, summary: dict[str, Any]) -> "Search":
        return replace(self, sub=self.sub + ((key, summary),))


def polish_seeds(ctx: _Context, search: Search, new: tuple[Seed, ...],
                 cold: tuple[Start, ...] = ()) -> Search:
    """IPOPT from new seeds (warm), their wide-joint variants and ``cold`` starts."""
    if not new and not cold:
        return search
    s = ctx.settings
    starts = [Start(q, label, "warm") for label, q in new]
    starts += [Start(q, label, "cold") for label, q in
               wide_joint_variants(ctx.model, list(new), ctx.n_variants, search.rng, ctx.free)]
    starts += list(cold)
    t0 = time.perf_counter()
    got, stop = polish(ctx.model, starts, ctx.criterion, tol=float(s.tol), max_iter=int(s.max_iter),
                       bounds=search.bounds, stop_at_bound=True, deadline=ctx.nlp_deadline(),
                       prior=ctx.prior)
    p = ctx.model.n_params
    done = stop or any(ctx.criterion.reaches(r.value, search.bounds, p) for r in got)
    return replace(search, runs=search.runs + tuple(got), done=search.done or done,
                   stopped=search.stopped or stop,
                   nlp_seconds=search.nlp_seconds + time.perf_counter() - t0)


def summary(model: KinematicModel, res: Result | None, secs: float, err: str | None) -> dict[str, Any]:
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
