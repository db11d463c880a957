"""``auto``'s effort level decides its plan; the time budget only caps the work.

On a small spatial arm (no joint narrower than pi: the screened search runs): the same seed
and effort give the same plan whether the relaxation is cached or not, a higher effort never
gives a worse plan, a budget that cuts the work says ``user_limit``, and the relaxation
computed once is restated exactly for another pose count.
"""

from __future__ import annotations

import os

import numpy as np
import pytest

import optdesign
from optdesign import criteria as C

pytest.importorskip("casadi")

from optdesign.solvers import relax_cache  # noqa: E402
from optdesign.solvers.auto import AutoSettings  # noqa: E402


@pytest.fixture(scope="module")
def arm():  # noqa: ANN201
    from optdesign.models import Measurement
    from optdesign.models.dh import dh_model
    from optdesign.models.identifiability import identifiable_model

    return identifiable_model(dh_model([0.0, 0.4, 0.3], [np.pi / 2, 0.0, 0.0], [0.3, 0.0, 0.0],
                                       measurement=Measurement(noise_std_m=1e-4), name="arm3"))


def _log_det(model, q) -> float:  # noqa: ANN001
    return C.log_det(C.information_matrix(model.weighted_jacobian(q)))


def test_same_seed_and_effort_give_the_same_plan_cached_or_not(arm) -> None:  # noqa: ANN001
    relax_cache.clear_cache()
    a = optdesign.design(arm, poses=8, method="auto", seed=3, effort=0)
    assert a.info["sub_methods"]["relax"]["cached"] is False
    b = optdesign.design(arm, poses=8, method="auto", seed=3, effort="fast")
    assert b.info["sub_methods"]["relax"]["cached"] is True
    np.testing.assert_array_equal(a.plan.q, b.plan.q)
    assert a.status == b.status == "converged" and "KW gap" in a.message


def test_higher_effort_is_never_worse(arm) -> None:  # noqa: ANN001
    values = [_log_det(arm, optdesign.design(arm, poses=8, method="auto", seed=1, effort=e).plan.q)
              for e in (0, 1)]
    assert values[1] >= values[0] - 1e-9
    # and both respect the certified bound
    b = optdesign.design(arm, poses=8, method="auto", seed=1, effort=0).bounds
    assert max(values) <= b.log_det_max + 1e-9


def test_a_budget_that_cuts_the_work_says_user_limit(arm) -> None:  # noqa: ANN001
    full = optdesign.design(arm, poses=8, method="auto", seed=0, effort=0)
    cut = optdesign.design(arm, poses=8, method="auto", seed=0, effort=0, time_budget=1e-9)
    assert full.status == "converged"
    assert cut.status == "user_limit" and "time limit" in cut.message
    assert cut.info["sub_methods"]["screen"]["n_runs"] < full.info["sub_methods"]["screen"]["n_runs"]
    assert cut.plan is not None and cut.bounds is not None       # certified all the same


def test_the_relaxation_serves_every_pose_count(arm) -> None:  # noqa: ANN001
    opts = {"box_rounds": 0, "n_candidates": 300, "starts": 1}
    relax_cache.clear_cache()
    at8, _ = relax_cache.relaxation_design(arm, 8, C.D, opts)
    relax_cache.clear_cache()
    at16, cached = relax_cache.relaxation_design(arm, 16, C.D, opts)
    assert not cached
    got, want = at8.bounds_for(16), at16.bounds_for(16)
    assert got.log_det_max == pytest.approx(want.log_det_max, abs=1e-7)
    assert got.a_min == pytest.approx(want.a_min, rel=1e-7)
    # D: p log k; A: 1/k
    assert at8.bounds_for(16).log_det_max - at8.bounds_for(8).log_det_max == \
        pytest.approx(arm.n_params * np.log(2.0), rel=1e-12)


def test_effort_is_checked() -> None:
    from optdesign.errors import InvalidInputError

    for bad in (-1, 4, "max", 1.5):
        with pytest.raises(InvalidInputError, match="effort"):
            AutoSettings.from_options({"effort": bad}, "method 'auto'")
    assert AutoSettings.from_options({"effort": "thorough"}, "x").effort == "thorough"


