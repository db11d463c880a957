"""Scaling: time and efficiency as poses m, links n and candidates N grow."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..models import PlanarModel
from .common import (Context, available_suite_methods, best_of, d_bound, fmt, greedy_select, label, logdet_of,
                     md_table, random_plan, run_method, score_results, times_baseline, try_select)

NAME = "scaling"
TITLE = "Scaling: poses m, links n, candidates N"


def planar_robot(n: int) -> PlanarModel:
    """A generated n-link planar arm: lengths from 1.0 m down to 0.3 m, joints +-170 deg, sigma 0.1 mm."""
    lengths = np.linspace(1.0, 0.3, n)
    lim = np.radians(170.0)
    return PlanarModel(lengths, np.full(n, -lim), np.full(n, lim), 1e-4, name=f"planar-{n}")


def _methods_on(ctx: Context, model: Any, m: int, draws: int) -> list[dict[str, Any]]:
    res = [run_method(model, m, meth, "D", seed=ctx.seed) for meth in available_suite_methods()]
    b = best_of(model, m, draws, random_plan, "D", np.random.default_rng(ctx.seed + 5))
    b["method"] = f"best of {draws} random"
    res.append(b)
    score_results(model, m, res)
    return res


def run(ctx: Context) -> dict[str, Any]:
    from ..io import load_example

    draws = 20 if ctx.quick else 100
    out: dict[str, Any] = {"name": NAME, "draws": draws, "poses": [], "links": [], "candidates": []}
    base = load_example("paper-6dof")
    for m in ((12, 24) if ctx.quick else (12, 24, 48)):
        ctx.log(f"  scaling: m = {m}")
        out["poses"].append({"m": m, "results": _methods_on(ctx, base, m, draws)})
    for n in ((3, 6) if ctx.quick else (3, 6, 9, 12)):
        ctx.log(f"  scaling: n = {n}")
        model = planar_robot(n)
        out["links"].append({"n": n, "m": 2 * n, "results": _methods_on(ctx, model, 2 * n, draws)})
    k = 12
    for N in ((10 ** 3, 10 ** 4) if ctx.quick else (10 ** 3, 10 ** 4, 10 ** 5)):
        ctx.log(f"  scaling: N = {N} candidates")
        blocks = base.weighted_jacobian(base.random_poses(N, np.random.default_rng(ctx.seed + N)))
        t0 = time.perf_counter()
        g = greedy_select(blocks, k)
        tg = time.perf_counter() - t0
        t0 = time.perf_counter()
        ub = d_bound(blocks, k, iters=100 if ctx.quick else 300)
        tb = time.perf_counter() - t0
        sel = try_select(blocks, k, seed=ctx.seed)
        if sel.get("status") == "ok" and sel.get("bound") is not None:
            ub = min(ub, sel["bound"])  # optdesign's own certificate when tighter
        p = base.n_params
        row = {"N": N, "k": k, "bound": ub, "bound_time_s": tb,
               "greedy": {"time_s": tg, "d_eff": float(np.exp((logdet_of(blocks, g) - ub) / p))},
               "select": sel}
        if sel.get("status") == "ok":
            row["select"]["d_eff"] = float(np.exp((sel["log_det"] - ub) / p))
        out["candidates"].append(row)
    out["pattern"] = [_pattern_timing(model, 5 if ctx.quick else 25)
                      for model in (base, planar_robot(12))]
    if ctx.quick:
        # One size above the large path's threshold: about 3 s of CPU.
        out["large"] = large_candidates(("ur5",), (6 * 10 ** 4,), k=20, k_after=30,
                                        seed=ctx.seed, baseline_max=0, log=ctx.log)
    else:
        out["large"] = large_candidates(seed=ctx.seed, log=ctx.log)
    return out


def _pattern_timing(model: PlanarModel, repeats: int) -> dict[str, Any]:
    """Median time of ``pattern_plan`` (the default pose count) over ``repeats`` calls after one
    warm-up, and the mean CPU time per call."""
    from ..patterns import pattern_plan

    res = pattern_plan(model)
    ts = []
    c0 = time.process_time()
    for _ in range(repeats):
        t0 = time.perf_counter()
        pattern_plan(model)
        ts.append(time.perf_counter() - t0)
    cpu = (time.process_time() - c0) / repeats   # on a shared machine the wall median is not the cost
    return {"robot": model.name, "n": model.n_joints,
            "poses": None if res.plan is None else int(np.asarray(res.plan.q).shape[0]),
            "status": res.status, "time_s": float(np.median(ts)), "cpu_s": cpu, "repeats": repeats}


def markdown(d: dict[str, Any], baseline_s: float) -> str:
    lines = [f"D-criterion; efficiency against the tightest certified bound (Hadamard for the planar chains). "
             f"Times in ms, and as a multiple of one evaluate call ({baseline_s * 1e6:.1f} us)."]

    def block(title: str, entries: list[dict[str, Any]], key: str) -> None:
        lines.append("")
        lines.append(title)
        lines.append("")
        rows = []
        for e in entries:
            for r in e["results"]:
                rows.append([e[key] if key != "n" else f"n={e['n']}, m={e['m']}", label(r, e.get("m", e[key])), r["status"],
                             fmt(r["d_eff"]), fmt(r["time_s"] * 1e3, ".1f"), times_baseline(r["time_s"], baseline_s)])
        lines.append(md_table([key, "method", "status", "D-eff", "time ms", "x evaluate"], rows))

    block("**Poses m** (paper-6dof):", d["poses"], "m")
    block("**Links n** (generated planar arms, joints +-170 deg, m = 2n poses):", d["links"], "n")
    lines.append("")
    lines.append("**Candidates N** (paper-6dof, k = 12 of N random candidate poses; efficiency against the "
                 "certified approximate-design bound of the candidate set):")
    lines.append("")
    rows = []
    for e in d["candidates"]:
        sel = e["select"]
        srow = (f"{fmt(sel.get('d_eff'))} in {fmt(sel.get('time_s', float('nan')) * 1e3, '.1f')} ms"
                if sel.get("status") == "ok" else sel.get("message", sel.get("status")))
        rows.append([e["N"], f"{e['greedy']['d_eff']:.4f}", f"{e['greedy']['time_s'] * 1e3:.1f}",
                     times_baseline(e['greedy']['time_s'], baseline_s), f"{e['bound_time_s'] * 1e3:.0f}", srow])
    lines.append(md_table(["N", "greedy D-eff", "greedy ms", "x evaluate", "bound ms", "optdesign.select"], rows))
    if d.get("pattern"):
        lines += ["", "**`pattern_plan`** (median of repeated calls after a warm-up):", "",
                  md_table(["robot", "links", "poses", "status", "time ms", "CPU ms", "x evaluate"],
                           [[x["robot"], x["n"], x["poses"], x["status"], fmt(x["time_s"] * 1e3, ".2f"),
                             fmt(x.get("cpu_s", float("nan")) * 1e3, ".2f"), times_baseline(x["time_s"], baseline_s)]
                            for x in d["pattern"]])]
        if d.get("pattern_measured"):
            m = d["pattern_measured"]
            lines += ["", f"_pattern_plan measured {m['generated']} (load average {m['load_avg_1min']:.1f}): "
                      f"{m['note']}._"]
    if d.get("large"):
        lines += ["", _large_markdown(d["large"], baseline_s)]
    return "\n".join(lines)


def _large_markdown(rows: list[dict[str, Any]], baseline_s: float) -> str:
    """The table of :func:`large_candidates` rows."""
    head = ("**Many candidates** (`select(B, k, \"D\")` on N random poses' blocks, k = "
            f"{rows[0]['k']} then {rows[0]['k_after']}; CPU times (`time.process_time`), the "
            "Jacobian apart; peak memory beyond the poses (tracemalloc), from the Jacobian to "
            "the first plan; the candidates of a smaller N are the first ones of the "
            "larger, so log det never drops as N grows; `x ordinary` = CPU of the ordinary "
            "pipeline (no chunks, no screening) / this one, same blocks):")
    body = [[r["robot"], r["N"], fmt(r["jacobian_cpu_s"], ".2f"), fmt(r["select_cpu_s"], ".2f"),
             times_baseline(r["select_cpu_s"], baseline_s), fmt(r["after_cpu_s"], ".2f"),
             f"{r['log_det']:.3f}", fmt(r["d_eff"]), f"{r['kw_gap']:.1e}", r["dropped"],
             fmt(r["peak_gb"], ".2f"), fmt(r.get("cpu_ratio"), ".2f")] for r in rows]
    return "\n".join([head, "", md_table(
        ["robot", "N", "Jacobian s", "first k s", "x evaluate", "later k s", "log det", "D-eff",
         "KW gap", "dropped", "peak GB", "x ordinary"], body)])


def large_candidates(robots: tuple[str, ...] = ("ur5", "irb120"),
                     sizes: tuple[int, ...] = (10 ** 4, 10 ** 5, 10 ** 6), k: int = 20,
                     k_after: int = 30, seed: int = 0, baseline_max: int = 10 ** 5,
                     log: Any = None) -> list[dict[str, Any]]:
    """``select`` on N random candidate blocks per robot and N: one row each, self-contained.

    Per row: CPU time of the Jacobian of the N poses (``jacobian_cpu_s``), of the first call
    (k, ``select_cpu_s``; ``cpu_s`` with the Jacobian) and of a second call (``k_after``, the
    relaxation then comes from the cache), log det, D-efficiency against select's own bound,
    the KW gap of the relaxation, candidates dropped by the screening, and the peak memory
    *beyond the poses* from the Jacobian to the first plan (tracemalloc: numpy's buffers are
    traced; ``blocks_gb`` of it is the blocks themselves). The candidates of a
    smaller N are the first ones of the larger (nested sets), so ``log_det`` must not drop
    as N grows. Up to ``baseline_max`` the ordinary pipeline (no chunking, no screening: the
    code before the large path) runs in the same process on the same blocks, and the row gives
    ``cpu_ratio`` = its CPU time / the large path's.
    """
    import tracemalloc

    from .. import load_example, select
    from ..candidates import large

    rows: list[dict[str, Any]] = []
    for robot in robots:
        model = load_example(robot)
        q_all = model.random_poses(max(sizes), np.random.default_rng(seed))
        for N in sizes:
            row: dict[str, Any] = {"robot": robot, "N": N, "k": k, "k_after": k_after,
                                   "p": model.n_params}
            # From the poses to the plan: the Jacobian (in chunks) and select, one peak.
            tracemalloc.start()
            t, c = time.perf_counter(), time.process_time()
            B = model.weighted_jacobian(q_all[:N])
            row["jacobian_cpu_s"] = time.process_time() - c
            c1 = time.process_time()
            r = select(B, k, "D", seed=seed)
            row.update(time_s=time.perf_counter() - t, cpu_s=time.process_time() - c,
                       select_cpu_s=time.process_time() - c1,
                       peak_gb=tracemalloc.get_traced_memory()[1] / 1e9,
                       blocks_gb=B.nbytes / 1e9)
            tracemalloc.stop()
            row.update(log_det=r.value, d_eff=r.efficiency, kw_gap=r.info["relax_gap"],
                       dropped=int(r.info.get("screened", 0)), status=r.status)
            t, c = time.perf_counter(), time.process_time()
            r2 = select(B, k_after, "D", seed=seed)
            row.update(after_time_s=time.perf_counter() - t, after_cpu_s=time.process_time() - c,
                       after_log_det=r2.value, after_d_eff=r2.efficiency)
            if N <= baseline_max and N > large.LARGE_N:
                old, large.LARGE_N = large.LARGE_N, 10 ** 12
                try:
                    c = time.process_time()
                    b = select(B, k, "D", seed=seed)
                    row.update(baseline_cpu_s=time.process_time() - c, baseline_log_det=b.value,
                               baseline_d_eff=b.efficiency)
                    row["cpu_ratio"] = row["baseline_cpu_s"] / row["select_cpu_s"]
                finally:
                    large.LARGE_N = old
            if log is not None:
                log(f"  large candidates: {robot} N = {N}: {row['select_cpu_s']:.2f} s CPU, "
                    f"log det {row['log_det']:.3f}, eff {row['d_eff']:.4f}")
            rows.append(row)
            del B, r
    return rows


def large_relaxations(robot: str = "ur5", sizes: tuple[int, ...] = (10 ** 5, 10 ** 6),
                      tol: float = 1e-6, seed: int = 0, max_passes: int = 200,
                      log: Any = None) -> list[dict[str, Any]]:
    """The two relaxations over many candidates from the same start, per N: CPU time, passes
    over all candidates, inner iterations (Newton steps; REX: pair steps), KW gap, value.

    Both start from the relaxation of the first ``N / 10`` candidates (as in ``select``) and
    stop at the KW gap ``tol`` (REX also after ``max_passes`` passes). CPU time
    (``time.process_time``): the machine may be shared.
    """
    from .. import criteria as C
    from .. import load_example
    from .._threads import single_blas_thread
    from ..candidates import large, pipeline, relax, rex
    from ..candidates.scaling import Scale

    model = load_example(robot)
    B_all = model.weighted_jacobian(model.random_poses(max(sizes), np.random.default_rng(seed)))
    rows = []
    for N in sizes:
        B = B_all[:N]
        p = B.shape[2]
        M_all = large.information_sum(B)
        c = float(np.sqrt(p / (np.trace(M_all) / N)))
        S0 = pipeline._subsample(N)
        w0 = relax.relax(Scale(c, p).blocks(B[:S0.size]), C.D, tol=tol).weights
        B32 = large.as_float32(B)
        for name, fn in (("newton", large.relax_large), ("rex", rex.rex)):
            c0 = time.process_time()
            cap = 4000 if name == "newton" else max_passes
            with single_blas_thread():          # as in select: spinning BLAS threads cost CPU
                lr = fn(B, c, C.D, np.ones(p), tol, cap, S0, w0, None, B32)
            row = {"robot": robot, "N": N, "method": name, "cpu_s": time.process_time() - c0,
                   "passes": lr.rounds, "inner_iterations": lr.relax.iterations,
                   "kw_gap": lr.relax.gap, "value": lr.relax.value, "dropped": lr.dropped,
                   "converged": lr.relax.converged}
            if log is not None:
                log(f"  relaxation {name}: N = {N}: {row['cpu_s']:.1f} s CPU, {lr.rounds} passes, "
                    f"gap {lr.relax.gap:.2e}")
            rows.append(row)
        del B32
    return rows
