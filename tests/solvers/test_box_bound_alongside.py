"""The proven box bound of a design in a cell, computed beside the method in a forked process.

The bound's computation is replaced by a cheap stand-in that records where it ran: the
forked process (its calls never reach this process's list) must deliver the very figures
this process would have computed, and a bound that is not ready in time must be reported
as missing, never as a number.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

import optdesign
from optdesign import _certified_bounds as CB
from optdesign import criteria as C
from optdesign.io import load_example
from optdesign.solvers.relax_cache import _spare_core

pytestmark = pytest.mark.skipif(not _spare_core(), reason="needs fork and two cores")

OPTS = dict(method="exchange", seed=0, n_candidates=200, box_rounds=0, box_starts=1,
            polish=False, starts=1)


def _stand_in(calls: list[int], sleep: float = 0.0):  # noqa: ANN202
    def fake(model, m, prior=None, criterion=None):  # noqa: ANN001, ANN202
        calls.append(m)
        time.sleep(sleep)
        assert model.cell is None          # the box bound ignores the cell
        return C.Bounds(700.0 + model.n_params * np.log(m), 1e-8 / m, "relaxation")
    return fake


@pytest.fixture
def fresh(monkeypatch, tmp_path):  # noqa: ANN201
    monkeypatch.setenv(CB.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(CB, "_MEMORY", {})
    monkeypatch.setattr(CB, "_KNOWN", {})
    monkeypatch.setattr(CB, "_compile_now", lambda model: None)   # no compiler for a stand-in
    return monkeypatch


def test_the_forked_bound_is_the_one_computed_here(fresh) -> None:
    calls: list[int] = []
    fresh.setattr(CB, "_relax_bounds", _stand_in(calls))
    model = load_example("ur5-cell")
    res = optdesign.design(model, 12, **OPTS)
    assert calls == []                                    # computed in the forked process only
    box = res.evaluation.box_bounds
    want = C.Bounds(700.0 + model.n_params * np.log(12), 1e-8 / 12, "relaxation")
    assert box.log_det_max == pytest.approx(want.log_det_max, abs=1e-9)
    assert box.a_min == pytest.approx(want.a_min, rel=1e-12)
    assert "box_bound" not in res.info and bool(model.cell.feasible(model, res.plan.q).all())


def test_a_late_bound_is_reported_missing_never_as_a_number(fresh) -> None:
    calls: list[int] = []
    fresh.setattr(CB, "_relax_bounds", _stand_in(calls, sleep=30.0))
    fresh.setattr(CB, "BOX_WAIT_S", 0.2)
    t0 = time.perf_counter()
    res = optdesign.design("ur5-cell", 12, **OPTS)
    assert time.perf_counter() - t0 < 25.0                # the stopped process is not waited for
    ev = res.evaluation
    assert ev.box_bounds is None and ev.box_d_efficiency is None and ev.d_efficiency is not None
    assert res.info["box_bound"].startswith("not ready within 0.2 s")
    assert "was not ready within 0.2 s: only the estimate" in res.message
    assert res.status == "converged"
