"""Multistart references for the random tight-limit chains -> ``benchmarks/results/tight_chains.json``.

Run (minutes; CPU time is what the budget counts, the machine may be shared)::

    OPENBLAS_NUM_THREADS=1 python benchmarks/references/make_tight_chains.py [--seed 0] [--count 30]
        [--budget 20] [--only 0/3 ...]

The chains come from ``optdesign.bench.tight_chains.generate(seed, count)`` (a model
constructor only). The best plan of each is found by ``refcore.multistart``: scipy's L-BFGS-B
on the k-pose criterion with the joint box as bounds, from uniform random starts and from
perturbations of the incumbent, until the CPU budget is spent; none of optdesign's solvers
runs. Existing entries are kept unless re-run (``--only``), so the file can be refreshed
piecewise; an entry is replaced only by a better plan.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import refcore as R  # noqa: E402

OUT = Path(__file__).resolve().parents[1] / "results" / "tight_chains.json"


def entry(case, budget_s: float, seed: int) -> dict:
    m = case.model
    out = R.multistart(m, case.criterion, case.poses, budget_s=budget_s, seed=seed, max_iter=3000,
                       log=lambda *_: None)
    return {"criterion": case.criterion, "poses": case.poses, "n_links": m.n_joints,
            "link_lengths": np.asarray(m.link_lengths).tolist(),
            "lower": np.asarray(m.lower).tolist(), "upper": np.asarray(m.upper).tolist(),
            "value": out["value"], "log_det": out["log_det"], "a_value": out["a_value"],
            "q": out["q"], "runs": out["runs"], "starts_by_kind": out["starts_by_kind"],
            "cpu_s": out["cpu_s"], "multistart_seed": seed}


def main(argv: list[str] | None = None) -> None:
    from optdesign.bench.tight_chains import generate

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0, help="generator seed")
    ap.add_argument("--count", type=int, default=30, help="chains generated")
    ap.add_argument("--budget", type=float, default=20.0, help="CPU seconds of multistart per chain")
    ap.add_argument("--only", nargs="*", help="keys (seed/index) to (re)compute; default: the missing ones")
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args(argv)
    data = json.loads(a.out.read_text()) if a.out.is_file() else {}
    cases = data.get("cases", {})
    for case in generate(a.seed, a.count):
        if (a.only is not None and case.key not in a.only) or (a.only is None and case.key in cases):
            continue
        e = entry(case, a.budget, seed=1000 + case.index)
        old = cases.get(case.key)
        better = old is None or (e["value"] > old["value"] if case.criterion == "D" else e["value"] < old["value"])
        if better:
            cases[case.key] = e
        print(f"{case.key}: {case.model.n_joints} links, {case.criterion} {case.poses} poses: "
              f"{e['value']:.10g} ({e['runs']} starts, {e['cpu_s']} CPU s){'' if better else ' (kept the old)'}",
              flush=True)
        data = {"generator": f"optdesign.bench.tight_chains.generate({a.seed}, {a.count})",
                "method": "refcore.multistart: scipy L-BFGS-B on the k-pose criterion in the joint box, "
                          "random starts and perturbations of the incumbent, a CPU-time budget per chain",
                "script": "benchmarks/references/make_tight_chains.py", "seed": a.seed, "count": a.count,
                "budget_cpu_s": a.budget, "generated": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                "machine": platform.platform(),
                "cases": dict(sorted(cases.items(), key=lambda kv: tuple(map(int, kv[0].split("/")))))}
        a.out.parent.mkdir(parents=True, exist_ok=True)
        tmp = a.out.with_suffix(".tmp")
        tmp.write_text(json.dumps(data, indent=1) + "\n")
        tmp.replace(a.out)


if __name__ == "__main__":
    main()
