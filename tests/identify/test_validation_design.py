"""Validation poses: a Monte-Carlo on a perturbed robot, brute force, the cell, the command line."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math

import numpy as np
import pytest

import optdesign
from optdesign._identify_fit import fit_problem, solve_fit
from optdesign._synthetic_measurements import perturbed_robot
from optdesign._validation_design import design_validation, validation_mse
from optdesign.cli import main
from optdesign.evaluation import evaluate
from optdesign.models import Measurement
from optdesign.models.dh import dh_model
from optdesign.models.identifiability import identifiable_model

SIGMA = 2e-5


def _arm3():
    full = dh_model([0.3, 0.25, 0.1], [math.pi / 2, 0, math.pi / 2], [0.2, 0.0, 0.05],
                    measurement=Measurement(markers=[[0.05, 0.02, 0.03]], noise_std_m=SIGMA), name="arm3")
    return identifiable_model(full)


def test_designed_poses_estimate_the_true_task_error_with_less_variance_than_random_ones():
    """A perturbed 3-joint arm calibrated on 10 poses in the middle of its joint box, its task the
    whole box. Each run: new calibration noise, the fit (the Gauss-Newton step from the noise-free
    fit: the identification to first order in the noise, as the covariance is), the true mean
    squared task error of the identified model against the truth, and its estimates from the
    designed poses and from 6 random task poses, both measured with noise. The designed set's
    error is well below the random sets', and both are what the criterion predicts."""
    model = _arm3()
    rng = np.random.default_rng(0)
    lo, hi = np.asarray(model.lower), np.asarray(model.upper)
    q_cal = lo + (hi - lo) * (0.35 + 0.3 * rng.random((10, 3)))
    task = model.random_poses(200, rng)
    n = 6
    v = design_validation(model, n, q_cal, task=task, seed=1)
    at = [int(np.flatnonzero(np.all(task == p, axis=1))[0]) for p in v.plan.q]   # task poses
    truth = perturbed_robot(model, seed=3, noise_std_m=SIGMA)
    y0 = truth.measure(q_cal)
    fit0 = solve_fit(fit_problem(model, q_cal, y0))
    prob, z0 = fit0.problem, fit0.z
    G = np.linalg.pinv(fit0.jacobian)           # residuals are in noise std
    true_task = truth.measure(task)
    runs, noise_share = 400, 3 * SIGMA ** 2
    err_d, err_r, tau = np.empty(runs), np.empty(runs), np.empty(runs)
    for k in range(runs):
        z = z0 - G @ rng.standard_normal(y0.size)
        R, t = prob.device(z)
        e = prob.predict_from(prob.chain(prob.full_params(z), task), R, t) - true_task
        tau[k] = np.mean(np.sum(e ** 2, axis=1))
        for idx, out in ((at, err_d), (rng.choice(task.shape[0], n, replace=False), err_r)):
            measured = e[idx] - rng.standard_normal((n, 3)) * SIGMA     # prediction - measurement
            out[k] = np.mean(np.sum(measured ** 2, axis=1)) - noise_share - tau[k]
    rmse_d, rmse_r = np.sqrt(np.mean(err_d ** 2)), np.sqrt(np.mean(err_r ** 2))
    assert np.mean(tau) == pytest.approx(v.task_rms_m ** 2, rel=0.1)
    assert rmse_d < 0.6 * rmse_r
    # the criterion is the Monte-Carlo's figure (400 runs: about 5 % sampling error on an RMSE)
    assert rmse_d == pytest.approx(v.rmse_m2, rel=0.15)
    assert rmse_r == pytest.approx(v.random_rmse_m2, rel=0.15)


def _direct_mse(model, q, cov, W):
    """The criterion from its definition: trace(B C)^2 + 2 trace(B C B C) + the noise's share, with
    B = mean A(v) - W, A(v) = J_p^T J_p (one marker, isotropic noise)."""
    J = model.jacobian(q)[:, :3, :]
    B = np.einsum("kri,krj->ij", J, J) / q.shape[0] - W
    BC = B @ cov
    noise = np.mean(4 * SIGMA ** 2 * np.einsum("kri,ij,krj->k", J, cov, J) + 6 * SIGMA ** 4) / q.shape[0]
    return np.trace(BC) ** 2 + 2 * np.trace(BC @ BC) + noise


