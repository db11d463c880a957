"""Safe moves: every move's straight joint-space path checked against the measuring cell.

A move from pose a to pose b runs ``q(s) = a + s (b - a)``, s in [0, 1] (the
synchronous move of :mod:`optdesign.motion`). It is sampled finely enough that no
point of the arm travels more than ``fraction`` of the capsule radius between two
samples: a point moves at most ``sum_j L_j |dq_j|`` when the joints move by dq,
where ``L_j`` bounds the distance from joint j to any point after it (its lever
arm; 1 for a prismatic joint). Each sample is checked with the cell's
``feasible(model, q) -> bool (m,)`` (contract 3); without a cell every move
between two poses inside the joint limits is safe, the limits being a box. A cell that
gives gaps of its collision parts and bounds on their speed (:class:`optdesign.cell.Cell`)
spares most samples their check (:func:`segments_clear`, conservative advancement), with
the same verdicts.

Only the collision constraints matter for a move (planes, self-collision): the marker
may leave its box or the tracker's view on the way. A move that is not safe is
replaced by the quickest safe path through one or two via poses found by a bounded
search (:class:`MoveChecker`; candidates: the other poses of the run and a pool of safe
poses drawn in the joint limits). Moves are checked lazily, only those an order
uses: the straight move time is a lower bound of every safe path, so the ordering
can start from it and repair (see :func:`optdesign.ordering.order_plan`).
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from ..models import CheckedCell
from ..motion import Motion, time_matrix

__all__ = ["MoveChecker", "lever_arms", "check_step_m", "segments_safe", "segments_clear", "safety_of",
           "gaps_of", "MEASUREMENT_ONLY"]

#: Default fraction of the capsule radius a point may travel between two samples of a move.
FRACTION = 0.5
#: Resolution (m) when the cell names no capsule radius.
DEFAULT_STEP_M = 0.01
#: Safe poses drawn as candidate via poses when some direct move is unsafe.
POOL_SIZE = 64
#: Poses checked per call of the cell (bounds the memory of one batch).
CHUNK = 20000

Feasible = Callable[[Any, NDArray[np.float64]], NDArray[np.bool_]]


#: Cell constraints that concern measuring a pose, not moving through it: a move may take the
#: marker out of its box or out of the tracker's view; the joint margins hold on the straight
#: line between two poses that keep them (the limits are a box).
MEASUREMENT_ONLY = ("marker_box", "tracker_range", "incidence", "line_of_sight")


#: Fields of a cell dataclass that hold measurement-only parts (dropped for the move checks).
_MEASUREMENT_FIELDS = ("marker_box", "tracker", "joint_margin")


def safety_of(model: Any) -> Feasible | None:
    """Whether poses are safe to pass through: the cell's collision constraints only (planes,
    self-collision); None when the model carries no cell.

    A cell dataclass with measurement-only fields is copied without them (cheaper to check);
    otherwise the named columns of ``cell.violations`` are filtered; a cell with neither
    is used whole (``cell.feasible``).
    """
    import dataclasses

    cell = model.cell
    if cell is None:
        return None
    if dataclasses.is_dataclass(cell):
        names = {f.name for f in dataclasses.fields(cell)}
        drop = {f: None for f in _MEASUREMENT_FIELDS if f in names}
        if drop:
            try:
                return dataclasses.replace(cell, **drop).feasible
            except Exception:  # noqa: BLE001 - a cell that cannot be copied so: filter its columns
                pass
    if not isinstance(cell, CheckedCell):
        return cell.feasible

    def safe(model: Any, q: NDArray[np.float64]) -> NDArray[np.bool_]:
        v = cell.violations(model, q)
        keep = [i for i, name in enumerate(v.names)
                if name not in MEASUREMENT_ONLY and not name.startswith("joint_margin")]
        return ~np.any(np.asarray(v.amounts)[:, keep] > 0, axis=1)

    return safe


Gaps = Callable[[Any, NDArray[np.float64]], NDArray[np.float64]]


def gaps_of(model: Any, seed: int = 0) -> tuple[Gaps, NDArray[np.float64]] | None:
    """The collision parts' gaps of poses and their speed bounds per joint (``Cell.move_gaps``,
    ``Cell.gap_levers`` of the cell without its measurement-only parts), or None when the cell
    gives none (its moves are then checked at every fixed step)."""
    import dataclasses

    cell = model.cell
    if cell is None or not hasattr(cell, "move_gaps") or not hasattr(cell, "gap_levers"):
        return None
    if dataclasses.is_dataclass(cell):
        names = {f.name for f in dataclasses.fields(cell)}
        drop = {f: None for f in _MEASUREMENT_FIELDS if f in names}
        try:
            cell = dataclasses.replace(cell, **drop) if drop else cell
        except Exception:  # noqa: BLE001 - the cell's own methods count the collision parts only
            pass
    lev = np.asarray(cell.gap_levers(model, seed=seed), dtype=float)
    if lev.ndim != 2 or lev.shape[0] == 0 or lev.shape[1] != model.n_joints:
        return None  # no collision part: nothing to advance on
    return cell.move_gaps, lev


def lever_arms(model: Any, n_poses: int = 64, seed: int = 0, margin: float = 1.25) -> NDArray[np.float64]:
    """How fast (m per rad, or m per m) any arm point can move when each joint moves.

    The speed of an arm point (``joint_positions``: the base, each joint, the flange, the
    marker) per unit speed of joint j is its distance from axis j; the largest over the
    points and over ``n_poses`` random poses, times ``margin``, bounds it. A point on a
    capsule's axis moves no faster than the faster of its two end points (a rigid body's
    velocity is affine in the point). Without arm points the angle scale stands in.
    """
    n = model.n_joints
    fn = getattr(model, "joint_positions", None)
    if fn is None:
        return np.full(n, margin * float(getattr(model, "angle_scale_m", 1.0)))
    q = model.random_poses(n_poses, np.random.default_rng(seed))
    p0 = np.asarray(fn(q), dtype=float)
    h = 1e-6
    lev = np.empty(n)
    for j in range(n):
        dq = np.zeros(n)
        dq[j] = h
        lev[j] = float(np.linalg.norm(np.asarray(fn(q + dq), dtype=float) - p0, axis=-1).max()) / h
    return margin * lev


def check_step_m(model: Any, fraction: float = FRACTION) -> float:
    """Largest travel (m) of any arm point between two samples: ``fraction`` of the smallest capsule radius."""
    cell = model.cell
    r = None if cell is None else getattr(cell, "link_radius", getattr(cell, "link_radius_m", None))
    if r is None:
        return DEFAULT_STEP_M
    r = float(np.min(np.asarray(r, dtype=float)))
    return fraction * r if r > 0 else DEFAULT_STEP_M


def _samples(d: NDArray[np.float64], levers: NDArray[np.float64], step: float) -> NDArray[np.int64]:
    """Interior samples per move (the end poses are checked apart)."""
    travel = np.abs(d) @ levers
    return np.maximum(np.ceil(travel / step).astype(np.int64) - 1, 0)


def segments_safe(model: Any, feasible: Feasible, qa: NDArray[np.float64], qb: NDArray[np.float64],
                  levers: NDArray[np.float64], step: float) -> NDArray[np.bool_]:
    """Whether each straight move ``qa[i] -> qb[i]`` (k, n) is safe at its interior samples.

    Move i is sampled at ``s = t / n_i``, t = 1 .. n_i - 1, with ``n_i`` intervals of the
    ``step`` (:func:`_samples`). Every 8th sample first, so that most unsafe moves cost
    little; then the other samples of the moves still safe. The coarse samples are samples
    of the fine grid, so the verdict is that of the fine grid alone. All samples go to the
    cell in batches.
    """
    n = _samples(qb - qa, levers, step) + 1
    ok = _grid_pass(model, feasible, qa, qb, n, 8, 0)
    if ok.any():
        idx = np.flatnonzero(ok)
        ok[idx] = _grid_pass(model, feasible, qa[idx], qb[idx], n[idx], 1, 8)
    return ok


def _at(qa: NDArray[np.float64], qb: NDArray[np.float64], move: NDArray[np.int64], t: NDArray[np.int64],
        n: NDArray[np.int64]) -> NDArray[np.float64]:
    """Poses at the samples ``t / n[move]`` of the moves ``move`` (the same floats in every check)."""
    s = t / n[move]
    return qa[move] + s[:, None] * (qb[move] - qa[move])


def _grid_pass(model: Any, feasible: Feasible, qa: NDArray[np.float64], qb: NDArray[np.float64],
               n: NDArray[np.int64], stride: int, skip: int) -> NDArray[np.bool_]:
    """Whether each move is safe at its samples ``t`` that are multiples of ``stride`` and not of ``skip``."""
    k = qa.shape[0]
    ok = np.ones(k, dtype=bool)
    counts = (n - 1) // stride
    if skip:
        counts = counts - (n - 1) // skip
    start = 0
    while start < k:
        # Moves [start, stop) whose samples fit a batch (at least one move per batch).
        csum = np.cumsum(counts[start:])
        stop = start + max(1, int(np.searchsorted(csum, CHUNK, side="right")))
        c = counts[start:stop]
        total = int(c.sum())
        if total:
            move = np.repeat(np.arange(start, stop), c)
            u = np.arange(total) - np.repeat(np.cumsum(c) - c, c) + 1  # 1 .. c of each move
            if skip:  # the u-th multiple of stride that is not a multiple of skip (skip = stride * w)
                w = skip // stride
                u = u + (u - 1) // (w - 1)
            good = np.asarray(feasible(model, _at(qa, qb, move, u * stride, n)), dtype=bool).reshape(-1)
            ok[np.unique(move[~good])] = False
        start = stop
    return ok


#: Gap (m) beyond which a sample's gaps decide it (free above, a collision below minus it);
#: within it of contact the cell's check decides.
CLEAR_M = 1e-5


# long: the levels of the search with their interval bookkeeping, all moves at once
def segments_clear(model: Any, gaps: Gaps, gap_lev: NDArray[np.float64], qa: NDArray[np.float64],
                   qb: NDArray[np.float64], levers: NDArray[np.float64], step: float,
                   feasible: Feasible | None = None, refine: int = 8, first: int = 8,
                   ends: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None) -> NDArray[np.bool_]:
    """What :func:`segments_safe` decides, without checking the samples that gap bounds prove free.

    Move i has the samples of :func:`segments_safe`, ``s = t / n_i``, t = 1 .. n_i - 1. The
    collision parts' gaps ``g`` (m, T, of ``gaps``: ``>= 0`` where a part holds) change along
    the move at most at ``gap_lev[t] . |qb - qa|`` m per unit of s, so a pose with gaps
    ``g`` proves every sample closer than ``min_t g_t / rate_t`` (in s) free; the end poses
    prove their neighbours alike. The samples left are checked coarse to fine: about
    ``first`` per move, then ``refine`` times finer at each level, only those no checked
    pose proved free, until every sample is proved or checked. A sample whose least gap is
    above :data:`CLEAR_M` is free, one below ``-CLEAR_M`` collides; one within ``CLEAR_M`` of
    contact is decided by ``feasible`` (the cell's check of the collision parts, as in
    :func:`segments_safe`), or by its gaps (``>= -FEASIBILITY_TOL``) without it. A move is
    unsafe exactly when a sample of the fixed grid fails (the gaps' rounding, and coal's few
    1e-7 m, stay within the micrometre by which a pose counts as free); all moves go
    together, one batched call of ``gaps`` per level (or per ``CHUNK`` poses). ``ends``: the
    gaps of ``qa`` and ``qb`` when known.
    """
    from ..cell.violations import FEASIBILITY_TOL

    k = qa.shape[0]
    ok = np.ones(k, dtype=bool)
    if k == 0:
        return ok
    d = qb - qa
    n = _samples(d, levers, step) + 1  # grid intervals per move
    base = np.concatenate([[0], np.cumsum(n + 1)[:-1]])  # global index of each move's t = 0
    rate = np.abs(d) @ gap_lev.T  # (k, T): m per unit s of each gap
    with np.errstate(divide="ignore"):
        per_m = np.where(rate > 0, n[:, None] / rate, np.inf)  # grid intervals per m of each gap
    lo_all: list[NDArray[np.int64]] = []
    hi_all: list[NDArray[np.int64]] = []

    def cover(mv: NDArray[np.int64], t: NDArray[np.int64], g: NDArray[np.float64]) -> None:
        """Mark the samples that the gaps ``g`` at ``t`` of the moves ``mv`` prove free (and ``t``)."""
        with np.errstate(invalid="ignore"):
            x = np.where(g > 0, g * per_m[mv], 0.0).min(axis=1, initial=np.inf)  # grid intervals
        r = np.minimum(x * (1 - 1e-9) - 1e-9, n[mv] + 1.0)  # a hair short of the bound (rounding)
        reach = np.where(r > 0, np.ceil(r) - 1, 0).astype(np.int64)  # |u - t| <= reach <=> |u - t| < r
        lo_all.append(base[mv] + np.maximum(t - reach, 0))
        hi_all.append(base[mv] + np.minimum(t + reach, n[mv]))

    def drop(mv: NDArray[np.int64]) -> None:
        ok[mv] = False
        lo_all.append(base[mv])
        hi_all.append(base[mv] + n[mv])

    allm = np.arange(k)
    if ends is None:
        g_ab = np.asarray(gaps(model, np.concatenate([qa, qb])), dtype=float).reshape(2 * k, -1)
        ends = g_ab[:k], g_ab[k:]
    cover(allm, np.zeros(k, dtype=np.int64), ends[0])
    cover(allm, n, ends[1])
    stride = refine ** np.maximum(0, np.ceil(np.log(np.maximum(n / first, 1.0)) / np.log(refine))).astype(np.int64)
    while True:
        # The stretches of samples no checked pose covers: the holes between the merged intervals.
        lo, hi = np.concatenate(lo_all), np.concatenate(hi_all)
        lo_all[:], hi_all[:] = [lo], [hi]
        o = np.argsort(lo, kind="stable")
        lo, hi = lo[o], np.maximum.accumulate(hi[o])
        gap_at = np.flatnonzero(lo[1:] > hi[:-1] + 1)
        if gap_at.size == 0:
            return ok
        a, b = hi[gap_at] + 1, lo[gap_at + 1] - 1  # global, both inside one move
        mv_s = np.searchsorted(base, a, side="right") - 1
        S = stride[mv_s]
        first_u = -((base[mv_s] - a) // S)  # ceil((a - base) / S)
        cnt = np.maximum((b - base[mv_s]) // S - first_u + 1, 0)
        mv = np.repeat(mv_s, cnt)
        t = (np.repeat(first_u, cnt) + np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)) * stride[mv]
        stride[np.unique(mv_s)] = np.maximum(stride[np.unique(mv_s)] // refine, 1)
        for lo_c in range(0, mv.size, CHUNK):
            m_c, t_c = mv[lo_c:lo_c + CHUNK], t[lo_c:lo_c + CHUNK]
            live = ok[m_c]
            m_c, t_c = m_c[live], t_c[live]
            if m_c.size == 0:
                continue
            q = _at(qa, qb, m_c, t_c, n)
            g = np.asarray(gaps(model, q), dtype=float).reshape(m_c.size, -1)
            with np.errstate(invalid="ignore"):
                gmin = g.min(axis=1, initial=np.inf)
                good = gmin > CLEAR_M
                unsure = np.flatnonzero(~(np.abs(gmin) > CLEAR_M))  # near contact, or NaN
            if unsure.size:
                if feasible is not None:
                    good[unsure] = np.asarray(feasible(model, q[unsure]), dtype=bool).reshape(-1)
                else:
                    good[unsure] = gmin[unsure] >= -FEASIBILITY_TOL
            bad = np.unique(m_c[~good])
            if bad.size:
                drop(bad)
            keep = good & ~np.isin(m_c, bad)
            cover(m_c[keep], t_c[keep], g[keep])


def _has_shapes(model: Any) -> bool:
    """Whether the model's cell checks self-collision on URDF collision shapes."""
    sc = getattr(model.cell, "self_collision", None)
    return getattr(sc, "meshes", None) is not None