def test_the_relaxation_is_read_back_from_the_disk_cache(arm, tmp_path, monkeypatch) -> None:  # noqa: ANN001
    """A later process reads the stored relaxation: same bounds, not recomputed; a damaged
    file, another model or the cache turned off computes it again."""
    from optdesign.formats import cache

    opts = {"box_rounds": 0, "n_candidates": 300, "starts": 1}
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path))
    relax_cache.clear_cache()
    first, cached = relax_cache.relaxation_design(arm, 8, C.D, opts)
    assert not cached
    files = list(tmp_path.glob("relaxation-*.json"))
    assert len(files) == 1
    relax_cache.clear_cache()                     # a new process: only the disk remembers
    again, cached = relax_cache.relaxation_design(arm, 12, C.D, opts)
    assert cached
    assert again.bounds_for(12) == first.bounds_for(12) and again.kw_gap == first.kw_gap
    files[0].write_text("{not json")
    relax_cache.clear_cache()
    _, cached = relax_cache.relaxation_design(arm, 8, C.D, opts)
    assert not cached                             # damaged: computed again (and rewritten)
    other = optdesign.load_example("puma560")
    assert relax_cache._key(other, C.D, opts) != relax_cache._key(arm, C.D, opts)
    monkeypatch.setenv(cache.CACHE_ENV, "off")
    relax_cache.clear_cache()
    _, cached = relax_cache.relaxation_design(arm, 8, C.D, opts)
    assert not cached and cache.cache_dir() is None


def test_the_default_cache_folder_is_the_users(monkeypatch, tmp_path) -> None:  # noqa: ANN001
    from optdesign.formats import cache

    monkeypatch.delenv(cache.CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache.cache_dir() == tmp_path / "optdesign"
    for off in ("", "0", "OFF", "none"):
        monkeypatch.setenv(cache.CACHE_ENV, off)
        assert cache.cache_dir() is None


def test_a_background_run_stores_the_tight_bound_for_the_runs_after(arm, tmp_path, monkeypatch) -> None:  # noqa: ANN001
    """The first run below the highest effort starts the tight relaxation (the highest
    effort's settings) in a background process; a later run reports against it: a tighter
    bound, still above the plan, with its smaller KW gap, and the same plan (the search does
    not depend on what the cache holds). Effort 0: its own bound on this arm is looser."""
    from optdesign.formats import cache
    from optdesign.solvers.auto.screened import BOUND_OPTIONS

    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path))
    relax_cache.clear_cache()
    a = optdesign.design(arm, 10, method="auto", seed=0, effort=0)
    assert "relax_tight" not in a.info["sub_methods"]
    assert relax_cache.wait(120)
    tight = relax_cache.cached_relaxation(arm, C.D, BOUND_OPTIONS[-1])
    assert tight is not None and not list(tmp_path.glob("*.building")) and not list(tmp_path.glob("*.job"))
    relax_cache.clear_cache()                     # a new process: only the disk remembers
    b = optdesign.design(arm, 10, method="auto", seed=0, effort=0)
    np.testing.assert_array_equal(a.plan.q, b.plan.q)
    ld = _log_det(arm, b.plan.q)
    assert ld <= b.bounds.log_det_max < a.bounds.log_det_max
    assert b.bounds.log_det_max == tight.bounds_for(10).log_det_max
    assert b.info["sub_methods"]["relax_tight"]["kw_gap"] == tight.kw_gap == b.info["kw_gap"] < a.info["kw_gap"]
    assert b.evaluation.d_efficiency > a.evaluation.d_efficiency
    relax_cache.clear_cache()                     # the highest effort computes its own: no background run
    assert "relax_tight" not in optdesign.design(arm, 10, method="auto", seed=0, effort=3).info["sub_methods"]
    monkeypatch.setenv(cache.CACHE_ENV, "off")    # no cache: nothing runs in the background
    assert relax_cache.start_background(arm, 10, C.D, BOUND_OPTIONS[-1]) is False


def _relaxation(arm):  # noqa: ANN001
    from optdesign.solvers.auto.screened import BOUND_OPTIONS

    return arm, 8, C.D, BOUND_OPTIONS[0]


