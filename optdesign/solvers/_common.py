"""Helpers shared by the NLP backend and the ``auto`` strategy.

Nothing here imports casadi or cvxpy; sibling methods (pattern, exchange,
relax) are reached only through the registry, so this module works whether
or not they are present in this build.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..criteria import Bounds
from ..errors import OptdesignError
from ..evaluation import default_bounds
from ..models import KinematicModel
from ..result import Result

__all__ = ["tightest_bounds", "model_bounds", "call_method", "criterion_value", "is_better",
           "reaches_bound", "as_start", "default_pose_count", "OPTIMAL_TOL"]

#: A plan whose efficiency against a certified bound is at least ``1 - OPTIMAL_TOL`` is
#: reported ``optimal``: the bound proves no plan is better by more than this.
OPTIMAL_TOL = 1e-8


def tightest_bounds(*bounds: Bounds | None) -> Bounds | None:
    """The tightest certified bounds among several: least ``log_det_max``, greatest ``a_min``.

    Each bound is valid on its own, so the componentwise best is valid too. The
    ``source`` names where each component came from (``"hadamard"``,
    ``"relaxation"``, ``"D: relaxation; A: hadamard"``).
    """
    valid = [b for b in bounds if b is not None]
    if not valid:
        return None
    d = min(valid, key=lambda b: b.log_det_max)
    a = max(valid, key=lambda b: b.a_min)
    source = d.source if d.source == a.source else f"D: {d.source}; A: {a.source}"
    return Bounds(float(d.log_det_max), float(a.a_min), source)


def model_bounds(model: KinematicModel, m: int) -> Bounds | None:
    """The model's closed-form bounds (Hadamard for planar chains), or None."""
    try:
        return default_bounds(model, m)
    except OptdesignError:
        return None


def call_method(name: str, model: KinematicModel, poses: int | None, criterion: str,
                seed: int | None, options: dict[str, Any] | None = None
                ) -> tuple[Result | None, float, str | None]:
    """Run registry method ``name`` if it is available here; never raise for its failures.

    Returns
    -------
    result : Result or None
        None when the method is not in this build, does not support the
        criterion, or raised.
    seconds : float
        Wall-clock time spent.
    error : str or None
        Why there is no result (``"not available"`` or the error message).
    """
    from . import Problem, available_methods, get_method

    if name not in available_methods():
        return None, 0.0, "not available"
    t0 = time.perf_counter()
    try:
        method = get_method(name)
        if criterion not in method.criteria:
            return None, 0.0, f"does not support criterion {criterion}"
        res = method.solve(Problem(model=model, poses=poses, criterion=criterion, seed=seed,
                                   options=dict(options or {})))
    except (OptdesignError, ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
        return None, time.perf_counter() - t0, f"{type(e).__name__}: {e}"
    return res, time.perf_counter() - t0, None


def criterion_value(log_det: float, a_value: float, criterion: str) -> float:
    """A number to maximise: ``log det M`` for D, ``-A`` for A (``-inf`` when singular)."""
    v = log_det if criterion == "D" else -a_value
    return float(v) if np.isfinite(v) else -math.inf


def is_better(a: float, b: float, rel: float = 1e-12) -> bool:
    """``a`` beats ``b`` by more than rounding (both to maximise).

    Relative, not absolute: A-values are ~1e-8 m^2, log-determinants ~1e2.
    """
    if not np.isfinite(b):
        return bool(np.isfinite(a) or a > b)
    return a > b + rel * abs(b)


def reaches_bound(log_det: float, a_value: float, bounds: Bounds | None, criterion: str,
                  p: int, tol: float = OPTIMAL_TOL) -> bool:
    """True when the plan's efficiency against ``bounds`` is at least ``1 - tol``."""
    if bounds is None:
        return False
    if criterion == "D":
        return bool(np.isfinite(log_det) and (log_det - bounds.log_det_max) / p >= math.log1p(-tol))
    return bool(np.isfinite(a_value) and a_value > 0 and bounds.a_min / a_value >= 1.0 - tol)


def default_pose_count(model: KinematicModel) -> int:
    """Poses when neither the user nor a pattern fixes the count: ``2 ceil(p / r)``.

    Twice the fewest that can identify the p parameters from r measured
    coordinates per pose (the candidate methods use the same default).
    """
    return 2 * (-(-model.n_params // model.n_meas))


def as_start(q: Any, model: KinematicModel, m: int) -> NDArray[np.float64] | None:
    """A start of exactly m poses inside the limits from a plan of any count (None if unusable).

    A plan with more poses is cut to its first m; one with fewer is repeated
    (the seed paper's superposition property keeps a pattern's structure).
    """
    try:
        arr = np.array(getattr(q, "q", q), dtype=float)
    except (TypeError, ValueError):
        return None
    if arr.ndim != 2 or arr.shape[1] != model.n_joints or arr.shape[0] == 0 or \
            not np.all(np.isfinite(arr)):
        return None
    arr = arr[np.arange(m) % arr.shape[0]]
    return np.clip(arr, model.lower, model.upper)
