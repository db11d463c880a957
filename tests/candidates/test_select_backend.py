"""The backend calls for tools with their own kinematics: base parameters of raw blocks, a
feasibility filter in select_continuous, and its default time budget."""

from __future__ import annotations

import time

import numpy as np
import pytest

import optdesign
from optdesign import _select
from optdesign import criteria as C
from optdesign.errors import NotIdentifiableError
from optdesign.models.identifiability import identifiability_report


@pytest.fixture(scope="module")
def raw_ur5():
    full = optdesign.load_example("ur5").full
    return full, full.weighted_jacobian(full.random_poses(400, np.random.default_rng(5)))


def test_base_parameters_of_raw_blocks_match_the_model_report(raw_ur5) -> None:
    full, B = raw_ur5
    rep = identifiability_report(full)
    assert rep.rank < full.n_params                      # the raw blocks are rank deficient
    with pytest.raises(NotIdentifiableError, match="reduce=True"):
        optdesign.select(B, 12, seed=0)
    bp = optdesign.base_parameters(B, names=full.param_names)
    assert bp.rank == rep.rank and bp.index.size + bp.dropped.size == full.n_params
    assert bp.names == tuple(full.param_names[j] for j in bp.index)
    # The dropped columns are the stated combinations of the kept ones, also at poses the
    # factorisation never saw.
    B2 = full.weighted_jacobian(full.random_poses(50, np.random.default_rng(99)))
    lhs = B2[..., bp.dropped]
    rhs = B2[..., bp.index] @ bp.combination[:, bp.dropped]
    assert np.max(np.abs(lhs - rhs)) <= 1e-6 * np.max(np.abs(B2))
    res = optdesign.select(B, 12, seed=0, reduce=True)
    assert np.array_equal(res.info["base_index"], bp.index)
    M = C.information_matrix(B[res.indices][..., bp.index])
    assert res.value == pytest.approx(C.log_det(M), rel=1e-12)
    direct = optdesign.select(bp.reduce(B), 12, seed=0)
    assert res.success and np.array_equal(res.indices, direct.indices)


def _jac(q: np.ndarray) -> np.ndarray:
    q = np.atleast_2d(q)
    c, s = np.cos(q), np.sin(q)
    return np.stack([np.stack([c[:, 0], s[:, 1], c[:, 0] * s[:, 1]], axis=1),
                     np.stack([s[:, 0], c[:, 1], s[:, 0] * c[:, 1]], axis=1)], axis=1)


def test_select_continuous_keeps_every_pose_in_the_cell() -> None:
    def cell(q: np.ndarray) -> np.ndarray:                  # half the box: q0 + q1 <= 0.3
        return np.atleast_2d(q).sum(axis=1) <= 0.3

    lo, hi = np.array([-2.0, -2.0]), np.array([2.0, 2.0])
    free = optdesign.select_continuous(_jac, lo, hi, 6, seed=0, n_candidates=300)
    assert not np.all(cell(free.poses))                    # unconstrained, it leaves the cell
    res = optdesign.select_continuous(_jac, lo, hi, 6, seed=0, n_candidates=300, feasible=cell)
    assert np.all(cell(res.poses)) and np.all(cell(res.candidates))
    M = C.information_matrix(_jac(res.poses))
    assert res.value == pytest.approx(C.log_det(M), rel=1e-9)
    with pytest.raises(optdesign.InvalidInputError, match="feasible"):
        optdesign.select_continuous(_jac, lo, hi, 6, feasible=3)


def test_select_continuous_has_a_default_time_budget() -> None:
    def slow(q: np.ndarray) -> np.ndarray:
        time.sleep(0.002 * np.atleast_2d(q).shape[0])
        return _jac(q)

    import inspect

    # The default is a finite budget (stated in the docstring), not "no limit".
    default = inspect.signature(optdesign.select_continuous).parameters["max_time"].default
    assert default == _select.DEFAULT_MAX_TIME and 0 < default < 600
    assert f"({default:g} by default" in optdesign.select_continuous.__doc__
    t0 = time.perf_counter()
    res = optdesign.select_continuous(slow, [-2.0, -2.0], [2.0, 2.0], 6, seed=0, n_candidates=200,
                                      max_time=1.0)
    assert time.perf_counter() - t0 < 30.0
    assert res.status == "user_limit" and res.info.get("max_time_hit")
