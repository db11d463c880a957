"""The independent reference solvers of benchmarks/references/ and the figures they stored.

The solvers are checked against closed forms (Hadamard's bound, attained by the paper's
pattern), and the stored references against each other and against ``evaluate``: the
best-known plans must be feasible, carry the value they claim, and stay below the
approximate-design bound over the same box (every exact plan is a feasible design of it).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

import optdesign

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks" / "references"))
REFS = ROOT / "benchmarks" / "results" / "references.json"

pytest.importorskip("cvxpy")
import refcore as R  # noqa: E402


def hadamard_per_unit_weight(model) -> float:
    """log det of the approximate D-optimum when Hadamard's bound is attained: sum log diag(M_1)."""
    return float(np.sum(np.log(model.information_diagonal_per_pose())))


def test_approximate_design_reaches_hadamard_on_the_paper_arm() -> None:
    model = optdesign.load_example("paper-2dof")
    res = R.approximate_design(model, "D", n0=500, rounds=4, active=200, n_local=20, log=lambda *_: None)
    assert res.kw_gap_box < 1e-6
    assert res.value == pytest.approx(hadamard_per_unit_weight(model), abs=1e-6)


def test_multistart_reaches_hadamard_on_the_paper_arm() -> None:
    model = optdesign.load_example("paper-6dof")
    k = 12
    out = R.multistart(model, "D", k, budget_s=1e9, max_starts=6, seed=0, log=lambda *_: None)
    bound = model.n_params * np.log(k) + hadamard_per_unit_weight(model)
    assert out["value"] == pytest.approx(bound, abs=1e-7)


def test_gradients_match_finite_differences() -> None:
    model = optdesign.load_example("ur5")
    x = model.random_poses(7, np.random.default_rng(2)).ravel()
    e = np.random.default_rng(3).normal(size=x.size)
    for crit in "DA":
        fg = R.exact_objective(model, crit, 7, 1e-3)
        t = 1e-5
        fd = (fg(x + t * e)[0] - fg(x - t * e)[0]) / (2 * t)
        assert fg(x)[1] @ e == pytest.approx(fd, rel=1e-6)


def _load(name: str):
    from optdesign.bench.speed import load_model

    return load_model(name)


@pytest.fixture(scope="module")
def refs() -> dict:
    if not REFS.is_file():
        pytest.skip("benchmarks/results/references.json not generated")
    return json.loads(REFS.read_text())


def test_stored_best_plans_are_feasible_and_below_the_box_bound(refs: dict) -> None:
    assert refs["best"], "no best-known plans stored"
    for key, e in refs["best"].items():
        robot, crit, k = key.split("/")
        model = _load(robot)
        q = model.check_plan(np.asarray(e["q"]), "references", tol=1e-9)
        assert q.shape[0] == int(k)
        ev = optdesign.evaluate(model, q, bounds=None)  # the figures only, no certificate
        value = ev.log_det if crit == "D" else ev.a_value
        assert value == pytest.approx(e["value"], rel=1e-9), key
        approx = refs["approx"].get(f"{robot}/{crit}")
        if approx is None:
            continue
        fig = R.ApproxDesign(crit, approx["value_per_unit_weight"], approx["kw_gap_candidates"],
                             approx["kw_gap_box"], 0, 0, 0, 0, np.empty(0), np.empty(0)).figures(
                                 model.n_params, int(k))
        if crit == "D":
            assert value <= fig["log_det_bound"] + 1e-9, key
        else:
            assert value >= fig["a_bound"] * (1 - 1e-9), key


def test_stored_approximate_designs_are_what_they_claim(refs: dict) -> None:
    assert refs["approx"], "no approximate designs stored"
    for key, e in refs["approx"].items():
        robot, crit = key.split("/")
        model = _load(robot)
        q = model.check_plan(np.asarray(e["support_q"]), "references", tol=1e-9)
        w = np.asarray(e["support_w"])
        B = R.crit_blocks(model, q, crit)
        M = R.info(B, w)
        # the stored value is that of the stored support and weights (to the clipping of weights
        # below 1e-6 of the largest, which the stored support leaves out)
        tol = {"abs": 1e-4, "rel": 0} if crit == "D" else {"rel": 1e-4}    # log det / A-value
        assert R.value(M, crit) == pytest.approx(e["value_per_unit_weight"], **tol), key
        # and its KW gap on its own support is no larger than the gap it reports
        s = R.sens(B, M, crit)
        assert s.max() / R.kw_ref(M, crit) - 1 <= max(e["kw_gap_box"], 0) + 1e-4, key


def test_speed_section_scores_rows_against_the_references() -> None:
    from optdesign.bench.speed import score_row

    p, k = 25, 12
    refs = {"best": {"r/D/12": {"value": 500.0}, "r/A/12": {"value": 2e-7}},
            "approx": {"r/D": {"by_poses": {"12": {"log_det_approx": 501.0}}},
                       "r/A": {"by_poses": {"12": {"a_approx": 1.9e-7}}}}}
    d = score_row({"robot": "r", "criterion": "D", "poses": k, "p": p, "log_det": 499.5, "a_value": 1.0,
                   "bound": 501.25}, refs)
    # D: the p-th root of the determinant ratio; bound vs approximate optimum likewise
    assert d["of_best_known"] == pytest.approx(np.exp(-0.5 / p), rel=1e-12)
    assert d["bound_looseness"] == pytest.approx(np.exp(0.25 / p) - 1, rel=1e-12)
    a = score_row({"robot": "r", "criterion": "A", "poses": k, "p": p, "log_det": 0.0, "a_value": 2.5e-7,
                   "bound": 1.8e-7}, refs)
    # A: value ratios (smaller is better); a bound below the approximate optimum is looser
    assert a["of_best_known"] == pytest.approx(0.8, rel=1e-12)
    assert a["bound_looseness"] == pytest.approx(1.9 / 1.8 - 1, rel=1e-12)


#: The KW efficiency gap the package's relaxation certificate is stated to reach (README: "relax,
#: evaluate certify to a stated KW gap (1e-4)").
STATED_GAP = 1e-4


@pytest.mark.parametrize("robot", ["ur5", "puma560"])
def test_package_certificates_agree_with_the_independent_references(robot: str, refs: dict) -> None:
    """The package's certified D bound (``evaluate``'s relaxation over the joint box) against the
    independent approximate-design solver's stored optimum over the same box: never below it
    (a valid bound on the relaxation is above every approximate design, the reference's
    included), and above it by no more than the stated gap plus the reference's own KW gap; the
    best plan the independent multistart found is below it. A bound computed wrongly either way
    fails here, whatever the package's own tests say."""
    approx = refs["approx"][f"{robot}/D"]
    model = _load(robot)
    p = model.n_params
    for k in (12, 30):
        best = refs["best"].get(f"{robot}/D/{k}")
        ref = approx["by_poses"][str(k)]
        q = np.asarray(best["q"]) if best else model.random_poses(k, np.random.default_rng(0))
        ev = optdesign.evaluate(model, q)
        bound = ev.bounds.log_det_max
        assert "relaxation" in ev.bounds.source
        assert bound >= ref["log_det_approx"] - 1e-9, (robot, k)
        slack = p * np.log1p(STATED_GAP) + (ref["log_det_bound"] - ref["log_det_approx"])
        assert bound - ref["log_det_approx"] <= slack, (robot, k, bound - ref["log_det_approx"], slack)
        if best:
            assert best["value"] <= bound + 1e-9 and ev.d_efficiency <= 1.0
