"""The calibration loop: identify's speed and precision, the outlier test, compensate, validation.

* identify on 30 UR5 poses (device frame unknown) against ``simulate.identify`` (the
  Monte-Carlo study's LM, the device frame known) on the same data;
* compensate 10^4 UR5 targets against one batched parameter Jacobian of the 10^4 poses;
* Monte-Carlo: the scatter of identify's estimates against the std it reports (the design's);
* the outlier test (|studentised residual| > 5, iterative data snooping): false alarms on clean
  data and the power against one blunder, the noise being the robot file's;
* validation poses (``solve --validation``): the error of their estimate of the task error against
  random poses', on a perturbed arm.
"""

from __future__ import annotations

import dataclasses
import math
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from .common import Context, md_table, times_baseline

NAME = "calibration"
TITLE = "The calibration loop: identify, its outlier test, compensate, validation poses"


def _median_time(fn: Any, repeats: int) -> float:
    fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def _arm3() -> Any:
    from ..models import Measurement
    from ..models.dh import dh_model
    from ..models.identifiability import identifiable_model

    full = dh_model([0.3, 0.25, 0.1], [math.pi / 2, 0, math.pi / 2], [0.2, 0.0, 0.05],
                    measurement=Measurement(markers=[[0.05, 0.02, 0.03]], noise_std_m=2e-5), name="arm3")
    return identifiable_model(full)


def speed(ctx: Context) -> dict[str, Any]:
    """identify (30 poses) and compensate (10^4 targets), each with the baseline it is compared to."""
    import optdesign
    from .._calibrated_file import write_calibrated
    from .._synthetic_measurements import perturbed_robot
    from ..io.examples import example_path
    from ..simulate import identify as mc_identify

    model = optdesign.load_example("ur5")
    truth = perturbed_robot(model, seed=ctx.seed, noise_std_m=float(model.noise_std[0]))
    rng = np.random.default_rng(ctx.seed)
    q = model.random_poses(30, rng)
    y = truth.measure(q, rng)
    D = truth.device
    y_robot = (y - D[:3, 3]) @ D[:3, :3]          # the baseline is told the device frame
    reps = 3 if ctx.quick else 7
    t_id = _median_time(lambda: optdesign.identify(model, (q, y)), reps)
    t_mc = _median_time(lambda: mc_identify(model, q, y_robot), reps)
    res = optdesign.identify(model, (q, truth.measure(q)))
    with tempfile.TemporaryDirectory() as tmp:
        cal = write_calibrated(res, example_path("ur5"), Path(tmp) / "cal.toml", nominal_name="ur5")
        calm = optdesign.load_robot(cal)
        qt = model.random_poses(10_000, np.random.default_rng(ctx.seed + 1))
        t_comp = _median_time(lambda: optdesign.compensate(cal, qt), 2 if ctx.quick else 5)
        t_jac = _median_time(lambda: calm.full.jacobian(qt), 2 if ctx.quick else 5)
        comp = optdesign.compensate(cal, qt)
    return {"identify_30_s": t_id, "simulate_identify_s": t_mc, "identify_ratio": t_id / t_mc,
            "compensate_10k_s": t_comp, "jacobian_10k_s": t_jac, "compensate_ratio": t_comp / t_jac,
            "compensate_max_error_m": float(comp.error_m.max()), "compensate_status": comp.status}


