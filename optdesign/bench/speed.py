"""auto's quality and time, and its certified bounds, against independent references.

The references are not this package's solvers: ``benchmarks/references/make_references.py``
(a separate multistart for the best plan known, a separate approximate-design solver for the
optimum of the relaxation over the continuous box) writes ``results/references.json``, which
this section only reads. Each row states its target beside the figure measured here;
times are also given as multiples of the suite's baseline (one ``evaluate`` call) measured in
the same run (:func:`rescore` scores stored runs against refreshed references). A plan better
than the stored reference is reported as a fraction above 1 (the
reference is then no longer the best known: re-run the script).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..models import PlanarModel
from .common import Context, fmt, md_table, run_method

NAME = "speed"
TITLE = "Speed of auto and select, and how tight their certificates are, against independent references"

#: (row, robot, criterion, poses, options, target) of the auto runs; "quick" marks the quick subset.
AUTO_ROWS: tuple[tuple[str, str, str, int, dict[str, Any], str, bool], ...] = (
    ("paper tight, auto D", "paper-tight", "D", 12, {}, ">= 0.9999 of best known, default budget", True),
    ("paper tight, auto A", "paper-tight", "A", 12, {}, ">= 0.9999 of best known, default budget", False),
    ("paper tight, auto D, effort=3", "paper-tight", "D", 12, {"effort": 3},
     "more effort buys quality while not optimal", False),
    ("ur5, auto D, effort=3", "ur5", "D", 12, {"effort": 3}, "more effort buys quality", False),
    ("ladder x0.3, auto D", "paper-x0.3", "D", 12, {}, ">= 0.9999 of best known, default budget", False),
    ("ladder x0.3, auto A", "paper-x0.3", "A", 12, {}, ">= 0.9999 of best known, default budget", False),
    ("ladder all170, auto D", "paper-all170", "D", 12, {}, ">= 0.9999 of best known, default budget", False),
    ("ladder all170, auto A", "paper-all170", "A", 12, {}, ">= 0.9999 of best known, default budget", False),
    ("ur5, auto D", "ur5", "D", 12, {}, ">= 0.998 of best known, < 1 s", True),
    ("ur5, auto D", "ur5", "D", 20, {}, "< 1 s", False),
    ("ur5, auto D", "ur5", "D", 30, {}, "< 1 s", False),
    ("puma560, auto D", "puma560", "D", 12, {}, ">= 0.998 of best known, < 1 s", False),
    ("puma560, auto D", "puma560", "D", 20, {}, "< 1 s", False),
    ("puma560, auto D", "puma560", "D", 30, {}, "< 1 s", False),
    ("ur5, auto A", "ur5", "A", 20, {}, "< 2 s", False),
    ("irb120, auto D", "irb120", "D", 40, {}, "< 3 s", False),
    ("irb120, auto A", "irb120", "A", 40, {}, "< 5 s", False),
)
#: select on UR10-like candidates
SELECT_N = 1000
SELECT_TARGET_S = 0.3


def paper_tight() -> PlanarModel:
    """The paper's 6-link planar arm with tightened limits (a Rule-2 case: several ranges < pi).

    The same model as the ``tight`` fixture of ``tests/solvers/test_auto.py``.
    """
    from ..io import load_example

    paper = load_example("paper-6dof")
    lim = np.radians([[-140, 0], [-60, 60], [-45, 90], [-180, 180], [0, 120], [0, 150]])
    return PlanarModel(paper.link_lengths, lim[:, 0], lim[:, 1], paper.noise_std_m, name="paper-tight")


def load_model(name: str):  # noqa: ANN201
    """A shipped robot, ``paper-tight``, or a case of the ladder section (``paper-x0.3``, ``paper-all170``)."""
    from ..io import load_example

    if name == "paper-tight":
        return paper_tight()
    if name.startswith("paper-") and name not in ("paper-6dof", "paper-2dof"):
        from .ladder import cases

        return dict(cases())[name[len("paper-"):]]
    return load_example(name)


def load_references(ctx: Context) -> dict[str, Any]:
    """``references.json`` from the output folder, else from the source checkout's benchmarks/."""
    from . import checkout_dir

    home = checkout_dir()
    for folder in (ctx.results_dir, None if home is None else home / "results"):
        if folder is None:
            continue
        path = Path(folder) / "references.json"
        if path.is_file():
            return json.loads(path.read_text())
    return {"approx": {}, "best": {}}


