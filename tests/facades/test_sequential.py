"""Designs that build on what is known (issue 12): augmentation, prior tolerances, the I-criterion.

Truths: brute force over every subset of a small candidate set with the measured part fixed;
the closed forms of a Gaussian prior; the task criterion's definition trace(W M^-1).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import optdesign
from optdesign import criteria as C
from optdesign.errors import InvalidInputError, NotIdentifiableError, PlanError
from optdesign.plan import Plan
from optdesign.task import task_criterion


@pytest.fixture(scope="module")
def two_dof():
    return optdesign.load_example("paper-2dof")


def _brute(model, cand, M0, k, crit):
    B = model.weighted_jacobian(cand)
    best = None
    for S in itertools.combinations(range(cand.shape[0]), k):
        v = crit.value(M0 + C.information_matrix(B[list(S)]), model.param_scales)
        if best is None or crit.is_better(v, best):
            best = v
    return best


@pytest.mark.parametrize("method", ["exchange", "relax"])
@pytest.mark.parametrize("criterion", ["D", "A", "I"])
def test_augmentation_equals_brute_force(two_dof, method, criterion):
    rng = np.random.default_rng(3)
    cand, meas = two_dof.random_poses(9, rng), two_dof.random_poses(2, rng)
    task = two_dof.random_poses(5, rng)
    M0 = C.information_matrix(two_dof.weighted_jacobian(meas))
    crit = task_criterion(two_dof, task) if criterion == "I" else C.get(criterion)
    for k in (1, 2, 3):        # 1 new pose: below the 2 a design from scratch needs
        res = optdesign.design(two_dof, k, method=method, criterion=criterion, measured=meas,
                               candidates=cand, seed=0, task=task if criterion == "I" else None)
        M = M0 + C.information_matrix(two_dof.weighted_jacobian(res.plan.q))
        got = crit.value(M, two_dof.param_scales)
        assert got == pytest.approx(_brute(two_dof, cand, M0, k, crit), rel=1e-9)
        assert res.plan.n_poses == k
        assert res.criterion == criterion
        # proven for M0 + M: the augmentation relaxation or Hadamard's form with diag(M0)
        assert res.bounds.kind_of(criterion) == C.PROVEN
        assert "prior information" in res.bounds.sources[criterion]
        # The reported figures are those of the measured and the new poses together.
        assert res.evaluation.log_det == pytest.approx(C.log_det(M), rel=1e-12)
        eff = res.evaluation.d_efficiency if criterion == "D" else None
        if eff is not None:
            assert 0 < eff <= 1 + 1e-9


def test_measured_plan_file_and_prior_std_side_by_side(two_dof, tmp_path):
    rng = np.random.default_rng(5)
    meas = Plan(two_dof.random_poses(3, rng), two_dof.joint_names, two_dof.name)
    path = tmp_path / "done.csv"
    optdesign.io.save_plan(meas, path)
    res = optdesign.design(two_dof, 2, method="exchange", measured=str(path), seed=0)
    M0 = C.information_matrix(two_dof.weighted_jacobian(meas.q))
    ev = res.evaluation
    np.testing.assert_allclose(ev.prior_std, np.sqrt(np.diag(np.linalg.inv(M0))), rtol=1e-9)
    M = M0 + C.information_matrix(two_dof.weighted_jacobian(res.plan.q))
    np.testing.assert_allclose(ev.std, np.sqrt(np.diag(np.linalg.inv(M))), rtol=1e-9)
    assert np.all(ev.std < ev.prior_std)
    assert "3 measured poses" in ev.prior_source


def test_prior_std_is_bayesian_information(two_dof):
    std = {"length": 1e-3, "angle": 1e-3}
    res = optdesign.design(two_dof, 2, method="exchange", prior_std=std, seed=0)
    M = np.diag(np.full(4, 1e6)) + C.information_matrix(two_dof.weighted_jacobian(res.plan.q))
    np.testing.assert_allclose(res.evaluation.std, np.sqrt(np.diag(np.linalg.inv(M))), rtol=1e-9)
    np.testing.assert_allclose(res.evaluation.prior_std, 1e-3, rtol=1e-12)


def test_nlp_and_auto_optimise_the_total_information(two_dof):
    rng = np.random.default_rng(7)
    meas = two_dof.random_poses(1, rng)
    M0 = C.information_matrix(two_dof.weighted_jacobian(meas))
    ex = optdesign.design(two_dof, 1, method="exchange", measured=meas, seed=0)
    for method in ("nlp", "auto"):
        res = optdesign.design(two_dof, 1, method=method, measured=meas, seed=0)
        ld = C.log_det(M0 + C.information_matrix(two_dof.weighted_jacobian(res.plan.q)))
        # Continuous poses do at least as well as the candidate grid (up to IPOPT's tolerance).
        assert ld >= ex.evaluation.log_det - 1e-6
        assert res.status != "optimal" or res.bounds is not None
        assert res.evaluation.log_det == pytest.approx(ld, rel=1e-12)


def test_i_criterion_reported(two_dof):
    task = two_dof.random_poses(4, np.random.default_rng(2))
    res = optdesign.design(two_dof, 3, method="exchange", criterion="I", task=task, seed=0)
    crit = task_criterion(two_dof, task)
    M = C.information_matrix(two_dof.weighted_jacobian(res.plan.q))
    assert res.evaluation.task_rms_m == pytest.approx(np.sqrt(crit.value(M, two_dof.param_scales)))


def test_bad_input(two_dof):
    ok = two_dof.random_poses(2, np.random.default_rng(0))
    with pytest.raises(PlanError):
        optdesign.design(two_dof, 2, method="exchange", measured=np.zeros((2, 3)))
    with pytest.raises(PlanError):
        optdesign.design(two_dof, 2, method="exchange", measured=ok + 10.0)
    with pytest.raises(PlanError):
        optdesign.design(two_dof, 2, method="exchange", measured=Plan(ok, ("a", "b"), "x"))
    for bad in ({"length": -1.0, "angle": 1.0}, {"length": np.nan, "angle": 1.0},
                {"length": 1.0, "angle": 1.0, "nope": 1.0}):
        with pytest.raises(InvalidInputError):
            optdesign.design(two_dof, 2, method="exchange", prior_std=bad)
    with pytest.raises(InvalidInputError):
        optdesign.design(two_dof, 2, method="exchange", criterion="I", task=np.zeros((0, 2)))
    with pytest.raises(NotIdentifiableError):
        optdesign.design(two_dof, 1, method="exchange")   # no prior: 1 pose cannot identify 4


def test_fewest_poses_paper_6dof_closed_form():
    """On the paper robot auto is exact: every length's std is sigma / sqrt(m)."""
    model = optdesign.load_example("paper-6dof")
    sigma = float(model.noise_std[0])
    target = sigma / np.sqrt(15) * (1 + 1e-6)
    res = optdesign.fewest_poses(model, target_std_m=target, method="auto", max_poses=40)
    assert res.met and res.poses == 15
    tried = {s.poses: s for s in res.sweep}
    assert tried[15].met and not tried[14].met
    for m, s in tried.items():
        assert s.figures["worst_length_std_m"] == pytest.approx(sigma / np.sqrt(m), rel=1e-6)
    assert res.result.plan.n_poses == 15


