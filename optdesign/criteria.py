"""Information matrix, covariance and the optimality criteria, with their bounds.

Conventions
-----------
* ``blocks`` is an (m, r, p) array of *weighted* Jacobians (each row divided by
  its noise std), so ``M = sum_k B_k^T B_k`` is the Fisher information matrix
  (eq. 2-3 of the seed paper with the noise folded in) and ``M^-1`` is the
  covariance of the least-squares estimate, in SI units.
* D-criterion: ``log det M`` (larger is better).
* A-criterion: ``trace(S M^-1 S)`` with ``S = diag(param_scales)``: the sum of
  the variances of the *scaled* parameters, all in m^2 (an angle is scaled by
  the lever arm it acts through; for the planar model, its link length).
  Smaller is better.
* E-criterion: smallest eigenvalue of the scaled information ``S^-1 M S^-1``
  (1/m^2, larger is better).
* Efficiencies compare a plan with an upper bound on what any plan with the
  same number of poses can reach: ``D-eff = exp((log det M - log det bound)/p)``
  and ``A-eff = A_bound / A``; both are 1 for a plan that reaches the bound.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import NotIdentifiableError

__all__ = [
    "information_matrix",
    "log_det",
    "covariance",
    "singular_detail",
    "a_value",
    "e_value",
    "Bounds",
    "hadamard_bounds",
    "d_efficiency",
    "a_efficiency",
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


def _cholesky(M: NDArray[np.float64]) -> NDArray[np.float64] | None:
    """Lower Cholesky factor of M, or None when M is not numerically positive definite.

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


def log_det(M: NDArray[np.float64]) -> float:
    """``log det M`` from a Cholesky factor; ``-inf`` when M is singular."""
    L = _cholesky(np.asarray(M, dtype=float))
    if L is None:
        return -np.inf
    return float(2.0 * np.sum(np.log(np.diag(L))))


def covariance(M: NDArray[np.float64], names: tuple[str, ...] | None = None) -> NDArray[np.float64]:
    """``M^-1``; raises :class:`NotIdentifiableError` when M is singular."""
    M = np.asarray(M, dtype=float)
    L = _cholesky(M)
    if L is None:
        raise NotIdentifiableError(
            f"The information matrix is singular ({singular_detail(M, names)}): this plan cannot "
            f"identify all parameters. Add poses or vary the joints more.")
    Linv = _tri_inv(L)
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


def _tri_inv(L: NDArray[np.float64]) -> NDArray[np.float64]:
    from scipy.linalg import solve_triangular

    return solve_triangular(L, np.eye(L.shape[0]), lower=True)


def a_value(M: NDArray[np.float64], scales: NDArray[np.float64]) -> float:
    """``trace(S M^-1 S)``, m^2; ``inf`` when M is singular."""
    L = _cholesky(np.asarray(M, dtype=float))
    if L is None:
        return np.inf
    X = _tri_inv(L) * np.asarray(scales, dtype=float)[None, :]
    return float(np.sum(X * X))


def e_value(M: NDArray[np.float64], scales: NDArray[np.float64]) -> float:
    """Smallest eigenvalue of ``S^-1 M S^-1``, 1/m^2."""
    s = 1.0 / np.asarray(scales, dtype=float)
    return float(np.linalg.eigvalsh(M * s[:, None] * s[None, :])[0])


@dataclass(frozen=True)
class Bounds:
    """Certified bounds for plans of ``m`` poses.

    Attributes
    ----------
    log_det_max : float
        No plan of m poses has ``log det M`` above this.
    a_min : float
        No plan of m poses has an A-value (m^2) below this.
    source : str
        Where the bound comes from (``"hadamard"``, ``"relaxation"``, ...).
    """

    log_det_max: float
    a_min: float
    source: str


def hadamard_bounds(diag_per_pose: NDArray[np.float64] | None, m: int,
                    scales: NDArray[np.float64]) -> Bounds | None:
    """Closed-form bounds for models whose information diagonal does not depend on the poses.

    With ``diag(M) = m d`` for every plan, Hadamard's inequality gives
    ``det M <= prod(m d)``, and ``(M^-1)_ii >= 1 / M_ii`` gives
    ``trace(S M^-1 S) >= sum s_i^2 / (m d_i)``; both hold with equality exactly
    when M is diagonal (eq. 4 of the seed paper for the planar chain).
    """
    if diag_per_pose is None:
        return None
    d = m * np.asarray(diag_per_pose, dtype=float)
    s = np.asarray(scales, dtype=float)
    return Bounds(float(np.sum(np.log(d))), float(np.sum(s ** 2 / d)), "hadamard")


def d_efficiency(logdet: float, logdet_max: float, p: int) -> float:
    """``(det M / det_max)^(1/p)``, in [0, 1] when the bound is valid."""
    if not np.isfinite(logdet):
        return 0.0
    return float(np.exp((logdet - logdet_max) / p))


def a_efficiency(a: float, a_min: float) -> float:
    """``A_min / A``, in [0, 1] when the bound is valid."""
    if not np.isfinite(a) or a <= 0:
        return 0.0
    return float(a_min / a)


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
