"""Which tracker station measures each pose: what each station sees, and the design's choice.

With several tracker stations (``[[constraints.tracker]]`` and ``noise_model = "tracker"``) a
pose can be measured from any station that sees it (range, incidence, line of sight of that
station). A station that sees a pose gives it its own noise (range, line of sight) and, for the
stations after the first, its frame's columns; so the station is part of the design: a plan
carries one per pose (:attr:`optdesign.plan.Plan.stations`).

- :func:`feasible_per_station`: per pose and station, whether the cell accepts the pose as
  seen from that station (the cell with that station alone).
- :func:`feasible_at` / :func:`violations_at`: a plan's exact cell check with its stations.
- :func:`station_blocks`: the weighted Jacobian of every pose from every station: the
  candidates of the candidate methods are (pose, station) pairs.
- :func:`choose_stations`: given the poses, each pose's station by coordinate ascent on the
  criterion (each pose in turn takes the station that is best given the others, sweeps until
  none changes), from several starts (the nearest station, each station for all poses).

A plan without stations is measured from each pose's nearest station (the rule of
:meth:`optdesign.models.noise.TrackerNoise.assign`).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["station_count", "nearest_stations", "single_station_cells", "feasible_per_station",
           "feasible_at", "violations_at", "station_blocks", "choose_stations"]

Array = NDArray[np.float64]

#: Sweeps of the coordinate ascent at most (each visits every pose once; it stops earlier
#: when no pose changes station).
MAX_SWEEPS = 20


def station_count(model: Any) -> int:
    """Tracker stations of ``model``'s noise model (0 without a tracker noise model)."""
    noise = getattr(model, "noise_model", None)
    return 0 if noise is None else int(noise.n_stations)


def _points(model: Any, q: Array) -> Array:
    npos = model._position_count()
    return np.asarray(model.measure(q), dtype=float)[:, :npos].reshape(q.shape[0], -1, 3)


def nearest_stations(model: Any, q: Any) -> NDArray[np.int64]:
    """Each pose's nearest station (0-based), the rule of a plan that names none."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    return np.asarray(model.noise_model.assign(_points(model, q)), dtype=np.int64)


def single_station_cells(cell: Any) -> list[Any] | None:
    """The cell as seen from each station alone (that station its only tracker); None for a
    cell without several stations."""
    stations = getattr(cell, "stations", ())
    if cell is None or getattr(cell, "tracker", None) is None or not stations:
        return None
    return [replace(cell, tracker=t, stations=()) for t in (cell.tracker, *stations)]


def feasible_per_station(model: Any, q: Any) -> NDArray[np.bool_]:
    """(m, S): True where the cell accepts pose k seen from station s (all True without a cell;
    a cell with one tracker gives every station its verdict)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    S = max(station_count(model), 1)
    cell = model.cell
    if cell is None:
        return np.ones((q.shape[0], S), dtype=bool)
    cells = single_station_cells(cell)
    if cells is None:
        ok = np.asarray(cell.feasible(model, q), dtype=bool)
        return np.repeat(ok[:, None], S, axis=1)
    return np.stack([np.asarray(c.feasible(model, q), dtype=bool) for c in cells], axis=1)


def feasible_at(model: Any, q: Any, stations: Any) -> NDArray[np.bool_]:
    """True for each pose the cell accepts as seen from its station (m,)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    cell = model.cell
    if cell is None:
        return np.ones(q.shape[0], dtype=bool)
    cells = single_station_cells(cell)
    if cells is None:
        return np.asarray(cell.feasible(model, q), dtype=bool)
    s = model.noise_model.check_stations(stations, q.shape[0])
    ok = np.zeros(q.shape[0], dtype=bool)
    for k, c in enumerate(cells):
        on = np.flatnonzero(s == k)
        if on.size:
            ok[on] = np.asarray(c.feasible(model, q[on]), dtype=bool)
    return ok


def violations_at(model: Any, q: Any, stations: Any) -> Any:
    """The cell's :class:`~optdesign.cell.violations.Violations` of the poses, each seen from
    its station: the columns of every station's check, a pose's amounts from its own."""
    from .cell.violations import Violations

    q = np.atleast_2d(np.asarray(q, dtype=float))
    cell = model.cell
    cells = single_station_cells(cell)
    if cells is None:
        return cell.violations(model, q)
    s = model.noise_model.check_stations(stations, q.shape[0])
    parts = {k: (np.flatnonzero(s == k), c.violations(model, q[s == k]))
             for k, c in enumerate(cells) if (s == k).any()}
    names: dict[str, tuple[str, tuple[str, ...]]] = {}
    for _, v in parts.values():
        for n, u, lab in zip(v.names, v.units, v.labels):
            names.setdefault(n, (u, lab))
    cols = list(names)
    amounts = np.zeros((q.shape[0], len(cols)))
    where = np.full((q.shape[0], len(cols)), -1, dtype=int)
    for on, v in parts.values():
        for j, n in enumerate(v.names):
            c = cols.index(n)
            amounts[on, c], where[on, c] = v.amounts[:, j], v.where_index[:, j]
    return Violations(names=tuple(cols), units=tuple(names[n][0] for n in cols), amounts=amounts,
                      where_index=where, labels=tuple(names[n][1] for n in cols))


def station_blocks(model: Any, q: Any) -> Array:
    """Weighted Jacobian (m, S, r, p) of every pose seen from every station."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    S = station_count(model)
    return np.stack([np.asarray(model.weighted_jacobian(q, np.full(q.shape[0], s)), dtype=float)
                     for s in range(S)], axis=1)