def test_fewest_poses_none_reaches_and_bad_target(two_dof):
    res = optdesign.fewest_poses(two_dof, target_std_m=1e-9, method="exchange", max_poses=6)
    assert res.poses is None and not res.met
    assert "No plan of up to 6 poses" in res.message
    assert max(s.poses for s in res.sweep) == 6
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InvalidInputError):
            optdesign.fewest_poses(two_dof, target_std_m=bad)
    with pytest.raises(InvalidInputError):
        optdesign.fewest_poses(two_dof)


def test_fewest_poses_with_measured_and_rms(two_dof):
    """With measured poses the count starts below the identifiability minimum; rms from I."""
    rng = np.random.default_rng(11)
    meas = two_dof.random_poses(4, rng)
    task = two_dof.random_poses(6, rng)
    M0 = C.information_matrix(two_dof.weighted_jacobian(meas))
    crit = task_criterion(two_dof, task)
    rms0 = float(np.sqrt(crit.value(M0, two_dof.param_scales)))
    res = optdesign.fewest_poses(two_dof, target_rms_m=0.5 * rms0, method="exchange",
                                 measured=meas, task=task, max_poses=30)
    assert res.met
    def rms(q):
        M = M0 + C.information_matrix(two_dof.weighted_jacobian(q))
        return float(np.sqrt(crit.value(M, two_dof.param_scales)))
    assert rms(res.result.plan.q) <= 0.5 * rms0
    tried = {s.poses: s for s in res.sweep}
    if res.poses > 1:
        assert not tried[res.poses - 1].met


