"""Pattern-only against numerically optimised plans over a ladder of joint-limit tightness."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..models import PlanarModel
from .common import (Context, available_suite_methods, best_of, fmt, label, md_table, missing_methods,
                     random_plan, regular_plan, run_method, score_results, times_baseline)

NAME = "ladder"
TITLE = "Pattern-only vs numerically optimised plans as the joint limits tighten (paper-6dof, 12 poses)"

FACTORS = (1.0, 0.8, 0.6, 0.45, 0.3)
#: The last rung: every range set to this width (just under pi) around its centre.
ALL_BELOW_PI_DEG = 170.0


def cases() -> list[tuple[str, PlanarModel]]:
    """The ladder: the paper's limits scaled around their centres, then every range 170 deg."""
    from ..io import load_example

    base = load_example("paper-6dof")
    lo, hi = np.asarray(base.lower), np.asarray(base.upper)
    c, h = (lo + hi) / 2, (hi - lo) / 2
    out = []
    for f in FACTORS:
        out.append((f"x{f:g}", PlanarModel(base.link_lengths, c - f * h, c + f * h, base.noise_std_m,
                                           name=f"paper-6dof-x{f:g}")))
    half = np.minimum(h, math.radians(ALL_BELOW_PI_DEG) / 2)
    out.append((f"all{ALL_BELOW_PI_DEG:g}", PlanarModel(base.link_lengths, c - half, c + half,
                                                         base.noise_std_m, name="paper-6dof-all170")))
    return out


def run(ctx: Context) -> dict[str, Any]:
    m = 12
    draws = 20 if ctx.quick else 100
    methods = available_suite_methods()
    the_cases = cases()
    if ctx.quick:
        the_cases = [the_cases[5]]   # all joints below pi: Rule 2, every method at work
    rows = []
    for case, model in the_cases:
        ranges = np.degrees(np.asarray(model.upper) - np.asarray(model.lower))
        for crit in ("D", "A"):
            ctx.log(f"  ladder: case {case}, criterion {crit}")
            res = []
            for meth in methods:
                r = run_method(model, m, meth, crit, seed=ctx.seed)
                if meth == "pattern" and r["status"] == "rule2":
                    r["method"] = "pattern (Rule-2 plan)"
                res.append(r)
            rng = np.random.default_rng(ctx.seed + 11)
            for name, gen in ((f"best of {draws} random", random_plan), (f"best of {draws} regular", regular_plan)):
                b = best_of(model, m, draws, gen, crit, rng)
                b["method"] = name
                res.append(b)
            bounds = score_results(model, m, res)
            key = "d_eff" if crit == "D" else "a_eff"
            ok = [r for r in res if r[key] is not None and r["status"] not in ("error", "solver_error")
                  and not r["pose_count_mismatch"] and not r["outside_limits"]]
            ok.sort(key=lambda r: -r[key])
            # Methods within 1e-6 of the best share the win; the margin is over the best of the rest.
            top = [r["method"] for r in ok if ok and r[key] >= ok[0][key] - 1e-6]
            rest = [r for r in ok if r["method"] not in top]
            winner = ok[0] if ok else None
            margin = (ok[0][key] - rest[0][key]) if ok and rest else None
            rows.append({"case": case, "ranges_deg": ranges.tolist(), "all_below_pi": bool(np.all(ranges < 180)),
                         "criterion": crit, "bound_source": None if bounds is None else bounds.source,
                         "results": res, "winner": None if winner is None else winner["method"], "winners": top,
                         "runner_up": rest[0]["method"] if rest else None, "margin": margin})
    from .tight_chains import bench

    return {"name": NAME, "poses": m, "draws": draws, "methods_run": methods,
            "methods_missing": missing_methods(), "cases": rows, "tight_chains": bench(ctx)}


