"""The seed paper's three properties of optimal planar plans, as operations on arrays.

Every function works on a plan array of shape (m, n, ...) whose first axis is
the pose and second the joint; trailing axes ride along unchanged, so the same
code composes numeric plans (m, n) and the symbolic forms (m, n, 1 + S) of
:class:`~optdesign.patterns.symbolic.SymbolicPlan`.

Property 1 (superposition)
    The union of plans that satisfy eq. (4) satisfies it: every condition is a
    sum over poses.
Property 2 (permutation)
    The paper says columns ``q_2..q_n`` may be rearranged at will. That is
    true for patterns (5)-(8), whose every *subset* of columns (not only
    every interval q_j..q_i) has a vanishing sum, but false in general:
    pattern (9) with q_2 and q_3 swapped gives ``sum_k e^{i(q_3 + q_4)} =
    4 e^{i(beta1 + delta)}``; only the orders (2, 3, 4) and (4, 3, 2) of its
    columns keep eq. (4). (The paper's proof assumes that shifted plans stay
    optimal.) For a composition (Property 3) the sum of an interval factors
    into one sum per block over the columns of the block inside the
    interval, so any interleaving of the blocks' columns keeps eq. (4) as
    long as each block of (9) keeps its own column order. Column ``q_1``
    never enters eq. (4), which only sums ``q_j..q_i`` with ``j >= 2``.
Property 3 (composition)
    An optimal plan of an n1-link chain (m1 poses) and one of an n2-link chain
    (m2 poses) give an optimal plan of ``n1 + n2 - 1`` links with ``m1 * m2``
    poses: the Cartesian product of their poses, the second chain's first
    column (a virtual joint) dropped. Conditions inside one chain hold m2 (or
    m1) times over; a condition that straddles the junction factors as
    ``(sum over chain-1 poses of e^{i(q_j+..+q_n1)}) * (sum over chain-2 poses
    of e^{i(q_2+..+q_i')})`` and its first factor is an eq. (4) sum of chain 1.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import PlanError

__all__ = ["superpose", "permute", "compose", "product_index", "transposition"]


def _array(plan: Any, what: str) -> NDArray[Any]:
    q = getattr(plan, "q", plan)  # a Plan, or anything array-like
    arr = np.asarray(q)
    if arr.ndim < 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise PlanError(f"{what} needs plans of shape (poses, joints, ...); got shape {arr.shape}.")
    return arr


def superpose(*plans: Any) -> NDArray[Any]:
    """Property 1: the union of the poses of several plans of the same chain.

    Parameters
    ----------
    *plans : array (m_i, n, ...) or Plan
        Plans of the same chain (same n).

    Returns
    -------
    ndarray (sum m_i, n, ...)
    """
    if not plans:
        raise PlanError("superpose needs at least one plan.")
    arrs = [_array(p, "superpose") for p in plans]
    if len({a.shape[1:] for a in arrs}) != 1:
        raise PlanError(f"superpose needs plans of one chain; got shapes {[a.shape for a in arrs]}.")
    return np.concatenate(arrs, axis=0)


def permute(plan: Any, order: Sequence[int]) -> NDArray[Any]:
    """Property 2: rearrange columns 2..n; ``out[:, j] = plan[:, order[j]]``.

    Eq. (4) is kept for the orders the module docstring describes, not for
    every order of every plan.

    Parameters
    ----------
    plan : array (m, n, ...) or Plan
    order : sequence of int
        A permutation of ``0..n-1`` (0-based) that keeps ``order[0] == 0``:
        column 1 is not part of eq. (4) and so stays where it is.
    """
    arr = _array(plan, "permute")
    n = arr.shape[1]
    idx = [int(i) for i in order]
    if sorted(idx) != list(range(n)) or idx[0] != 0:
        raise PlanError(f"permute needs a permutation of 0..{n - 1} that keeps column 0 first; "
                        f"got {list(order)}.")
    return arr[:, idx]


def transposition(n: int, a: int, b: int) -> tuple[int, ...]:
    """The ``order`` for :func:`permute` that swaps columns ``a`` and ``b`` (0-based)."""
    order = list(range(n))
    order[a], order[b] = order[b], order[a]
    return tuple(order)


def product_index(m1: int, m2: int) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Pose indices of the Cartesian product, chain-1 pose major (as the paper's eq. 10)."""
    return np.repeat(np.arange(m1), m2), np.tile(np.arange(m2), m1)


def compose(first: Any, second: Any) -> NDArray[Any]:
    """Property 3: compose an n1-link plan with an n2-link plan into an (n1 + n2 - 1)-link plan.

    Parameters
    ----------
    first : array (m1, n1, ...) or Plan
        Plan of links 1..n1.
    second : array (m2, n2, ...) or Plan
        Plan of a virtual link followed by links n1+1..n1+n2-1; its first
        column (the virtual joint) is dropped.

    Returns
    -------
    ndarray (m1 * m2, n1 + n2 - 1, ...)
        Pose ``k1 * m2 + k2`` is pose k1 of ``first`` followed by columns
        2..n2 of pose k2 of ``second``.
    """
    a, b = _array(first, "compose"), _array(second, "compose")
    if a.shape[2:] != b.shape[2:]:
        raise PlanError(f"compose needs plans with the same trailing shape; got {a.shape} and {b.shape}.")
    i1, i2 = product_index(a.shape[0], b.shape[0])
    return np.concatenate([a[i1], b[i2][:, 1:]], axis=1)
