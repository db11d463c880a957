"""The candidate pipeline on very many blocks (above :data:`.large.LARGE_N`): one design, never
worse than the subsample's.

:func:`design_large` is :func:`.pipeline.design_on_blocks` for large N, with the same result:

1. the blocks are read in chunks and never copied whole (their sum of squares gives the
   normalisation, their information the identifiability check);
2. a random subsample of :data:`.large.SUBSAMPLE` candidates is designed by the ordinary
   pipeline (its relaxation, rounding and exchange);
3. the relaxation over all candidates starts from the subsample's (:func:`.large.relax_large`:
   outer column generation, screening of candidates that cannot support the optimum);
4. the exchange runs over the relaxation's support, the ``pool_size`` most sensitive
   candidates and the subsample's design, which is also refined over that pool as one more
   start: the design returned is never worse than the subsample's.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .. import criteria as C
from ..criteria import Criterion
from ..errors import InvalidInputError, NotIdentifiableError
from .certificate import bounds_for
from .exchange import refine
from . import large as _large
from .large import LargeRelax, figures_large, fingerprint, information_sum, relax_large
from .scaling import Scale
from .settings import CandidateSettings

__all__ = ["design_large"]

Array = NDArray[np.float64]
Index = NDArray[np.int64]

#: Relaxations of recent large candidate sets, most recent last (keyed by a fingerprint).
_LARGE: dict[tuple[Any, ...], tuple[LargeRelax, dict[Criterion, tuple[float, float]], Array]] = {}
_LARGE_SIZE = 2


def _subsample(N: int) -> Index:
    """A fixed random subsample (the same for the same N: the relaxation does not depend on
    the seed, so a sweep over k shares it)."""
    return np.sort(np.random.default_rng(0).choice(N, size=_large.SUBSAMPLE, replace=False))


def _sub_design(B: Array, S0: Index, k: int, crit: Criterion, scales: Array,
                st: CandidateSettings, rng: np.random.Generator, method: str,
                prior: Array | None, exclude: Index | None, where: str) -> Any:
    """The ordinary pipeline's design on the subsample (None when it cannot design there)."""
    from .pipeline import design_on_blocks

    ex = None
    if exclude is not None:
        ex = np.flatnonzero(np.isin(S0, exclude))
        ex = ex if ex.size else None
    try:
        return design_on_blocks(B[S0], k, crit, scales, st, rng, method, prior=prior, exclude=ex,
                                where=where)
    except (InvalidInputError, NotIdentifiableError):
        return None


def _relaxed_large(B: Array, scale: Scale, crit: Criterion, scales: Array,
                   st: CandidateSettings, S0: Index, w0: Array, prior_k: Array | None
                   ) -> tuple[LargeRelax, dict[Criterion, tuple[float, float]], Array]:
    """The relaxation over all candidates and the figures of every reported criterion (kept
    per fingerprint of the blocks without a prior, like :func:`.pipeline._relaxed`)."""
    from .pipeline import REPORTED

    key = None
    if prior_k is None:
        key = (fingerprint(B), B.shape, crit, np.asarray(scales, dtype=float).tobytes(),
               st.tol, st.max_iter, scale.c)
        hit = _LARGE.pop(key, None)
        if hit is not None:
            _LARGE[key] = hit
            return hit
    lr = relax_large(B, scale.c, crit, scales, st.tol, st.max_iter, S0, w0, prior_k)
    lr.relax.weights.setflags(write=False)
    fig = {crit: (lr.relax.value, lr.relax.sens_max)}
    for other in REPORTED:
        if other is not crit:
            fig[other] = figures_large(B, scale.c, lr.relax.weights, other, scales, prior_k)
    out = (lr, fig, np.asarray(lr.sens, dtype=float))
    if key is not None:
        _LARGE[key] = out
        while len(_LARGE) > _LARGE_SIZE:
            _LARGE.pop(next(iter(_LARGE)))
    return out


def _pool(w: Array, sens: Array, size: int, extra: Index | None, exclude: Index | None) -> Index:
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
    from .exchange import ExchangeOutcome
    from .pipeline import EngineOutcome, _exact, _info, _value, check_count, check_identifiable

    N, r, p = B.shape
    check_count(N, k, where, exclude)
    M_all = information_sum(B)
    tr = float(np.trace(M_all)) / N
    scale = Scale(float(np.sqrt(p / tr)) if tr > 0 else 1.0, p)
    prior_n = scale.information(prior)
    check_identifiable(B[:1], k, where, prior_n, mean_info=M_all * (scale.c ** 2 / N))
    prior_k = None if prior_n is None else prior_n / k
    S0 = _subsample(N)
    sub = _sub_design(B, S0, k, crit, scales, st, rng, method, prior, exclude, where)
    w0 = sub.relax.weights if sub is not None else np.full(S0.size, 1.0 / S0.size)
    lr, fig, sens = _relaxed_large(B, scale, crit, scales, st, S0, np.array(w0), prior_k)
    rel = lr.relax
    bounds = scale.bounds(bounds_for(fig, p, k), "relaxation")
    sub_idx = None if sub is None else S0[sub.indices]
    pool = _pool(rel.weights, sens, st.pool_size, sub_idx, exclude)
    Bp = scale.blocks(B[pool])
    out, pool_p = _exact(Bp, rel.weights[pool], k, crit, scales, method, rng, st, where, prior_n,
                         prior_k, None, staged=True, sens_all=sens[pool])
    best = pool[out.indices]
    value = _value(B[best], crit, scales, prior)
    swaps, hit = out.swaps, out.hit_limit
    if sub_idx is not None:
        # The subsample's design, exchanged over the pool: the design returned is never
        # worse than the ordinary pipeline's on the subsample.
        fin = refine(Bp, [np.searchsorted(pool, sub_idx)], crit, scales, pool=pool_p,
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
