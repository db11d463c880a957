"""The ``exchange`` method: Fedorov exchange over candidate poses in the joint box.

Exact k-pose designs by best-pair Fedorov exchange (rank-2r updates, see
:mod:`optdesign.solvers._design_core`) from greedy and random starts over
candidates built from the model (grid, limit vertices, random poses), then a
local polish of the poses. The relaxation is solved too, for the certified
bound the plan is measured against.
"""

from __future__ import annotations

from ._candidate_base import CandidateMethod

__all__ = ["ExchangeMethod"]


class ExchangeMethod(CandidateMethod):
    """Fedorov exchange over candidate poses (registry name ``"exchange"``)."""

    name = "exchange"
    select_method = "exchange"
