"""Where NLP starts come from: user plans, the patterns, other methods, and variants of them.

Also the joint facts the multistart strategy rests on: which joints are narrower than pi (the
combinatorial part of Rule 2), which span a full turn (periodic, left unbounded in the NLP).
Nothing here imports casadi; sibling methods are reached through the registry only.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from typing import TYPE_CHECKING

from ..errors import InvalidInputError, NotIdentifiableError, OptdesignError
from ..models import KinematicModel
from ..plan import Plan
from ..result import Result

__all__ = ["as_start", "initial_seeds", "pattern_seeds", "method_seeds", "call_method",
           "wide_joint_variants", "narrow_joints", "periodic_joints"]

if TYPE_CHECKING:
    from .base import Problem

Array = NDArray[np.float64]
Seed = tuple[str, Array]


def as_start(q: Any, model: KinematicModel, m: int) -> Array | None:
    """A start of exactly m poses inside the limits from a plan of any count (None if unusable).

    A plan with more poses is cut to its first m; one with fewer is repeated (the seed paper's
    superposition property keeps a pattern's structure).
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


def initial_seeds(value: Any, model: KinematicModel, m: int, where: str) -> list[Seed]:
    """User seeds: a plan/array, a list of them, or a dict label -> plan/array."""
    if value is None:
        return []
    items: list[tuple[str, Any]]
    if isinstance(value, dict):
        items = [(str(k), v) for k, v in value.items()]
    elif isinstance(value, Plan) or (isinstance(value, np.ndarray) and value.ndim == 2):
        items = [("initial", value)]
    elif isinstance(value, (list, tuple)) and value and (
            isinstance(value[0], Plan) or np.ndim(getattr(value[0], "q", value[0])) == 2):
        items = [(f"initial[{i}]", v) for i, v in enumerate(value)]
    else:
        items = [("initial", value)]
    out = []
    for label, v in items:
        q = model.check_plan(getattr(v, "q", v), f"{where}'s 'initial' option", tol=np.inf)
        start = as_start(q, model, m)
        if start is not None:
            out.append((label, start))
    return out


def pattern_seeds(model: KinematicModel, m: int | None) -> tuple[list[Seed], Any, float, int | None]:
    """Seeds from the geometric patterns: the pattern plan and the Rule-2 plan.

    Returns ``(seeds, pattern_result, seconds, natural_count)``; ``pattern_result`` (None when
    the model has no pattern, e.g. a spatial arm) has ``.status``, ``.plan``, ``.rule2_plan``.
    """
    from ..patterns import pattern_plan

    t0 = time.perf_counter()
    try:
        res = pattern_plan(model, poses=m)
    except (OptdesignError, ValueError, NotImplementedError):
        res = None     # e.g. not a planar chain: no pattern, and no seed from it
    seeds: list[Seed] = []
    count = None
    if res is not None:
        for label, plan in (("pattern", res.plan), ("rule2", res.rule2_plan)):
            if plan is None:
                continue
            count = count or int(plan.q.shape[0])
            if m is None:
                continue
            s = as_start(plan.q, model, m)
            if s is not None and not any(np.array_equal(s, t) for _, t in seeds):
                seeds.append((label, s))
    return seeds, res, time.perf_counter() - t0, count


def call_method(name: str, problem: "Problem", options: dict[str, Any] | None = None
                ) -> tuple[Result | None, float, str | None]:
    """Run registry method ``name`` on ``problem`` (its count, criterion and prior) with
    ``options``; a failure of the method is reported, never raised, but bad input is.

    Returns
    -------
    result : Result or None
        None when the method does not support the criterion, or failed.
    seconds : float
        Wall-clock time spent.
    error : str or None
        Why there is no result (the error message).

    Raises
    ------
    InvalidInputError
        The options are not the method's: a user's typo is never a sub-method "error".
    """
    from .leaves import leaf_method

    t0 = time.perf_counter()
    method = leaf_method(name)
    if problem.criterion.name not in method.criteria:
        return None, 0.0, f"does not support criterion {problem.criterion.name}"
    try:
        res = method.solve(problem.derived(options=dict(options or {}), method=name))
    except NotIdentifiableError as e:   # e.g. too few feasible candidates: the method's failure
        return None, time.perf_counter() - t0, f"{type(e).__name__}: {e}"
    except InvalidInputError:
        raise
    except (OptdesignError, ValueError, ArithmeticError, np.linalg.LinAlgError) as e:
        return None, time.perf_counter() - t0, f"{type(e).__name__}: {e}"
    return res, time.perf_counter() - t0, None


def method_seeds(name: str, res: Result, model: KinematicModel, m: int) -> list[Seed]:
    """Starts from another method's result: its plan, and support points it lists in ``info``."""
    out: list[Seed] = []
    if res.plan is not None:
        s = as_start(res.plan.q, model, m)
        if s is not None:
            out.append((name, s))
    # A relaxation may report its support points; with at least m of them, the m heaviest
    # are a start of their own (distinct from the rounded plan, which may repeat points).
    for key in ("support_q", "support"):
        sup = res.info.get(key) if isinstance(res.info, dict) else None
        if sup is None:
            continue
        try:
            arr = np.asarray(getattr(sup, "q", sup), dtype=float)
        except (TypeError, ValueError):
            break
        if arr.ndim == 2 and arr.shape[0] >= m:
            s = as_start(arr[:m], model, m)
            if s is not None and not any(np.array_equal(s, t) for _, t in out):
                out.append((f"{name}:support", s))
        break
    return out


def narrow_joints(model: KinematicModel, free: NDArray[np.bool_] | None = None) -> NDArray[np.bool_]:
    """Joints with a range narrower than pi that move M (``free`` marks those that do not)."""
    narrow = np.asarray(model.upper, dtype=float) - np.asarray(model.lower, dtype=float) < np.pi
    if free is not None:
        narrow &= ~np.asarray(free, dtype=bool)
    return narrow


def periodic_joints(model: KinematicModel) -> NDArray[np.bool_]:
    """Revolute joints whose limits span a full turn: M is 2 pi-periodic in them.

    Their limits are no constraint on what the plan can reach, but as IPOPT bounds they are
    walls: a run that drifts to -180 deg cannot continue to +179 deg, and it stops at a worse
    local optimum (plans of the candidate methods often sit exactly there). So the NLP leaves
    these joints unbounded and wraps the result back into the limits.
    """
    lo, hi = np.asarray(model.lower, dtype=float), np.asarray(model.upper, dtype=float)
    rev = np.array([t == "revolute" for t in model.joint_types])
    return rev & (hi - lo >= 2 * np.pi * (1 - 1e-12))


def wide_joint_variants(model: KinematicModel, seeds: list[Seed], per_seed: int,
                        rng: np.random.Generator, free: NDArray[np.bool_] | None = None
                        ) -> list[Seed]:
    """Seeds that keep each seed's narrow joints and redraw its wide joints uniformly.

    Under Rule 2 the hard, combinatorial part of the problem is which limit each narrow joint
    (range < pi) sits at in each pose; a candidate method usually gets that right. The wide
    joints then take continuous values that a finite candidate set only approximates, and
    polishing from the candidate values can stay in the basin those values fall in. Redrawing
    the wide joints (the joints that do not move M, ``free``, are left alone) and polishing
    again samples the basins that share the seed's vertex pattern, at the cost of one NLP run
    each. Variants are interleaved over seeds (all seeds' first variant, then the second).
    """
    lo, hi = np.asarray(model.lower, dtype=float), np.asarray(model.upper, dtype=float)
    wide = hi - lo >= np.pi
    if seeds and wide.any() and free is not None:
        wide &= ~np.asarray(free, dtype=bool)
    if not wide.any() or per_seed <= 0:
        return []
    out = []
    for i in range(per_seed):
        for label, q in seeds:
            x = np.array(q, dtype=float)
            x[:, wide] = rng.uniform(lo[wide], hi[wide], size=(x.shape[0], int(wide.sum())))
            out.append((f"{label}~wide[{i}]", x))
    return out