def std_monte_carlo(ctx: Context) -> dict[str, Any]:
    """Scatter of the nonlinear fit over noise draws against the std it reports (3-joint arm, 12 poses).

    The linear control variate (the same draws through the Gauss-Newton step from the noise-free
    fit) sharpens the ratio: ``std(nonlinear) / std(linear) * exact linear std``.
    """
    from .._identify_fit import fit_problem, solve_fit
    from .._synthetic_measurements import perturbed_robot

    model = _arm3()
    truth = perturbed_robot(model, seed=3)
    rng = np.random.default_rng(ctx.seed + 5)
    q = model.random_poses(12, rng)
    y0 = truth.measure(q)
    prob = fit_problem(model, q, y0)
    fit0 = solve_fit(prob)
    nd = prob.n_dev        # each fit is re-centred on its own device frame: the chain's values compare
    G = np.linalg.pinv(fit0.jacobian)[nd:]
    reported = np.sqrt(np.diag(fit0.covariance))[nd:]
    runs = 40 if ctx.quick else 400
    nl, lin = np.empty((runs, prob.n_z - nd)), np.empty((runs, prob.n_z - nd))
    for k in range(runs):
        noise = rng.standard_normal(y0.shape) * 2e-5
        nl[k] = solve_fit(dataclasses.replace(prob, y=y0 + noise)).z[nd:]
        lin[k] = -G @ (noise.ravel() / 2e-5)
    raw = nl.std(axis=0, ddof=1) / reported
    cv = nl.std(axis=0, ddof=1) / lin.std(axis=0, ddof=1) * np.sqrt(np.sum(G ** 2, axis=1)) / reported
    return {"runs": runs, "params": list(fit0.problem.names[nd:]), "raw_ratio": raw.tolist(),
            "cv_ratio": cv.tolist(), "raw_se": 1.0 / math.sqrt(2 * (runs - 1)),
            "max_raw_dev": float(np.max(np.abs(raw - 1))), "max_cv_dev": float(np.max(np.abs(cv - 1)))}


def outliers(ctx: Context) -> dict[str, Any]:
    """False alarms on clean UR5 data and the power against one blunder on pose 8's y."""
    import optdesign
    from .._synthetic_measurements import perturbed_robot

    model = optdesign.load_example("ur5")
    sigma = float(model.noise_std[0])
    truth = perturbed_robot(model, seed=ctx.seed, noise_std_m=sigma)
    runs = 12 if ctx.quick else 100
    blunders = (0.0, 8.0) if ctx.quick else (0.0, 6.0, 8.0, 12.0)
    cases = {}
    for blunder in blunders:
        hits = alarms = 0
        for k in range(runs):
            r = np.random.default_rng(1000 + k)
            qq = model.random_poses(30, r)
            yy = truth.measure(qq, r)
            yy[7, 1] += blunder * sigma
            out = optdesign.identify(model, (qq, yy)).outliers
            hit = [o["pose"] == 8 and o["coordinate"] == "y" for o in out]
            hits += any(hit) and blunder > 0
            alarms += sum(not h for h in hit) if blunder > 0 else len(out)
        cases[f"{blunder:g}"] = {"blunder_sigma": blunder, "power": hits / runs if blunder else None,
                                 "false_alarms": alarms, "clean_coordinates": runs * (90 - (blunder > 0))}
    return {"runs": runs, "threshold": 5.0, "cases": list(cases.values())}


def validation(ctx: Context) -> dict[str, Any]:
    """Designed validation poses against random ones: the RMS error of their estimate of the mean
    squared task error, over calibrations (the Gauss-Newton step from the noise-free fit) of a
    perturbed 3-joint arm calibrated in the middle of its box, the task the whole box."""
    from .._identify_fit import fit_problem, solve_fit
    from .._synthetic_measurements import perturbed_robot
    from .._validation_design import design_validation

    model = _arm3()
    rng = np.random.default_rng(ctx.seed)
    lo, hi = np.asarray(model.lower), np.asarray(model.upper)
    q_cal = lo + (hi - lo) * (0.35 + 0.3 * rng.random((10, 3)))
    task = model.random_poses(200, rng)
    n, sigma = 6, 2e-5
    t0 = time.perf_counter()
    v = design_validation(model, n, q_cal, task=task, seed=ctx.seed + 1)
    t_design = time.perf_counter() - t0
    at = [int(np.flatnonzero(np.all(task == p, axis=1))[0]) for p in v.plan.q]
    truth = perturbed_robot(model, seed=3, noise_std_m=sigma)
    y0 = truth.measure(q_cal)
    fit0 = solve_fit(fit_problem(model, q_cal, y0))
    prob, G = fit0.problem, np.linalg.pinv(fit0.jacobian)
    true_task = truth.measure(task)
    runs = 200 if ctx.quick else 2000
    err = np.empty((runs, 2))
    for k in range(runs):
        z = fit0.z - G @ rng.standard_normal(y0.size)
        R, t = prob.device(z)
        e = prob.predict_from(prob.chain(prob.full_params(z), task), R, t) - true_task
        tau = np.mean(np.sum(e ** 2, axis=1))
        for j, idx in enumerate((at, rng.choice(task.shape[0], n, replace=False))):
            meas = e[idx] - rng.standard_normal((n, 3)) * sigma
            err[k, j] = np.mean(np.sum(meas ** 2, axis=1)) - 3 * sigma ** 2 - tau
    rmse = np.sqrt(np.mean(err ** 2, axis=0))
    return {"runs": runs, "n": n, "task_rms_m": v.task_rms_m, "design_s": t_design,
            "designed_rmse_m2": float(rmse[0]), "random_rmse_m2": float(rmse[1]),
            "predicted_designed_rmse_m2": v.rmse_m2, "predicted_random_rmse_m2": v.random_rmse_m2}


