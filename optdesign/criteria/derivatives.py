"""Exact first and second derivatives of the D- and linear criteria with respect to the poses.

Pure numpy (the derivative kernels of the criteria; the NLP backend calls them). The information matrix of a plan is
``M = sum_k J_k^T J_k`` with ``J_k`` the (column-scaled) weighted Jacobian of pose
k, a function of that pose's joints only. With ``D_ka = dJ_k/dq_ka`` and
``H_kab = d^2 J_k / dq_ka dq_kb``:

    dM/dq_ka         = D_ka^T J_k + J_k^T D_ka
    d2M/dq_ka dq_kb  = D_ka^T D_kb + D_kb^T D_ka + J_k^T H_kab + H_kab^T J_k   (same pose)
    d2M/dq_ka dq_lb  = 0                                                          (k != l)

and, with ``G = M^-1``,

    d log det M          = tr(G dM)
    d2 log det M [u, v]  = tr(G d2M_uv) - tr(G dM_u G dM_v)
    d tr(W G)            = -tr(Z dM),  Z = G W G
    d2 tr(W G) [u, v]    = tr(Z dM_u G dM_v) + tr(Z dM_v G dM_u) - tr(Z d2M_uv).

For (X, Y) = (G, G) or (Z, G), with ``Y = R R^T`` and ``X = R Lambda R^T`` (R whitens G
and diagonalises the whitened X), ``tr(X dM_u Y dM_v) = tr(Lambda Psi_u Psi_v)`` with the symmetric ``Psi_u = R^T dM_u R``:
the cross-pose part of the dense Hessian over all m n joint angles is the weighted Gram
matrix of the upper triangles of the Psi_u, one BLAS ``syrk`` of an (m n, p(p+1)/2) array;
the second derivatives of J enter only the same-pose blocks, and only through their
contraction with ``J_k X`` (which the NLP engine asks CasADi for). Far cheaper than automatic
differentiation through a symbolic Cholesky factor, and than forming the r x r traces of
every pose pair.
"""

from __future__ import annotations

from typing import Callable, NamedTuple

import numpy as np
from numpy.typing import NDArray

from .criterion import Criterion, DCriterion, LinearCriterion
from .linalg import cholesky_lower, tri_inv, triangle_weights

__all__ = ["CriterionDerivatives", "criterion_derivatives", "HessianContraction"]

Array = NDArray[np.float64]


class CriterionDerivatives(NamedTuple):
    """Value, gradient (m*n,) and Hessian (m*n, m*n) of a criterion, poses in row-major order."""

    value: float
    grad: Array | None
    hess: Array | None


def _pose_inner(D: Array, C: Array) -> Array:
    """``<D_ka, C_k>`` for every pose variable (k, a), as an (m n,) array (C is (m, r, p))."""
    m, n, r, p = D.shape
    return np.matmul(D.reshape(m, n, r * p), C.reshape(m, r * p, 1)).reshape(m * n)


def _rmul(A: Array, B: Array) -> Array:
    """``A @ B`` over the last axis of A as one 2-d GEMM (numpy loops over stacked 2-d ones)."""
    return (A.reshape(-1, A.shape[-1]) @ B).reshape(A.shape[:-1] + (B.shape[1],))


def _features(J: Array, D: Array, R: Array) -> Array:
    """Upper triangles of ``Psi_u = R^T dM_u R`` for every pose variable u = (k, a).

    ``dM_u = D_u^T J_k + J_k^T D_u``, so ``Psi_u = A_u + A_u^T`` with
    ``A_u = (D_u R)^T (J_k R)`` (one batched (t, r) @ (r, t) product per pose variable).
    Returns the (m n, t(t+1)/2) array of the entries ``i <= j`` (row-major), C-contiguous.
    """
    m, n = D.shape[:2]
    t = R.shape[1]
    A = np.matmul(_rmul(D, R).transpose(0, 1, 3, 2), _rmul(J, R)[:, None]).reshape(m * n, t * t)
    iu0, iu1 = np.triu_indices(t)
    return np.take(A, iu0 * t + iu1, axis=1) + np.take(A, iu1 * t + iu0, axis=1)