def fraction(crit: str, value: float, ref: float | None, p: int) -> float | None:
    """The plan's fraction of a reference: D-efficiency ratio ``exp((ld - ld_ref)/p)``, A ``a_ref / a``."""
    if ref is None or value is None or not np.isfinite(value):
        return None
    return float(np.exp((value - ref) / p)) if crit == "D" else float(ref / value)


def _timed(ctx: Context, model: Any, row: tuple) -> dict[str, Any]:
    """One auto run of the row, with which kernels it ran on."""
    _, _, crit, k, opts, _, _ = row
    from .. import criteria
    from ..kernels import compiled
    from ..kernels.pose import KERNEL_NAMES
    from ..solvers.nlp.engine import get_engine

    lib = compiled.library_path(model, KERNEL_NAMES)
    cached = lib is not None and lib.is_file()
    r = run_method(model, k, "auto", crit, seed=ctx.seed, **opts)
    used = get_engine(model, k, criteria.get(crit, "bench")).compiled
    r["kernels"] = ("compiled (cached)" if cached and used else "compiled (built by this run)" if used
                    else "CasADi VM")
    return r


#: Later runs of a row (one with --quick); the median time is reported (the first run happens once).
LATER_RUNS = 3


def _auto_row(ctx: Context, row: tuple) -> dict[str, Any]:
    """Run auto for one row as the first run on this machine (empty disk cache, nothing in
    memory), then :data:`LATER_RUNS` times as a later run (a new process's view: the bounds and
    the compiled kernels the first run stored, its background tight bound included; nothing in
    memory), reporting the later runs' median time. The raw figures; the references are compared in
    :func:`score_row`."""
    from . import clear_memory_caches, fresh_caches
    from ..kernels import compiled
    from ..solvers import relax_cache

    label, robot, crit, k, opts, target, _ = row
    model = load_model(robot)
    with fresh_caches(stop_background=ctx.quick):   # a quick run waits for no background work
        first = _timed(ctx, model, row)
        if not ctx.quick:             # a quick run's later run reads what is ready, nothing more
            compiled.wait()
            relax_cache.wait()        # the tight bound the first run computes in the background
        later = []
        for _ in range(1 if ctx.quick else LATER_RUNS):   # repeatable: the median, as the baseline
            clear_memory_caches()
            later.append(_timed(ctx, model, row))
    times = sorted(x["time_s"] for x in later)
    r = {**later[0], "time_s": float(np.median(times))}
    same = all(first["q"] is not None and x["q"] is not None and np.array_equal(first["q"], x["q"])
               for x in later)
    b = r.get("bounds")
    ctx.log(f"  speed: {label} {k}: first run {first['time_s']:.2f} s, later run {r['time_s']:.2f} s "
            f"(median of {', '.join(f'{t:.2f}' for t in times)})")
    return {"row": label, "robot": robot, "criterion": crit, "poses": k, "options": opts, "target": target,
            "p": model.n_params, "status": r["status"], "time_s": r["time_s"], "time_x": ctx.ratio(r["time_s"]),
            "first_time_s": first["time_s"], "first_time_x": ctx.ratio(first["time_s"]),
            "first_status": first["status"], "same_plan": bool(same),
            "log_det": r["log_det"], "a_value": r["a_value"],
            "bound": None if b is None else (b.log_det_max if crit == "D" else b.a_min),
            "bound_source": None if b is None else b.source, "kernels": r["kernels"],
            "first_kernels": first["kernels"]}


