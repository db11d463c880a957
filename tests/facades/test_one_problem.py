"""One problem, one certificate: the combinations of features that used to state false numbers.

Each test is a call a user made, with the independent truth its numbers must meet: Hadamard's
inequality for ``M0 + M`` (``det <= prod diag``, ``(M^-1)_ii >= 1/M_ii``), the definition of
an efficiency, and ``evaluate`` of the same plan.
"""

from __future__ import annotations

import numpy as np
import pytest

import optdesign
from optdesign import criteria as C
from optdesign.errors import InvalidInputError
from optdesign.prior import prior_from_measured, prior_from_std

pytest.importorskip("casadi")


class Half:
    """The user-cell protocol: joint 2 above 0.3 rad."""

    def feasible(self, model, q):  # noqa: ANN001, ANN201
        return np.asarray(q)[:, 1] > 0.3


def _hadamard_with_prior(model, m, M0):  # noqa: ANN001, ANN202
    d = m * model.information_diagonal_per_pose() + np.diag(M0)
    return float(np.sum(np.log(d))), float(np.sum(model.param_scales ** 2 / d))


def test_nlp_with_measured_poses_is_measured_against_the_bound_of_m0_plus_m() -> None:
    model = optdesign.load_example("paper-2dof")
    measured = np.array([[0, 0.5], [1, 1.2]])
    res = optdesign.design(model, 3, method="nlp", measured=measured)
    M0 = prior_from_measured(model, measured).information
    M = M0 + C.information_matrix(model.weighted_jacobian(res.plan.q))
    ld_max, a_min = _hadamard_with_prior(model, 3, M0)
    assert res.bounds.log_det_max == pytest.approx(ld_max, rel=1e-12)
    assert C.log_det(M) <= ld_max + 1e-9                       # Hadamard holds for M0 + M
    assert res.evaluation.d_efficiency == pytest.approx(np.exp((C.log_det(M) - ld_max) / 4), rel=1e-9)
    assert res.evaluation.d_efficiency <= 1 + 1e-9 and res.evaluation.a_efficiency <= 1 + 1e-9
    again = optdesign.evaluate(model, res.plan, prior=prior_from_measured(model, measured))
    assert again.d_efficiency == res.evaluation.d_efficiency


def test_evaluate_with_a_prior_never_uses_hadamard_without_m0() -> None:
    model = optdesign.load_example("paper-2dof")
    P = prior_from_std(model, {"length": 5e-4, "angle": 1.7e-3})
    plan = optdesign.design(model, 3, method="pattern").plan
    ev = optdesign.evaluate(model, plan, prior=P)
    ld_max, a_min = _hadamard_with_prior(model, 3, P.information)
    assert (ev.bounds.log_det_max, ev.bounds.a_min) == pytest.approx((ld_max, a_min), rel=1e-12)
    assert ev.d_efficiency <= 1 + 1e-9 and ev.a_efficiency <= 1 + 1e-9
    assert ev.bounds.kinds == {"D": C.PROVEN, "A": C.PROVEN}


@pytest.fixture(scope="module")
def cell_with_measured():  # noqa: ANN201
    model = optdesign.load_example("ur5-cell")
    done = model.cell.sample_feasible(model, 6, np.random.default_rng(1))
    res = optdesign.design(model, 10, method="exchange", measured=done, seed=0, n_candidates=400,
                           starts=1)
    return model, done, res


def test_a_cell_with_measured_poses_is_never_proven_by_its_sampled_estimate(cell_with_measured) -> None:
    model, done, res = cell_with_measured
    ev = res.evaluation
    assert ev.bounds.kinds == {"D": C.ESTIMATE, "A": C.ESTIMATE}
    assert ev.box_bounds.kinds == {"D": C.PROVEN, "A": C.PROVEN}
    assert res.status != "optimal" and "provably" not in res.message
    for e in (ev.d_efficiency, ev.a_efficiency, ev.box_d_efficiency, ev.box_a_efficiency):
        assert 0 < e <= 1 + 1e-9
    # The box bound ignores the cell, so it is at least as loose as the feasible estimate.
    assert ev.box_d_efficiency <= ev.d_efficiency + 1e-12
    # "over the joint box" is said of the proven box bound only, never of the cell's estimate
    assert "over the joint box (the cell ignored)" in res.message
    assert "certified" not in res.message or "feasible poses of the cell" in res.message


def test_evaluate_of_a_cell_plan_states_the_designs_numbers(cell_with_measured) -> None:
    model, done, res = cell_with_measured
    ev = optdesign.evaluate(model, res.plan, prior=prior_from_measured(model, done))
    for k in ("d_efficiency", "a_efficiency", "box_d_efficiency", "box_a_efficiency"):
        assert getattr(ev, k) == getattr(res.evaluation, k), k


