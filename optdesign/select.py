"""Backend API for other calibration tools: pick k measurements, with a certificate.

:func:`select` chooses k of N candidate blocks (weighted Jacobians or
regressor rows, (N, r, p)); :func:`select_continuous` chooses k poses in a
box given only a Jacobian callable. Neither needs a robot model. Both return
a :class:`SelectResult` with the exact design, the approximate-design
weights of the relaxation, and a certified bound on what *any* k-point design
can reach (Kiefer-Wolfowitz, see :mod:`optdesign.solvers._design_core`).

Examples
--------
>>> import numpy as np, optdesign
>>> rng = np.random.default_rng(0)
>>> blocks = rng.normal(size=(200, 2, 6))
>>> res = optdesign.select(blocks, k=5, seed=0)
>>> res.indices.shape, res.status in ("optimal", "converged")
((5,), True)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from . import criteria as C
from ._validation import check_array, check_choice, check_int, readonly
from .candidates import KINDS, box_poses
from .errors import InvalidInputError, NotIdentifiableError
from .result import CONVERGED, OPTIMAL, USER_LIMIT
from .solvers import _design_core as core

__all__ = ["SelectResult", "select", "select_continuous", "SELECT_METHODS"]

#: ``"relax"``: relaxation, efficient rounding, exchange polish; ``"exchange"``: Fedorov
#: exchange from greedy and random starts; ``"auto"``: both (the rounded design is one
#: more start of the exchange).
SELECT_METHODS = ("auto", "relax", "exchange")

Array = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class SelectResult:
    """What :func:`select` and :func:`select_continuous` return. All arrays are read-only.

    Attributes
    ----------
    indices : ndarray (k,) of int
        The chosen candidates, sorted (distinct). For :func:`select_continuous`,
        indices into :attr:`candidates` of the design *before* the local polish.
    weights : ndarray (N,)
        The approximate design (relaxation), ``w >= 0``, ``sum w = 1``.
    criterion : str
        ``"D"`` or ``"A"``.
    value : float
        Criterion of the exact design: ``log det M`` (D) or ``trace(S M^-1 S)`` (A),
        in the units of the blocks.
    bounds : Bounds
        Certified bounds for every k-point design from the candidates (or the box):
        ``log_det_max`` and ``a_min``, ``source="relaxation"``.
    efficiency : float
        D-efficiency ``exp((value - log_det_max)/p)`` or A-efficiency ``a_min / value``
        of the design against :attr:`bounds`; 1 means proven optimal.
    status : str
        ``"optimal"`` (efficiency >= 1 - 1e-9), ``"converged"``, or ``"user_limit"``
        (an iteration cap was hit).
    message : str
    method : str
    time_s : float
        Wall-clock time, seconds.
    poses : ndarray (k, n) or None
        The poses (:func:`select_continuous` only).
    candidates : ndarray (N, n) or None
        The candidate poses (:func:`select_continuous` only).
    info : dict
        Details: ``n_candidates``, ``support`` (indices with w > 0), ``relax_gap``
        (KW gap of the weights), ``relax_iterations``, ``swaps``, ``start_values``,
        ``bound`` (the figures behind the bounds), ...
    """

    indices: NDArray[np.int64]
    weights: Array
    criterion: str
    value: float
    bounds: C.Bounds
    efficiency: float
    status: str
    message: str
    method: str
    time_s: float
    poses: Array | None = None
    candidates: Array | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("indices", "weights", "poses", "candidates"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, readonly(v))

    @property
    def k(self) -> int:
        """Number of points chosen."""
        return int(self.indices.size)

    def __repr__(self) -> str:
        # The weights hold one entry per candidate (10^5 of them): show the figures instead.
        return (f"SelectResult(k={self.k}, criterion={self.criterion!r}, status={self.status!r}, "
                f"efficiency={self.efficiency:.6f}, indices={self.indices.tolist()}, "
                f"support={int(np.count_nonzero(self.weights > 0))} of {self.weights.size}, "
                f"method={self.method!r}, time_s={self.time_s:.3f})")


# -- validation --------------------------------------------------------------------------------
def _check_blocks(blocks: Any, where: str) -> Array:
    if isinstance(blocks, (list, tuple)):
        try:
            arrs = [np.atleast_2d(np.asarray(b, dtype=float)) for b in blocks]
        except (TypeError, ValueError):
            raise InvalidInputError(f"The 'blocks' parameter of {where} must be an (N, r, p) array "
                                    f"or a list of (r, p) arrays of numbers.") from None
        if not arrs or len({a.shape for a in arrs}) != 1:
            raise InvalidInputError(f"The 'blocks' parameter of {where} must be a non-empty list of "
                                    f"(r, p) arrays of one shape.")
        blocks = np.stack(arrs)
    arr = check_array(blocks, "blocks", where)
    if arr.ndim == 2:
        arr = arr[:, None, :]
    if arr.ndim != 3 or min(arr.shape) == 0:
        raise InvalidInputError(f"The 'blocks' parameter of {where} must be an (N, r, p) array; "
                                f"got shape {arr.shape}.")
    return arr


def _check_common(k: Any, criterion: Any, scales: Any, method: Any, seed: Any, p: int,
                  where: str) -> tuple[int, str, Array, str, int | None]:
    k = check_int(k, "k", where, minimum=1)
    crit = check_choice(str(criterion).upper() if isinstance(criterion, str) else criterion,
                        "criterion", where, ("D", "A"))
    if scales is None:
        sc = np.ones(p)
    else:
        sc = check_array(scales, "scales", where, shape=(p,))
        if np.any(sc <= 0):
            raise InvalidInputError(f"The 'scales' parameter of {where} must hold numbers > 0. "
                                    f"Got {sc.tolist()} instead.")
    meth = check_choice(method, "method", where, SELECT_METHODS)
    if seed is not None:
        seed = check_int(seed, "seed", where, minimum=0)
    return k, crit, sc, meth, seed


def _check_identifiable(Bn: Array, k: int, where: str) -> None:
    N, r, p = Bn.shape
    if k * r < p:
        raise NotIdentifiableError(
            f"Too few poses to identify the parameters: {k} x {r} rows for {p} parameters in {where}; "
            f"k must be at least {-(-p // r)}.")
    M = C.information_matrix(Bn) / N
    ev = np.linalg.eigvalsh(M)
    rank = int(np.sum(ev > 1e-10 * max(ev[-1], 1e-300)))
    if rank < p:
        raise NotIdentifiableError(f"The candidates of {where} cannot identify all parameters: their "
                                   f"information has rank {rank} of {p}.")


# -- the shared pipeline -----------------------------------------------------------------------
def _other(criterion: str) -> str:
    return "A" if criterion == "D" else "D"


def _figures(Bn: Array, w: Array, crit: str, scales: Array) -> tuple[float, float]:
    """(criterion value, max sensitivity) of weights w over the blocks (normalised units)."""
    val, smax, _ = core._gap(Bn, w, crit, scales)
    return val, smax


def _bounds_from(fig: dict[str, tuple[float, float]], p: int, k: int, c: float) -> C.Bounds:
    """Bounds in the caller's units from the normalised KW figures of both criteria."""
    ld_n, a_n = core.kw_bounds(fig["D"][0], fig["D"][1], fig["A"][0], fig["A"][1], p, k)
    # blocks were multiplied by c: M_n = c^2 M, so log det shifts by 2p log c and A scales by c^2.
    return C.Bounds(float(ld_n - 2 * p * np.log(c)), float(a_n * c * c), "relaxation")


