"""The facade: ``design(robot, poses, method, criterion)`` -> :class:`~optdesign.result.Result`."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Any

from ._validation import AnyOf, Instance, Int, NoneOr, Str, StrPath, validate_params
from ._interrupt import stop_on_ctrl_c
from ._threads import single_blas_thread
from . import criteria as C
from .models import KinematicModel
from .result import CONVERGED, INFEASIBLE, OPTIMAL, USER_LIMIT, Result, status_for
from ._augment import build_problem, check_count, with_task_rms
from .solvers import Problem
from .solvers.feasibility import enforce_cell, is_user_poses

__all__ = ["design", "check_pose_count", "finish"]


def check_pose_count(model: KinematicModel, poses: Any) -> int:
    """``poses`` as an int, or raise when it cannot identify the parameters of ``model``
    (the one pose-count rule, :func:`optdesign._augment.check_count`, without a prior).

    Raises
    ------
    InvalidInputError
        ``poses`` is not an integer.
    NotIdentifiableError
        Fewer measurements than parameters (or no poses): no plan of that size identifies them.
    """
    return check_count(model, poses)



@stop_on_ctrl_c()   # Ctrl-C anywhere in the call is never lost (see optdesign._interrupt)
@validate_params({"robot": AnyOf(Instance(KinematicModel, what="a KinematicModel"), StrPath()),
                  "poses": NoneOr(Int()), "criterion": Str(),
                  "seed": NoneOr(Int(0, None))})
def design(robot: KinematicModel | str | Path, poses: int | None = None, method: str = "auto",
           criterion: str = "D", seed: int | None = None, *, measured: Any = None,
           prior_std: Any = None, task: Any = None, **options: Any) -> Result:
    """Design the measurement poses for calibrating ``robot``.

    Parameters
    ----------
    robot : KinematicModel, path or str
        The robot: a model, a TOML robot file, or a shipped example name.
    poses : int, optional
        Number of poses m. ``None`` lets the method choose (the pattern's natural count).
    method : str
        One of :func:`optdesign.available_methods` (``"auto"`` by default).
    criterion : {"D", "A", "I"}
        D: maximise log det of the information matrix. A: minimise the trace of
        the covariance of the scaled parameters (angles times their lever arm). I: minimise
        the mean squared position error after calibration over the task poses.
    seed : int, optional
        Seed for every random choice; the same seed gives the same plan.
    measured : Plan, array (m0, n) or path, optional
        Poses already measured: the design chooses ``poses`` new ones that complement them
        (every method optimises the information of the measured and the new poses together).
    prior_std : mapping or array, optional
        Prior tolerances (SI; ``{"length": 5e-4, "angle": 1.7e-3}`` or per parameter name),
        see :func:`optdesign.prior.prior_from_std`; default: the robot file's ``[prior]``.
    task : Plan, array (T, n) or path, optional
        The poses the robot will work in (default: a workspace sample of 500 random poses):
        criterion ``"I"`` optimises the RMS position error over them; every plan's
        evaluation reports that error (``task_rms_m``), so that D, A and I plans compare.
    **options
        Method-specific options.

    Returns
    -------
    Result
        The plan, its status, evaluation, certified bounds and timing.

    Examples
    --------
    >>> import optdesign
    >>> res = optdesign.design("paper-6dof", method="pattern")   # doctest: +SKIP
    >>> res.status, res.plan.n_poses, round(res.evaluation.d_efficiency, 6)   # doctest: +SKIP
    ('optimal', 12, 1.0)
    """
    problem, backend = build_problem(robot, poses, method, criterion, seed, measured=measured,
                                     prior_std=prior_std, task=task, options=options)
    t0 = time.perf_counter()
    with single_blas_thread():
        box_job = _box_bound_alongside(problem)
        try:
            res = backend.solve(problem)
        except BaseException:
            if box_job is not None:
                box_job.cancel()
            raise
        if res.solve_time_s == 0.0:
            res = replace(res, solve_time_s=time.perf_counter() - t0)
        return finish(problem, res, box_job)


def _box_bound_alongside(problem: Problem) -> Any:
    """In a cell, the proven box bound :func:`finish` reports, started beside the method
    (:class:`optdesign._certified_bounds.PendingBoxBound`); None when there is no cell, no
    spare core, the bound is known already, or its pose count is not known yet (a prior and
    no ``poses``: the method chooses them)."""
    from ._certified_bounds import PendingBoxBound

    if problem.cell is None:
        return None
    m = problem.poses
    if m is None and problem.prior is None:     # kept for one pose: any count that identifies
        m = max(int(problem.model.default_poses),
                -(-problem.model.n_params // max(1, problem.model.n_meas)))
    if m is None:
        return None
    job = PendingBoxBound(problem.model, int(m), problem.prior, problem.criterion)
    return job if job.alongside else None


def finish(problem: Problem, res: Result, box_job: Any = None) -> Result:
    """The one post-processing of every method's result (scipy's post-process, cvxpy's invert).

    1. The measuring cell: a violating plan is repaired or dropped (:func:`enforce_cell`);
       a result without a usable plan (``infeasible``) carries none. With several tracker
       stations, each pose then takes the station that serves the criterion best among
       those that see it (:func:`with_stations`).
    2. The bounds of this problem (:func:`optdesign._certified_bounds.report_bounds`, the
       same function :func:`optdesign.evaluate` uses): proven, and in a cell the estimate
       over the feasible poses beside the proven box bound.
    3. ONE evaluation with the prior, the task and the cell report.
    4. The status through :func:`optdesign.result.status_for`: ``optimal`` only against a
       proven bound reached to tolerance.

    ``box_job``: the proven box bound computed beside the method (:func:`_box_bound_alongside`),
    waited for here up to :data:`optdesign._certified_bounds.BOX_WAIT_S`; past it the result
    reports the estimate alone, and its message and ``info["box_bound"]`` say so.
    """
    from ._certified_bounds import BOX_WAIT_S, keep_relax_certificate, report_bounds
    from ._evaluate import with_cell
    from .evaluation import evaluate

    # The criterion's name, whatever a method (a user's plugin too) put there.
    try:
        res = enforce_cell(problem, replace(res, criterion=problem.criterion.name))
    except BaseException:
        if box_job is not None:
            box_job.cancel()
        raise
    if res.status == INFEASIBLE and res.plan is not None:
        res = replace(res, plan=None, evaluation=None)   # infeasible: no plan, by one rule
    if res.plan is None:
        if box_job is not None:
            box_job.cancel()
        return res
    res = with_stations(problem, res)
    box_late = box_job is not None and not box_job.wait()
    model, crit = problem.model, problem.criterion
    q = res.plan.q
    # A bound over the user's candidate poses is this problem's only: not remembered for
    # evaluate, whose problem is the joint box.
    user_poses = is_user_poses(problem.options.get("candidates"))
    if problem.method == res.method == "relax":
        keep_relax_certificate(model, q.shape[0], problem.prior, crit, problem.seed,
                               problem.options, res.bounds)
    # Without a cell no relaxation is added to a method's run (its time stays its own): a
    # result without a proven bound says so, unless one is already known for this problem.
    bounds, box = report_bounds(model, q, problem.prior, crit, res.bounds, remember=not user_poses,
                                compute=problem.cell is not None and not box_late)
    task = crit if getattr(crit, "W", None) is not None else None
    ev = evaluate(model, res.plan, bounds, prior=problem.prior_info, task=task, where="design")
    ev = with_task_rms(with_cell(model, replace(ev, box_bounds=box)), problem.task_w)
    info = dict(res.info)
    if problem.prior_info is not None:
        info["prior"] = {"source": problem.prior_info.source,
                         "n_measured": problem.prior_info.n_measured,
                         "rank": problem.prior_info.rank()}
    status, message = _status(problem, res, ev, bounds, box)
    if box_late and box is None:
        info["box_bound"] = f"not ready within {BOX_WAIT_S:g} s: not reported"
        message = (f"{message} The proven bound over the joint box was not ready within "
                   f"{BOX_WAIT_S:g} s: only the estimate over the cell's feasible poses is reported.")
    method = res.method
    if problem.method == "auto" and res.method != "auto":   # auto handed the problem on
        info["sub_method"] = res.method
        method, message = "auto", f"{message} (auto ran {res.method}: the plan is chosen among the given poses)"
    return replace(res, evaluation=ev, bounds=bounds, info=info, status=status, message=message,
                   method=method)


def with_stations(problem: Problem, res: Result) -> Result:
    """``res`` with its plan's tracker stations chosen, for a model with several stations.

    The discrete part of the design: given the poses, each pose's station by coordinate
    ascent on the criterion (:func:`optdesign._station_choice.choose_stations`, started from
    the plan's own stations when a method chose them, e.g. the candidate methods'
    (pose, station) pairs), among the stations the cell lets see it.
    """
    from ._station_choice import choose_stations, station_count

    model = problem.model
    if station_count(model) < 2 or res.plan is None:
        return res
    s = choose_stations(model, res.plan.q, problem.criterion, problem.prior, start=res.plan.stations)
    info = dict(res.info, stations_chosen=True)
    return replace(res, plan=res.plan.replace(stations=s), info=info)


def _status(problem: Problem, res: Result, ev: Any, bounds: Any, box: Any) -> tuple[str, str]:
    """The status and message of the evaluated result (:func:`finish`, step 4)."""
    crit, p = problem.criterion, problem.model.n_params
    proven = box if problem.cell is not None else bounds
    M = C.information_matrix(problem.model.weighted_jacobian(ev.q))
    if problem.prior is not None:
        M = M + problem.prior
    value = crit.value(M, problem.model.param_scales)
    eff = crit.efficiency(value, proven, p)
    status = res.status
    if status in (OPTIMAL, CONVERGED, USER_LIMIT):
        status = status_for(eff, kind=None if proven is None else proven.kind_of(crit.name),
                            hit_limit=status == USER_LIMIT)
    same = (status == res.status and problem.cell is None
            and crit.bound_of(res.bounds) == crit.bound_of(bounds))
    if same or status not in (OPTIMAL, CONVERGED, USER_LIMIT):
        return status, res.message
    said = _certificate(crit, value, bounds, box, p, status)
    if status == USER_LIMIT or res.info.get("cell", {}).get("repaired_poses"):
        return status, f"{res.message} {said}"
    i = res.message.find(" Best plan:")
    return status, f"{said}{'' if i < 0 else res.message[i:]}"


def _certificate(crit: C.Criterion, value: float, bounds: Any, box: Any, p: int, status: str) -> str:
    """One sentence: the efficiency against each bound of the result, each named by its kind."""
    def named(b: Any) -> str:
        return b.sources.get(crit.name, b.source)

    eff = crit.efficiency(value, bounds, p)
    if status == OPTIMAL and box is None:
        return f"Reaches the proven {named(bounds)} bound: provably {crit.name}-optimal."
    if status == OPTIMAL:
        return (f"Reaches the proven {named(box)} bound over the joint box, the cell ignored: "
                f"provably {crit.name}-optimal.")
    lead = "Converged" if status == CONVERGED else "Best plan so far"
    if eff is None:
        said = f"{lead}; no bound known"
    elif bounds.kind_of(crit.name) == C.PROVEN:
        said = f"{lead}; {crit.name}-efficiency {eff:.6f} against the proven {named(bounds)} bound"
    else:
        said = (f"{lead}; {crit.name}-efficiency {eff:.6f} against the {named(bounds)} bound "
                f"(an estimate of the optimum over the cell's feasible poses, not a proof)")
    e_box = crit.efficiency(value, box, p)
    if e_box is not None:
        said += (f"; {e_box:.6f} against the proven {named(box)} bound over the joint box (the "
                 f"cell ignored), a true lower estimate of the plan's quality")
    return said + "."
