"""The ``speed`` section's part for measuring cells: first and later runs, CPU time.

Each case is timed in CPU seconds of this process and of the processes it waits for (the
proven box bound computed beside a design is one), so that the figures hold on a loaded
machine; the compiler a first run starts in the background (once per robot + cell) is not
counted. A first run starts with an empty disk cache and nothing in memory; a later run is a
new process's view after one first run (its bounds and compiled kernels on disk, nothing in
memory). Each figure is the median of :data:`REPEATS` runs, also stated as a multiple of a
fixed numpy workload timed the same way in the same run (:func:`numpy_unit`), so that
machines compare. The figures of every plan (both efficiencies, the exact cell check) are
kept beside the times.
"""

from __future__ import annotations

import resource
import time
from typing import Any, Callable

import numpy as np

from .common import Context, fmt, md_table

#: (case, robot, criterion, poses, target) of the designs; "quick" marks the quick subset.
DESIGN_ROWS: tuple[tuple[str, str, str, int, str, bool], ...] = (
    ("ur5-cell, auto D", "ur5-cell", "D", 20, "<= 2 s first run (idle, 2 cores)", False),
    ("ur5-cell, auto D", "ur5-cell", "D", 12, "quick run only", True),
    ("FANUC tracker cell, auto D", "fanuc-lrmate200id-cell", "D", 30, "<= 5 s first run", False),
)
#: The tracker cell of the evaluate and fewest-poses rows (and its pose count).
TRACKER, TRACKER_POSES = "fanuc-lrmate200id-cell", 30
#: Runs of each figure (the median is reported); one in a quick run, and for the fewest-poses
#: sweep (many designs).
REPEATS = 3
#: Longest wait (s) for the kernel builds of a first run before its later runs.
COMPILE_WAIT_S = 300.0


def cpu_now() -> float:
    """CPU seconds so far of this process and of the children it has waited for."""
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + ch.ru_utime + ch.ru_stime


def numpy_unit(blocks: int = 5, repeats: int = 10) -> float:
    """CPU seconds of a fixed numpy workload (no optdesign code): the smallest of ``blocks``
    medians of ``repeats`` runs (load only adds time)."""
    rng = np.random.default_rng(0)
    B = rng.standard_normal((200, 3, 25))
    meds = []
    for _ in range(blocks):
        ts = []
        for _ in range(repeats):
            t = time.process_time()
            for _ in range(20):
                M = np.einsum("kri,krj->ij", B, B)
                L = np.linalg.cholesky(M)
                X = B.reshape(-1, 25) @ np.linalg.inv(L).T
                (X @ X.T).sum()
            ts.append(time.process_time() - t)
        meds.append(float(np.median(ts)))
    return min(meds)


def _timed(fn: Callable[[], Any]) -> tuple[Any, float]:
    c0 = cpu_now()
    out = fn()
    return out, cpu_now() - c0


def _plan_figures(model: Any, res: Any) -> dict[str, Any]:
    ev = res.evaluation
    q = None if res.plan is None else res.plan.q
    return {"status": res.status, "d_eff": None if ev is None else ev.d_efficiency,
            "a_eff": None if ev is None else ev.a_efficiency,
            "box_d_eff": None if ev is None else ev.box_d_efficiency,
            "box_a_eff": None if ev is None else ev.box_a_efficiency,
            "log_det": None if ev is None else ev.log_det,
            "feasible": q is not None and bool(model.cell.feasible(model, q).all()),
            "task_rms_m": None if ev is None else ev.task_rms_m,
            "box_bound": res.info.get("box_bound", "reported")}


