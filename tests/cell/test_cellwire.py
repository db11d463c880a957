"""Every method honours the measuring cell: repair, NLP rows, feasible bound, user poses, plot."""

from __future__ import annotations

import numpy as np
import pytest

import optdesign
from optdesign import criteria as C
from optdesign.errors import InvalidInputError
from optdesign.plan import Plan
from optdesign.result import CONVERGED, INFEASIBLE, OPTIMAL, Result
from optdesign._design import finish
from optdesign.solvers import feasibility as F
from optdesign.solvers.base import Problem


def _problem(model):  # noqa: ANN001, ANN202
    return Problem(model=model, criterion=C.D, seed=0)


@pytest.fixture(scope="module")
def ur5cell():
    return optdesign.load_example("ur5-cell")


def _plan_with_bad_poses(model, k_good=10, k_bad=3, seed=0):
    rng = np.random.default_rng(seed)
    good = model.cell.sample_feasible(model, k_good, rng)
    lo, hi = model.cell.joint_bounds(model)
    bad = []
    while len(bad) < k_bad:     # uniform poses: most violate the cell
        q = rng.uniform(lo, hi, size=(50, lo.size))
        bad += list(q[~model.cell.feasible(model, q)])
    return np.vstack([good, np.array(bad[:k_bad])]), k_good


def test_enforce_cell_repairs_only_the_violating_poses_and_checks_exactly(ur5cell) -> None:
    q, k_good = _plan_with_bad_poses(ur5cell)
    assert not ur5cell.cell.violations(ur5cell, q).all_feasible
    res = Result(Plan(q, ur5cell.joint_names, ur5cell.name, "test"), OPTIMAL, "x", "test")
    out = F.enforce_cell(_problem(ur5cell), res)
    assert ur5cell.cell.violations(ur5cell, out.plan.q).all_feasible       # exact check
    np.testing.assert_array_equal(out.plan.q[:k_good], q[:k_good])         # kept as they were
    assert out.status != OPTIMAL or out.bounds is not None
    assert out.info["cell"]["repaired_poses"] == [k_good + 1, k_good + 2, k_good + 3]
    assert "violate the measuring cell" in out.message


def test_repair_fills_one_slot_with_the_best_candidate_by_brute_force(ur5cell) -> None:
    q, k_good = _plan_with_bad_poses(ur5cell, k_good=12, k_bad=1, seed=3)
    q2 = F.repair(ur5cell, q, np.array([k_good]), C.D, rng=5, n_candidates=300)
    cand = ur5cell.cell.sample_feasible(ur5cell, 300, np.random.default_rng(5))
    J = ur5cell.weighted_jacobian
    best = max(range(300), key=lambda c: np.linalg.slogdet(
        C.information_matrix(J(np.vstack([q[:k_good], cand[c:c + 1]]))))[1])
    np.testing.assert_allclose(q2[k_good], cand[best])


def test_an_unrepairable_plan_is_never_returned_optimal(ur5cell, monkeypatch) -> None:
    q, _ = _plan_with_bad_poses(ur5cell)

    def fail(*a, **k):
        raise InvalidInputError("no feasible pose")

    monkeypatch.setattr(F, "repair", fail)
    res = Result(Plan(q, ur5cell.joint_names, ur5cell.name, "t"), OPTIMAL, "x", "t")
    out = F.enforce_cell(_problem(ur5cell), res)
    assert out.status == INFEASIBLE and "no feasible pose" in out.message
    assert out.plan is None                 # a violating plan is never returned as a plan


def test_nlp_rows_are_the_per_pose_rows_and_imply_the_exact_check(ur5cell) -> None:
    ca = pytest.importorskip("casadi")
    cons = F.cell_constraints(ur5cell)
    assert cons is F.cell_constraints(ur5cell)          # cached: one solver per cell
    fn, lbg, ubg = ur5cell.cell.constraint_function(ur5cell)
    rng = np.random.default_rng(1)
    lo, hi = ur5cell.cell.joint_bounds(ur5cell)
    Q = rng.uniform(lo, hi, size=(400, 6))
    X = ca.SX.sym("x", 400 * 6)
    g, lb, ub = cons(ca.reshape(X, 6, 400).T)
    G = np.asarray(ca.Function("g", [X], [g])(Q.reshape(-1))).reshape(-1)
    per = np.concatenate([np.asarray(fn(Q[k])).reshape(-1) for k in range(400)])
    np.testing.assert_allclose(G, per)
    assert lb.shape == ub.shape == G.shape == (400 * lbg.size,)
    inside = ((G >= lb) & (G <= ub)).reshape(400, -1).all(axis=1)
    assert inside.any()
    assert np.all(ur5cell.cell.feasible(ur5cell, Q[inside]))   # conservative: rows => exact


