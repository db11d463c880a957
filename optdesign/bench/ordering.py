"""The measuring run: total time as designed, ordered, and by nearest neighbour + 2-opt.

For each shipped robot with a ``[motion]`` table and 12/20/30/60 poses (plans from
``design(method="exchange")``, random plans in a quick run): the run time of the
poses in their designed order, in the order of :func:`optdesign.order_plan`, and
in the order of a plain nearest neighbour followed by 2-opt (the hand-written
baseline, kept here and in the tests only), the solver times, and at 12 poses the
gap of LKH-3 to the exact optimum.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .common import Context, fmt, md_table

NAME = "ordering"
TITLE = "Measuring run: designed order vs ordered vs nearest neighbour + 2-opt"
ROBOTS = ("ur5", "puma560", "irb120")
SIZES = (12, 20, 30, 60)


def nearest_neighbour_2opt(C: NDArray[np.float64], home: bool, closed: bool) -> NDArray[np.int64]:
    """Nearest neighbour from home (or from pose 0), then 2-opt to a local optimum; order of the poses.

    The baseline a user would write by hand; ``C`` as in :mod:`optdesign.ordering.tsp`
    (node 0 is home when ``home``), symmetric.
    """
    off = 1 if home else 0
    P = C.shape[0] - off
    cur, left = (0, set(range(off, P + off))) if home else (0, set(range(1, P)))
    seq = [cur]
    while left:
        nxt = min(left, key=lambda k: C[cur, k])
        seq.append(nxt)
        left.remove(nxt)
        cur = nxt
    if home and closed:
        seq.append(0)
    seq_a = np.array(seq)
    lo = 1 if home else 0  # home stays first; an open path may reverse from its start
    hi = len(seq_a) - (1 if home and closed else 0)  # ... and a closed run ends at home
    improved = True
    while improved:
        improved = False
        for i in range(lo, hi - 1):
            for j in range(i + 1, hi):
                a = C[seq_a[i - 1], seq_a[i]] if i > 0 else 0.0
                b = C[seq_a[j], seq_a[j + 1]] if j + 1 < len(seq_a) else 0.0
                a2 = C[seq_a[i - 1], seq_a[j]] if i > 0 else 0.0
                b2 = C[seq_a[i], seq_a[j + 1]] if j + 1 < len(seq_a) else 0.0
                if a2 + b2 < a + b - 1e-12:
                    seq_a[i:j + 1] = seq_a[i:j + 1][::-1].copy()
                    improved = True
    poses = seq_a[1:-1] if (home and closed) else (seq_a[1:] if home else seq_a)
    return poses.astype(np.int64) - off


def _plan(model: Any, m: int, quick: bool, seed: int) -> tuple[NDArray[np.float64], str]:
    """The plan to order: designed by exchange, or random (quick run); in a cell, random poses
    are drawn among its feasible ones (a plan the cell cannot execute is no baseline)."""
    if not quick:
        from .._design import design

        res = design(model, poses=m, method="exchange", seed=seed)
        if res.plan is not None:
            return np.asarray(res.plan.q), "design(exchange)"
    rng = np.random.default_rng(seed + m)
    if model.cell is not None:
        return model.cell.sample_feasible(model, m, rng), "random feasible"
    return model.random_poses(m, rng), "random"


def _robots() -> list[str]:
    from ..io import list_examples, load_example

    out = [r for r in ROBOTS if r in list_examples()["robots"]]
    for name in list_examples()["robots"]:  # shipped cells with axis speeds, when there are some
        if name not in out:
            try:
                mdl = load_example(name)
            except Exception:  # noqa: BLE001 - a robot that does not load is not benchmarked here
                continue
            if mdl.cell is not None:  # run() notes those without axis speeds
                out.append(name)
    return out


def _nn_on_checked_moves(model: Any, req: NDArray[np.float64], mo: Any, home: bool, seed: int) -> tuple[Any, Any]:
    """Nearest neighbour + 2-opt with the same safe-move repair as order_plan; (order, checker)."""
    from ..ordering import _edges
    from ..ordering.safe import MoveChecker

    checker = MoveChecker(model, req, mo, seed=seed)
    nn = nearest_neighbour_2opt(checker.cost, home, home)
    for _ in range(50):
        edges = [e for e in _edges(nn, home, home) if not checker.verified[e]]
        if not edges:
            break
        checker.resolve(edges)
        nn = nearest_neighbour_2opt(checker.cost, home, home)
    return nn, checker


def _case(model: Any, q: NDArray[np.float64], ctx: Context) -> dict[str, Any]:
    from ..motion import motion_of
    from ..ordering import order_plan
    from ..ordering.tsp import held_karp, lkh, route_cost

    mo = motion_of(model)
    t0 = time.process_time()  # CPU s: the machine may be shared
    res = order_plan(model, q, seed=ctx.seed)
    t_order = time.process_time() - t0
    home = mo.home is not None
    req = q if not home else np.concatenate([mo.home[None, :], q])
    t0 = time.process_time()
    nn, checker = _nn_on_checked_moves(model, req, mo, home, ctx.seed)
    t_nn = time.process_time() - t0
    meas = q.shape[0] * mo.measure_time_s
    out = {"status": res.status, "solver": res.solver, "designed_s": res.designed_time_s,
           "ordered_s": res.total_time_s, "nn2opt_s": route_cost(checker.cost, nn, home, home) + meas,
           "measure_s": meas, "order_time_s": t_order, "nn2opt_time_s": t_nn,
           "order_x_baseline": ctx.ratio(t_order), "nn2opt_x_baseline": ctx.ratio(t_nn),
           "via_moves": len(res.via_moves), "cell": model.cell is not None}
    if q.shape[0] <= 12 and model.cell is None:  # the exact optimum against LKH-3 on the same matrix
        C = checker.T
        _, exact = held_karp(C, home, home)
        _, heur = lkh(C, home, home)
        out["lkh_gap"] = heur / exact - 1.0 if exact > 0 else 0.0
    return out


def run(ctx: Context) -> dict[str, Any]:
    from ..io import load_example

    sizes = (12,) if ctx.quick else SIZES
    out: dict[str, Any] = {"name": NAME, "sizes": list(sizes), "rows": [], "skipped": []}
    for name in _robots():
        model = load_example(name)
        if model.motion is None and getattr(model, "joint_velocity_limits", None) is None:
            out["skipped"].append(f"{name}: a measuring cell but no axis speeds ([motion] or the URDF's)")
            continue
        for m in sizes:
            ctx.log(f"  ordering: {name}, m = {m}")
            q, source = _plan(model, m, ctx.quick, ctx.seed)
            row = {"robot": name, "m": m, "plan": source, **_case(model, q, ctx)}
            out["rows"].append(row)
    return out


def _minus(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else a - b


def _saved(t: float | None, designed: float | None) -> float | None:
    """Percent saved against the designed order; None when that order or the ordered one has no
    safe run (stored as null: an ``infeasible`` row)."""
    if t is None or designed is None or not np.isfinite(designed) or designed <= 0:
        return None
    return 100 * (1 - t / designed)


def markdown(d: dict[str, Any], baseline_s: float) -> str:
    lines = [f"- skipped {s}" for s in d["skipped"]]
    rows = []
    for r in d["rows"]:
        rows.append([r["robot"], r["m"], r["plan"], r["status"], fmt(r["designed_s"], ".1f"), fmt(r["ordered_s"], ".1f"),
                     fmt(r["nn2opt_s"], ".1f"), fmt(r["measure_s"], ".0f"),
                     fmt(_saved(r["ordered_s"], r["designed_s"]), ".1f"),
                     fmt(_saved(_minus(r["ordered_s"], r["measure_s"]), _minus(r["designed_s"], r["measure_s"])), ".1f"),
                     fmt(100 * r["lkh_gap"], ".2f") if "lkh_gap" in r else "-",
                     fmt(r["order_time_s"] * 1e3, ".1f"), fmt(r["order_time_s"] / baseline_s, ".0f"),
                     fmt(r["nn2opt_time_s"] / baseline_s, ".0f"), r["via_moves"]])
    if rows:
        lines += ["", "Total run time in s (moves at the [motion] axis speeds, plus measure_time_s at each "
                  "pose, from home and back; n/a: no safe path was found for a move of that order, the row's status says which); saved: against the designed order (moving: the move times alone); LKH gap: LKH-3 against the "
                  "exact optimum on the same matrix (plans of 12 poses); order ms: CPU time of order_plan, safe-move checks included; times as multiples of one evaluate call.",
                  "", md_table(["robot", "m", "plan", "status", "designed s", "ordered s", "NN+2opt s", "measuring s",
                                "saved %", "moving saved %", "LKH gap %", "order ms", "order x eval", "NN+2opt x eval", "via moves"],
                               rows)]
    return "\n".join(lines)
