"""Do pattern seeds of the parallel-axis sub-chains help the spatial NLP?

For ur5 (joints 2-3-4 parallel) and puma560 (2-3), at 12, 20 and 30 poses,
criterion D, in one process pinned to one core:

* N seeds from :func:`optdesign.patterns.spatial.parallel_subchain_seeds`
  (``others="spread"``: a Latin hypercube over the other joints) against N
  uniform random seeds (``model.random_poses``), each set of seeds

  - unpolished: best and median log det of their information matrices;
  - polished by IPOPT (``design(model, m, method="nlp", initial=seeds,
    n_starts=0, seed_methods=(), stop_at_bound=False)``): best log det, how
    many starts reach the best value of either set within 1e-3 (relative
    D-efficiency 0.999...), total time and the time until the first start
    that reaches it (starts run in order);

* ``design(model, m, method="auto")`` for reference (its log det and time).

D-efficiencies printed are relative to the best value found by any method at
that (robot, m): ``exp((ld - best) / p)``.

Run:  python benchmarks/bench_parallel_seeds.py [--seeds 8] [--quick]
Writes benchmarks/results/parallel_seeds.json and prints a table.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import optdesign  # noqa: E402
from optdesign.criteria import information_matrix, log_det  # noqa: E402
from optdesign.patterns.spatial import parallel_runs, parallel_subchain_seeds  # noqa: E402

ROBOTS = ("ur5", "puma560")
POSES = (12, 20, 30)
REACH_TOL = 1e-3  # log det: a start "reaches" the best when within this (D-efficiency ratio 1 - 1e-3/p)


def logdet(model: Any, q: np.ndarray) -> float:
    return float(log_det(information_matrix(model.weighted_jacobian(q))))


def polish(model: Any, m: int, seeds: list[np.ndarray], seed: int) -> dict[str, Any]:
    t = time.perf_counter()
    res = optdesign.design(model, poses=m, method="nlp", seed=seed, initial=seeds, n_starts=0,
                           seed_methods=(), stop_at_bound=False)
    total = time.perf_counter() - t
    runs = res.info.get("runs", [])
    return {"log_det": logdet(model, res.plan.q), "seconds": total, "status": res.status,
            "runs": [{"log_det": r["log_det"], "seconds": r["seconds"], "status": r["status"]}
                     for r in runs]}


def reach(polished: dict[str, Any], best: float) -> tuple[int, float | None]:
    """Starts within REACH_TOL of ``best`` and the cumulative time to the first of them."""
    hits, t_first, t = 0, None, 0.0
    for r in polished["runs"]:
        t += r["seconds"]
        ld = r["log_det"]
        if ld is not None and np.isfinite(ld) and ld >= best - REACH_TOL:
            hits += 1
            if t_first is None:
                t_first = t
    return hits, t_first


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8, help="seeds per set (default 8)")
    ap.add_argument("--quick", action="store_true", help="12 poses only, 4 seeds")
    args = ap.parse_args()
    n_seeds = 4 if args.quick else args.seeds
    poses = (12,) if args.quick else POSES
    rows: list[dict[str, Any]] = []
    for name in ROBOTS:
        model = optdesign.load_example(name)
        runs = parallel_runs(model)
        p = model.n_params
        for m in poses:
            rng = np.random.default_rng(1000 + m)
            t = time.perf_counter()
            pat = parallel_subchain_seeds(model, m, rng, n_seeds=n_seeds, runs=runs)
            t_pat = time.perf_counter() - t
            rnd = [model.random_poses(m, rng) for _ in range(n_seeds)]
            raw_pat = [logdet(model, q) for q in pat]
            raw_rnd = [logdet(model, q) for q in rnd]
            pol_pat = polish(model, m, pat, seed=m)
            pol_rnd = polish(model, m, rnd, seed=m)
            t = time.perf_counter()
            auto = optdesign.design(model, poses=m, method="auto", seed=m)
            t_auto = time.perf_counter() - t
            ld_auto = logdet(model, auto.plan.q)
            best = max(pol_pat["log_det"], pol_rnd["log_det"], ld_auto)
            eff = lambda ld: float(np.exp((ld - best) / p))  # noqa: E731
            hp, tp = reach(pol_pat, best)
            hr, tr = reach(pol_rnd, best)
            row = {
                "robot": name, "poses": m, "n_params": p, "n_seeds": n_seeds,
                "runs": [{"joints": [j + 1 for j in r.joints], "link_lengths_m": list(r.link_lengths)}
                         for r in runs],
                "best_log_det": best,
                "pattern": {"seed_seconds": t_pat, "raw_best_log_det": max(raw_pat),
                            "raw_median_log_det": float(np.median(raw_pat)),
                            "raw_best_eff": eff(max(raw_pat)), "raw_median_eff": eff(float(np.median(raw_pat))),
                            "polished_log_det": pol_pat["log_det"], "polished_eff": eff(pol_pat["log_det"]),
                            "polish_seconds": pol_pat["seconds"], "starts_reaching_best": hp,
                            "seconds_to_best": tp, "runs": pol_pat["runs"]},
                "random": {"raw_best_log_det": max(raw_rnd), "raw_median_log_det": float(np.median(raw_rnd)),
                           "raw_best_eff": eff(max(raw_rnd)), "raw_median_eff": eff(float(np.median(raw_rnd))),
                           "polished_log_det": pol_rnd["log_det"], "polished_eff": eff(pol_rnd["log_det"]),
                           "polish_seconds": pol_rnd["seconds"], "starts_reaching_best": hr,
                           "seconds_to_best": tr, "runs": pol_rnd["runs"]},
                "auto": {"log_det": ld_auto, "eff": eff(ld_auto), "seconds": t_auto, "status": auto.status},
            }
            rows.append(row)
            P, R, A = row["pattern"], row["random"], row["auto"]
            print(f"{name:8s} m={m:2d}  raw eff best/med  pattern {P['raw_best_eff']:.3f}/{P['raw_median_eff']:.3f}"
                  f"  random {R['raw_best_eff']:.3f}/{R['raw_median_eff']:.3f} | polished eff  pattern "
                  f"{P['polished_eff']:.4f} ({hp}/{n_seeds} reach, {P['polish_seconds']:.1f}s, first "
                  f"{'-' if tp is None else f'{tp:.1f}s'})  random {R['polished_eff']:.4f} ({hr}/{n_seeds}, "
                  f"{R['polish_seconds']:.1f}s, first {'-' if tr is None else f'{tr:.1f}s'}) | auto "
                  f"{A['eff']:.4f} {A['seconds']:.1f}s", flush=True)
    out = Path(__file__).resolve().parent / "results" / "parallel_seeds.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps({"benchmark": "parallel_seeds", "python": platform.python_version(),
                               "machine": platform.machine(), "reach_tol_log_det": REACH_TOL,
                               "rows": rows}, indent=1, default=float))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
