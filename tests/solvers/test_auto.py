"""The orchestration of ``auto``, with stand-ins for the candidate methods.

Stand-ins replace the registry calls of :mod:`optdesign.solvers.auto`, so these
tests pin auto's own logic (which sub-method runs, in which order, what is
skipped, who wins) whether or not the real exchange and relaxation are in the
build. The plans they hand out are plain random plans; truths are the criteria
recomputed from the plans.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import optdesign
from optdesign import criteria as C
from optdesign.criteria import Bounds
from optdesign.evaluation import evaluate
from optdesign.models import PlanarModel
from optdesign.plan import Plan
from optdesign.result import Result

pytest.importorskip("casadi")

from optdesign.solvers import auto as A  # noqa: E402


@pytest.fixture(scope="module")
def tight() -> PlanarModel:
    paper = optdesign.load_example("paper-6dof")
    lim = np.radians([[-140, 0], [-60, 60], [-45, 90], [-180, 180], [0, 120], [0, 150]])
    return PlanarModel(paper.link_lengths, lim[:, 0], lim[:, 1], paper.noise_std_m, name="tight")


class Calls:
    """Records (name, criterion, options) and answers with a random plan of the model."""

    def __init__(self, bound_source: str = "relaxation", reject_options: bool = False) -> None:
        self.log: list[tuple[str, str, dict]] = []
        self.plans: list[np.ndarray] = []
        self.bound_source = bound_source
        self.reject_options = reject_options

    def __call__(self, name: str, problem: Any,
                 options: dict | None = None) -> tuple[Result | None, float, str | None]:
        model, m, criterion = problem.model, problem.poses, problem.criterion.name
        options = dict(options or {})
        self.log.append((name, criterion, options))
        if self.reject_options and options:
            return None, 0.0, "InvalidInputError: Unknown option(s)"
        q = model.random_poses(m, np.random.default_rng(len(self.log)))
        self.plans.append(q)
        hb = optdesign.evaluation.default_bounds(model, m)
        b = Bounds(hb.log_det_max, hb.a_min, self.bound_source)
        plan = Plan(q, model.joint_names, model.name, name)
        return Result(plan, "converged", "stand-in", name, criterion, evaluate(model, plan, b), b), 0.0, None


def _value(model: PlanarModel, q: np.ndarray, criterion: str) -> float:
    M = C.information_matrix(model.weighted_jacobian(q))
    return C.log_det(M) if criterion == "D" else -C.a_value(M, model.param_scales)


@pytest.mark.parametrize("criterion", ["D", "A"])
def test_order_cross_criterion_and_candidate_sets(tight: PlanarModel, criterion: str,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    calls = Calls()
    monkeypatch.setattr(A.methods, "call_method", calls)
    res = optdesign.design(tight, poses=12, method="auto", criterion=criterion, seed=0,
                           time_budget=None)
    names = [(n, c) for n, c, _ in calls.log]
    # For A, the D design comes first. Under Rule 2 the exchange works on the limit vertices and
    # the relaxation then runs on the full candidate set, which the vertices can miss.
    assert names == ([("exchange", "D")] if criterion == "A" else []) + [("exchange", criterion),
                                                                          ("relax", criterion)]
    assert all(o.get("candidates") == ("vertices",) for n, _, o in calls.log if n == "exchange")
    assert [o for n, _, o in calls.log if n == "relax"] == [{"polish": False, "starts": 4}]
    # The result is at least as good as every plan handed out, and NLP-polished.
    assert all(_value(tight, res.plan.q, criterion) >= _value(tight, q, criterion) for q in calls.plans)
    # the winner is an IPOPT polish, or a plan of the screened stages that follow the methods
    # (refine): a local optimum of its own, kept when IPOPT's polish of it ends lower
    assert res.info["winner"]["method"] == "nlp" or res.info["winner"]["method"].endswith("~lbfgs")
    assert res.info["sub_methods"]["nlp"]["n_runs"] >= 2 and "screen" in res.info["sub_methods"]


def test_options_rejected_by_a_method_are_reported_not_retried(tight: PlanarModel,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    calls = Calls(bound_source="hadamard", reject_options=True)
    monkeypatch.setattr(A.methods, "call_method", calls)
    res = optdesign.design(tight, poses=12, method="auto", seed=0, time_budget=None)
    # Each method runs once with auto's options; a rejection is recorded and auto goes on.
    assert [(n, o) for n, _, o in calls.log] == [
        ("exchange", {"candidates": ("vertices",), "starts": 2}),
        ("relax", {"polish": False, "starts": 4})]
    assert res.info["sub_methods"]["relax"]["error"].startswith("InvalidInputError")
    assert res.plan is not None and (res.info["winner"]["method"] == "nlp"
                                     or res.info["winner"]["method"].endswith("~lbfgs"))


def test_time_budget_skips_further_methods(tight: PlanarModel, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = Calls(bound_source="hadamard")
    monkeypatch.setattr(A.methods, "call_method", calls)
    res = optdesign.design(tight, poses=12, method="auto", seed=0, time_budget=1e-9)
    assert [n for n, _, _ in calls.log] == ["exchange"]
    assert "time budget" in res.info["sub_methods"]["relax"]["skipped"]


def test_user_options_are_passed_verbatim(tight: PlanarModel, monkeypatch: pytest.MonkeyPatch) -> None:
    calls = Calls()
    monkeypatch.setattr(A.methods, "call_method", calls)
    optdesign.design(tight, poses=12, method="auto", seed=0, methods=("exchange",),
                     exchange_options={"starts": 5})
    assert calls.log == [("exchange", "D", {"starts": 5})]


def test_wide_limits_keep_the_methods_candidates_without_their_polish() -> None:
    wide = {"polish": False, "starts": 4}       # auto's NLP polishes the plan itself
    model = PlanarModel([1.0, 0.7, 0.5], [-np.pi] * 3, [np.pi] * 3, 1e-4, name="free")
    assert A.default_sub_options("exchange", model) == wide
    assert not A.narrow_joints(model).any()
    # The planar base joint does not move M: its range does not count as narrow.
    paper = optdesign.load_example("paper-6dof")
    free = np.array([True] + [False] * 5)
    assert A.default_sub_options("exchange", paper, free) == wide
    assert A.default_sub_options("exchange", paper) == {"candidates": ("vertices",), "starts": 2}
    assert A.default_sub_options("nlp", paper) == {}


def test_seed_at_bound_wins_unpolished(tight: PlanarModel, monkeypatch: pytest.MonkeyPatch) -> None:
    """A method plan that reaches the certified bound is returned as is, named as the winner."""
    best = optdesign.design(tight, poses=12, method="nlp", seed=0, n_starts=3, seed_methods=())
    ld, a = _value(tight, best.plan.q, "D"), -_value(tight, best.plan.q, "A")

    def call(name: str, problem: Any, options: Any = None):
        model, criterion = problem.model, problem.criterion.name
        b = Bounds(ld, a, "relaxation")   # pretend a relaxation certified this plan
        plan = Plan(best.plan.q, model.joint_names, model.name, name)
        return Result(plan, "optimal", "stand-in", name, criterion, evaluate(model, plan, b), b), 0.0, None

    monkeypatch.setattr(A.methods, "call_method", call)
    res = optdesign.design(tight, poses=12, method="auto", seed=0)
    assert res.status == "optimal" and res.info["winner"] == {"method": "exchange"}
    np.testing.assert_array_equal(res.plan.q, best.plan.q)


def test_auto_always_certifies_the_asked_criterion_on_a_spatial_arm() -> None:
    # No closed-form bound for a spatial arm: auto must run a candidate method for the asked
    # criterion even past its time budget, or the result could not state its efficiency.
    from optdesign.models import Measurement
    from optdesign.models.dh import dh_model
    from optdesign.models.identifiability import identifiable_model

    arm = identifiable_model(dh_model([0.0, 0.4, 0.3], [np.pi / 2, 0.0, 0.0], [0.3, 0.0, 0.0],
                                      measurement=Measurement(noise_std_m=1e-4), name="arm3"))
    for crit in ("D", "A"):
        res = optdesign.design(arm, poses=8, method="auto", criterion=crit, seed=0, time_budget=1e-6)
        ev = res.evaluation
        assert res.bounds is not None and "relax" in res.bounds.source
        eff = ev.d_efficiency if crit == "D" else ev.a_efficiency
        # measured 0.9999986 (D) and 0.99925 (A): the mandatory candidate step alone is nearly
        # optimal on this arm, so a certificate or plan gone wrong shows here
        assert eff is not None and 0.998 < eff <= 1.0 + 1e-9
        # the bound holds against the plan it certifies
        assert ev.log_det <= res.bounds.log_det_max + 1e-9 and ev.a_value >= res.bounds.a_min * (1 - 1e-9)


def test_every_efficiency_in_the_result_is_against_the_final_bounds() -> None:
    """Issue 13: a sub-run of higher log det must never show a higher D-efficiency than the
    final plan claims for a lower one; every efficiency uses the result's (tightest) bounds."""
    from optdesign.models import Measurement
    from optdesign.models.dh import dh_model
    from optdesign.models.identifiability import identifiable_model

    arm = identifiable_model(dh_model([0.0, 0.4, 0.3], [np.pi / 2, 0.0, 0.0], [0.3, 0.0, 0.0],
                                      measurement=Measurement(noise_std_m=1e-4), name="arm3"))
    # the candidate methods' pipeline (the default screened search hands out no method plans)
    res = optdesign.design(arm, poses=8, method="auto", criterion="A", seed=0, time_budget=None,
                           methods=("exchange",))
    b, p = res.bounds, arm.n_params
    assert b is not None
    ev = res.evaluation
    assert ev.d_efficiency == pytest.approx(C.d_efficiency(ev.log_det, b.log_det_max, p), rel=1e-12)
    assert ev.a_efficiency == pytest.approx(C.a_efficiency(ev.a_value, b.a_min), rel=1e-12)
    subs = {k: v for k, v in res.info["sub_methods"].items() if "log_det" in v}
    assert "exchange[D]" in subs and "exchange" in subs
    for k, v in subs.items():
        assert v["d_efficiency"] == pytest.approx(C.d_efficiency(v["log_det"], b.log_det_max, p),
                                                  rel=1e-12), k
        assert v["a_efficiency"] == pytest.approx(C.a_efficiency(v["a_value"], b.a_min), rel=1e-12), k
        # the bounds hold against every plan handed out
        assert v["log_det"] <= b.log_det_max + 1e-9 and v["a_value"] >= b.a_min * (1 - 1e-9)
    # The symptom of the bug: more information, yet a lower efficiency than the final plan's.
    for k, v in subs.items():
        if v["log_det"] >= ev.log_det:
            assert v["d_efficiency"] >= ev.d_efficiency, k


