"""The figures README.md and docs/ quote, generated from the stored results.

Two kinds, both from ``benchmarks/results/*.json`` (and the stored experiment
``benchmarks/experiments/results/nlp.json``), never typed by hand:

* the README's benchmark table, between :data:`TABLE_BEGIN` and :data:`TABLE_END`:
  :func:`readme_table` writes it and :func:`update_readme` puts it in place (the report
  writer does so when it refreshes the checkout's committed folder);
* figures quoted in prose (:func:`quoted_phrases`): each a phrase rendered from the results
  that must appear verbatim in the file it names; ``tests/docs/test_figures.py`` checks
  them, and a stale phrase fails with the text to put in its place.

A row or phrase whose result is not stored is left out (and the test says so), never
filled by an old figure.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Callable

TABLE_BEGIN = ("<!-- benchmark table: generated from benchmarks/results/*.json by optdesign.bench.published "
               "(python benchmarks/run.py --out benchmarks); do not edit by hand -->")
TABLE_END = "<!-- end of the generated benchmark table -->"

Results = dict[str, dict[str, Any]]


def load_results(folder: Path) -> Results:
    """Every ``results/*.json`` of a benchmark folder, by section name (``references`` too), and the
    stored NLP multistart experiment as ``nlp_experiment`` when the folder is a checkout's."""
    out: Results = {}
    for path in sorted((Path(folder) / "results").glob("*.json")):
        out[path.stem] = json.loads(path.read_text())
    nlp = Path(folder) / "experiments" / "results" / "nlp.json"
    if nlp.is_file():
        out["nlp_experiment"] = json.loads(nlp.read_text())
    return out


def _rng(values: list[float], spec: str, unit: str = "") -> str:
    """``lo-hi`` of the values in one format (one value when they print the same)."""
    lo, hi = format(min(values), spec), format(max(values), spec)
    return (lo if lo == hi else f"{lo}-{hi}") + unit


def _pct(x: float, digits: int = 1) -> str:
    return f"{100 * x:.{digits}f} %"


# -- the rows of the README table ----------------------------------------------------------------
def _table1(r: Results) -> list[tuple[str, str]]:
    d = r["table1"]
    cols, paper = d["columns"], d["paper"]
    worst = max(abs(cols[k][c][i] - paper[k][c][i]) / paper[k][c][i]
                for k in ("regular", "random") for c in ("dq_mdeg", "dL_mm") for i in range(6))
    digits = {"dq_mdeg": 2, "dL_mm": 3}
    exact = all(round(cols["proposed"][c][i], n) == paper["proposed"][c][i]
                for c, n in digits.items() for i in range(6))
    mc = d["monte_carlo"]
    first = "every printed digit" if exact else "NOT every printed digit"
    return [("Table 1, proposed plan", f"{first}; regular and random columns within {_pct(worst)} "
             f"({d['draws']['regular']['draws']} draws)"),
            (f"Monte-Carlo, {mc['runs']} nonlinear calibrations",
             f"empirical std = predicted std within {_pct(mc['max_dev'])} for every parameter "
             f"(one ratio's standard error {_pct(mc['ratio_se'])})")]


def _fig1(r: Results) -> list[tuple[str, str]]:
    d = r["fig1"]
    return [("Fig. 1, 2-dof arm", f"worst-case rho {d['worst_mm']['optimal']:.4f} mm (paper "
             f"{d['paper_worst_mm']['optimal']}) and {d['worst_mm']['poor']:.2f} mm for elbows "
             f"{d['poor_delta_deg']:.0f} deg apart (paper {d['paper_worst_mm']['poor']})")]


def _scaling_pattern(r: Results) -> list[tuple[str, str]]:
    pat = r["scaling"].get("pattern")
    if not pat:
        return []
    cells = " / ".join(f"{p['cpu_s'] * 1e3:.2g} ms" for p in pat)
    names = " / ".join(f"{p['robot']} ({p['poses']} poses)" for p in pat)
    return [(f"`pattern_plan`, {names}", f"{cells} CPU per call (mean of {pat[0]['repeats']} calls)")]


def _speed_row(d: dict, label: str, k: int) -> dict | None:
    return next((a for a in d["auto"] if a["row"] == label and a["poses"] == k), None)


def _tight(r: Results) -> list[tuple[str, str]]:
    d = r["speed"]
    D, A = _speed_row(d, "paper tight, auto D", 12), _speed_row(d, "paper tight, auto A", 12)
    if D is None or A is None:
        return []
    text = (f"`auto` {D['time_s']:.2f} s (D, {D['status']}) and {A['time_s']:.2f} s (A, {A['status']}), "
            f"{D['of_best_known']:.4f} / {A['of_best_known']:.4f} of the best plan an independent "
            "multistart finds")
    nlp = r.get("nlp_experiment")
    tight = [c for c in (nlp or {}).get("cases", []) if c["case"] == "tightened limits"]
    if len(tight) == 2:
        cd, ca = (next(c for c in tight if c["criterion"] == k) for k in ("D", "A"))
        rd, ra = cd["random"], ca["random"]
        reached = all(c.get("target", {}).get("auto_reaches_best_random") for c in (cd, ca))
        text += (f"; {rd['runs']} random-start IPOPT runs take {rd['total_s']:.1f} s and {ra['total_s']:.1f} s "
                 f"in all, and {rd['hits_of_best']} and {ra['hits_of_best']} of them reach the best of the runs"
                 + (", which `auto` reached" if reached else "") + " (`experiments/results/nlp.json`)")
    return [("paper-6dof, limits tightened (several ranges < pi), 12 poses", text)]


def _spatial_speed(r: Results) -> list[tuple[str, str]]:
    d = r["speed"]
    rows = {(a["robot"], a["criterion"], a["poses"]): a for a in d["auto"] if not a["options"]}
    ur5 = [rows[("ur5", "D", k)] for k in (12, 20, 30) if ("ur5", "D", k) in rows]
    puma = [rows[("puma560", "D", k)] for k in (12, 20, 30) if ("puma560", "D", k) in rows]
    if not ur5 or not puma:
        return []
    frac = lambda xs: _rng([min(1.0, x["of_best_known"]) for x in xs], ".3f")  # noqa: E731
    above = max(x["of_best_known"] for x in puma) - 1
    first = lambda xs: _rng([x["first_time_s"] for x in xs], ".2f", " s")  # noqa: E731
    later = lambda xs: _rng([x["time_s"] for x in xs], ".2f", " s")  # noqa: E731
    text = (f"{frac(ur5)} / {frac(puma)} of the best plan an independent multistart finds (`speed` section, "
            "default effort" + (f"; Puma plans beat the stored reference by up to {_pct(above, 3)}" if above > 0
                                else "") +
            f"); the first run on a robot (it compiles its kernels and computes its bound beside the search) "
            f"{first(ur5)} / {first(puma)}, every later run {later(ur5)} / {later(puma)}")
    extra = []
    for key, name in ((("ur5", "A", 20), "UR5 A 20 poses"), (("irb120", "D", 40), "IRB 120 40 poses D"),
                      (("irb120", "A", 40), "A")):
        if key in rows:
            extra.append(f"{name} {rows[key]['first_time_s']:.2f} / {rows[key]['time_s']:.2f} s")
    if extra:
        text += "; " + ", ".join(extra)
    text += f" (first / later; later runs the median of three; load average {d.get('load_avg_1min', 0):.1f} " \
            f"on {d.get('cpus', '?')} CPUs)"
    return [(f"UR5 / Puma 560, {ur5[0]['poses']}-{ur5[-1]['poses']} poses, `auto`", text)]


def _bounds(r: Results) -> list[tuple[str, str]]:
    d = r["speed"]
    rows = {(a["robot"], a["criterion"]): a for a in d["auto"] if not a["options"] and a.get("bound_looseness")
            is not None}
    parts = [f"{name} {rows[key]['bound_looseness']:.1e}" for key, name in
             ((("ur5", "D"), "UR5 D"), (("puma560", "D"), "Puma 560 D"), (("ur5", "A"), "UR5 A"),
              (("irb120", "D"), "IRB 120 D"), (("irb120", "A"), "IRB 120 A")) if key in rows]
    if not parts:
        return []
    return [("certified bound, later runs of `auto`", "looser than an independent approximate-design optimum over "
             "the joint box by " + ", ".join(parts) + " (in D- or A-efficiency; `speed` section)")]


def _cells(r: Results) -> list[tuple[str, str]]:
    d = r["cells"]
    cases = [c for c in d["cases"] if c["robot"] == "ur5-cell"]
    if not cases:
        return []
    feasible = all(x["feasible_fraction"] == 1.0 for c in d["cases"] for x in c["rows"])
    auto = [next(x for x in c["rows"] if x["method"] == "auto") for c in cases]
    at20 = next((a for c, a in zip(cases, auto) if c["m"] == 20), None)
    sizes = "/".join(str(c["m"]) for c in cases)
    text = (("every pose of every method feasible (exact check)" if feasible
             else "NOT every pose feasible") +
            f"; `auto` {_rng([a['d_eff'] for a in auto], '.3f')} against the sampled feasible-set bound "
            f"(not a proof: `{auto[0]['status']}`)" +
            (f", {at20['seconds']:.2f} s at 20 poses" if at20 else "") +
            f"; best of 100 random feasible sets {_rng([c['random_best_d_eff'] for c in cases], '.2f')}")
    u = d.get("user_candidates")
    if u:
        text += f"; {u['m']} of {u['n_candidates']} user candidates in {u['seconds']:.2f} s"
    return [(f"`ur5-cell`, {sizes} poses", text)]


def _sequential(r: Results) -> list[tuple[str, str]]:
    d = r["sequential"]
    a = d["augmentation"]
    robot = {"irb120": "IRB 120"}.get(a.get("robot", "irb120"), a.get("robot"))
    out = [(f"augmentation, {robot}, {a['measured']} measured + {a['new']}",
            f"log det {a['augmented_log_det']:.2f} for the {a['measured'] + a['new']}, against "
            f"{a['ignoring_log_det']:.2f} when the {a['new']} ignore the {a['measured']} and "
            f"{a['workaround_log_det']:.2f} by hand (the Cholesky factor of the {a['measured']} on every "
            f"candidate); {a['measured'] + a['new']} from scratch: {a['scratch18_log_det']:.2f}")]
    t = next((x for x in d["target"] if x["target_mm"] == 0.03), None)
    if t is not None:
        below = t["poses"] - 1
        ok = t["poses"] == t["closed_form"] and below in t["sweep"]
        out.append(("fewest poses, paper-6dof", f"{t['poses']} poses for {t['target_mm']} mm, {below} do not "
                    f"(sigma / sqrt(m){', exact' if ok else ''})"))
    return out


def _ordering(r: Results) -> list[tuple[str, str]]:
    d = r["ordering"]
    rows = [x for x in d["rows"] if x.get("ordered_s") is not None]
    if not rows:
        return []
    exact = all(x["status"] == "optimal" for x in rows if x["m"] <= 12)
    never_longer = all(x["ordered_s"] <= x["nn2opt_s"] + 1e-9 for x in rows if x.get("nn2opt_s") is not None)
    big = max(x["m"] for x in rows)
    free = [x["order_time_s"] for x in rows if x["m"] == big and not x["cell"]]
    cell = {x["robot"]: x["order_time_s"] for x in rows if x["m"] == big and x["cell"]}
    saved = [1 - x["ordered_s"] / x["designed_s"] for x in rows if x.get("designed_s")]
    robots = sorted({x["robot"] for x in rows if not x["cell"]})
    text = ("exact at 12 poses (Held-Karp)" if exact else "NOT exact at 12 poses") + \
        (", never longer than nearest neighbour + 2-opt" if never_longer else ", SOMETIMES longer than NN + 2-opt")
    text += f"; {big} poses in {_rng(free, '.2f', ' s')} CPU without a cell"
    if "ur5-cell" in cell:
        text += f", {cell['ur5-cell']:.2f} s in `ur5-cell`"
    if "ur5-urdf-cell" in cell:
        text += f", {cell['ur5-urdf-cell']:.2f} s with URDF collision shapes (`ur5-urdf-cell`)"
    if saved:
        text += f"; {_rng([100 * s for s in saved], '.1f')} % of the run time saved"
    names = {"ur5": "UR5", "puma560": "Puma 560", "irb120": "IRB 120"}
    sizes = sorted({x["m"] for x in rows})
    return [(f"ordering, {' / '.join(names.get(n, n) for n in robots)} and the shipped cells, "
             f"{sizes[0]}-{sizes[-1]} poses", text)]


def _peers(r: Results) -> list[tuple[str, str]]:
    d = r["peers"]
    own = [x["optdesign"] for x in d["rows"] if x["optdesign"].get("status") == "ok"]
    if not own:
        return []
    ks = [x["k"] for x in d["rows"]]
    text = (f"relaxation + exchange {_rng([x['time_s'] for x in own], '.2f', ' s')}, D-efficiency "
            f"{_rng([x['d_eff'] for x in own], '.3f')}")
    if d.get("figaroh") == "ok":
        top = [x["figaroh_topk"]["d_eff"] for x in d["rows"] if x.get("figaroh_topk")]
        text += f"; FIGAROH's relaxation {d['figaroh_time_s']:.0f} s in the same run for {_rng(top, '.2f')} (top-k)"
    return [(f"`select`, {d['N']} {d['arm'].upper()} candidates, k = {ks[0]}-{ks[-1]}", text)]


def _speed_select(r: Results) -> list[tuple[str, str]]:
    s = r["speed"]["select"]
    rows = s["rows"]
    if not rows:
        return []
    later = [x["time_s"] for x in rows[1:]]
    text = f"{rows[0]['time_s']:.2f} s for the first k"
    if later:
        text += f", {_rng(later, '.2f', ' s')} for each later one (the relaxation is shared)"
    text += f", D-efficiency {_rng([x['d_efficiency'] for x in rows], '.3f')} against its own bound"
    return [(f"`select`, {s['N']} {s['arm'].upper()} candidates, k = {rows[0]['k']}-{rows[-1]['k']}", text)]


def _scaling_big(r: Results) -> list[tuple[str, str]]:
    c = r["scaling"]["candidates"]
    big = max(c, key=lambda x: x["N"])
    sel = big["select"]
    if sel.get("status") != "ok":
        return []
    exp = round(math.log10(big["N"]))
    n = f"10^{exp}" if 10 ** exp == big["N"] else str(big["N"])
    return [(f"`select`, {n} candidates (paper-6dof, k = {big['k']})",
             f"{sel['time_s']:.2f} s, D-efficiency {sel['d_eff']:.3f} against its bound (greedy "
             f"{big['greedy']['d_eff']:.3f}); the bound alone {big['bound_time_s']:.1f} s")]


def _speed_cells(r: Results) -> list[tuple[str, str]]:
    c = r["speed"].get("cells")
    if not c or not c.get("designs"):
        return []
    unit = float(c["numpy_unit_cpu_s"])

    def t(x: float) -> str:
        return f"{x:.1f} s ({x / unit:.0f}x)"

    parts = [f"`{d['robot']}` {d['poses']} poses first run {t(d['first_cpu_s'])}, later "
             f"{t(d['later_cpu_s'])}" for d in c["designs"]]
    e, f = c.get("evaluate"), c.get("fewest")
    if e:
        parts.append(f"`evaluate` new cell {t(e['new_cpu_s'])}, again {t(e['again_cpu_s'])}")
    if f:
        parts.append(f"fewest poses {f['poses']} in {t(f['first_cpu_s'])}, "
                     f"{f['of_one_design']:.1f}x one design")
    ok = all(d[k]["feasible"] for d in c["designs"] for k in ("first", "later"))
    return [("measuring cells, CPU time (x a numpy workload)",
             "; ".join(parts) + ("; every pose feasible (exact check)" if ok else "; NOT every pose feasible")
             + " (`speed` section, medians of 3)")]


#: (sections needed, row maker) in the order of the table.
ROWS: tuple[tuple[tuple[str, ...], Callable[[Results], list[tuple[str, str]]]], ...] = (
    (("table1",), _table1), (("fig1",), _fig1), (("scaling",), _scaling_pattern), (("speed",), _tight),
    (("speed",), _spatial_speed), (("speed",), _bounds), (("cells",), _cells), (("sequential",), _sequential),
    (("ordering",), _ordering), (("peers",), _peers), (("speed",), _speed_select), (("scaling",), _scaling_big),
    (("speed",), _speed_cells),
)


def readme_table(results: Results) -> str:
    """The README's benchmark table (markdown, no markers) from stored results."""
    lines = ["| case | result |", "|---|---|"]
    for needs, make in ROWS:
        if all(n in results for n in needs):
            for case, text in make(results):
                lines.append(f"| {case} | {text} |")
    return "\n".join(lines)


def replace_between(text: str, begin: str, end: str, body: str) -> str:
    """``text`` with what lies between the marker lines ``begin`` and ``end`` replaced by ``body``.

    Raises ValueError when the markers are missing or out of order.
    """
    i, j = text.find(begin), text.find(end)
    if i < 0 or j < i:
        raise ValueError("markers of the generated block not found")
    return text[:i + len(begin)] + "\n" + body + "\n" + text[j:]


def update_readme(readme: Path, results: Results) -> bool:
    """Rewrite the generated table of ``readme`` from ``results``; whether the file changed."""
    from ..formats.files import atomic_write

    old = readme.read_text()
    new = replace_between(old, TABLE_BEGIN, TABLE_END, readme_table(results))
    if new != old:
        atomic_write(readme, new)
    return new != old


# -- figures quoted in prose ---------------------------------------------------------------------
def normalise(text: str) -> str:
    """Runs of white space as one space: a phrase may be wrapped anywhere in the markdown source."""
    return " ".join(text.split())


def quoted_phrases(results: Results) -> list[tuple[str, str, str]]:
    """(file relative to the checkout, result it comes from, phrase) of every figure quoted in prose.

    Each phrase must appear in its file, line breaks and indentation aside (:func:`normalise`);
    one whose result is not stored is left out.
    """
    out: list[tuple[str, str, str]] = []
    if "speed" in results:
        d = results["speed"]
        ur5, irb = _speed_row(d, "ur5, auto D", 12), _speed_row(d, "irb120, auto A", 40)
        if ur5 and irb:
            out.append(("README.md", "speed.json",
                        f"UR5 `auto` at 12 poses takes {ur5['first_time_s']:.1f} s on the first run and "
                        f"{ur5['time_s']:.2f} s on every later one, IRB 120 at 40 poses (A) "
                        f"{irb['first_time_s']:.1f} s and {irb['time_s']:.1f} s"))
        if ur5 and ur5.get("bound_looseness") is not None:
            out.append(("README.md", "speed.json",
                        f"(UR5 D: {ur5['bound_looseness']:.1e} looser than an independent approximate-design "
                        "optimum)"))
    if "sequential" in results:
        a = results["sequential"]["augmentation"]
        out.append(("docs/sequential.md", "sequential.json",
                    f"10 random measured poses + 8 augmented give log det {a['augmented_log_det']:.2f} for the "
                    f"18 (exchange), against {a['workaround_log_det']:.2f} for the hand workaround"))
        out.append(("docs/sequential.md", "sequential.json",
                    f"{a['ignoring_log_det']:.2f} when the 8 are designed ignoring the 10, and "
                    f"{a['scratch18_log_det']:.2f} for 18 designed from scratch"))
    if "cells" in results:
        at20 = [next(x for x in c["rows"] if x["method"] == "auto") for c in results["cells"]["cases"]
                if c["robot"] == "ur5-cell" and c["m"] == 20]
        if at20:
            out.append(("docs/cell.md", "cells.json",
                        f"(`auto` on `ur5-cell`, 20 poses: {at20[0]['d_eff']:.4f}, the"))
    if "ordering" in results:
        rows = {(x["robot"], x["m"]): x for x in results["ordering"]["rows"]}
        cell = [rows.get(("ur5-cell", m)) for m in (12, 20, 30, 60)]
        if all(cell) and not results["ordering"].get("quick"):
            out.append(("docs/ordering.md", "ordering.json",
                        "ordering a designed plan takes " + " / ".join(f"{x['order_time_s']:.2f}" for x in cell) +
                        " CPU s at 12 / 20 / 30 / 60 poses"))
        free = [x["order_time_s"] for x in results["ordering"]["rows"] if x["m"] == 60 and not x["cell"]]
        if free and max(free) < 1.0:
            out.append(("docs/ordering.md", "ordering.json", "60 poses take well under a CPU second without a cell"))
        urdf = rows.get(("ur5-urdf-cell", 60))
        if urdf:
            out.append(("docs/ordering.md", "ordering.json",
                        f"its 60-pose plan takes {urdf['order_time_s']:.1f} CPU s"))
    return out