def test_the_exchange_finds_the_best_subset_of_a_small_candidate_set():
    """Brute force over every 3 of 14 task poses, the criterion computed from its definition."""
    from optdesign.task import task_weight

    model = _arm3()
    rng = np.random.default_rng(4)
    q_cal = model.random_poses(8, rng)
    cov = evaluate(model, q_cal).covariance
    task = model.random_poses(14, rng)
    W = task_weight(model, task)
    v = design_validation(model, 3, covariance=cov, task=task)
    every = [_direct_mse(model, task[list(c)], cov, W) for c in itertools.combinations(range(14), 3)]
    assert v.rmse_m2 ** 2 == pytest.approx(min(every), rel=1e-9)
    assert validation_mse(model, v.plan.q, cov, task) == pytest.approx(v.rmse_m2 ** 2, rel=1e-9)
    # the random figure is the mean over every subset
    assert v.random_rmse_m2 ** 2 == pytest.approx(np.mean(every), rel=1e-9)


def test_validation_poses_respect_the_cell():
    model = optdesign.load_example("ur5-cell")
    rng = np.random.default_rng(0)
    q_cal = model.cell.sample_feasible(model, 30, rng)
    v = design_validation(model, 5, q_cal, n_candidates=200)
    assert np.all(model.cell.feasible(model, v.plan.q))
    assert "cell" in v.candidates_source and v.rmse_m2 < v.random_rmse_m2


def test_solve_writes_the_validation_plan_beside_the_plan(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    model = optdesign.load_example("paper-6dof")
    task = model.random_poses(80, np.random.default_rng(2))
    optdesign.Plan(task, model.joint_names).to_csv(tmp_path / "task.csv")
    code = main(["solve", "--example", "paper-6dof", "--task", "task.csv", "--validation", "4",
                 "--out", "plan.csv", "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    d = json.loads(out)["validation"]
    assert d["out"] == "plan-validation.csv"
    held = optdesign.load_plan(tmp_path / "plan-validation.csv")
    assert np.allclose(held.q, d["q"], rtol=1e-15, atol=0)
    assert all(any(np.allclose(p, t, rtol=1e-15, atol=0) for t in task) for p in held.q)
    assert d["std_rms_m"] <= d["random_std_rms_m"]


@pytest.mark.parametrize("argv, what", [
    (["--validation-out", "v.csv"], "--validation-out needs --validation"),
    (["--validation", "0"], "--validation must be"),
    (["--poses", "12..13", "--validation", "3"], "not a sweep"),
    (["--validation", "3", "--out", "p.csv", "--validation-out", "p.csv"], "the plan's own --out"),
])
def test_bad_validation_options_exit_2_in_one_line(tmp_path, capsys, monkeypatch, argv, what):
    monkeypatch.chdir(tmp_path)
    code = main(["solve", "--example", "paper-6dof", *argv])
    err = capsys.readouterr().err
    assert code == 2 and what in err and len(err.strip().splitlines()) == 1, err


def test_identify_reports_the_accuracy_with_the_noise_share_removed():
    model = _arm3()
    truth = perturbed_robot(model, seed=2, noise_std_m=SIGMA)
    rng = np.random.default_rng(7)
    q, qh = model.random_poses(15, rng), model.random_poses(2000, rng)
    res = optdesign.identify(model, (q, truth.measure(q, rng)), validate=(qh, truth.measure(qh, rng)))
    v = res.validation
    exact = np.sqrt(np.mean(np.sum((res.predict(qh) - truth.measure(qh)) ** 2, axis=1)))
    # 2000 held-out poses: the corrected figure is the noise-free error, the raw one is not
    assert v["accuracy_rms_m"] == pytest.approx(exact, rel=0.1)
    assert v["after_rms_m"] == pytest.approx(math.sqrt(exact ** 2 + 3 * SIGMA ** 2), rel=0.05)
    assert v["after_rms_m"] > 1.3 * exact