def _first_and_later(ctx: Context, run: Callable[[], Any]
                     ) -> tuple[list[float], list[float], Any, Any]:
    """(first-run CPU times, later-run CPU times, the first and the last outputs)."""
    from . import clear_memory_caches, fresh_caches
    from ..kernels import compiled

    n = 1 if ctx.quick else REPEATS
    firsts, laters, first_out, last = [], [], None, None
    for i in range(n):
        # every first run but the last stops its background builds (a later run waits for them);
        # a quick run's later run reads what is ready, so its builds are stopped, not waited for
        keep = i == n - 1
        with fresh_caches(stop_background=ctx.quick or not keep):
            out, t = _timed(run)
            firsts.append(t)
            first_out = out if first_out is None else first_out
            if keep:
                if not ctx.quick:        # a quick run's later run reads what is ready, nothing more
                    compiled.wait(COMPILE_WAIT_S)
                for _ in range(n):
                    clear_memory_caches()
                    last, t = _timed(run)
                    laters.append(t)
    return firsts, laters, first_out, last


def _design_row(ctx: Context, row: tuple) -> dict[str, Any]:
    from .._design import design
    from ..io import load_example

    label, robot, crit, m, target, _ = row
    model = load_example(robot)
    firsts, laters, first, later = _first_and_later(
        ctx, lambda: design(model, m, criterion=crit, seed=ctx.seed))
    out = {"case": label, "robot": robot, "poses": m, "target": target,
           "first_cpu_s": float(np.median(firsts)), "later_cpu_s": float(np.median(laters)),
           "first_runs": firsts, "later_runs": laters,
           "first": _plan_figures(model, first), "later": _plan_figures(model, later),
           "same_plan": bool(np.array_equal(first.plan.q, later.plan.q)),
           "plan_q": np.asarray(later.plan.q).tolist()}
    ctx.log(f"  speed (cells): {label} {m}: first {out['first_cpu_s']:.2f} s CPU, later "
            f"{out['later_cpu_s']:.2f} s CPU")
    return out


def _evaluate_row(ctx: Context, plan: Any) -> dict[str, Any]:
    """``evaluate`` of a plan of the tracker cell in a new cell (nothing known) and again."""
    from .._evaluate import evaluate
    from . import clear_memory_caches, fresh_caches
    from ..io import load_example

    model = load_example(TRACKER)
    plan = np.asarray(plan, dtype=float)
    m = plan.shape[0]
    n = REPEATS
    new, again = [], []
    for _ in range(n):
        with fresh_caches(stop_background=True):
            ev, t = _timed(lambda: evaluate(model, plan))
            new.append(t)
            clear_memory_caches()                # a new process: the disk cache only
            ev2, t2 = _timed(lambda: evaluate(model, plan))
            again.append(t2)
    out = {"case": "evaluate, tracker cell", "robot": TRACKER, "poses": m,
           "new_cpu_s": float(np.median(new)), "again_cpu_s": float(np.median(again)),
           "new_runs": new, "again_runs": again, "d_eff": ev.d_efficiency,
           "box_d_eff": ev.box_d_efficiency, "same_figures": bool(ev.d_efficiency == ev2.d_efficiency
                                                                  and ev.box_d_efficiency == ev2.box_d_efficiency),
           "target": "<= 3 s new cell, <= 0.5 s again"}
    ctx.log(f"  speed (cells): evaluate new {out['new_cpu_s']:.2f} s, again {out['again_cpu_s']:.2f} s CPU")
    return out


def _fewest_row(ctx: Context, one_design_s: float, ref_rms_m: float) -> dict[str, Any]:
    """Fewest poses of the tracker cell for the position RMS its 30-pose plan reaches (x 1.1)."""
    from .._fewest import fewest_poses
    from ..io import load_example
    from . import fresh_caches

    model = load_example(TRACKER)
    target = 1.1 * float(ref_rms_m)
    with fresh_caches(stop_background=True):    # one first run: a sweep is many designs
        res, t = _timed(lambda: fewest_poses(model, target_rms_m=target, seed=ctx.seed,
                                             max_poses=TRACKER_POSES))
    firsts = [t]
    t = float(np.median(firsts))
    out = {"case": "fewest poses, tracker cell, D", "robot": TRACKER, "target_rms_m": target,
           "poses": res.poses, "met": bool(res.met), "designs": len(res.sweep),
           "first_cpu_s": t, "first_runs": firsts,
           "of_one_design": None if not one_design_s else t / one_design_s,
           "target": "<= 3x one design (first run)"}
    ctx.log(f"  speed (cells): fewest poses {res.poses} in {t:.2f} s CPU ({len(res.sweep)} designs)")
    return out


