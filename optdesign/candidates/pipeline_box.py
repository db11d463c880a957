"""The candidate pipeline over a continuous box: :func:`design_in_box`.

The same stages as :func:`.pipeline.design_on_blocks` (relax, certify, round, exchange) on
candidate poses of a box given a batched Jacobian, plus box rounds that move the support and
add local maxima of the sensitivity, a certificate over the whole box and a local polish.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from .._threads import with_single_blas_thread
from ..criteria import Bounds, Criterion
from .box import BoxJacobian, polish_in_box
from .certificate import bounds_for
from .feasible_box import certify_feasible
from .pipeline import (REPORTED, EngineOutcome, _exact, _info, _relax, _value, check_count,
                       check_identifiable)
from .poses import Feasible
from .relax import RelaxOutcome, kw_threshold
from .scaling import Scale, normalise
from .settings import CandidateSettings

__all__ = ["design_in_box", "relax_in_box", "BoxRelaxation"]

Array = NDArray[np.float64]
Index = NDArray[np.int64]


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


@dataclass(frozen=True)
class BoxRelaxation:
    """The relaxation of :func:`design_in_box` over a box, certified, before any exact design.

    Without prior information it does not depend on the pose count k (the weights sum to one):
    :meth:`bounds` restates its bounds for any k.
    """

    rel: RelaxOutcome
    fig: dict[Criterion, tuple[float, float]]   # criterion -> (value, max sensitivity), normalised
    q_c: Array                                   # the candidates with the poses the rounds added
    Bn: Array                                    # their normalised blocks
    scale: Scale
    rounds: int
    added: int

    def bounds(self, k: int, source: str = "relaxation") -> Bounds:
        """The certified bounds for every plan of k poses (caller's units)."""
        return self.scale.bounds(bounds_for(self.fig, self.Bn.shape[2], k), source)


#: Box relaxations of recent calls with a ``memo`` key (:func:`relax_in_box`), most recent last.
_BOXED: dict[tuple[Any, ...], BoxRelaxation] = {}
_BOXED_SIZE = 8


def _memo_key(memo: str, lo: Array, hi: Array, q_c: Array, B: Array, crit: Criterion,
              scales: Array, st: CandidateSettings, periodic: Array | None) -> tuple[Any, ...]:
    import hashlib

    h = hashlib.blake2b(digest_size=16)
    for a in (lo, hi, q_c, B, scales, np.zeros(0) if periodic is None else periodic):
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
        h.update(repr(np.shape(a)).encode())
    return (memo, h.hexdigest(), crit, st.relax_solver, st.tol, st.max_iter, st.kw_gap,
            st.box_rounds, st.box_starts)


@with_single_blas_thread
def relax_in_box(jac: Callable[[Array], Array], lo: Array, hi: Array, q_c: Array, B: Array,
                 k: int, crit: Criterion, scales: Array, settings: CandidateSettings, *,
                 prior: Array | None = None, feasible: Feasible | None = None,
                 periodic: Array | None = None, where: str = "select_continuous",
                 memo: str | None = None) -> BoxRelaxation:
    """The certified relaxation of :func:`design_in_box` (its box rounds and KW figures).

    ``memo`` names what ``jac`` and ``feasible`` are (e.g. the model's fingerprint, its cell
    included): without a prior the result is then kept per (memo, box, candidates, blocks,
    criterion, settings) and a later call with the same ones (another pose count, the next
    candidate method from the same seed) reuses it. Nothing here draws random numbers, so a
    reused relaxation leaves every later result as it would have been.
    """
    check_count(B.shape[0], k, where)
    key = None
    if memo is not None and prior is None:
        key = _memo_key(memo, lo, hi, q_c, B, crit, scales, settings, periodic)
        hit = _BOXED.pop(key, None)
        if hit is not None:
            _BOXED[key] = hit
            if k * B.shape[1] < B.shape[2]:       # the rank was checked when it was kept
                check_identifiable(hit.Bn, k, where)
            return hit
    Bn, scale = normalise(B)
    prior_n = scale.information(prior)
    check_identifiable(Bn, k, where, prior_n)
    prior_k = None if prior_n is None else prior_n / k

    exact = jac.derivatives if isinstance(jac, BoxJacobian) else None
    # The exact derivatives, when given, in the same units (box.fd_blocks).
    jacn = BoxJacobian(lambda q: scale.blocks(jac(q)), None if exact is None else
                       (lambda q: tuple(scale.blocks(a) for a in exact(q))))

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
    for a in (rel.weights, q_c, Bn):
        a.setflags(write=False)          # shared by every caller of a kept relaxation
    out = BoxRelaxation(rel, fig, q_c, Bn, scale, rounds_done, added)
    if key is not None:
        _BOXED[key] = out
        while len(_BOXED) > _BOXED_SIZE:
            _BOXED.pop(next(iter(_BOXED)))
    return out


@with_single_blas_thread
def design_in_box(jac: Callable[[Array], Array], lo: Array, hi: Array, q_c: Array, B: Array,
                  k: int, crit: Criterion, scales: Array, settings: CandidateSettings,
                  rng: np.random.Generator, method: str = "relax", *,
                  prior: Array | None = None, feasible: Feasible | None = None,
                  periodic: Array | None = None,
                  where: str = "select_continuous", memo: str | None = None) -> EngineOutcome:
    """Choose k poses in the box [lo, hi] from candidate poses q_c (N, n), ``B = jac(q_c)``.

    ``jac`` is batched (m, n) -> (m, r, p); a :class:`~optdesign.candidates.box.BoxJacobian`
    with ``derivatives`` (``q -> (B, dB)``, dB (m, n, r, p)) gives the local searches those
    exact derivatives instead of central differences. The bound is certified over the box to the
    accuracy of the local search of the sensitivity (:func:`relax_in_box`, kept per ``memo``);
    with ``settings.polish`` the best few
    distinct exchange optima are polished together in the box. ``feasible`` (optional,
    ``q -> bool (m,)``): the candidates are taken as feasible already; box maxima and
    polished plans are kept only when it accepts them. ``periodic`` (optional, (n,) bool)
    marks joints spanning a full turn in which the blocks are 2 pi-periodic: the local
    searches do not stop at their limits.
    """
    p = B.shape[2]
    box = relax_in_box(jac, lo, hi, q_c, B, k, crit, scales, settings, prior=prior,
                       feasible=feasible, periodic=periodic, where=where, memo=memo)
    rel, fig, q_c, Bn, scale = box.rel, box.fig, box.q_c, box.Bn, box.scale
    prior_n = scale.information(prior)
    prior_k = None if prior_n is None else prior_n / k
    val, smax = fig[crit]
    bounds = box.bounds(k)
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
    info.update(box_rounds=box.rounds, box_added=box.added, polished=bool(settings.polish),
                relax_gap_box=float(crit.kw_gap(val, smax, p)),
                kw_gap=float(crit.kw_gap(val, smax, p)), kw_gap_target=settings.kw_gap)
    return EngineOutcome(out.indices, value, bounds, crit.efficiency(value, bounds, p), hit, rel,
                         out, pool, poses=poses, candidates=q_c, info=info)