def markdown(d: dict[str, Any], baseline_s: float) -> str:
    lines = []
    if d["methods_missing"]:
        lines.append(f"**Not run (method not registered in this build):** {', '.join(d['methods_missing'])}. "
                     "Re-run `python benchmarks/run.py --only ladder --out benchmarks` after merging them.")
        lines.append("")
    lines.append("Efficiency against the tightest certified bound of the case (Hadamard for the planar "
                 "chain, or a method's own certified bound when tighter); under Rule 2 no plan reaches "
                 "Hadamard's bound, so there the figures are lower bounds on the true efficiency. A plan "
                 "with another pose count than asked is scored against the bound for its own count and "
                 "does not compete for the win. Time in ms and as a multiple of one evaluate call "
                 f"({baseline_s * 1e6:.1f} us).")
    for row in d["cases"]:
        key = "d_eff" if row["criterion"] == "D" else "a_eff"
        lines.append("")
        lines.append(f"**Case {row['case']}**, criterion {row['criterion']}: ranges "
                     f"{', '.join(f'{r:.0f}' for r in row['ranges_deg'])} deg"
                     f"{' (all < 180 deg: Rule 2 everywhere)' if row['all_below_pi'] else ''}; "
                     f"bound: {row['bound_source']}")
        lines.append("")
        tab = []
        for r in row["results"]:
            tab.append([label(r, d["poses"]), r["status"], fmt(r["d_eff"]), fmt(r["a_eff"]),
                        fmt(r["time_s"] * 1e3, ".1f"), times_baseline(r["time_s"], baseline_s)])
        lines.append(md_table(["method", "status", "D-eff", "A-eff", "time ms", "x evaluate"], tab))
        if row["winner"]:
            wins = row.get("winners") or [row["winner"]]
            who = " = ".join(f"**{w}**" for w in wins)
            tie = " (tied within 1e-6)" if len(wins) > 1 else ""
            mg = (f", ahead by {row['margin']:.4f} in {key} of {row['runner_up']}"
                  if row["margin"] is not None else "")
            lines.append("")
            lines.append(f"Winner ({row['criterion']}): {who}{tie}{mg}.")
        errs = [r for r in row["results"] if r["status"] == "error"]
        for r in errs:
            lines.append(f"- {r['method']} failed: {r['message']}")
    if d.get("tight_chains"):
        lines += ["", _tight_markdown(d["tight_chains"])]
    return "\n".join(lines)


def _tight_markdown(t: dict[str, Any]) -> str:
    """The random tight-limit chains: auto's fraction of the multistart reference, by effort."""
    from .tight_chains import EFFORTS

    head = (f"**Random tight-limit chains** (`optdesign.bench.tight_chains`; references "
            f"`results/tight_chains.json`, {t.get('references_generated') or 'missing'}, an independent "
            f"scipy L-BFGS-B multistart of {t.get('references_budget_cpu_s')} CPU s per chain): auto's "
            "fraction of the reference plan (D: exp(delta log det / p), A: a_ref / a) and wall time, "
            "at the default effort (1) and at effort 2.")
    tab = [[r["key"], r["links"], r["criterion"], r["poses"], r["reference_starts"],
            *(x for e in EFFORTS for x in (fmt(r[f"fraction_e{e}"], ".6f"), fmt(r[f"time_s_e{e}"], ".2f")))]
           for r in t["rows"]]
    cols = ["chain", "links", "crit", "poses", "ref. starts",
            *(x for e in EFFORTS for x in (f"fraction e{e}", f"s e{e}"))]
    summ = [[e, s["n"], s["reached_1e-6"], s["within_1e-4"], fmt(s["min_fraction"], ".6f"),
             fmt(s["median_time_s"], ".2f")] for e, s in t["summary"].items()]
    return "\n".join([head, "", md_table(cols, tab), "", md_table(
        ["effort", "chains", ">= 1 - 1e-6", ">= 1 - 1e-4", "min fraction", "median s"], summ)])
