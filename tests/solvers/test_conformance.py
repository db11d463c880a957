"""Conformance kit: every design method in this build against one set of problems with known optima.

In the spirit of scikit-learn's estimator checks, each check is parametrised
over :func:`optdesign.available_methods`, so a new backend registered in
``optdesign.solvers.METHODS`` is picked up with no change here.

The problems and where their optimum comes from (never from the code under test):

* ``paper-6dof``, 12 poses, the paper's limits: Hadamard's bound, attained by
  the shipped plan of eqs. (10)-(11) (checked below);
* a 2-link arm without limits, 2 poses: Hadamard's bound, attained by any two
  poses whose q2 differ by pi (eq. 5);
* a 3-link arm without limits, 3 and 4 poses: Hadamard's bound, attained by
  eqs. (7) and (8);
* a 2-link arm whose elbow range (100 deg) is narrower than pi, 3 poses: eq. (4)
  cannot hold (Rule 2); the optimum comes from brute force over a 1-degree grid
  of elbow angles (the shoulder does not enter M).

The contract checked for every method, criterion and problem:

* the plan is inside the joint limits, and has the requested number of poses when
  the status says it is an answer (``optimal``, ``converged``);
* the status is in the shared vocabulary;
* a method that says ``optimal`` is within 1e-6 of the known optimum; one that
  says ``converged`` is within its tolerance (``EFFICIENCY_TOL``);
* the evaluation it reports matches an independent recomputation;
* its certified bound is never below the known optimum, the criterion of its own
  plan, of every other method's plan, or of random plans;
* the same seed gives the same plan.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pytest

import optdesign
from optdesign import criteria as C
from optdesign.models import KinematicModel, PlanarModel
from optdesign.result import STATUSES, Result

#: Efficiency tolerance of a ``converged`` plan against the known optimum (default for others).
#: Every method reaches the known optimum of these small problems to rounding (measured: 1 -
#: efficiency below 1e-15 for every method, problem, criterion and seeds 0-3), so a method that
#: falls short by more than a solver tolerance fails, not only one 2 % off.
EFFICIENCY_TOL: dict[str, float] = {}
DEFAULT_TOL = 1e-6
#: A method claiming ``optimal`` must be this close to the truth, whatever the method.
OPTIMAL_TOL = 1e-6

PI = np.pi


@dataclass(frozen=True)
class Known:
    """A problem with its known optimum: log det (D) and A-value (A), and a plan reaching them."""

    name: str
    model: KinematicModel
    poses: int
    log_det: float
    a_value: float
    plan: np.ndarray


def _crit(model: KinematicModel, q: np.ndarray) -> tuple[float, float]:
    M = C.information_matrix(model.weighted_jacobian(np.asarray(q, dtype=float)))
    return C.log_det(M), C.a_value(M, model.param_scales)


def _hadamard_known(name: str, model: KinematicModel, plan: np.ndarray) -> Known:
    b = C.hadamard_bounds(model.information_diagonal_per_pose(), len(plan), model.param_scales)
    return Known(name, model, len(plan), b.log_det_max, b.a_min, np.asarray(plan, dtype=float))


def _brute_force_narrow() -> Known:
    """2-link arm, elbow in [0, 100] deg, 3 poses: best multiset of elbow angles on a fine grid."""
    model = PlanarModel([1.0, 0.6], np.radians([-180.0, 0.0]), np.radians([180.0, 100.0]), 1e-4,
                        name="narrow-2link")
    g = np.radians(np.linspace(0.0, 100.0, 101))
    B = model.weighted_jacobian(np.stack([np.zeros_like(g), g], axis=1))
    A = np.einsum("gri,grj->gij", B, B)
    idx = np.array(list(itertools.combinations_with_replacement(range(g.size), 3)))
    M = A[idx].sum(axis=1)
    sign, ld = np.linalg.slogdet(M)
    ld = np.where(sign > 0, ld, -np.inf)
    # Near-singular multisets are far from either optimum; leaving them out keeps inv() exact.
    ok = ld > ld.max() - 40.0
    av = np.full(ld.shape, np.inf)
    av[ok] = np.einsum("nii,i->n", np.linalg.inv(M[ok]), model.param_scales ** 2)
    i, j = int(np.argmax(ld)), int(np.argmin(av))
    plan = np.stack([np.zeros(3), g[idx[i]]], axis=1)
    # The best D and A plans happen to coincide on this problem (both at the limits).
    assert np.array_equal(idx[i], idx[j])
    return Known("narrow-2link", model, 3, float(ld[i]), float(av[j]), plan)


@lru_cache(maxsize=None)
def problems() -> dict[str, Known]:
    paper = optdesign.load_example("paper-6dof")
    two = PlanarModel([1.0, 1.0], [-PI, -PI], [PI, PI], 1e-4, name="2link-free")
    three = PlanarModel([1.0, 0.7, 0.5], [-PI] * 3, [PI] * 3, 1e-4, name="3link-free")
    t = 2 * PI / 3
    eq7 = [[0.3, 0.2, -0.4], [-1.0, 0.2 + t, -0.4 + t], [2.0, 0.2 - t, -0.4 - t]]
    eq8 = [[0.0, 0.5, 1.0], [1.0, 0.5 - PI, 1.0], [2.0, -1.2, 1.0 - PI], [-2.0, -1.2 + PI, 1.0 - PI]]
    out = [
        _hadamard_known("paper-6dof", paper, optdesign.load_plan("paper-6dof-eq10").q),
        _hadamard_known("2link-free", two, np.array([[0.4, -0.5], [-1.1, -0.5 + PI]])),
        _hadamard_known("3link-free-3", three, np.array(eq7)),
        _hadamard_known("3link-free-4", three, np.array(eq8)),
        _brute_force_narrow(),
    ]
    return {k.name: k for k in out}


METHODS = optdesign.available_methods()
PROBLEMS = ["paper-6dof", "2link-free", "3link-free-3", "3link-free-4", "narrow-2link"]
SMALL = ["2link-free", "3link-free-4", "narrow-2link"]


@lru_cache(maxsize=None)
def solve(method: str, problem: str, criterion: str, seed: int = 0) -> Result:
    k = problems()[problem]
    return optdesign.design(k.model, poses=k.poses, method=method, criterion=criterion, seed=seed)


def _value(log_det: float, a: float, criterion: str) -> float:
    return log_det if criterion == "D" else -a


def _efficiency(known: Known, q: np.ndarray, criterion: str) -> float:
    ld, a = _crit(known.model, q)
    if criterion == "D":
        return float(np.exp((ld - known.log_det) / known.model.n_params))
    return float(known.a_value / a)


# -- the truths themselves ------------------------------------------------------------------------
@pytest.mark.parametrize("problem", PROBLEMS)
def test_known_plan_reaches_known_optimum(problem: str) -> None:
    k = problems()[problem]
    k.model.check_plan(k.plan, "test", tol=1e-12)
    ld, a = _crit(k.model, k.plan)
    assert ld == pytest.approx(k.log_det, abs=1e-9)
    assert a == pytest.approx(k.a_value, rel=1e-9)


def test_two_link_optimum_is_q2_apart_by_pi() -> None:
    k = problems()["2link-free"]
    for d in (PI, 0.9 * PI):
        q = np.array([[0.0, 0.3], [0.0, 0.3 + d]])
        assert (_crit(k.model, q)[0] >= k.log_det - 1e-9) == (d == PI)


# -- the contract, for every method ---------------------------------------------------------------
@pytest.mark.parametrize("criterion", ["D", "A"])
@pytest.mark.parametrize("problem", PROBLEMS)
@pytest.mark.parametrize("method", METHODS)
def test_contract(method: str, problem: str, criterion: str) -> None:
    k = problems()[problem]
    res = solve(method, problem, criterion)
    assert res.status in STATUSES
    assert res.method == method and res.criterion == criterion
    if res.status in ("optimal", "converged"):
        assert res.plan is not None
    if res.plan is None:
        return
    q = res.plan.q
    assert q.shape[1] == k.model.n_joints
    if res.status in ("optimal", "converged"):
        # A usable answer has the requested size (a Rule-2 seed may have its pattern's size).
        assert q.shape[0] == k.poses
    k.model.check_plan(q, f"{method} on {problem}", tol=0.0)
    ld, a = _crit(k.model, q)
    # What the method reports is what the plan gives.
    if res.evaluation is not None:
        assert res.evaluation.log_det == pytest.approx(ld, abs=1e-9)
        assert res.evaluation.a_value == pytest.approx(a, rel=1e-9)
    if q.shape[0] != k.poses:
        return
    # Nothing beats the known optimum.
    assert ld <= k.log_det + 1e-9 and a >= k.a_value * (1 - 1e-9)
    eff = _efficiency(k, q, criterion)
    if res.status == "optimal":
        assert eff >= 1 - OPTIMAL_TOL, f"{method} says optimal at efficiency {eff}"
    elif res.status == "converged":
        tol = EFFICIENCY_TOL.get(method, DEFAULT_TOL)
        assert eff >= 1 - tol, f"{method} converged at efficiency {eff} (tolerance {tol})"


@pytest.mark.parametrize("criterion", ["D", "A"])
@pytest.mark.parametrize("problem", PROBLEMS)
@pytest.mark.parametrize("method", METHODS)
def test_certified_bound_never_below_any_plan(method: str, problem: str, criterion: str) -> None:
    k = problems()[problem]
    res = solve(method, problem, criterion)
    b = res.bounds
    if b is None:
        return
    # The bound is for plans of the size of the method's plan (a Rule-2 seed may differ).
    size = k.poses if res.plan is None else res.plan.n_poses
    plans = [k.plan] + [solve(other, problem, crit).plan for other in METHODS for crit in "DA"]
    rng = np.random.default_rng(11)
    plans += [k.model.random_poses(size, rng) for _ in range(200)]
    for q in plans:
        q = None if q is None else np.asarray(getattr(q, "q", q))
        if q is None or q.shape[0] != size:
            continue
        ld, a = _crit(k.model, q)
        assert ld <= b.log_det_max + 1e-9, f"{method}'s {b.source} D bound is below a plan"
        assert a >= b.a_min * (1 - 1e-9), f"{method}'s {b.source} A bound is above a plan"
    if res.evaluation is not None:
        for e in (res.evaluation.d_efficiency, res.evaluation.a_efficiency):
            assert e is None or e <= 1 + 1e-9


@pytest.mark.parametrize("criterion", ["D", "A"])
@pytest.mark.parametrize("problem", SMALL)
@pytest.mark.parametrize("method", METHODS)
def test_deterministic_for_a_fixed_seed(method: str, problem: str, criterion: str) -> None:
    k = problems()[problem]
    a = solve(method, problem, criterion)      # the contract's run (seed 0), reused
    b = optdesign.design(k.model, poses=k.poses, method=method, criterion=criterion, seed=0)
    assert a.status == b.status
    if a.plan is None:
        assert b.plan is None
    else:
        np.testing.assert_array_equal(a.plan.q, b.plan.q)


@pytest.mark.parametrize("method", METHODS)
def test_every_method_refuses_an_unknown_option(method: str) -> None:
    # A misspelt option must not be ignored silently (pattern used to drop it); every
    # backend says so in one line naming the method, before any work.
    with pytest.raises(optdesign.InvalidInputError, match=rf"Unknown option\(s\) famly for method '{method}'") as e:
        optdesign.design("paper-2dof", poses=2, method=method, seed=0, famly="extended")
    assert "\n" not in str(e.value)


def test_a_method_that_is_not_a_name_is_refused_in_one_line() -> None:
    with pytest.raises(optdesign.InvalidInputError, match="The 'method' parameter of design must be one of"):
        optdesign.design("paper-2dof", method=["nlp"])  # type: ignore[arg-type]
