"""Peers: FIGAROH's pose selection and a plain greedy against optdesign, k = 12..30 of 1000 candidates."""

from __future__ import annotations

import io
import time
import warnings
from contextlib import redirect_stderr, redirect_stdout
from typing import Any

import numpy as np

from .common import Context, d_bound, greedy_select, logdet_of, md_table, times_baseline, try_select

NAME = "peers"
TITLE = "Peers: FIGAROH (SOCP relaxation + weight threshold) and plain greedy vs optdesign"


def figaroh_weights(blocks: np.ndarray) -> tuple[np.ndarray | None, float, str]:
    """FIGAROH's D-optimal relaxation (its SOCPOptimizer: picos + CVXOPT) on our candidate blocks.

    Returns (weights or None, solve time, message). Pass the blocks in the
    units FIGAROH's own regressor has (the unweighted Jacobian, SI): the
    optimum does not depend on a common scale, but CVXOPT's tolerances, and so
    how many weights end above FIGAROH's threshold, do.
    """
    try:
        with warnings.catch_warnings(), redirect_stderr(io.StringIO()), redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore")
            from figaroh.optimal.base_optimal_calibration import SOCPOptimizer
    except Exception as e:  # noqa: BLE001
        return None, 0.0, f"figaroh not importable here: {type(e).__name__}: {e}"
    N = blocks.shape[0]
    b = blocks
    X = {i: b[i].T @ b[i] for i in range(N)}
    t0 = time.perf_counter()
    try:
        with redirect_stdout(io.StringIO()):
            w, _ = SOCPOptimizer(X, {"NbSample": N}).solve()
    except Exception as e:  # noqa: BLE001
        return None, time.perf_counter() - t0, f"figaroh SOCP failed: {type(e).__name__}: {e}"
    return np.asarray(w), time.perf_counter() - t0, "ok"


def run(ctx: Context) -> dict[str, Any]:
    from ..io import list_examples, load_example

    arm = "ur5" if "ur5" in list_examples()["robots"] else "paper-6dof"
    model = load_example(arm)
    N = 200 if ctx.quick else 1000
    ks = (12, 21, 30) if ctx.quick else tuple(range(12, 31, 3))
    blocks = model.weighted_jacobian(model.random_poses(N, np.random.default_rng(ctx.seed + 99)))
    p = model.n_params
    ctx.log(f"  peers: FIGAROH SOCP on {N} candidates of {arm}")
    # FIGAROH forms X_i from the unweighted regressor (SI units); equal noise makes this a common scale.
    w, t_fig, msg = figaroh_weights(blocks * float(np.min(model.noise_std)))
    thr = None
    if w is not None:
        # FIGAROH's own rule: keep every candidate whose weight exceeds eps_opt = 1e-5.
        sel = np.flatnonzero(w > 1e-5)
        thr = {"count": int(sel.size), "log_det": logdet_of(blocks, sel), "time_s": t_fig}
    rows = []
    for k in ks:
        ctx.log(f"  peers: k = {k}")
        ub = d_bound(blocks, k, iters=150 if ctx.quick else 400)
        t0 = time.perf_counter()
        g = greedy_select(blocks, k)
        tg = time.perf_counter() - t0
        row: dict[str, Any] = {"k": k, "greedy": {"time_s": tg, "log_det": logdet_of(blocks, g)}}
        if w is not None:
            row["figaroh_topk"] = {"time_s": t_fig, "log_det": logdet_of(blocks, np.argsort(-w)[:k])}
        sel = try_select(blocks, k, seed=ctx.seed)
        row["optdesign"] = sel
        # The tightest certified bound: ours (Atwood) or optdesign's own relaxation certificate.
        if sel.get("status") == "ok" and sel.get("bound") is not None:
            ub = min(ub, sel["bound"])
        row["bound"] = ub
        for key in ("greedy", "figaroh_topk", "optdesign"):
            e = row.get(key)
            if e is not None and e.get("log_det") is not None:
                e["d_eff"] = float(np.exp((e["log_det"] - ub) / p))
        rows.append(row)
    if thr is not None:
        ubt = d_bound(blocks, thr["count"], iters=150 if ctx.quick else 400)
        thr["d_eff"] = float(np.exp((thr["log_det"] - ubt) / p))
    from .figaroh_calibration import identify_peers

    ctx.log("  peers: identify vs FIGAROH's calibration fit")
    return {"name": NAME, "arm": arm, "p": p, "N": N, "figaroh": msg, "figaroh_threshold": thr,
            "figaroh_time_s": t_fig, "rows": rows, "identify": identify_peers(ctx.seed)}


