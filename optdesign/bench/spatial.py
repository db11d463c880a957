"""Spatial arms (ur5, puma560 when shipped): auto/relax against the best of random sets."""

from __future__ import annotations

from typing import Any

import numpy as np

from .common import (Context, available_suite_methods, best_of, fmt, label, md_table, random_plan, run_method,
                     score_results, times_baseline)

NAME = "spatial"
TITLE = "Spatial arms: efficiency and time of auto and relax against random plans"
ROBOTS = ("ur5", "puma560")


def run(ctx: Context) -> dict[str, Any]:
    from ..io import list_examples, load_example

    draws = 20 if ctx.quick else 100
    have = list_examples()["robots"]
    methods = [m for m in ("auto", "relax") if m in available_suite_methods()]
    out: dict[str, Any] = {"name": NAME, "draws": draws, "methods_run": methods, "robots": [], "skipped": []}
    for name in ROBOTS[:1] if ctx.quick else ROBOTS:   # a quick run: the bound and kernels of one arm
        if name not in have:
            out["skipped"].append(f"{name}: no shipped example of that name in this build")
            continue
        try:
            model = load_example(name)
        except Exception as e:  # noqa: BLE001
            out["skipped"].append(f"{name}: cannot load ({type(e).__name__}: {e})")
            continue
        for m in ((12,) if ctx.quick else (12, 20, 30)):
            ctx.log(f"  spatial: {name}, m = {m}")
            res = [run_method(model, m, meth, "D", seed=ctx.seed) for meth in methods]
            b = best_of(model, m, draws, random_plan, "D", np.random.default_rng(ctx.seed + m))
            b["method"] = f"best of {draws} random"
            res.append(b)
            best_ld = max(r["log_det"] for r in res if r.get("n_poses", m) == m)
            for r in res:
                r["d_rel_best"] = float(np.exp((r["log_det"] - best_ld) / model.n_params)) \
                    if np.isfinite(r["log_det"]) else 0.0
            bounds = score_results(model, m, res)
            out["robots"].append({"robot": name, "m": m, "p": model.n_params,
                                  "bound_source": None if bounds is None else bounds.source, "results": res})
    return out


def markdown(d: dict[str, Any], baseline_s: float) -> str:
    lines = []
    for s in d["skipped"]:
        lines.append(f"- skipped {s}")
    if not d["methods_run"]:
        lines.append("- methods auto/relax are not registered in this build: only the random baseline ran")
    rows = []
    for e in d["robots"]:
        for r in e["results"]:
            rows.append([e["robot"], e["m"], label(r, e["m"]), r["status"], fmt(r["d_eff"]), fmt(r["d_rel_best"]),
                         fmt(r["time_s"] * 1e3, ".1f"), times_baseline(r["time_s"], baseline_s)])
    if rows:
        lines.append("")
        lines.append("D-eff: against the certified bound a method reports (none for the random baseline alone); "
                     "rel. best: (det M / det M_best)^(1/p) against the best plan of the row group.")
        lines.append("")
        lines.append(md_table(["robot", "m", "method", "status", "D-eff", "rel. best", "time ms", "x evaluate"], rows))
    return "\n".join(lines)
