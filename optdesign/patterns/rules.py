"""Joint limits and the patterns: the geometry behind the paper's Rules 1-4.

A pattern column is a set of angles ``base + offsets``. Angles live on the
circle, so a joint with limits ``[lo, hi]`` can host the column iff
``hi - lo`` is at least the column's *covering arc*: the shortest arc that
holds every offset (2 pi minus the widest gap between neighbours). Then a
base exists with every value inside the limits after adding multiples of
2 pi. ``{b, b + pi}`` needs pi (Rule 3: ``b`` in ``[lo, hi - pi]``);
``{b, b +- 2pi/3}`` needs 4pi/3 (so its centre ``b`` lies in
``[lo + 2pi/3, hi - 2pi/3]``; the paper's Rule 4 prints other bounds).

No column of any plan can satisfy eq. (4) on a joint whose range is below pi:
unit vectors inside an open half-circle never sum to zero. That is the
paper's Rule 2; :func:`squeeze_into_limits` builds its plan, the pattern
with such a joint pushed to its limits (``{b, b + pi}`` becomes
``{lo, hi}``).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from .._validation import readonly

__all__ = ["TWO_PI", "ARC_TOL", "covering_arc", "fit_base", "wrap_into_limits", "squeeze_into_limits"]

TWO_PI = 2.0 * np.pi
#: Tolerance (rad) when comparing a covering arc with a joint range.
ARC_TOL = 1e-9


def covering_arc(angles: NDArray[np.float64]) -> tuple[float, float]:
    """The shortest arc holding every angle (mod 2 pi), and the angle where it starts.

    Returns
    -------
    arc : float
        In [0, 2 pi), radians.
    start : float
        The angle (one of ``angles``, mod 2 pi, in [0, 2 pi)) that the arc
        starts from, counter-clockwise.
    """
    a = np.sort(np.mod(np.asarray(angles, dtype=float), TWO_PI))
    gaps = np.diff(np.append(a, a[0] + TWO_PI))
    g = int(np.argmax(gaps))
    return float(TWO_PI - gaps[g]), float(a[(g + 1) % a.size])


@lru_cache(maxsize=4096)
def _geometry(key: bytes) -> tuple[float, float, NDArray[np.float64]]:
    """Covering arc, its start, and the turns that map the offsets onto themselves (cached)."""
    o = np.frombuffer(key, dtype=float)
    arc, start = covering_arc(o)
    ref = np.sort(np.mod(o, TWO_PI))
    turns = []
    for t in np.unique(np.mod(o - o[0], TWO_PI)):
        gap = np.abs(np.sort(np.mod(o + t, TWO_PI)) - ref)
        if np.all(np.minimum(gap, TWO_PI - gap) < ARC_TOL):
            turns.append(t)
    return arc, start, readonly(np.array(turns))


def fit_base(offsets: NDArray[np.float64], lo: float, hi: float) -> float | None:
    """The base angle that centres ``base + offsets`` inside ``[lo, hi]`` (mod 2 pi), or None.

    Every base in an interval of width ``(hi - lo) - arc`` fits (Rules 3-4);
    the centre leaves the same margin to both limits. Where the offsets are
    symmetric (``{0, pi}`` under a half turn, ``{0, +-2pi/3}`` under a third),
    several bases give the same values; the one nearest mid-range is
    returned (lower on ties), as the paper's ``beta = gamma = 0``.
    """
    arc, start, turns = _geometry(np.ascontiguousarray(offsets, dtype=float).tobytes())
    slack = (hi - lo) - arc
    if slack < -ARC_TOL:
        return None
    cands = lo + 0.5 * max(slack, 0.0) - start + turns
    placed = wrap_into_limits(cands, lo, hi)
    value = cands if placed is None else placed
    best = np.lexsort((value, np.round(np.abs(value - 0.5 * (lo + hi)), 9)))[0]
    return float(value[best])


def wrap_into_limits(values: NDArray[np.float64], lo: float, hi: float) -> NDArray[np.float64] | None:
    """``values`` shifted by multiples of 2 pi into ``[lo, hi]``, or None if one cannot be.

    Values within :data:`ARC_TOL` of a limit are put on it.
    """
    r = np.mod(np.asarray(values, dtype=float) - lo, TWO_PI)
    width = hi - lo
    r = np.where((r > width + ARC_TOL) & (r > TWO_PI - ARC_TOL), 0.0, r)
    if np.any(r > width + ARC_TOL):
        return None
    return lo + np.minimum(r, width)


def squeeze_into_limits(offsets: NDArray[np.float64], lo: float, hi: float) -> NDArray[np.float64]:
    """Rule 2: map a column that does not fit onto ``[lo, hi]``, keeping its order around the circle.

    Each value's position along the column's covering arc is scaled onto the
    joint range, so ``{b, b + pi}`` becomes ``{lo, hi}``.
    """
    arc, start = covering_arc(offsets)
    pos = np.mod(np.asarray(offsets, dtype=float) - start, TWO_PI)
    pos = np.where(pos > arc + ARC_TOL, 0.0, np.minimum(pos, arc))  # rounding just below start
    scale = (hi - lo) / arc if arc > 0 else 0.0
    return lo + pos * scale