def score_row(out: dict[str, Any], refs: dict[str, Any]) -> dict[str, Any]:
    """Add the fraction of the best plan known and the looseness of the bound against the references."""
    robot, crit, k, p = out["robot"], out["criterion"], out["poses"], out["p"]
    value = out["log_det"] if crit == "D" else out["a_value"]
    best = refs.get("best", {}).get(f"{robot}/{crit}/{k}")
    approx = refs.get("approx", {}).get(f"{robot}/{crit}", {}).get("by_poses", {}).get(str(k))
    out["best_known"] = None if best is None else best["value"]
    out["of_best_known"] = fraction(crit, value, out["best_known"], p)
    if approx is not None and out["bound"] is not None:
        key = "log_det_approx" if crit == "D" else "a_approx"
        # how much looser the certified bound is than the approximate optimum over the same box,
        # in the criterion's efficiency (D: p-th root); 0 means a reported efficiency is the true one
        out["approx_optimum"] = approx[key]
        looser = fraction(crit, out["bound"], approx[key], p)
        out["bound_looseness"] = None if looser is None else looser - 1
    return out


def _select_rows(ctx: Context) -> dict[str, Any]:
    import time

    from ..io import list_examples, load_example
    from .._select import select

    arm = "ur10" if "ur10" in list_examples()["robots"] else "ur5"
    model = load_example(arm)
    blocks = model.weighted_jacobian(model.random_poses(SELECT_N, np.random.default_rng(ctx.seed + 99)))
    ks = (12, 30) if ctx.quick else tuple(range(12, 31, 3))
    rows = []
    for k in ks:
        t0, c0 = time.perf_counter(), time.process_time()
        res = select(blocks, k, seed=ctx.seed)
        t, cpu = time.perf_counter() - t0, time.process_time() - c0
        rows.append({"k": k, "time_s": t, "cpu_s": cpu, "time_x": ctx.ratio(t), "status": res.status,
                     "d_efficiency": getattr(res, "efficiency", None)})
        ctx.log(f"  speed: select {arm} k={k}: {t:.2f} s")
    return {"arm": arm, "N": SELECT_N, "target_s": SELECT_TARGET_S, "rows": rows}


def run(ctx: Context) -> dict[str, Any]:
    rows = [r for r in AUTO_ROWS if r[6] or not ctx.quick]
    auto = [_auto_row(ctx, r) for r in rows]
    sel = _select_rows(ctx)
    from . import speed_cells

    cells = speed_cells.run(ctx)
    refs = load_references(ctx)      # read last: the references may be refreshed meanwhile
    out: dict[str, Any] = {"name": NAME, "references_generated": refs.get("generated"),
                           "auto": [score_row(a, refs) for a in auto], "select": sel,
                           "cells": cells}
    out["approx_gaps"] = {k: {"kw_gap_box": v.get("kw_gap_box"), "kw_gap_candidates": v.get("kw_gap_candidates")}
                          for k, v in refs.get("approx", {}).items()}
    return out


