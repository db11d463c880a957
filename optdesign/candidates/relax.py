"""The approximate design over candidate blocks: barrier Newton with column generation, or cvxpy.

Weights ``w >= 0``, ``sum w = 1``, optimising the criterion of ``N(w) = P + M(w)``,
``M(w) = sum_i w_i A_i`` (``A_i = B_i^T B_i``), where ``P`` is an optional fixed part: the
prior information divided by the number of new poses (see :mod:`.certificate`). Everything
works on normalised blocks (:mod:`.scaling`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .. import criteria as C
from ..criteria import Criterion
from ..criteria.linalg import triangle_weights
from .certificate import figures

__all__ = ["RelaxOutcome", "relax", "relax_cvxpy", "information", "chol_inv", "kw_threshold"]

Array = NDArray[np.float64]

# -- named constants of the barrier method (tuned on the planar and spatial examples) -------------
#: Factor by which the barrier parameter shrinks once an iterate is centred.
MU_SHRINK = 0.05
#: Fraction of the step to the boundary of the positive orthant.
STEP_TO_BOUNDARY = 0.99
#: Armijo sufficient-decrease constant of the backtracking line search.
ARMIJO = 0.25
#: Smallest line-search step before the barrier is shrunk instead.
MIN_STEP = 1e-14
#: First barrier parameter (times the active-set size): cold start, warm start, later rounds.
MU0_COLD, MU0_WARM, MU0_ROUND = 0.1, 1e-3, 1e-4
#: Active-set sizes: smallest first set, smallest cap, least room for new columns.
ACTIVE_MIN, ACTIVE_CAP_MIN, ACTIVE_ADD_MIN = 150, 300, 50
#: Multiplicative steps on all candidates that pick the first active set.
WARM_STEPS = 10
#: Relative weight below which a barrier weight is taken as off the support.
SUPPORT_REL = 1e-6
#: Relative weight below which the final weights are clipped to zero.
CLIP_REL = 1e-7
#: Relative weight below which a column leaves the active set after a loosely solved round
#: (SUPPORT_REL after a finely solved one).
PRUNE_REL = 1e-3
#: Weight of a new column, times 1 / (active-set size).
NEW_COLUMN = 0.1
#: KW gap of the first restricted problem, and fraction of the gap over all candidates that
#: the next restricted problems are solved to (until tol / 2).
INNER_FIRST, INNER_FRACTION = 1e-3, 0.01


@dataclass(frozen=True)
class RelaxOutcome:
    """An approximate design on normalised blocks.

    Attributes
    ----------
    weights : (N,)
        ``w >= 0``, ``sum w = 1``.
    value : float
        Criterion of ``N(w)`` (normalised units).
    sens_max : float
        The KW figure of the certificate: ``max_i d_i(w)`` (D) or ``max_i g_i(w)`` (linear)
        over the blocks given, plus the prior's term when there is a prior.
    gap : float
        KW efficiency gap (:meth:`Criterion.kw_gap`); 0 at the optimum.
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


def information(blocks: Array, w: Array, prior: Array | None = None) -> Array:
    """``P + sum_i w_i B_i^T B_i``."""
    M = C.information_matrix(blocks, w)
    return M if prior is None else M + prior


def kw_threshold(crit: Criterion, value: float, p: int) -> float:
    """The largest sensitivity at the optimum without a prior: p (D) or the value (linear)."""
    return float(p) if crit.name == "D" else float(value)


chol_inv = C.inverse_factor