def _pool(model: Any, safe: Feasible, size: int, rng: np.random.Generator) -> NDArray[np.float64]:
    """Up to ``size`` safe poses drawn in the joint limits (a bounded rejection search)."""
    found: list[NDArray[np.float64]] = []
    for _ in range(50):
        q = model.random_poses(4 * size, rng)
        found.append(q[np.asarray(safe(model, q), dtype=bool)])
        if sum(len(f) for f in found) >= size:
            break
    return np.concatenate(found)[:size] if found else np.zeros((0, model.n_joints))


class MoveChecker:
    """Safe move times between the required poses, checked lazily (only the moves asked for).

    ``cost[i, j]`` starts at the straight move time, a lower bound of any safe path (the
    move times obey the triangle inequality); :meth:`resolve` checks moves and raises
    ``cost`` to the quickest safe path a bounded search finds: straight, through one via
    pose, or through two (candidates: the other required poses and a pool of safe poses
    drawn in the joint limits); ``inf`` when none is found.

    Parameters
    ----------
    model : KinematicModel
    required : array (R, n)
        Home (if any) and the plan's poses, each checked feasible by the caller.
    motion : Motion
    seed : int
        Seed of the pool of via candidates.
    advance : bool or None
        True: check moves by conservative advancement (:func:`segments_clear`) when the cell
        gives gaps; False: every sample of the fixed step (:func:`segments_safe`); None (the
        default): advancement unless the cell checks URDF collision shapes (coal's distance
        costs about 4 times its collision test there, and the shapes' gaps are mostly under
        one step, so the fixed step is quicker). The verdicts are the same.
    """

    def __init__(self, model: Any, required: NDArray[np.float64], motion: Motion, seed: int = 0,
                 pool_size: int = POOL_SIZE, fraction: float = FRACTION, candidates: int = 16,
                 advance: bool | None = None) -> None:
        self.model, self.motion, self.seed = model, motion, seed
        self.R = required.shape[0]
        self.nodes = np.asarray(required, dtype=float)
        self.T = time_matrix(self.nodes, motion)
        self.cost = self.T.copy()
        self.verified = np.zeros((self.R, self.R), dtype=bool)
        np.fill_diagonal(self.verified, True)
        self.safe_fn = safety_of(model)
        self._advance = advance
        if self.safe_fn is None:
            self.verified[:] = True
        self._paths: dict[tuple[int, int], list[int]] = {}
        self._known: dict[tuple[int, int], bool] = {}
        self._pool_size, self._fraction, self._k = pool_size, fraction, candidates
        self._levers: NDArray[np.float64] | None = None
        self._node_gaps = np.zeros((0, 0))
        self._pooled = False
        #: Required poses from which no straight move to any candidate is safe.
        self.stuck: set[int] = set()

    # -- bookkeeping ------------------------------------------------------------------------------
    def direct_safe(self, i: int, j: int) -> bool:
        """Whether the straight move i -> j is safe (True when nothing needs checking)."""
        return self.safe_fn is None or i == j or self._known.get((min(i, j), max(i, j)), True)

    def via(self, i: int, j: int) -> list[int]:
        """Node indices strictly between i and j on the quickest safe path found."""
        return self._paths.get((i, j), [])

    def _check(self, pairs: list[tuple[int, int]]) -> None:
        """Check the straight moves of ``pairs`` not yet known, in one batch."""
        todo = sorted({(min(a, b), max(a, b)) for a, b in pairs if a != b} - set(self._known))
        if not todo:
            return
        if self._levers is None:
            self._levers = lever_arms(self.model, seed=self.seed)
            self._step = check_step_m(self.model, self._fraction)
            advance = self._advance if self._advance is not None else not _has_shapes(self.model)
            self._gaps = gaps_of(self.model, seed=self.seed) if advance else None
        ia = np.array([a for a, _ in todo])
        ib = np.array([b for _, b in todo])
        if self._gaps is not None:  # conservative advancement on the fixed step's samples
            if self._node_gaps.shape[0] != self.nodes.shape[0]:  # the gaps of every node, once
                self._node_gaps = np.asarray(self._gaps[0](self.model, self.nodes), dtype=float)
            ok = segments_clear(self.model, *self._gaps, self.nodes[ia], self.nodes[ib], self._levers, self._step,
                                feasible=self.safe_fn, ends=(self._node_gaps[ia], self._node_gaps[ib]))
        else:
            ok = segments_safe(self.model, self.safe_fn, self.nodes[ia], self.nodes[ib], self._levers, self._step)
        self._known.update(zip(todo, ok.tolist()))

    def _safe(self, a: int, b: int) -> bool:
        return a == b or self._known[(min(a, b), max(a, b))]

    def _add_pool(self) -> None:
        if self._pooled:
            return
        self._pooled = True
        pool = _pool(self.model, self.safe_fn, self._pool_size, np.random.default_rng(self.seed + 1))
        if pool.size:
            self.nodes = np.concatenate([self.nodes, pool])
        self._Tall = time_matrix(self.nodes, self.motion)

    def _stuck(self, i: int) -> None:
        if i < self.R:
            self.cost[i, :] = self.cost[:, i] = np.inf
            self.cost[i, i] = 0.0
            self.verified[i, :] = self.verified[:, i] = True
            self.stuck.add(i)

    # -- the search ---------------------------------------------------------------------------------
    def resolve(self, pairs: list[tuple[int, int]]) -> None:
        """Check the moves ``pairs`` (required indices) and set their cost to the quickest safe path."""
        pairs = [(a, b) for a, b in pairs if not self.verified[a, b]]
        if not pairs:
            return
        self._check(pairs)
        unsafe = []
        for a, b in pairs:
            self.verified[a, b] = self.verified[b, a] = True
            if not self._safe(a, b):
                unsafe.append((a, b))
        if unsafe:  # the first candidates of every detour in one batch (the same verdicts, fewer calls)
            self._add_pool()
            first = [(a, int(v)) for a, b in unsafe for v in self._ranked(a, b)[:self._k]]
            self._check(first + [(int(v), b) for a, b in unsafe for v in self._ranked(a, b)[:self._k]])
        for a, b in unsafe:
            t, path = self._detour(a, b)
            self.cost[a, b] = self.cost[b, a] = t
            self._paths[(a, b)], self._paths[(b, a)] = path, path[::-1]

    def _ranked(self, a: int, b: int) -> NDArray[np.int64]:
        """The via candidates of a -> b (every node but a and b), quickest path first."""
        T = self._Tall
        cand = np.array([v for v in range(self.nodes.shape[0]) if v not in (a, b)], dtype=np.int64)
        return cand[np.argsort(T[a, cand] + T[cand, b])]

    def _detour(self, a: int, b: int) -> tuple[float, list[int]]:
        """Quickest path a -> b through one or two via poses found by a bounded search."""
        self._add_pool()
        T, N, k = self._Tall, self.nodes.shape[0], self._k
        cand = np.array([v for v in range(N) if v not in (a, b)])
        if cand.size == 0:
            return float("inf"), []
        ranked = self._ranked(a, b)
        for start in range(0, ranked.size, k):  # k candidates at a time, quickest first
            batch = ranked[start:start + k]
            self._check([(a, v) for v in batch] + [(v, b) for v in batch])
            for v in batch:  # the first safe one is the quickest of all
                if self._safe(a, v) and self._safe(v, b):
                    return float(T[a, v] + T[v, b]), [int(v)]
        # Every candidate was checked from a and to b: a pose no straight move leaves is stuck,
        # and every move to it fails (no order can use it: the caller reports it at once).
        for end in (a, b):
            if not any(self._safe(end, v) for v in cand if v != end):
                self._stuck(end)
                return float("inf"), []
        best = ranked[:k]
        # Two via poses: from the candidates reachable from a to those reaching b.
        near_a = cand[np.argsort(T[a, cand])[:k]]
        near_b = cand[np.argsort(T[cand, b])[:k]]
        self._check([(a, v) for v in near_a] + [(v, b) for v in near_b])
        left = [v for v in set(best) | set(near_a) if self._safe(a, v)]
        right = [w for w in set(best) | set(near_b) if self._safe(w, b)]
        combos = sorted(((T[a, v] + T[v, w] + T[w, b], v, w) for v in left for w in right if v != w))[:k]
        self._check([(v, w) for _, v, w in combos])
        for t, v, w in combos:
            if self._safe(v, w):
                return float(t), [int(v), int(w)]
        return float("inf"), []
