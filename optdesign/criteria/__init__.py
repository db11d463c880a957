"""Every fact about the optimality criteria: information matrix, values, bounds, certificates.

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

Modules: :mod:`.linalg` (the one singularity test and the matrix functions),
:mod:`.bounds` (:class:`Bounds`, :func:`tightest`, the one optimality tolerance) and
:mod:`.criterion` (the :class:`Criterion` objects; :func:`get` converts a name once).
"""

from __future__ import annotations

from .bounds import (ESTIMATE, OPTIMAL_TOL, PROVEN, Bounds, a_efficiency, d_efficiency,
                     hadamard_bounds, is_optimal, tightest, widest)
from .criterion import (CRITERIA, A, Criterion, D, DCriterion, E, ECriterion, LinearCriterion,
                        get, task_criterion)
from .linalg import (PIVOT_TOL, a_value, cholesky_or_none, covariance, e_value, eq4_residual,
                     information_matrix, inverse_factor, linear_value, log_det, singular_detail, tri_inv)

# Older private spellings, kept while callers move to the public names.
_cholesky = cholesky_or_none
_tri_inv = tri_inv

__all__ = [
    "information_matrix", "log_det", "covariance", "singular_detail", "a_value", "e_value",
    "linear_value", "cholesky_or_none", "tri_inv", "inverse_factor", "PIVOT_TOL", "eq4_residual",
    "Bounds", "tightest", "hadamard_bounds", "d_efficiency", "a_efficiency", "OPTIMAL_TOL",
    "is_optimal", "widest", "PROVEN", "ESTIMATE",
    "Criterion", "DCriterion", "LinearCriterion", "ECriterion", "D", "A", "E", "get",
    "task_criterion", "CRITERIA",
]