def _identify_markdown(d: dict[str, Any]) -> str:
    """Held-out error and time of optdesign.identify and FIGAROH's LM fit on the same measurements."""
    names = {"optdesign": "optdesign.identify", "figaroh_structural": "FIGAROH, structural selection (default)",
             "figaroh_excitation": "FIGAROH, excitation selection"}
    rows = [[names[k], r.get("n_params", "n/a"),
             "n/a" if r.get("held_out_rms_m") is None else f"{r['held_out_rms_m'] * 1e6:.1f}",
             "n/a" if r.get("fit_rms_m") is None else f"{r['fit_rms_m'] * 1e6:.1f}",
             f"{r['time_s'] * 1e3:.0f}" if "time_s" in r else "n/a",
             r["status"] if r["status"] in ("ok", "converged") else r.get("message", r["status"])]
            for k, r in d["rows"].items()]
    return "\n".join([
        f"**Identification on the same measurements:** {d['n_fit']} random poses of a perturbed ur5 (1 mm / "
        f"0.1 deg std, device frame 1.0 m and 40 deg from the base, {d['noise_std_m'] * 1e6:.0f} um noise), "
        f"{d['n_held']} held-out poses (nominal model, registered: {d['before_rms_m'] * 1e6:.0f} um RMS). "
        "FIGAROH calibrates ur5.urdf (full_params, unknown base and marker frames, scipy LM); its time "
        "includes writing its YAML/CSV inputs and its parameter selection, optdesign's the registration.", "",
        md_table(["fit", "parameters", "held-out RMS um", "fit RMS um", "ms", "status"], rows)])


def markdown(d: dict[str, Any], baseline_s: float) -> str:
    lines = [f"Candidates: {d['N']} random poses of {d['arm']} (p = {d['p']}). D-efficiency = "
             "(det M / bound)^(1/p) against a certified bound for k poses from these candidates "
             "(approximate-design relaxation, Atwood's bound). Times in ms and as a multiple of one evaluate "
             f"call ({baseline_s * 1e6:.1f} us)."]
    if d["arm"] != "ur5":
        lines.append("(ur5 is not shipped in this build: the 6-joint planar paper-6dof stands in for a 6-axis arm.)")
    if d["figaroh"] != "ok":
        lines.append(f"**FIGAROH:** {d['figaroh']}")
    else:
        t = d["figaroh_threshold"]
        lines.append(f"**FIGAROH** (figaroh 1.0.2, `SOCPOptimizer`: max det(sum w_i X_i)^(1/p), sum w <= 1, "
                     f"picos + CVXOPT; one solve for all k) took {d['figaroh_time_s'] * 1e3:.0f} ms = "
                     f"{times_baseline(d['figaroh_time_s'], baseline_s)} x evaluate. Its own weight threshold "
                     f"(w > 1e-5) keeps {t['count']} of the {d['N']} candidates, D-eff {t['d_eff']:.4f} for that "
                     "count: CVXOPT's interior point leaves many small positive weights, so the count depends "
                     "on the solver's tolerance and on the units of the blocks (in trials it kept 30 of 1000 on "
                     "one candidate set and all 1000 on another). The rule does not let the user choose k, "
                     "so for each k we also take FIGAROH's top-k weights.")
    lines.append("")
    rows = []
    for r in d["rows"]:
        od = r["optdesign"]
        ods = (f"{od['d_eff']:.4f} / {od['time_s'] * 1e3:.1f}" if od.get("status") == "ok"
               else od.get("message", od.get("status")))
        fk = r.get("figaroh_topk")
        rows.append([r["k"], f"{r['greedy']['d_eff']:.4f} / {r['greedy']['time_s'] * 1e3:.1f}",
                     "n/a" if fk is None else f"{fk['d_eff']:.4f} / {fk['time_s'] * 1e3:.0f}", ods])
    lines.append(md_table(["k", "greedy D-eff / ms", "FIGAROH top-k D-eff / ms", "optdesign.select D-eff / ms"],
                          rows))
    if "identify" in d:
        lines += ["", _identify_markdown(d["identify"])]
    return "\n".join(lines)
