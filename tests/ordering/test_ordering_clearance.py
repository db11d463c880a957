"""The move checks by conservative advancement give the fixed step's verdicts, on the shipped cells.

:func:`segments_clear` skips the samples of a move that the collision parts' gaps and their
speed bounds prove free and checks the others; :func:`segments_safe` checks every sample.
Both must say the same of every move: between feasible poses, between arbitrary poses in
the limits, and on moves cut just before and just after their first contact (the verdict
then hangs on a few samples near an end pose).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import optdesign
from optdesign.cell import Plane
from optdesign.motion import motion_of
from optdesign.ordering.safe import (MoveChecker, check_step_m, gaps_of, lever_arms, safety_of,
                                     segments_clear, segments_safe)


def _with_marker_plane(model: optdesign.KinematicModel) -> optdesign.KinematicModel:
    """ur5-cell with a plane that only the marker must keep to (a collision part of its own kind)."""
    roof = Plane("roof", np.array([0.0, 0.0, 0.9]), np.array([0.0, 0.0, -1.0]), 0.02, "marker")
    return model.with_setup(cell=dataclasses.replace(model.cell, planes=model.cell.planes + (roof,)))


def _model(name: str) -> optdesign.KinematicModel:
    if name == "ur5-urdf-cell":
        pytest.importorskip("pinocchio")
        pytest.importorskip("coal")
    if name == "ur5-cell+roof":
        return _with_marker_plane(optdesign.load_example("ur5-cell"))
    return optdesign.load_example(name)


# (cell, moves between feasible poses, moves between arbitrary poses): the URDF shapes cost more per pose
CASES = [("ur5-cell", 200, 60), ("ur5-cell+roof", 120, 40), ("ur5-urdf-cell", 60, 20)]


def _moves(model: optdesign.KinematicModel, k: int, k_any: int,
           rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    feas = model.cell.sample_feasible(model, 60, rng)
    qa = np.concatenate([feas[rng.integers(0, 60, k)], model.random_poses(k_any, rng)])
    qb = np.concatenate([feas[rng.integers(0, 60, k)], model.random_poses(k_any, rng)])
    return qa, qb


def _checks(model: optdesign.KinematicModel) -> tuple:
    gaps = gaps_of(model)
    assert gaps is not None
    return safety_of(model), lever_arms(model), check_step_m(model), gaps


@pytest.mark.parametrize("name, k, k_any", CASES)
def test_advancement_gives_the_verdicts_of_every_sample(name: str, k: int, k_any: int) -> None:
    model = _model(name)
    safe, lev, step, (gaps, gap_lev) = _checks(model)
    qa, qb = _moves(model, k, k_any, np.random.default_rng(7))
    ref = segments_safe(model, safe, qa, qb, lev, step)
    assert 0.1 < ref.mean() < 0.95  # both verdicts occur, often
    assert ref[k:].sum() < ref[:k].sum()  # arbitrary poses collide more
    got = segments_clear(model, gaps, gap_lev, qa, qb, lev, step, feasible=safe)
    np.testing.assert_array_equal(got, ref)
    alone = segments_clear(model, gaps, gap_lev, qa, qb, lev, step)  # the gaps decide every sample
    np.testing.assert_array_equal(alone, ref)
    for refine, first in ((2, 1), (4, 4), (16, 32)):  # the schedule of the levels changes the cost, not the verdict
        np.testing.assert_array_equal(segments_clear(model, gaps, gap_lev, qa, qb, lev, step, feasible=safe,
                                                     refine=refine, first=first), ref)


@pytest.mark.parametrize("name", ["ur5-cell", "ur5-urdf-cell"])
def test_moves_cut_at_their_first_contact(name: str) -> None:
    """An unsafe move cut short just after and just before its first contact (a bisection on the
    fixed step's verdict): the verdict hangs on the last samples, by the colliding end pose."""
    model = _model(name)
    safe, lev, step, (gaps, gap_lev) = _checks(model)
    qa, qb = _moves(model, 40, 0, np.random.default_rng(11))
    bad = np.flatnonzero(~segments_safe(model, safe, qa, qb, lev, step))[:8]
    assert bad.size >= 4
    lo, hi = np.zeros(bad.size), np.ones(bad.size)  # safe when cut at lo, unsafe at hi
    for _ in range(14):
        mid = (lo + hi) / 2
        cut = qa[bad] + mid[:, None] * (qb[bad] - qa[bad])
        ok = segments_safe(model, safe, qa[bad], cut, lev, step)
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    a = np.concatenate([qa[bad]] * 2)
    b = np.concatenate([qa[bad] + lo[:, None] * (qb[bad] - qa[bad]), qa[bad] + hi[:, None] * (qb[bad] - qa[bad])])
    ref = segments_safe(model, safe, a, b, lev, step)
    assert ref[:bad.size].all() and not ref[bad.size:].any()
    np.testing.assert_array_equal(segments_clear(model, gaps, gap_lev, a, b, lev, step, feasible=safe), ref)
    np.testing.assert_array_equal(segments_clear(model, gaps, gap_lev, b, a, lev, step, feasible=safe), ref)


def test_checker_verdicts_do_not_depend_on_advancement() -> None:
    model = _model("ur5-cell")
    q = model.cell.sample_feasible(model, 10, np.random.default_rng(2))
    pairs = [(i, j) for i in range(10) for j in range(i + 1, 10)]
    known = []
    for advance in (True, False):
        ch = MoveChecker(model, q, motion_of(model), advance=advance)
        ch._check(pairs)
        assert (ch._gaps is not None) == advance
        known.append(ch._known)
    assert known[0] == known[1] and not all(known[0].values()) and any(known[0].values())


def test_cells_without_collision_parts_use_the_fixed_step() -> None:
    model = optdesign.load_example("ur5-cell")
    measuring = dataclasses.replace(model.cell, planes=(), self_collision=None)  # marker box, tracker, margins
    assert gaps_of(model.with_setup(cell=measuring)) is None
    assert gaps_of(optdesign.load_example("ur5")) is None  # no cell at all


def test_advancement_by_default_where_it_pays() -> None:
    model = _model("ur5-urdf-cell")
    q = model.cell.sample_feasible(model, 3, np.random.default_rng(2))
    ch = MoveChecker(model, q, motion_of(model))
    ch._check([(0, 1)])
    assert ch._gaps is None  # the URDF shapes: the fixed step
    capsules = optdesign.load_example("ur5-cell")
    q = capsules.cell.sample_feasible(capsules, 3, np.random.default_rng(2))
    ch = MoveChecker(capsules, q, motion_of(capsules))
    ch._check([(0, 1)])
    assert ch._gaps is not None


def _dense_truth(model: optdesign.KinematicModel, qa: np.ndarray, qb: np.ndarray, fine: int) -> np.ndarray:
    """Whether each move is safe at ``fine`` times the fixed step's samples, by the cell's exact
    check of its collision parts: the motion itself, sampled far below the step."""
    from optdesign.ordering.safe import _samples

    safe, lev, step = safety_of(model), lever_arms(model), check_step_m(model)
    n = fine * (_samples(qb - qa, lev, step) + 1)
    return np.array([bool(safe(model, a + np.linspace(0, 1, k + 1)[1:-1, None] * (b - a)).all())
                     for a, b, k in zip(qa, qb, n)])


@pytest.mark.parametrize("name, k", [("ur5-cell", 12),
                                     pytest.param("fanuc-lrmate200id-cell", 40, marks=pytest.mark.slow)])
def test_both_move_checks_equal_the_densely_sampled_motion(name: str, k: int) -> None:
    """Advancement and the fixed step against an independent truth: the straight motion sampled 4
    times finer than the step, each sample checked exactly (the FANUC cell: keep-out volumes and
    the base column)."""
    model = _model(name)
    safe, lev, step, (gaps, gap_lev) = _checks(model)
    qa, qb = _moves(model, k, k // 3, np.random.default_rng(5))  # some between arbitrary poses
    truth = _dense_truth(model, qa, qb, 4)
    assert truth.any() and not truth.all()
    np.testing.assert_array_equal(segments_safe(model, safe, qa, qb, lev, step), truth)
    np.testing.assert_array_equal(segments_clear(model, gaps, gap_lev, qa, qb, lev, step, feasible=safe), truth)
