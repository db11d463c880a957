"""The box relaxation is computed once per model and restated for every pose count.

Without a prior the relaxation's weights sum to one, so its bound for k poses is its bound for
one pose scaled by k; each test compares the restated bound with the relaxation computed
afresh for that k (no kept result), and checks that with a prior nothing is restated.
"""

from __future__ import annotations

import numpy as np
import pytest

from optdesign import _certified_bounds as CB
from optdesign import criteria as C
from optdesign.candidates import CandidateSettings
from optdesign.candidates import pipeline_box
from optdesign.io import load_example
from optdesign.solvers.candidate import box_design, box_relaxation

#: Small settings: the tests compare two computations, not the bound's tightness.
ST = CandidateSettings.from_options({"n_candidates": 100, "box_rounds": 0, "box_starts": 1,
                                     "polish": False, "starts": 1}, "test")


@pytest.fixture(scope="module")
def arm():  # noqa: ANN201
    return load_example("puma560")


def test_one_relaxation_restated_equals_the_relaxation_per_count(arm, monkeypatch) -> None:
    monkeypatch.setattr(pipeline_box, "_BOXED", {})
    box, _ = box_relaxation(arm, 12, C.D, ST, np.random.default_rng(0))
    for k in (12, 31):
        pipeline_box._BOXED.clear()             # the relaxation computed afresh for k
        fresh, _ = box_design(arm, k, C.D, ST, np.random.default_rng(0), "relax")
        kept = box.bounds(k)
        assert kept.log_det_max == pytest.approx(fresh.bounds.log_det_max, abs=1e-9)
        assert kept.a_min == pytest.approx(fresh.bounds.a_min, rel=1e-12)
        # and the bounds scale with k as the relaxation's definition says
        assert kept.log_det_max - box.bounds(12).log_det_max == pytest.approx(
            arm.n_params * np.log(k / 12), abs=1e-9)


def test_a_kept_relaxation_leaves_the_plan_as_it_was(arm, monkeypatch) -> None:
    monkeypatch.setattr(pipeline_box, "_BOXED", {})
    first, _ = box_design(arm, 14, C.D, ST, np.random.default_rng(3), "exchange")
    assert len(pipeline_box._BOXED) == 1
    again, _ = box_design(arm, 14, C.D, ST, np.random.default_rng(3), "exchange")   # kept one
    pipeline_box._BOXED.clear()
    fresh, _ = box_design(arm, 14, C.D, ST, np.random.default_rng(3), "exchange")
    assert np.array_equal(again.poses, fresh.poses) and np.array_equal(first.poses, fresh.poses)
    with pytest.raises(Exception, match="Too few poses"):
        box_design(arm, 1, C.D, ST, np.random.default_rng(3), "exchange")


def test_certified_bounds_relax_once_without_a_prior_and_per_count_with_one(arm, monkeypatch,
                                                                             tmp_path) -> None:
    monkeypatch.setenv(CB.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(CB, "_MEMORY", {})
    calls: list[int] = []

    def fake(model, m, prior=None, criterion=None):  # noqa: ANN001, ANN202
        calls.append(m)        # a bound for m poses as a relaxation gives it: 400 + p log m
        return C.Bounds(400.0 + model.n_params * np.log(m), 1e-6 / m, "relaxation")

    monkeypatch.setattr(CB, "_relax_bounds", fake)
    b12, b30 = CB.certified_bounds(arm, 12), CB.certified_bounds(arm, 30)
    assert calls == [12]
    assert b30.log_det_max == pytest.approx(400.0 + arm.n_params * np.log(30), abs=1e-9)
    assert b30.a_min == pytest.approx(1e-6 / 30, rel=1e-12) and b12.a_min == pytest.approx(1e-6 / 12)
    # With prior information the bound of M0 + M depends on m through M0 / m: never restated.
    P = np.eye(arm.n_params) * 1e6
    CB.certified_bounds(arm, 12, prior=P)
    CB.certified_bounds(arm, 30, prior=P)
    assert calls == [12, 12, 30]