def run(ctx: Context) -> dict[str, Any]:
    """The cell part of the speed section (a quick run: one small design and evaluate)."""
    unit = numpy_unit()
    rows = [_design_row(ctx, r) for r in DESIGN_ROWS if r[5] == ctx.quick]
    out: dict[str, Any] = {"numpy_unit_cpu_s": unit, "designs": rows, "evaluate": None,
                           "fewest": None}
    tracker = next((r for r in rows if r["robot"] == TRACKER), None)
    if tracker is not None:         # the quick run: one small design, first and later
        out["evaluate"] = _evaluate_row(ctx, tracker["plan_q"])
        out["fewest"] = _fewest_row(ctx, tracker["first_cpu_s"], tracker["first"]["task_rms_m"])
    out["numpy_unit_cpu_s_after"] = numpy_unit()
    return out


def _x(t: float | None, unit: float) -> str:
    return "-" if t is None or not unit > 0 else fmt(t / unit, ".0f")


def markdown(d: dict[str, Any]) -> str:
    """The cell part's tables."""
    unit = float(d["numpy_unit_cpu_s"])
    lines = ["", f"Measuring cells, CPU seconds (this process and the processes it waits for; the "
             f"median of {REPEATS} runs, one in a quick run) and multiples of a fixed numpy workload "
             f"timed the same way in the same run ({unit * 1e3:.1f} ms). First run: an empty disk "
             "cache, nothing in memory; later run: a new process after one first run. D and A "
             "efficiency against the estimate over the cell's feasible poses / against the proven "
             "box bound; feasible: every pose passes the exact check.", ""]
    rows = []
    for r in d["designs"]:
        f, lt = r["first"], r["later"]
        rows.append([r["case"], r["poses"], fmt(r["first_cpu_s"], ".2f"), _x(r["first_cpu_s"], unit),
                     fmt(r["later_cpu_s"], ".2f"), _x(r["later_cpu_s"], unit),
                     f"{fmt(lt['d_eff'], '.4f')} / {fmt(lt['a_eff'], '.4f')}",
                     f"{fmt(lt['box_d_eff'], '.4f')} / {fmt(lt['box_a_eff'], '.4f')}",
                     "yes" if f["feasible"] and lt["feasible"] else "no",
                     "yes" if r["same_plan"] else "no", r["target"]])
    lines.append(md_table(["case", "poses", "first run (s CPU)", "first (x numpy)", "later run (s CPU)",
                           "later (x numpy)", "D / A eff (estimate)", "D / A eff (box)", "feasible",
                           "same plan", "target"], rows))
    e = d.get("evaluate")
    lines += [] if not e else ["", f"`evaluate` of a {e['poses']}-pose plan of the tracker cell: new cell "
              f"{fmt(e['new_cpu_s'], '.2f')} s CPU ({_x(e['new_cpu_s'], unit)} x numpy), again "
              f"{fmt(e['again_cpu_s'], '.2f')} s CPU ({_x(e['again_cpu_s'], unit)} x numpy); the same "
              f"figures both times: {'yes' if e['same_figures'] else 'no'} (target {e['target']})."]
    fw = d.get("fewest")
    if fw:
        lines += ["", f"Fewest poses in the tracker cell for a position RMS of "
                  f"{fw['target_rms_m'] * 1e3:.4f} mm: {fw['poses']} poses ({fw['designs']} designs), "
                  f"first run (one) {fmt(fw['first_cpu_s'], '.2f')} s CPU ({_x(fw['first_cpu_s'], unit)} x numpy, "
                  f"{fmt(fw['of_one_design'], '.2f')} x one first-run design of {TRACKER_POSES} poses; "
                  f"target {fw['target']})."]
    return "\n".join(lines)
