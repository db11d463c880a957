r"""The relaxation over very many candidate blocks: chunked passes, screening, column generation.

Above :data:`LARGE_N` candidates the blocks are never copied or normalised as a whole (the
caller's (N, r, p) array is read in chunks of :data:`CHUNK` candidates, times the
normalisation factor ``c`` on the fly), and the relaxation runs in outer rounds of column
generation: the barrier Newton method of :mod:`.relax` on a working set T of candidates (a
subsample first), then one pass over the candidates still in play computes every
sensitivity at the weights found, and the most violating ones join T. A pass is a
(chunk r, p) x (p, p) product in float32 (half the time and memory of float64); the few
candidates within :data:`F32_MARGIN` of the largest sensitivity are recomputed in float64,
so the certificate's figure is exact.

Screening (D, with or without a prior)
--------------------------------------
For weights w with ``N = P + M(w)`` (P the prior's share, zero without one), ``d_i =
trace(N^-1 A_i)``, ``t0 = trace(N^-1 P)`` and ``eps = max_i d_i + t0 - p``, no candidate
with ``d_i < H(eps) - t0``, ``H(eps) = p (1 + eps/2 - sqrt(eps (4 + eps - 4/p)) / 2)``, can
support a D-optimal design (Harman & Pronzato 2007 without a prior, for blocks of any rank
r; the prior adds the ``- t0``). Proof: with an optimal ``N* = P + M(w*)``, ``rho* =
trace(N*^-1 M(w*)) = p - trace(N*^-1 P)`` and ``Z = N^-1/2 N* N^-1/2``, ``trace Z = t0 +
sum_j w*_j d_j <= p + eps`` and ``trace Z^-1 = trace(N*^-1 P) + sum_j w_j d_j(w*) <=
trace(N*^-1 P) + rho* = p`` (the equivalence theorem: ``d_j(w*) <= rho*``), so the smallest
eigenvalue t of Z satisfies ``1/t + (p-1)^2 / (p + eps - t) <= p``, i.e. ``t >= H(eps) /
p``; a support point i of ``w*`` has ``rho* = d_i(w*) = trace(Z^-1 N^-1/2 A_i N^-1/2) <=
d_i / t``, and ``trace(N*^-1 P) <= t0 / t``, so ``d_i >= t p - t0 >= H(eps) - t0``. The
optimum over the candidates kept is therefore the optimum over all of them, and so is its
certificate: dropped candidates never need another pass. (No such bound is used for the
linear criteria: the ordering ``N* >= t N`` does not order ``N*^-1 W N*^-1``.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..criteria import Criterion
from .certificate import prior_block
from .relax import SUPPORT_REL, RelaxOutcome, chol_inv, information, kw_threshold, relax

__all__ = ["LARGE_N", "SUBSAMPLE", "LargeRelax", "information_sum", "sensitivities",
           "screen_threshold", "screen_keep", "fingerprint", "scan", "as_float32", "relax_large", "figures_large"]

Array = NDArray[np.float64]
Index = NDArray[np.int64]

#: Above this many candidates, :func:`.pipeline.design_on_blocks` takes the chunked path.
LARGE_N = 50_000
#: Least size of the subsample (the first candidates) whose relaxation starts the outer
#: rounds and whose exact design seeds the exchange over all candidates.
SUBSAMPLE = 10_000
#: Candidates per chunk of a pass (a float32 chunk of UR5 blocks is 5 MB).
CHUNK = 16_384
#: Relative margin of the float32 sensitivities: those within it of the largest (or of the
#: screening threshold) are recomputed, or kept, as if they were exact.
F32_MARGIN = 1e-4
#: Outer rounds at most, and most violating candidates added per round.
MAX_OUTER, ADD = 12, 4_000
#: Columns of the working set with a sensitivity above this fraction of the KW threshold
#: stay in it for the next round (besides the support).
NEAR = 0.98


@dataclass(frozen=True)
class LargeRelax:
    """The relaxation over all candidates and the figures the pipeline needs from it.

    Attributes
    ----------
    relax : RelaxOutcome
        Weights over all N candidates (zero off the working set); ``sens_max`` and ``gap``
        are over the candidates kept by the screening, which hold every optimal design's
        support (so they certify the optimum over all candidates).
    sens : (N,) float32
        Sensitivities at the final weights over the kept candidates (``-inf`` for dropped).
    dropped : int
        Candidates removed by the screening.
    rounds : int
        Outer rounds (one pass over the kept candidates each).
    """

    relax: RelaxOutcome
    sens: NDArray[np.float32]
    dropped: int
    rounds: int


def _chunks(N: int) -> range:
    return range(0, N, CHUNK)


def information_sum(B: Array) -> Array:
    """``sum_i B_i^T B_i`` in chunks (no copy of B), float64."""
    N, r, p = B.shape
    M = np.zeros((p, p))
    for s in _chunks(N):
        F = B[s:s + CHUNK].reshape(-1, p)
        M += F.T @ F
    return M


def scan(B: Array) -> tuple[Array, tuple[float, float]]:
    """One pass over B: ``(information_sum(B), fingerprint(B))``."""
    N, r, p = B.shape
    M = np.zeros((p, p))
    v = np.random.default_rng(12345).standard_normal((r * p, 2))
    fp = np.zeros(2)
    for s in _chunks(N):
        blk = B[s:s + CHUNK]
        F = blk.reshape(-1, p)
        M += F.T @ F
        u = np.random.default_rng(s).standard_normal((blk.shape[0], 2))
        fp += np.einsum("ij,ij->j", blk.reshape(-1, r * p) @ v, u)
    return M, (float(fp[0]), float(fp[1]))


def as_float32(B: Array, idx: Index | None = None) -> NDArray[np.float32]:
    """B (or its candidates ``idx``) as float32 (half the caller's array), in chunks: it
    serves every pass of the relaxation (converting each chunk again on every pass cost more
    than the product)."""
    n = B.shape[0] if idx is None else idx.size
    B32 = np.empty((n,) + B.shape[1:], dtype=np.float32)
    for s in _chunks(n):
        B32[s:s + CHUNK] = B[s:s + CHUNK] if idx is None else B[idx[s:s + CHUNK]]
    return B32


def fingerprint(B: Array) -> tuple[float, float]:
    """Two random projections of all entries of B: a change of any entry changes them
    (almost surely); one matrix-vector pass instead of hashing 600 MB."""
    N, r, p = B.shape
    g = np.random.default_rng(12345)
    v = g.standard_normal((r * p, 2))
    out = np.zeros(2)
    for s in _chunks(N):
        u = np.random.default_rng(s).standard_normal((min(CHUNK, N - s), 2))
        out += np.einsum("ij,ij->j", B[s:s + CHUNK].reshape(-1, r * p) @ v, u)
    return float(out[0]), float(out[1])


def sensitivities(B: Array, c: float, F: Array, idx: Index | None = None) -> NDArray[np.float32]:
    """``||c B_i F||_F^2`` for the candidates ``idx`` (all by default), in float32 chunks
    (B float64, or its float32 copy from :func:`as_float32`)."""
    N, r, p = B.shape
    F32 = (c * F).astype(np.float32)
    n = N if idx is None else idx.size
    out = np.empty(n, dtype=np.float32)
    for s in _chunks(n):
        blk = B[s:s + CHUNK] if idx is None else B[idx[s:s + CHUNK]]
        X = blk.reshape(-1, p).astype(np.float32, copy=False) @ F32
        out[s:s + CHUNK] = np.einsum("ij,ij->i", X, X).reshape(-1, r).sum(axis=1)
    return out


def _exact_max(B: Array, c: float, F: Array, idx: Index, s32: NDArray[np.float32]) -> float:
    """The largest sensitivity over ``idx`` in float64 (``s32``: their float32 values)."""
    near = idx[s32 >= float(s32.max()) * (1.0 - F32_MARGIN)]
    X = (c * B[near]).reshape(-1, B.shape[2]) @ F
    return float(np.einsum("ij,ij->i", X, X).reshape(near.size, -1).sum(axis=1).max())


def screen_threshold(smax: float, p: int, t0: float = 0.0) -> float:
    """``H(eps) - t0`` of the screening (module docstring), ``eps = smax - p`` (``smax``
    with the prior's term t0); ``p - t0`` when ``smax <= p``."""
    eps = max(float(smax) - p, 0.0)
    return float(p * (1.0 + eps / 2.0 - np.sqrt(eps * (4.0 + eps - 4.0 / p)) / 2.0)) - float(t0)


def screen_keep(s: NDArray[np.float32], smax: float, p: int, t0: float) -> NDArray[np.bool_]:
    """The candidates the screening keeps (float32 sensitivities ``s``: a margin of
    :data:`F32_MARGIN` of H in their favour)."""
    H = screen_threshold(smax, p)
    return s >= H - t0 - F32_MARGIN * H


def _state(B: Array, c: float, T: Index, wT: Array, crit: Criterion, scales: Array,
           prior_k: Array | None) -> tuple[Array, float, float] | None:
    """(sensitivity factor, criterion value, prior's term) at the weights wT on T."""
    BT = c * B[T]
    Li = chol_inv(information(BT, wT, prior_k))
    if Li is None:
        return None
    M = information(BT, wT, prior_k)
    t0 = 0.0
    if prior_k is not None:
        t0 = float(crit.sensitivity(prior_block(prior_k)[None], Li, scales)[0])
    return crit._sensitivity_factor(Li, scales), crit.value(M, scales), t0


# long: the outer column-generation loop (relax on T, pass, screen, add violators) reads as one
def relax_large(B: Array, c: float, crit: Criterion, scales: Array, tol: float, max_iter: int,
                T: Index, wT: Array, prior_k: Array | None = None,
                B32: NDArray[np.float32] | None = None) -> LargeRelax:
    """The relaxation over all N candidates of B (caller's units, normalised by ``c``).

    ``T``, ``wT``: the first working set and its weights (a subsample's relaxation, solved
    to ``tol`` on T). Rounds: one pass over the kept candidates; stop when the KW gap over
    them is at most ``tol``; else screen (D), add the :data:`ADD` most
    violating candidates to the support of wT, and relax again on T from wT. ``B32``: the
    float32 copy of B for the passes (:func:`as_float32`); without it (D), the first pass
    reads B and the float32 copy holds only the candidates its screening keeps (at 10^6 UR5
    blocks about half: 150 MB less at the peak).
    """
    N, r, p = B.shape
    screen = crit.name == "D"
    base = np.arange(N)                       # the candidates held by B32, in order
    alive = np.arange(N)
    iters, dropped, rnd = 0, 0, 0
    inner = max(1e-3, 0.5 * tol)
    converged = True
    sens = np.full(N, -np.inf, dtype=np.float32)
    gap = np.inf
    for rnd in range(1, MAX_OUTER + 1):
        st = _state(B, c, T, wT, crit, scales, prior_k)
        if st is None:
            converged = False
            break
        F, val, t0 = st
        if B32 is None:
            s = sensitivities(B, c, F, None if alive.size == N else alive)
        else:
            s = sensitivities(B32, c, F, None if alive.size == base.size
                              else np.searchsorted(base, alive))
        smax = _exact_max(B, c, F, alive, s) + t0
        gap = crit.kw_gap(val, smax, p)
        sens[:] = -np.inf
        sens[alive] = s
        if gap <= tol or iters >= max_iter:
            converged = gap <= 10 * max(tol, 1e-12)
            break
        if screen:
            keep = screen_keep(s, smax, p, t0)
            keep[np.searchsorted(alive, T)] = True    # T's columns stay (alive holds T)
            dropped += int(alive.size - keep.sum())
            alive, s = alive[keep], s[keep]
            if B32 is None:
                base, B32 = alive, as_float32(B, alive)
        ref = kw_threshold(crit, val, p) - t0
        viol = np.flatnonzero(s > ref * (1.0 + tol))
        viol = alive[viol[np.argsort(-s[viol])][:ADD]]
        viol = np.setdiff1d(viol, T)
        if viol.size == 0:
            if inner <= 0.5 * tol:
                converged = False
                break
            inner = 0.5 * tol                 # nothing new: the same columns, solved finer
        else:
            inner = max(0.5 * tol, min(inner, 0.01 * gap))
        # T keeps its support and the columns near the KW threshold (dropped, they return
        # as violators, one pass over all candidates each time).
        on = (wT > SUPPORT_REL * wT.max()) | (s[np.searchsorted(alive, T)] >= NEAR * ref)
        T_new = np.concatenate([T[on], viol])
        w_new = np.concatenate([wT[on], np.zeros(viol.size)])
        order = np.argsort(T_new)
        T, w0 = T_new[order], w_new[order]
        rel = relax(c * B[T], crit, scales, tol=inner, max_iter=max(max_iter - iters, 1),
                    w0=w0, prior=prior_k)
        iters += rel.iterations
        wT = rel.weights
    w = np.zeros(N)
    w[T] = wT
    out = RelaxOutcome(w, float(val), float(smax), float(gap), iters, bool(converged))
    return LargeRelax(out, sens, dropped, rnd)


def figures_large(B: Array, c: float, w: Array, crit: Criterion, scales: Array,
                  prior_k: Array | None = None, B32: NDArray[np.float32] | None = None
                  ) -> tuple[float, float]:
    """:func:`.certificate.figures` of weights w over all N candidates, in chunked passes."""
    T = np.flatnonzero(w > 0)
    st = _state(B, c, T, w[T], crit, scales, prior_k)
    if st is None:
        M = information(c * B[T], w[T], prior_k)
        return crit.value(M, scales), np.inf
    F, val, t0 = st
    s = sensitivities(B if B32 is None else B32, c, F)
    return val, _exact_max(B, c, F, np.arange(B.shape[0]), s) + t0
