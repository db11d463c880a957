"""The ``relax`` method: approximate design over candidate poses, rounding, exchange polish.

The convex relaxation over candidate poses in the joint box (barrier Newton
with column generation; cvxpy + Clarabel is available through
:func:`optdesign.select`), its Kiefer-Wolfowitz bound certified over the box by
a local search of the sensitivity, Pukelsheim-Rieder efficient rounding to the
requested number of poses, Fedorov exchange from the rounded design and a few
other starts, then a local polish of the poses.
"""

from __future__ import annotations

from ._candidate_base import CandidateMethod

__all__ = ["RelaxMethod"]


class RelaxMethod(CandidateMethod):
    """Relaxation + rounding + exchange polish (registry name ``"relax"``)."""

    name = "relax"
    select_method = "auto"