def run(ctx: Context) -> dict[str, Any]:
    out: dict[str, Any] = {"name": NAME}
    for key, fn in (("speed", speed), ("std", std_monte_carlo), ("outliers", outliers),
                    ("validation", validation)):
        ctx.log(f"  calibration: {key}")
        out[key] = fn(ctx)
    return out


def markdown(d: dict[str, Any], baseline_s: float) -> str:
    s, m, o, v = d["speed"], d["std"], d["outliers"], d["validation"]
    lines = [f"**Speed** (UR5, medians): identify on 30 poses (device frame unknown) "
             f"{s['identify_30_s'] * 1e3:.0f} ms = {s['identify_ratio']:.2f} x `simulate.identify` (the "
             f"Monte-Carlo study's LM, device frame known, {s['simulate_identify_s'] * 1e3:.0f} ms) = "
             f"{times_baseline(s['identify_30_s'], baseline_s)} x evaluate; compensate 10^4 targets "
             f"{s['compensate_10k_s']:.2f} s = {s['compensate_ratio']:.1f} x one batched parameter Jacobian "
             f"of the 10^4 poses, max error {s['compensate_max_error_m']:.1e} m on a noise-free truth "
             f"({s['compensate_status']}).", "",
             f"**Identified std against the reported (the design's)**, {m['runs']} noisy fits of a 3-joint arm "
             f"(12 poses): empirical / reported std within {m['max_raw_dev'] * 100:.1f} % for every parameter "
             f"(one ratio's standard error {m['raw_se'] * 100:.1f} %); the nonlinear fits' scatter over the "
             f"linear step's on the same draws, times the exact linear std: within {m['max_cv_dev'] * 100:.2f} %.", "",
             f"**Outlier test** (|studentised residual| > {o['threshold']:g}, iterative data snooping), {o['runs']} "
             "runs of 30 UR5 poses per row, noise as in the robot file:", ""]
    rows = [[f"{c['blunder_sigma']:g}" if c["blunder_sigma"] else "none",
             "-" if c["power"] is None else f"{c['power']:.2f}",
             f"{c['false_alarms']} in {c['clean_coordinates']}"] for c in o["cases"]]
    lines += [md_table(["blunder (noise std)", "power (found, right pose and coordinate)",
                        "false alarms in clean coordinates"], rows), "",
              f"**Validation poses** ({v['n']} of 200 task poses of a perturbed 3-joint arm calibrated in the "
              f"middle of its box; {v['runs']} calibrations): RMS error of the estimate of the mean squared "
              f"task error (RMS task error {v['task_rms_m'] * 1e6:.0f} um) designed "
              f"{v['designed_rmse_m2'] * 1e12:.0f} um^2 (predicted {v['predicted_designed_rmse_m2'] * 1e12:.0f}), "
              f"random {v['random_rmse_m2'] * 1e12:.0f} um^2 (predicted {v['predicted_random_rmse_m2'] * 1e12:.0f}); "
              f"designed in {v['design_s']:.2f} s."]
    return "\n".join(lines)
