"""The candidate-design pipeline: relax -> certify -> round -> exchange.

:func:`design_on_blocks` chooses k of N candidate blocks; :func:`.pipeline_box.design_in_box`
does the same over candidate poses of a box given a batched Jacobian, certifying the bound
over the whole box and polishing the poses. Both take checked inputs and a :class:`CandidateSettings`, and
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

Above :data:`.large.LARGE_N` candidates, :func:`design_large` gives the same result in
chunks, with the relaxation screened (:mod:`.large`): the blocks are never copied whole,
the first tenth of the candidates (at least 10 000) is designed first by the same
function, the relaxation over all candidates starts from the subsample's, and the exchange runs over the relaxation's support,
the ``pool_size`` most sensitive candidates and the subsample's design (also refined over
that pool as one more start): the design returned is never worse than the subsample's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from .. import criteria as C
from .._threads import with_single_blas_thread
from ..criteria import Bounds, Criterion
from ..errors import InvalidInputError, NotIdentifiableError
from . import large as _large
from .certificate import bounds_for, figures
from .exchange import ExchangeOutcome, exchange, refine
from .large import LargeRelax, as_float32, figures_large, relax_large, scan
from .relax import RelaxOutcome, chol_inv, information, kw_threshold, relax, relax_cvxpy
from .rounding import round_start
from .scaling import Scale, normalise
from .settings import CandidateSettings

__all__ = ["EngineOutcome", "design_on_blocks", "design_large", "ENGINE_METHODS"]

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
        hint = ("; select(..., reduce=True) designs on the columns they can identify "
                "(optdesign.base_parameters)" if where == "select" else "")
        raise NotIdentifiableError(f"The candidates of {where} cannot identify all parameters: their "
                                   f"information has rank {rank} of {p}{hint}.")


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
           staged: bool = False, sens_all: Array | None = None,
           refined: int = REFINED) -> tuple[ExchangeOutcome, Index]:
    """The exact design of k distinct candidates for ``method``; returns (outcome, pool).

    ``staged`` (relax only): the starts run over a smaller pool (:func:`_start_pool`) and
    the best ``refined`` distinct results are exchanged again over the whole pool.
    ``sens_all``: the sensitivities at w, when the caller has them.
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
    fin = refine(Bn, list(out.designs[:refined]), crit, scales, **kw)
    return ExchangeOutcome(fin.indices, fin.value, out.swaps + fin.swaps,
                           out.hit_limit or fin.hit_limit, out.start_values,
                           fin.designs + tuple(out.designs[refined:])), pool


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
    :func:`design_large` runs instead: the blocks are never copied whole, the relaxation is
    screened, and the design is never worse than the same pipeline's on a subsample.
    """
    N, r, p = B.shape
    if N > _large.LARGE_N and settings.relax_solver == "numpy":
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


# -- many candidates (above large.LARGE_N) ---------------------------------------------------
#: Relaxations of recent large candidate sets, most recent last (keyed by a fingerprint).
_LARGE: dict[tuple[Any, ...], tuple[LargeRelax, dict[Criterion, tuple[float, float]], Array]] = {}
_LARGE_SIZE = 2
#: Exchange starts on many candidates, times the setting's; and how many of the subsample's
#: distinct exchange optima are refined over the pool.
LARGE_STARTS, SUB_REFINED = 1, 2
#: The subsample is the first N / SUB_FRACTION candidates (at least ``large.SUBSAMPLE``).
SUB_FRACTION = 10
#: The relaxation over many candidates: ``"newton"`` (column generation with the barrier
#: Newton method on a working set, :func:`.large.relax_large`) or ``"rex"`` (the randomised
#: exchange, :func:`.rex.rex`). Both stop at the same KW gap; on UR5 blocks (p = 25, r = 3),
#: from the same start, to a gap of 1e-6, the column generation was far the faster
#: (``optdesign.bench.scaling.large_relaxations``, CPU time): 10^5 candidates 1.0 s and 4
#: passes against REX's 170 s and 100 passes (gap 7.5e-6 then); 10^6: 3.2 s and 5 passes
#: against 24 s for REX's first 10 passes (gap 5e-4). A pair step of rank-3 blocks needs two
#: small eigen-decompositions, and the support holds a few hundred candidates.
LARGE_RELAXATION = "newton"
#: Distinct start results refined over the whole pool (the ordinary pipeline refines 2): the
#: refined optimum depends on the start more than on the start's own value.
LARGE_REFINED = 4


def _subsample(N: int) -> Index:
    """The first ``max(SUBSAMPLE, N // SUB_FRACTION)`` candidates.

    A prefix, so that candidate sets that grow by appending nest: the design on N is never
    worse than the design on its first N / 10 (itself never worse than on its first N / 100,
    ...), the case of a user who adds poses to a set. Above ``LARGE_N`` the subsample takes
    this path itself, and its relaxation (near-optimal over all N) starts the outer rounds."""
    return np.arange(max(_large.SUBSAMPLE, N // SUB_FRACTION))


def _sub_design(B: Array, S0: Index, k: int, crit: Criterion, scales: Array,
                st: CandidateSettings, rng: np.random.Generator, method: str,
                prior: Array | None, exclude: Index | None, where: str) -> Any:
    """The ordinary pipeline's design on the subsample (None when it cannot design there)."""
    ex = None
    if exclude is not None:
        ex = np.flatnonzero(np.isin(S0, exclude))
        ex = ex if ex.size else None
    try:
        return design_on_blocks(B[:S0.size], k, crit, scales, st, rng, method, prior=prior,
                                exclude=ex, where=where)            # a prefix: a view, no copy
    except (InvalidInputError, NotIdentifiableError):
        return None


def _relaxed_large(B: Array, scale: Scale, crit: Criterion, scales: Array,
                   st: CandidateSettings, S0: Index, w0: Array, prior_k: Array | None,
                   fp: tuple[float, float]
                   ) -> tuple[LargeRelax, dict[Criterion, tuple[float, float]], Array]:
    """The relaxation over all candidates and the figures of every reported criterion (kept
    per fingerprint of the blocks without a prior, like :func:`.pipeline._relaxed`)."""
    key = None
    if prior_k is None:
        key = (fp, B.shape, crit, np.asarray(scales, dtype=float).tobytes(),
               st.tol, st.max_iter, scale.c, LARGE_RELAXATION)
        hit = _LARGE.pop(key, None)
        if hit is not None:
            _LARGE[key] = hit
            return hit
    # The float32 copy for the passes (300 MB at 10^6 UR5 blocks, for this call only); D's
    # relaxation makes its own of the candidates its first screening keeps.
    B32 = None if crit.name == "D" and LARGE_RELAXATION == "newton" else as_float32(B)
    if LARGE_RELAXATION == "rex":
        from .rex import rex

        lr = rex(B, scale.c, crit, scales, st.tol, st.max_iter, S0, w0, prior_k, B32)
    else:
        lr = relax_large(B, scale.c, crit, scales, st.tol, st.max_iter, S0, w0, prior_k, B32)
    lr.relax.weights.setflags(write=False)
    fig = {crit: (lr.relax.value, lr.relax.sens_max)}
    for other in REPORTED:
        if other is not crit:
            fig[other] = figures_large(B, scale.c, lr.relax.weights, other, scales, prior_k, B32)
    del B32
    out = (lr, fig, np.asarray(lr.sens, dtype=float))
    if key is not None:
        _LARGE[key] = out
        while len(_LARGE) > _LARGE_SIZE:
            _LARGE.pop(next(iter(_LARGE)))
    return out


def _large_pool(w: Array, sens: Array, size: int, extra: Index | None, exclude: Index | None) -> Index:
    """The relaxation's support, the ``size`` most sensitive candidates and ``extra``."""
    top = np.argpartition(-sens, size)[:size] if sens.size > size else np.arange(sens.size)
    pool = np.union1d(np.flatnonzero(w > 0), top)
    if extra is not None:
        pool = np.union1d(pool, extra)
    return pool if exclude is None else np.setdiff1d(pool, exclude)


# long: the large-N pipeline in order (scale, subsample, relax, pool, exchange, pick, wrap)
def design_large(B: Array, k: int, crit: Criterion, scales: Array, st: CandidateSettings,
                 rng: np.random.Generator, method: str, prior: Array | None,
                 exclude: Index | None, where: str) -> Any:
    """:func:`.pipeline.design_on_blocks` for large N (module docstring); an EngineOutcome."""
    N, r, p = B.shape
    check_count(N, k, where, exclude)
    M_all, fp = scan(B)
    tr = float(np.trace(M_all)) / N
    scale = Scale(float(np.sqrt(p / tr)) if tr > 0 else 1.0, p)
    prior_n = scale.information(prior)
    check_identifiable(B[:1], k, where, prior_n, mean_info=M_all * (scale.c ** 2 / N))
    prior_k = None if prior_n is None else prior_n / k
    S0 = _subsample(N)
    sub = _sub_design(B, S0, k, crit, scales, st, rng, method, prior, exclude, where)
    w0 = sub.relax.weights if sub is not None else np.full(S0.size, 1.0 / S0.size)
    lr, fig, sens = _relaxed_large(B, scale, crit, scales, st, S0, np.array(w0), prior_k, fp)
    rel = lr.relax
    bounds = scale.bounds(bounds_for(fig, p, k), "relaxation")
    sub_idx = None if sub is None else S0[sub.indices]
    pool = _large_pool(rel.weights, sens, st.pool_size, sub_idx, exclude)
    Bp = scale.blocks(B[pool])
    # LARGE_STARTS times the starts: they run over the start pool (a few hundred candidates).
    st_x = dataclasses.replace(st, starts=LARGE_STARTS * st.starts)
    out, pool_p = _exact(Bp, rel.weights[pool], k, crit, scales, method, rng, st_x, where, prior_n,
                         prior_k, None, staged=True, sens_all=sens[pool],
                         refined=LARGE_REFINED)
    best = pool[out.indices]
    value = _value(B[best], crit, scales, prior)
    swaps, hit = out.swaps, out.hit_limit
    if sub_idx is not None:
        # The subsample's design, exchanged over the pool: the design returned is never
        # worse than the ordinary pipeline's on the subsample.
        subs = [np.searchsorted(pool, S0[d]) for d in sub.exact.designs[:SUB_REFINED]]
        fin = refine(Bp, subs, crit, scales, pool=pool_p,
                     max_swaps=st.max_swaps, prior=prior_n)
        swaps, hit = swaps + fin.swaps, hit or fin.hit_limit
        for cand in (pool[fin.indices], sub_idx):
            v = _value(B[cand], crit, scales, prior)
            if crit.is_better(v, value, rel=0.0):
                best, value = np.sort(cand), v
    out = ExchangeOutcome(np.sort(best), out.value, swaps, hit, out.start_values, out.designs)
    hit = hit or (not rel.converged and rel.iterations >= st.max_iter)
    info = _info(N, rel, out, pool, fig, p, k)
    info.update(screened=lr.dropped, relax_rounds=lr.rounds, subsample=S0,
                subsample_value=None if sub is None else float(sub.value))
    return EngineOutcome(np.sort(best), value, bounds, crit.efficiency(value, bounds, p), hit, rel,
                         out, pool, info=info)
