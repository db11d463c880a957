"""The chunked pipeline on many candidates: screening, the relaxation's value, never worse on a superset.

The large-N path normally starts above 50 000 candidates; here its thresholds are lowered
(``LARGE_N``, ``SUBSAMPLE``) so that it runs on a few thousand, against independent truths:
cvxpy + Clarabel's relaxation, the full-N relaxation's support, and the subsample's own design.
"""

from __future__ import annotations

import numpy as np
import pytest

import optdesign
from optdesign import criteria as C
from optdesign.candidates import large as lg
from optdesign.candidates import relax as rx
from optdesign.candidates import scaling


@pytest.fixture(scope="module")
def ur5_blocks() -> np.ndarray:
    m = optdesign.load_example("ur5")
    return m.weighted_jacobian(m.random_poses(6000, np.random.default_rng(3)))


@pytest.fixture()
def small_thresholds(monkeypatch):
    monkeypatch.setattr(lg, "LARGE_N", 2500)
    monkeypatch.setattr(lg, "SUBSAMPLE", 800)
    monkeypatch.setattr(lg, "ADD", 400)
    monkeypatch.setattr(lg, "CHUNK", 700)          # several chunks per pass


def _multiplicative(B: np.ndarray, iters: int) -> np.ndarray:
    """Titterington's multiplicative algorithm: weights of every quality (independent of relax)."""
    w = np.full(B.shape[0], 1.0 / B.shape[0])
    for _ in range(iters):
        Mi = np.linalg.inv(np.einsum("k,kri,krj->ij", w, B, B))
        w = w * np.einsum("kri,ij,krj->k", B, Mi, B)
        w /= w.sum()
    return w


def test_screening_never_drops_a_support_point_of_the_optimum(ur5_blocks) -> None:
    Bn, _ = scaling.normalise(ur5_blocks[:3000])
    p = Bn.shape[2]
    opt = rx.relax(Bn, C.D, tol=1e-10)
    support = np.flatnonzero(opt.weights > 1e-6 * opt.weights.max())
    dropped_any = False
    weights = [_multiplicative(Bn, it) for it in (3, 40)]
    weights += [rx.relax(Bn, C.D, tol=tol, max_iter=it).weights for tol, it in ((1e-1, 30), (1e-2, 60), (1e-3, 2000))]
    for w in weights:
        Mi = np.linalg.inv(np.einsum("k,kri,krj->ij", w, Bn, Bn))
        d = np.einsum("kri,ij,krj->k", Bn, Mi, Bn)
        H = lg.screen_threshold(d.max(), p)
        assert 0 <= H < p
        # Every point of the optimal support keeps d_i(w) >= H(eps), whatever the w.
        assert d[support].min() >= H
        dropped_any |= bool(np.any(d < H))
    assert dropped_any                      # the test is not vacuous: the bound does drop points
    assert lg.screen_threshold(p, p) == pytest.approx(p)
    assert lg.screen_threshold(p - 1.0, p) == pytest.approx(p)


def test_screening_under_a_prior_never_drops_a_support_point(ur5_blocks, small_thresholds) -> None:
    # With a prior P (here the information of 8 other poses, per new pose of k = 10) the
    # threshold is H(eps) - trace(N^-1 P); the optimal support comes from Clarabel's solve
    # of max log det(P + M(w)), independent of the Newton code.
    Bn, sc = scaling.normalise(ur5_blocks[:400])
    p = Bn.shape[2]
    P = sc.information(C.information_matrix(ur5_blocks[3000:3008])) / 10.0
    cv = rx.relax_cvxpy(Bn, C.D, prior=P)
    support = np.flatnonzero(cv.weights > 1e-4 * cv.weights.max())
    dropped_any = False
    weights = [_multiplicative(Bn, it) for it in (3, 40)]
    weights += [rx.relax(Bn, C.D, tol=tol, max_iter=it, prior=P).weights
                for tol, it in ((1e-1, 30), (1e-2, 60), (1e-4, 2000))]
    for w in weights:
        Ni = np.linalg.inv(P + np.einsum("k,kri,krj->ij", w, Bn, Bn))
        d = np.einsum("kri,ij,krj->k", Bn, Ni, Bn)
        t0 = float(np.trace(Ni @ P))
        H = lg.screen_threshold(d.max() + t0, p, t0)
        assert d[support].min() >= H
        dropped_any |= bool(np.any(d < H))
        # Without the prior's term the threshold would be higher: the prior makes it looser.
        assert H <= lg.screen_threshold(d.max() + t0, p)
    assert dropped_any
    # The chunked relaxation with the prior screens, and reaches Clarabel's optimum.
    T = np.arange(150)
    w0 = rx.relax(Bn[T], C.D, tol=1e-3, prior=P).weights
    lr = lg.relax_large(ur5_blocks[:400], sc.c, C.D, np.ones(p), 1e-7, 4000, T, w0, prior_k=P)
    assert lr.dropped > 0 and lr.relax.gap <= 1e-7
    assert lr.relax.value == pytest.approx(cv.value, abs=1e-5)