def _pair_traces(J: Array, D: Array, R: Array, lam: Array) -> Array:
    """``T[u, v] = tr(X dM_u Y dM_v)`` for every pair of pose variables u = (k, a), v = (l, b).

    ``J`` is (m, r, p), ``D`` is (m, n, r, p); ``Y = R R^T`` and ``X = R Lambda R^T`` with
    ``Lambda = diag(lam)``: R whitens Y and diagonalises the whitened X. Returns the
    symmetric (m*n, m*n) array.

    With ``Psi_u = R^T dM_u R`` (symmetric; :func:`_features` gives its upper triangle),
    ``T[u, v] = tr(Lambda Psi_u Psi_v) = sum_{i<=j} w_ij Psi_u,ij Psi_v,ij`` with
    ``w_ii = lam_i`` and ``w_ij = lam_i + lam_j``: the weighted Gram matrix of the upper
    triangles of the features, one (m n, t(t+1)/2) @ (t(t+1)/2, m n) product (BLAS syrk;
    negative weights, for an indefinite X, in a second one). No (m n r)^2-sized
    intermediate and no copy of more than (m n, t^2) numbers.
    """
    Fu = _features(J, D, R)
    w = triangle_weights(lam)
    pos, neg = w > 0, w < 0
    if pos.all():
        Fu *= np.sqrt(w)
        return Fu @ Fu.T
    Fp = Fu[:, pos] * np.sqrt(w[pos])
    T = Fp @ Fp.T
    if neg.any():
        Fn = Fu[:, neg] * np.sqrt(-w[neg])
        T -= Fn @ Fn.T
    return T


#: ``H(C)`` for the same-pose second-derivative term: ``sum_ij H[k, a, b, i, j] C[k, i, j]``.
HessianContraction = Callable[[Array], Array]


def _subtract_same_pose(T: Array, J: Array, D: Array, H: Array | HessianContraction,
                        X: Array) -> Array:
    """``T - tr(X d2M_uv)``, the second term nonzero only within one pose (in place on T).

    ``tr(X d2M_uv) = 2 (<D_ka X, D_kb> + <H_kab, J_k X>)`` for u = (k, a), v = (k, b). ``H``
    is the (m, n, n, r, p) array of second derivatives of J or a function contracting it
    with an (m, r, p) array (the NLP engine asks CasADi for the contraction only).
    """
    m, n, r, p = D.shape
    Dk = D.reshape(m, n, r * p)
    DX = _rmul(D, X).reshape(m, n, r * p)
    JX = _rmul(J, X)
    if callable(H):
        HJ = H(JX)
    else:
        HJ = np.matmul(H.reshape(m, n * n, r * p), JX.reshape(m, r * p, 1)).reshape(m, n, n)
    blocks = 2.0 * (np.matmul(DX, Dk.transpose(0, 2, 1)) + HJ)
    T4 = T.reshape(m, n, m, n)
    idx = np.arange(m)
    T4[idx, :, idx, :] -= blocks
    return T


