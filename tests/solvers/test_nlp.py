"""The CasADi/IPOPT designer (method "nlp") and the "auto" strategy.

Truths used: the seed paper's plan (eqs. 10-11) reaching Hadamard's bound,
finite differences of the criteria of :mod:`optdesign.criteria` (independent
of the NLP's own derivative code), and random plans.
"""

from __future__ import annotations

import subprocess
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

import optdesign
from optdesign import criteria as C
from optdesign.errors import InvalidInputError
from optdesign.models import KinematicModel, PlanarModel
from optdesign.result import STATUSES

PI = np.pi

ca = pytest.importorskip("casadi")

from optdesign.solvers.nlp import ipopt as IP  # noqa: E402
from optdesign.solvers.nlp.engine import Engine  # noqa: E402
from optdesign.solvers.nlp.runs import Start, polish  # noqa: E402
from optdesign.solvers.seeds import periodic_joints, wide_joint_variants  # noqa: E402


# -- a small non-planar model: a pan-tilt arm measured in 3-D ------------------------------------
def _pan_tilt_rows(q1: Any, q2: Any, l2: float, cos: Any, sin: Any, zero: Any, one: Any) -> list:
    c1, s1, c2, s2 = cos(q1), sin(q1), cos(q2), sin(q2)
    # parameters: dth1, dth2, dl2, dz, bx, by
    return [[-l2 * c2 * s1, -l2 * s2 * c1, c2 * c1, zero, one, zero],
            [l2 * c2 * c1, -l2 * s2 * s1, c2 * s1, zero, zero, one],
            [zero, l2 * c2, s2, one, zero, zero]]


@dataclass(frozen=True, eq=False)
class PanTilt(KinematicModel):
    """Pan (about z) and tilt (about y) joints, arm length l2, 3-D position measured."""

    l2: float = 0.8
    name: str = "pan-tilt"

    joint_names = ("q1", "q2")
    joint_types = ("revolute", "revolute")
    param_names = ("dth1", "dth2", "dl2", "dz", "bx", "by")
    param_kinds = ("angle", "angle", "length", "length", "length", "length")
    meas_names = ("x", "y", "z")

    @property
    def lower(self) -> np.ndarray:  # type: ignore[override]
        return np.radians([-170.0, -60.0])

    @property
    def upper(self) -> np.ndarray:  # type: ignore[override]
        return np.radians([170.0, 90.0])

    @property
    def param_scales(self) -> np.ndarray:  # type: ignore[override]
        return np.array([self.l2, self.l2, 1, 1, 1, 1.0])

    @property
    def noise_std(self) -> np.ndarray:  # type: ignore[override]
        return np.full(3, 1e-4)

    def measure(self, q, params=None):  # pragma: no cover - not used by the designers
        raise NotImplementedError

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        q = np.atleast_2d(q)
        z, o = np.zeros(len(q)), np.ones(len(q))
        rows = _pan_tilt_rows(q[:, 0], q[:, 1], self.l2, np.cos, np.sin, z, o)
        return np.stack([np.stack(r, axis=-1) for r in rows], axis=1)

    def symbolic_jacobian(self, q: Any) -> Any:
        rows = _pan_tilt_rows(q[0], q[1], self.l2, ca.cos, ca.sin, ca.SX(0), ca.SX(1))
        return ca.vertcat(*[ca.horzcat(*r) for r in rows])


@pytest.fixture(scope="module")
def paper() -> KinematicModel:
    return optdesign.load_example("paper-6dof")


@pytest.fixture(scope="module")
def tight(paper: PlanarModel) -> PlanarModel:
    lim = np.radians([[-140, 0], [-60, 60], [-45, 90], [-180, 180], [0, 120], [0, 150]])
    return PlanarModel(paper.link_lengths, lim[:, 0], lim[:, 1], paper.noise_std_m, name="tight")


def _criterion(model: KinematicModel, q: np.ndarray, criterion: str) -> float:
    M = C.information_matrix(model.weighted_jacobian(q))
    return -C.log_det(M) / model.n_params if criterion == "D" else np.log(C.a_value(M, model.param_scales))