def test_nlp_plans_satisfy_the_cell(ur5cell) -> None:
    pytest.importorskip("casadi")
    res = optdesign.design(ur5cell, 12, method="nlp", seed=0, n_starts=1)
    assert res.plan is not None
    assert ur5cell.cell.violations(ur5cell, res.plan.q).all_feasible


def test_relax_bound_is_over_the_feasible_poses_and_says_so(ur5cell) -> None:
    free = optdesign.design(ur5cell.with_setup(cell=None), 12, method="relax", seed=0)
    res = optdesign.design(ur5cell, 12, method="relax", seed=0)
    assert ur5cell.cell.violations(ur5cell, res.plan.q).all_feasible
    assert "feasible poses of the cell" in res.bounds.source
    # The feasible-set bound is below the whole box's, and above the feasible plan's value.
    assert res.bounds.log_det_max < free.bounds.log_det_max
    assert res.evaluation.log_det <= res.bounds.log_det_max + 1e-9


def test_certify_feasible_restricts_the_figure() -> None:
    from optdesign.candidates.box import certify_box
    from optdesign.candidates.feasible_box import certify_feasible
    from optdesign.candidates.scaling import normalise

    m = optdesign.PlanarModel([1.0, 0.6], [-2.0, -1.5], [2.0, 1.5], 1e-4)
    rng = np.random.default_rng(0)
    q = m.random_poses(40, rng)
    Bn, scale = normalise(m.weighted_jacobian(q))
    jacn = lambda x: scale.blocks(m.weighted_jacobian(x))  # noqa: E731
    w = np.full(40, 1 / 40)
    args = (jacn, m.lower, m.upper, q, Bn, w, C.D, m.param_scales, 4)
    full = certify_box(*args)
    same = certify_feasible(*args, None, lambda x: np.ones(len(x), bool))
    assert same[1] == pytest.approx(full[1])
    none = certify_feasible(*args, None, lambda x: np.zeros(len(x), bool))
    L = np.linalg.cholesky(C.information_matrix(Bn * np.sqrt(w)[:, None, None]))
    s = C.D.sensitivity(Bn, np.linalg.inv(L), m.param_scales)
    assert none[1] == pytest.approx(float(s.max()))


def test_user_candidates_choose_among_them_and_bad_ones_are_named(ur5cell, tmp_path) -> None:
    cand = ur5cell.cell.sample_feasible(ur5cell, 300, np.random.default_rng(2))
    res = optdesign.design(ur5cell, 12, candidates=cand, seed=0)
    rows = {tuple(r) for r in np.round(cand, 12)}
    assert all(tuple(r) in rows for r in np.round(res.plan.q, 12))
    q, _ = _plan_with_bad_poses(ur5cell)
    with pytest.raises(InvalidInputError, match=r"pose 11"):
        optdesign.design(ur5cell, 12, method="exchange", candidates=q)