def _value(M: Array, crit: str, scales: Array) -> float:
    return core.criterion_value(M, crit, scales)


def _efficiency(value: float, bounds: C.Bounds, crit: str, p: int) -> float:
    if crit == "D":
        return C.d_efficiency(value, bounds.log_det_max, p)
    return C.a_efficiency(value, bounds.a_min)


def _round_start(Bn: Array, w: Array, k: int, crit: str, scales: Array,
                 pool: NDArray[np.int64]) -> NDArray[np.int64]:
    """Efficient rounding of w to k counts, as distinct points, completed greedily to k."""
    counts = core.efficient_rounding(w, k)
    pts = np.flatnonzero(counts)
    pts = pts[np.argsort(-w[pts], kind="stable")][:k]
    if pts.size < k:  # repeated counts: the extra replicates become the best other candidates
        pts = core.greedy(Bn, k, crit, scales, 1e-8, start=pts, pool=pool)
    return np.asarray(pts, dtype=np.int64)


def _exact(Bn: Array, w: Array, k: int, crit: str, scales: Array, method: str,
           rng: np.random.Generator, starts: int, max_swaps: int, pool_size: int,
           where: str = "select") -> tuple[core.ExchangeOutcome, NDArray[np.int64]]:
    """The exact design of k distinct candidates for ``method``; returns (outcome, pool)."""
    N, r, p = Bn.shape
    if k > N:
        raise InvalidInputError(f"The 'k' parameter of {where} must be an int <= the number of "
                                f"candidates ({N}). Got {k} instead.")
    if method == "exchange" or N <= pool_size:
        pool = np.arange(N)
    else:
        # Large N: exchange among the relaxation's support and the highest-sensitivity points.
        Li = core._chol_inv(C.information_matrix(Bn, w))
        s = core.sensitivity(Bn, Li, crit, scales)
        top = np.argsort(-s)[:pool_size]
        pool = np.union1d(np.flatnonzero(w > 0), top)
    if method == "exchange":
        out = core.exchange(Bn, k, crit, scales, starts=starts, rng=rng, pool=pool, max_swaps=max_swaps)
    else:
        init = [_round_start(Bn, w, k, crit, scales, pool)]
        n_starts = 1 if method == "relax" else starts
        out = core.exchange(Bn, k, crit, scales, starts=n_starts, rng=rng, init=init, pool=pool,
                            max_swaps=max_swaps)
    return out, pool