# -- import hygiene -------------------------------------------------------------------------------
def test_import_does_not_load_casadi() -> None:
    code = ("import sys, optdesign, optdesign.solvers.nlp, optdesign.solvers.auto, "
            "optdesign.solvers.nlp.engine, optdesign.solvers.nlp.runs, optdesign.solvers.seeds, "
            "optdesign.solvers.multistart, optdesign.criteria.derivatives; "
            "optdesign.available_methods(); "
            "sys.exit(1 if 'casadi' in sys.modules or 'cvxpy' in sys.modules else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0


# -- exact derivatives against finite differences of optdesign.criteria --------------------------
@pytest.mark.parametrize("criterion", ["D", "A"])
@pytest.mark.parametrize("which", ["paper", "pantilt"])
def test_derivatives_match_finite_differences(criterion: str, which: str, paper: PlanarModel) -> None:
    model = paper if which == "paper" else PanTilt()
    m = 7 if which == "paper" else 4
    eng = Engine(model, m, C.get(criterion))
    q = model.random_poses(m, np.random.default_rng(3))
    x = q.reshape(-1)
    d = eng.derivatives(x, 2)
    # The value differs from the criteria module's only by a constant (the column scaling).
    q2 = model.random_poses(m, np.random.default_rng(4))
    dv = eng.derivatives(q2.reshape(-1), 0).value - d.value
    assert dv == pytest.approx(_criterion(model, q2, criterion) - _criterion(model, q, criterion),
                               rel=1e-9, abs=1e-11)
    h = 1e-5
    eye = np.eye(x.size)
    g_fd = np.array([(_criterion(model, (x + h * e).reshape(m, -1), criterion)
                      - _criterion(model, (x - h * e).reshape(m, -1), criterion)) / (2 * h) for e in eye])
    np.testing.assert_allclose(d.grad, g_fd, atol=1e-7 * max(1, np.abs(g_fd).max()))
    H_fd = np.array([(eng.derivatives(x + h * e, 1).grad - eng.derivatives(x - h * e, 1).grad) / (2 * h)
                     for e in eye])
    np.testing.assert_allclose(d.hess, H_fd, atol=1e-6 * max(1, np.abs(H_fd).max()))


def test_free_joint_detected(paper: PlanarModel) -> None:
    # q1 never enters the planar information matrix (only link-angle differences do).
    eng = Engine(paper, 4, C.D)
    assert eng.free_joints.tolist() == [True] + [False] * 5
    q = paper.random_poses(4, np.random.default_rng(0))
    q_rot = q.copy()
    q_rot[:, 0] += 0.7
    assert _criterion(paper, q_rot, "D") == pytest.approx(_criterion(paper, q, "D"), abs=1e-12)
    # Panning moves the measured point relative to the base-offset parameters: not free.
    assert Engine(PanTilt(), 4, C.D).free_joints.tolist() == [False, False]


# -- the paper's robot: the NLP reaches Hadamard's bound ------------------------------------------
@pytest.mark.parametrize("criterion", ["D", "A"])
@pytest.mark.parametrize("method", ["nlp", "auto"])
def test_paper_robot_reaches_bound(method: str, criterion: str) -> None:
    res = optdesign.design("paper-6dof", poses=12, method=method, criterion=criterion, seed=1)
    ev = res.evaluation
    assert res.status == "optimal"
    assert ev.d_efficiency >= 0.999999 and ev.a_efficiency >= 0.999999
    assert ev.eq4_residual < 1e-3
    assert res.method == method and res.plan.n_poses == 12
    model = optdesign.load_example("paper-6dof")
    model.check_plan(res.plan.q, "test", tol=0.0)


def test_random_start_without_pattern(paper: PlanarModel) -> None:
    res = optdesign.design(paper, poses=12, method="nlp", seed=2, seed_methods=(), n_starts=1)
    assert res.info["best_start"] == "random[0]" and res.info["n_runs"] == 1
    assert res.evaluation.d_efficiency >= 0.999999 and res.status == "optimal"


def test_limited_memory_hessian(paper: PlanarModel) -> None:
    res = optdesign.design(paper, poses=12, method="nlp", seed=2, seed_methods=(), n_starts=1,
                           hessian="limited-memory", max_iter=1000)
    assert res.evaluation.d_efficiency >= 0.99999


@pytest.mark.parametrize("criterion", ["D", "A"])
def test_optimal_seed_is_kept_exactly(paper: PlanarModel, criterion: str) -> None:
    plan = optdesign.load_plan("paper-6dof-eq10")
    res = optdesign.design(paper, poses=12, method="nlp", criterion=criterion, seed=0,
                           seed_methods=(), n_starts=0, initial=plan)
    assert res.status == "optimal"
    np.testing.assert_array_equal(res.plan.q, plan.q)


def test_polish_never_worse_than_seed(tight: PlanarModel) -> None:
    seed = tight.random_poses(12, np.random.default_rng(3))
    res = optdesign.design(tight, poses=12, method="nlp", seed=0, seed_methods=(), n_starts=0,
                           initial=seed, max_iter=1)
    assert res.evaluation.log_det >= C.log_det(C.information_matrix(tight.weighted_jacobian(seed)))


# -- statuses -------------------------------------------------------------------------------------
def test_iteration_limit_is_user_limit(tight: PlanarModel) -> None:
    res = optdesign.design(tight, poses=12, method="nlp", seed=0, seed_methods=(), n_starts=1,
                           max_iter=2)
    assert res.status == "user_limit"
    assert res.info["runs"][0]["ipopt_status"] == "Maximum_Iterations_Exceeded"
    tight.check_plan(res.plan.q, "test", tol=0.0)


def test_ipopt_status_map() -> None:
    assert set(IP.IPOPT_STATUS.values()) <= set(STATUSES)
    assert IP.IPOPT_STATUS["Solve_Succeeded"] == "converged"
    assert IP.IPOPT_STATUS.get("Restoration_Failed", "solver_error") == "solver_error"


def test_singular_start_is_perturbed(paper: PlanarModel) -> None:
    # 12 copies of one pose: rank 2 information, the objective is +inf at the start.
    q = np.tile(paper.random_poses(1, np.random.default_rng(0)), (12, 1))
    assert C.log_det(C.information_matrix(paper.weighted_jacobian(q))) == -np.inf
    runs, _ = polish(paper, [Start(q, "singular")], C.D)
    assert runs[0].status == "converged" and np.isfinite(runs[0].log_det)


def test_unusable_start_is_a_status_not_an_exception() -> None:
    # Four parameters, one pose of two measurements: M is singular for every plan.
    model = PlanarModel([1.0, 1.0], [-PI, -PI], [PI, PI], 1e-4, name="two")
    runs, _ = polish(model, [Start(np.zeros((1, 2)), "hopeless")], C.D)
    assert runs[0].status == "solver_error"


def test_tightened_limits_converge_inside_limits(tight: PlanarModel) -> None:
    res = optdesign.design(tight, poses=12, method="nlp", seed=0, n_starts=4)
    assert res.status == "converged"
    tight.check_plan(res.plan.q, "test", tol=0.0)
    # A local optimum of a smooth problem beats every random plan by far.
    rng = np.random.default_rng(5)
    best_random = max(-_criterion(tight, tight.random_poses(12, rng), "D") for _ in range(200))
    assert -_criterion(tight, res.plan.q, "D") > best_random
    assert 0.8 < res.evaluation.d_efficiency < 1.0    # Rule 2: Hadamard's bound is out of reach


# -- built once per shape -------------------------------------------------------------------------
def test_nlp_built_once_per_shape(monkeypatch: pytest.MonkeyPatch) -> None:
    model = PlanarModel([1.0, 0.7, 0.5], [-np.pi] * 3, [np.pi] * 3, 1e-4, name="three")
    builds: list[tuple] = []
    real = IP.build_solver

    def counting(*args: Any, **kw: Any) -> Any:
        builds.append(args[1:])
        return real(*args, **kw)

    monkeypatch.setattr(IP, "build_solver", counting)
    for seed in (0, 1):
        optdesign.design(model, poses=4, method="nlp", seed=seed, n_starts=3, stop_at_bound=False,
                         seed_methods=())
    assert builds == [("cold", "exact", 1e-10, 300, None)]
    optdesign.design(model, poses=5, method="nlp", seed=0, n_starts=1, seed_methods=())
    assert len(builds) == 2


# -- non-planar robots ----------------------------------------------------------------------------
@pytest.mark.parametrize("method", ["nlp", "auto"])
def test_non_planar_model(method: str) -> None:
    model = PanTilt()
    res = optdesign.design(model, poses=6, method=method, seed=0)
    assert res.status == "converged"
    model.check_plan(res.plan.q, "test", tol=0.0)
    # No closed-form bound for this robot: the result is stated against the certified
    # relaxation bound (as evaluate states it), which the plan cannot beat.
    if res.bounds is not None:
        assert res.evaluation.log_det <= res.bounds.log_det_max + 1e-9
        assert res.evaluation.d_efficiency == optdesign.evaluate(model, res.plan).d_efficiency
    rng = np.random.default_rng(1)
    best_random = max(-_criterion(model, model.random_poses(6, rng), "D") for _ in range(300))
    assert -_criterion(model, res.plan.q, "D") > best_random


# -- options --------------------------------------------------------------------------------------
@pytest.mark.parametrize("opts", [{"bogus": 1}, {"hessian": "bfgs"}, {"n_starts": -1},
                                  {"seed_methods": "relax"}, {"max_time": 0}])
def test_bad_options(opts: dict) -> None:
    with pytest.raises(InvalidInputError):
        optdesign.design("paper-2dof", poses=2, method="nlp", **opts)


def test_auto_rejects_unknown_option() -> None:
    with pytest.raises(InvalidInputError):
        optdesign.design("paper-2dof", poses=2, method="auto", bogus=1)


def test_too_few_poses() -> None:
    with pytest.raises(optdesign.NotIdentifiableError):
        optdesign.design("paper-6dof", poses=5, method="nlp")


def test_auto_reports_sub_methods(tight: PlanarModel) -> None:
    res = optdesign.design(tight, poses=12, method="auto", seed=0)
    info = res.info
    assert res.method == "auto" and "winner" in info
    assert {"pattern", "exchange", "relax", "nlp"} <= set(info["sub_methods"])
    for name, d in info["sub_methods"].items():
        assert "seconds" in d, name
    assert res.plan.source.startswith("auto:")


# -- full-turn joints are unbounded in the NLP, and wrapped back ---------------------------------
def test_periodic_joints_and_wrapping(paper: PlanarModel, tight: PlanarModel) -> None:
    assert periodic_joints(paper).tolist() == [False, False, False, True, False, True]
    assert periodic_joints(tight).tolist() == [False, False, False, True, False, False]
    # The design decision rests on this: M is 2 pi-periodic in a revolute joint.
    q = paper.random_poses(12, np.random.default_rng(8))
    shifted = q.copy()
    shifted[:, 3] += 2 * np.pi * np.random.default_rng(9).integers(-2, 3, 12)
    assert _criterion(paper, shifted, "D") == pytest.approx(_criterion(paper, q, "D"), abs=1e-12)
    # Seeds pressed against the +-180 deg wall: results are wrapped into the limits.
    seed = tight.random_poses(12, np.random.default_rng(10))
    seed[:, 3] = np.where(np.arange(12) % 2, tight.upper[3] - 1e-3, tight.lower[3] + 1e-3)
    runs, _ = polish(tight, [Start(seed, "wall", "warm")], C.D)
    tight.check_plan(runs[0].q, "test", tol=0.0)
    assert runs[0].status == "converged" and runs[0].value > runs[0].seed_value   # D: log det


def test_wide_joint_variants_keep_narrow_joints(tight: PlanarModel) -> None:
    seed = tight.random_poses(12, np.random.default_rng(0))
    free = Engine(tight, 12, C.D).free_joints
    out = wide_joint_variants(tight, [("s", seed)], 2, np.random.default_rng(1), free)
    assert len(out) == 2
    for _, q in out:
        tight.check_plan(q, "test", tol=0.0)
        # q1 does not move M and q2, q3, q5, q6 are narrower than pi: kept; q4 redrawn.
        np.testing.assert_array_equal(q[:, [0, 1, 2, 4, 5]], seed[:, [0, 1, 2, 4, 5]])
        assert np.all(q[:, 3] != seed[:, 3])


@pytest.mark.parametrize("method", ["nlp", "auto"])
def test_default_pose_count(method: str) -> None:
    # 6 parameters, 3 measured coordinates: twice the 2 poses that could identify them.
    res = optdesign.design(PanTilt(), method=method, seed=0)
    assert res.plan.n_poses == 4