def test_cli_candidates_file(ur5cell, tmp_path, capsys) -> None:
    from optdesign.cli import main
    from optdesign.io import save_plan

    q, _ = _plan_with_bad_poses(ur5cell)
    bad = tmp_path / "bad.csv"
    save_plan(Plan(q, ur5cell.joint_names, ur5cell.name, "t"), bad)
    out = tmp_path / "plan.csv"
    rc = main(["solve", "ur5-cell", "--poses", "12", "--candidates", str(bad), "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "pose 11" in err[0] and not out.exists()
    wrong = tmp_path / "wrong.csv"
    wrong.write_text("a,b\n0,0\n")
    rc = main(["solve", "ur5-cell", "--poses", "12", "--candidates", str(wrong), "--out", str(out)])
    assert rc == 2 and len(capsys.readouterr().err.strip().splitlines()) == 1 and not out.exists()


def test_pattern_reports_a_cell_violation_and_auto_moves_on() -> None:
    class Half:
        def feasible(self, model, q):  # noqa: ANN001
            return np.asarray(q)[:, 0] > -1.0

    m = optdesign.load_example("paper-6dof")
    pat = optdesign.design(m, method="pattern")
    assert pat.status == OPTIMAL and np.any(pat.plan.q[:, 0] <= -1.0)
    mc = m.with_setup(cell=Half())
    res = optdesign.design(mc, method="pattern")
    assert res.status == INFEASIBLE and "measuring cell" in res.message
    auto = optdesign.design(mc, pat.plan.n_poses, method="auto", seed=0)
    assert "violates the measuring cell" in auto.info["sub_methods"]["pattern"]["cell"]
    assert np.all(auto.plan.q[:, 0] > -1.0) and auto.status in (CONVERGED, OPTIMAL, "user_limit")


def test_the_cell_gives_the_plot_protocol(ur5cell) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from optdesign._plot_scene import draw_cell

    cell = ur5cell.cell
    pairs = [(np.asarray(p), np.asarray(n)) for p, n in cell.planes]
    assert [n.tolist() for _, n in pairs] == [[0, 0, 1], [1, 0, 0]]
    lo, hi = cell.marker_box
    np.testing.assert_allclose(lo, [-0.2, -0.8, 0.05])
    np.testing.assert_allclose(cell.tracker_position, [2.5, 0.0, 0.4])
    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    drawn = draw_cell(ax, cell, np.array([[0, 0, 0], [0.5, 0.5, 0.5]], float))
    plt.close(fig)
    assert len(drawn) == 4                               # two planes, the box, the tracker
    np.testing.assert_allclose(drawn[-1][0], [2.5, 0.0, 0.4])
    np.testing.assert_allclose(drawn[2].min(axis=0), lo)


def test_cli_evaluate_reports_each_violation(ur5cell, tmp_path, capsys) -> None:
    import json

    from optdesign.cli import main
    from optdesign.io import save_plan

    q, k_good = _plan_with_bad_poses(ur5cell)
    path = tmp_path / "p.csv"
    save_plan(Plan(q, ur5cell.joint_names, ur5cell.name, "t"), path)
    assert main(["evaluate", "--example", "ur5-cell", "--plan", str(path), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    v = ur5cell.cell.violations(ur5cell, q)             # the exact check, independently
    assert d["feasible"] is False
    assert d["feasible_poses"] == [bool(f) for f in v.feasible]
    got = {(e["pose"], e["constraint"]) for e in d["violations"]}
    want = {(i + 1, n) for i in range(q.shape[0]) for c, n in enumerate(v.names) if v.amounts[i, c] > 0}
    assert got == want and all(e["amount"] > 0 for e in d["violations"])
    assert main(["evaluate", "--example", "ur5-cell", "--plan", str(path)]) == 0
    text = capsys.readouterr().out
    assert f"cell: {q.shape[0] - k_good} of {q.shape[0]} poses violate" in text


def test_python_evaluate_carries_the_cell_check(ur5cell) -> None:
    q, k_good = _plan_with_bad_poses(ur5cell)
    ev = optdesign.evaluate(ur5cell, q, bounds=None)
    v = ur5cell.cell.violations(ur5cell, q)             # the exact check, independently
    assert ev.feasible is False and ev.cell is not None
    np.testing.assert_array_equal(ev.cell.violations.feasible, v.feasible)
    assert int(np.count_nonzero(~v.feasible)) == q.shape[0] - k_good > 0
    d = ev.to_dict()
    assert d["feasible"] is False and d["feasible_poses"] == [bool(f) for f in v.feasible]
    # a feasible plan says so; a robot without a cell has no check at all
    good = optdesign.evaluate(ur5cell, q[v.feasible], bounds=None)
    assert good.feasible is True and good.to_dict()["violations"] == []
    plain = optdesign.evaluate("ur5", q, bounds=None)
    assert plain.feasible is None and plain.cell is None and "feasible" not in plain.to_dict()
    # a designed plan's evaluation carries it too (and every designed plan is feasible)
    res = optdesign.design(ur5cell, 12, method="exchange", seed=0, starts=1, polish=False)
    assert res.evaluation.cell is not None
    assert res.evaluation.feasible == ur5cell.cell.violations(ur5cell, res.plan.q).all_feasible


def test_reaching_the_sampled_feasible_bound_is_not_called_optimal(ur5cell) -> None:
    q = ur5cell.cell.sample_feasible(ur5cell, 12, np.random.default_rng(4))
    ev = optdesign.evaluate(ur5cell, q, bounds=None)    # the figures; the bound is made below
    src = F.FEASIBLE_SOURCE
    b = C.Bounds(ev.log_det, ev.a_value, src, kind=C.ESTIMATE)  # the plan sits exactly on it
    res = Result(Plan(q, ur5cell.joint_names, ur5cell.name, "t"), OPTIMAL, "x", "t", "D", ev, b)
    out = finish(_problem(ur5cell), res)
    assert out.status == CONVERGED and "not a proof" in out.message
    assert out.evaluation.d_efficiency == pytest.approx(1.0, abs=1e-9)
    # the proven box bound (the cell ignored) is reported too, and the plan is below it
    assert out.evaluation.box_bounds.kinds == {"D": C.PROVEN, "A": C.PROVEN}
    assert out.evaluation.box_d_efficiency <= 1 + 1e-9 and "joint box" in out.message
    np.testing.assert_array_equal(out.plan.q, q)


def test_a_plan_that_beats_the_sampled_feasible_bound_extends_it(ur5cell) -> None:
    # The NLP moves along the cell's boundaries and can beat the relaxation over the sampled
    # feasible poses; that "bound" is then redone with the plan's poses among the candidates.
    q = ur5cell.cell.sample_feasible(ur5cell, 14, np.random.default_rng(7))
    ev = optdesign.evaluate(ur5cell, q, bounds=None)
    b = C.Bounds(ev.log_det - 1.0, 1.2 * ev.a_value, F.FEASIBLE_SOURCE, kind=C.ESTIMATE)
    res = Result(Plan(q, ur5cell.joint_names, ur5cell.name, "t"), CONVERGED, "x", "t", "D",
                 optdesign.evaluate(ur5cell, q, b), b)
    assert res.evaluation.d_efficiency > 1 and res.evaluation.a_efficiency > 1  # the plan beats both
    out = finish(_problem(ur5cell), res)
    # Independent truth: the approximate design over the plan's own poses (uniform weights)
    # is one the new relaxation could choose, so its bound is at least the plan's value.
    assert out.bounds.log_det_max >= ev.log_det - 1e-9
    assert out.bounds.a_min <= ev.a_value * (1 + 1e-9)
    assert out.evaluation.d_efficiency <= 1 + 1e-9 and out.evaluation.a_efficiency <= 1 + 1e-9
    assert out.bounds.log_det_max >= b.log_det_max and out.bounds.a_min <= b.a_min
    assert out.bounds.source == F.EXTENDED_SOURCE and "with the plan's poses" in out.message
    assert out.status == CONVERGED and out.bounds.kinds == {"D": C.ESTIMATE, "A": C.ESTIMATE}
    np.testing.assert_array_equal(out.plan.q, q)
    # evaluate of the same plan states the same figures against the same bound
    again = optdesign.evaluate(ur5cell, out.plan)
    assert (again.d_efficiency, again.a_efficiency) == (out.evaluation.d_efficiency,
                                                        out.evaluation.a_efficiency)
    # a plan below the bound leaves it as it is
    b2 = C.Bounds(ev.log_det + 1.0, 0.8 * ev.a_value, F.FEASIBLE_SOURCE, kind=C.ESTIMATE)
    res2 = Result(res.plan, CONVERGED, "x", "t", "D", optdesign.evaluate(ur5cell, q, b2), b2)
    got = finish(_problem(ur5cell), res2).bounds
    assert (got.log_det_max, got.a_min) == (b2.log_det_max, b2.a_min)
