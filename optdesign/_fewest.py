"""The facade ``fewest_poses(robot, target_std_m=..., ...)``: how many poses reach a precision.

A thin caller of :func:`optdesign.target.fewest_poses` (grow then bisect the count) whose
``design_at(m)`` is :func:`optdesign.design` warm-started from the last plan designed (the
``initial`` option of ``auto`` and ``nlp``), with the measured poses, prior tolerances and
task poses of the design.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ._augment import build_prior
from ._design import design
from ._validation import AnyOf, Instance, Int, NoneOr, Real, Str, StrPath, check_choice, check_int, validate_params
from .errors import InvalidInputError
from .limits import check_limit
from .io import as_model
from .models import KinematicModel
from .models.base import poses_needed
from .target import Target, TargetResult
from .target import fewest_poses as _search

__all__ = ["fewest_poses"]

#: Methods that take a plan to start from (option ``initial``).
_WARM = ("auto", "nlp")


def _target(target_std_m: Any, target_std_rad: Any, target_rms_m: Any) -> Target:
    def num(v: Any) -> Any:
        if v is None or isinstance(v, bool):
            return v
        try:
            return float(v)
        except (TypeError, ValueError):
            return v
    return Target(num(target_std_m), num(target_std_rad), num(target_rms_m))


_TARGET = NoneOr(Real(0, None, closed="neither"))


@validate_params({"robot": AnyOf(Instance(KinematicModel, what="a KinematicModel"), StrPath()),
                  "target_std_m": _TARGET, "target_std_rad": _TARGET, "target_rms_m": _TARGET,
                  "criterion": Str(), "method": Str(), "max_poses": Int(1, None),
                  "seed": NoneOr(Int(0, None))})
def fewest_poses(robot: KinematicModel | str | Path, target_std_m: float | None = None,
                 target_std_rad: float | None = None, target_rms_m: float | None = None, *,
                 criterion: str = "D", method: str = "auto", max_poses: int = 60,
                 seed: int | None = 0, measured: Any = None, prior_std: Any = None,
                 task: Any = None, **options: Any) -> TargetResult:
    """The fewest poses whose designed plan reaches a precision target.

    Parameters
    ----------
    robot : KinematicModel, path or str
    target_std_m : float, optional
        Every length parameter's predicted std at most this (m).
    target_std_rad : float, optional
        Every angle parameter's predicted std at most this (rad).
    target_rms_m : float, optional
        RMS position error after calibration over the task poses (default: a workspace
        sample) at most this (m).
    criterion, method, seed, measured, prior_std, task, **options
        As for :func:`optdesign.design`; the count is that of the new poses.
    max_poses : int
        No count above this is designed.

    Returns
    -------
    TargetResult
        ``poses`` (None when no count up to ``max_poses`` reaches the target), the design
        at that count, and the sweep of every count designed.

    Raises
    ------
    InvalidInputError
        No target, a non-positive or non-finite one, a bad ``max_poses``.
    """
    from . import criteria as C
    from .task import task_criterion

    target = _target(target_std_m, target_std_rad, target_rms_m)
    criterion = check_choice(criterion.upper() if isinstance(criterion, str) else criterion,
                             "criterion", "fewest_poses", ("D", "A", "I"))  # once, here
    max_poses = check_limit(check_int(max_poses, "max_poses", "fewest_poses", minimum=1), "MAX_POSES",
                            "the 'max_poses' parameter", "fewest_poses")
    model = as_model(robot, "fewest_poses")
    prior = build_prior(model, measured, prior_std, "fewest_poses")
    known = 0 if prior is None else prior.rank()
    start = poses_needed(model, known)
    rms_crit: C.LinearCriterion | None = None
    if target.rms_m is not None:
        task_q = None if task is None else _task_poses(model, task)
        rms_crit = task_criterion(model, task_q, where="fewest_poses")
    last: dict[str, Any] = {}

    def design_at(m: int) -> Any:
        opts = dict(options)
        if method in _WARM and "plan" in last and "initial" not in options:
            opts["initial"] = last["plan"]
        res = design(model, m, method=method, criterion=criterion, seed=seed, measured=measured,
                     prior_std=prior_std, task=task, **opts)
        if res.plan is not None:
            last["plan"] = res.plan
        return res

    def rms_of(res: Any) -> float | None:
        if rms_crit is None:       # not a target, but the sweep shows it: the plan's report has it
            return getattr(res.evaluation, "task_rms_m", None)
        M = C.information_matrix(model.weighted_jacobian(res.plan.q))
        if prior is not None:
            M = M + prior.information
        return float(np.sqrt(rms_crit.value(M, model.param_scales)))

    return _search(design_at, target, start=start, max_poses=max_poses, rms_of=rms_of)


def _task_poses(model: KinematicModel, task: Any) -> np.ndarray:
    from ._augment import read_poses

    q = read_poses(task, model, "task", "fewest_poses")
    if q.shape[0] == 0:
        raise InvalidInputError("The task poses given to fewest_poses hold no pose.")
    return q