def test_auto_settings_check_every_option() -> None:
    from optdesign.errors import InvalidInputError

    for opts, name in [({"methods": "exchange"}, "methods"), ({"methods": ("exchnge",)}, "methods"),
                       ({"n_variants": -1}, "n_variants"), ({"time_budget": -1}, "time_budget"),
                       ({"cross_criterion": 1}, "cross_criterion"), ({"tol": 0}, "tol"),
                       ({"exchange_options": 3}, "exchange_options"), ({"max_time": "x"}, "max_time")]:
        with pytest.raises(InvalidInputError, match=name) as e:
            A.AutoSettings.from_options(opts, "method 'auto'")
        assert "\n" not in str(e.value)
    with pytest.raises(InvalidInputError, match="time_budget"):  # a budget is > 0, as nlp's max_time
        A.AutoSettings.from_options({"time_budget": 0}, "x")
    assert A.AutoSettings.from_options({"time_budget": 1e-9}, "x").time_budget == 1e-9


def _arm3():  # noqa: ANN202
    from optdesign.models import Measurement
    from optdesign.models.dh import dh_model
    from optdesign.models.identifiability import identifiable_model

    return identifiable_model(dh_model([0.0, 0.4, 0.3], [np.pi / 2, 0.0, 0.0], [0.3, 0.0, 0.0],
                                       measurement=Measurement(noise_std_m=1e-4), name="arm3"))


def test_a_spent_budget_still_returns_the_first_local_search_as_user_limit() -> None:
    # `solve --time-budget 5` on an IRB 120 A-design of 40 poses spent 19 s on the certificate,
    # then ran nothing and said solver_error ("no plan ... from any start"). The budget's
    # promise: the certificate and one local search always run.
    res = optdesign.design(_arm3(), poses=8, method="auto", criterion="A", seed=0, time_budget=1e-9)
    assert res.status == "user_limit" and res.plan is not None and res.plan.n_poses == 8
    assert res.info["sub_methods"]["screen"]["n_runs"] == 1
    assert np.isfinite(res.evaluation.a_value) and res.evaluation.a_efficiency <= 1 + 1e-9


def test_a_hard_limit_spent_before_any_run_says_so() -> None:
    res = optdesign.design(_arm3(), poses=8, method="auto", criterion="A", seed=0, max_time=1e-9)
    assert res.plan is None and res.status == "user_limit"
    assert "time limit ran out" in res.message and "Best plan" not in res.message
