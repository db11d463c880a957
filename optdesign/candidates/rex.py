r"""The randomised exchange (REX) for the approximate design over many candidate blocks.

REX (Harman, Filova & Richtarik, JASA 2020; ``od_REX`` of the R package OptimalDesign)
alternates one pass over all candidates -- the sensitivities at the current weights, the KW
gap that certifies the efficiency, and the ``L = ceil(gamma p)`` most sensitive candidates --
with exchanges of weight between pairs: first the "leading boundary exchange" (the least
sensitive support point gives to the most sensitive candidate), then every pair (k of the
support, l of the L), both lists in random order, each moving the weight alpha from k to l
that is optimal along that line. The pass stops at the stated KW gap (the proven
efficiency), so the cost is one O(N r p^2) product per outer iteration plus the pairs.

Blocks of rank r (three rows of a pose) have no closed-form step: with ``U = [B_l; B_k]``,
``D = diag(I_r, -I_r)``, ``G = U N^-1 U^T`` and the eigenvalues lambda_j of ``D G``, moving
alpha changes ``log det N`` by ``sum_j log(1 + alpha lambda_j)`` (D) and ``trace(W N^-1)`` by
``-alpha sum_j q_j / (1 + alpha lambda_j)`` with ``q = diag(V^-1 D U N^-1 W N^-1 U^T V)``
(linear, V the eigenvectors), both concave in alpha to maximise on ``[-w_l, w_k]``: a
safeguarded Newton iteration on the scalar derivative. ``N^-1`` follows every step by the
Woodbury update (recomputed exactly at every pass). The prior's fixed part P enters ``N``.
Screening (D, with or without a prior) is the same as the column generation's (:mod:`.large`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .._threads import with_single_blas_thread
from ..criteria import Criterion
from .certificate import prior_block
from .large import F32_MARGIN, LargeRelax, screen_keep, sensitivities
from .relax import RelaxOutcome, chol_inv, information

__all__ = ["rex", "pair_step", "GAMMA"]

Array = NDArray[np.float64]
Index = NDArray[np.int64]

#: ``L = ceil(GAMMA p)`` most sensitive candidates per pass (od_REX's default gamma).
GAMMA = 4.0
#: Weights below this are off the support (od_REX's ``del``).
DEL = 1e-14
#: Newton steps at most on the scalar step, and its relative tolerance.
STEP_ITERS, STEP_TOL = 30, 1e-12
#: Eigenvalues of a pair's G below this fraction of its largest are off its range.
RANK_REL = 1e-13


def _slope(alpha: float, lam: list[float], q: list[float] | None) -> tuple[float, float]:
    """First and second derivative in alpha of the gain along the pair's line (plain floats:
    2r numbers, where numpy's call overhead was most of a pair's cost)."""
    g1 = g2 = 0.0
    if q is None:                                    # D: sum log(1 + alpha lam)
        for lj in lam:
            x = lj / max(1.0 + alpha * lj, 1e-300)
            g1 += x
            g2 -= x * x
        return g1, g2
    for lj, qj in zip(lam, q):                       # linear: alpha sum q / (1 + alpha lam)
        d = max(1.0 + alpha * lj, 1e-300)
        x = qj / (d * d)
        g1 += x
        g2 -= 2.0 * x * lj / d
    return g1, g2


def pair_step(lam: Array, q: Array | None, lo: float, hi: float) -> float:
    """The maximiser on ``[lo, hi]`` (``lo <= 0 <= hi``) of the concave gain of a pair.

    ``lam``: eigenvalues of ``D G``; ``q``: the linear criterion's weights (None for D).
    The derivative is decreasing: a bracket ``[a, b]`` with ``g'(a) > 0 > g'(b)`` is kept
    and Newton steps that leave it are replaced by bisection.
    """
    # The interval's ends where 1 + alpha lam = 0 (a singular information) are not reached.
    lam_l = [float(x) for x in lam]
    ql = None if q is None else [float(x) for x in q]
    for lj in lam_l:
        if lj > 0:
            lo = max(lo, -(1.0 - 1e-12) / lj)
        elif lj < 0:
            hi = min(hi, -(1.0 - 1e-12) / lj)
    if hi - lo <= 0:
        return 0.0
    g_hi = _slope(hi, lam_l, ql)[0]
    if g_hi >= 0:
        return hi
    g_lo = _slope(lo, lam_l, ql)[0]
    if g_lo <= 0:
        return lo
    a, b, x = lo, hi, min(max(0.0, lo), hi)
    for _ in range(STEP_ITERS):
        g1, g2 = _slope(x, lam_l, ql)
        if g1 > 0:
            a = x
        else:
            b = x
        nx = x - g1 / g2 if g2 < 0 else 0.5 * (a + b)
        if not a < nx < b:
            nx = 0.5 * (a + b)
        if abs(nx - x) <= STEP_TOL * max(b - a, abs(x), 1e-300) or b - a <= STEP_TOL * (hi - lo):
            return nx
        x = nx
    return x


def _exchange(Bu: Array, wu: Array, Ni: Array, Wm: Array | None, pairs: list[tuple[int, int]],
              nullifying_only: bool) -> Array:
    """Pair exchanges on the small set ``Bu`` (its weights ``wu``, ``N^-1``: ``Ni``), in place.

    ``nullifying_only``: apply only the steps that empty one of the two (od_REX version 1
    after a nullifying leading step). Returns the final ``N^-1``.
    """
    r = Bu.shape[1]
    sign = np.concatenate([np.ones(r), -np.ones(r)])
    for k, l in pairs:
        if k == l or (wu[k] <= 0.0 and wu[l] <= 0.0):    # nothing to move between them
            continue
        U = np.concatenate([Bu[l], Bu[k]])                    # (2r, p)
        Y = U @ Ni
        G = Y @ U.T
        DG = sign[:, None] * G
        # D G = D C C^T has the eigenvalues of the symmetric C^T D C (G = C C^T, its range).
        gam, Vg = np.linalg.eigh(G)
        on = gam > RANK_REL * max(float(gam[-1]), 1e-300)
        root = np.sqrt(gam[on])
        Cm = Vg[:, on] * root
        lam, E = np.linalg.eigh(Cm.T @ (sign[:, None] * Cm))
        q = None
        if Wm is not None:
            # The range of Q = Y W Y^T is G's: Q = C Qt C^T, and the gain's weights are
            # q_j = lam_j (E^T Qt E)_jj.
            Cp = Vg[:, on] / root
            Qt = Cp.T @ (Y @ Wm @ Y.T) @ Cp
            q = lam * np.einsum("ij,ik,kj->j", E, Qt, E)
        alpha = pair_step(lam, q, -wu[l], wu[k])
        if alpha == 0.0:
            continue
        wk, wl = wu[k] - alpha, wu[l] + alpha
        if nullifying_only and wk >= DEL and wl >= DEL:
            continue
        wu[k], wu[l] = max(wk, 0.0), max(wl, 0.0)
        # Woodbury: (N + U^T (alpha D) U)^-1 = N^-1 - Y^T (I + alpha D G)^-1 (alpha D) Y.
        S = np.linalg.solve(np.eye(2 * r) + alpha * DG, (alpha * sign)[:, None] * Y)
        Ni = Ni - Y.T @ S
    return 0.5 * (Ni + Ni.T)


def _linear_weight(crit: Criterion, scales: Array, p: int) -> Array | None:
    if crit.name == "D":
        return None
    W = getattr(crit, "weight")(scales)
    return np.asarray(W, dtype=float)


# long: the outer REX loop (pass, certificate, screening, leading step, pair sweep) reads as one
@with_single_blas_thread
def rex(B: Array, c: float, crit: Criterion, scales: Array, tol: float, max_iter: int,
        T: Index, wT: Array, prior_k: Array | None = None,
        B32: NDArray[np.float32] | None = None, gamma: float = GAMMA,
        rng: np.random.Generator | None = None) -> LargeRelax:
    """The approximate design over all N candidate blocks of B (caller's units, times ``c``).

    Same inputs and outcome as :func:`.large.relax_large`: ``T``, ``wT`` the first weights
    (a subsample's relaxation), ``tol`` the KW gap to reach, ``max_iter`` the cap on passes;
    ``LargeRelax.rounds`` counts the passes and ``relax.iterations`` the pair steps.
    """
    N, r, p = B.shape
    rng = np.random.default_rng(0) if rng is None else rng
    Bs = B if B32 is None else B32
    Wm = _linear_weight(crit, scales, p)
    screen = crit.name == "D"
    w = np.zeros(N)
    w[T] = np.asarray(wT, dtype=float) / float(np.sum(wT))
    alive = np.arange(N)
    L = min(N, int(np.ceil(gamma * p)))
    sens = np.full(N, -np.inf, dtype=np.float32)
    steps, dropped, it, gap, val, smax = 0, 0, 0, np.inf, np.nan, np.inf
    converged = False
    while True:
        supp = np.flatnonzero(w > DEL)
        Bsupp = c * B[supp]
        Nm = information(Bsupp, w[supp], prior_k)
        Li = chol_inv(Nm)
        if Li is None:
            break
        val = crit.value(Nm, scales)
        t0 = 0.0 if prior_k is None else float(crit.sensitivity(prior_block(prior_k)[None], Li, scales)[0])
        F = crit._sensitivity_factor(Li, scales)
        s = sensitivities(Bs, c, F, alive)
        near = alive[s >= float(s.max()) * (1.0 - F32_MARGIN)]
        X = (c * B[near]).reshape(-1, p) @ F
        smax = float(np.einsum("ij,ij->i", X, X).reshape(near.size, -1).sum(axis=1).max()) + t0
        gap = crit.kw_gap(val, smax, p)
        sens[:] = -np.inf
        sens[alive] = s
        if gap <= tol or it >= max_iter:
            converged = gap <= 10 * max(tol, 1e-12)
            break
        it += 1
        if screen:
            keep = screen_keep(s, smax, p, t0)
            keep[np.searchsorted(alive, supp)] = True
            dropped += int(alive.size - keep.sum())
            alive, s = alive[keep], s[keep]
        top = alive[np.argpartition(-s, min(L, s.size - 1))[:L]]
        U = np.union1d(supp, top)
        Bu, wu = c * B[U], w[U].copy()
        su = sens[U].astype(float)
        iu = np.searchsorted(U, supp)
        kb = int(iu[np.argmin(su[iu])])
        lb = int(np.searchsorted(U, top[np.argmax(sens[top])]))
        Ni = Li.T @ Li
        Ni = _exchange(Bu, wu, Ni, Wm, [(kb, lb)], False)
        nullified = wu[kb] < DEL
        ks = rng.permutation(iu)
        ls = rng.permutation(np.searchsorted(U, top))
        pairs = [(int(k), int(l)) for l in ls for k in ks]
        _exchange(Bu, wu, Ni, Wm, pairs, nullified)
        steps += 1 + len(pairs)
        w[U] = np.where(wu < DEL, 0.0, wu)
        w /= w.sum()
    out = RelaxOutcome(w, float(val), float(smax), float(gap), steps, bool(converged))
    return LargeRelax(out, sens, dropped, it)