# long: one Newton iteration loop (step, line search, KW gap, column generation) sharing its state
def _newton_barrier(B: Array, w0: Array, crit: Criterion, scales: Array, tol: float,
                    mu0: float, max_iter: int, prior: Array | None = None) -> tuple[Array, int]:
    """Minimise ``f(w) - mu sum log w`` on the simplex, mu -> 0 (a path-following barrier method).

    ``f = -log det N(w)`` (D) or ``phi(N(w)) / phi(N(w0))`` (linear, ``phi = trace(W N^-1)``).
    Each Newton step solves the equality-constrained system with the exact Hessian:
    D: ``H_ij = ||B_i N^-1 B_j^T||_F^2``; linear: ``H_ij = 2 <B_i N^-1 B_j^T, B_i G B_j^T>_F``
    with ``G = N^-1 W N^-1``. The barrier gap ``a * mu`` bounds ``f(w_mu) - f*``.
    The loop is one Newton iteration of a textbook barrier method; it stays whole so that
    its centring test, step and line search read together (hence its length).
    """
    from scipy.linalg import cho_factor, cho_solve

    from .swap_kernels import whitened_weight

    a, r, p = B.shape
    d_crit = crit.name == "D"
    w = np.maximum(np.asarray(w0, dtype=float), 1e-12)
    w /= w.sum()
    Bf = B.reshape(a * r, p)
    fscale = 1.0
    if not d_crit:
        fscale = 1.0 / crit.value(information(B, w, prior), scales)

    def f_val(w_: Array) -> float:
        v = crit.value(information(B, w_, prior), scales)
        if d_crit:
            return np.inf if not np.isfinite(v) else -v
        return fscale * v

    iu = np.triu_indices(p)
    iu_w = np.where(iu[0] == iu[1], 1.0, np.sqrt(2.0))
    mu = mu0
    it = 0
    f_w = None                      # f(w) of the current iterate, once computed
    while it < max_iter:
        Li = chol_inv(information(B, w, prior))
        if Li is None:  # only for degenerate blocks: a barrier iterate has w > 0
            break
        # The Hessian as one (a, p^2) x (p^2, a) product: ||B_i M^-1 B_j^T||_F^2 =
        # trace(M^-1 A_i M^-1 A_j) = <L^-1 A_i L^-T, L^-1 A_j L^-T>_F, four times faster
        # than forming the (a r, a r) matrix of all B_i M^-1 B_j^T and reducing it.
        if d_crit:
            X = Bf @ Li.T
            X3 = X.reshape(a, r, p)
            sens = np.einsum("ij,ij->i", X, X).reshape(a, r).sum(axis=1)
            grad = -sens
            Cv = np.matmul(X3.transpose(0, 2, 1), X3)                     # L^-1 A_i L^-T
            # <C_i, C_j>_F of symmetric C from the upper triangles (off-diagonal x sqrt 2):
            # half the columns of the product.
            Cv = Cv[:, iu[0], iu[1]] * iu_w
            H = Cv @ Cv.T
            ref = float(p) if prior is None else float(sens @ w)          # = p - trace(N^-1 P)
        else:
            sens = fscale * crit.sensitivity(B, Li, scales)
            grad = -sens
            # <B_i M^-1 B_j^T, B_i G B_j^T>_F = trace(A_i M^-1 A_j G). With M^-1 = T T^T and
            # G = T diag(lam) T^T (T = L^-T U, U diagonalising K = L^-1 W L^-T), it is
            # trace(C_i C_j diag(lam)) with the symmetric C_i = T^T A_i T: the product of the
            # upper triangles weighted by lam_k + lam_l (lam_k on the diagonal), as for D.
            lam, U = np.linalg.eigh(whitened_weight(crit, Li, scales))
            X3 = (Bf @ (Li.T @ U)).reshape(a, r, p)
            Cv = np.matmul(X3.transpose(0, 2, 1), X3)[:, iu[0], iu[1]]
            Cv *= np.sqrt(triangle_weights(np.maximum(lam, 0.0)))   # W is positive semi-definite
            H = (2.0 * fscale) * (Cv @ Cv.T)
            ref = float(sens @ w)                             # = f(w) without a prior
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
            mu *= MU_SHRINK
            continue
        neg = step < 0
        tmax = float(np.min(-w[neg] / step[neg])) if neg.any() else np.inf
        t = min(1.0, STEP_TO_BOUNDARY * tmax)
        if f_w is None:
            f_w = f_val(w)
        F0 = f_w - mu * float(np.sum(np.log(w)))
        slope = float(gF @ step)
        while t > MIN_STEP:
            wn = w + t * step
            fn = f_val(wn)
            Fn = fn - mu * float(np.sum(np.log(wn)))
            if Fn <= F0 + ARMIJO * t * slope:
                break
            t *= 0.5
        else:
            mu *= MU_SHRINK
            continue
        # The step sums to 0: wn is on the simplex up to rounding, f(wn) serves the next F0.
        w, f_w = wn / wn.sum(), fn
    return w, it


def _first_weights(blocks: Array, crit: Criterion, scales: Array, active_max: int,
                   prior: Array | None) -> Array:
    """A few multiplicative steps on all candidates: weights that pick a sensible active set."""
    N = blocks.shape[0]
    w = np.full(N, 1.0 / N)
    for _ in range(WARM_STEPS if N > active_max else 0):
        Li = chol_inv(information(blocks, w, prior))
        if Li is None:
            break
        s = crit.sensitivity(blocks, Li, scales)
        w = w * (s if crit.name == "D" else np.sqrt(s))
        w /= w.sum()
    return w


