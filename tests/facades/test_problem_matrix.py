"""Every combination of features states true numbers: a generated matrix of design problems.

{planar, DH, URDF} x {no cell, cell} x {nothing, measured poses, prior tolerances} x
{D, A, I} x {pattern where it applies, nlp, exchange, relax, auto}, at small sizes. For each
case the truths are the definitions themselves:

* no efficiency the result reports exceeds 1 (a bound that the plan beats bounds nothing);
* ``optimal`` only when a *proven* bound of this problem is reached to tolerance (the box
  bound in a cell, never the estimate over sampled feasible poses);
* ``evaluate`` of the returned plan, with the same prior and task, states the same
  efficiencies against the same bounds;
* no returned plan violates the cell;
* no case raises.

A fast subset runs by default; the whole matrix with ``--run-slow``.
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pytest

import optdesign
from optdesign import criteria as C
from optdesign._augment import build_prior
from optdesign.models import Measurement
from optdesign.models.dh import dh_model
from optdesign.models.identifiability import identifiable_model

pytest.importorskip("casadi")

URDF = """<robot name="tri">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="l3"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.3"/><axis xyz="0 0 1"/><limit lower="-3.14159" upper="3.14159"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0 0.1 0"/><axis xyz="0 1 0"/><limit lower="-2.0" upper="2.0"/></joint>
  <joint name="j3" type="revolute"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-2.5" upper="2.5"/></joint>
</robot>"""


class HalfCell:
    """The user-cell protocol at its smallest: joint 2 in the upper 70 % of its range."""

    def feasible(self, model: Any, q: Any) -> np.ndarray:
        q = np.atleast_2d(np.asarray(q, dtype=float))
        lo, hi = model.lower[1], model.upper[1]
        return q[:, 1] > lo + 0.3 * (hi - lo)

    def __repr__(self) -> str:
        return "HalfCell()"


def _robots() -> dict[str, Any]:
    from optdesign.models.urdf import urdf_model

    meas = Measurement("position", markers=[[0.05, 0.0, 0.03]], noise_std_m=5e-5)
    dh = dh_model([0.0, 0.4, 0.3], [np.pi / 2, 0, 0], [0.3, 0, 0], measurement=meas, name="dh3")
    urdf = urdf_model(URDF, measurement=meas, name="urdf3")
    return {"planar": optdesign.load_example("paper-2dof"),
            "dh": identifiable_model(dh), "urdf": identifiable_model(urdf)}


@pytest.fixture(scope="module")
def robots() -> dict[str, Any]:
    return _robots()


ROBOTS, CELLS, PRIORS, CRITS = ("planar", "dh", "urdf"), (False, True), ("none", "measured", "std"), "DAI"
METHODS = ("pattern", "nlp", "exchange", "relax", "auto")
OPTIONS = {"nlp": {"n_starts": 2}, "exchange": {"n_candidates": 300, "starts": 1},
           "relax": {"n_candidates": 300, "starts": 1}, "pattern": {},
           "auto": {"effort": 0, "exchange_options": {"n_candidates": 300, "starts": 1},
                    "relax_options": {"n_candidates": 300, "starts": 1}}}


def _applies(robot: str, prior: str, crit: str, method: str) -> bool:
    """The pattern exists for planar chains, for D and A, without a prior."""
    return method != "pattern" or (robot == "planar" and prior == "none" and crit != "I")


ALL = [c for c in itertools.product(ROBOTS, CELLS, PRIORS, CRITS, METHODS) if _applies(c[0], c[2], c[3], c[4])]
#: The default run: every robot, cell, prior, criterion and method at least once, each
#: method in a cell and with each kind of prior (a cover of the pairs that matter).
FAST = [c for i, c in enumerate(ALL) if i % 9 == 0 or (c[1] and c[2] == "measured" and c[3] == "D")]


def _effs(ev: Any) -> dict[str, float]:
    names = [k for k in dir(ev) if k.endswith("efficiency") and not k.startswith("_")]
    return {k: getattr(ev, k) for k in names if isinstance(getattr(ev, k), float)}


def run_case(robots: dict[str, Any], robot: str, cell: bool, prior: str, crit: str, method: str) -> None:
    model = robots[robot]
    if cell:
        model = model.with_setup(cell=HalfCell())
    m = model.min_poses + 2
    measured = prior_std = None
    if prior == "measured":
        rng = np.random.default_rng(3)
        measured = model.random_poses(40, rng)
        measured = measured[HalfCell().feasible(model, measured)][:2] if cell else measured[:2]
    elif prior == "std":
        prior_std = {"length": 5e-4, "angle": 1.7e-3}
    res = optdesign.design(model, m, method=method, criterion=crit, seed=0, measured=measured,
                           prior_std=prior_std, **OPTIONS[method])
    assert res.status in optdesign.STATUSES
    if res.plan is None:
        assert res.status in ("infeasible", "solver_error", "user_limit")
        return
    q = res.plan.q
    if cell:
        assert HalfCell().feasible(model, q).all()       # never a violating plan
    ev = res.evaluation
    effs = _effs(ev)
    assert all(v <= 1 + 1e-9 for v in effs.values()), effs
    # optimal only against a proven bound of this problem, reached
    proven = ev.box_bounds if cell else ev.bounds
    if res.status == "optimal":
        name = crit
        assert proven is not None and proven.kind_of(name) == C.PROVEN
        eff = {"D": ev.box_d_efficiency if cell else ev.d_efficiency,
               "A": ev.box_a_efficiency if cell else ev.a_efficiency,
               "I": ev.box_i_efficiency if cell else ev.i_efficiency}[name]
        assert eff is not None and eff >= 1 - 1e-8
    if cell:
        assert ev.bounds is None or set(ev.bounds.kinds.values()) == {C.ESTIMATE}
        assert "over the joint box" not in res.message or "cell ignored" in res.message
    # evaluate of the plan: the same efficiencies against the same bounds
    P = build_prior(model, measured, prior_std)
    task = None
    if crit == "I":
        from optdesign.task import task_criterion

        task = task_criterion(model, None, seed=0)
    again = optdesign.evaluate(model, res.plan, prior=P, task=task)
    got = _effs(again)
    for k, v in effs.items():
        if k == "i_efficiency" and task is None:
            continue
        assert math.isclose(got.get(k, math.nan), v, rel_tol=1e-9, abs_tol=1e-12), (k, got, effs)


@pytest.mark.parametrize("case", FAST, ids=lambda c: "-".join(map(str, c)))
def test_fast_subset(robots: dict[str, Any], case: tuple) -> None:
    run_case(robots, *case)


@pytest.mark.slow
@pytest.mark.parametrize("case", [c for c in ALL if c not in FAST], ids=lambda c: "-".join(map(str, c)))
def test_full_matrix(robots: dict[str, Any], case: tuple) -> None:
    run_case(robots, *case)
