"""The one :class:`~optdesign.solvers.Problem` of a design, built before any method runs.

:func:`build_problem` converts and checks every input once (robot, pose count, criterion,
seed, method and its options, sub-method options included), resolves the prior information
``M0`` (SI units: measured poses, prior tolerances, the robot file's ``[prior]``) every
method adds to the information of its new poses, and builds the criterion object (the task
criterion I carries its W). Kept apart from :mod:`optdesign._design` so that the facade
stays a thin caller: build, dispatch, finish.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from . import criteria as C
from .errors import InvalidInputError, NotIdentifiableError
from .models import KinematicModel
from .models.base import seen_blocks
from .plan import Plan
from .prior import Prior, combine, prior_from_measured, prior_from_std

__all__ = ["build_problem", "build_prior", "build_criterion", "check_count", "display_prior",
           "read_poses", "report_task", "with_task_rms"]


def read_poses(value: Any, model: KinematicModel, what: str, where: str) -> np.ndarray:
    """Poses given as a Plan, an (m, n) array or a plan file path, checked against ``model``.

    The joint names (of a Plan or file), the joint count and the limits are checked, and the
    model's measuring cell when it has one: poses that could not have been measured are an
    error, not information.
    """
    from .io import load_plan

    if isinstance(value, (str, Path)):
        value = load_plan(value)
    label = f"the '{what}' parameter of {where}"
    if isinstance(value, Plan):
        q = value.check_for(model, label)
    else:
        q = model.check_plan(value, label)
    cell = model.cell
    if cell is not None and q.shape[0]:
        check = getattr(cell, "require_feasible", None)
        if check is not None:
            check(model, q, what=f"the {what} poses")
        elif not np.all(cell.feasible(model, q)):
            bad = np.flatnonzero(~np.asarray(cell.feasible(model, q)))
            raise InvalidInputError(f"The {what} poses {', '.join(map(str, bad[:5] + 1))} violate "
                                    f"the measuring cell of {model.name!r}.")
    return q


def build_prior(model: KinematicModel, measured: Any, prior_std: Any,
                where: str = "design") -> Prior | None:
    """The prior information of a design: measured poses plus tolerances (None: neither).

    ``prior_std`` (mapping or array, SI, see :func:`optdesign.prior.prior_from_std`) wins
    over the robot file's ``[prior]`` table (``model.prior``).
    """
    parts: list[Prior | None] = []
    if measured is not None:
        q = read_poses(measured, model, "measured", where)
        if q.shape[0] == 0:
            raise InvalidInputError(f"The 'measured' parameter of {where} holds no pose.")
        parts.append(prior_from_measured(model, q, where))
    if prior_std is not None:
        parts.append(prior_from_std(model, prior_std, where))
    elif getattr(model, "prior", None) is not None:
        parts.append(model.prior)
    return combine(*parts)


def build_criterion(model: KinematicModel, criterion: str, task: Any, seed: int | None,
                    where: str = "design") -> C.Criterion:
    """The criterion object a method optimises (the task criterion I carries its W)."""
    from .task import task_criterion

    if criterion != "I":
        return C.get(criterion, where)   # a task given with D or A is only reported (report_task)
    task_q = None if task is None else _task_poses(task, model, where)
    return task_criterion(model, task_q, seed=0 if seed is None else seed, where=where)


def _task_poses(task: Any, model: KinematicModel, where: str) -> np.ndarray:
    """The task poses given to ``where``, at least one."""
    task_q = read_poses(task, model, "task", where)
    if task_q.shape[0] == 0:
        raise InvalidInputError(f"The task poses given to {where} hold no pose.")
    return task_q


def report_task(model: KinematicModel, criterion: str, task: Any,
                where: str = "design") -> np.ndarray | None:
    """``W`` of the task poses a D or A plan's report states its RMS task error over.

    The given task poses, else the workspace sample of criterion I (seed 0, the same for
    every plan, so that plans compare). None for criterion I (its own criterion reports the
    figure) and for a robot that measures no position, unless task poses were given.
    """
    from .evaluation import position_rows
    from .task import task_weight

    if criterion == "I":
        return None
    if task is None:
        if position_rows(model)[0].size == 0:
            return None
        return task_weight(model, where=where)
    return task_weight(model, _task_poses(task, model, where), where=where)


def with_task_rms(ev: Any, W: np.ndarray | None) -> Any:
    """``ev`` with its RMS task error ``sqrt(trace(W C))`` (C its covariance), when W is given."""
    if W is None or ev is None or ev.task_rms_m is not None:
        return ev
    from dataclasses import replace

    return replace(ev, task_rms_m=float(np.sqrt(max(0.0, float(np.sum(W * ev.covariance))))))


def check_count(model: KinematicModel, poses: Any, prior: Prior | None = None,
                where: str = "design") -> int:
    """``poses`` as an int, or raise when it cannot identify the parameters of ``model``.

    The one pose-count rule (:func:`optdesign.models.base.poses_needed`): with a prior its
    rank counts (10 measured poses of an IRB 120 already see most directions, so 1 new pose
    may complete them).

    Raises
    ------
    InvalidInputError
        ``poses`` is not an integer, or above the limit.
    NotIdentifiableError
        Too few poses: no plan of that size identifies the parameters.
    """
    from ._validation import check_int
    from .limits import check_limit
    from .models.base import poses_needed

    poses = check_limit(check_int(poses, "poses", where), "MAX_POSES", "the 'poses' parameter", where)
    rank = 0 if prior is None else prior.rank()
    need = poses_needed(model, rank)
    if poses >= need:
        return poses
    if prior is None:
        raise NotIdentifiableError(
            f"Too few poses to identify the parameters of {model.name!r}: the 'poses' parameter "
            f"of {where} must be an int >= {need} ({model.n_params} parameters, {model.n_meas} "
            f"measured coordinates per pose). Got {poses} instead.")
    raise NotIdentifiableError(
        f"Too few poses to identify the parameters of {model.name!r} with the prior "
        f"({prior.source}, rank {rank} of {model.n_params}): the 'poses' parameter "
        f"of {where} must be an int >= {need}. Got {poses} instead.")


#: Random poses drawn to check that some plan inside the joint limits identifies every parameter.
_PROBE_POSES = 64


def check_identifiable(model: KinematicModel) -> None:
    """Raise when no plan inside the joint limits can identify every parameter.

    Checked once here, for every method: random poses span what any plan can see, so a
    singular information matrix for them (a joint with no range, a parameter the
    measurement does not see) means no method can succeed. Without it the candidate methods
    stopped with their own message and the NLP with a solver error.
    """
    rng = np.random.default_rng(0)
    k = max(_PROBE_POSES, 4 * model.min_poses)
    # Uniform poses and random limit vertices: the vertices spread narrow joints the most.
    lo, hi = np.asarray(model.lower, dtype=float), np.asarray(model.upper, dtype=float)
    vertices = np.where(rng.random((k, lo.size)) < 0.5, lo, hi)
    q = np.vstack([model.random_poses(k, rng), vertices])
    M = C.information_matrix(seen_blocks(model, q))   # each pose from any tracker station
    if not np.isfinite(C.log_det(M)):
        raise NotIdentifiableError(
            f"No plan inside the joint limits of {model.name!r} can identify all its parameters: "
            f"the information of {q.shape[0]} random poses is singular "
            f"({C.singular_detail(M, model.param_names)}). Check for joints with no range.")


def build_problem(robot: Any, poses: Any, method: str, criterion: Any, seed: Any, *,
                  measured: Any = None, prior_std: Any = None, task: Any = None,
                  options: dict[str, Any] | None = None, where: str = "design") -> Any:
    """The :class:`~optdesign.solvers.Problem` of a design, every input checked once.

    Returns the problem and the method that solves it. Cheap checks first (count,
    criterion, seed, method, options), then the identifiability probe (a Jacobian).

    Raises
    ------
    InvalidInputError
        A bad input, named in one line (an unknown option of a sub-method included).
    NotIdentifiableError
        Too few poses, or no plan inside the limits identifies every parameter.
    """
    from ._validation import check_choice, check_int
    from .io import as_model
    from .solvers import CRITERIA, Problem, get_method
    from .solvers.feasibility import is_user_poses

    options = dict(options or {})
    model = as_model(robot)
    prior = build_prior(model, measured, prior_std, where)
    if poses is not None:
        poses = check_count(model, poses, prior, where)
    name = check_choice(criterion.upper() if isinstance(criterion, str) else criterion,
                        "criterion", where, CRITERIA)
    if seed is not None:
        seed = check_int(seed, "seed", where, minimum=0)
    asked = method
    if method == "auto" and is_user_poses(options.get("candidates")):
        method = "relax"    # the user's poses only: the plan is chosen among them
    backend = get_method(method)
    if name not in backend.criteria:
        raise InvalidInputError(f"Method {method!r} does not optimise criterion {name!r}; "
                                f"it supports {', '.join(backend.criteria)}.")
    if prior is not None and not backend.supports_prior:
        raise InvalidInputError(f"Method {method!r} cannot build on measured poses or a prior "
                                f"({prior.source}); use 'auto', 'nlp', 'exchange' or 'relax'.")
    backend.check_options(options)
    check_identifiable(model)  # after the cheap checks: it computes a Jacobian
    problem = Problem(model=model, poses=poses, criterion=build_criterion(model, name, task, seed, where),
                      seed=seed, options=options,
                      prior=None if prior is None else np.array(prior.information, dtype=float),
                      prior_info=None if prior is None else display_prior(prior),
                      task_w=report_task(model, name, task, where), method=asked)
    return problem, backend


def display_prior(prior: Prior) -> Prior:
    """The prior with a std per parameter for the report (inf where it alone does not identify)."""
    if prior.std is not None:
        return prior
    L = C.cholesky_or_none(prior.information)
    if L is None:
        std = np.full(prior.n_params, np.inf)
    else:
        std = np.sqrt(np.diag(np.linalg.inv(prior.information)))
    return Prior(prior.information, std, prior.source, prior.n_measured)
