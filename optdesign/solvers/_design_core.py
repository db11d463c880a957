"""Numerics of candidate-based design on generic blocks (no robot model inside).

A *block* ``B_i`` (r, p) is the weighted Jacobian (or regressor rows) of
candidate i; ``A_i = B_i^T B_i`` its information. Everything here works on an
(N, r, p) array of blocks:

* :func:`relax` -- the approximate design: weights ``w >= 0``, ``sum w = 1``,
  maximising ``log det M(w)`` (D) or minimising ``trace(S M(w)^-1 S)`` (A),
  ``M(w) = sum_i w_i A_i``. A barrier Newton method on an active set of
  candidates with column generation over all of them (pure numpy; scales to
  10^5 candidates and more) or cvxpy + Clarabel (:func:`relax_cvxpy`).
* :func:`sensitivity` and :func:`kw_bounds` -- the Kiefer-Wolfowitz
  equivalence bounds, valid from *any* weights ``w``:

  - D: with ``d_i(w) = trace(M(w)^-1 A_i)`` (``sum_i w_i d_i = p``), every
    approximate design w' has ``det(M(w)^-1 M(w'))^(1/p) <= trace(M(w)^-1
    M(w'))/p = sum_i w'_i d_i / p <= max_i d_i / p`` (AM-GM), so
    ``log det M(w') <= log det M(w) + p log(max d / p)``; at the optimum
    ``max d = p`` and the bound is tight.
  - A: with ``g_i(w) = trace(M^-1 S^2 M^-1 A_i)`` (``sum_i w_i g_i =
    phi_A(w) = trace(S M^-1 S)``), Cauchy-Schwarz on ``<N^1/2 M^-1 S,
    N^-1/2 S>_F`` (N = M(w')) gives ``phi_A(w)^2 <= (sum_i w'_i g_i)
    phi_A(w') <= max g * phi_A(w')``, so ``phi_A(w') >= phi_A(w)^2 / max g``;
    at the optimum ``max g = phi_A`` and the bound is tight.

  An exact design of k candidates (repeats allowed) is k times an approximate
  one, so ``log det M <= p log k + log det M(w) + p log(max d / p)`` and
  ``trace(S M^-1 S) >= phi_A(w)^2 / (k max g)``.
* :func:`efficient_rounding` -- Pukelsheim-Rieder rounding of weights to k counts.
* :func:`exchange` -- Fedorov exchange for exact k-point designs (distinct
  candidates), every swap scored with rank-2r updates (matrix determinant
  lemma for D, Sherman-Morrison-Woodbury for A), vectorised over all
  (removed, added) pairs, from several seeded greedy/random starts.

Internally the blocks are rescaled (:func:`normalise`) so that the uniform
design has ``trace M = p``; log det and A-values are converted back to the
caller's units by the public functions in :mod:`optdesign.select`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .. import criteria as C

__all__ = ["single_blas_thread", "with_single_blas_thread", "normalise", "sensitivity", "criterion_value", "relax", "relax_cvxpy", "RelaxOutcome",
           "kw_bounds", "efficient_rounding", "exchange", "ExchangeOutcome", "greedy",
           "swap_scores"]

Array = NDArray[np.float64]


# -- threads: one BLAS thread for block numerics (see optdesign._threads) ----------------------
from .._threads import single_blas_thread, with_single_blas_thread  # noqa: E402


# -- small helpers --------------------------------------------------------------------------------
def normalise(blocks: Array) -> tuple[Array, float]:
    """``(c * blocks, c)`` with c chosen so that the uniform design has ``trace M = p``.

    Information entries of weighted Jacobians are ~1/sigma^2 (1e8 for 0.1 mm);
    rescaling keeps ridges, tolerances and the conic solver well conditioned.
    """
    p = blocks.shape[2]
    mean_tr = float(np.einsum("kri,kri->", blocks, blocks)) / blocks.shape[0]
    c = float(np.sqrt(p / mean_tr)) if mean_tr > 0 else 1.0
    return blocks * c, c


def _chol_inv(M: Array) -> Array | None:
    """``L^-1`` for ``M = L L^T`` (None when M is not numerically positive definite)."""
    L = C._cholesky(M)
    if L is None:
        return None
    return C._tri_inv(L)


def criterion_value(M: Array, criterion: str, scales: Array) -> float:
    """log det M (D) or trace(S M^-1 S) (A), via :mod:`optdesign.criteria`."""
    return C.log_det(M) if criterion == "D" else C.a_value(M, scales)


def sensitivity(blocks: Array, Minv_factor: Array, criterion: str, scales: Array,
                chunk: int = 20000) -> Array:
    """The KW sensitivity of every block: ``d_i`` (D) or ``g_i`` (A), shape (N,).

    Parameters
    ----------
    blocks : (N, r, p)
    Minv_factor : (p, p)
        ``L^-1`` with ``M = L L^T``.
    """
    N, r, p = blocks.shape
    if criterion == "D":
        T = Minv_factor.T                                     # d_i = ||B_i L^-T||_F^2
    else:
        T = (Minv_factor.T @ Minv_factor) * scales[None, :]   # g_i = ||B_i M^-1 S||_F^2
    out = np.empty(N)
    for s in range(0, N, chunk):
        X = blocks[s:s + chunk].reshape(-1, p) @ T
        out[s:s + chunk] = np.einsum("ij,ij->i", X, X).reshape(-1, r).sum(axis=1)
    return out


# -- relaxation -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class RelaxOutcome:
    """An approximate design on normalised blocks.

    Attributes
    ----------
    weights : (N,)
        ``w >= 0``, ``sum w = 1``.
    value : float
        Criterion of ``M(w)`` (normalised units): log det (D) or A-value.
    sens_max : float
        ``max_i d_i(w)`` (D) or ``max_i g_i(w)`` (A) over the blocks given.
    gap : float
        KW efficiency gap: ``max d / p - 1`` (D) or ``max g / phi_A - 1`` (A); 0 at the optimum.
    iterations : int
        Newton steps (numpy) or solver iterations (cvxpy).
    converged : bool
        The KW gap is within ``10 tol`` (numpy) or the solver reports optimal (cvxpy).
    """

    weights: Array
    value: float
    sens_max: float
    gap: float
    iterations: int
    converged: bool


def _information(blocks: Array, w: Array) -> Array:
    return C.information_matrix(blocks, w)


def _gap(blocks: Array, w: Array, criterion: str, scales: Array) -> tuple[float, float, float]:
    """(value, sens_max, gap) of weights w over all blocks."""
    M = _information(blocks, w)
    Li = _chol_inv(M)
    if Li is None:
        return (-np.inf if criterion == "D" else np.inf), np.inf, np.inf
    s = sensitivity(blocks, Li, criterion, scales)
    val = criterion_value(M, criterion, scales)
    ref = blocks.shape[2] if criterion == "D" else val
    return val, float(s.max()), float(s.max() / ref - 1.0)


def _newton_barrier(B: Array, w0: Array, criterion: str, scales: Array, tol: float,
                    mu0: float, max_iter: int) -> tuple[Array, int]:
    """Minimise ``f(w) - mu sum log w`` on the simplex, mu -> 0 (a path-following barrier method).

    ``f = -log det M(w)`` (D) or ``trace(S M^-1 S) / phi_A(w0)`` (A). Each Newton
    step solves the equality-constrained system with the exact Hessian:
    D: ``H_ij = ||B_i M^-1 B_j^T||_F^2``; A: ``H_ij = 2 <B_i M^-1 B_j^T, B_i W B_j^T>_F``
    with ``W = M^-1 S^2 M^-1``. The barrier gap ``a * mu`` bounds ``f(w_mu) - f*``.
    """
    from scipy.linalg import cho_factor, cho_solve

    a, r, p = B.shape
    w = np.maximum(np.asarray(w0, dtype=float), 1e-12)
    w /= w.sum()
    Bf = B.reshape(a * r, p)
    fscale = 1.0
    if criterion == "A":
        fscale = 1.0 / C.a_value(_information(B, w), scales)

    def f_val(w_: Array) -> float:
        M = _information(B, w_)
        if criterion == "D":
            ld = C.log_det(M)
            return np.inf if not np.isfinite(ld) else -ld
        return fscale * C.a_value(M, scales)

    mu = mu0
    it = 0
    while it < max_iter:
        M = _information(B, w)
        Li = _chol_inv(M)
        if Li is None:  # only for degenerate blocks: a barrier iterate has w > 0
            break
        # The Hessian as one (a, p^2) x (p^2, a) product: ||B_i M^-1 B_j^T||_F^2 =
        # trace(M^-1 A_i M^-1 A_j) = <L^-1 A_i L^-T, L^-1 A_j L^-T>_F, four times faster
        # than forming the (a r, a r) matrix of all B_i M^-1 B_j^T and reducing it.
        X = Bf @ Li.T
        X3 = X.reshape(a, r, p)
        if criterion == "D":
            sens = np.einsum("ij,ij->i", X, X).reshape(a, r).sum(axis=1)
            grad = -sens
            Cv = np.matmul(X3.transpose(0, 2, 1), X3).reshape(a, p * p)   # L^-1 A_i L^-T
            H = Cv @ Cv.T
            ref = float(p)
        else:
            Minv = Li.T @ Li
            Y = Bf @ (Minv * scales[None, :])                 # rows of B M^-1 S
            sens = fscale * np.einsum("ij,ij->i", Y, Y).reshape(a, r).sum(axis=1)
            grad = -sens
            # <B_i M^-1 B_j^T, B_i W B_j^T>_F = trace(A_i M^-1 A_j W) = sum_kl (A_i M^-1)_kl (W A_j)_kl.
            B3 = B
            Pv = np.matmul(B3.transpose(0, 2, 1), B3 @ Minv).reshape(a, p * p)        # A_i M^-1
            Wm = Minv @ (scales[:, None] ** 2 * Minv)
            Qv = np.matmul((B3 @ Wm).transpose(0, 2, 1), B3).reshape(a, p * p)        # W A_j
            H = 2.0 * fscale * (Pv @ Qv.T)
            H = 0.5 * (H + H.T)
            ref = float(sens @ w)                             # = f(w)
        gF = grad - mu / w
        Kmat = H + np.diag(mu / w ** 2)
        rhs = np.stack([-gF, np.ones(a)], axis=1)
        try:
            sol = cho_solve(cho_factor(Kmat, lower=True, check_finite=False), rhs, check_finite=False)
        except np.linalg.LinAlgError:
            sol = np.linalg.lstsq(Kmat, rhs, rcond=None)[0]
        x, y = sol[:, 0], sol[:, 1]
        step = x - (x.sum() / y.sum()) * y
        dec = float(-gF @ step)                                # Newton decrement squared
        it += 1
        if dec <= 0.5 * mu:
            # Centred: on the central path max sens <= ref + a mu, so the KW gap is <= a mu / ref.
            if a * mu <= tol * ref:
                break
            mu *= 0.05
            continue
        neg = step < 0
        tmax = float(np.min(-w[neg] / step[neg])) if neg.any() else np.inf
        t = min(1.0, 0.99 * tmax)
        F0 = f_val(w) - mu * float(np.sum(np.log(w)))
        slope = float(gF @ step)
        while t > 1e-14:
            wn = w + t * step
            Fn = f_val(wn) - mu * float(np.sum(np.log(wn)))
            if Fn <= F0 + 0.25 * t * slope:
                break
            t *= 0.5
        else:
            mu *= 0.05
            continue
        w = wn / wn.sum()
    return w, it


@with_single_blas_thread
def relax(blocks: Array, criterion: str = "D", scales: Array | None = None, tol: float = 1e-9,
          max_iter: int = 2000, w0: Array | None = None, active_max: int | None = None,
          max_rounds: int = 30) -> RelaxOutcome:
    """The approximate D- or A-optimal design over the candidate blocks (numpy only).

    Column generation: a barrier Newton method solves the problem restricted
    to an active set of at most ``active_max`` candidates; the sensitivity of
    *all* candidates is then computed in one batched product and the most
    violating ones (``d_i > p``, resp. ``g_i > phi_A``) join the active set,
    until the KW gap over all candidates is below ``tol``. Cost per round:
    O(N r p^2) for the check plus the small Newton solve (10^5 candidates of
    the 6-link planar arm, p = 12: a few seconds; see benchmarks/bench_select.py).

    Parameters
    ----------
    blocks : (N, r, p)
        Normalised blocks (see :func:`normalise`).
    criterion : {"D", "A"}
    scales : (p,), optional
        ``S = diag(scales)`` of the A-criterion (ones by default).
    tol : float
        Target KW gap (``max d / p - 1`` or ``max g / phi_A - 1``).
    max_iter : int
        Cap on the total number of Newton steps.
    w0 : (N,), optional
        Warm start (weights; zeros allowed).
    active_max : int, optional
        Largest active set; by default it starts at ``max(150, 3p)`` and doubles
        while the support fills it, up to ``max(300, p(p+1)/2 + max(4p, 50))``.

    Returns
    -------
    RelaxOutcome
    """
    N, r, p = blocks.shape
    scales = np.ones(p) if scales is None else np.asarray(scales, dtype=float)
    ref_add = max(4 * p, 50)
    # The Newton step costs O(a^2 r^2 p) for an active set of a candidates: start small and
    # double when the support fills it, up to the largest possible support (Caratheodory:
    # p(p+1)/2 points) plus room for new columns.
    cap = max(300, p * (p + 1) // 2 + ref_add) if active_max is None else active_max
    active_max = min(cap, max(150, 3 * p)) if active_max is None else active_max
    if w0 is None:
        # A few multiplicative steps on all candidates pick a sensible first active set.
        w = np.full(N, 1.0 / N)
        for _ in range(10 if N > active_max else 0):
            M = _information(blocks, w)
            Li = _chol_inv(M)
            if Li is None:
                break
            s = sensitivity(blocks, Li, criterion, scales)
            w = w * (s if criterion == "D" else np.sqrt(s))
            w /= w.sum()
    else:
        w = np.asarray(w0, dtype=float).copy()
    if N <= active_max:
        active = np.arange(N)
    else:
        M = _information(blocks, w)
        Li = _chol_inv(M)
        s = sensitivity(blocks, Li, criterion, scales) if Li is not None else np.zeros(N)
        top_w = np.argsort(-w)[: active_max // 2]
        top_s = np.argsort(-s)[: active_max]
        active = np.unique(np.concatenate([top_w, np.setdiff1d(top_s, top_w)[: active_max - top_w.size]]))
    iters = 0
    # A warm start (the previous box round's optimum plus new columns) is near the central
    # path already: start the barrier lower, as column generation rounds do.
    mu0 = (1e-3 if w0 is not None else 0.1) / max(active.size, 1)
    wa = w[active] if w0 is not None and w[active].sum() > 0 else np.full(active.size, 1.0 / active.size)
    val, smax, gap = np.nan, np.inf, np.inf
    w_full = np.zeros(N)
    best_gap, stall = np.inf, 0
    for _ in range(max_rounds):
        wa = np.maximum(wa, 1e-3 / active.size)
        wa, it = _newton_barrier(blocks[active], wa, criterion, scales, tol * 0.5, mu0,
                                 max(max_iter - iters, 1))
        iters += it
        w_full = np.zeros(N)
        w_full[active] = wa
        M = _information(blocks, w_full)
        Li = _chol_inv(M)
        if Li is None:
            break
        s = sensitivity(blocks, Li, criterion, scales)
        val = criterion_value(M, criterion, scales)
        ref = p if criterion == "D" else val
        smax = float(s.max())
        gap = smax / ref - 1.0
        if gap <= tol or iters >= max_iter or N == active.size:
            break
        # On a large optimal face (e.g. when Hadamard's bound is attainable) the columns can
        # cycle near the optimum: stop after 3 rounds without halving the best gap.
        if gap < 0.5 * best_gap:
            best_gap, stall = gap, 0
        else:
            stall += 1
            if stall >= 3:
                break
        viol = np.flatnonzero(s > ref * (1 + tol))
        viol = viol[np.argsort(-s[viol])][:ref_add]
        viol = np.setdiff1d(viol, active)
        if viol.size == 0:
            break
        # Keep the support (w clearly > 0), drop the rest when the active set is full.
        support = int(np.sum(wa > 1e-6 * wa.max()))
        if support > 0.6 * active_max and active_max < cap:
            active_max = min(cap, 2 * active_max)
        keep = active
        if active.size + viol.size > active_max:
            order = np.argsort(-wa)[: max(active_max - viol.size, 1)]
            keep = active[order[wa[order] > 1e-6 * wa.max()]]
        keep_w = w_full[keep]
        active = np.concatenate([keep, viol])
        wa = np.concatenate([keep_w, np.full(viol.size, 1.0 / active.size)])
        wa /= wa.sum()
        mu0 = 1e-4 / active.size
    # The barrier leaves ~mu / (p - d_i) on non-support points: clip them for a clean
    # support, unless that loosens the KW gap beyond tol.
    val, smax, gap = _gap(blocks, w_full, criterion, scales)
    clipped = np.where(w_full < 1e-7 * w_full.max(), 0.0, w_full)
    clipped /= clipped.sum()
    c_val, c_smax, c_gap = _gap(blocks, clipped, criterion, scales)
    if c_gap <= max(tol, gap):
        w_full, val, smax, gap = clipped, c_val, c_smax, c_gap
    return RelaxOutcome(w_full, val, smax, gap, iters, bool(gap <= max(tol, 1e-12) * 10))


@with_single_blas_thread
def relax_cvxpy(blocks: Array, criterion: str = "D", scales: Array | None = None,
                solver: str = "CLARABEL") -> RelaxOutcome:
    """The approximate design by conic programming (cvxpy + Clarabel).

    D: ``maximise log_det(M(w))``; A: ``minimise tr_inv(S^-1 M(w) S^-1)``
    (= ``trace(S M^-1 S)``), both with ``w >= 0, sum w = 1``. cvxpy is imported here.
    """
    import cvxpy as cp

    N, r, p = blocks.shape
    scales = np.ones(p) if scales is None else np.asarray(scales, dtype=float)
    A = np.einsum("kri,krj->kij", blocks, blocks)
    if criterion == "A":
        A = A / scales[None, :, None] / scales[None, None, :]
    w = cp.Variable(N, nonneg=True)
    Aflat = A.reshape(N, p * p)
    Mexpr = cp.reshape(Aflat.T @ w, (p, p), order="C")
    Mexpr = (Mexpr + Mexpr.T) / 2
    obj = cp.Maximize(cp.log_det(Mexpr)) if criterion == "D" else cp.Minimize(cp.tr_inv(Mexpr))
    prob = cp.Problem(obj, [cp.sum(w) == 1])
    prob.solve(solver=solver)
    wv = np.maximum(np.asarray(w.value, dtype=float).ravel(), 0.0)
    wv /= wv.sum()
    val, smax, gap = _gap(blocks, wv, criterion, scales)
    iters = int(getattr(prob.solver_stats, "num_iters", 0) or 0)
    return RelaxOutcome(wv, val, smax, gap, iters, prob.status == "optimal")


def kw_bounds(value_D: float, smax_D: float, value_A: float, smax_A: float, p: int,
              k: int) -> tuple[float, float]:
    """KW bounds for exact k-point designs from the figures of one approximate design w.

    Returns ``(log_det_max, a_min)``: ``p log k + log det M(w) + p log(max(max d, p) / p)``
    and ``phi_A(w)^2 / (k max g)`` (see the module docstring). Valid for any w.
    """
    ld = p * np.log(k) + value_D + p * np.log(max(smax_D, p) / p) if np.isfinite(value_D) else np.inf
    a = value_A ** 2 / (k * max(smax_A, value_A)) if np.isfinite(value_A) and smax_A > 0 else 0.0
    return float(ld), float(a)


# -- rounding -------------------------------------------------------------------------------------
def efficient_rounding(w: Array, k: int) -> NDArray[np.int64]:
    """Pukelsheim-Rieder efficient rounding of weights ``w`` to integer counts summing to ``k``.

    ``n_i = ceil((k - l/2) w_i)`` on the support (l points), then counts are
    raised where ``n_i / w_i`` is smallest, or lowered where ``(n_i - 1) / w_i``
    is largest, until they sum to k.
    """
    w = np.asarray(w, dtype=float)
    n = np.zeros(w.size, dtype=np.int64)
    sup = np.flatnonzero(w > 0)
    ws = w[sup]
    ns = np.ceil((k - sup.size / 2.0) * ws).astype(np.int64)
    ns = np.maximum(ns, 0)
    while ns.sum() < k:
        ns[np.argmin(ns / ws)] += 1
    while ns.sum() > k:
        ratio = np.where(ns > 0, (ns - 1) / ws, -np.inf)
        ns[np.argmax(ratio)] -= 1
    n[sup] = ns
    return n


# -- exchange -------------------------------------------------------------------------------------
def _inverse(M: Array) -> Array | None:
    Li = _chol_inv(M)
    return None if Li is None else Li.T @ Li


def _small_logdet(S: Array) -> tuple[NDArray[np.bool_], Array]:
    """(positive, log det) of a stack of small matrices; closed forms for 1 x 1 and 2 x 2."""
    r = S.shape[-1]
    if r == 1:
        det = S[..., 0, 0]
    elif r == 2:
        det = S[..., 0, 0] * S[..., 1, 1] - S[..., 0, 1] * S[..., 1, 0]
    elif r == 3:
        # Closed form: LAPACK's batched slogdet costs ~0.5 us per 3 x 3 matrix, this ~20 ns.
        det = _det3(S)
    else:
        sgn, ld = np.linalg.slogdet(S)
        return sgn > 0, ld
    ok = det > 0
    return ok, np.log(np.where(ok, det, 1.0))


def _det3(S: Array) -> Array:
    """Determinants of a stack of 3 x 3 matrices (cofactor expansion along the first row)."""
    a, b, c = S[..., 0, 0], S[..., 0, 1], S[..., 0, 2]
    d, e, f = S[..., 1, 0], S[..., 1, 1], S[..., 1, 2]
    g, h, i = S[..., 2, 0], S[..., 2, 1], S[..., 2, 2]
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def _small_trace_solve(A: Array, T: Array) -> tuple[NDArray[np.bool_], Array]:
    """(A positive definite, ``trace(A^-1 T)``) for stacks of small symmetric matrices A;
    closed form for r <= 3."""
    r = A.shape[-1]
    if r == 1:
        det = A[..., 0, 0]
        ok = det > 0
        return ok, T[..., 0, 0] / np.where(ok, det, 1.0)
    if r == 2:
        det = A[..., 0, 0] * A[..., 1, 1] - A[..., 0, 1] * A[..., 1, 0]
        ok = (det > 0) & (A[..., 0, 0] > 0)
        adj_t = (A[..., 1, 1] * T[..., 0, 0] - A[..., 0, 1] * T[..., 1, 0]
                 - A[..., 1, 0] * T[..., 0, 1] + A[..., 0, 0] * T[..., 1, 1])
        return ok, adj_t / np.where(ok, det, 1.0)
    if r == 3:
        # Closed form for symmetric A (every caller's A is I + Q + R P R^T): its LDL^T
        # factors (as stable as a Cholesky solve; the adjugate loses digits when A has large
        # and small eigenvalues) and trace(A^-1 T) = sum_i (L^-1 T L^-T)_ii / D_i, instead of
        # batched LAPACK eigvalsh + solve (~4 s of an A-exchange on a UR5 with 20 poses).
        d1 = A[..., 0, 0]
        ok = d1 > 0
        d1s = np.where(ok, d1, 1.0)
        l21, l31 = A[..., 1, 0] / d1s, A[..., 2, 0] / d1s
        d2 = A[..., 1, 1] - A[..., 1, 0] * l21
        ok &= d2 > 0
        d2s = np.where(ok, d2, 1.0)
        l32 = (A[..., 2, 1] - A[..., 2, 0] * l21) / d2s
        d3 = A[..., 2, 2] - A[..., 2, 0] * l31 - l32 * l32 * d2
        ok &= d3 > 0
        d3s = np.where(ok, d3, 1.0)
        m21, m32 = -l21, -l32
        m31 = l21 * l32 - l31                                   # L^-1 = [[1,0,0],[m21,1,0],[m31,m32,1]]
        t01, t02, t12 = T[..., 0, 1] + T[..., 1, 0], T[..., 0, 2] + T[..., 2, 0], T[..., 1, 2] + T[..., 2, 1]
        y0 = T[..., 0, 0]
        y1 = m21 * m21 * T[..., 0, 0] + m21 * t01 + T[..., 1, 1]
        y2 = (m31 * m31 * T[..., 0, 0] + m32 * m32 * T[..., 1, 1] + T[..., 2, 2]
              + m31 * m32 * t01 + m31 * t02 + m32 * t12)
        return ok, y0 / d1s + y1 / d2s + y2 / d3s
    ok = np.linalg.eigvalsh(A)[..., 0] > 0
    X = np.linalg.solve(np.where(ok[..., None, None], A, np.eye(r)), T)
    return ok, np.trace(X, axis1=-2, axis2=-1)


def swap_scores(blocks: Array, design: NDArray[np.int64], Minv: Array, criterion: str,
                scales: Array, cand: NDArray[np.int64] | None = None) -> Array:
    """Change of the criterion for every swap (remove ``design[j]``, add ``cand[i]``): (k, len(cand)).

    With ``U = [B_i^T, B_j^T]`` (p, 2r), ``D = diag(I_r, -I_r)`` and
    ``G = U^T M^-1 U``, the swap gives ``M' = M + U D U^T`` and

    * D: ``log det M' - log det M = log det(I + D G)`` (matrix determinant lemma),
      evaluated through its Schur complement ``det(I - Q_j) det(I + Q_i + R (I - Q_j)^-1 R^T)``
      with ``Q_i = B_i M^-1 B_i^T``, ``R = B_i M^-1 B_j^T`` (r x r work per pair);
    * A: ``phi_A(M') - phi_A(M) = -trace((I + D G)^-1 D U^T W U)``, ``W = M^-1 S^2 M^-1``
      (Sherman-Morrison-Woodbury), evaluated as removal of j then addition of i
      (see the comments in the code), again r x r work per pair.

    Swaps that make M' singular score ``-inf`` (D) or ``+inf`` (A).
    """
    N, r, p = blocks.shape
    cand = np.arange(N) if cand is None else cand
    Bd = blocks[design]                                        # (k, r, p)
    k = design.size
    Fd = Bd @ Minv                                             # B_j M^-1
    Qd = np.einsum("jap,jbp->jab", Fd, Bd)                     # (k, r, r)
    rem_ok, ld_rem = _small_logdet(np.eye(r) - Qd)
    # I - Q_j has eigenvalues in [0, 1]; a removal that leaves M numerically singular (e.g. a
    # block of a minimal design, Q_j = I up to rounding) is excluded like an exactly singular one,
    # whose closed-form determinant can come out as a tiny positive number and break the inverse.
    rem_ok &= ld_rem > np.log(1e-10)
    P_rem = np.linalg.inv(np.where(rem_ok[:, None, None], np.eye(r) - Qd, np.eye(r)))
    if criterion == "A":
        W = Minv @ (scales[:, None] ** 2 * Minv)
        BWd = Bd @ W
        Td = np.einsum("jap,jbp->jab", BWd, Bd)
        # Removing j first: phi_A(M - A_j) = phi_A(M) + trace((I - Q_j)^-1 T_j).
        rem_gain = np.einsum("jab,jba->j", P_rem, Td)
    out = np.empty((k, cand.size))
    if criterion == "D" and r <= 3:
        fast = _swap_scores_d_small(blocks, Bd, Minv, cand, rem_ok, ld_rem)
        if fast is not None:
            return _direct_swap_scores(fast, blocks, design, Minv, criterion, scales, cand, rem_ok)
    step = max(1, 400000 // (k * r * r * 4))
    for s in range(0, cand.size, step):
        idx = cand[s:s + step]
        Bc = blocks[idx]                                       # (c, r, p)
        Fc = Bc @ Minv
        Qc = np.einsum("iap,ibp->iab", Fc, Bc)                 # (c, r, r)
        c = idx.size
        R = (Fc.reshape(c * r, p) @ Bd.reshape(k * r, p).T).reshape(c, r, k, r).transpose(2, 0, 1, 3)
        # R[j, i] = B_i M^-1 B_j^T, (k, c, r, r)
        if criterion == "D":
            # Schur complement of the 2r x 2r determinant: remove j, then add i,
            # det(I - Q_j) det(I + Q_i + R (I - Q_j)^-1 R^T) -- only r x r work per pair.
            S = np.eye(r) + Qc[None] + np.einsum("jiab,jbc,jidc->jiad", R, P_rem, R, optimize=True)
            ok, ld = _small_logdet(S)
            out[:, s:s + step] = np.where(ok & rem_ok[:, None], ld + ld_rem[:, None], -np.inf)
            continue
        # A: remove j (Woodbury: M_-j^-1 = M^-1 + V P V^T, V = M^-1 B_j^T, P = (I - Q_j)^-1),
        # then add i: the decrease is trace((I + Q'_i)^-1 T'_i) with
        # Q'_i = Q_i + R P R^T and T'_i = B_i W_-j B_i^T = T_i + X P R^T + R P X^T + R P T_j P R^T,
        # X = B_i W B_j^T -- again r x r work per pair.
        BWc = Bc @ W
        Tc = np.einsum("iap,ibp->iab", BWc, Bc)
        X = (BWc.reshape(c * r, p) @ Bd.reshape(k * r, p).T).reshape(c, r, k, r).transpose(2, 0, 1, 3)
        RP = np.einsum("jiab,jbc->jiac", R, P_rem)
        Qn = np.eye(r) + Qc[None] + np.einsum("jiac,jidc->jiad", RP, R)
        XPR = np.einsum("jiab,jbc,jidc->jiad", X, P_rem, R, optimize=True)
        RPT = np.einsum("jiac,jcd->jiad", RP, Td)
        Tn = Tc[None] + XPR + np.swapaxes(XPR, -1, -2) + np.einsum("jiad,jied->jiae", RPT, RP)
        ok, dec = _small_trace_solve(Qn, Tn)
        delta = rem_gain[:, None] - dec
        out[:, s:s + step] = np.where(ok & rem_ok[:, None], delta, np.inf)
    return _direct_swap_scores(out, blocks, design, Minv, criterion, scales, cand, rem_ok)


def _direct_swap_scores(out: Array, blocks: Array, design: NDArray[np.int64], Minv: Array,
                        criterion: str, scales: Array, cand: NDArray[np.int64],
                        rem_ok: NDArray[np.bool_]) -> Array:
    """Scores of the swaps whose removal alone would leave M singular, evaluated directly.

    The rank-r formulas remove j before adding i, so they cannot score a swap through a
    singular intermediate; when every block of a design is needed for full rank (k r = p,
    or rank-deficient blocks) no swap could be scored and exchange stood still at its start.
    Such rows are rare and small, so ``M - A_j + A_i`` is factored for each candidate.
    """
    bad = np.flatnonzero(~rem_ok)
    if bad.size == 0:
        return out
    M = np.linalg.inv(Minv)
    Bc = blocks[cand]
    Ac = np.einsum("iap,iaq->ipq", Bc, Bc)
    base = criterion_value(M, criterion, scales)
    for j in bad:
        Bj = blocks[design[j]]
        Ms = (M - Bj.T @ Bj)[None] + Ac
        sgn, ld = np.linalg.slogdet(Ms)
        okj = sgn > 0
        if criterion == "D":
            out[j] = np.where(okj, ld - base, -np.inf)
            continue
        vals = np.full(cand.size, np.inf)
        if okj.any():
            inv = np.linalg.inv(Ms[okj])
            vals[okj] = np.einsum("i,kii->k", scales ** 2, inv) - base
        out[j] = vals
    return out


def _swap_scores_d_small(blocks: Array, Bd: Array, Minv: Array, cand: NDArray[np.int64],
                         rem_ok: NDArray[np.bool_], ld_rem: Array) -> Array | None:
    """The D swap scores of :func:`swap_scores` for r <= 3, entry by entry (None: fall back).

    With ``I - Q_j = C_j C_j^T`` and ``Bt_j = C_j^-1 B_j``, the Schur term is
    ``R (I - Q_j)^-1 R^T = Rt Rt^T`` with ``Rt = B_i M^-1 Bt_j^T``: one (c r, p) x (p, k r)
    product, then the r(r+1)/2 distinct entries of each r x r matrix and its determinant
    as whole-array arithmetic over all (j, i) pairs -- no batched tiny matmuls or LAPACK
    calls, ~5 times faster than the general path on 3-row blocks.
    """
    k, r, p = Bd.shape
    Ir = np.eye(r)
    Fd = Bd @ Minv
    Cm = Ir - np.einsum("jap,jbp->jab", Fd, Bd)
    Cm = np.where(rem_ok[:, None, None], Cm, Ir)
    try:
        Ch = np.linalg.cholesky(Cm)
    except np.linalg.LinAlgError:
        return None
    Bt = np.linalg.solve(Ch, Bd)                                # (k, r, p)
    BtT = np.ascontiguousarray(Bt.transpose(1, 2, 0))           # (r, p, k)
    out = np.empty((k, cand.size))
    step = max(1, 2_000_000 // (k * r * r))
    for s in range(0, cand.size, step):
        idx = cand[s:s + step]
        Bc = blocks[idx]
        Fc = Bc @ Minv
        Qc = np.einsum("iap,ibp->iab", Fc, Bc)                 # (c, r, r)
        # Rt[a, b] = (rows a of B_i M^-1) . (rows b of Bt_j): (r, r, c, k), each slice contiguous.
        Rt = np.matmul(np.ascontiguousarray(Fc.transpose(1, 0, 2))[:, None], BtT[None])
        S = {}
        for a in range(r):
            for d in range(a, r):
                acc = Rt[a, 0] * Rt[d, 0]
                for b in range(1, r):
                    acc += Rt[a, b] * Rt[d, b]
                acc += Qc[:, a, d][:, None] + (1.0 if a == d else 0.0)
                S[a, d] = acc                                   # (c, k)
        if r == 1:
            det = S[0, 0]
        elif r == 2:
            det = S[0, 0] * S[1, 1] - S[0, 1] ** 2
        else:
            det = (S[0, 0] * (S[1, 1] * S[2, 2] - S[1, 2] ** 2)
                   - S[0, 1] * (S[0, 1] * S[2, 2] - S[1, 2] * S[0, 2])
                   + S[0, 2] * (S[0, 1] * S[1, 2] - S[1, 1] * S[0, 2]))
        ok = (det > 0).T & rem_ok[:, None]
        out[:, s:s + step] = np.where(ok, np.log(np.where(ok, det.T, 1.0)) + ld_rem[:, None], -np.inf)
    return out


def greedy(blocks: Array, k: int, criterion: str, scales: Array, ridge: float,
           start: NDArray[np.int64] | None = None, pool: NDArray[np.int64] | None = None
           ) -> NDArray[np.int64]:
    """Greedy build-up (distinct candidates) on ``M + ridge I``, from ``start`` (may be empty).

    Adding block i changes log det by ``log det(I + B_i M^-1 B_i^T)`` and the A-value by
    ``-trace((I + B_i M^-1 B_i^T)^-1 B_i W B_i^T)``; the ridge keeps M invertible
    while fewer than p/r points are chosen.
    """
    N, r, p = blocks.shape
    pool = np.arange(N) if pool is None else pool
    chosen = [] if start is None else [int(i) for i in start]
    M = ridge * np.eye(p) + (C.information_matrix(blocks[chosen]) if chosen else 0.0)
    taken = np.zeros(N, dtype=bool)
    taken[chosen] = True
    Bp = blocks[pool]
    Ir = np.eye(r)
    while len(chosen) < k:
        Minv = _inverse(M)
        if Minv is None:
            Minv = np.linalg.pinv(M)
        F = Bp @ Minv
        Q = np.einsum("iap,ibp->iab", F, Bp)
        if criterion == "D":
            score = _small_logdet(Ir + Q)[1]         # I + Q is positive definite
        else:
            W = Minv @ (scales[:, None] ** 2 * Minv)
            T = np.einsum("iap,ibp->iab", Bp @ W, Bp)
            score = _small_trace_solve(Ir + Q, T)[1]     # I + Q is positive definite
        score = np.where(taken[pool], -np.inf, score)
        best = int(pool[int(np.argmax(score))])
        chosen.append(best)
        taken[best] = True
        M = M + blocks[best].T @ blocks[best]
    return np.array(chosen, dtype=np.int64)


@dataclass(frozen=True)
class ExchangeOutcome:
    """An exact design from :func:`exchange`.

    Attributes
    ----------
    indices : (k,) sorted candidate indices (distinct)
    value : float
        Criterion of the design (normalised units).
    swaps : int
        Swaps made over all starts.
    hit_limit : bool
        Some start stopped at ``max_swaps``.
    start_values : tuple of float
        Final value of each start.
    designs : tuple of ndarray
        The distinct final designs of the starts, best first.
    """

    indices: NDArray[np.int64]
    value: float
    swaps: int
    hit_limit: bool
    start_values: tuple[float, ...]
    designs: tuple[NDArray[np.int64], ...] = ()


def _addition_gain(blocks: Array, Minv: Array, criterion: str, scales: Array) -> Array:
    """Improvement from *adding* each block: ``log det(I + Q_i)`` (D) or
    ``trace((I + Q_i)^-1 B_i W B_i^T)`` (A), ``Q_i = B_i M^-1 B_i^T``.

    Since removing a block never helps (``M + A_i - A_j <= M + A_i``), this bounds the
    improvement of every swap that brings block i in: exchange uses it to skip candidates.
    """
    r = blocks.shape[1]
    F = blocks @ Minv
    Q = np.einsum("iap,ibp->iab", F, blocks) + np.eye(r)
    if criterion == "D":
        return _small_logdet(Q)[1]
    W = Minv @ (scales[:, None] ** 2 * Minv)
    T = np.einsum("iap,ibp->iab", blocks @ W, blocks)
    return _small_trace_solve(Q, T)[1]


def _exchange_one(blocks: Array, design: NDArray[np.int64], criterion: str, scales: Array,
                  ridge: float, pool: NDArray[np.int64], max_swaps: int, tol: float,
                  first: int = 64) -> tuple[NDArray[np.int64], int, bool]:
    """Best-pair Fedorov exchange from one start; returns (design, swaps, hit_limit).

    Each step scores the ``first`` candidates with the largest addition gain
    (:func:`_addition_gain`), then only the others whose addition gain exceeds the
    best swap found so far: the same best pair as scoring every candidate, at a
    fraction of the cost.
    """
    N, r, p = blocks.shape
    design = design.copy()
    swaps = 0
    in_design = np.zeros(N, dtype=bool)
    in_design[design] = True
    M = C.information_matrix(blocks[design]) + ridge * np.eye(p)
    sign = 1.0 if criterion == "D" else -1.0          # improvement = sign * score
    while swaps < max_swaps:
        Minv = _inverse(M)
        if Minv is None:
            return design, swaps, False
        ub = _addition_gain(blocks[pool], Minv, criterion, scales)
        ub[in_design[pool]] = -np.inf
        order = np.argsort(-ub, kind="stable")
        order = order[np.isfinite(ub[order])]
        head = order[:first]
        imp = sign * swap_scores(blocks, design, Minv, criterion, scales, pool[head])
        best = float(np.max(imp)) if imp.size else -np.inf
        rest = order[first:]
        rest = rest[ub[rest] > best]
        if rest.size:
            imp = np.concatenate([imp, sign * swap_scores(blocks, design, Minv, criterion, scales,
                                                          pool[rest])], axis=1)
            head = np.concatenate([head, rest])
        if imp.size == 0:
            return design, swaps, False
        imp = np.where(np.isnan(imp), -np.inf, imp)
        j, c = np.unravel_index(int(np.argmax(imp)), imp.shape)
        thresh = tol if criterion == "D" else tol * C.a_value(M, scales)
        if not imp[j, c] > thresh:
            return design, swaps, False
        out, new = design[j], pool[head[c]]
        M = M + blocks[new].T @ blocks[new] - blocks[out].T @ blocks[out]
        in_design[out], in_design[new] = False, True
        design[j] = new
        swaps += 1
    return design, swaps, True


@with_single_blas_thread
def exchange(blocks: Array, k: int, criterion: str = "D", scales: Array | None = None,
             starts: int = 5, rng: np.random.Generator | None = None,
             init: list[NDArray[np.int64]] | None = None, pool: NDArray[np.int64] | None = None,
             max_swaps: int = 500, tol: float = 1e-10) -> ExchangeOutcome:
    """Exact k-point design (distinct candidates) by Fedorov exchange from several starts.

    Starts: the given ``init`` designs, then a greedy build-up, then greedy
    build-ups from a few random points (seeded by ``rng``). Each start is
    exchanged to a local optimum (no swap improves by more than ``tol``,
    absolute in log det, relative in A): first by D-exchange on ``M + ridge I``
    (every D start; A starts only while singular), then by the criterion on M itself. The best design over all starts is returned.

    Parameters
    ----------
    blocks : (N, r, p)
        Normalised blocks.
    k : int
        Design size (``k <= N``).
    pool : (P,), optional
        Candidates allowed to enter the design (all by default).
    """
    N, r, p = blocks.shape
    scales = np.ones(p) if scales is None else np.asarray(scales, dtype=float)
    rng = np.random.default_rng(0) if rng is None else rng
    pool = np.arange(N) if pool is None else np.asarray(pool, dtype=np.int64)
    ridge = 1e-8
    starts_list: list[NDArray[np.int64]] = [np.asarray(d, dtype=np.int64) for d in (init or [])]
    starts_list.append(greedy(blocks, k, criterion, scales, ridge, pool=pool))
    n_seed = max(1, min(k - 1, -(-p // (2 * r))))
    while len(starts_list) < max(starts, 1) + len(init or []):
        # Alternate greedy completions of a few random points and plain random subsets:
        # greedy starts are good, random ones reach other basins.
        if len(starts_list) % 2:
            seed_pts = rng.choice(pool, size=min(n_seed, pool.size), replace=False)
            starts_list.append(greedy(blocks, k, criterion, scales, ridge, start=seed_pts, pool=pool))
        else:
            starts_list.append(rng.choice(pool, size=k, replace=False))
    total, limit, vals, finals = 0, False, [], []
    for d0 in starts_list:
        d, s1, h1 = d0, 0, False
        if criterion == "D" or _inverse(C.information_matrix(blocks[d0])) is None:
            # The ridge pass is D-exchange on M + ridge I (for D it also reaches better optima
            # than the plain pass alone). For A only a singular start takes it: A-scores on the
            # ridge are dominated by 1/ridge and ill-conditioned, and cycled for the full swap
            # budget (1000 swaps, 15 s on a 2-link arm) without improving.
            d, s1, h1 = _exchange_one(blocks, d0, "D", scales, ridge, pool, max_swaps, tol)
        d, s2, h2 = _exchange_one(blocks, d, criterion, scales, 0.0, pool, max_swaps, tol)
        total += s1 + s2
        limit |= h1 or h2
        vals.append(criterion_value(C.information_matrix(blocks[d]), criterion, scales))
        finals.append(np.sort(d))
    sign = -1.0 if criterion == "D" else 1.0
    order = np.argsort(sign * np.array(vals), kind="stable")
    distinct: list[NDArray[np.int64]] = []
    for i in order:
        if not any(np.array_equal(finals[i], e) for e in distinct):
            distinct.append(finals[i])
    best = int(order[0])
    return ExchangeOutcome(finals[best], float(vals[best]), total, limit, tuple(vals), tuple(distinct))