def test_plot_std_prior_beside_posterior(two_dof, tmp_path):
    pytest.importorskip("matplotlib")
    from optdesign._augment import build_prior
    from optdesign.plot import plot_std

    rng = np.random.default_rng(4)
    meas, new = two_dof.random_poses(3, rng), two_dof.random_poses(2, rng)
    prior = build_prior(two_dof, meas, None)
    pic = plot_std(two_dof, Plan(new, two_dof.joint_names, two_dof.name), tmp_path / "s.png",
                   prior=prior)
    M0 = C.information_matrix(two_dof.weighted_jacobian(meas))
    M = M0 + C.information_matrix(two_dof.weighted_jacobian(new))
    before = np.sqrt(np.diag(np.linalg.inv(M0)))
    after = np.sqrt(np.diag(np.linalg.inv(M)))
    assert pic.data["prior"]["std_mm"]["dl_1"] == pytest.approx(1e3 * before[0])
    assert pic.data["plans"][0]["std_mm"]["dl_1"] == pytest.approx(1e3 * after[0])
    assert (tmp_path / "s.png").stat().st_size > 0


def test_prior_table_of_a_robot_file(tmp_path):
    """The robot file's [prior] table is the design's default prior: the same as prior_std."""
    src = optdesign.io.examples.example_path("paper-2dof").read_text()
    f = tmp_path / "r.toml"
    f.write_text(src + "\n[prior]\nlength_std_mm = 0.5\nangle_std_deg = 0.1\n")
    model = optdesign.load_robot(f)
    assert model.prior is not None
    np.testing.assert_allclose(model.prior.std, [5e-4, 5e-4, np.radians(0.1), np.radians(0.1)])
    a = optdesign.design(model, 1, method="exchange", seed=0)   # 1 pose: the prior completes it
    b = optdesign.design(optdesign.load_example("paper-2dof"), 1, method="exchange", seed=0,
                         prior_std={"length": 5e-4, "angle": np.radians(0.1)})
    np.testing.assert_allclose(a.evaluation.std, b.evaluation.std, rtol=1e-9)
    bad = tmp_path / "bad.toml"
    bad.write_text(src + "\n[prior]\nlength_std_mm = -1\nangle_std_deg = 0.1\n")
    with pytest.raises(optdesign.RobotFileError):
        optdesign.load_robot(bad)
    bad.write_text(src + "\n[prior]\nlength_std_mm = 1\nangle_std_deg = 0.1\n[prior.std_m]\nnope = 1\n")
    with pytest.raises(optdesign.RobotFileError):
        optdesign.load_robot(bad)


def test_pattern_refuses_a_prior(two_dof):
    with pytest.raises(InvalidInputError, match="cannot build on measured poses"):
        optdesign.design(two_dof, 2, method="pattern",
                         measured=two_dof.random_poses(2, np.random.default_rng(0)))


def test_measured_poses_violating_the_cell_are_refused():
    model = optdesign.load_example("ur5-cell")
    q = model.random_poses(200, np.random.default_rng(0))
    bad = q[~model.cell.feasible(model, q)][:2]
    assert bad.shape[0] == 2
    with pytest.raises(InvalidInputError):
        optdesign.design(model, 4, method="exchange", measured=bad)


def test_measured_plan_of_another_robot_with_as_many_joints_is_named_so(tmp_path):
    """A UR5 plan given to the IRB 120 (6 joints each): the names are refused, not the limits."""
    ur5, irb = optdesign.load_example("ur5"), optdesign.load_example("irb120")
    path = tmp_path / "ur5.csv"
    optdesign.io.save_plan(Plan(ur5.random_poses(3, np.random.default_rng(0)), ur5.joint_names,
                                ur5.name), path)
    with pytest.raises(PlanError, match=r"joint names .* \(a plan of robot 'ur5'\) do not match") as e:
        optdesign.design(irb, 8, method="exchange", measured=str(path))
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("criterion", ["D", "A"])
def test_d_and_a_plans_report_the_rms_task_error(two_dof, criterion):
    """Their RMS task error is the mean of rho^2 (the per-pose position error) over the task
    poses, given or the workspace sample of criterion I, so that plans of each criterion compare."""
    from optdesign.evaluation import position_error_rms
    from optdesign.task import DEFAULT_TASK_POSES

    rng = np.random.default_rng(8)
    meas, task = two_dof.random_poses(2, rng), two_dof.random_poses(7, rng)
    for kw, tq in (({"task": task}, task),
                   ({}, two_dof.random_poses(DEFAULT_TASK_POSES, np.random.default_rng(0)))):
        for extra in ({}, {"measured": meas}):
            res = optdesign.design(two_dof, 2, method="exchange", criterion=criterion, seed=0,
                                   **kw, **extra)
            M = C.information_matrix(two_dof.weighted_jacobian(res.plan.q))
            if extra:
                M = M + C.information_matrix(two_dof.weighted_jacobian(meas))
            rho = position_error_rms(two_dof, np.linalg.inv(M), tq)
            assert res.evaluation.task_rms_m == pytest.approx(np.sqrt(np.mean(rho ** 2)), rel=1e-9)
    with pytest.raises(InvalidInputError):
        optdesign.design(two_dof, 2, method="exchange", task=np.zeros((0, 2)))