def test_evaluate_of_a_plan_that_beats_the_estimate_widens_it_as_design_does() -> None:
    model = optdesign.load_example("ur5-cell")
    res = optdesign.design(model, 12, method="nlp", seed=0, n_starts=1)
    ev = optdesign.evaluate(model, res.plan)
    assert ev.d_efficiency == res.evaluation.d_efficiency <= 1 + 1e-9
    assert ev.a_efficiency == res.evaluation.a_efficiency <= 1 + 1e-9
    # another plan, evaluated later, never exceeds 1 either (the estimate widens with it)
    other = model.cell.sample_feasible(model, 12, np.random.default_rng(9))
    ev2 = optdesign.evaluate(model, other)
    assert ev2.d_efficiency <= 1 + 1e-9 and ev2.box_d_efficiency <= ev2.d_efficiency + 1e-12


def test_criterion_i_in_a_cell() -> None:
    model = optdesign.load_example("paper-2dof").with_setup(cell=Half())
    res = optdesign.design(model, 4, method="nlp", criterion="I", seed=0, n_starts=2)
    assert res.plan is not None and np.all(res.plan.q[:, 1] > 0.3)
    assert res.criterion == "I" and res.evaluation.i_efficiency <= 1 + 1e-9
    assert res.evaluation.box_i_efficiency <= 1 + 1e-9


@pytest.mark.parametrize("robot, m", [("ur5", 12), ("paper-6dof", 12)])
def test_auto_rejects_unknown_sub_options_in_one_line(robot: str, m: int) -> None:
    # on the planar arm the pattern wins at once: the bad option is read all the same
    with pytest.raises(InvalidInputError, match="bogus") as e:
        optdesign.design(robot, m, method="auto", effort=0, exchange_options={"bogus": 1})
    assert "\n" not in str(e.value)
    with pytest.raises(InvalidInputError, match="starts"):
        optdesign.design(robot, m, method="auto", relax_options={"starts": -1})


def test_pattern_in_a_cell_returns_no_violating_plan(tmp_path) -> None:  # noqa: ANN001
    model = optdesign.load_example("paper-6dof").with_setup(cell=Half())
    res = optdesign.design(model, method="pattern")
    assert res.status == "infeasible" and res.plan is None and "measuring cell" in res.message


def test_auto_on_given_poses_says_auto() -> None:
    model = optdesign.load_example("paper-2dof")
    cand = model.random_poses(30, np.random.default_rng(0))
    res = optdesign.design(model, 3, candidates=cand, seed=0)
    assert res.method == "auto" and res.info["sub_method"] == "relax"
    assert all(np.isclose(cand, q).all(axis=1).any() for q in res.plan.q)   # chosen among them


def test_bounds_of_one_kind_combine_and_estimates_never_prove() -> None:
    proven = C.Bounds(10.0, 2.0, "a")
    est = C.Bounds(9.0, 3.0, "b", kind=C.ESTIMATE)
    t = C.tightest(proven, est)
    assert t.kinds == {"D": C.ESTIMATE, "A": C.ESTIMATE} and (t.log_det_max, t.a_min) == (9.0, 3.0)
    w = C.widest(est, C.Bounds(9.5, 2.5, "c", kind=C.ESTIMATE))
    assert (w.log_det_max, w.a_min) == (9.5, 2.5)
    assert t.only(C.PROVEN) is None and t.only(C.ESTIMATE).log_det_max == 9.0
    from optdesign.result import status_for

    assert status_for(1.0, kind=C.ESTIMATE) == "converged" and status_for(1.0) == "optimal"


def test_box_jacobian_carries_exact_derivatives_that_match_central_differences() -> None:
    from optdesign.candidates.box import BoxJacobian, fd_blocks
    from optdesign.solvers.candidate import _jacobian_of

    model = optdesign.load_example("ur5")
    jac = _jacobian_of(model)
    assert isinstance(jac, BoxJacobian) and jac.derivatives is not None
    q = model.random_poses(3, np.random.default_rng(2))
    lo, hi = np.full(6, -np.inf), np.full(6, np.inf)
    B, dB = fd_blocks(jac, q, lo, hi)
    B_fd, dB_fd = fd_blocks(BoxJacobian(model.weighted_jacobian), q, lo, hi)
    np.testing.assert_allclose(B, B_fd, rtol=1e-9, atol=1e-9 * np.abs(B_fd).max())
    np.testing.assert_allclose(dB, dB_fd, atol=1e-6 * np.abs(dB_fd).max())
