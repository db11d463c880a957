"""The candidate-design pipeline: relax -> certify -> round -> exchange (-> box search, polish).

:func:`design_on_blocks` chooses k of N candidate blocks; :func:`design_in_box` does the same
over candidate poses of a box given a batched Jacobian, certifying the bound over the whole
box and polishing the poses. Both take checked inputs and a :class:`CandidateSettings`, and
return an :class:`EngineOutcome` in the caller's units; the public facades
(:func:`optdesign.select`, :func:`optdesign.select_continuous`, the ``exchange`` and
``relax`` methods) only validate, call one of them and wrap the outcome.

Methods: ``"exchange"`` (Fedorov exchange from greedy and random starts over all candidates)
and ``"relax"`` (the rounded relaxation is one more start of the same exchange, over the
relaxation's support and the highest-sensitivity candidates when there are many).
On candidate blocks (:func:`design_on_blocks`) the relax exchange is staged: its starts run
over the relaxation's heavy support and the most sensitive candidates (a few hundred; the
best swaps come from there), random starts drawn partly by the weights, and the best two
results are exchanged again over the whole pool, so the design returned is a local optimum
over every candidate. The certificate is always computed over all candidates.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from .. import criteria as C
from .._threads import with_single_blas_thread
from ..criteria import Bounds, Criterion
from ..errors import InvalidInputError, NotIdentifiableError
from .box import certify_box, polish_in_box
from .certificate import bounds_for, figures
from .feasible_box import certify_feasible
from . import large as _large
from .exchange import ExchangeOutcome, exchange, refine
from .relax import RelaxOutcome, chol_inv, information, kw_threshold, relax, relax_cvxpy
from .poses import Feasible
from .rounding import round_start
from .scaling import normalise
from .settings import CandidateSettings

__all__ = ["EngineOutcome", "design_on_blocks", "design_in_box", "ENGINE_METHODS"]

Array = NDArray[np.float64]
Index = NDArray[np.int64]

#: The pipelines: exchange only, or the rounded relaxation plus exchange from all starts.
ENGINE_METHODS = ("relax", "exchange")
#: Eigenvalue ratio below which candidates' information counts as rank deficient.
RANK_TOL = 1e-10
#: The criteria whose relaxation bounds are always reported (besides the optimised one).
REPORTED = (C.D, C.A)


@dataclass(frozen=True, eq=False)
class EngineOutcome:
    """An exact design from the pipeline, with its relaxation and certificate.

    Attributes
    ----------
    indices : (k,) sorted indices of the chosen candidates (new ones only)
    value : float
        Criterion of the design in the caller's units, prior included.
    bounds : Bounds
        Certified bounds for every design of k (new) poses, caller's units.
    efficiency : float or None
    hit_limit : bool
        An iteration cap stopped the relaxation or the exchange.
    relax, exact : RelaxOutcome, ExchangeOutcome
    pool : (P,) the candidates the exchange could choose
    poses, candidates : (k, n) and (N, n) arrays (box search only)
    info : dict
    """

    indices: Index
    value: float
    bounds: Bounds
    efficiency: float | None
    hit_limit: bool
    relax: RelaxOutcome
    exact: ExchangeOutcome
    pool: Index
    poses: Array | None = None
    candidates: Array | None = None
    info: dict[str, Any] = field(default_factory=dict)


def check_identifiable(Bn: Array, k: int, where: str, prior: Array | None = None,
                       mean_info: Array | None = None) -> None:
    """Raise unless k of the candidates (with the prior) can identify all p parameters.

    ``mean_info``: the candidates' mean information ``sum_i A_i / N``, when the caller has it.
    """
    N, r, p = Bn.shape
    known = 0 if prior is None else int(np.linalg.matrix_rank(prior))
    if k * r + known < p:
        extra = "" if prior is None else f" with a prior of rank {known}"
        raise NotIdentifiableError(
            f"Too few poses to identify the parameters: {k} x {r} rows for {p} parameters in "
            f"{where}{extra}; k must be at least {-(-(p - known) // r)}.")
    M = C.information_matrix(Bn) / N if mean_info is None else mean_info
    M = M + (0.0 if prior is None else prior)
    ev = np.linalg.eigvalsh(M)
    rank = int(np.sum(ev > RANK_TOL * max(ev[-1], 1e-300)))
    if rank < p:
        raise NotIdentifiableError(f"The candidates of {where} cannot identify all parameters: their "
                                   f"information has rank {rank} of {p}.")


def check_count(N: int, k: int, where: str, exclude: Index | None = None) -> None:
    """Raise unless k distinct candidates remain to choose from."""
    n_free = N - (0 if exclude is None else np.unique(exclude).size)
    if k > n_free:
        raise InvalidInputError(f"The 'k' parameter of {where} must be an int <= the number of "
                                f"candidates ({n_free}). Got {k} instead.")


def _relax(Bn: Array, crit: Criterion, scales: Array, st: CandidateSettings,
           w0: Array | None = None, prior: Array | None = None,
           tol: float | None = None) -> RelaxOutcome:
    if st.relax_solver == "cvxpy":
        return relax_cvxpy(Bn, crit, scales, prior=prior)
    return relax(Bn, crit, scales, tol=st.tol if tol is None else tol, max_iter=st.max_iter,
                 w0=w0, prior=prior)


def _full_pool(w: Array, sens: Callable[[], Array], method: str, st: CandidateSettings) -> Index:
    """All candidates, or (relax, more than ``st.pool_size``) the support of w and the
    ``pool_size`` candidates of highest sensitivity ``sens()`` (d_i(w); g_i for a linear
    criterion)."""
    N = w.size
    if method == "exchange" or N <= st.pool_size:
        return np.arange(N)
    top = np.argsort(-sens(), kind="stable")[:st.pool_size]
    return np.union1d(np.flatnonzero(w > 0), top)


#: Staged exchange: the starts run over the heavy support and the START_POOL_P p (at least
#: START_POOL_MIN) most sensitive candidates; the REFINED best distinct results are then
#: exchanged over the whole pool, so the design returned is a local optimum over it.
START_POOL_P, START_POOL_MIN, REFINED = 6, 150, 2
#: Support points lighter than this fraction of the heaviest do not join the start pool.
START_POOL_REL = 1e-3
#: Share of the uniform draw in the random starts' draw (the rest by the weights).
DRAW_FLOOR: float | None = 0.5


def _start_pool(w: Array, sens: Callable[[], Array], p: int, full: Index) -> Index:
    """The candidates the starts of the staged exchange may choose (a subset of ``full``)."""
    size = max(START_POOL_MIN, START_POOL_P * p)
    if full.size <= 2 * size:
        return full
    top = full[np.argsort(-sens()[full], kind="stable")[:size]]
    heavy = np.flatnonzero(w > START_POOL_REL * w.max())
    return np.intersect1d(np.union1d(heavy, top), full)


def _exact(Bn: Array, w: Array, k: int, crit: Criterion, scales: Array, method: str,
           rng: np.random.Generator, st: CandidateSettings, where: str,
           prior: Array | None, prior_k: Array | None, exclude: Index | None,
           staged: bool = False, sens_all: Array | None = None) -> tuple[ExchangeOutcome, Index]:
    """The exact design of k distinct candidates for ``method``; returns (outcome, pool).

    ``staged`` (relax only): the starts run over a smaller pool (:func:`_start_pool`) and
    the best few results are exchanged again over the whole pool. ``sens_all``: the
    sensitivities at w, when the caller has them.
    """
    cache: list[Array] = [] if sens_all is None else [np.asarray(sens_all, dtype=float)]

    def sens() -> Array:
        """The sensitivity of every candidate at w, computed once when first needed."""
        if not cache:
            cache.append(crit.sensitivity(Bn, chol_inv(information(Bn, w, prior_k)), scales))
        return cache[0]

    pool = _full_pool(w, sens, method, st)
    if exclude is not None:
        pool = np.setdiff1d(pool, exclude)
    kw = dict(pool=pool, max_swaps=st.max_swaps, prior=prior)
    if method == "exchange":
        return exchange(Bn, k, crit, scales, starts=st.starts, rng=rng, **kw), pool
    small = _start_pool(w, sens, Bn.shape[2], pool) if staged else pool
    if small.size < k:
        small = pool
    init = [round_start(Bn, w, k, crit, scales, small, prior)]
    draw = None
    if staged and DRAW_FLOOR is not None:
        # Random starts drawn by the relaxation's weights (plus a floor: every candidate of
        # the start pool can be drawn) start nearer the good basins.
        draw = w[small] / max(w[small].sum(), 1e-300) + DRAW_FLOOR / small.size
        draw /= draw.sum()
    out = exchange(Bn, k, crit, scales, starts=st.starts, rng=rng, init=init,
                   plain=small.size == pool.size, draw=draw, **dict(kw, pool=small))
    if small.size == pool.size:
        return out, pool
    fin = refine(Bn, list(out.designs[:REFINED]), crit, scales, **kw)
    return ExchangeOutcome(fin.indices, fin.value, out.swaps + fin.swaps,
                           out.hit_limit or fin.hit_limit, out.start_values,
                           fin.designs + tuple(out.designs[REFINED:])), pool


#: Relaxations of recent candidate sets (:func:`_relaxed`), most recent last.
_RELAXED: dict[tuple[Any, ...], tuple[RelaxOutcome, dict[Criterion, tuple[float, float]]]] = {}
_RELAXED_SIZE = 4


def _relaxed(Bn: Array, crit: Criterion, scales: Array, st: CandidateSettings,
             prior_k: Array | None) -> tuple[RelaxOutcome, dict[Criterion, tuple[float, float]]]:
    """The relaxation of the candidates and its figures for every reported criterion.

    Without a prior it does not depend on k (the weights sum to one; k only scales the
    bounds), so choosing several k from the same candidates (a sweep) relaxes them once:
    kept per digest of the normalised blocks, criterion, scales and relaxation settings.
    """
    import hashlib

    key = None
    if prior_k is None:
        h = hashlib.blake2b(np.ascontiguousarray(Bn).tobytes(), digest_size=16)
        h.update(np.ascontiguousarray(scales, dtype=float).tobytes())
        key = (h.hexdigest(), Bn.shape, crit, st.relax_solver, st.tol, st.max_iter)
        hit = _RELAXED.pop(key, None)
        if hit is not None:
            _RELAXED[key] = hit
            return hit
    rel = _relax(Bn, crit, scales, st, prior=prior_k)
    rel.weights.setflags(write=False)
    fig = _figures_all(Bn, rel, crit, scales, prior_k)
    if key is not None:
        _RELAXED[key] = (rel, fig)
        while len(_RELAXED) > _RELAXED_SIZE:
            _RELAXED.pop(next(iter(_RELAXED)))
    return rel, fig


def _figures_all(Bn: Array, rel: RelaxOutcome, crit: Criterion, scales: Array,
                 prior_k: Array | None) -> dict[Criterion, tuple[float, float]]:
    fig = {crit: (rel.value, rel.sens_max)}
    for other in REPORTED:
        if other is not crit:
            fig[other] = figures(Bn, rel.weights, other, scales, prior_k)
    return fig


def _info(N: int, rel: RelaxOutcome, out: ExchangeOutcome, pool: Index,
          fig: dict[Criterion, tuple[float, float]], p: int, k: int) -> dict[str, Any]:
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
        "bound": {"k": k, "p": p, "D_value_normalised": fig[C.D][0], "max_d": fig[C.D][1],
                  "A_value_normalised": fig[C.A][0], "max_g": fig[C.A][1]},
    }


def _value(B: Array, crit: Criterion, scales: Array, prior: Array | None) -> float:
    M = C.information_matrix(B)
    return crit.value(M if prior is None else M + prior, scales)


@with_single_blas_thread
def design_on_blocks(B: Array, k: int, crit: Criterion, scales: Array, settings: CandidateSettings,
                     rng: np.random.Generator, method: str = "relax", *,
                     prior: Array | None = None, exclude: Index | None = None,
                     where: str = "select") -> EngineOutcome:
    """Choose k of the candidate blocks B (N, r, p), caller's units, inputs checked.

    ``prior`` (p, p) is the information already known (caller's units), added to every
    design's; ``exclude`` lists candidates that may not be chosen (e.g. already measured).
    Above :data:`.large.LARGE_N` candidates (numpy relaxation) the chunked pipeline of
    :mod:`.pipeline_large` runs instead: the blocks are never copied whole, the relaxation is
    screened, and the design is never worse than the same pipeline's on a subsample.
    """
    N, r, p = B.shape
    if N > _large.LARGE_N and settings.relax_solver == "numpy":
        from .pipeline_large import design_large

        return design_large(B, k, crit, scales, settings, rng, method, prior, exclude, where)
    check_count(N, k, where, exclude)
    Bn, scale = normalise(B)
    prior_n = scale.information(prior)
    check_identifiable(Bn, k, where, prior_n)
    prior_k = None if prior_n is None else prior_n / k
    rel, fig = _relaxed(Bn, crit, scales, settings, prior_k)
    bounds = scale.bounds(bounds_for(fig, p, k), "relaxation")
    out, pool = _exact(Bn, rel.weights, k, crit, scales, method, rng, settings, where, prior_n,
                       prior_k, exclude, staged=True)
    value = _value(B[out.indices], crit, scales, prior)
    hit = out.hit_limit or (not rel.converged and rel.iterations >= settings.max_iter)
    return EngineOutcome(out.indices, value, bounds, crit.efficiency(value, bounds, p), hit, rel,
                         out, pool, info=_info(N, rel, out, pool, fig, p, k))


#: Support points lighter than this fraction of the heaviest are not moved (barrier residue).
MOVE_REL = 1e-3
#: Moved support points closer than this (rad or m, every joint) are merged, weights summed.
MERGE_TOL = 1e-3
#: L-BFGS-B iterations of one move of the support (the next round moves it further).
MOVE_ITER = 60


def _move_support(jacn: Callable[[Array], Array], lo: Array, hi: Array, q_c: Array, w: Array,
                  crit: Criterion, scales: Array, prior_k: Array | None,
                  periodic: Array | None, feasible: Feasible | None
                  ) -> tuple[Array, Array, Array]:
    """The support points of w moved together, weights fixed (local ascent of the criterion).

    Returns (support indices that moved, their new poses, their weights), near-duplicate new
    poses merged. Moving the support is what makes the relaxation converge over the box: a
    fixed candidate set, even a fine one, leaves every support point a little off its local
    maximum of the sensitivity.
    """
    sup = np.flatnonzero(w > MOVE_REL * w.max())
    q_new = polish_in_box(jacn, lo, hi, q_c[sup], crit, scales, maxiter=MOVE_ITER, prior=prior_k,
                          weights=w[sup], periodic=periodic, gtol=1e-9)
    moved = np.max(np.abs(q_new - q_c[sup]), axis=1) > 1e-9
    if feasible is not None and moved.any():
        moved[moved] = np.asarray(feasible(q_new[moved]), dtype=bool)
    sup, q_new, w_new = sup[moved], q_new[moved], w[sup][moved]
    # Points moving to the same local maximum become one (fewer, heavier columns keep the
    # relaxation's active set small).
    keep = np.ones(sup.size, dtype=bool)
    for i in range(sup.size):
        if keep[i]:
            near = np.flatnonzero(keep & (np.max(np.abs(q_new - q_new[i]), axis=1) < MERGE_TOL))
            near = near[near != i]
            w_new[i] += w_new[near].sum()
            keep[near] = False
    return sup, q_new[keep], w_new[keep]


def _box_rounds(jacn: Callable[[Array], Array], lo: Array, hi: Array, q_c: Array, Bn: Array,
                crit: Criterion, scales: Array, st: CandidateSettings, prior_k: Array | None,
                feasible: Feasible | None = None, periodic: Array | None = None
                ) -> tuple[RelaxOutcome, float, float, Array, Array, int, int]:
    """Relax; until the KW gap over the box is ``st.kw_gap``: move the support, add box maxima.

    Each round moves the support points (their weights go with them to the moved copies, a
    warm start of the next relaxation) and adds every local box maximum of the sensitivity
    that beats the candidates. With a ``feasible`` filter only feasible poses join.
    """
    p = Bn.shape[2]
    w0 = None
    added = rounds_done = 0
    tol = st.tol
    for rnd in range(st.box_rounds + 1):
        rel = _relax(Bn, crit, scales, st, w0, prior_k, tol)   # cvxpy ignores the warm start
        val, smax, q_loc, s_loc, t0 = certify_feasible(jacn, lo, hi, q_c, Bn, rel.weights, crit,
                                                       scales, st.box_starts, prior_k, feasible,
                                                       periodic)
        rounds_done = rnd
        gap = crit.kw_gap(val, smax, p)
        if gap <= st.kw_gap or rnd == st.box_rounds:
            break
        # The next relaxation only needs to follow the box gap: a candidate gap far below it
        # buys nothing in the bound (every tolerance gives a valid one).
        tol = max(st.tol, min(0.01 * gap, 0.01 * st.kw_gap))
        # Compare sensitivities without the prior's term t0 (the same for every pose): the
        # best candidate's and the KW threshold (p for D, the value for a linear criterion).
        ref = kw_threshold(crit, val, p)
        better = s_loc > max(rel.sens_max - t0, ref - t0) * (1 + st.tol)
        if feasible is not None and better.any():
            better &= np.asarray(feasible(q_loc), dtype=bool)
        w = rel.weights.copy()
        sup, q_mv, w_mv = _move_support(jacn, lo, hi, q_c, w, crit, scales, prior_k, periodic,
                                        feasible)
        q_new = np.concatenate([q_mv, q_loc[better]])
        if q_new.shape[0] == 0:
            break
        w_new = np.concatenate([w_mv, np.zeros(int(better.sum()))])
        w[sup] = 0.0
        q_c = np.concatenate([q_c, q_new])
        Bn = np.concatenate([Bn, jacn(q_new)])
        w0 = np.concatenate([w, w_new])
        added += int(q_new.shape[0])
    return rel, val, smax, q_c, Bn, rounds_done, added


@with_single_blas_thread
def design_in_box(jac: Callable[[Array], Array], lo: Array, hi: Array, q_c: Array, B: Array,
                  k: int, crit: Criterion, scales: Array, settings: CandidateSettings,
                  rng: np.random.Generator, method: str = "relax", *,
                  prior: Array | None = None, feasible: Feasible | None = None,
                  periodic: Array | None = None,
                  where: str = "select_continuous") -> EngineOutcome:
    """Choose k poses in the box [lo, hi] from candidate poses q_c (N, n), ``B = jac(q_c)``.

    ``jac`` is batched (m, n) -> (m, r, p); with a ``derivatives`` attribute (``q -> (B,
    dB)``, dB (m, n, r, p)) the local searches use those exact derivatives instead of central
    differences. The bound is certified over the box to the
    accuracy of the local search of the sensitivity; with ``settings.polish`` the best few
    distinct exchange optima are polished together in the box. ``feasible`` (optional,
    ``q -> bool (m,)``): the candidates are taken as feasible already; box maxima and
    polished plans are kept only when it accepts them. ``periodic`` (optional, (n,) bool)
    marks joints spanning a full turn in which the blocks are 2 pi-periodic: the local
    searches do not stop at their limits.
    """
    p = B.shape[2]
    check_count(B.shape[0], k, where)
    Bn, scale = normalise(B)
    prior_n = scale.information(prior)
    check_identifiable(Bn, k, where, prior_n)
    prior_k = None if prior_n is None else prior_n / k

    def jacn(q: Array) -> Array:
        return scale.blocks(jac(q))

    exact = getattr(jac, "derivatives", None)
    if exact is not None:        # the exact derivatives, in the same units (box.fd_blocks)
        jacn.derivatives = lambda q: tuple(scale.blocks(a) for a in exact(q))  # type: ignore[attr-defined]

    rel, val, smax, q_c, Bn, rounds_done, added = _box_rounds(jacn, lo, hi, q_c, Bn, crit,
                                                              scales, settings, prior_k, feasible,
                                                              periodic)
    fig = {crit: (val, smax)}
    for other in REPORTED:
        if other is not crit:
            v_o, s_o, _, _, _ = certify_feasible(jacn, lo, hi, q_c, Bn, rel.weights, other,
                                                 scales, settings.box_starts, prior_k, feasible,
                                                 periodic)
            fig[other] = (v_o, s_o)
    bounds = scale.bounds(bounds_for(fig, p, k), "relaxation")
    out, pool = _exact(Bn, rel.weights, k, crit, scales, method, rng, settings, where, prior_n,
                       prior_k, None)
    poses = q_c[out.indices]
    value = _value(jac(poses), crit, scales, prior)
    if settings.polish:
        # Polish the best few distinct exchange optima: the best discrete design need not
        # lead to the best continuous one.
        for d in out.designs[:settings.polish_designs]:
            cand_q = polish_in_box(jac, lo, hi, q_c[d], crit, scales, prior=prior,
                                   periodic=periodic)
            if feasible is not None and not np.all(feasible(cand_q)):
                continue
            v = _value(jac(cand_q), crit, scales, prior)
            if crit.is_better(v, value, rel=0.0):
                poses, value = cand_q, v
    hit = out.hit_limit or (not rel.converged and rel.iterations >= settings.max_iter)
    info = _info(q_c.shape[0], rel, out, pool, fig, p, k)
    info.update(box_rounds=rounds_done, box_added=added, polished=bool(settings.polish),
                relax_gap_box=float(crit.kw_gap(val, smax, p)),
                kw_gap=float(crit.kw_gap(val, smax, p)), kw_gap_target=settings.kw_gap)
    return EngineOutcome(out.indices, value, bounds, crit.efficiency(value, bounds, p), hit, rel,
                         out, pool, poses=poses, candidates=q_c, info=info)
