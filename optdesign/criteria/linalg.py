"""Linear algebra of information matrices: the one singularity test, log det, covariance.

``blocks`` are (m, r, p) weighted Jacobians, ``M = sum_k B_k^T B_k`` the Fisher information;
the conventions of the criteria are in :mod:`optdesign.criteria`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import NotIdentifiableError

__all__ = [
    "information_matrix",
    "PIVOT_TOL",
    "cholesky_or_none",
    "cholesky_lower",
    "tri_inv",
    "triangle_weights",
    "inverse_factor",
    "log_det",
    "covariance",
    "singular_detail",
    "a_value",
    "linear_value",
    "e_value",
    "eq4_residual",
]


def information_matrix(blocks: NDArray[np.float64],
                       weights: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """``M = sum_k w_k B_k^T B_k`` for blocks (m, r, p); ``weights`` default to 1."""
    b = np.asarray(blocks, dtype=float)
    if b.ndim == 2:
        b = b[:, None, :]
    m, r, p = b.shape
    flat = b.reshape(m * r, p)
    # One BLAS product (einsum with three operands does not reach BLAS and was the hot spot
    # of the relaxation: 2.4 s of 8.7 s on a UR5).
    if weights is None:
        return flat.T @ flat
    w = np.repeat(np.asarray(weights, dtype=float), r)
    return (flat * w[:, None]).T @ flat


#: Smallest pivot accepted in the Cholesky factor of the correlation form of M. Its square
#: bounds the smallest eigenvalue of the correlation matrix: below 1e-14 (a condition number
#: past 1e14) double precision cannot tell M from a singular matrix.
PIVOT_TOL = 1e-7


def cholesky_or_none(M: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """Lower Cholesky factor of M, or None when M is not numerically positive definite.

    This is the package's one test of singularity: every criterion, bound and check asks it.

    The test is made on the correlation form ``D^-1/2 M D^-1/2`` (D = diag M), so it does not
    depend on the units of the parameters.
    """
    M = np.asarray(M, dtype=float)
    d = np.diag(M)
    if not np.all(np.isfinite(M)) or np.any(d <= 0):
        return None
    s = np.sqrt(d)
    try:
        L = np.linalg.cholesky(M / s[:, None] / s[None, :])
    except np.linalg.LinAlgError:
        return None
    if np.diag(L).min() < PIVOT_TOL:
        return None
    return L * s[:, None]


def inverse_factor(M: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """``L^-1`` for ``M = L L^T`` (None when M is not numerically positive definite)."""
    L = cholesky_or_none(M)
    return None if L is None else tri_inv(L)


def log_det(M: NDArray[np.float64]) -> float:
    """``log det M`` from a Cholesky factor; ``-inf`` when M is singular."""
    L = cholesky_or_none(np.asarray(M, dtype=float))
    if L is None:
        return -np.inf
    return float(2.0 * np.sum(np.log(np.diag(L))))


def covariance(M: NDArray[np.float64], names: tuple[str, ...] | None = None) -> NDArray[np.float64]:
    """``M^-1``; raises :class:`NotIdentifiableError` when M is singular."""
    M = np.asarray(M, dtype=float)
    L = cholesky_or_none(M)
    if L is None:
        raise NotIdentifiableError(
            f"The information matrix is singular ({singular_detail(M, names)}): this plan cannot "
            f"identify all parameters. Add poses or vary the joints more.")
    Linv = tri_inv(L)
    return Linv.T @ Linv


def singular_detail(M: NDArray[np.float64], names: tuple[str, ...] | None = None) -> str:
    """``"rank r of p; the weakest direction involves a, b"``: what a singular M cannot see.

    Parameters
    ----------
    M : ndarray (p, p)
        A singular (or nearly singular) information matrix.
    names : tuple of str, optional
        Parameter names, to name the (up to three) largest entries of the weakest eigenvector.

    Returns
    -------
    str
        One clause for an error message.
    """
    w, V = np.linalg.eigh(np.asarray(M, dtype=float))
    rank = int(np.sum(w > 1e-10 * max(w.max(), 1e-300)))
    text = f"rank {rank} of {w.size}"
    if names is not None:
        v = np.abs(V[:, 0])
        top = [names[i] for i in np.argsort(v)[::-1][:3] if v[i] > 0.1]
        text += f"; the weakest direction involves {', '.join(top)}"
    return text


def tri_inv(L: NDArray[np.float64]) -> NDArray[np.float64]:
    """``L^-1`` of a lower triangular L (LAPACK trtri)."""
    Li, info = _lapack().dtrtri(np.asarray(L, dtype=float), lower=1)
    if info != 0:
        raise np.linalg.LinAlgError("singular triangular factor")
    return Li


def triangle_weights(lam: NDArray[np.float64]) -> NDArray[np.float64]:
    """Weights of the upper-triangle entries (i <= j, row-major, as ``np.triu_indices``) with
    ``tr(diag(lam) C D) = sum_{i<=j} w_ij C_ij D_ij`` for symmetric C, D: ``lam_i`` on the
    diagonal, ``lam_i + lam_j`` off it. The Gram matrix of weighted triangles is then one
    product of half the size (the NLP Hessian, the relaxation's Newton step)."""
    iu0, iu1 = np.triu_indices(lam.size)
    return np.where(iu0 == iu1, lam[iu0], lam[iu0] + lam[iu1])


def cholesky_lower(M: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """The lower Cholesky factor of M by LAPACK potrf (upper triangle zero), or None when the
    factorisation fails; no pivot tolerance (:func:`cholesky_or_none` is the singularity
    test). The kernels of the NLP call it thousands of times: numpy's wrapper costs ~5x more."""
    L, info = _lapack().dpotrf(np.asarray(M, dtype=float), lower=1, clean=1)
    return L if info == 0 else None


_LAPACK: list = []


def _lapack():  # noqa: ANN202 - scipy.linalg.lapack, imported on first use
    if not _LAPACK:
        from scipy.linalg import lapack

        _LAPACK.append(lapack)
    return _LAPACK[0]


def a_value(M: NDArray[np.float64], scales: NDArray[np.float64]) -> float:
    """``trace(S M^-1 S)``, m^2; ``inf`` when M is singular."""
    L = cholesky_or_none(np.asarray(M, dtype=float))
    if L is None:
        return np.inf
    X = tri_inv(L) * np.asarray(scales, dtype=float)[None, :]
    return float(np.sum(X * X))


def linear_value(M: NDArray[np.float64], W: NDArray[np.float64]) -> float:
    """``trace(W M^-1)`` for a symmetric positive semi-definite W; ``inf`` when M is singular.

    The A-criterion is the case ``W = S^2``; the task-pose criterion sums ``J^T J`` over
    the task poses.
    """
    L = cholesky_or_none(np.asarray(M, dtype=float))
    if L is None:
        return np.inf
    Li = tri_inv(L)
    return float(np.sum((Li @ np.asarray(W, dtype=float)) * Li))


def e_value(M: NDArray[np.float64], scales: NDArray[np.float64]) -> float:
    """Smallest eigenvalue of ``S^-1 M S^-1``, 1/m^2."""
    s = 1.0 / np.asarray(scales, dtype=float)
    return float(np.linalg.eigvalsh(M * s[:, None] * s[None, :])[0])


def eq4_residual(q: Any) -> float:
    """Residual of the seed paper's optimality conditions (4) for a planar plan.

    The largest of ``|sum_k cos(q_j^k + ... + q_i^k)|`` and
    ``|sum_k sin(q_j^k + ... + q_i^k)|`` over ``2 <= j <= i <= n``; zero exactly
    when the planar information matrix is diagonal. Dimensionless (a sum of m
    unit vectors); 0.0 for a 1-link chain.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    n = q.shape[1]
    worst = 0.0
    for j in range(1, n):
        # partial[:, i-j] = q_j + ... + q_i for i = j..n-1 (0-based columns)
        partial = np.cumsum(q[:, j:], axis=1)
        s = np.exp(1j * partial).sum(axis=0)
        worst = max(worst, float(np.max(np.abs(s.real))), float(np.max(np.abs(s.imag))))
    return worst
