"""Hooks of the NLP for the features that follow: prior information and extra constraints.

Both are off by default. Truths: finite differences of the criteria of ``M0 + M(q)``
computed by :mod:`optdesign.criteria`, the constraint evaluated on the returned plan in
numpy, and the unconstrained optimum (which must violate an active constraint).
"""

from __future__ import annotations

import numpy as np
import pytest

import optdesign
from optdesign import criteria as C
from optdesign.errors import InvalidInputError
from optdesign.models import PlanarModel

ca = pytest.importorskip("casadi")

from optdesign.solvers.nlp import NLPSettings  # noqa: E402
from optdesign.solvers.nlp.engine import Engine  # noqa: E402


@pytest.fixture(scope="module")
def arm() -> PlanarModel:
    return PlanarModel([1.0, 0.7, 0.5], np.radians([-170.0] * 3), np.radians([170.0] * 3), 1e-4,
                       name="three")


def _prior(model: PlanarModel, seed: int = 0) -> np.ndarray:
    """A positive definite prior of the size of this model's information (SI)."""
    B = model.weighted_jacobian(model.random_poses(3, np.random.default_rng(seed)))
    return 0.5 * C.information_matrix(B)


def _objective(model, q, crit, prior):  # noqa: ANN001, ANN202
    M = C.information_matrix(model.weighted_jacobian(q)) + prior
    if crit is C.D:
        return -C.log_det(M) / model.n_params
    return np.log(C.a_value(M, model.param_scales))


@pytest.mark.parametrize("crit", [C.D, C.A], ids=lambda c: c.name)
def test_prior_enters_objective_gradient_and_hessian(arm: PlanarModel, crit) -> None:  # noqa: ANN001
    m, P = 2, _prior(arm)          # 2 poses alone are singular (6 parameters, 4 rows): the prior fixes it
    eng = Engine(arm, m, crit, P)
    q = arm.random_poses(m, np.random.default_rng(4))
    x = q.reshape(-1)
    d = eng.derivatives(x, 2)
    q2 = arm.random_poses(m, np.random.default_rng(5))
    assert eng.derivatives(q2.reshape(-1), 0).value - d.value == pytest.approx(
        _objective(arm, q2, crit, P) - _objective(arm, q, crit, P), rel=1e-9, abs=1e-11)
    h, eye = 1e-5, np.eye(x.size)
    g_fd = np.array([(_objective(arm, (x + h * e).reshape(m, -1), crit, P)
                      - _objective(arm, (x - h * e).reshape(m, -1), crit, P)) / (2 * h) for e in eye])
    np.testing.assert_allclose(d.grad, g_fd, atol=1e-7 * max(1, np.abs(g_fd).max()))
    H_fd = np.array([(eng.derivatives(x + h * e, 1).grad - eng.derivatives(x - h * e, 1).grad)
                     / (2 * h) for e in eye])
    np.testing.assert_allclose(d.hess, H_fd, atol=1e-6 * max(1, np.abs(H_fd).max()))


def test_a_prior_problem_optimises_the_total_information(arm: PlanarModel) -> None:
    from optdesign.solvers.base import Problem
    from optdesign.solvers.nlp import NLPMethod

    P = 50.0 * _prior(arm, 1)
    opts = {"n_starts": 4}
    with_p = NLPMethod().solve(Problem(model=arm, poses=3, criterion=C.D, seed=0, options=opts,
                                       prior=P))
    without = optdesign.design(arm, poses=3, method="nlp", seed=0, n_starts=4)
    total = [C.log_det(C.information_matrix(arm.weighted_jacobian(r.plan.q)) + P)
             for r in (with_p, without)]
    assert total[0] >= total[1] - 1e-9
    # The bound is Hadamard's augmentation form, with diag(M0): the total cannot beat it.
    d = 3 * arm.information_diagonal_per_pose() + np.diag(P)
    assert with_p.bounds.log_det_max == pytest.approx(np.sum(np.log(d)), rel=1e-12)
    assert total[0] <= with_p.bounds.log_det_max + 1e-9
    # The runs record the criterion of the total information.
    best = with_p.info["runs"][0]
    assert np.isfinite(best["log_det"])


def test_the_prior_comes_from_the_problem_only(arm: PlanarModel) -> None:
    with pytest.raises(InvalidInputError, match="prior") as e:
        optdesign.design(arm, poses=3, method="nlp", prior=np.eye(4))
    assert "\n" not in str(e.value) and "Unknown option" in str(e.value)


def test_constraints_are_honoured(arm: PlanarModel) -> None:
    """Toy cell constraint: the joint angles of each pose sum to at most c."""
    c = -0.5
    free = optdesign.design(arm, poses=4, method="nlp", seed=0, n_starts=3, seed_methods=())
    assert np.any(free.plan.q.sum(axis=1) > c + 1e-3)      # the constraint is active

    def cell(Q):  # noqa: ANN001, ANN202
        return ca.sum2(Q), -np.inf, c

    res = optdesign.design(arm, poses=4, method="nlp", seed=0, n_starts=3, seed_methods=(),
                           constraints=cell)
    sums = res.plan.q.sum(axis=1)
    assert np.all(sums <= c + 1e-6)
    arm.check_plan(res.plan.q, "test", tol=0.0)
    assert res.status in ("converged", "optimal")
    # A constrained optimum is no better than the unconstrained one.
    assert res.evaluation.log_det <= free.evaluation.log_det + 1e-9


def test_infeasible_runs_never_win(arm: PlanarModel) -> None:
    def impossible(Q):  # noqa: ANN001, ANN202
        return ca.sum2(Q), 100.0, np.inf                     # sums above 100 rad: out of the box

    res = optdesign.design(arm, poses=4, method="nlp", seed=0, n_starts=2, seed_methods=(),
                           constraints=impossible)
    assert res.plan is None and res.status == "solver_error"


@pytest.mark.parametrize("opts, name", [
    ({"bogus": 1}, "bogus"), ({"n_starts": -1}, "n_starts"), ({"max_iter": 0}, "max_iter"),
    ({"tol": "x"}, "tol"), ({"max_time": 0}, "max_time"), ({"hessian": "bfgs"}, "hessian"),
    ({"profile": "hot"}, "profile"), ({"stop_at_bound": "yes"}, "stop_at_bound"),
    ({"seed_methods": "relax"}, "seed_methods"), ({"seed_methods": ("relx",)}, "seed_methods"),
    ({"bounds": 3.0}, "bounds"), ({"constraints": 3}, "constraints"), ({"prior": "x"}, "prior")])
def test_every_option_is_checked_in_one_line(opts: dict, name: str) -> None:
    with pytest.raises(InvalidInputError, match=name) as e:
        NLPSettings.from_options(opts, "method 'nlp'")
    assert "\n" not in str(e.value)


def test_unknown_option_lists_the_allowed_ones() -> None:
    with pytest.raises(InvalidInputError) as e:
        NLPSettings.from_options({"n_start": 3}, "method 'nlp'")
    assert "n_starts" in str(e.value) and "max_iter" in str(e.value)
    assert NLPSettings.from_options({}, "x") == NLPSettings()
