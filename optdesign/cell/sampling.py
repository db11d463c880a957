"""Feasible poses by rejection sampling, with the boundary poses optimal designs favour.

D- and A-optimal plans put many joints at their limits (the seed paper's Rule 2), so the
draws mix three kinds inside the margin-shrunk joint box: uniform poses, poses with some
joints at a bound (each joint with probability 1/3), and vertices (every joint at a bound).
A fourth kind puts some joints just inside a bound (within 5 % of the range), where the
optimum sits when another constraint, not the limit, is active. The search is bounded; when it finds too few feasible poses the error names the
constraint that rejected most draws.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidInputError

__all__ = ["sample_feasible", "boundary_mix"]

#: Fractions of uniform, partly-at-a-bound, vertex and partly-near-a-bound draws.
MIX = (0.4, 0.3, 0.1, 0.2)


def boundary_mix(lo: NDArray[np.float64], hi: NDArray[np.float64], size: int,
                 gen: np.random.Generator) -> NDArray[np.float64]:
    """``size`` poses in the box ``[lo, hi]``: uniform, some joints at a bound, vertices, some
    joints near a bound (see MIX)."""
    n = lo.size
    q = gen.uniform(lo, hi, size=(size, n))
    kind = gen.choice(len(MIX), size=size, p=MIX)[:, None]
    upper_side = gen.random((size, n)) < 0.5
    some = gen.random((size, n)) < 1 / 3
    at = np.where(upper_side, hi, lo)
    inset = 0.05 * (hi - lo) * gen.random((size, n))
    near = np.where(upper_side, hi - inset, lo + inset)
    q = np.where((kind == 2) | ((kind == 1) & some), at, q)
    return np.where((kind == 3) & some, near, q)


def _nearest(v: Any) -> tuple[float, str]:
    """The draw of ``v`` whose worst violation is smallest: (that amount, what it violates in words)."""
    worst = np.where(np.asarray(v.units)[None, :] == "rad", v.amounts * 0.1, v.amounts).max(axis=1)
    worst = np.where(v.feasible, np.inf, worst)  # (0.1 m per rad: angles and lengths on one scale)
    k = int(np.argmin(worst))
    return (float(worst[k]), v.describe(k).split(": ", 1)[1]) if np.isfinite(worst[k]) else (np.inf, "")


def sample_feasible(cell: Any, model: Any, n: int, rng: Any = None, *,
                    max_draws: int | None = None) -> NDArray[np.float64]:
    """``n`` poses (n, joints) that satisfy every constraint of ``cell``.

    Parameters
    ----------
    cell : Cell
    model : KinematicModel
    n : int
        Number of poses wanted, >= 1.
    rng : numpy Generator, int or None
    max_draws : int, optional
        Bound on the poses drawn (default ``max(100 n, 20000)``).

    Raises
    ------
    InvalidInputError
        When fewer than ``n`` feasible poses turn up within ``max_draws`` draws; the message
        names the constraint that rejected most of them (line of sight and self-collision are
        checked, and counted, only on the draws that pass the other constraints), and what
        the draw nearest to feasible violates, by how much, and where (the segment, the pair
        of links: ``table by 110 mm (J1-J2)``).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InvalidInputError(f"The number of feasible poses to draw must be an integer >= 1; got {n!r}.")
    limit = max(100 * int(n), 20000) if max_draws is None else int(max_draws)
    if limit < n:
        raise InvalidInputError(f"max_draws ({limit}) must be at least the number of poses asked ({n}).")
    gen = np.random.default_rng(rng)
    lo, hi = cell.joint_bounds(model)
    found: list[NDArray[np.float64]] = []
    n_found = drawn = 0
    rejected: dict[str, int] = {}
    nearest: tuple[float, str] = (np.inf, "")  # the draw closest to feasible, in words
    batch = min(limit, max(4 * int(n), 4096))
    while n_found < n and drawn < limit:
        size = min(batch, limit - drawn)
        q = boundary_mix(lo, hi, size, gen)
        ok = np.ones(size, dtype=bool)
        for stage in cell.staged() or (cell,):  # the pairwise checks only on what passes the rest
            idx = np.flatnonzero(ok)
            if not idx.size:
                break
            v = stage.violations(model, q[idx])
            ok[idx] = v.feasible
            for name, count in v.counts().items():
                rejected[name] = rejected.get(name, 0) + count
            if n_found + int(ok.sum()) < n and v.amounts.size:
                nearest = min(nearest, _nearest(v))
        found.append(q[ok])
        n_found += int(ok.sum())
        drawn += size
    if n_found < n:
        worst = max(rejected, key=rejected.get) if rejected else "none"
        raise InvalidInputError(
            f"Only {n_found} of the {n} feasible poses asked were found in {drawn} draws in the cell "
            f"of robot {model.name!r}; the constraint {worst!r} rejected most draws "
            f"({rejected.get(worst, 0)} of {drawn}); the nearest draw violates {nearest[1]}: loosen it.")
    from .._progress import note

    note(f"cell: {n_found} of {drawn} drawn poses feasible ({n_found / max(drawn, 1):.1%})")
    out = np.concatenate(found)[:n]
    return out