def markdown(d: dict[str, Any], baseline_s: float) -> str:
    lines = [f"References: `results/references.json` ({d.get('references_generated') or 'missing'}), "
             "from `benchmarks/references/make_references.py` (independent multistart and "
             "approximate-design solver, not this package's code).", ""]
    rows = []
    for r in d["auto"]:
        first = r.get("first_time_s")
        same = {True: "yes", False: "no"}.get(r.get("same_plan"), "-")
        rows.append([r["row"], r["poses"], r["status"], fmt(r["of_best_known"], ".5f"),
                     fmt(first, ".2f"), fmt(r.get("first_time_x"), ".0f"),
                     fmt(r["time_s"], ".2f"), fmt(r["time_x"], ".0f"), same,
                     fmt(r.get("bound_looseness"), ".2e"), r["target"]])
    lines.append("First run: the first call on this machine (empty disk cache: it computes the robot's "
                 "bound, starts compiling its kernels, which it uses once ready, and starts the tight "
                 "bound in the background). Later run: any call after it, at any pose count (a new "
                 "process: the bounds and the compiled kernels read from the disk cache), the median "
                 + (f"time of {LATER_RUNS}" if not d.get("quick") else "one run (quick run: it does not wait "
                    "for the background kernels and tight bound, so it may run without them)")
                 + "; the bound column is the later run's. Times in s and as "
                 "multiples of the baseline; same plan: whether every run returned the same poses.")
    lines.append("")
    lines.append(md_table(["case", "poses", "status", "of best known", "first run (s)", "first (x baseline)",
                           "later run (s)", "later (x baseline)", "same plan",
                           "bound looser than approx. optimum", "target"], rows))
    s = d["select"]
    lines += ["", f"`select`, {s['N']} {s['arm']} candidates (target < {s['target_s']} s per k on an idle "
              "machine; FIGAROH's time is in the peers section):", ""]
    lines.append(md_table(["k", "status", "D-eff (own bound)", "time (s)", "time (x baseline)"],
                          [[r["k"], r["status"], fmt(r.get("d_efficiency"), ".4f"), fmt(r["time_s"], ".3f"),
                            fmt(r["time_x"], ".0f")] for r in s["rows"]]))
    if d.get("cells"):
        from . import speed_cells

        lines.append(speed_cells.markdown(d["cells"]))
    if d.get("approx_gaps"):
        lines += ["", "KW gaps the reference approximate designs reach (over their candidates / "
                  "with the box maxima of the sensitivity): " + "; ".join(
                      f"{k} {fmt(v['kw_gap_candidates'], '.1e')} / {fmt(v['kw_gap_box'], '.1e')}"
                      for k, v in d["approx_gaps"].items()) + "."]
    return "\n".join(lines)


def rescore(out_dir: str | Path) -> Path:
    """Score a stored ``results/speed.json`` against the current references and rewrite REPORT.md.

    The auto runs are the expensive part; the references (``make_references.py``) can be
    refreshed afterwards without running them again. ``out_dir`` is the benchmark folder to
    rewrite (``"benchmarks"`` for the committed one): it is never assumed.
    """
    from . import write_report
    from ..errors import InvalidInputError
    from ..formats.files import atomic_write

    out = Path(out_dir)
    path = out / "results" / "speed.json"
    if not path.is_file():
        raise InvalidInputError(f"rescore: no stored speed run {str(path)!r}.")
    data = json.loads(path.read_text())
    ctx = Context(quick=bool(data.get("quick")), out_dir=out, verbose=False)
    refs = load_references(ctx)
    data["references_generated"] = refs.get("generated")
    data["auto"] = [score_row(a, refs) for a in data["auto"]]
    data["approx_gaps"] = {k: {"kw_gap_box": v.get("kw_gap_box"), "kw_gap_candidates": v.get("kw_gap_candidates")}
                           for k, v in refs.get("approx", {}).items()}
    atomic_write(path, json.dumps(data, indent=1) + "\n")
    return write_report(out)


def refresh_cells(out_dir: str | Path) -> Path:
    """Run the cell part of the section (:mod:`.speed_cells`) alone and store it in the stored
    ``results/speed.json`` of ``out_dir`` (``"benchmarks"`` for the committed one: never
    assumed), then rewrite REPORT.md; the auto rows are not run again."""
    from . import speed_cells, write_report
    from ..errors import InvalidInputError
    from ..formats.files import atomic_write
    from .common import jsonable

    out = Path(out_dir)
    path = out / "results" / "speed.json"
    if not path.is_file():
        raise InvalidInputError(f"refresh_cells: no stored speed run {str(path)!r}.")
    data = json.loads(path.read_text())
    ctx = Context(quick=bool(data.get("quick")), out_dir=out, baseline_s=data.get("baseline_s", float("nan")))
    data["cells"] = speed_cells.run(ctx)
    atomic_write(path, json.dumps(jsonable(data), indent=1) + "\n")
    return write_report(out)
