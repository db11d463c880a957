"""Cheap local searches that screen many NLP starts before IPOPT polishes the best few.

Which start ends in the best basin is mostly luck on a spatial arm (the best plan often comes
from a random start), so quality at a given cost grows with the number of basins visited.
An L-BFGS-B run on the criterion, with its gradient computed from the weighted Jacobian and
its first derivatives only (no second derivatives), costs a fraction of an IPOPT run with the
exact Hessian and reaches a value of the same basin; IPOPT then polishes only the winners.

As in the NLP (:mod:`optdesign.solvers.nlp.runs`): joints that do not move M are fixed,
full-turn revolute joints are unbounded and wrapped back into the limits afterwards. Nothing
here handles extra constraints (a measuring cell): auto does not screen then.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._lbfgsb import lbfgsb
from ..criteria import Criterion, LinearCriterion
from ..models import KinematicModel
from .multistart import plan_figures
from .seeds import periodic_joints

__all__ = ["Screened", "screen", "perturbed"]

Array = NDArray[np.float64]

#: L-BFGS-B iterations of one screening run (most runs converge in 60-200).
MAX_ITER = 200


@dataclass(frozen=True)
class Screened:
    """One screening run: where it started from and the plan it reached."""

    label: str
    q: Array
    value: float            # the criterion's value (as Criterion.value: log det for D)


class _Objective:
    """The NLP engine's objective and gradient (no Hessian), scaled for L-BFGS-B's ``gtol``.

    The engine minimises ``-log det(M) / p`` for D and ``log tr(W M^-1)`` for a linear
    criterion; the screen's tolerance is set on ``-log det M``, so D is multiplied by p.
    """

    def __init__(self, eng: Any) -> None:
        self.eng = eng
        self.factor = 1.0 if isinstance(eng.criterion, LinearCriterion) else float(eng.p)

    def __call__(self, x: Array) -> tuple[float, Array]:
        d = self.eng.derivatives(x, 1)
        if d.grad is None:
            return np.inf, np.zeros_like(x)
        return self.factor * d.value, self.factor * d.grad


def screen(model: KinematicModel, starts: list[tuple[str, Array]], criterion: Criterion, eng: Any,
           *, max_iter: int = MAX_ITER, deadline: float | None = None
           ) -> tuple[list[Screened], bool]:
    """An L-BFGS-B run from each start (label, (m, n) plan); returns the runs and whether the
    deadline (a ``time.perf_counter()`` value) left some starts unrun."""
    obj = _Objective(eng)
    lo, hi = np.asarray(model.lower, dtype=float), np.asarray(model.upper, dtype=float)
    m = eng.m
    wrap = periodic_joints(model) & ~eng.free_joints
    lb = np.where(wrap, -np.inf, lo)
    ub = np.where(wrap, np.inf, hi)
    out: list[Screened] = []
    for label, q0 in starts:
        if deadline is not None and time.perf_counter() > deadline:
            return out, True
        x0 = np.clip(np.asarray(q0, dtype=float), lo, hi)
        lbx, ubx = np.tile(lb, m).reshape(m, -1), np.tile(ub, m).reshape(m, -1)
        fixed = np.broadcast_to(eng.free_joints, x0.shape)
        lbx[fixed], ubx[fixed] = x0[fixed], x0[fixed]
        if not np.isfinite(obj(x0.reshape(-1))[0]):
            continue
        res = lbfgsb(obj, x0.reshape(-1), lbx.reshape(-1), ubx.reshape(-1), maxiter=int(max_iter),
                     gtol=1e-7)
        q = np.asarray(res.x, dtype=float).reshape(m, -1)
        q[:, wrap] = lo[wrap] + np.mod(q[:, wrap] - lo[wrap], 2 * np.pi)
        q = np.clip(q, lo, hi)
        v = plan_figures(model, q, criterion, eng.prior_si)[0]
        if np.isfinite(criterion.score(v)):
            out.append(Screened(label, q, v))
    return out, False


def perturbed(model: KinematicModel, q: Array, rng: np.random.Generator,
              free: NDArray[np.bool_] | None = None, redraw: int = 2, noise: float = 0.02) -> Array:
    """A restart near a good plan (one step of an iterated local search): ``redraw`` of its
    poses drawn anew, the others moved by ``noise`` times each joint's range (at most a turn)."""
    lo, hi = np.asarray(model.lower, dtype=float), np.asarray(model.upper, dtype=float)
    step = noise * np.minimum(hi - lo, 2 * np.pi)
    x = np.clip(q + step * rng.standard_normal(q.shape), lo, hi)
    idx = rng.choice(q.shape[0], size=min(redraw, q.shape[0]), replace=False)
    x[idx] = model.random_poses(idx.size, rng)
    if free is not None:
        x[:, free] = q[:, free]
    return x
