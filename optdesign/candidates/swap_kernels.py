"""Rank-r kernels of the exchange: swap and addition scores, small closed-form determinants.

A *swap* removes design block j and adds candidate i; its change of the criterion is scored
for all (j, i) pairs at once with rank-r updates (matrix determinant lemma for D,
Sherman-Morrison-Woodbury for linear criteria) and small r x r closed forms. These are the
engine's hot loops, so they keep branches specialised on ``crit.name`` (D, or a linear
criterion ``trace(W M^-1)`` whose W is the A-criterion's ``S^2`` or a given matrix).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..criteria import PIVOT_TOL, Criterion, LinearCriterion
from ..criteria.linalg import cholesky_or_none, tri_inv

__all__ = ["swap_scores", "d_swap_side", "addition_gain", "inverse", "weight_sandwich", "whitened_weight",
           "polish_objective"]

Array = NDArray[np.float64]

#: Chunk sizes (elements of the largest temporary) of the batched swap scores.
CHUNK_GENERAL, CHUNK_D_SMALL = 400000, 2_000_000
#: A removal that leaves ``det(I - Q_j)`` below this is treated as singular.
REMOVAL_DET_MIN = 1e-10


def weight_sandwich(crit: Criterion, Minv: Array, scales: Array) -> Array:
    """``M^-1 W M^-1`` of a linear criterion (``W = S^2`` for the A-criterion)."""
    if getattr(crit, "W", None) is None:
        return Minv @ (scales[:, None] ** 2 * Minv)
    assert isinstance(crit, LinearCriterion)
    return Minv @ crit.W @ Minv


def whitened_weight(crit: Criterion, Li: Array, scales: Array) -> Array:
    """``K = L^-1 W L^-T`` of a linear criterion (``M = L L^T``, ``Li = L^-1``), symmetric:
    ``G = M^-1 W M^-1 = L^-T K L^-1``."""
    if getattr(crit, "W", None) is None:           # the A-criterion: W = S^2
        LS = Li * scales[None, :]
        K = LS @ LS.T
    else:
        assert isinstance(crit, LinearCriterion)
        K = Li @ crit.W @ Li.T
    return 0.5 * (K + K.T)


def polish_objective(crit: Criterion, L: Array, Minv: Array, M: Array, scales: Array,
                     a0: float) -> tuple[float, Array]:
    """(f, G) of the box polish: f to minimise and G with ``df/dM = -G``.

    D: ``f = -log det M``, ``G = M^-1``; linear: ``f = trace(W M^-1) / a0`` (relative to the
    start value a0), ``G = M^-1 W M^-1 / a0``.
    """
    if crit.name == "D":
        return -2.0 * float(np.sum(np.log(np.diag(L)))), Minv
    G = weight_sandwich(crit, Minv, scales) / a0
    return float(np.trace(G @ M)), G


def _trace_weight(crit: Criterion, inv: Array, scales: Array) -> Array:
    """``trace(W X)`` for a stack of matrices X (k, p, p)."""
    if getattr(crit, "W", None) is None:
        return np.einsum("i,kii->k", scales ** 2, inv)
    return np.einsum("ij,kji->k", crit.W, inv)


def inverse(M: Array) -> Array | None:
    """``M^-1`` through its Cholesky factor (None when M is not positive definite).

    The test of :func:`optdesign.criteria.cholesky_or_none` (the correlation form's pivots
    at least ``PIVOT_TOL``), with LAPACK's potrf/potri called directly: the exchange inverts
    one small matrix per step, and the checked wrappers cost more than the factorisation.
    """
    from scipy.linalg import lapack

    d = np.diag(M)
    if not np.all(np.isfinite(M)) or np.any(d <= 0):
        return None
    s = np.sqrt(d)
    L, info = lapack.dpotrf(M / s[:, None] / s[None, :], lower=1, clean=0)
    if info != 0 or np.diag(L).min() < PIVOT_TOL:
        return None
    X, info = lapack.dpotri(L, lower=1)
    if info != 0:
        return None
    X = np.tril(X) + np.tril(X, -1).T
    return X / s[:, None] / s[None, :]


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


def swap_scores(blocks: Array, design: NDArray[np.int64], Minv: Array, crit: Criterion,
                scales: Array, cand: NDArray[np.int64] | None = None,
                side: tuple[Array, NDArray[np.bool_], Array] | None = None,
                M: Array | None = None) -> Array:
    """Change of the criterion for every swap (remove ``design[j]``, add ``cand[i]``): (k, len(cand)).

    With ``U = [B_i^T, B_j^T]`` (p, 2r), ``D = diag(I_r, -I_r)`` and
    ``G = U^T M^-1 U``, the swap gives ``M' = M + U D U^T`` and

    * D: ``log det M' - log det M = log det(I + D G)`` (matrix determinant lemma),
      evaluated through its Schur complement ``det(I - Q_j) det(I + Q_i + R (I - Q_j)^-1 R^T)``
      with ``Q_i = B_i M^-1 B_i^T``, ``R = B_i M^-1 B_j^T`` (r x r work per pair);
    * A: ``phi_A(M') - phi_A(M) = -trace((I + D G)^-1 D U^T W U)``, ``W = M^-1 S^2 M^-1``
      (Sherman-Morrison-Woodbury), evaluated as removal of j then addition of i
      (:func:`_swap_scores_linear`), again r x r work per pair.

    Swaps that make M' singular score ``-inf`` (D) or ``+inf`` (A). ``side`` (D, r <= 3):
    :func:`d_swap_side` of the same design and ``Minv``, when the caller scores several
    candidate sets against one design. ``M``: the information matrix itself, when the caller
    has it (the swaps of essential points are scored from it; else from ``inv(Minv)``, which
    loses the small eigenvalues of a nearly singular M).
    """
    N, r, p = blocks.shape
    cand = np.arange(N) if cand is None else cand
    if crit.name == "D" and r <= 3:
        side = d_swap_side(blocks, design, Minv) if side is None else side
        if side is not None:
            fast = _swap_scores_d_small(blocks, cand, Minv, side)
            return _direct_swap_scores(fast, blocks, design, Minv, crit, scales, cand, side[1], M)
    Bd = blocks[design]                                        # (k, r, p)
    k = design.size
    Fd = Bd @ Minv                                             # B_j M^-1
    Qd = np.einsum("jap,jbp->jab", Fd, Bd)                     # (k, r, r)
    rem_ok, ld_rem = _small_logdet(np.eye(r) - Qd)
    # I - Q_j has eigenvalues in [0, 1]; a removal that leaves M numerically singular (e.g. a
    # block of a minimal design, Q_j = I up to rounding) is excluded like an exactly singular one,
    # whose closed-form determinant can come out as a tiny positive number and break the inverse.
    rem_ok &= ld_rem > np.log(REMOVAL_DET_MIN)
    P_rem = np.linalg.inv(np.where(rem_ok[:, None, None], np.eye(r) - Qd, np.eye(r)))
    if crit.name != "D":
        out = _swap_scores_linear(blocks, Bd, Fd, P_rem, rem_ok, Minv, crit, scales, cand)
        return _direct_swap_scores(out, blocks, design, Minv, crit, scales, cand, rem_ok, M)
    out = np.empty((k, cand.size))
    step = max(1, CHUNK_GENERAL // (k * r * r * 4))
    for s in range(0, cand.size, step):
        idx = cand[s:s + step]
        Bc = blocks[idx]                                       # (c, r, p)
        Fc = Bc @ Minv
        Qc = np.einsum("iap,ibp->iab", Fc, Bc)                 # (c, r, r)
        c = idx.size
        R = (Fc.reshape(c * r, p) @ Bd.reshape(k * r, p).T).reshape(c, r, k, r).transpose(2, 0, 1, 3)
        # R[j, i] = B_i M^-1 B_j^T, (k, c, r, r). Schur complement of the 2r x 2r determinant:
        # remove j, then add i, det(I - Q_j) det(I + Q_i + R (I - Q_j)^-1 R^T) -- r x r work per pair.
        S = np.eye(r) + Qc[None] + np.einsum("jiab,jbc,jidc->jiad", R, P_rem, R, optimize=True)
        ok, ld = _small_logdet(S)
        out[:, s:s + step] = np.where(ok & rem_ok[:, None], ld + ld_rem[:, None], -np.inf)
    return _direct_swap_scores(out, blocks, design, Minv, crit, scales, cand, rem_ok, M)


def _small_abt(A: Array, B: Array) -> Array:
    """``A B^T`` for stacks of small matrices (..., r, r), unrolled over the short inner axis
    (numpy's batched matmul and einsum are slow on 2 x 2 and 3 x 3 stacks)."""
    out = A[..., :, None, 0] * B[..., None, :, 0]
    for c in range(1, A.shape[-1]):
        out += A[..., :, None, c] * B[..., None, :, c]
    return out


def _swap_scores_linear(blocks: Array, Bd: Array, Fd: Array, P_rem: Array,
                        rem_ok: NDArray[np.bool_], Minv: Array, crit: Criterion, scales: Array,
                        cand: NDArray[np.int64]) -> Array:
    """A linear criterion's swap scores (k, len(cand)), before the singular removals.

    Remove j (Woodbury: ``M_-j^-1 = M^-1 + V P V^T``, ``V = M^-1 B_j^T``, ``P = (I - Q_j)^-1``),
    then add i: the decrease is ``trace((I + Q'_i)^-1 T'_i)`` with ``Q'_i = Q_i + R P R^T``,
    ``T'_i = T_i + X P R^T + R P X^T + R P T_j P R^T``, ``R = B_i M^-1 B_j^T``,
    ``X = B_i W B_j^T`` (W the criterion's sandwich). With ``P = L L^T`` the factors
    ``R L = B_i (V L)`` and ``X L = B_i (W B_j^T L)`` of every pair come from one GEMM of the
    candidates against all j, and the rest is r x r work per pair.
    """
    N, r, p = blocks.shape
    k = Bd.shape[0]
    W = weight_sandwich(crit, Minv, scales)
    BWd = Bd @ W
    Td = BWd @ Bd.transpose(0, 2, 1)                           # T_j = B_j W B_j^T
    # Removing j first: phi(M - A_j) = phi(M) + trace((I - Q_j)^-1 T_j).
    rem_gain = np.einsum("jab,jba->j", P_rem, Td)
    L = np.linalg.cholesky(np.where(rem_ok[:, None, None], P_rem, np.eye(r)))
    VU = np.concatenate([Fd.transpose(0, 2, 1) @ L, BWd.transpose(0, 2, 1) @ L], axis=2)
    VU = VU.transpose(1, 0, 2).reshape(p, k * 2 * r)         # columns (j, R|X, b)
    Tt = L.transpose(0, 2, 1) @ Td @ L                         # L^T T_j L
    out = np.empty((k, cand.size))
    step = max(1, CHUNK_GENERAL // (k * r * r * 4))
    for s in range(0, cand.size, step):
        idx = cand[s:s + step]
        Bc = blocks[idx]                                       # (c, r, p)
        c = idx.size
        Qc = (Bc @ Minv) @ Bc.transpose(0, 2, 1)
        Tc = (Bc @ W) @ Bc.transpose(0, 2, 1)
        G = (Bc.reshape(c * r, p) @ VU).reshape(c, r, k, 2, r).transpose(3, 2, 0, 1, 4)
        G = np.ascontiguousarray(G)
        RL, XL = G[0], G[1]                                    # (k, c, r, r)
        Qn = np.eye(r) + Qc[None] + _small_abt(RL, RL)
        XR = _small_abt(XL, RL)
        RT = _small_abt(RL, Tt.transpose(0, 2, 1)[:, None])     # (R L)(L^T T_j L)
        Tn = Tc[None] + XR + XR.swapaxes(-1, -2) + _small_abt(RT, RL)
        ok, dec = _small_trace_solve(Qn, Tn)
        out[:, s:s + step] = np.where(ok & rem_ok[:, None], rem_gain[:, None] - dec, np.inf)
    return out


def _direct_swap_scores(out: Array, blocks: Array, design: NDArray[np.int64], Minv: Array,
                        crit: Criterion, scales: Array, cand: NDArray[np.int64],
                        rem_ok: NDArray[np.bool_], M: Array | None = None) -> Array:
    """Scores of the swaps whose removal alone would leave M singular, evaluated directly.

    The rank-r formulas remove j before adding i, so they cannot score a swap through a
    singular intermediate; when every block of a design is needed for full rank (k r = p,
    or rank-deficient blocks) no swap could be scored and exchange stood still at its start.
    Such rows are rare and small, so ``M - A_j + A_i`` is factored for each candidate.
    """
    bad = np.flatnonzero(~rem_ok)
    if bad.size == 0:
        return out
    M = np.linalg.inv(Minv) if M is None else np.asarray(M, dtype=float)
    Bc = blocks[cand]
    Ac = None                                                  # the candidates' A_i, when needed
    base = crit.value(M, scales)
    for j in bad:
        Bj = blocks[design[j]]
        if crit.name == "D":
            Mj = M - Bj.T @ Bj
            Lj = cholesky_or_none(Mj)
            if Lj is not None:
                # M without j still positive definite (a prior holds the directions j
                # covered): log det(Mj + A_i) = log det Mj + log det(I + B_i Mj^-1 B_i^T),
                # r x r work per candidate instead of a p x p factorisation.
                F = Bc @ tri_inv(Lj).T                         # B_i L^-T, (c, r, p)
                ok, ld = _small_logdet(np.eye(Bc.shape[1]) + F @ F.transpose(0, 2, 1))
                out[j] = np.where(ok, 2.0 * np.log(np.diag(Lj)).sum() + ld - base, -np.inf)
                continue
        Ac = np.einsum("iap,iaq->ipq", Bc, Bc) if Ac is None else Ac
        Ms = (M - Bj.T @ Bj)[None] + Ac
        sgn, ld = np.linalg.slogdet(Ms)
        okj = sgn > 0
        if crit.name == "D":
            out[j] = np.where(okj, ld - base, -np.inf)
            continue
        vals = np.full(cand.size, np.inf)
        if okj.any():
            inv = np.linalg.inv(Ms[okj])
            vals[okj] = _trace_weight(crit, inv, scales) - base
        out[j] = vals
    return out


def d_swap_side(blocks: Array, design: NDArray[np.int64], Minv: Array
                ) -> tuple[Array, NDArray[np.bool_], Array] | None:
    """The design's side of the D swap scores for r <= 3: ``(Bt^T, removable, log det(I - Q_j))``.

    ``I - Q_j = C_j C_j^T`` (Cholesky) and ``Bt_j = C_j^-1 B_j``, stacked as a (p, k r)
    matrix; None when a factor fails (the general path then scores the swaps).
    """
    N, r, p = blocks.shape
    k = design.size
    Bd = blocks[design]
    Fd = (Bd.reshape(k * r, p) @ Minv).reshape(k, r, p)
    Cm = np.eye(r) - np.matmul(Fd, Bd.transpose(0, 2, 1))
    rem_ok, ld_rem = _small_logdet(Cm)
    # I - Q_j has eigenvalues in [0, 1]; a removal that leaves M numerically singular (e.g. a
    # block of a minimal design, Q_j = I up to rounding) is excluded like an exactly singular one.
    rem_ok &= ld_rem > np.log(REMOVAL_DET_MIN)
    Cm = np.where(rem_ok[:, None, None], Cm, np.eye(r))
    try:
        Ch = np.linalg.cholesky(Cm)
    except np.linalg.LinAlgError:
        return None
    Bt = np.linalg.solve(Ch, Bd)                                # (k, r, p)
    return np.ascontiguousarray(Bt.reshape(k * r, p).T), rem_ok, ld_rem


def _swap_scores_d_small(blocks: Array, cand: NDArray[np.int64], Minv: Array,
                         side: tuple[Array, NDArray[np.bool_], Array]) -> Array:
    """The D swap scores of :func:`swap_scores` for r <= 3, entry by entry.

    With ``side = d_swap_side(...)``, the Schur term is ``R (I - Q_j)^-1 R^T = Rt Rt^T``
    with ``Rt = B_i M^-1 Bt_j^T``: one (c r, p) x (p, k r) product, then the r(r+1)/2
    distinct entries of each r x r matrix and its determinant as whole-array arithmetic
    over all (j, i) pairs -- no batched tiny matmuls or LAPACK calls.
    """
    BtT, rem_ok, ld_rem = side
    N, r, p = blocks.shape
    k = rem_ok.size
    out = np.empty((k, cand.size))
    step = max(1, CHUNK_D_SMALL // (k * r * r))
    for s in range(0, cand.size, step):
        idx = cand[s:s + step]
        c = idx.size
        Bc = blocks[idx]
        Fc = Bc.reshape(c * r, p) @ Minv                        # rows of B_i M^-1
        Qc = np.matmul(Fc.reshape(c, r, p), Bc.transpose(0, 2, 1))  # (c, r, r)
        # Rt[a, b] (c, k) = (row a of B_i M^-1) . (row b of Bt_j): one GEMM, then contiguous slices.
        Rt = np.ascontiguousarray((Fc @ BtT).reshape(c, r, k, r).transpose(1, 3, 0, 2))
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


def addition_gain(blocks: Array, Minv: Array, crit: Criterion, scales: Array) -> Array:
    """Improvement from *adding* each block: ``log det(I + Q_i)`` (D) or
    ``trace((I + Q_i)^-1 B_i W B_i^T)`` (A), ``Q_i = B_i M^-1 B_i^T``.

    Since removing a block never helps (``M + A_i - A_j <= M + A_i``), this bounds the
    improvement of every swap that brings block i in: :func:`.exchange.exchange` uses it to skip candidates.
    """
    c, r, p = blocks.shape
    F = (blocks.reshape(c * r, p) @ Minv).reshape(c, r, p)
    Q = np.matmul(F, blocks.transpose(0, 2, 1)) + np.eye(r)
    if crit.name == "D":
        return _small_logdet(Q)[1]
    W = weight_sandwich(crit, Minv, scales)
    T = np.einsum("iap,ibp->iab", blocks @ W, blocks)
    return _small_trace_solve(Q, T)[1]