def test_nlp_seeded_by_a_candidate_method_states_the_augmentation_bound(two_dof):
    """The seed method ran with the same prior, so its bound certifies the nlp plan; the bound
    holds against 3000 sampled one-pose augmentations."""
    meas = two_dof.random_poses(1, np.random.default_rng(7))
    M0 = C.information_matrix(two_dof.weighted_jacobian(meas))
    res = optdesign.design(two_dof, 1, method="nlp", measured=meas, seed=0,
                           seed_methods=("relax",))
    assert res.bounds is not None and res.bounds.kinds == {"D": C.PROVEN, "A": C.PROVEN}
    assert all("prior information" in s for s in res.bounds.sources.values())
    q = two_dof.random_poses(3000, np.random.default_rng(1))
    B = two_dof.weighted_jacobian(q)
    sampled = max(C.log_det(M0 + B[i].T @ B[i]) for i in range(len(q)))
    assert sampled <= res.bounds.log_det_max + 1e-9
    assert res.evaluation.log_det >= sampled - 1e-6
    assert 0 < res.evaluation.d_efficiency <= 1 + 1e-9


def test_i_efficiency_is_against_the_i_bound(two_dof):
    """An I plan's report states I_min / I; the bound is below the brute-force best augmentation."""
    rng = np.random.default_rng(3)
    cand, meas, task = (two_dof.random_poses(n, rng) for n in (9, 2, 5))
    M0 = C.information_matrix(two_dof.weighted_jacobian(meas))
    crit = task_criterion(two_dof, task)
    res = optdesign.design(two_dof, 2, method="exchange", criterion="I", measured=meas,
                           candidates=cand, task=task, seed=0)
    best = _brute(two_dof, cand, M0, 2, crit)
    bound = res.bounds.linear_min["I"]
    assert bound <= best * (1 + 1e-9)
    assert res.evaluation.i_efficiency == pytest.approx(bound / best, rel=1e-9)
    assert res.evaluation.to_dict()["i_efficiency"] == res.evaluation.i_efficiency
    assert "I-efficiency (vs augmentation" in optdesign.evaluation.format_evaluation(res.evaluation)
    d_plan = optdesign.design(two_dof, 2, method="exchange", seed=0)
    assert d_plan.evaluation.i_efficiency is None    # no I bound for a D design


def test_fewest_poses_sweep_shows_the_rms_task_error_of_a_std_target(two_dof):
    from optdesign.evaluation import position_error_rms

    task = two_dof.random_poses(6, np.random.default_rng(12))
    sigma = float(two_dof.noise_std[0])
    res = optdesign.fewest_poses(two_dof, target_std_m=sigma / np.sqrt(5), method="exchange",
                                 task=task, max_poses=20)
    assert res.met
    for s in res.sweep:
        assert s.figures["rms_m"] is not None
    M = C.information_matrix(two_dof.weighted_jacobian(res.result.plan.q))
    rho = position_error_rms(two_dof, np.linalg.inv(M), task)
    last = {s.poses: s for s in res.sweep}[res.poses]
    assert last.figures["rms_m"] == pytest.approx(float(np.sqrt(np.mean(rho ** 2))), rel=1e-9)


def test_the_screened_stages_after_the_methods_search_the_total_information(monkeypatch):
    """With measured poses the screened stages that follow the candidate methods (auto's
    refine) optimise M0 + M(new): their engine carries the prior."""
    from optdesign.solvers.auto import screened as auto_search

    seen = []
    real = auto_search.get_engine

    def spy(model, m, crit, prior=None, **kw):  # noqa: ANN001, ANN003
        seen.append(prior)
        return real(model, m, crit, prior, **kw)

    monkeypatch.setattr(auto_search, "get_engine", spy)
    from optdesign.bench.speed import load_model

    model = load_model("paper-x0.3")              # narrow joints: the candidate methods run
    meas = model.random_poses(4, np.random.default_rng(7))
    M0 = C.information_matrix(model.weighted_jacobian(meas))
    res = optdesign.design(model, 8, method="auto", measured=meas, seed=0, effort=0)
    assert "screen" in res.info["sub_methods"] and seen
    assert all(p is not None and np.allclose(p, M0) for p in seen)
