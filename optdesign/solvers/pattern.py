"""The ``pattern`` method: the seed paper's geometric patterns (section 3), for planar chains.

Maps :func:`optdesign.patterns.pattern_plan` onto the shared
:class:`~optdesign.result.Result`: ``optimal`` when eq. (4) holds inside the
limits (the information matrix is diagonal, so the plan reaches Hadamard's
bound for both the D- and the A-criterion), ``rule2`` with the Rule-2 plan
when joint limits make eq. (4) unsatisfiable, ``infeasible`` when the
requested pose count is not reachable by the constructions.

Option ``family="extended"`` (``optdesign.design(..., family="extended")``)
adds the Gray-code patterns, which need fewer poses for long chains.
"""

from __future__ import annotations

import time
from typing import Any

from ..errors import NotIdentifiableError
from ..evaluation import evaluate
from ..result import INFEASIBLE, OPTIMAL, RULE2, Result
from .base import Method, Problem
from .feasibility import cell_verdict

__all__ = ["PatternMethod"]


class PatternMethod(Method):
    """Closed-form plans from the paper's patterns, properties and rules (planar chains, 2-12 links)."""

    name = "pattern"
    modules = ()
    criteria = ("D", "A")
    supports_prior = False      # a fixed geometric construction: it cannot complement M0

    def check_options(self, options: Any) -> None:
        """Raise InvalidInputError for an option other than ``family``."""
        Problem(model=None, options=dict(options)).merged_options({"family": "paper"}, self.name)  # type: ignore[arg-type]

    def solve(self, problem: Problem) -> Result:
        from ..patterns import pattern_plan

        opts = problem.merged_options({"family": "paper"}, self.name)
        t0 = time.perf_counter()
        pr = pattern_plan(problem.model, problem.poses, family=opts["family"])
        elapsed = time.perf_counter() - t0
        plan = pr.plan if pr.status == OPTIMAL else pr.rule2_plan
        ev = None
        if plan is not None:
            try:
                ev = evaluate(problem.model, plan)
            except NotIdentifiableError:  # a Rule-2 seed on joints with zero range can be singular
                ev = None
        # The construction, for the record: everything of PatternResult.to_dict but the plans.
        info = {k: v for k, v in pr.to_dict().items()
                if k not in ("status", "message", "plan", "rule2_plan", "table")}
        status = {OPTIMAL: OPTIMAL, RULE2: RULE2}.get(pr.status, INFEASIBLE)
        message = pr.message
        said = cell_verdict(problem.model, None if plan is None else plan.q)
        if said is not None:        # the pattern ignores the cell: say so, never "optimal"
            status, message = INFEASIBLE, f"{said} ({pr.message})"
        return Result(plan=plan, status=status, message=message, method=self.name,
                      criterion=problem.criterion.name, evaluation=ev,
                      bounds=None if ev is None else ev.bounds, solve_time_s=elapsed, info=info)
