"""The ``auto`` strategy: the provably optimal pattern when there is one, else exchange + NLP.

1. The seed paper's geometric patterns (planar chains): when a pattern satisfies
   eq. (4) inside the joint limits with the requested number of poses, its
   information matrix is diagonal, so it reaches Hadamard's bound for D *and*
   for A (``(M^-1)_ii >= 1/M_ii`` holds with equality for a diagonal M): the
   plan is returned at once, status ``optimal``.
2. Otherwise (Rule 2, another pose count, or a non-planar robot) the
   candidate methods run in turn (``exchange``, then ``relax``, when they are
   in this build), and IPOPT polishes every plan each gives (with the
   patterns' Rule-2 plan after the first), plus variants of them with the
   wide joints redrawn. Under Rule 2 the optimum puts the narrow joints at their limits,
   which makes the problem combinatorial over limit vertices: the exchange
   searches those combinations (on vertex candidates, by default), the NLP
   then moves the wide joints (and any narrow joint that should leave its
   limit) continuously. For A, the exchange's D-optimal plan is polished too
   (D-optimal plans are good A seeds). The search stops as soon as a plan
   reaches the certified bound; a further candidate method starts only while
   less than half of ``time_budget`` is spent, and the relaxation is skipped
   when an earlier method already certified a relaxation bound.
3. The best plan wins and is certified against the tightest bound known
   (Hadamard, the relaxation's bound). ``info`` names the sub-method that
   produced the winner and every sub-method's value and time.

Sub-methods are reached through the registry only, so this module works with
whatever subset of them the build holds.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np

from ..errors import InvalidInputError
from ..evaluation import evaluate
from ..models import KinematicModel
from ..plan import Plan
from ..result import CONVERGED, OPTIMAL, Result
from . import Method, Problem
from ._common import (call_method, default_pose_count, model_bounds, reaches_bound,
                      tightest_bounds)
from .nlp import (RunRecord, Start, check_pose_count, get_engine, method_seeds, pattern_seeds,
                  polish, result_from_runs)

__all__ = ["AutoMethod", "wide_joint_variants", "default_sub_options", "narrow_joints"]

_DEFAULTS: dict[str, Any] = {
    "methods": ("exchange", "relax"),
    "n_starts": None,
    "n_variants": 1,
    "max_time": None,
    "time_budget": 1.0,
    "max_iter": 300,
    "tol": 1e-10,
    "cross_criterion": True,
    "exchange_options": None,
    "relax_options": None,
}

#: Random NLP starts when no candidate method is in this build (so that auto still searches).
_FALLBACK_STARTS = 8
#: Random NLP starts after the candidate methods when no joint is narrower than pi.
_EXTRA_STARTS = 2


def _summary(model: KinematicModel, res: Result | None, secs: float, err: str | None,
             criterion: str) -> dict[str, Any]:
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
    return d


def wide_joint_variants(model: KinematicModel, seeds: list[tuple[str, np.ndarray]], per_seed: int,
                        rng: np.random.Generator, criterion: str = "D") -> list[Start]:
    """Starts that keep each seed's narrow joints and redraw its wide joints uniformly.

    Under Rule 2 the hard, combinatorial part of the problem is which limit each
    narrow joint (range < pi) sits at in each pose; a candidate method usually
    gets that right. The wide joints then take continuous values that a finite
    candidate set only approximates, and polishing from the candidate values can
    stay in the basin those values fall in. Redrawing the wide joints (the joints
    that do not move M are left alone) and polishing again samples the basins
    that share the seed's vertex pattern, at the cost of one NLP run each.
    Variants are interleaved over seeds (all seeds' first variant, then the second).
    """
    lo, hi = np.asarray(model.lower, dtype=float), np.asarray(model.upper, dtype=float)
    wide = hi - lo >= np.pi
    if seeds and wide.any():
        wide &= ~get_engine(model, seeds[0][1].shape[0], criterion).free_joints
    if not wide.any() or per_seed <= 0:
        return []
    out = []
    for i in range(per_seed):
        for label, q in seeds:
            x = np.array(q, dtype=float)
            x[:, wide] = rng.uniform(lo[wide], hi[wide], size=(x.shape[0], int(wide.sum())))
            out.append(Start(x, f"{label}~wide[{i}]", "cold"))
    return out


def narrow_joints(model: KinematicModel, free: np.ndarray | None = None) -> np.ndarray:
    """Joints with a range narrower than pi that move M (``free`` marks those that do not)."""
    narrow = np.asarray(model.upper, dtype=float) - np.asarray(model.lower, dtype=float) < np.pi
    if free is not None:
        narrow &= ~np.asarray(free, dtype=bool)
    return narrow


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
    polishes the plan anyway) and with four exchange starts: on a UR5 with 20 poses
    that is 3.8 s instead of 7.1 s, at the same or better efficiency.
    """
    if name not in ("exchange", "relax"):
        return {}
    if narrow_joints(model, free).any() and name == "exchange":
        return {"candidates": ("vertices",), "starts": 2}
    return {"polish": False, "starts": 4}


class AutoMethod(Method):
    """Pattern if provably optimal; otherwise exchange + relaxation + IPOPT polish; best wins.

    Options (``design(..., method="auto", **options)``)
    ------------------------------------------------------
    methods : tuple of str, default ("exchange", "relax")
        Candidate methods whose plans seed the NLP (skipped when not in this build).
    n_variants : int, default 1
        Per seed, NLP starts that keep the seed's narrow joints (range < pi) and
        redraw its wide ones: see :func:`wide_joint_variants`.
    n_starts : int, optional
        Extra random NLP starts after the seeded polish (default: 0 under Rule 2,
        2 when no joint that moves M is narrower than pi, 8 when no candidate
        method is available).
    time_budget : float or None, default 1.0
        Seconds auto aims at: the pattern, the first candidate method and the
        polish of its plans always run; a further candidate method starts only
        while less than half the budget is spent. None: run them all.
    max_time : float, optional
        Hard limit, seconds: no new NLP run starts after this (status ``user_limit``).
    max_iter, tol
        IPOPT settings of the polish.
    cross_criterion : bool, default True
        For A, also seed the NLP with the first candidate method's D-optimal plan.
    exchange_options, relax_options : dict, optional
        Passed to those methods (default: :func:`default_sub_options`). The
        relaxation is skipped when an earlier method already certified a
        relaxation bound.
    """

    name = "auto"
    modules = ("casadi",)

    @staticmethod
    def _call(name: str, model: KinematicModel, m: int, criterion: str, seed: int | None,
              opts: dict[str, Any]) -> tuple[Result | None, float, str | None]:
        """Run a candidate method with the user's options, else auto's defaults for it.

        Auto's defaults name options of those methods; if a method rejects them
        (its options changed), it runs again with its own defaults.
        """
        user = opts.get(f"{name}_options")
        if user is not None:
            return call_method(name, model, m, criterion, seed, user)
        mine = default_sub_options(name, model, get_engine(model, m, criterion).free_joints)
        res, secs, err = call_method(name, model, m, criterion, seed, mine)
        if res is None and mine and err is not None and err.startswith("InvalidInputError"):
            res, secs2, err = call_method(name, model, m, criterion, seed, {})
            secs += secs2
        return res, secs, err

    def solve(self, problem: Problem) -> Result:
        t_start = time.perf_counter()
        model, criterion, seed = problem.model, problem.criterion, problem.seed
        opts = problem.merged_options(_DEFAULTS, 'auto')
        methods = opts["methods"]
        if isinstance(methods, str) or not all(isinstance(x, str) for x in methods):
            raise InvalidInputError(f"The 'methods' parameter of the auto method must be a tuple of "
                                    f"method names. Got {methods!r} instead.")
        sub: dict[str, Any] = {}
        info: dict[str, Any] = {"sub_methods": sub}

        # 1. The patterns: provably optimal when eq. (4) holds inside the limits.
        pseeds, pat, secs, count = pattern_seeds(model, problem.poses, criterion, seed)
        m = problem.poses or count or default_pose_count(model)
        if problem.poses is None and count is not None:
            pseeds, _, _, _ = pattern_seeds(model, m, criterion, seed)
        check_pose_count(model, m)
        bounds = model_bounds(model, m)
        sub["pattern"] = {"seconds": round(secs, 6), "status": getattr(pat, "status", None)}
        plan = getattr(pat, "plan", None)
        if pat is not None and getattr(pat, "status", None) == OPTIMAL and plan is not None \
                and np.shape(getattr(plan, "q", plan))[0] == m:
            q = model.check_plan(getattr(plan, "q", plan), "auto", tol=1e-9)
            ev = evaluate(model, q, bounds)
            sub["pattern"].update(log_det=ev.log_det, a_value=ev.a_value,
                                  d_efficiency=ev.d_efficiency, a_efficiency=ev.a_efficiency)
            if reaches_bound(ev.log_det, ev.a_value, bounds, criterion, model.n_params):
                info["winner"] = {"method": "pattern"}
                return Result(Plan(q, model.joint_names, model.name, "auto:pattern"), OPTIMAL,
                              f"A geometric pattern satisfies eq. (4) inside the limits: M is "
                              f"diagonal and reaches the {bounds.source if bounds else ''} bound, "
                              f"so the plan is provably {criterion}-optimal.", self.name, criterion,
                              ev, bounds, time.perf_counter() - t_start, info)

        # 2. Candidate methods, each followed by IPOPT from the plans it gives.
        seeds: list[tuple[str, np.ndarray]] = list(pseeds)
        calls = [(name, criterion) for name in methods if name not in ("auto", "nlp", "pattern")]
        if criterion == "A" and opts["cross_criterion"] and calls:
            # D-optimal plans are good A seeds (and D designs are the cheaper, sturdier search).
            calls.insert(0, (calls[0][0], "D"))
        rng = np.random.default_rng(seed)
        narrow = bool(narrow_joints(model, get_engine(model, m, criterion).free_joints).any())
        deadline = None if opts["max_time"] is None else t_start + float(opts["max_time"])
        budget = opts["time_budget"]
        runs: list[RunRecord] = []
        state = {"stopped": False, "nlp_s": 0.0}

        def polish_batch(new: list[tuple[str, np.ndarray]], cold: list[Start] = ()) -> bool:
            """Polish new seeds (and their wide-joint variants); True once the bound is reached."""
            starts = [Start(q, label, "warm") for label, q in new]
            starts += wide_joint_variants(model, new, int(opts["n_variants"]), rng, criterion)
            starts += list(cold)
            t0 = time.perf_counter()
            got, stop = polish(model, starts, criterion, tol=float(opts["tol"]),
                               max_iter=int(opts["max_iter"]), bounds=bounds, stop_at_bound=True,
                               deadline=deadline)
            state["nlp_s"] += time.perf_counter() - t0
            state["stopped"] = state["stopped"] or stop
            runs.extend(got)
            return stop or any(reaches_bound(r.log_det, r.a_value, bounds, criterion,
                                             model.n_params) for r in got)

        # The Rule-2 plan waits for the first candidate method: when that method's plan
        # reaches the bound, polishing the Rule-2 plan would be time spent for nothing.
        pending = list(pseeds)
        done = False
        relaxed_by: str | None = None
        for i, (name, crit) in enumerate(calls):
            key = name if crit == criterion else f"{name}[{crit}]"
            if done:
                sub[key] = {"seconds": 0.0, "error": None, "status": None,
                            "skipped": "the bound is already reached"}
                continue
            elapsed = time.perf_counter() - t_start
            # The budget never skips the last chance of a certificate: without a bound for the
            # asked criterion the result could not say how far it is from the best plan.
            uncertified = bounds is None and crit == criterion
            if i > 0 and budget is not None and elapsed > 0.5 * float(budget) and not uncertified:
                sub[key] = {"seconds": 0.0, "error": None, "status": None,
                            "skipped": f"time budget ({elapsed:.2f} s of {float(budget):g} s used)"}
                continue
            if name == "relax" and relaxed_by is not None and not narrow:
                # A candidate method already solved the relaxation and gave its bound: running
                # the relaxation again would cost as much for a rounded plan we already have.
                sub[key] = {"seconds": 0.0, "error": None, "status": None,
                            "skipped": f"relaxation bound already known (from {relaxed_by})"}
                continue
            res, secs, err = self._call(name, model, m, crit, seed, opts)
            sub[key] = _summary(model, res, secs, err, crit)
            if res is None:
                continue
            if crit == criterion:
                bounds = tightest_bounds(bounds, res.bounds)
                if res.bounds is not None and "relax" in res.bounds.source and res.plan is not None:
                    relaxed_by = key
            new = [(lab if crit == criterion else lab.replace(name, key, 1), q)
                   for lab, q in method_seeds(name, res, model, m)]
            seeds += new
            done = polish_batch(new + pending)
            pending = []
        if pending and not done:
            done = polish_batch(pending)
        n_starts = opts["n_starts"]
        if n_starts is None:
            if not any(lab not in ("pattern", "rule2") for lab, _ in seeds):
                n_starts = _FALLBACK_STARTS
            else:
                # Without narrow joints the NLP landscape is benign (on the paper robot every
                # random start reaches the optimum), so a couple of random starts are cheap
                # insurance against a candidate set too coarse for the robot.
                n_starts = 0 if narrow else _EXTRA_STARTS
        if not done and (n_starts or not runs):
            polish_batch([], [Start(model.random_poses(m, rng), f"random[{i}]", "cold")
                              for i in range(max(1, int(n_starts)))])
        stopped = state["stopped"]
        sub["nlp"] = {"seconds": round(state["nlp_s"], 6), "n_runs": len(runs),
                      "runs": [r.summary() for r in runs]}
        extra = [(f"{label} (unpolished)", q, CONVERGED) for label, q in seeds]
        res = result_from_runs(model, runs, criterion, bounds, self.name, t_start, info,
                               stopped, extra)
        best = str(res.info.get("best_start", ""))
        if best.endswith(" (unpolished)"):
            info_w = {"method": best[: -len(" (unpolished)")]}
        elif str(res.info.get("ipopt_status", "")).startswith("not run"):
            info_w = {"method": best}     # the seed already reached the bound as it was
        else:
            info_w = {"method": "nlp", "seed": best}
        new_info = dict(res.info)
        new_info.pop("runs", None)    # already under sub_methods.nlp
        new_info["winner"] = info_w
        if info_w["method"] != "nlp":
            src, said = info_w["method"], f"the {info_w['method']} plan"
        else:
            seed = info_w.get("seed") or ""
            src = f"nlp<-{seed}" if seed else "nlp"
            said = f"IPOPT polish of the {seed} seed" if seed else "IPOPT polish"
        plan = None if res.plan is None else res.plan.replace(source=f"auto:{src}")
        return replace(res, plan=plan, info=new_info, solve_time_s=time.perf_counter() - t_start,
                       message=f"{res.message} Best plan: {said}.")


