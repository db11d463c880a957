"""Designs that build on what is known: augmentation, priors, targets, the I-criterion."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from .common import Context, fmt, md_table

NAME = "sequential"
TITLE = ("Building on what is known: augmenting measured poses, prior tolerances, fewest poses "
         "for a target, task-pose accuracy (I)")

#: Tolerances of the prior study (SI): 0.5 mm on lengths, 0.1 deg on angles.
PRIOR_STD = {"length": 5e-4, "angle": float(np.radians(0.1))}
#: A prior so weak that it only makes a count below the minimum designable: "ignore the 10".
WEAK = {"length": 1.0, "angle": 1.0}


def _logdet(model: Any, *qs: np.ndarray) -> float:
    from .. import criteria as C

    return float(C.log_det(C.information_matrix(model.weighted_jacobian(np.vstack(qs)))))


#: (robot, measured, new) of the augmentation study; a quick run takes the planar arm (its bounds
#: are closed-form or small relaxations) instead of the IRB 120's 26-parameter relaxations.
AUGMENT = ("irb120", 10, 8)
AUGMENT_QUICK = ("paper-6dof", 6, 4)


def augmentation(ctx: Context) -> dict[str, Any]:
    """IRB 120, 10 random measured poses + 8: augmented vs ignoring the 10 vs 18 from scratch."""
    import optdesign

    robot, n_meas, n_new = AUGMENT_QUICK if ctx.quick else AUGMENT
    model = optdesign.load_example(robot)
    meas = model.random_poses(n_meas, np.random.default_rng(ctx.seed))
    out: dict[str, Any] = {"robot": robot, "measured": n_meas, "new": n_new, "method": "exchange"}
    t0 = time.perf_counter()
    aug = optdesign.design(model, n_new, method="exchange", measured=meas, seed=ctx.seed)
    out["augmented_s"] = time.perf_counter() - t0
    out["augmented_log_det"] = _logdet(model, meas, aug.plan.q)
    out["augmented_d_efficiency"] = aug.evaluation.d_efficiency
    out["bound_source"] = aug.bounds.source
    ign = optdesign.design(model, n_new, method="exchange", prior_std=WEAK, seed=ctx.seed)
    out["ignoring_log_det"] = _logdet(model, meas, ign.plan.q)
    scratch = optdesign.design(model, n_meas + n_new, method="exchange", seed=ctx.seed)
    out["scratch18_log_det"] = _logdet(model, scratch.plan.q)
    out["measured_alone_log_det"] = _logdet(model, meas)
    out["workaround_log_det"] = _workaround(model, meas, n_new, ctx.seed)
    return out


def _workaround(model: Any, meas: np.ndarray, k: int, seed: int) -> float:
    """The hand workaround augmentation replaces: ``select`` on 2000 random candidates, each
    block carrying the Cholesky factor of the measured information (over sqrt(k), so that the
    k chosen add up to it once)."""
    import optdesign

    from .. import criteria as C

    cand = model.random_poses(2000, np.random.default_rng(seed + 1))
    B = model.weighted_jacobian(cand)
    L = np.linalg.cholesky(C.information_matrix(model.weighted_jacobian(meas))).T / np.sqrt(k)
    Bw = np.concatenate([B, np.broadcast_to(L, (B.shape[0],) + L.shape)], axis=1)
    res = optdesign.select(Bw, k, "D", seed=seed)
    return _logdet(model, meas, cand[list(res.indices)])


def prior_small_m(ctx: Context) -> list[dict[str, Any]]:
    """paper-6dof with tolerances: the Bayesian design at small m vs the design without prior."""
    import optdesign

    model = optdesign.load_example("paper-6dof")
    rows = []
    for m in ((3, 6) if ctx.quick else (2, 3, 4, 6, 8)):
        bay = optdesign.design(model, m, method="exchange", prior_std=PRIOR_STD, seed=ctx.seed)
        row = {"m": m, "bayes_worst_length_mm": 1e3 * _worst(bay.evaluation, "length"),
               "bayes_worst_angle_mdeg": 1e3 * np.degrees(_worst(bay.evaluation, "angle"))}
        if m >= -(-model.n_params // model.n_meas):
            plain = optdesign.design(model, m, method="exchange", seed=ctx.seed)
            ev = optdesign.evaluate(model, plain.plan, prior=_tol(model))
            row.update(plain_worst_length_mm=1e3 * _worst(ev, "length"),
                       plain_worst_angle_mdeg=1e3 * np.degrees(_worst(ev, "angle")))
        rows.append(row)
    return rows


def _tol(model: Any) -> Any:
    from ..prior import prior_from_std

    return prior_from_std(model, PRIOR_STD)


def _worst(ev: Any, kind: str) -> float:
    kinds = np.array(ev.param_kinds)
    return float(np.asarray(ev.std)[kinds == kind].max())


def target_sweep(ctx: Context) -> list[dict[str, Any]]:
    """paper-6dof, auto: poses needed for a length std target (closed form: (sigma/t)^2)."""
    import optdesign

    model = optdesign.load_example("paper-6dof")
    sigma = float(model.noise_std[0])
    rows = []
    for t_mm in ((0.03, 0.021) if ctx.quick else (0.04, 0.03, 0.026, 0.021)):
        t0 = time.perf_counter()
        res = optdesign.fewest_poses(model, target_std_m=t_mm * 1e-3, method="auto", max_poses=60)
        rows.append({"target_mm": t_mm, "poses": res.poses,
                     "closed_form": int(np.ceil((sigma / (t_mm * 1e-3)) ** 2 - 1e-9)),
                     "sweep": [s.poses for s in res.sweep], "seconds": time.perf_counter() - t0})
    return rows


def task_error(ctx: Context) -> dict[str, Any]:
    """UR5 (quick: paper-6dof), 12 poses: RMS task error of I-, D-, A-optimal and random plans
    (workspace sample)."""
    import optdesign

    from .. import criteria as C
    from ..task import task_criterion

    robot = "paper-6dof" if ctx.quick else "ur5"   # a quick run: no spatial relaxation per criterion
    model = optdesign.load_example(robot)
    m = 12
    crit = task_criterion(model)
    out: dict[str, Any] = {"robot": robot, "m": m, "task": "500 random poses (seed 0)"}

    def rms(q: np.ndarray) -> float:
        M = C.information_matrix(model.weighted_jacobian(q))
        return 1e3 * float(np.sqrt(crit.value(M, model.param_scales)))

    for name in ("I", "D", "A"):
        res = optdesign.design(model, m, method="exchange", criterion=name, seed=ctx.seed)
        out[f"{name}_rms_mm"] = rms(res.plan.q)
    rng = np.random.default_rng(ctx.seed)
    vals = [rms(model.random_poses(m, rng)) for _ in range(20)]
    out["random_median_rms_mm"] = float(np.median(vals))
    out["random_best_rms_mm"] = float(np.min(vals))
    return out


def run(ctx: Context) -> dict[str, Any]:
    ctx.log("sequential: augmentation (irb120)")
    d: dict[str, Any] = {"augmentation": augmentation(ctx)}
    ctx.log("sequential: prior at small m")
    d["prior"] = prior_small_m(ctx)
    ctx.log("sequential: target sweep")
    d["target"] = target_sweep(ctx)
    ctx.log("sequential: task error")
    d["task"] = task_error(ctx)
    return d


def markdown(d: dict[str, Any], baseline_s: float) -> str:
    a = d["augmentation"]
    n, k = a["measured"], a["new"]
    lines = [f"{a.get('robot', 'irb120')}, {n} random measured poses + {k} designed "
             f"({a['method']}); log det of the {n + k} (bound: {a['bound_source']}):", "",
             md_table(["plan", "log det"], [
                 [f"{n} measured alone", fmt(a["measured_alone_log_det"], ".2f")],
                 [f"{n} + {k} designed ignoring the {n}", fmt(a["ignoring_log_det"], ".2f")],
                 [f"{n} + {k} by hand (Cholesky factor of the {n} on each of 2000 candidates, "
                  "select)", fmt(a.get("workaround_log_det"), ".2f")],
                 [f"{n} + {k} augmented", fmt(a["augmented_log_det"], ".2f")],
                 [f"{n + k} designed from scratch", fmt(a["scratch18_log_det"], ".2f")]]),
             "", f"Augmented D-efficiency against the augmentation bound: "
             f"{fmt(a['augmented_d_efficiency'], '.4f')}.", "",
             "paper-6dof with tolerances 0.5 mm / 0.1 deg: worst posterior std of the Bayesian "
             "design vs the design without prior (evaluated with the same prior):", ""]
    rows = [[r["m"], fmt(r["bayes_worst_length_mm"], ".4f"), fmt(r.get("plain_worst_length_mm"), ".4f"),
             fmt(r["bayes_worst_angle_mdeg"], ".2f"), fmt(r.get("plain_worst_angle_mdeg"), ".2f")]
            for r in d["prior"]]
    lines += [md_table(["m", "Bayes length mm", "no-prior length mm", "Bayes angle mdeg",
                        "no-prior angle mdeg"], rows), "",
              "Fewest poses for a length std target (paper-6dof, auto; closed form "
              "ceil((sigma/t)^2)):", ""]
    rows = [[r["target_mm"], r["poses"], r["closed_form"], " ".join(map(str, r["sweep"])),
             fmt(r["seconds"], ".1f")] for r in d["target"]]
    lines += [md_table(["target mm", "poses", "closed form", "sweep", "s"], rows), ""]
    t = d["task"]
    lines += [f"RMS position error over the task poses ({t['robot']}, {t['m']} poses, exchange; "
              f"task: {t['task']}):", "",
              md_table(["plan", "RMS task error mm"], [
                  ["I-optimal", fmt(t["I_rms_mm"], ".4f")], ["D-optimal", fmt(t["D_rms_mm"], ".4f")],
                  ["A-optimal", fmt(t["A_rms_mm"], ".4f")],
                  ["random (median of 20)", fmt(t["random_median_rms_mm"], ".4f")],
                  ["random (best of 20)", fmt(t["random_best_rms_mm"], ".4f")]])]
    return "\n".join(lines)
