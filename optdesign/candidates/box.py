"""Design in a continuous box: batched Jacobians, finite differences, the box certificate, polish.

The KW certificate of a relaxation over candidate poses holds over the whole box when no pose
of the box has a larger sensitivity than the candidates: :func:`box_max` searches the
sensitivity locally (L-BFGS-B) from the best candidates, and :func:`certify_box` returns the
largest value found. :func:`polish_in_box` moves the k poses of an exact design together.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from .. import criteria as C
from .._lbfgsb import lbfgsb
from ..criteria import Criterion
from ..errors import InvalidInputError
from .relax import information

__all__ = ["BoxJacobian", "batched_jacobian", "fd_blocks", "box_max", "polish_in_box", "top_distinct",
           "certify_box"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class BoxJacobian:
    """A batched Jacobian ``(m, n) -> (m, r, p)`` with, optionally, its exact derivatives.

    Attributes
    ----------
    jacobian : callable
        ``q (m, n) -> B (m, r, p)``.
    derivatives : callable or None
        ``q (m, n) -> (B, dB)`` with ``dB`` (m, n, r, p), exact; None: central differences
        (:func:`fd_blocks`).
    """

    jacobian: Callable[[Array], Array]
    derivatives: Callable[[Array], tuple[Array, Array]] | None = None

    def __call__(self, q: Array) -> Array:
        return self.jacobian(q)


def batched_jacobian(jac_fn: Callable[[Array], Array], lower: Array, upper: Array,
             where: str) -> tuple[Callable[[Array], Array], int, int]:
    """A batched ``(m, n) -> (m, r, p)`` form of ``jac_fn``, detecting which form it has.

    ``jac_fn`` is called on one pose (n,) and on two different poses (2, n): it is
    taken as batched only if the second call returns the two single-pose results.
    """
    q0 = lower + 0.37 * (upper - lower)
    q1 = lower + 0.71 * (upper - lower)

    def single(q: Array) -> Array:
        a = np.asarray(jac_fn(q.copy()), dtype=float)
        if a.ndim == 3 and a.shape[0] == 1:   # a batched callable given one pose
            a = a[0]
        return a[None, :] if a.ndim == 1 else a

    try:
        one = single(q0)
    except InvalidInputError:
        raise  # the caller's checked jac_fn said what is wrong with its output
    except Exception as e:  # noqa: BLE001 - a batched-only callable; try (2, n) below
        one, err = None, e
    pair = None
    try:
        pair = np.asarray(jac_fn(np.stack([q0, q1])), dtype=float)
        if pair.ndim == 2 and one is not None and one.shape[0] == 1:
            pair = pair[:, None, :]
    except Exception:  # noqa: BLE001 - not batched
        pair = None
    if one is None:
        if pair is None or pair.ndim != 3 or pair.shape[0] != 2:
            raise InvalidInputError(f"The 'jac_fn' parameter of {where} failed on a pose inside the "
                                    f"box: {err}") from None
        one = pair[0]
    if one.ndim != 2:
        raise InvalidInputError(f"The 'jac_fn' parameter of {where} must return an (r, p) array for "
                                f"one pose (n,), or (m, r, p) for poses (m, n). Got shape {one.shape}.")
    r, p = one.shape
    if pair is not None and pair.shape == (2, r, p) and np.allclose(pair[0], one, rtol=1e-10, atol=0):
        two = single(q1)
        if two.shape == (r, p) and np.allclose(pair[1], two, rtol=1e-10, atol=0):
            squeeze = pair.ndim == 3 and np.asarray(jac_fn(np.stack([q0, q1]))).ndim == 2

            def batched(q: Array) -> Array:
                out = np.asarray(jac_fn(np.atleast_2d(q)), dtype=float)
                return out[:, None, :] if squeeze else out

            return batched, r, p

    def looped(q: Array) -> Array:
        return np.stack([single(qi) for qi in np.atleast_2d(q)])

    return looped, r, p


def fd_blocks(jac: Callable[[Array], Array], q: Array, lower: Array, upper: Array,
               h: float = 1e-6) -> tuple[Array, Array]:
    """Blocks at poses q (m, n) and their derivatives by central differences, in one call.

    Returns ``B`` (m, r, p) and ``dB`` (m, n, r, p); the step is one-sided at a limit
    (pass infinite limits for a periodic joint: its steps are never cut). A
    :class:`BoxJacobian` with exact ``derivatives`` gives them instead.
    """
    if isinstance(jac, BoxJacobian) and jac.derivatives is not None:
        return jac.derivatives(q)
    m, n = q.shape
    E = np.eye(n) * h
    qp = np.minimum(q[:, None, :] + E[None], upper)
    qm = np.maximum(q[:, None, :] - E[None], lower)
    allq = np.concatenate([q, qp.reshape(-1, n), qm.reshape(-1, n)])
    out = jac(allq)
    B = out[:m]
    Bp = out[m:m + m * n].reshape(m, n, *B.shape[1:])
    Bm = out[m + m * n:].reshape(m, n, *B.shape[1:])
    dq = (qp - qm)[:, np.arange(n), np.arange(n)]            # (m, n), > 0 unless the range is 0
    dB = (Bp - Bm) / np.where(dq > 0, dq, 1.0)[:, :, None, None]
    return B, dB


def wrap_periodic(q: Array, lower: Array, upper: Array, periodic: Array | None) -> Array:
    """q with its periodic joints wrapped back into [lower, lower + 2 pi), the others clipped."""
    q = np.array(q, dtype=float)
    if periodic is not None and np.any(periodic):
        per = np.asarray(periodic, dtype=bool)
        q[..., per] = lower[per] + np.mod(q[..., per] - lower[per], 2 * np.pi)
    return np.clip(q, lower, upper)


def search_limits(lower: Array, upper: Array, periodic: Array | None) -> tuple[Array, Array]:
    """The limits of a local search: none for a periodic joint (M is 2 pi-periodic in it).

    A box limit of a joint spanning a full turn is no constraint on what the design can
    reach, but as a bound it is a wall: a search that drifts to -180 deg cannot go on to
    +179 deg and stops short of the maximum (the mistake the NLP avoids the same way).
    """
    if periodic is None or not np.any(periodic):
        return lower, upper
    per = np.asarray(periodic, dtype=bool)
    return np.where(per, -np.inf, lower), np.where(per, np.inf, upper)


def box_max(jac: Callable[[Array], Array], lower: Array, upper: Array, T: Array, q0: Array,
             maxiter: int = 60, periodic: Array | None = None) -> tuple[Array, Array]:
    """Local maxima of ``s(q) = ||B(q) T||_F^2`` in the box from each start in q0 (L-BFGS-B).

    ``T = L^-T`` gives the D-sensitivity d(q, w), ``T = M^-1 S`` the A-sensitivity g(q, w).
    Gradients from central differences of the Jacobian. Returns (poses, values).

    All starts are searched together as one separable problem ``max sum_j s(q_j)``
    (its local maxima are tuples of local maxima of s): one batched Jacobian call per
    iteration instead of one per start, which is most of the cost on spatial arms
    (a call of 13 poses costs about as much as one of 100). A start whose pose is
    still improving when the joint search stops is finished on its own. ``periodic``
    (n,) marks joints searched without limits and wrapped back into the box.
    """
    box_lo, box_hi = lower, upper
    lower, upper = search_limits(lower, upper, periodic)
    q0 = np.atleast_2d(np.asarray(q0, dtype=float))
    m, n = q0.shape
    lo = np.tile(lower, m)
    hi = np.tile(upper, m)

    def each(x: Array) -> tuple[Array, Array]:
        B, dB = fd_blocks(jac, x.reshape(-1, n), lower, upper)
        BT = B @ T                                              # (m, r, p)
        vals = np.einsum("krq,krq->k", BT, BT)
        grad = 2.0 * np.einsum("krq,kjrq->kj", BT, dB @ T)
        return vals, grad

    def fun(x: Array) -> tuple[float, Array]:
        vals, grad = each(x)
        return -float(vals.sum()), -grad.ravel()

    res = lbfgsb(fun, q0.ravel(), lo, hi, maxiter=maxiter * 2, ftol=1e-13, gtol=1e-7)
    x = np.clip(res.x, lo, hi).reshape(m, n)
    vals, grad = each(x.ravel())
    # Projected gradient per start: the joint stop (ftol on the sum) may leave one start
    # short of its maximum; finish those one by one (rare).
    pg = np.where(((x <= lower) & (grad < 0)) | ((x >= upper) & (grad > 0)), 0.0, grad)
    bad = np.flatnonzero(np.max(np.abs(pg), axis=1) > 1e-5 * np.maximum(1.0, vals))
    for j in bad:
        rj = lbfgsb(lambda y: (lambda v, g: (-float(v[0]), -g[0]))(*each(y)), x[j], lower, upper,
                    maxiter=maxiter)
        xj = np.clip(rj.x, lower, upper)
        vj = each(xj)[0][0]
        if vj > vals[j]:
            x[j], vals[j] = xj, vj
    return wrap_periodic(x, box_lo, box_hi, periodic), vals


def polish_in_box(jac: Callable[[Array], Array], lower: Array, upper: Array, q0: Array,
                  crit: Criterion, scales: Array, maxiter: int = 200,
                  prior: Array | None = None, weights: Array | None = None,
                  periodic: Array | None = None, gtol: float = 1e-11) -> Array:
    """Local optimisation of all k poses together (L-BFGS-B in the box); returns the better poses.

    ``d log det M / d q_kj = 2 w_k <B_k M^-1, dB_k/dq_kj>`` and
    ``d trace(W M^-1) / d q_kj = -2 w_k <B_k G, dB_k/dq_kj>``, ``G = M^-1 W M^-1``, with
    ``M = prior + sum_k w_k B_k^T B_k`` (``prior`` in the units of ``jac``; ``w = 1`` for an
    exact design, the relaxation's weights to move the support of an approximate one).
    ``periodic`` (n,) marks joints moved without limits and wrapped back into the box.
    """
    from .swap_kernels import polish_objective

    box_lo, box_hi = lower, upper
    lower, upper = search_limits(lower, upper, periodic)
    k, n = q0.shape
    lo = np.tile(lower, k)
    hi = np.tile(upper, k)
    sw = None if weights is None else np.sqrt(np.asarray(weights, dtype=float))

    def info(B: Array) -> Array:
        M = C.information_matrix(B)
        return M if prior is None else M + prior

    def fun(x: Array) -> tuple[float, Array]:
        q = x.reshape(k, n)
        B, dB = fd_blocks(jac, q, lower, upper)
        if sw is not None:
            B, dB = B * sw[:, None, None], dB * sw[:, None, None, None]
        M = info(B)
        L = C.cholesky_or_none(M)
        if L is None:
            return 1e30, np.zeros_like(x)
        Li = C.tri_inv(L)
        Minv = Li.T @ Li
        # Relative to the start value for a linear criterion: A-values in m^2 are ~1e-8, far
        # below L-BFGS-B's absolute gradient tolerance.
        val, G = polish_objective(crit, L, Minv, M, scales, a0)
        grad = -2.0 * np.einsum("krp,kjrp->kj", B @ G, dB)
        return val, grad.ravel()

    a0 = 1.0
    if crit.minimise:
        B0 = jac(q0)
        a0 = crit.value(info(B0 if sw is None else B0 * sw[:, None, None]), scales)
        if not np.isfinite(a0):
            return q0
    f0 = fun(q0.ravel())[0]
    res = lbfgsb(fun, q0.ravel(), lo, hi, maxiter=maxiter, ftol=1e-15, gtol=gtol)
    x = np.clip(res.x, lo, hi)
    if not fun(x)[0] < f0:
        return q0
    return wrap_periodic(x.reshape(k, n), box_lo, box_hi, periodic)


def top_distinct(s: Array, q: Array, m: int) -> Array:
    """Poses of the m highest values of s, skipping near-duplicates."""
    order = np.argsort(-s)
    chosen: list[int] = []
    for i in order:
        if all(np.max(np.abs(q[i] - q[j])) > 1e-6 for j in chosen):
            chosen.append(int(i))
        if len(chosen) >= m:
            break
    return q[chosen]


def certify_box(jacn: Callable[[Array], Array], lower: Array, upper: Array, q_c: Array,
                Bn: Array, w: Array, crit: Criterion, scales: Array, box_starts: int,
                prior: Array | None = None, periodic: Array | None = None
                ) -> tuple[float, float, Array, Array, float]:
    """(value, KW figure, local poses, local values, prior term) of weights w over the box.

    The KW figure is the largest sensitivity over the candidates and the local box maxima
    plus the prior's term t0 (:func:`.certificate.figures`); the local values are the
    sensitivities alone; t0 is 0 without a prior.
    """
    from .certificate import prior_block

    L = C.cholesky_or_none(information(Bn, w, prior))
    assert L is not None, "the relaxation's information is positive definite"
    Li = C.tri_inv(L)
    s = crit.sensitivity(Bn, Li, scales)
    T = crit_factor(crit, Li, scales)
    # Start from the most sensitive candidates and from the heaviest support points: the
    # sensitivity's box maxima sit near both (a support point off its local maximum is
    # where the relaxation over the candidates is short of the one over the box).
    heavy = np.argsort(-w)[:box_starts]
    heavy = heavy[w[heavy] > 0]
    starts_q = np.unique(np.concatenate([top_distinct(s, q_c, box_starts), q_c[heavy]]), axis=0)
    q_loc, s_loc = box_max(jacn, lower, upper, T, starts_q, periodic=periodic)
    val = crit.value(information(Bn, w, prior), scales)
    t0 = 0.0 if prior is None else float(crit.sensitivity(prior_block(prior)[None], Li, scales)[0])
    return val, float(max(s.max(), s_loc.max())) + t0, q_loc, s_loc, t0


def crit_factor(crit: Criterion, Li: Array, scales: Array) -> Array:
    """The matrix T with ``sensitivity = ||B T||_F^2`` (``L^-T`` for D, ``M^-1 S`` for A)."""
    return crit._sensitivity_factor(Li, scales)