def _status(eff: float, hit_limit: bool) -> tuple[str, str]:
    if eff >= 1 - 1e-9:
        return OPTIMAL, "The design reaches the relaxation bound: it is optimal."
    if hit_limit:
        return USER_LIMIT, "An iteration cap stopped the exchange; the design is the best found."
    return CONVERGED, (f"Converged; efficiency {eff:.6f} against the relaxation bound (the exact "
                       f"optimum lies between the two).")


def _relax(Bn: Array, crit: str, scales: Array, solver: str, tol: float, max_iter: int,
           w0: Array | None = None) -> core.RelaxOutcome:
    if solver == "cvxpy":
        return core.relax_cvxpy(Bn, crit, scales)
    return core.relax(Bn, crit, scales, tol=tol, max_iter=max_iter, w0=w0)


@core.with_single_blas_thread
def select(blocks: Array | Sequence[Array], k: int, criterion: str = "D",
           scales: Array | None = None, method: str = "auto", seed: int | None = None, *,
           starts: int = 8, relax_solver: str = "numpy", tol: float = 1e-7,
           max_iter: int = 2000, max_swaps: int = 1000, pool_size: int = 2000) -> SelectResult:
    """Choose k of N candidate blocks for a D- or A-optimal design, with a certificate.

    Parameters
    ----------
    blocks : array (N, r, p), or list of N arrays (r, p)
        Weighted Jacobians (rows divided by their noise std) or regressor rows
        of the candidates; a 2-D (N, p) array means one row per candidate.
    k : int
        Number of distinct candidates to choose (``k * r >= p``).
    criterion : {"D", "A"}
        D: maximise ``log det M``; A: minimise ``trace(S M^-1 S)``,
        ``M = sum_chosen B_i^T B_i``.
    scales : array (p,), optional
        ``S = diag(scales)`` of the A-criterion (ones by default).
    method : {"auto", "relax", "exchange"}
        ``"relax"``: relaxation, efficient rounding (Pukelsheim-Rieder), exchange polish;
        ``"exchange"``: Fedorov exchange from ``starts`` greedy/random starts;
        ``"auto"``: the rounded relaxation plus ``starts`` exchange starts.
    seed : int, optional
        Seed of the random starts; the same seed gives the same result.
    starts : int
        Exchange starts (besides the rounded relaxation).
    relax_solver : {"numpy", "cvxpy"}
        Barrier Newton with column generation (numpy), or cvxpy + Clarabel.
    tol : float
        Target Kiefer-Wolfowitz gap of the relaxation. The bound is valid for any gap
        (it includes it); 1e-7 loosens the D-efficiency figure by about 1e-7/p and halves
        the Newton steps of 1e-9 (0.9 s instead of 1.5 s for 1000 UR5 candidates).
    max_iter, max_swaps : int
        Caps on Newton steps and exchange swaps (status ``"user_limit"`` when hit).
    pool_size : int
        For N above this, the exchange of ``"relax"``/``"auto"`` runs over the
        relaxation's support and the ``pool_size`` highest-sensitivity candidates.

    Returns
    -------
    SelectResult
        ``bounds`` hold for *every* choice of k candidates (repeats allowed):
        ``log det M <= bounds.log_det_max`` and ``trace(S M^-1 S) >= bounds.a_min``.

    Raises
    ------
    InvalidInputError
        A malformed argument (one-line message naming it).
    NotIdentifiableError
        ``k * r < p``, or the candidates together cannot identify all parameters.
    """
    t0 = time.perf_counter()
    where = "select"
    B = _check_blocks(blocks, where)
    N, r, p = B.shape
    k, crit, sc, meth, seed = _check_common(k, criterion, scales, method, seed, p, where)
    relax_solver = check_choice(relax_solver, "relax_solver", where, ("numpy", "cvxpy"))
    starts = check_int(starts, "starts", where, minimum=1)
    if k > N:
        raise InvalidInputError(f"The 'k' parameter of select must be an int <= the number of "
                                f"candidates ({N}). Got {k} instead.")
    Bn, c = core.normalise(B)
    _check_identifiable(Bn, k, where)
    rng = np.random.default_rng(seed)
    rel = _relax(Bn, crit, sc, relax_solver, tol, max_iter)
    fig = {crit: (rel.value, rel.sens_max), _other(crit): _figures(Bn, rel.weights, _other(crit), sc)}
    bounds = _bounds_from(fig, p, k, c)
    out, pool = _exact(Bn, rel.weights, k, crit, sc, meth, rng, starts, max_swaps, pool_size)
    value = _value(C.information_matrix(B[out.indices]), crit, sc)
    eff = _efficiency(value, bounds, crit, p)
    status, msg = _status(eff, out.hit_limit or (not rel.converged and rel.iterations >= max_iter))
    info = _info(N, rel, out, pool, fig, p, k)
    return SelectResult(indices=out.indices, weights=rel.weights, criterion=crit, value=value,
                        bounds=bounds, efficiency=eff, status=status, message=msg, method=meth,
                        time_s=time.perf_counter() - t0, info=info)


