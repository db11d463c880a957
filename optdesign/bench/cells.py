"""Measuring cells: feasible plans from every method, their efficiency and what feasibility costs.

For each shipped example cell (``ur5-cell``, ``ur5-urdf-cell``) and 12/20/30 poses, D plans
from ``exchange``, ``relax`` and ``auto``: the fraction of feasible poses (exact check
``cell.violations``; must be 1.0), the D- and A-efficiency against the feasible-set bound
(the largest relaxation over the feasible poses any method found, sampled + local search), the
cost of feasibility (the D-efficiency of the best feasible plan against the unconstrained
optimum of the same robot without the cell, same count), the time (multiple of the
baseline), the violation counts of the unconstrained plan, and the best of 100 random
feasible sets. Also: choosing 20 of 5000 user candidates (``candidates=``).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from .. import criteria as C
from .common import Context, fmt, md_table

NAME = "cells"
TITLE = "Measuring cells: feasible plans, efficiency against the feasible-set bound, cost of feasibility"
ROBOTS = ("ur5-cell", "ur5-urdf-cell")
SIZES = (12, 20, 30)
METHODS = ("exchange", "relax", "auto")
RANDOM_SETS = 100


def _design(model: Any, m: int, method: str, seed: int, **opts: Any) -> tuple[Any, float]:
    from .._design import design

    t0 = time.perf_counter()
    res = design(model, m, method=method, seed=seed, **opts)
    return res, time.perf_counter() - t0


def _best_random(model: Any, m: int, seed: int) -> float:
    """Largest log det over RANDOM_SETS sets of m feasible poses drawn from the cell."""
    q = model.cell.sample_feasible(model, RANDOM_SETS * m, np.random.default_rng(seed))
    best = -np.inf
    for k in range(RANDOM_SETS):
        M = C.information_matrix(model.weighted_jacobian(q[k * m:(k + 1) * m]))
        best = max(best, C.log_det(M))
    return float(best)


def _largest(a: Any, b: Any) -> Any:
    """The larger of two relaxations over sampled feasible poses (per criterion).

    Neither is a proof over the whole feasible set: each is the relaxation over the feasible
    poses one method found (a plan that beat its method's relaxation has its poses in it),
    so the largest is the closest to the optimum over the feasible set.
    """
    if a is None:
        return b
    return C.Bounds(max(a.log_det_max, b.log_det_max), min(a.a_min, b.a_min),
                    b.source if b.log_det_max >= a.log_det_max else a.source)


def _case(model: Any, m: int, ctx: Context) -> dict[str, Any]:
    p = model.n_params
    rows, bounds = [], None
    for method in METHODS:
        res, secs = _design(model, m, method, ctx.seed)
        feas = model.cell.feasible(model, res.plan.q) if res.plan is not None else np.zeros(0, bool)
        bounds = _largest(bounds, res.bounds) if res.bounds is not None else bounds
        rows.append({"method": method, "status": res.status, "seconds": secs,
                     "x_baseline": ctx.ratio(secs),
                     "feasible_fraction": float(feas.mean()) if feas.size else 0.0,
                     "log_det": res.evaluation.log_det if res.evaluation else None,
                     "a_value": res.evaluation.a_value if res.evaluation else None,
                     "repaired": (res.info.get("cell") or {}).get("repaired_poses", [])})
    for r in rows:
        r["d_eff"] = None if r["log_det"] is None else C.D.efficiency(r["log_det"], bounds, p)
        r["a_eff"] = None if r["a_value"] is None else C.A.efficiency(r["a_value"], bounds, p)
    free_model = model.with_setup(cell=None)
    free, free_s = _design(free_model, m, "auto", ctx.seed)
    v = model.cell.violations(model, free.plan.q) if free.plan is not None else None
    lds = [r["log_det"] for r in rows if r["log_det"] is not None]
    free_ld = free.evaluation.log_det if free.evaluation is not None else None
    rand = _best_random(model, m, ctx.seed)
    return {"robot": model.name, "m": m, "rows": rows,
            "bound_source": None if bounds is None else bounds.source,
            "bound_log_det": None if bounds is None else bounds.log_det_max,
            "free_log_det": free_ld, "free_seconds": free_s,
            "cost_of_feasibility_d": (float(np.exp((max(lds) - free_ld) / p)) if lds and free_ld is not None
                                      else None),
            "free_plan_infeasible_poses": None if v is None else int(np.count_nonzero(~v.feasible)),
            "free_plan_violations": {} if v is None else v.counts(),
            "random_best_d_eff": None if bounds is None else C.D.efficiency(rand, bounds, p)}


def _user_candidates(ctx: Context) -> dict[str, Any]:
    from ..io import load_example

    model = load_example("ur5-cell")
    cand = model.cell.sample_feasible(model, 5000, np.random.default_rng(ctx.seed))
    t0 = time.process_time()
    res, secs = _design(model, 20, "relax", ctx.seed, candidates=cand)
    cpu = time.process_time() - t0
    inside = {tuple(r) for r in np.round(cand, 12)}
    d_eff = None
    if res.evaluation is not None and res.bounds is not None:
        d_eff = C.D.efficiency(res.evaluation.log_det, res.bounds, model.n_params)
    return {"robot": "ur5-cell", "n_candidates": 5000, "m": 20, "seconds": secs,
            "cpu_seconds": cpu, "x_baseline": ctx.ratio(secs), "d_eff": d_eff,
            "bound_source": None if res.bounds is None else res.bounds.source,
            "status": res.status,
            "from_candidates": res.plan is not None and all(tuple(r) in inside for r in np.round(res.plan.q, 12)),
            "feasible": res.plan is not None and bool(model.cell.feasible(model, res.plan.q).all())}


def run(ctx: Context) -> dict[str, Any]:
    from ..io import list_examples, load_example

    sizes = (12,) if ctx.quick else SIZES
    out: dict[str, Any] = {"name": NAME, "sizes": list(sizes), "cases": [], "skipped": []}
    for name in ROBOTS[:1] if ctx.quick else ROBOTS:   # a quick run: the capsule cell only
        if name not in list_examples()["robots"]:
            out["skipped"].append(f"{name}: not shipped")
            continue
        model = load_example(name)
        for m in sizes:
            ctx.log(f"  cells: {name}, m = {m}")
            out["cases"].append(_case(model, m, ctx))
    out["user_candidates"] = _user_candidates(ctx)
    return out


def markdown(d: dict[str, Any], baseline_s: float) -> str:
    lines = [f"- skipped {s}" for s in d["skipped"]]
    rows = []
    for c in d["cases"]:
        for r in c["rows"]:
            rows.append([c["robot"], c["m"], r["method"], r["status"], fmt(r["feasible_fraction"], ".3f"),
                         fmt(r["d_eff"], ".4f"), fmt(r["a_eff"], ".4f"), fmt(r["seconds"], ".2f"),
                         fmt(r["x_baseline"], ".0f"), len(r["repaired"])])
        rows.append([c["robot"], c["m"], "random best of 100", "-", "1.000", fmt(c["random_best_d_eff"], ".4f"),
                     "-", "-", "-", "-"])
    costs = [[c["robot"], c["m"], fmt(c["cost_of_feasibility_d"], ".4f"), fmt(c["free_plan_infeasible_poses"], "d"),
              ", ".join(f"{k} {n}" for k, n in c["free_plan_violations"].items()) or "-"] for c in d["cases"]]
    u = d["user_candidates"]
    lines += ["", "D plans; efficiencies against the largest relaxation over the feasible poses of the cell "
              "(sampled + local search, not proven over the whole feasible set); feasible: fraction of "
              "poses passing the exact check; repaired: poses the final check exchanged.", "",
              md_table(["robot", "m", "method", "status", "feasible", "D eff", "A eff", "s", "x eval",
                        "repaired"], rows),
              "", "Cost of feasibility: D-efficiency of the best feasible plan against the unconstrained "
              "auto optimum of the same robot without the cell; and the violations of that unconstrained plan.",
              "", md_table(["robot", "m", "cost (D eff)", "infeasible poses", "violated constraints"], costs),
              "", f"Choosing {u['m']} of {u['n_candidates']} user candidates on {u['robot']}: "
              f"{fmt(u['seconds'], '.2f')} s ({fmt(u.get('x_baseline'), '.0f')} x eval), D-eff "
              f"{fmt(u.get('d_eff'), '.4f')} against the {u.get('bound_source') or 'certified'} bound, "
              f"status {u['status']}, all from the candidates: {u['from_candidates']}, "
              f"feasible: {u['feasible']}."]
    return "\n".join(lines)