def _scores(crit: Any, stack: Array, scales: Array) -> Array:
    """Score (larger is better, -inf singular) of each matrix of ``stack`` (..., p, p)."""
    if crit is None or getattr(crit, "name", "D") == "D":   # batched: the ranking of log det M
        sign, ld = np.linalg.slogdet(stack)
        return np.where(sign > 0, ld, -np.inf)
    flat = stack.reshape(-1, *stack.shape[-2:])
    return np.array([float(crit.score(crit.value(M, scales))) for M in flat]).reshape(stack.shape[:-2])


def choose_stations(model: Any, q: Any, crit: Any = None, prior: Any = None, start: Any = None,
                    allowed: Any = None, seed: int = 0) -> NDArray[np.int64]:
    """Each pose's station (m,), 0-based, maximising the criterion given the poses.

    A local search over assignments: single moves (one pose changes station, the best given
    the others) until none improves, then pair moves (two poses change station together:
    the frame of a station after the first is only seen through several poses, so one pose
    alone moving to it can lose what two gain), until neither improves.

    Parameters
    ----------
    model : KinematicModel
        With a tracker noise model of several stations.
    q : array (m, n)
    crit : Criterion, optional
        Its ``score`` is maximised (default D: log det M).
    prior : array (p, p), optional
        Information known before these poses (added to M).
    start : sequence of int, optional
        A first assignment to improve (besides the built-in starts).
    allowed : bool array (m, S), optional
        The stations each pose may take (default :func:`feasible_per_station`); a pose that
        no station sees keeps its nearest one (the cell's repair then replaces it).
    seed : int
        Of the random starts.

    Returns
    -------
    ndarray of int (m,)
        The best assignment reached from the nearest stations, ``start``, each station for
        every pose (where it sees the pose) and :data:`RANDOM_STARTS` random assignments.
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    m, S = q.shape[0], station_count(model)
    near = nearest_stations(model, q)
    if S <= 1:
        return near
    ok = feasible_per_station(model, q) if allowed is None else np.array(allowed, dtype=bool)
    unseen = np.flatnonzero(~ok.any(axis=1))
    ok[unseen, near[unseen]] = True
    B = station_blocks(model, q)
    Mk = np.einsum("ksri,ksrj->ksij", B, B)               # (m, S, p, p)
    p = Mk.shape[-1]
    M0 = np.zeros((p, p)) if prior is None else np.asarray(prior, dtype=float)
    scales = np.asarray(model.param_scales, dtype=float)
    # While a start leaves a station frame unseen (singular), a small ridge lets poses compare.
    ridge = 1e-9 * max(1.0, float(np.trace(Mk.sum(axis=(0, 1))))) / p * np.eye(p)
    rng = np.random.default_rng(seed)
    starts = [near] + ([model.noise_model.check_stations(start, m)] if start is not None else [])
    starts += [np.full(m, s) for s in range(S)]
    starts += [rng.integers(0, S, size=m) for _ in range(RANDOM_STARTS)]
    best, best_val = near, -np.inf
    first_ok = np.argmax(ok, axis=1)
    for a0 in starts:
        a = np.where(ok[np.arange(m), a0], a0, first_ok)
        a = _search(a, Mk, ok, M0, ridge, crit, scales)
        val = float(_scores(crit, M0 + Mk[np.arange(m), a].sum(axis=0), scales))
        if val > best_val + 1e-12 * max(1.0, abs(val)):
            best, best_val = a, val
    return best


#: Random assignments the local search starts from besides the structured ones.
RANDOM_STARTS = 4


def _better(new: float, cur: float) -> bool:
    return bool(new > cur + 1e-12 * max(1.0, abs(new)))


def _search(a: NDArray[np.int64], Mk: Array, ok: NDArray[np.bool_], M0: Array, ridge: Array,
            crit: Any, scales: Array) -> NDArray[np.int64]:
    """Single then pair moves from assignment ``a`` until neither improves."""
    a = np.array(a)
    m = a.size
    rows = np.arange(m)
    M = M0 + Mk[rows, a].sum(axis=0)
    for _ in range(MAX_SWEEPS):
        changed = False
        for k in range(m):                         # single moves
            rest = M - Mk[k, a[k]]
            vals = np.where(ok[k], _scores(crit, rest[None] + Mk[k] + ridge, scales), -np.inf)
            b = int(np.argmax(vals))
            if b != a[k] and _better(vals[b], vals[a[k]]):
                a[k], M, changed = b, rest + Mk[k, b], True
        if changed:
            continue
        cur = float(_scores(crit, M + ridge, scales))
        for k in range(m - 1):                     # pair moves: pose k and every later pose l
            rest = M[None] - Mk[k, a[k]][None] - Mk[rows[k + 1:], a[k + 1:]]       # (L, p, p)
            stack = rest[:, None, None] + Mk[k][None, :, None] + Mk[k + 1:][:, None, :] + ridge
            vals = _scores(crit, stack, scales)                                    # (L, S, S)
            vals = np.where(ok[k][None, :, None] & ok[k + 1:][:, None, :], vals, -np.inf)
            li, s, t = np.unravel_index(int(np.argmax(vals)), vals.shape)
            if _better(vals[li, s, t], cur):
                l = k + 1 + int(li)
                M = M - Mk[k, a[k]] - Mk[l, a[l]] + Mk[k, s] + Mk[l, t]
                a[k], a[l], changed = int(s), int(t), True
                cur = float(vals[li, s, t])
        if not changed:
            break
    return a
