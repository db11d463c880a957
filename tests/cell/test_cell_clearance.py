"""Gaps of a cell's collision parts: their sign is the cell's verdict, their levers bound their speed."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import optdesign
from optdesign.cell import Plane
from optdesign.ordering.safe import safety_of


def _model(name: str) -> optdesign.KinematicModel:
    if name == "ur5-urdf-cell":
        pytest.importorskip("pinocchio")
        pytest.importorskip("coal")
    model = optdesign.load_example("ur5-cell" if name == "ur5-cell+roof" else name)
    if name == "ur5-cell+roof":  # a plane only the marker keeps to
        roof = Plane("roof", np.array([0.0, 0.0, 0.9]), np.array([0.0, 0.0, -1.0]), 0.02, "marker")
        model = model.with_setup(cell=dataclasses.replace(model.cell, planes=model.cell.planes + (roof,)))
    return model


def _poses(model: optdesign.KinematicModel, k: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate([model.cell.sample_feasible(model, k // 2, rng), model.random_poses(k - k // 2, rng)])


NAMES = ["ur5-cell", "ur5-cell+roof", "ur5-urdf-cell", "fanuc-lrmate200id-cell"]


@pytest.mark.parametrize("name", NAMES)
def test_a_negative_gap_is_a_collision(name: str) -> None:
    from optdesign.cell.violations import FEASIBILITY_TOL

    model = _model(name)
    q = _poses(model, 400, 1)
    g = model.cell.move_gaps(model, q)
    assert g.shape == (400, model.cell.gap_levers(model).shape[0])
    safe = safety_of(model)(model, q)
    assert safe.any() and not safe.all()
    np.testing.assert_array_equal(g.min(axis=1) >= -FEASIBILITY_TOL, safe)
    # the measurement-only parts are no gaps: the poses the whole cell rejects include safe ones
    assert (safe & ~model.cell.feasible(model, q)).any()


@pytest.mark.parametrize("name", NAMES)
def test_the_levers_bound_how_fast_each_gap_changes(name: str) -> None:
    model = _model(name)
    L = model.cell.gap_levers(model)
    # coal's distances move by up to a few 1e-7 m under a motion that keeps them (its GJK tolerance)
    tol = 2e-6 if name == "ur5-urdf-cell" else 1e-9
    assert L.shape[1] == model.n_joints and (L >= 0).all()
    rng = np.random.default_rng(4)
    q = _poses(model, 120, 2)
    for size in (1e-3, 3e-2, 0.2):  # small steps along random directions, each joint in turn
        dq = size * rng.standard_normal(q.shape)
        bound = np.abs(dq) @ L.T
        change = np.abs(model.cell.move_gaps(model, q + dq) - model.cell.move_gaps(model, q))
        g0 = model.cell.move_gaps(model, q)
        keep = g0 > 0  # a penetration depth (negative) need not move smoothly; the moves only use gaps > 0
        assert (change[keep] <= bound[keep] + tol).all()
        assert (change[keep] > 0.2 * bound[keep]).any()  # ... and are not loose everywhere
    for j in range(model.n_joints):
        dq = np.zeros(model.n_joints)
        dq[j] = 1e-2
        g0 = model.cell.move_gaps(model, q)
        change = np.abs(model.cell.move_gaps(model, q + dq) - g0)
        assert (change[g0 > 0] <= (1e-2 * L[:, j] + tol)[np.nonzero(g0 > 0)[1]]).all()