def test_the_bound_computed_alongside_equals_the_one_computed_here(arm, monkeypatch) -> None:  # noqa: ANN001
    """The forked computation on a spare core gives the in-process relaxation to the last bit;
    without a spare core it is computed when asked; a process that dies is made up for here."""
    relax_cache.clear_cache()
    here, cached = relax_cache.relaxation_design(*_relaxation(arm))
    assert cached is False
    relax_cache.clear_cache()
    monkeypatch.setattr(relax_cache, "_spare_core", lambda: True)
    pending = relax_cache.relaxation_alongside(*_relaxation(arm))
    assert pending.alongside
    got, cached = pending.result()
    assert cached is False and got.bounds_k0 == here.bounds_k0 and got.kw_gap == here.kw_gap
    assert relax_cache.cached_relaxation(arm, C.D, _relaxation(arm)[3]) == got   # kept in memory
    assert not pending.alongside                     # the process is gone once read
    relax_cache.clear_cache()
    monkeypatch.setattr(relax_cache, "_alongside_main", lambda conn, *a: os._exit(3))
    dead = relax_cache.relaxation_alongside(*_relaxation(arm))
    assert dead.result()[0].bounds_k0 == here.bounds_k0
    relax_cache.clear_cache()
    monkeypatch.setattr(relax_cache, "_spare_core", lambda: False)
    later = relax_cache.relaxation_alongside(*_relaxation(arm))
    assert not later.alongside and later.result()[0].bounds_k0 == here.bounds_k0


def test_a_cancelled_computation_leaves_no_process(arm, monkeypatch) -> None:  # noqa: ANN001
    import time

    relax_cache.clear_cache()
    monkeypatch.setattr(relax_cache, "_spare_core", lambda: True)
    monkeypatch.setattr(relax_cache, "_alongside_main", lambda conn, *a: time.sleep(60))
    pending = relax_cache.relaxation_alongside(*_relaxation(arm))
    proc = pending._proc
    assert proc is not None and proc.is_alive()
    t0 = time.perf_counter()
    pending.cancel()
    assert not proc.is_alive() and time.perf_counter() - t0 < 5.0 and not pending.alongside


def test_auto_gives_the_same_plan_with_the_bound_alongside_or_before(arm, monkeypatch) -> None:  # noqa: ANN001
    """The screened search does not read the bound: the plan is the same whether the bound was
    computed beside it, in this process after it, or read from the cache."""
    plans = []
    for spare in (True, False):
        relax_cache.clear_cache()
        monkeypatch.setattr(relax_cache, "_spare_core", lambda spare=spare: spare)
        r = optdesign.design(arm, poses=8, method="auto", seed=5, effort=0)
        assert r.info["sub_methods"]["relax"]["alongside"] is spare
        plans.append((r.plan.q, r.bounds.log_det_max))
    r = optdesign.design(arm, poses=8, method="auto", seed=5, effort=0)
    assert r.info["sub_methods"]["relax"]["cached"] is True
    plans.append((r.plan.q, r.bounds.log_det_max))
    for q, b in plans[1:]:
        np.testing.assert_array_equal(q, plans[0][0])
        assert b == plans[0][1]


def test_a_child_that_never_answers_is_given_up(arm, monkeypatch) -> None:  # noqa: ANN001
    """A forked computation that hangs (a deadlocked child) costs at most the wait limit: the
    relaxation is then computed here, the child is stopped."""
    import time

    relax_cache.clear_cache()
    here, _ = relax_cache.relaxation_design(*_relaxation(arm))
    relax_cache.clear_cache()
    monkeypatch.setattr(relax_cache, "_spare_core", lambda: True)
    monkeypatch.setattr(relax_cache, "_WAIT_S", 0.5)
    monkeypatch.setattr(relax_cache, "_alongside_main", lambda conn, *a: time.sleep(60))
    pending = relax_cache.relaxation_alongside(*_relaxation(arm))
    proc = pending._proc
    got, cached = pending.result()
    assert cached is False and got.bounds_k0 == here.bounds_k0
    assert not proc.is_alive()


def test_under_rule_2_more_effort_searches_more_and_is_never_worse() -> None:
    """Narrow joints (the ladder's paper arm, every range x0.3): after the candidate methods the
    screened stages run from their plans, as many as the effort says; a higher effort repeats
    the lower one's work and adds to it, so its plan is never worse."""
    from optdesign.bench.speed import load_model

    model = load_model("paper-x0.3")
    values, runs = [], []
    for effort in (0, 1, 2):
        r = optdesign.design(model, poses=12, method="auto", criterion="A", seed=0, effort=effort)
        M = C.information_matrix(model.weighted_jacobian(r.plan.q))
        values.append(C.A.value(M, model.param_scales))
        runs.append(r.info["sub_methods"]["screen"]["n_runs"])
    assert runs[0] < runs[1] < runs[2]
    assert values[1] <= values[0] * (1 + 1e-12) and values[2] <= values[1] * (1 + 1e-12)
