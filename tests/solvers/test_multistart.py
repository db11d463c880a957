"""The winner of a multistart (:mod:`optdesign.solvers.multistart`), with stand-in runs."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

import optdesign
from optdesign import criteria as C
from optdesign.models import PlanarModel
from optdesign.result import status_for
from optdesign.evaluation import default_bounds
from optdesign.solvers.multistart import best_result, plan_figures


@dataclass
class Run:
    label: str
    q: np.ndarray
    value: float
    status: str = "converged"
    ipopt_status: str = "Solve_Succeeded"
    feasible: bool = True

    def summary(self) -> dict[str, Any]:
        return {"label": self.label}


@pytest.fixture(scope="module")
def arm() -> PlanarModel:
    return PlanarModel([1.0, 0.6], np.radians([-180.0, 0.0]), np.radians([180.0, 100.0]), 1e-4,
                       name="narrow")


def _runs(arm: PlanarModel, crit: C.Criterion, n: int = 5) -> list[Run]:
    rng = np.random.default_rng(0)
    out = []
    for i in range(n):
        q = arm.random_poses(3, rng)
        out.append(Run(f"r{i}", q, plan_figures(arm, q, crit)[0]))
    return out


@pytest.mark.parametrize("crit", [C.D, C.A], ids=lambda c: c.name)
def test_best_run_wins_and_infeasible_never(arm: PlanarModel, crit: C.Criterion) -> None:
    runs = _runs(arm, crit)
    best = max(runs, key=lambda r: crit.score(r.value))
    res = best_result(arm, runs, crit, default_bounds(arm, 3), "nlp", time.perf_counter(), {})
    assert res.info["best_start"] == best.label
    np.testing.assert_array_equal(res.plan.q, best.q)
    best.feasible = False
    res2 = best_result(arm, runs, crit, None, "nlp", time.perf_counter(), {})
    assert res2.info["best_start"] != best.label and res2.info["n_runs"] == len(runs)


def test_status_and_efficiency_against_the_given_bound(arm: PlanarModel) -> None:
    runs = _runs(arm, C.D)
    best = max(runs, key=lambda r: r.value)
    M = C.information_matrix(arm.weighted_jacobian(best.q))
    at = C.Bounds(C.log_det(M), C.a_value(M, arm.param_scales), "relaxation")
    res = best_result(arm, runs, C.D, at, "nlp", time.perf_counter(), {})
    assert res.status == "optimal" and res.evaluation.d_efficiency == pytest.approx(1.0)
    above = C.Bounds(C.log_det(M) + 2 * np.log(1.25), 0.0, "relaxation")     # p = 4: eff 0.8^(1/2)
    res = best_result(arm, runs, C.D, above, "nlp", time.perf_counter(), {})
    assert res.status == "converged"
    assert res.evaluation.d_efficiency == pytest.approx(np.exp(-2 * np.log(1.25) / 4))
    res = best_result(arm, runs, C.D, above, "nlp", time.perf_counter(), {}, stopped_by_time=True)
    assert res.status == "user_limit" and "time limit" in res.message


def test_unpolished_seed_can_win_and_no_plan_is_a_solver_error(arm: PlanarModel) -> None:
    runs = _runs(arm, C.D)
    good = optdesign.design(arm, poses=3, method="nlp", seed=0, n_starts=2).plan.q
    res = best_result(arm, runs, C.D, None, "nlp", time.perf_counter(), {},
                      extra=[("seed (unpolished)", good, "converged")])
    assert res.info["best_start"] == "seed (unpolished)"
    bad = [Run("x", np.zeros((1, 2)), -np.inf, "solver_error")]
    res = best_result(arm, bad, C.D, None, "nlp", time.perf_counter(), {})
    assert res.plan is None and res.status == "solver_error"


def test_status_for() -> None:
    assert status_for(1.0, hit_limit=True) == "optimal"
    assert status_for(0.9, failed=True, hit_limit=True) == "solver_error"
    assert status_for(0.9, hit_limit=True) == "user_limit"
    assert status_for(0.9) == "converged" and status_for(None) == "converged"
    assert status_for(1.0 - 0.5 * C.OPTIMAL_TOL) == "optimal"
    assert status_for(1.0 - 2.0 * C.OPTIMAL_TOL) == "converged"