def _first_active(blocks: Array, w: Array, crit: Criterion, scales: Array, active_max: int,
                  prior: Array | None) -> NDArray[np.int64]:
    """The heaviest weights and the highest sensitivities, at most ``active_max`` candidates."""
    N = blocks.shape[0]
    if N <= active_max:
        return np.arange(N)
    Li = chol_inv(information(blocks, w, prior))
    s = crit.sensitivity(blocks, Li, scales) if Li is not None else np.zeros(N)
    top_w = np.argsort(-w)[: active_max // 2]
    top_s = np.argsort(-s)[: active_max]
    return np.unique(np.concatenate([top_w, np.setdiff1d(top_s, top_w)[: active_max - top_w.size]]))


# long: the relaxation's one entry: checks, the two solvers, the certificate and the result, in order
def relax(blocks: Array, crit: Criterion = C.D, scales: Array | None = None, tol: float = 1e-9,
          max_iter: int = 2000, w0: Array | None = None, active_max: int | None = None,
          max_rounds: int = 30, prior: Array | None = None) -> RelaxOutcome:
    """The approximate design over the candidate blocks (numpy only).

    (Long: the column-generation loop -- solve, certify, add violators, trim the active
    set -- reads as one algorithm; its set-up and clean-up are in helpers.)

    Column generation: a barrier Newton method solves the problem restricted to an active
    set of at most ``active_max`` candidates; the sensitivity of *all* candidates is then
    computed in one batched product and the most violating ones join the active set, until
    the KW gap over all candidates is below ``tol``. Cost per round: O(N r p^2) for the
    check plus the small Newton solve.

    Parameters
    ----------
    blocks : (N, r, p)
        Normalised blocks (see :func:`.scaling.normalise`).
    crit : Criterion
        ``criteria.D`` or a linear criterion (``criteria.A``).
    scales : (p,), optional
        ``S = diag(scales)`` of the A-criterion (ones by default).
    tol : float
        Target KW gap.
    max_iter : int
        Cap on the total number of Newton steps.
    w0 : (N,), optional
        Warm start (weights; zeros allowed).
    active_max : int, optional
        Largest active set; by default it starts at ``max(150, 3p)`` and doubles while the
        support fills it, up to ``max(300, p(p+1)/2 + max(4p, 50))``.
    prior : (p, p), optional
        The fixed part P of ``N(w) = P + M(w)`` (normalised units, per unit weight).
    """
    N, r, p = blocks.shape
    scales = np.ones(p) if scales is None else np.asarray(scales, dtype=float)
    ref_add = max(4 * p, ACTIVE_ADD_MIN)
    # The Newton step costs O(a^2 r^2 p) for an active set of a candidates: start small and
    # double when the support fills it, up to the largest possible support (Caratheodory:
    # p(p+1)/2 points) plus room for new columns.
    cap = max(ACTIVE_CAP_MIN, p * (p + 1) // 2 + ref_add) if active_max is None else active_max
    active_max = min(cap, max(ACTIVE_MIN, 3 * p)) if active_max is None else active_max
    w = (_first_weights(blocks, crit, scales, active_max, prior) if w0 is None
         else np.asarray(w0, dtype=float).copy())
    active = _first_active(blocks, w, crit, scales, active_max, prior)
    iters = 0
    # A warm start (the previous box round's optimum plus new columns) is near the central
    # path already: start the barrier lower, as column generation rounds do.
    mu0 = (MU0_WARM if w0 is not None else MU0_COLD) / max(active.size, 1)
    wa = w[active] if w0 is not None and w[active].sum() > 0 else np.full(active.size, 1.0 / active.size)
    w_full = np.zeros(N)
    best_gap, stall = np.inf, 0
    # The restricted problems of the first rounds are solved only to a fraction of the gap
    # over all candidates (their columns change anyway); the last ones to tol / 2.
    inner = max(INNER_FIRST, 0.5 * tol)
    for _ in range(max_rounds):
        wa = np.maximum(wa, 1e-3 / active.size)
        wa, it = _newton_barrier(blocks[active], wa, crit, scales, inner, mu0,
                                 max(max_iter - iters, 1), prior)
        iters += it
        w_full = np.zeros(N)
        w_full[active] = wa
        Li = chol_inv(information(blocks, w_full, prior))
        if Li is None:
            break
        s = crit.sensitivity(blocks, Li, scales)
        val, smax = figures(blocks, w_full, crit, scales, prior, Li=Li, sens=s)
        gap = crit.kw_gap(val, smax, p)
        fine = inner <= 0.5 * tol
        if gap <= tol or iters >= max_iter:
            break
        # On a large optimal face (e.g. when Hadamard's bound is attainable) the columns can
        # cycle near the optimum: stop after 3 rounds without halving the best gap.
        if gap < 0.5 * best_gap:
            best_gap, stall = gap, 0
        else:
            stall += 1
        # A candidate violates the KW condition when its sensitivity exceeds what the
        # optimum allows: p (D) or phi (linear), less the prior's share.
        ref = kw_threshold(crit, val, p) - (smax - float(s.max()))
        viol = np.flatnonzero(s > ref * (1 + tol))
        viol = viol[np.argsort(-s[viol])][:ref_add]
        viol = np.setdiff1d(viol, active)
        if viol.size == 0 or N == active.size or stall >= 3:
            if fine:
                break
            # Nothing (new) to add: solve the same columns to the final tolerance.
            inner, stall, best_gap = 0.5 * tol, 0, np.inf
            mu0 = MU0_ROUND / active.size
            continue
        inner = max(0.5 * tol, min(inner, INNER_FRACTION * gap))
        # Keep the support (w clearly > 0), drop the rest when the active set is full.
        support = int(np.sum(wa > SUPPORT_REL * wa.max()))
        if support > 0.6 * active_max and active_max < cap:
            active_max = min(cap, 2 * active_max)
        # The columns off the support (barrier residue) only slow the next Newton steps
        # (O(a^2) each): they return as violators if the next weights need them.
        on = wa > (PRUNE_REL if not fine else SUPPORT_REL) * wa.max()
        order = np.argsort(-wa)[: max(active_max - viol.size, 1)]
        keep = active[order[on[order]]]
        keep_w = w_full[keep]
        active = np.concatenate([keep, viol])
        wa = np.concatenate([keep_w, np.full(viol.size, NEW_COLUMN / active.size)])
        wa /= wa.sum()
        mu0 = MU0_ROUND / active.size
    return _clip_support(blocks, w_full, crit, scales, tol, iters, prior)


def _clip_support(blocks: Array, w_full: Array, crit: Criterion, scales: Array, tol: float,
                  iters: int, prior: Array | None) -> RelaxOutcome:
    """The barrier leaves ~mu / (p - d_i) on non-support points: clip them for a clean
    support, unless that loosens the KW gap beyond tol."""
    p = blocks.shape[2]
    val, smax = figures(blocks, w_full, crit, scales, prior)
    gap = crit.kw_gap(val, smax, p) if np.isfinite(smax) else np.inf
    clipped = np.where(w_full < CLIP_REL * w_full.max(), 0.0, w_full)
    clipped /= clipped.sum()
    c_val, c_smax = figures(blocks, clipped, crit, scales, prior)
    c_gap = crit.kw_gap(c_val, c_smax, p) if np.isfinite(c_smax) else np.inf
    if c_gap <= max(tol, gap):
        w_full, val, smax, gap = clipped, c_val, c_smax, c_gap
    return RelaxOutcome(w_full, val, smax, gap, iters, bool(gap <= max(tol, 1e-12) * 10))


def relax_cvxpy(blocks: Array, crit: Criterion = C.D, scales: Array | None = None,
                solver: str = "CLARABEL", prior: Array | None = None) -> RelaxOutcome:
    """The approximate design by conic programming (cvxpy + Clarabel).

    D: ``maximise log_det(N(w))``; A: ``minimise tr_inv(S^-1 N(w) S^-1)``
    (= ``trace(S N^-1 S)``), both with ``w >= 0, sum w = 1``. cvxpy is imported here.
    """
    import cvxpy as cp

    N, r, p = blocks.shape
    scales = np.ones(p) if scales is None else np.asarray(scales, dtype=float)
    if crit.name not in ("D", "A"):
        raise NotImplementedError(f"the cvxpy relaxation has no form for criterion {crit.name}")
    A = np.einsum("kri,krj->kij", blocks, blocks)
    P = np.zeros((p, p)) if prior is None else np.asarray(prior, dtype=float)
    if crit.name == "A":
        A = A / scales[None, :, None] / scales[None, None, :]
        P = P / scales[:, None] / scales[None, :]
    w = cp.Variable(N, nonneg=True)
    Aflat = A.reshape(N, p * p)
    Mexpr = cp.reshape(Aflat.T @ w, (p, p), order="C")
    if prior is not None:
        Mexpr = Mexpr + P
    Mexpr = (Mexpr + Mexpr.T) / 2
    obj = cp.Maximize(cp.log_det(Mexpr)) if crit.name == "D" else cp.Minimize(cp.tr_inv(Mexpr))
    prob = cp.Problem(obj, [cp.sum(w) == 1])
    prob.solve(solver=solver)
    wv = np.maximum(np.asarray(w.value, dtype=float).ravel(), 0.0)
    wv /= wv.sum()
    val, smax = figures(blocks, wv, crit, scales, prior)
    gap = crit.kw_gap(val, smax, p) if np.isfinite(smax) else np.inf
    iters = int(getattr(prob.solver_stats, "num_iters", 0) or 0)
    return RelaxOutcome(wv, val, smax, gap, iters, prob.status == "optimal")
