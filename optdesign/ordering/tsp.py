"""The order of least total move time: exact dynamic programming, or LKH-3 through elkai.

The problem is a travelling-salesman problem on a cost matrix ``C`` (R, R) of
move times between the required poses. With a home pose it is node 0 and the
poses are nodes 1..R-1; the run starts at home, and ends there (``closed``) or
at its last pose. Without a home the run is an open path through all poses,
starting and ending anywhere.

* :func:`held_karp` - Held and Karp's dynamic programme over subsets, exact,
  O(2^P P^2) for P poses: the truth for small plans (the tests check it
  against every permutation).
* :func:`lkh` - LKH-3 (Helsgaun's Lin-Kernighan-Helsgaun heuristic) through the
  ``elkai`` wheel. The open variants become closed tours: a free return to home
  (an asymmetric matrix) or a dummy node at zero cost from and to every pose.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import SolverError

__all__ = ["EXACT_MAX", "held_karp", "lkh", "route_cost"]

#: Largest number of poses solved exactly by default (2^12 subsets: a few tens of ms).
EXACT_MAX = 12
#: LKH works on integers: the largest move time maps to this many units.
_INT_SCALE = 1_000_000
#: ... and no cost above this (LKH's precision factor 100 must stay inside 32-bit ints).
_INT_MAX = 10_000_000
#: LKH-3 parameters of a quick search (``lkh(quick=True)``): one run, a few trials, a short
#: ascent for the candidate edges; about 5 times quicker than one default run on 60 poses.
_QUICK = "RUNS = 1\nMAX_TRIALS = 5\nINITIAL_PERIOD = 10\n"
#: Above this many nodes every LKH search is the quick one: LKH's default run grows like the
#: cube of the node count (UR5, 10 runs: 0.8 s at 100 poses, 3.8 s at 200, 25 s at 400, 204 s
#: at 1000), the quick one stays in seconds up to optdesign.limits.MAX_ORDER_POSES.
QUICK_ABOVE = 200
#: From this many nodes LKH runs in a child process that Ctrl-C can stop (the C call does
#: not look at signals); below it a call takes well under a second, a fork is not worth it.
CHILD_FROM = 80


def route_cost(C: NDArray[np.float64], order: NDArray[np.int64], home: bool, closed: bool) -> float:
    """Total cost of visiting the poses in ``order`` (indices 0..P-1 among the poses)."""
    off = 1 if home else 0
    nodes = list(np.asarray(order, dtype=int) + off)
    if home:
        nodes = [0] + nodes + ([0] if closed else [])
    return float(sum(C[a, b] for a, b in zip(nodes[:-1], nodes[1:])))


def held_karp(C: NDArray[np.float64], home: bool, closed: bool) -> tuple[NDArray[np.int64], float]:
    """Exact least-cost order of the poses; returns (order, cost).

    ``dp[S, j]``: least cost of starting (at home, or anywhere) and visiting the pose set
    S, ending at pose j. Each subset's row is one vectorised minimum over its members.
    """
    off = 1 if home else 0
    P = C.shape[0] - off
    if P <= 0:
        return np.zeros(0, dtype=np.int64), 0.0
    Cp = C[off:, off:]
    full = (1 << P) - 1
    dp = np.full((1 << P, P), np.inf)
    parent = np.full((1 << P, P), -1, dtype=np.int64)
    for j in range(P):
        dp[1 << j, j] = C[0, off + j] if home else 0.0
    # Layer by layer (subsets of c poses), each layer one vectorised minimum: cand[S, j, k]
    # is the cost of ending at j coming from k, having visited S minus j.
    masks = np.arange(1 << P)
    count = np.zeros(1 << P, dtype=np.int64)
    for j in range(P):
        count += (masks >> j) & 1
    bit = 1 << np.arange(P)
    for c in range(2, P + 1):
        S = masks[count == c]
        has = (S[:, None] & bit[None, :]) != 0
        prev = S[:, None] ^ bit[None, :]
        cand = dp[prev] + Cp.T[None, :, :]
        k = np.argmin(cand, axis=2)
        best = np.take_along_axis(cand, k[:, :, None], axis=2)[:, :, 0]
        dp[S] = np.where(has, best, np.inf)
        parent[S] = np.where(has, k, -1)
    last = dp[full] + (C[off:, 0] if (home and closed) else 0.0)
    j = int(np.argmin(last))
    cost = float(last[j])
    if not np.isfinite(cost):  # no order of finite cost: the caller reports it
        return np.arange(P, dtype=np.int64), cost
    order, mask = [], full
    while j >= 0:
        order.append(j)
        j, mask = int(parent[mask, j]), mask ^ (1 << j)
    return np.array(order[::-1], dtype=np.int64), cost


def lkh(C: NDArray[np.float64], home: bool, closed: bool, runs: int = 10,
        quick: bool = False) -> tuple[NDArray[np.int64], float]:
    """Least-cost order found by LKH-3 (elkai); returns (order, cost). Needs at least 3 nodes.

    ``quick``: a short search (:data:`_QUICK`, ``runs`` aside) for orders that only have to
    say which moves to check next.
    """
    try:
        import elkai
    except ImportError:
        raise SolverError("ordering more than a dozen poses needs elkai: pip install elkai") from None
    off = 1 if home else 0
    P = C.shape[0] - off
    if home:
        M = C.copy()
        if not closed:
            M[:, 0] = 0.0  # the return to home is free: the run ends at its last pose
        start = 0
    else:
        M = np.zeros((P + 1, P + 1))  # node P: a dummy joining the two ends of the open path
        M[:P, :P] = C
        start = P
    if M.shape[0] < 3:
        return held_karp(C, home, closed)
    finite = M[np.isfinite(M)]
    top = float(finite.max()) if finite.size and finite.max() > 0 else 1.0
    # A move with no safe path costs more than any tour of safe moves; LKH multiplies the
    # integer costs by 100 inside 32-bit ints, so the penalty bounds the scale.
    penalty = (M.shape[0] + 1) * top
    scale = min(_INT_SCALE / top, _INT_MAX / penalty)
    Mi = np.rint(np.where(np.isfinite(M), M, penalty) * scale).astype(np.int64)
    np.fill_diagonal(Mi, 0)
    quick = quick or Mi.shape[0] > QUICK_ABOVE
    if Mi.shape[0] >= CHILD_FROM:
        tour = _in_child(Mi, runs, quick)
    else:
        tour = _tour(Mi, runs, quick)
    k = tour.index(start)
    tour = tour[k + 1:] + tour[:k]  # the nodes after the start, in order
    order = np.array(tour, dtype=np.int64) - off
    if sorted(order.tolist()) != list(range(P)):
        raise SolverError("LKH returned a tour that does not visit every pose once.")
    return order, route_cost(C, order, home, closed)


def _tour(Mi: NDArray[np.int64], runs: int, quick: bool) -> list[int]:
    """LKH-3's tour of the integer matrix ``Mi`` (0-based, without the return)."""
    import elkai

    tour = _solve_quick(Mi) if quick else None
    if tour is None:
        tour = elkai.DistanceMatrix(Mi.tolist()).solve_tsp(runs=1 if quick else runs)[:-1]
    return list(tour)


