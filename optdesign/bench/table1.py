"""Table 1 of the seed paper: proposed vs regular vs random plans on paper-6dof."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import criteria as C
from ..models import KinematicModel
from .common import Context, md_table, random_plan, regular_plan, times_baseline

NAME = "table1"
TITLE = "Table 1: proposed, regular and random plans (paper-6dof, 12 poses, sigma = 0.1 mm)"

#: The seed paper's Table 1: dq in mdeg, dL in mm, rho_max (mm).
PAPER = {
    "proposed": {"dq_mdeg": [1.18, 1.50, 1.65, 2.07, 2.76, 4.13], "dL_mm": [0.029] * 6, "rho_max": 0.61},
    "regular": {"dq_mdeg": [1.70, 2.21, 2.32, 3.04, 4.04, 5.73],
                "dL_mm": [0.041, 0.042, 0.041, 0.042, 0.042, 0.040], "rho_max": 0.88},
    "random": {"dq_mdeg": [1.90, 2.58, 2.46, 3.32, 4.39, 5.55],
               "dL_mm": [0.046, 0.050, 0.043, 0.046, 0.046, 0.039], "rho_max": 0.96},
}


def lever_arm_bound(model: Any, std: NDArray[np.float64]) -> float:
    """The seed paper's rho_max (our reading): ``sum_i dL_i + sum_j dq_j * L_j``, metres.

    ``L_j = l_j + ... + l_n`` is the distance from joint j to the end effector
    with the arm stretched out (the pose where every lever arm is longest),
    each angle std is applied as a joint offset acting through that distance,
    and the contributions of all parameters, each at one std, are added in
    magnitude: a worst-case linear bound, not an RMS. Applied to the paper's
    own printed std it gives 0.608, 0.875, 0.961 mm against its 0.61, 0.88, 0.96.
    Planar models only.
    """
    lengths = np.asarray(model.link_lengths, dtype=float)
    n = lengths.size
    tails = np.cumsum(lengths[::-1])[::-1]
    std = np.asarray(std, dtype=float)
    return float(np.sum(std[:n]) + np.sum(std[n:] * tails))


def _std_and_rho(model: KinematicModel, q: NDArray[np.float64], Jw: NDArray[np.float64]
                 ) -> tuple[NDArray[np.float64], float] | None:
    M = C.information_matrix(model.weighted_jacobian(q))
    if not np.isfinite(C.log_det(M)):
        return None
    cov = C.covariance(M)
    rho = np.sqrt(np.einsum("wri,ij,wrj->w", Jw, cov, Jw))
    return np.sqrt(np.diag(cov)), float(rho.max())


def draw_columns(model: KinematicModel, kind: str, draws: int, seed: int, m: int = 12,
                 workspace: NDArray[np.float64] | None = None) -> dict[str, Any]:
    """Average the predicted std per parameter over ``draws`` regular or random plans.

    Draws whose information matrix is singular are discarded and counted.
    Returns the mean (and median) std per parameter, the mean over draws of the
    RMS map's maximum over ``workspace``, and the singular count.
    """
    gen = regular_plan if kind == "regular" else random_plan
    rng = np.random.default_rng(seed)
    Jw = model.jacobian(workspace) if workspace is not None else None
    stds, rhos, singular = [], [], 0
    for _ in range(draws):
        q = gen(model, m, rng)
        if Jw is None:
            M = C.information_matrix(model.weighted_jacobian(q))
            if not np.isfinite(C.log_det(M)):
                singular += 1
                continue
            stds.append(np.sqrt(np.diag(C.covariance(M))))
            continue
        out = _std_and_rho(model, q, Jw)
        if out is None:
            singular += 1
            continue
        stds.append(out[0])
        rhos.append(out[1])
    S = np.array(stds)
    return {"kind": kind, "draws": draws, "seed": seed, "singular": singular,
            "used": int(S.shape[0]), "mean_std": S.mean(axis=0), "median_std": np.median(S, axis=0),
            "rms_max_mean": float(np.mean(rhos)) if rhos else None}


def _column(model: Any, std: NDArray[np.float64]) -> dict[str, Any]:
    n = model.n_joints
    return {"dq_mdeg": (np.degrees(std[n:]) * 1e3).tolist(), "dL_mm": (std[:n] * 1e3).tolist(),
            "rho_lever_mm": lever_arm_bound(model, std) * 1e3}


def run(ctx: Context) -> dict[str, Any]:
    from ..evaluation import evaluate
    from ..io import load_plan
    from ..io import load_example
    from ..simulate import simulate

    model = load_example("paper-6dof")
    plan = load_plan("paper-6dof-eq10")
    draws = 200 if ctx.quick else 1000
    n_ws = 500 if ctx.quick else 2000
    ws = model.random_poses(n_ws, np.random.default_rng(ctx.seed + 7))
    ev = evaluate(model, plan)
    cols: dict[str, Any] = {"proposed": _column(model, ev.std)}
    from ..evaluation import position_error_rms

    cols["proposed"]["rms_max_mm"] = float(position_error_rms(model, ev.covariance, ws).max()) * 1e3
    info: dict[str, Any] = {}
    for kind, seed in (("regular", ctx.seed + 1), ("random", ctx.seed + 2)):
        ctx.log(f"  table1: {draws} {kind} draws (seed {seed})")
        t0 = time.perf_counter()
        d = draw_columns(model, kind, draws, seed, workspace=ws)
        d["time_per_draw_s"] = (time.perf_counter() - t0) / draws
        cols[kind] = _column(model, d["mean_std"])
        cols[kind]["rms_max_mm"] = d["rms_max_mean"] * 1e3
        cols[kind]["median"] = _column(model, d["median_std"])
        info[kind] = {k: d[k] for k in ("draws", "seed", "singular", "used", "time_per_draw_s")}

    # Monte-Carlo check of the proposed plan's predicted std (target: N >= 1000 runs within 5%).
    # N = 3000 in the full run: one ratio's standard error is 1.3%, so 5% is ~3.9 standard errors and
    # all 12 ratios pass by chance alone with probability ~0.999 (at N = 1000 it would be ~0.75).
    runs = 300 if ctx.quick else 3000
    ctx.log(f"  table1: Monte-Carlo calibration of the proposed plan, {runs} runs")
    sim = simulate(model, plan, runs=runs, seed=ctx.seed, workspace=n_ws)
    mc = {"runs": runs, "seed": ctx.seed, "ratio": sim.ratio.tolist(), "max_dev": sim.max_ratio_deviation,
          "ratio_se": sim.ratio_se, "target": 0.05, "n_jobs": sim.n_jobs, "time_s": sim.elapsed_s,
          "time_per_run_s": sim.elapsed_s / runs, "rho_pred_max_mm": sim.rho_predicted_max * 1e3,
          "rho_emp_max_mm": sim.rho_empirical_max * 1e3, "rho_emp_mean_mm": sim.rho_empirical_mean * 1e3,
          "empirical_std": _column(model, np.asarray(sim.empirical_std))}
    return {"name": NAME, "columns": cols, "paper": PAPER, "draws": info, "workspace_poses": n_ws,
            "monte_carlo": mc,
            "paper_rule_check": {k: lever_arm_bound(model, np.concatenate(
                [np.array(v["dL_mm"]) * 1e-3, np.radians(np.array(v["dq_mdeg"]) * 1e-3)])) * 1e3
                for k, v in PAPER.items()}}


def _mc_verdict(mc: dict[str, Any]) -> str:
    if mc["runs"] >= 1000:
        ok = mc["max_dev"] <= mc["target"]
        return f"target: N >= 1000 runs within {mc['target'] * 100:.0f}%: {'PASS' if ok else 'FAIL'}"
    lim = 3.5 * mc["ratio_se"]
    return (f"quick run, N < 1000: the 5% target does not apply; within 3.5 standard errors "
            f"({lim * 100:.1f}%): {'PASS' if mc['max_dev'] <= lim else 'FAIL'}")


def _pct(ours: float, paper: float) -> str:
    return f"{(ours - paper) / paper * 100:+.1f}%"


# long: the text of the report section, one block per table; linear and read top to bottom
def markdown(d: dict[str, Any], baseline_s: float) -> str:
    cols, paper = d["columns"], d["paper"]
    rows = []
    for i in range(6):
        row = [f"{i + 1}"]
        for k in ("proposed", "regular", "random"):
            o, p = cols[k]["dq_mdeg"][i], paper[k]["dq_mdeg"][i]
            row.append(f"{o:.2f} ({p:.2f}, {_pct(o, p)})")
            o, p = cols[k]["dL_mm"][i], paper[k]["dL_mm"][i]
            row.append(f"{o:.4f} ({p:.3f}, {_pct(o, p)})")
        rows.append(row)
    rows.append(["rho_max (lever-arm sum)"] + sum(
        ([f"{cols[k]['rho_lever_mm']:.3f} ({paper[k]['rho_max']:.2f}, "
          f"{_pct(cols[k]['rho_lever_mm'], paper[k]['rho_max'])})", ""] for k in ("proposed", "regular", "random")), []))
    rows.append(["max RMS rho over workspace"] + sum(
        ([f"{cols[k]['rms_max_mm']:.3f}", ""] for k in ("proposed", "regular", "random")), []))
    hdr = ["joint", "proposed dq mdeg", "proposed dL mm", "regular dq", "regular dL", "random dq", "random dL"]
    dr = d["draws"]
    mc = d["monte_carlo"]
    chk = d["paper_rule_check"]
    med = [[f"{i + 1}", f"{cols['regular']['median']['dq_mdeg'][i]:.2f}",
            f"{cols['regular']['median']['dL_mm'][i]:.4f}", f"{cols['random']['median']['dq_mdeg'][i]:.2f}",
            f"{cols['random']['median']['dL_mm'][i]:.4f}"] for i in range(6)]
    worst = max(abs(cols[k][c][i] - paper[k][c][i]) / paper[k][c][i]
                for k in ("regular", "random") for c in ("dq_mdeg", "dL_mm") for i in range(6))
    lines = [
        "Each cell: ours (paper, difference). Predicted std from the information matrix "
        "(sigma = 0.1 mm on x and y).",
        f"Regular plan: {dr['regular']['draws']} draws of 12 distinct points of the 5-level grid per joint "
        f"(5^6 = 15625 points, `linspace(lower, upper, 5)`), seed {dr['regular']['seed']}; "
        f"{dr['regular']['singular']} singular draw(s) discarded. Random plan: {dr['random']['draws']} draws of "
        f"12 uniform poses within the limits, seed {dr['random']['seed']}; {dr['random']['singular']} singular "
        "draw(s) discarded. The std per parameter is averaged over the draws (as in the paper). "
        f"One draw (plan, information matrix, covariance, rho over {d['workspace_poses']} workspace poses) "
        f"takes {dr['random']['time_per_draw_s'] * 1e3:.2f} ms = "
        f"{times_baseline(dr['random']['time_per_draw_s'], baseline_s)} x one evaluate call (random), "
        f"{dr['regular']['time_per_draw_s'] * 1e3:.2f} ms (regular).",
        "",
        md_table(hdr, rows),
        "",
        f"Largest difference from the paper over the regular and random columns: {worst * 100:.1f}%.",
        "",
        "**What the paper's rho_max row means.** For the proposed plan the RMS position error after "
        "calibration, rho(q) = sqrt(trace(J C J^T)), is sigma = 0.100 mm at *every* pose (C is diagonal "
        "and 2n/m = 1), not 0.61. Tried: 3 x RMS (0.30), worst-case linear bounds in the link-orientation "
        "parametrisation (0.35), 3 x RMS with the angle std applied as joint offsets (0.61, 0.88, 0.98 from "
        "the paper's own std). What matches all three printed values is the *lever-arm sum*: "
        "rho_max = sum_i dL_i + sum_j dq_j * (l_j + ... + l_n), each parameter's std times the distance "
        "from its joint to the end effector with the arm stretched out, added in magnitude (a worst-case "
        "linear bound at the outstretched pose, the angle std taken as joint offsets). From the paper's "
        f"printed std it gives {chk['proposed']:.3f}, {chk['regular']:.3f}, {chk['random']:.3f} mm against "
        "0.61, 0.88, 0.96. It is a scalar bound, not the length of an error vector (the length-error and "
        "angle-error directions are perpendicular at that pose), and not an RMS: our library's rho "
        "(`position_error_rms`) is the RMS, shown in the last row (for regular/random: the mean over draws "
        "of the map's maximum over the workspace sample).",
        "",
        "Median std over the draws (the mean is pulled up by nearly singular draws):",
        "",
        md_table(["joint", "regular dq", "regular dL", "random dq", "random dL"], med),
        "",
        f"**Monte-Carlo check of the proposed plan** ({mc['runs']} simulated calibrations, seed {mc['seed']}, "
        f"nonlinear least squares on eq. 1, true deviations 1 mm / 0.1 deg): empirical/predicted std "
        f"ratios {', '.join(f'{r:.3f}' for r in mc['ratio'])}; max |ratio - 1| = {mc['max_dev']:.3f} "
        f"(standard error of one ratio {mc['ratio_se']:.3f}; {_mc_verdict(mc)}). "
        f"RMS position error after calibration: predicted {mc['rho_pred_max_mm']:.4f} mm everywhere, "
        f"empirical mean {mc['rho_emp_mean_mm']:.4f} mm, max over the sample {mc['rho_emp_max_mm']:.4f} mm "
        f"(the max of {d['workspace_poses']} noisy RMS estimates). Time {mc['time_s']:.2f} s on "
        f"{mc['n_jobs']} process(es), {mc['time_per_run_s'] * 1e3:.2f} ms per calibration = "
        f"{times_baseline(mc['time_per_run_s'], baseline_s)} x one evaluate call.",
    ]
    return "\n".join(lines)