def test_large_relaxation_matches_the_full_one_and_clarabel(ur5_blocks, small_thresholds) -> None:
    B = ur5_blocks[:3000]
    Bn, sc = scaling.normalise(B)
    c = sc.c
    T = np.sort(np.random.default_rng(0).choice(3000, 300, replace=False))
    w0 = rx.relax(Bn[T], C.D, tol=1e-7).weights
    dropped = []
    for tol in (1e-7, 1e-4):
        lr = lg.relax_large(B, c, C.D, np.ones(25), tol, 4000, T, w0)
        full = rx.relax(Bn, C.D, tol=1e-10)
        assert lr.relax.gap <= tol and lr.relax.converged
        # The certificate over the kept candidates bounds the full optimum, and the value is
        # within the stated gap of it (D: value <= opt <= value + p log(1 + gap)).
        assert lr.relax.value <= full.value + 1e-9
        assert lr.relax.value >= full.value - 25 * np.log1p(tol) - 1e-9
        assert np.all(np.isfinite(lr.sens[full.weights > 1e-6 * full.weights.max()]))
        dropped.append(lr.dropped)
    assert max(dropped) > 0                 # the screening did drop candidates at tol 1e-7
    cv = rx.relax_cvxpy(Bn[:800], C.D)
    lr = lg.relax_large(B[:800], c, C.D, np.ones(25), 1e-7, 4000, T[T < 800], w0[T < 800] / w0[T < 800].sum())
    assert lr.relax.value == pytest.approx(cv.value, abs=1e-5)


@pytest.mark.parametrize("crit", ["D", "A"])
def test_select_on_many_candidates_agrees_with_the_ordinary_pipeline(ur5_blocks, small_thresholds,
                                                                     crit) -> None:
    B = ur5_blocks[:4000]
    big = optdesign.select(B, 20, crit, seed=0)
    assert big.info["subsample"].size == 800          # the large path ran
    lg_n = lg.LARGE_N
    lg.LARGE_N = 10 ** 9
    try:
        ref = optdesign.select(B, 20, crit, seed=0)
    finally:
        lg.LARGE_N = lg_n
    assert "subsample" not in ref.info
    # The same relaxation optimum (to the KW gap), hence the same bound to ~p * tol.
    key = "log_det_max" if crit == "D" else "a_min"
    b_big, b_ref = getattr(big.bounds, key), getattr(ref.bounds, key)
    if crit == "D":
        assert abs(b_big - b_ref) < 25 * 1e-6
    else:
        assert b_big == pytest.approx(b_ref, rel=1e-5)
    assert big.status in ("converged", "optimal") and big.info["relax_gap"] <= 1e-7
    assert big.efficiency > 0.9
    M = C.information_matrix(B[big.indices])
    assert big.value == pytest.approx(C.log_det(M) if crit == "D" else C.a_value(M, np.ones(25)), rel=1e-12)


@pytest.mark.parametrize("crit", ["D", "A"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_never_worse_than_on_the_nested_subsample(ur5_blocks, small_thresholds, crit, seed) -> None:
    # N1 = the subsample (a subset of N2, reported in info): select on N2 is never worse than
    # select on N1 with the same seed, for every seed, size and criterion -- by construction
    # (N1's design is refined over N2's pool), and checked here against the public call.
    sign = 1.0 if crit == "D" else -1.0
    for n2 in (3000, 6000):
        B2 = ur5_blocks[:n2]
        big = optdesign.select(B2, 16, crit, seed=seed)
        n1 = big.info["subsample"].size
        assert np.array_equal(big.info["subsample"], np.arange(n1))     # a prefix
        sub = optdesign.select(B2[:n1], 16, crit, seed=seed)
        assert big.info["subsample_value"] == sub.value
        assert sign * (big.value - sub.value) >= 0


def test_never_worse_than_a_prefix_two_levels_down(ur5_blocks, monkeypatch) -> None:
    # 6000 -> its first 600 (the large path again) -> its first 300 (the ordinary one): the
    # values never drop along the ladder of nested prefixes.
    monkeypatch.setattr(lg, "LARGE_N", 500)
    monkeypatch.setattr(lg, "SUBSAMPLE", 300)
    monkeypatch.setattr(lg, "ADD", 200)
    vals = [optdesign.select(ur5_blocks[:n], 14, "D", seed=4).value for n in (300, 600, 6000)]
    assert vals[0] <= vals[1] <= vals[2]
    top = optdesign.select(ur5_blocks, 14, "D", seed=4)
    assert top.info["subsample"].size == 600 and top.info["subsample_value"] == vals[1]


def test_fingerprint_sees_one_changed_entry(ur5_blocks) -> None:
    B = ur5_blocks[:2000].copy()
    f0 = lg.fingerprint(B)
    B[1234, 1, 7] += 1e-9 * abs(B[1234, 1, 7]) + 1e-300
    assert lg.fingerprint(B) != f0
    assert lg.information_sum(B) == pytest.approx(C.information_matrix(B), rel=1e-12)
