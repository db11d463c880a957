"""One NLP polish from the same starts under different IPOPT settings (CPU time, iterations, value).

Run: ``taskset -c 1 python benchmarks/references/probe_polish.py``; prints a table for
benchmarks/notes/2026-12-19-profile-auto.md. Compares today's polish (exact Hessian, tol 1e-10) with looser tolerances,
IPOPT's limited-memory Hessian, and scipy's L-BFGS-B on the same criterion (refcore).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import refcore as R  # noqa: E402

import optdesign  # noqa: E402
from optdesign.solvers.nlp import Start, polish  # noqa: E402

CASES = (("ur5", "D", 12), ("ur5", "D", 30), ("ur5", "A", 20), ("irb120", "D", 40), ("irb120", "A", 40))


def lbfgsb(model, crit, k, q0):  # noqa: ANN001, ANN201
    from scipy.optimize import minimize

    B = R.crit_blocks(model, model.random_poses(200, np.random.default_rng(0)), crit)
    c = float(np.sqrt(B.shape[2] / (np.einsum("kri,kri->", B, B) / B.shape[0])))
    fg = R.exact_objective(model, crit, k, c)
    r = minimize(fg, q0.ravel(), jac=True, method="L-BFGS-B", bounds=R.box_bounds(model, k)[0],
                 options={"maxiter": 3000, "gtol": 1e-9, "ftol": 1e-15, "maxcor": 30})
    return R.wrap(model, r.x.reshape(k, -1)), r.nit


def main(argv: list[str]) -> int:
    only_lbfgsb = "--lbfgsb" in argv      # re-run only the scipy rows
    for robot, crit, k in CASES:
        model = optdesign.load_example(robot)
        starts = [model.random_poses(k, np.random.default_rng(s)) for s in (11, 12)]
        settings = () if only_lbfgsb else (
            ("exact, tol 1e-10", {"tol": 1e-10}), ("exact, tol 1e-7", {"tol": 1e-7}),
            ("limited-memory, tol 1e-7", {"tol": 1e-7, "hessian": "limited-memory"}))
        for label, kw in settings:
            polish(model, [Start(starts[0], "warm-up")], crit, max_iter=2, **kw)   # build outside the timing
            vals, its, t = [], [], 0.0
            for q0 in starts:
                c0 = time.process_time()
                (run,) = polish(model, [Start(q0, label)], crit, max_iter=3000, **kw)[0]
                t += time.process_time() - c0
                vals.append(run.log_det if crit == "D" else run.a_value)
                its.append(run.iterations)
            print(f"{robot} {crit} {k:2d} | IPOPT {label:26s} | CPU {t / 2:7.3f} s/run | iters {its} | "
                  f"values {[f'{v:.8g}' for v in vals]}", flush=True)
        vals, its, t = [], [], 0.0
        for q0 in starts:
            c0 = time.process_time()
            q, nit = lbfgsb(model, crit, k, q0)
            t += time.process_time() - c0
            vals.append(R.exact_value(model, q, crit))
            its.append(nit)
        print(f"{robot} {crit} {k:2d} | scipy L-BFGS-B (refcore)       | CPU {t / 2:7.3f} s/run | iters {its} | "
              f"values {[f'{v:.8g}' for v in vals]}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