def criterion_derivatives(J: Array, D: Array | None, H: Array | HessianContraction | None,
                          criterion: Criterion,
                          weights: Array | None = None, order: int = 2,
                          prior: Array | None = None) -> CriterionDerivatives:
    """Objective to *minimise* for the NLP, with its exact gradient and Hessian.

    Parameters
    ----------
    J : (m, r, p)
        Column-scaled weighted Jacobians of the m poses.
    D : (m, n, r, p) or None
        ``D[k, a] = dJ_k / dq_ka`` (needed when ``order >= 1``).
    H : (m, n, n, r, p), callable or None
        ``H[k, a, b] = d^2 J_k / dq_ka dq_kb`` (needed when ``order >= 2``), or the function
        ``C (m, r, p) -> sum_ij H[k, a, b, i, j] C[k, i, j]`` (m, n, n): only this contraction
        enters the Hessian.
    criterion : Criterion
        D: ``-log det(M) / p``; a linear criterion: ``log tr(W M^-1)``. Both are scale-free,
        so that one IPOPT tolerance fits every robot.
    weights : (p,) or (p, p), optional
        W of a linear criterion in the scaled columns: its diagonal (the A-criterion's squared
        parameter scales over squared column scales) or the full matrix.
    order : {0, 1, 2}
        Highest derivative to compute.
    prior : (p, p), optional
        Information already known (in the scaled columns), added to ``M``: it does not depend
        on the poses, so the derivative formulas are those of ``M`` with ``G = (M0 + M)^-1``.

    Returns
    -------
    CriterionDerivatives
        ``value = inf`` (and no derivatives) when M is not positive definite.
    """
    Jf = J.reshape(-1, J.shape[2])
    M = Jf.T @ Jf
    if prior is not None:
        M = M + prior
    # The kernel's own positive-definiteness test, not criteria.cholesky_or_none: IPOPT needs
    # the objective wherever it is finite, and M here has a unit diagonal by construction.
    L = cholesky_lower(M)
    if L is None:
        return CriterionDerivatives(np.inf, None, None)
    d = np.diag(L)
    if not d.min() > 1e-150:                 # also False for NaN
        return CriterionDerivatives(np.inf, None, None)
    Linv = tri_inv(L)   # p <= ~40: an explicit triangular inverse is cheap and exact enough
    G = Linv.T @ Linv
    if isinstance(criterion, DCriterion):
        return _d_derivatives(J, D, H, G, Linv, d, order)
    if isinstance(criterion, LinearCriterion):
        return _linear_derivatives(J, D, H, G, Linv, weights, order)
    raise ValueError(f"criterion {criterion.name!r} has no NLP derivatives")


def _d_derivatives(J: Array, D: Array | None, H: Array | HessianContraction | None, G: Array,
                   Linv: Array, d: Array, order: int) -> CriterionDerivatives:
    p = J.shape[2]
    value = -2.0 * float(np.sum(np.log(d))) / p
    if order == 0:
        return CriterionDerivatives(value, None, None)
    assert D is not None
    m, n = D.shape[:2]
    # d(-logdet)/dq_ka = -tr(G dM_ka) = -2 <D_ka, J_k G>
    g = -2.0 * _pose_inner(D, _rmul(J, G)) / p
    if order == 1:
        return CriterionDerivatives(value, g, None)
    assert H is not None
    R = np.ascontiguousarray(Linv.T)     # G = R R^T
    hess = _subtract_same_pose(_pair_traces(J, D, R, np.ones(p)), J, D, H, G) / p
    return CriterionDerivatives(value, g, 0.5 * (hess + hess.T))


def _linear_derivatives(J: Array, D: Array | None, H: Array | HessianContraction | None,
                        G: Array, Linv: Array, weights: Array | None,
                        order: int) -> CriterionDerivatives:
    p = J.shape[2]
    w = np.ones(p) if weights is None else np.asarray(weights, dtype=float)
    if w.ndim == 1:
        a = float(np.sum(w * np.diag(G)))
        WG = G * w[None, :]
    else:
        a = float(np.sum(w * G))
        WG = G @ w
    value = float(np.log(a))
    if order == 0:
        return CriterionDerivatives(value, None, None)
    assert D is not None
    m, n = D.shape[:2]
    Z = WG @ G
    ga = -2.0 * _pose_inner(D, _rmul(J, Z))
    g = ga / a
    if order == 1:
        return CriterionDerivatives(value, g, None)
    assert H is not None
    # tr(Z dM_u G dM_v) is symmetric in (u, v). With G = R R^T (R = Linv^T) and the
    # eigen-decomposition R^T W R = U diag(lam) U^T, RU whitens G and Z = (RU) diag(lam) (RU)^T.
    R = Linv.T
    Wt = R.T @ (w[:, None] * R) if w.ndim == 1 else R.T @ w @ R
    lam, U = np.linalg.eigh(0.5 * (Wt + Wt.T))
    T = _pair_traces(J, D, R @ U, lam)
    ha = _subtract_same_pose(2.0 * T, J, D, H, Z)
    hess = ha / a - np.outer(g, g)
    return CriterionDerivatives(value, g, 0.5 * (hess + hess.T))
