"""The geometric patterns (5)-(9) of the seed paper, for 2-, 3- and 4-link chains.

Each pattern satisfies eq. (4) for *every* value of its free angles. The
alphas (column 1) are free because q_1 never enters eq. (4). In pattern (9)
the shift printed "pi_2" in the paper is pi: with pi/2 the sum over poses of
``e^{i q_3}`` is ``2 e^{i gamma}(1 + i) != 0``.

Pattern (9) with ``beta2 = beta1`` needs the least joint range (pi on every
column): its column 2 becomes ``{beta, beta + pi}`` twice and the shift
``beta1 - beta2`` of column 4 vanishes. The ties record that choice; the
covering arc of column 2 is ``pi + dist(beta1 - beta2, pi Z)``, so no other
choice fits a narrower joint.
"""

from __future__ import annotations

from types import MappingProxyType
from typing import Mapping

from .symbolic import SymbolicPlan

__all__ = ["PATTERNS", "pattern"]

_ROWS = {
    5: [["alpha1", "beta"],
        ["alpha2", "beta + pi"]],
    6: [["alpha1", "beta"],
        ["alpha2", "beta + 2pi/3"],
        ["alpha3", "beta - 2pi/3"]],
    7: [["alpha1", "beta", "gamma"],
        ["alpha2", "beta + 2pi/3", "gamma + 2pi/3"],
        ["alpha3", "beta - 2pi/3", "gamma - 2pi/3"]],
    8: [["alpha1", "beta1", "gamma"],
        ["alpha2", "beta1 + pi", "gamma"],
        ["alpha3", "beta2", "gamma + pi"],
        ["alpha4", "beta2 + pi", "gamma + pi"]],
    9: [["alpha1", "beta1", "gamma", "delta"],
        ["alpha2", "beta1 + pi", "gamma", "delta + pi"],
        ["alpha3", "beta2", "gamma + pi", "delta + beta1 - beta2"],
        ["alpha4", "beta2 + pi", "gamma + pi", "delta + beta1 - beta2 + pi"]],
}
_TIES = {8: (("beta2", "beta1"),), 9: (("beta2", "beta1"),)}

#: Equation number -> the pattern, e.g. ``PATTERNS[9]`` is the 4-link, 4-pose pattern.
PATTERNS: Mapping[int, SymbolicPlan] = MappingProxyType({
    eq: SymbolicPlan.parse(rows, f"({eq})", _TIES.get(eq, ())) for eq, rows in _ROWS.items()})


def pattern(eq: int) -> SymbolicPlan:
    """The pattern of the paper's equation ``eq`` (5 to 9)."""
    from ..errors import InvalidInputError

    if eq not in PATTERNS:
        raise InvalidInputError(f"The 'eq' parameter of pattern must be one of 5, 6, 7, 8, 9. Got {eq!r} instead.")
    return PATTERNS[eq]
