"""Shared ``solve`` of the candidate-based registry methods (``exchange`` and ``relax``).

Both build candidate poses from the model's joint box
(:func:`optdesign.candidates.make_candidates`), run the pipeline of
:func:`optdesign.select.continuous_design` (relaxation with the KW bound
certified over the box, exact design over the candidates, local polish of the
poses) and evaluate the plan against the tighter of Hadamard's bound (planar
models) and the relaxation bound.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .. import criteria as C
from ..errors import NotIdentifiableError
from ..plan import Plan
from ..result import CONVERGED, OPTIMAL, USER_LIMIT, Result
from . import Method, Problem

__all__ = ["CandidateMethod", "default_poses", "tighter_bounds"]

#: Options every candidate method accepts, with their defaults.
OPTIONS: dict[str, Any] = {
    "n_candidates": 2000,
    "candidates": ("grid", "vertices", "random"),
    "starts": 8,
    "polish": True,
    "box_rounds": 6,
    "box_starts": 8,
    "tol": 1e-7,
    "max_iter": 2000,
    "max_swaps": 1000,
    "pool_size": 2000,
}


def default_poses(p: int, r: int) -> int:
    """Default number of poses: ``2 * ceil(p / r)``, twice the fewest that can identify p parameters.

    For the seed paper's 6-link planar chain (p = 12, r = 2) that is its 12 poses.
    """
    return 2 * -(-p // r)


def tighter_bounds(a: C.Bounds | None, b: C.Bounds) -> C.Bounds:
    """The tighter of two bounds for each criterion (lower ``log_det_max``, higher ``a_min``)."""
    if a is None:
        return b
    d_src = a.source if a.log_det_max <= b.log_det_max else b.source
    a_src = a.source if a.a_min >= b.a_min else b.source
    src = d_src if d_src == a_src else f"{d_src} (D), {a_src} (A)"
    return C.Bounds(min(a.log_det_max, b.log_det_max), max(a.a_min, b.a_min), src)


class CandidateMethod(Method):
    """Design over candidate poses in the joint box; subclasses set ``name`` and ``select_method``."""

    modules: tuple[str, ...] = ("scipy",)
    select_method: str = "auto"

    def solve(self, problem: Problem) -> Result:
        """Design ``problem.poses`` poses (default :func:`default_poses`).

        Options: ``n_candidates`` (2000), ``candidates`` (kinds: "grid", "vertices",
        "random"), ``starts`` (8), ``polish`` (True), ``box_rounds`` (6),
        ``box_starts`` (8), ``tol`` (1e-7, the KW gap of the relaxation), ``max_iter``, ``max_swaps``, ``pool_size``.
        """
        from ..candidates import make_candidates
        from ..evaluation import default_bounds, evaluate
        from ..select import continuous_design

        model = problem.model
        opt = problem.merged_options(OPTIONS, self.name)
        p, r = model.n_params, model.n_meas
        k = default_poses(p, r) if problem.poses is None else int(problem.poses)
        if k * r < p:
            raise NotIdentifiableError(
                f"Too few poses to identify the parameters: {k} poses give {k * r} measurements for "
                f"{p} parameters of {model.name!r}; at least {-(-p // r)} poses are needed.")
        rng = np.random.default_rng(problem.seed)
        cand = make_candidates(model, opt["n_candidates"], tuple(opt["candidates"]), rng)
        scales = np.asarray(model.param_scales, dtype=float)
        sel = continuous_design(
            model.weighted_jacobian, model.lower, model.upper, np.array(cand.q), np.array(cand.blocks),
            k, problem.criterion, scales, self.select_method, rng, box_rounds=opt["box_rounds"],
            box_starts=opt["box_starts"], polish=bool(opt["polish"]), starts=opt["starts"],
            tol=opt["tol"], max_iter=opt["max_iter"], max_swaps=opt["max_swaps"],
            pool_size=opt["pool_size"], where=f"method {self.name!r}")
        bounds = tighter_bounds(default_bounds(model, k), sel.bounds)
        plan = Plan(sel.poses, model.joint_names, model.name, source=f"optdesign method {self.name}")
        ev = evaluate(model, plan, bounds)
        eff = ev.d_efficiency if problem.criterion == "D" else ev.a_efficiency
        if eff is not None and eff >= 1 - 1e-9:
            status, msg = OPTIMAL, f"The plan reaches the {bounds.source} bound: it is optimal."
        elif sel.status == USER_LIMIT:
            status, msg = USER_LIMIT, sel.message
        else:
            status = CONVERGED
            msg = (f"Converged; {problem.criterion}-efficiency {eff:.9f} against the {bounds.source} "
                   f"bound.")
        info = dict(sel.info)
        info.update(n_poses=k, select_efficiency=sel.efficiency,
                    relaxation_bounds={"log_det_max": sel.bounds.log_det_max,
                                       "a_min": sel.bounds.a_min, "source": sel.bounds.source})
        return Result(plan=plan, status=status, message=msg, method=self.name,
                      criterion=problem.criterion, evaluation=ev, bounds=bounds,
                      solve_time_s=sel.time_s, info=info)