def _child_main(conn: Any, Mi: NDArray[np.int64], runs: int, quick: bool) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides; no traceback from here
    try:
        conn.send(("ok", _tour(Mi, runs, quick)))
    except BaseException as e:  # noqa: BLE001 - reported by the parent
        conn.send(("error", f"{type(e).__name__}: {e}"))
    finally:
        conn.close()


def _in_child(Mi: NDArray[np.int64], runs: int, quick: bool) -> list[int]:
    """:func:`_tour` in a forked child: Ctrl-C in the parent ends it at once (the wait polls
    every 0.1 s), where the C call itself runs to its end. Falls back to this process when no
    child can be had."""
    import multiprocessing as mp
    import warnings

    fork = mp.get_context("fork")
    conn, child_conn = fork.Pipe(duplex=False)
    proc = fork.Process(target=_child_main, args=(child_conn, Mi, runs, quick), daemon=True,
                        name="optdesign-lkh")
    try:
        with warnings.catch_warnings():  # as for the relaxation beside the search: BLAS threads only
            warnings.filterwarnings("ignore", r".*multi-threaded.*fork", DeprecationWarning)
            proc.start()
    except OSError:
        return _tour(Mi, runs, quick)
    finally:
        child_conn.close()
    try:
        while not conn.poll(0.1):
            if not proc.is_alive() and not conn.poll(0):
                raise SolverError(f"LKH's process ended without a tour (exit code {proc.exitcode}).")
        try:
            kind, value = conn.recv()
        except EOFError:
            raise SolverError("LKH's process ended without a tour.") from None
    finally:  # Ctrl-C included: the child never outlives the call
        if proc.is_alive():
            proc.kill()
        proc.join()
        conn.close()
    if kind != "ok":
        raise SolverError(f"LKH failed: {value}")
    return [int(i) for i in value]


def _solve_quick(Mi: NDArray[np.int64]) -> list[int] | None:
    """A tour (0-based, without the return) of LKH-3 with the :data:`_QUICK` parameters, or None
    when this elkai does not expose its solver (the caller then runs one default run)."""
    try:
        from elkai import _elkai
    except ImportError:
        return None
    solve = getattr(_elkai, "solve_problem", None)
    if solve is None:
        return None
    kind = "TSP" if np.array_equal(Mi, Mi.T) else "ATSP"
    text = (f"TYPE : {kind}\nDIMENSION : {Mi.shape[0]}\nEDGE_WEIGHT_TYPE : EXPLICIT\n"
            "EDGE_WEIGHT_FORMAT : FULL_MATRIX\nEDGE_WEIGHT_SECTION\n"
            + "".join(" ".join(map(str, row.tolist())) + "\n" for row in Mi))  # a row at a time
    return [int(i) - 1 for i in solve(_QUICK + "PROBLEM_FILE = :stdin:\n", text)]
