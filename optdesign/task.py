"""The task-pose criterion I: the accuracy after calibration where the robot will work.

After calibration the parameter error has covariance ``C = M^-1``; at a pose q the measured
point's position error has mean square ``trace(J_p(q) C J_p(q)^T) / n_markers`` (J_p the
position rows of the measurement Jacobian, unweighted: metres per parameter unit), the
square of the seed paper's rho. Its mean over the task poses q_1..q_T is

    I = trace(W M^-1),    W = (1 / (T n_markers)) sum_t J_p(q_t)^T J_p(q_t),

linear in ``M^-1`` like the A-criterion, so every method, bound and certificate that
handles A handles I (:class:`~optdesign.criteria.LinearCriterion`). Units: m^2; ``sqrt(I)``
is the RMS position error over the task poses.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import criteria as C
from .errors import InvalidInputError
from .evaluation import position_rows
from .models import KinematicModel

__all__ = ["task_weight", "task_criterion", "DEFAULT_TASK_POSES"]

#: Workspace sample used when no task poses are given (random poses inside the limits).
DEFAULT_TASK_POSES = 500


def task_weight(model: KinematicModel, task_q: Any = None, *, seed: int = 0,
                where: str = "design") -> NDArray[np.float64]:
    """``W`` of the I-criterion for task poses (default: a workspace sample), SI units.

    Parameters
    ----------
    model : KinematicModel
    task_q : Plan or array (T, n), optional
        The poses the robot will work in, radians; checked against the joint limits. None:
        ``DEFAULT_TASK_POSES`` random poses inside the limits (seeded by ``seed``).
    """
    if task_q is None:
        q = model.random_poses(DEFAULT_TASK_POSES, np.random.default_rng(seed))
    else:
        q = task_q.check_for(model, where) if hasattr(task_q, "check_for") else \
            model.check_plan(task_q, where)
        if q.shape[0] == 0:
            raise InvalidInputError(f"The task poses given to {where} hold no pose.")
    rows, markers = position_rows(model)
    if rows.size == 0:
        raise InvalidInputError(f"Robot {model.name!r} measures no position, so the task-pose "
                                f"criterion I (a position error) is not defined for it.")
    J = model.jacobian(q)[:, rows, :]
    J[:, :, model.nuisance_mask] = 0.0  # the robot's error, not the tracker station's frame
    flat = J.reshape(-1, J.shape[2])
    return flat.T @ flat / (q.shape[0] * markers)


def task_criterion(model: KinematicModel, task_q: Any = None, *, seed: int = 0,
                   where: str = "design") -> C.LinearCriterion:
    """The I-criterion of ``model`` for the task poses (see :func:`task_weight`)."""
    return C.task_criterion(task_weight(model, task_q, seed=seed, where=where), "I")
