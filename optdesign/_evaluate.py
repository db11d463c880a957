"""The facade ``evaluate(robot, plan)``: reads robot and plan files, then evaluates.

The numbers come from :func:`optdesign.evaluation.evaluate` (the value layer, which the
solvers use too); this facade sits above the I/O layer so that a robot file, a shipped
example name, a plan file or a shipped plan name can be given directly.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ._validation import AnyOf, Bool, Instance, NoneOr, Options, StrPath, Str, validate_params
from .models import CheckedCell
from .models import KinematicModel as _KM
from . import criteria as C
from .evaluation import Evaluation
from .evaluation import evaluate as evaluate_model
from .errors import InvalidInputError
from .io import as_model, load_plan

__all__ = ["evaluate"]


@validate_params({"robot": AnyOf(Instance(_KM, what="a KinematicModel"), StrPath()),
                  "bounds": NoneOr(AnyOf(Instance(C.Bounds, what="a Bounds"), Options("auto"))),
                  "check_limits": Bool(), "where": Str()})
def evaluate(robot: Any, plan: Any, bounds: C.Bounds | str | None = "auto", check_limits: bool = True, *,
             prior: Any = None, task: Any = None, where: str = "evaluate") -> Evaluation:
    """Evaluate a plan on a robot: covariance, std of every parameter, criteria, efficiencies.

    Parameters
    ----------
    robot : KinematicModel, path or str
        A model, a robot file, or the name of a shipped example.
    plan : Plan, array (m, n), path or str
        Poses in radians (metres for prismatic joints), or a plan file / shipped plan name.
    bounds : Bounds, "auto" or None
        The bounds the efficiencies are measured against. ``"auto"`` (default): those of
        this problem (m poses, the prior, the task criterion, the measuring cell) as
        :func:`optdesign.design` reports them (:func:`optdesign._certified_bounds.report_bounds`,
        one function for both): the tightest proven bounds known for this problem (the
        model's closed-form bound for planar chains, with a prior its form that includes
        ``M0``; those the design of this problem last reported; the bound
        ``design(robot, m, method="relax", seed=0)`` certifies, computed once and cached,
        for any plan but that design's own, whose numbers stay the design's); in a cell, the estimate over its feasible poses
        (widened with the plan's poses when they beat it) and the proven box bound beside it.
        None: no computed bound, only the closed-form one (as
        :func:`optdesign.evaluation.evaluate`; spatial arms get n/a efficiencies).
    check_limits, prior, task, where
        As for :func:`optdesign.evaluation.evaluate`.

    Examples
    --------
    >>> import optdesign
    >>> ev = optdesign.evaluate("paper-6dof", "paper-6dof-eq10")
    >>> round(ev.d_efficiency, 9)
    1.0
    """
    model = as_model(robot, where=where)
    # The prior and task objects are read by attribute below: a wrong type is one line here.
    for name, value, attr in (("prior", prior, "information"), ("task", task, "value")):
        if value is not None and not hasattr(value, attr):
            raise InvalidInputError(f"The '{name}' parameter of {where} must be a "
                                    f"{'Prior (optdesign.prior)' if name == 'prior' else 'task criterion (optdesign.task)'}"
                                    f"; got {type(value).__name__}.")
    if isinstance(plan, (str, Path)):
        plan = load_plan(plan)
    return with_cell(model, _evaluate(model, plan, bounds, check_limits, prior, task, where))


def _evaluate(model: Any, plan: Any, bounds: Any, check_limits: bool, prior: Any, task: Any,
              where: str) -> Evaluation:
    from dataclasses import replace

    if isinstance(bounds, str):
        if bounds != "auto":
            raise InvalidInputError(f"The 'bounds' parameter of {where} must be a Bounds, \"auto\" or "
                                    f"None. Got {bounds!r} instead.")
        from ._certified_bounds import report_bounds

        ev = evaluate_model(model, plan, None, check_limits, prior=prior, task=task, where=where)
        M0 = None if prior is None else prior.information
        found, box = report_bounds(model, ev.q, M0, task, known=True)
        return replace(evaluate_model(model, plan, found, check_limits, prior=prior, task=task,
                                      where=where), box_bounds=box)
    if bounds is not None and not isinstance(bounds, C.Bounds):
        raise InvalidInputError(f"The 'bounds' parameter of {where} must be a Bounds, \"auto\" or "
                                f"None. Got {type(bounds).__name__} instead.")
    return evaluate_model(model, plan, bounds, check_limits, prior=prior, task=task, where=where)


def with_cell(model: Any, ev: Evaluation) -> Evaluation:
    """``ev`` with the exact cell check of its poses, when the robot has a measuring cell.

    A user's cell object that offers only ``feasible`` (no ``violations``) is not reported.
    With several tracker stations each pose is checked from its station (``ev.stations``),
    and the per-station report is added (:func:`optdesign._stations.station_report`).
    """
    from dataclasses import replace

    if getattr(model, "noise_model", None) is not None:
        from ._stations import station_report

        ev = replace(ev, station_report=station_report(model, ev.q, ev.stations))
    if not isinstance(model.cell, CheckedCell):
        return ev
    from .cell import cell_report
    from .cell.report import CellReport

    if ev.stations is not None:
        from ._station_choice import violations_at

        return replace(ev, cell=CellReport(violations_at(model, ev.q, ev.stations)))
    return replace(ev, cell=cell_report(model, ev.q))
