"""Where NLP starts come from (:mod:`optdesign.solvers.seeds`); truths are the inputs themselves."""

from __future__ import annotations

import numpy as np
import pytest

import optdesign
from optdesign.models.base import poses_needed
from optdesign.solvers.base import Problem
from optdesign import criteria as C
from optdesign.models import PlanarModel
from optdesign.plan import Plan
from optdesign.result import Result
from optdesign.solvers import seeds as S


@pytest.fixture(scope="module")
def arm() -> PlanarModel:
    return PlanarModel([1.0, 0.5], np.radians([-180.0, 0.0]), np.radians([180.0, 100.0]), 1e-4,
                       name="two")


def test_as_start_repeats_cuts_and_clips(arm: PlanarModel) -> None:
    q = np.array([[0.1, 0.2], [0.3, 5.0]])
    s = S.as_start(q, arm, 5)
    np.testing.assert_array_equal(s[:, 0], [0.1, 0.3, 0.1, 0.3, 0.1])       # repeated in order
    assert s[1, 1] == arm.upper[1]                                          # clipped into limits
    np.testing.assert_array_equal(S.as_start(q, arm, 1), [[0.1, 0.2]])      # cut
    assert S.as_start(np.zeros((2, 3)), arm, 2) is None                     # wrong joint count
    assert S.as_start([[np.nan, 0.0]], arm, 2) is None
    assert S.as_start("x", arm, 2) is None


def test_joint_classes(arm: PlanarModel) -> None:
    assert S.narrow_joints(arm).tolist() == [False, True]                  # 100 deg < 180 deg
    assert S.periodic_joints(arm).tolist() == [True, False]
    assert S.narrow_joints(arm, np.array([False, True])).tolist() == [False, False]


def test_wide_joint_variants_redraw_only_wide_joints(arm: PlanarModel) -> None:
    seed = arm.random_poses(4, np.random.default_rng(0))
    out = S.wide_joint_variants(arm, [("a", seed), ("b", seed + 0.0)], 2, np.random.default_rng(1))
    assert [lab for lab, _ in out] == ["a~wide[0]", "b~wide[0]", "a~wide[1]", "b~wide[1]"]
    for _, q in out:
        np.testing.assert_array_equal(q[:, 1], seed[:, 1])
        assert np.all(q[:, 0] != seed[:, 0])
    free = np.array([True, False])     # a joint that does not move M is never redrawn
    assert S.wide_joint_variants(arm, [("a", seed)], 2, np.random.default_rng(1), free) == []


def test_initial_seeds_accepts_plans_lists_and_dicts(arm: PlanarModel) -> None:
    q = arm.random_poses(3, np.random.default_rng(2))
    plan = Plan(q, arm.joint_names, arm.name)
    assert [lab for lab, _ in S.initial_seeds(plan, arm, 3, "x")] == ["initial"]
    assert [lab for lab, _ in S.initial_seeds([q, q], arm, 3, "x")] == ["initial[0]", "initial[1]"]
    got = S.initial_seeds({"mine": q}, arm, 3, "x")
    assert got[0][0] == "mine" and np.array_equal(got[0][1], q)
    with pytest.raises(optdesign.InvalidInputError):
        S.initial_seeds(np.zeros((3, 5)), arm, 3, "x")


def test_method_seeds_include_support_points(arm: PlanarModel) -> None:
    q = arm.random_poses(3, np.random.default_rng(3))
    sup = arm.random_poses(5, np.random.default_rng(4))
    res = Result(Plan(q, arm.joint_names, arm.name), "converged", "", "relax", "D",
                 info={"support_q": sup})
    got = S.method_seeds("relax", res, arm, 3)
    assert [lab for lab, _ in got] == ["relax", "relax:support"]
    np.testing.assert_array_equal(got[1][1], sup[:3])


def test_pattern_seeds_of_the_paper_robot_and_none_for_a_spatial_arm() -> None:
    paper = optdesign.load_example("paper-6dof")
    seeds, res, _, count = S.pattern_seeds(paper, None)
    assert seeds == [] and count == 12 and res.status == "optimal"
    seeds, _, _, _ = S.pattern_seeds(paper, 12)
    assert seeds[0][0] == "pattern" and seeds[0][1].shape == (12, 6)
    seeds, res, _, count = S.pattern_seeds(optdesign.load_example("ur5"), 10)
    assert (seeds, count) == ([], None)


def test_call_method_raises_bad_options_and_reports_failures(arm: PlanarModel, monkeypatch) -> None:
    problem = Problem(model=arm, poses=2, criterion=C.D, seed=0)
    # A user's typo is bad input, never a sub-method "error" kept in info.
    with pytest.raises(optdesign.InvalidInputError, match="bogus"):
        S.call_method("exchange", problem, {"bogus": 1})
    res, _, err = S.call_method("pattern", problem)
    assert err is None and res.method == "pattern"
    from optdesign.solvers.candidate import ExchangeMethod

    def fail(self, problem):  # noqa: ANN001, ANN202
        raise optdesign.NotIdentifiableError("singular")

    monkeypatch.setattr(ExchangeMethod, "solve", fail)
    res, _, err = S.call_method("exchange", problem)
    assert res is None and err.startswith("NotIdentifiableError")


def test_pose_counts(arm: PlanarModel) -> None:
    assert arm.default_poses == 4           # 4 parameters, 2 rows: twice the 2 needed
    assert poses_needed(arm) == 2 and poses_needed(arm, 3) == 1 and poses_needed(arm, 4) == 1
    from optdesign._augment import check_count

    assert check_count(arm, 2) == 2
    with pytest.raises(optdesign.NotIdentifiableError):
        check_count(arm, 1)