def _info(N: int, rel: core.RelaxOutcome, out: core.ExchangeOutcome, pool: NDArray[np.int64],
          fig: dict[str, tuple[float, float]], p: int, k: int) -> dict[str, Any]:
    return {
        "n_candidates": int(N),
        "support": np.flatnonzero(rel.weights > 0),
        "relax_gap": rel.gap,
        "iterations": {"newton": rel.iterations, "swaps": out.swaps},
        "relax_iterations": rel.iterations,
        "relax_converged": rel.converged,
        "swaps": out.swaps,
        "start_values_normalised": list(out.start_values),
        "exchange_pool": int(pool.size),
        "bound": {"k": k, "p": p, "D_value_normalised": fig["D"][0], "max_d": fig["D"][1],
                  "A_value_normalised": fig["A"][0], "max_g": fig["A"][1]},
    }


# -- continuous ----------------------------------------------------------------------------------
def _batched(jac_fn: Callable[[Array], Array], lower: Array, upper: Array,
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


def _fd_blocks(jac: Callable[[Array], Array], q: Array, lower: Array, upper: Array,
               h: float = 1e-6) -> tuple[Array, Array]:
    """Blocks at poses q (m, n) and their derivatives by central differences, in one call.

    Returns ``B`` (m, r, p) and ``dB`` (m, n, r, p); the step is one-sided at a limit.
    """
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


def _box_max(jac: Callable[[Array], Array], lower: Array, upper: Array, T: Array, q0: Array,
             maxiter: int = 60) -> tuple[Array, Array]:
    """Local maxima of ``s(q) = ||B(q) T||_F^2`` in the box from each start in q0 (L-BFGS-B).

    ``T = L^-T`` gives the D-sensitivity d(q, w), ``T = M^-1 S`` the A-sensitivity g(q, w).
    Gradients from central differences of the Jacobian. Returns (poses, values).

    All starts are searched together as one separable problem ``max sum_j s(q_j)``
    (its local maxima are tuples of local maxima of s): one batched Jacobian call per
    iteration instead of one per start, which is most of the cost on spatial arms
    (a call of 13 poses costs about as much as one of 100). A start whose pose is
    still improving when the joint search stops is finished on its own.
    """
    from scipy.optimize import minimize

    q0 = np.atleast_2d(np.asarray(q0, dtype=float))
    m, n = q0.shape
    lo = np.tile(lower, m)
    hi = np.tile(upper, m)

    def each(x: Array) -> tuple[Array, Array]:
        B, dB = _fd_blocks(jac, x.reshape(-1, n), lower, upper)
        BT = B @ T                                              # (m, r, p)
        vals = np.einsum("krq,krq->k", BT, BT)
        grad = 2.0 * np.einsum("krq,kjrq->kj", BT, dB @ T)
        return vals, grad

    def fun(x: Array) -> tuple[float, Array]:
        vals, grad = each(x)
        return -float(vals.sum()), -grad.ravel()

    res = minimize(fun, q0.ravel(), jac=True, method="L-BFGS-B", bounds=list(zip(lo, hi)),
                   options={"maxiter": maxiter * 2, "ftol": 1e-13, "gtol": 1e-7})
    x = np.clip(res.x, lo, hi).reshape(m, n)
    vals, grad = each(x.ravel())
    # Projected gradient per start: the joint stop (ftol on the sum) may leave one start
    # short of its maximum; finish those one by one (rare).
    pg = np.where(((x <= lower) & (grad < 0)) | ((x >= upper) & (grad > 0)), 0.0, grad)
    bad = np.flatnonzero(np.max(np.abs(pg), axis=1) > 1e-5 * np.maximum(1.0, vals))
    for j in bad:
        rj = minimize(lambda y: (lambda v, g: (-float(v[0]), -g[0]))(*each(y)), x[j], jac=True,
                      method="L-BFGS-B", bounds=list(zip(lower, upper)),
                      options={"maxiter": maxiter})
        xj = np.clip(rj.x, lower, upper)
        vj = each(xj)[0][0]
        if vj > vals[j]:
            x[j], vals[j] = xj, vj
    return x, vals


def _polish(jac: Callable[[Array], Array], lower: Array, upper: Array, q0: Array, crit: str,
            scales: Array, maxiter: int = 200) -> Array:
    """Local optimisation of all k poses together (L-BFGS-B in the box); returns the better poses.

    ``d log det M / d q_kj = 2 <B_k M^-1, dB_k/dq_kj>`` and
    ``d trace(S M^-1 S) / d q_kj = -2 <B_k W, dB_k/dq_kj>``, ``W = M^-1 S^2 M^-1``.
    """
    from scipy.optimize import minimize

    k, n = q0.shape
    lo = np.tile(lower, k)
    hi = np.tile(upper, k)

    def fun(x: Array) -> tuple[float, Array]:
        q = x.reshape(k, n)
        B, dB = _fd_blocks(jac, q, lower, upper)
        M = C.information_matrix(B)
        L = C._cholesky(M)
        if L is None:
            return 1e30, np.zeros_like(x)
        Li = C._tri_inv(L)
        Minv = Li.T @ Li
        if crit == "D":
            val = -2.0 * float(np.sum(np.log(np.diag(L))))
            G = B @ Minv
            grad = -2.0 * np.einsum("krp,kjrp->kj", G, dB)
        else:
            # Relative to the start value: A-values in m^2 are ~1e-8, far below L-BFGS-B's
            # absolute gradient tolerance.
            W = Minv @ (scales[:, None] ** 2 * Minv) / a0
            val = float(np.trace(W @ M))
            grad = -2.0 * np.einsum("krp,kjrp->kj", B @ W, dB)
        return val, grad.ravel()

    a0 = 1.0
    if crit == "A":
        a0 = C.a_value(C.information_matrix(jac(q0)), scales)
        if not np.isfinite(a0):
            return q0
    f0 = fun(q0.ravel())[0]
    res = minimize(fun, q0.ravel(), jac=True, method="L-BFGS-B", bounds=list(zip(lo, hi)),
                   options={"maxiter": maxiter, "ftol": 1e-15, "gtol": 1e-11})
    x = np.clip(res.x, lo, hi)
    return x.reshape(k, n) if fun(x)[0] < f0 else q0


def _top_distinct(s: Array, q: Array, m: int) -> Array:
    """Poses of the m highest values of s, skipping near-duplicates."""
    order = np.argsort(-s)
    chosen: list[int] = []
    for i in order:
        if all(np.max(np.abs(q[i] - q[j])) > 1e-6 for j in chosen):
            chosen.append(int(i))
        if len(chosen) >= m:
            break
    return q[chosen]


def _sens_T(Bn: Array, w: Array, crit: str, scales: Array) -> Array:
    """The matrix T with ``sensitivity = ||B T||_F^2`` at weights w."""
    Li = core._chol_inv(C.information_matrix(Bn, w))
    return Li.T if crit == "D" else (Li.T @ Li) * scales[None, :]


def _certify_box(jacn: Callable[[Array], Array], lower: Array, upper: Array, q_c: Array,
                 Bn: Array, w: Array, crit: str, scales: Array, box_starts: int
                 ) -> tuple[float, float, Array, Array]:
    """(value, max sensitivity over candidates and local box maxima, local poses, local values)."""
    T = _sens_T(Bn, w, crit, scales)
    X = Bn.reshape(-1, Bn.shape[2]) @ T
    s = np.einsum("ij,ij->i", X, X).reshape(Bn.shape[0], -1).sum(axis=1)
    starts_q = _top_distinct(s, q_c, box_starts)
    q_loc, s_loc = _box_max(jacn, lower, upper, T, starts_q)
    val = _value(C.information_matrix(Bn, w), crit, scales)
    return val, float(max(s.max(), s_loc.max())), q_loc, s_loc


@core.with_single_blas_thread
def continuous_design(jac: Callable[[Array], Array], lo: Array, hi: Array, q_c: Array, B: Array,
                      k: int, crit: str, sc: Array, meth: str, rng: np.random.Generator, *,
                      box_rounds: int = 3, box_starts: int = 8, polish: bool = True,
                      starts: int = 8, tol: float = 1e-7, max_iter: int = 2000,
                      max_swaps: int = 1000, pool_size: int = 2000, polish_designs: int = 3,
                      where: str = "select_continuous") -> SelectResult:
    """The pipeline of :func:`select_continuous` on given candidates (inputs already checked).

    ``jac`` is batched, ``q_c`` (N, n) the candidate poses and ``B = jac(q_c)``.
    Shared with the registry methods ``exchange`` and ``relax``, which build the
    candidates from a model (:func:`optdesign.candidates.make_candidates`).
    """
    t0 = time.perf_counter()
    p = B.shape[2]
    Bn, c = core.normalise(B)
    _check_identifiable(Bn, k, where)

    def jacn(q: Array) -> Array:
        return c * jac(q)

    w0 = None
    added = 0
    rounds_done = 0
    for rnd in range(box_rounds + 1):
        rel = core.relax(Bn, crit, sc, tol=tol, max_iter=max_iter, w0=w0)
        val, smax, q_loc, s_loc = _certify_box(jacn, lo, hi, q_c, Bn, rel.weights, crit, sc, box_starts)
        ref = p if crit == "D" else val
        rounds_done = rnd
        better = s_loc > max(rel.sens_max, ref) * (1 + tol)
        if not better.any() or rnd == box_rounds:
            break
        # A pose of the box beats every candidate: add it and solve the relaxation again.
        q_new = q_loc[better]
        q_c = np.concatenate([q_c, q_new])
        Bn = np.concatenate([Bn, jacn(q_new)])
        w0 = np.concatenate([rel.weights, np.zeros(q_new.shape[0])])
        added += int(q_new.shape[0])
    fig = {crit: (val, smax)}
    o = _other(crit)
    v_o, s_o, _, _ = _certify_box(jacn, lo, hi, q_c, Bn, rel.weights, o, sc, box_starts)
    fig[o] = (v_o, s_o)
    bounds = _bounds_from(fig, p, k, c)
    out, pool = _exact(Bn, rel.weights, k, crit, sc, meth, rng, starts, max_swaps, pool_size, where)
    poses = q_c[out.indices]
    value = _value(C.information_matrix(jac(poses)), crit, sc)
    if polish:
        # Polish the best few distinct exchange optima: the best discrete design need not
        # lead to the best continuous one.
        for d in out.designs[:polish_designs]:
            cand_q = _polish(jac, lo, hi, q_c[d], crit, sc)
            v = _value(C.information_matrix(jac(cand_q)), crit, sc)
            if (v > value) if crit == "D" else (v < value):
                poses, value = cand_q, v
    eff = _efficiency(value, bounds, crit, p)
    status, msg = _status(eff, out.hit_limit or (not rel.converged and rel.iterations >= max_iter))
    info = _info(q_c.shape[0], rel, out, pool, fig, p, k)
    info.update(box_rounds=rounds_done, box_added=added, polished=bool(polish),
                relax_gap_box=float((smax / (p if crit == "D" else val)) - 1.0))
    return SelectResult(indices=out.indices, weights=rel.weights, criterion=crit, value=value,
                        bounds=bounds, efficiency=eff, status=status, message=msg, method=meth,
                        time_s=time.perf_counter() - t0, poses=poses, candidates=q_c, info=info)


@core.with_single_blas_thread
def select_continuous(jac_fn: Callable[[Array], Array], lower: Array, upper: Array, k: int,
                      criterion: str = "D", scales: Array | None = None, method: str = "auto",
                      seed: int | None = None, *, n_candidates: int = 2000,
                      kinds: Sequence[str] = KINDS, candidates: Array | None = None,
                      box_rounds: int = 3, box_starts: int = 8, polish: bool = True,
                      starts: int = 8, tol: float = 1e-7, max_iter: int = 2000,
                      max_swaps: int = 1000, pool_size: int = 2000) -> SelectResult:
    """Choose k poses in a box for a D- or A-optimal design, given only a Jacobian callable.

    Candidates (grid, limit vertices and random poses in the box, plus any
    given) are scored by the relaxation; the Kiefer-Wolfowitz sensitivity is
    then maximised over the *box* by L-BFGS-B from the best candidates, and
    any pose beating the candidates joins them and the relaxation is solved
    again (up to ``box_rounds`` times). The exact design comes from rounding
    and exchange over the candidates, then (``polish=True``) all k poses are
    optimised together by L-BFGS-B inside the box.

    The bound is certified over the box *to the accuracy of the local search*:
    it holds if the largest sensitivity in the box is at one of the local
    maxima found (or at a candidate). A missed global maximum of the
    sensitivity would make the bound too low.

    Parameters
    ----------
    jac_fn : callable
        ``f(q)``: (n,) -> (r, p), or batched (m, n) -> (m, r, p) (detected);
        the weighted Jacobian (rows divided by their noise std).
    lower, upper : array (n,)
        The box.
    k : int
        Number of poses.
    criterion, scales, method, seed, starts, tol, max_iter, max_swaps, pool_size
        As in :func:`select`.
    n_candidates : int
        About this many candidate poses (:func:`optdesign.candidates.box_poses`).
    kinds : sequence of {"grid", "vertices", "random"}
    candidates : array (m, n), optional
        Extra candidate poses (e.g. a known good plan).
    box_rounds : int
        Rounds of adding box maxima of the sensitivity as candidates.
    box_starts : int
        Starts of each local search of the sensitivity.
    polish : bool
        Optimise the k poses locally at the end.

    Returns
    -------
    SelectResult
        With ``poses`` (k, n) and ``candidates`` (N, n).
    """
    t0 = time.perf_counter()
    where = "select_continuous"
    if not callable(jac_fn):
        raise InvalidInputError(f"The 'jac_fn' parameter of {where} must be callable. "
                                f"Got {type(jac_fn).__name__} instead.")
    lo = check_array(lower, "lower", where, ndim=1)
    hi = check_array(upper, "upper", where, shape=(lo.size,))
    if np.any(lo > hi):
        j = int(np.flatnonzero(lo > hi)[0])
        raise InvalidInputError(f"The 'lower' parameter of {where} must be <= 'upper'; "
                                f"coordinate {j} has {lo[j]} > {hi[j]}.")
    n_candidates = check_int(n_candidates, "n_candidates", where, minimum=1)
    box_rounds = check_int(box_rounds, "box_rounds", where, minimum=0)
    box_starts = check_int(box_starts, "box_starts", where, minimum=1)
    jac, r, p = _batched(jac_fn, lo, hi, where)
    k, crit, sc, meth, seed = _check_common(k, criterion, scales, method, seed, p, where)
    starts = check_int(starts, "starts", where, minimum=1)
    rng = np.random.default_rng(seed)
    q_c, _ = box_poses(lo, hi, n_candidates, kinds, rng)
    if candidates is not None:
        extra = check_array(candidates, "candidates", where, shape=(None, lo.size))
        q_c = np.concatenate([np.clip(extra, lo, hi), q_c])
    res = continuous_design(jac, lo, hi, q_c, jac(q_c), k, crit, sc, meth, rng,
                            box_rounds=box_rounds, box_starts=box_starts, polish=polish,
                            starts=starts, tol=tol, max_iter=max_iter, max_swaps=max_swaps,
                            pool_size=pool_size, where=where)
    return replace(res, time_s=time.perf_counter() - t0)
