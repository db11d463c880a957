"""Validation poses: the N held-out poses that estimate the accuracy after calibration best.

After a calibration the identified parameters are off by ``delta``, a draw of covariance ``C``
(the calibration plan's ``M^-1``). The accuracy over the task (or the workspace) is the mean
squared position error over the task poses,

    tau = delta^T W delta,     W = mean_t J_p(q_t)^T J_p(q_t) / k

(``W`` the I-criterion's task weight, :mod:`optdesign.task`; its mean over ``delta`` is the
I-criterion ``trace(W C)``). A validation pose ``v`` measured after the calibration gives the
squared error ``s(v) = |y(v) - y_hat(v)|^2 / k = delta^T A(v) delta + noise``,
``A(v) = J_p(v)^T J_p(v) / k``. The estimator of ``tau`` from N poses is their mean squared error
less the noise's share (what ``identify --validate`` reports as ``accuracy_rms_m``),

    tau_hat = (1/N) sum_i (s(v_i) - trace(S(v_i)) / k)      (S: the position noise covariance).

Its mean squared error over the calibration's ``delta ~ N(0, C)`` and the validation noise is,
with ``B = (1/N) sum_i A(v_i) - W`` (Gaussian fourth moments),

    E (tau_hat - tau)^2 = trace(B C)^2 + 2 trace(B C B C) + (1/N^2) sum_i n(v_i),
    n(v) = (4 trace(C A_S(v)) + 2 trace(S(v)^2)) / k^2,  A_S = J_p^T S J_p:

the error of the N poses as a quadrature of the error field over the task, plus their noise.
It is a squared distance between the mean of the N poses' features and the task's mean
(a maximum mean discrepancy in the kernel ``k(u, v) = trace(A_u C) trace(A_v C) + 2 trace(A_u C
A_v C)``) plus a noise term: :func:`design_validation` chooses N distinct candidates (the task
poses, or feasible workspace poses when there is no task) minimising it, by kernel herding
followed by a best-swap exchange, and reports it against the expected value for N random
candidates.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._threads import with_single_blas_thread
from ._validation import AnyOf, Array, Instance, Int, NoneOr, StrPath, validate_params
from .errors import InvalidInputError
from .models import KinematicModel
from .plan import Plan

__all__ = ["design_validation", "ValidationDesign", "validation_mse", "VALIDATION_CANDIDATES"]

#: Workspace poses drawn as candidates when no task is given (feasible ones in a cell); a task
#: of more poses is subsampled to this many candidates (its weight W keeps every pose).
VALIDATION_CANDIDATES = 1000

#: Best swaps of the exchange at most (per start), a multiple of N.
_SWAPS_PER_POSE = 20


@dataclass(frozen=True, eq=False)
class ValidationDesign:
    """The designed validation poses and how well they estimate the accuracy (SI units).

    Attributes
    ----------
    plan : Plan
        The N validation poses.
    task_rms_m : float
        ``sqrt(trace(W C))``: the expected RMS position error after calibration over the task.
    rmse_m2 : float
        Root mean squared error of the estimate of the mean squared task error (m^2).
    random_rmse_m2 : float
        The same, expected for N distinct random candidates (the task poses, or the workspace).
    std_rms_m, random_std_rms_m : float
        Both turned into the std of the estimated RMS error (m; ``rmse / (2 task_rms)``).
    n_candidates : int
    candidates_source : str
    criterion : str
        The criterion, in words.
    elapsed_s : float
    """

    plan: Plan
    task_rms_m: float
    rmse_m2: float
    random_rmse_m2: float
    n_candidates: int
    candidates_source: str
    criterion: str
    elapsed_s: float

    @property
    def std_rms_m(self) -> float:
        return self.rmse_m2 / (2.0 * self.task_rms_m)

    @property
    def random_std_rms_m(self) -> float:
        return self.random_rmse_m2 / (2.0 * self.task_rms_m)

    def to_dict(self) -> dict[str, Any]:
        return {"n_poses": self.plan.n_poses, "q": np.asarray(self.plan.q).tolist(),
                "task_rms_m": self.task_rms_m, "rmse_m2": self.rmse_m2, "random_rmse_m2": self.random_rmse_m2,
                "std_rms_m": self.std_rms_m, "random_std_rms_m": self.random_std_rms_m,
                "n_candidates": self.n_candidates, "candidates": self.candidates_source,
                "criterion": self.criterion, "elapsed_s": self.elapsed_s}


def _position_noise(model: KinematicModel, q: NDArray[np.float64], rows: NDArray[np.int64]) -> NDArray[np.float64]:
    """The noise covariance (m, r_p, r_p) of the position rows at poses ``q``."""
    W = model.whitening(q)
    if W is None:
        s = np.asarray(model.noise_std, dtype=float)[rows]
        return np.broadcast_to(np.diag(s ** 2), (q.shape[0], rows.size, rows.size)).copy()
    cov = np.linalg.inv(np.swapaxes(W, 1, 2) @ W)
    return cov[:, rows][:, :, rows]


@dataclass(frozen=True)
class _Features:
    """What the criterion needs of each candidate, scaled by the expected task error ``t``."""

    G: NDArray[np.float64]      # (K, K) kernel, noise on the diagonal
    b: NDArray[np.float64]      # (K,)  kernel against the task's mean
    const: float                # the task's mean against itself
    scale: float                # m^2 per unit of the scaled criterion


def _features(model: KinematicModel, cand: NDArray[np.float64], cov: NDArray[np.float64],
              W: NDArray[np.float64]) -> _Features:
    from .evaluation import position_rows

    rows, k = position_rows(model)
    lam, V = np.linalg.eigh((cov + cov.T) / 2)
    L = V * np.sqrt(np.clip(lam, 0.0, None))                 # C = L L^T
    J = model.jacobian(cand)[:, rows, :]                     # every column: what the measurement sees
    Kc = (J @ L) / math.sqrt(k)                              # (K, r, p): A_i~ = Kc_i^T Kc_i
    Wt = L.T @ W @ L
    t = float(np.trace(Wt))
    if not t > 0:
        raise InvalidInputError(f"Robot {model.name!r}: the task's expected error after calibration is 0; "
                                "there is nothing for validation poses to estimate.")
    Kc = Kc / math.sqrt(t)                                   # scaled: the task's trace is 1
    Wt = Wt / t
    a = np.einsum("irp,irp->i", Kc, Kc)
    G = np.empty((cand.shape[0], cand.shape[0]))
    flat = Kc.reshape(-1, Kc.shape[2])
    r = Kc.shape[1]
    for s in range(0, cand.shape[0], 256):                   # (chunk r) x (K r) at a time
        P = (Kc[s:s + 256].reshape(-1, Kc.shape[2]) @ flat.T).reshape(-1, r, cand.shape[0], r)
        G[s:s + 256] = 2.0 * np.einsum("iajb,iajb->ij", P, P)
    G += np.outer(a, a)
    S = _position_noise(model, cand, rows) / t               # noise, in the same scale
    JS = np.einsum("irp,irs,isq->ipq", Kc, S, Kc) * k        # Kc^T S Kc = L^T J^T S J L / (k t)
    noise = (4.0 * np.einsum("ipp->i", JS) + 2.0 * np.einsum("irs,isr->i", S, S)) / k ** 2
    G[np.diag_indices_from(G)] += noise
    b = a + 2.0 * np.einsum("irp,pq,irq->i", Kc, Wt, Kc)        # the task's trace is 1
    return _Features(G=G, b=b, const=1.0 + 2.0 * float(np.sum(Wt * Wt)), scale=t * t)


def _mse(F: _Features, idx: NDArray[np.int64]) -> float:
    n = idx.size
    return float(F.G[np.ix_(idx, idx)].sum() / n ** 2 - 2.0 * F.b[idx].sum() / n + F.const)


def _random_mse(F: _Features, n: int) -> float:
    """Expected criterion of n distinct candidates drawn uniformly (no repeats)."""
    K = F.G.shape[0]
    d = np.diag(F.G)
    off = (F.G.sum() - d.sum()) / (K * (K - 1))
    return float((d.mean() + (n - 1) * off) / n - 2.0 * F.b.mean() + F.const)


def _herding(F: _Features, n: int) -> NDArray[np.int64]:
    """Greedy: each step adds the candidate that makes the running mean closest to the task's."""
    K = F.G.shape[0]
    chosen: list[int] = []
    r = np.zeros(K)          # r_j = sum over chosen of G_jl
    Q = B = 0.0
    d = np.diag(F.G)
    for k in range(1, n + 1):
        val = (Q + 2.0 * r + d) / k ** 2 - 2.0 * (B + F.b) / k
        val[chosen] = np.inf
        j = int(np.argmin(val))
        chosen.append(j)
        Q += 2.0 * r[j] + d[j]
        B += F.b[j]
        r += F.G[:, j]
    return np.asarray(chosen, dtype=np.int64)


def _exchange(F: _Features, idx: NDArray[np.int64]) -> NDArray[np.int64]:
    """Best swaps (one chosen candidate for one other) while one lowers the criterion."""
    n, K = idx.size, F.G.shape[0]
    idx = idx.copy()
    inside = np.zeros(K, dtype=bool)
    inside[idx] = True
    r = F.G[:, idx].sum(axis=1)
    d = np.diag(F.G)
    for _ in range(_SWAPS_PER_POSE * n):
        # change of sum(G_VV) when i (row) leaves and j (column) enters, and of sum(b_V)
        dQ = (-2.0 * r[idx] + d[idx])[:, None] + (2.0 * r + d)[None, :] - 2.0 * F.G[idx]
        delta = dQ / n ** 2 - 2.0 * (F.b[None, :] - F.b[idx][:, None]) / n
        delta[:, inside] = np.inf
        i, j = np.unravel_index(int(np.argmin(delta)), delta.shape)
        if not delta[i, j] < -1e-15:
            break
        out = idx[i]
        r += F.G[:, j] - F.G[:, out]
        inside[out], inside[j] = False, True
        idx[i] = j
    return idx


def validation_mse(model: KinematicModel, q_validation: Any, covariance: Any, task: Any = None, *,
                   seed: int = 0) -> float:
    """The criterion (m^4): expected squared error of the validation poses' estimate of the mean
    squared task error, for a calibration of parameter covariance ``covariance``."""
    from .task import task_weight

    q = np.atleast_2d(np.asarray(q_validation, dtype=float))
    W = task_weight(model, task, seed=seed, where="design_validation")
    F = _features(model, q, np.asarray(covariance, dtype=float), W)
    return _mse(F, np.arange(q.shape[0])) * F.scale


def _candidates(model: KinematicModel, task_q: NDArray[np.float64] | None, n_candidates: int,
                rng: np.random.Generator) -> tuple[NDArray[np.float64], str]:
    if task_q is not None:
        if task_q.shape[0] > n_candidates:
            pick = np.sort(rng.choice(task_q.shape[0], n_candidates, replace=False))
            return task_q[pick], f"{n_candidates} of the {task_q.shape[0]} task poses"
        return task_q, f"the {task_q.shape[0]} task poses"
    from .solvers.feasibility import cell_candidates, feasible_rows

    q = cell_candidates(model, n_candidates, rng)
    if q is None:
        q = model.random_poses(n_candidates, rng)
        if model.cell is not None:                    # a cell offering only ``feasible``
            q = q[feasible_rows(model, q)]
        return q, f"{q.shape[0]} random workspace poses" + (" the cell accepts" if model.cell else "")
    return q, f"{q.shape[0]} feasible workspace poses of the cell"


def _covariance(model: KinematicModel, plan: Any, covariance: Any) -> NDArray[np.float64]:
    if covariance is not None:
        cov = np.asarray(covariance, dtype=float)
        p = model.n_params
        if cov.shape != (p, p) or not np.all(np.isfinite(cov)):
            raise InvalidInputError(f"The 'covariance' parameter of design_validation must be a finite "
                                    f"({p}, {p}) matrix (the model's parameters). Got shape {cov.shape}.")
        return cov
    if plan is None:
        raise InvalidInputError("design_validation needs the calibration plan (plan=...) or its "
                                "parameter covariance (covariance=...).")
    from .evaluation import evaluate
    from .io import load_plan

    if isinstance(plan, (str, Path)):
        plan = load_plan(plan)
    return np.asarray(evaluate(model, plan, where="design_validation").covariance)


@with_single_blas_thread
@validate_params({"robot": AnyOf(Instance(KinematicModel, what="a KinematicModel"), StrPath()),
                  "n": Int(1, None), "seed": Int(0, None), "n_candidates": Int(2, 20000),
                  "covariance": NoneOr(Array(ndim=2))})
def design_validation(robot: KinematicModel | str | Path, n: int, plan: Any = None, *,
                      covariance: Any = None, task: Any = None, seed: int = 0,
                      n_candidates: int = VALIDATION_CANDIDATES) -> ValidationDesign:
    """Design ``n`` validation poses that estimate the accuracy over the task with the least error.

    Parameters
    ----------
    robot : KinematicModel, or a robot file / shipped example name
    n : int
        Number of validation poses.
    plan : Plan, array (m, n) or path, optional
        The calibration plan (its covariance ``M^-1`` is the calibration's error).
    covariance : array (p, p), optional
        The calibration's parameter covariance instead of a plan (e.g. a design's evaluation,
        measured poses and prior included).
    task : Plan, array (T, n) or path, optional
        The poses the robot works in; the validation poses are chosen among them. Default: a
        workspace sample for the weight (as criterion I), feasible workspace poses as candidates.
    seed : int
        Seed of the workspace samples.
    n_candidates : int
        Workspace candidates drawn (and the most task poses considered).

    Returns
    -------
    ValidationDesign

    Examples
    --------
    >>> import optdesign
    >>> m = optdesign.load_example("ur5")
    >>> v = optdesign.design_validation(m, 5, m.random_poses(30, 0), n_candidates=300)
    >>> v.plan.n_poses, v.rmse_m2 < v.random_rmse_m2
    (5, True)
    """
    from ._augment import read_poses
    from .io import load_robot
    from .task import task_weight

    t0 = time.perf_counter()
    model = robot if isinstance(robot, KinematicModel) else load_robot(robot)
    cov = _covariance(model, plan, covariance)
    task_q = None if task is None else read_poses(task, model, "task", "design_validation")
    rng = np.random.default_rng(seed)
    cand, source = _candidates(model, task_q, int(n_candidates), rng)
    if cand.shape[0] < n:
        raise InvalidInputError(f"design_validation: {n} validation poses asked, but only {cand.shape[0]} "
                                f"candidates ({source}).")
    W = task_weight(model, task_q, seed=seed, where="design_validation")
    F = _features(model, cand, cov, W)
    best = _exchange(F, _herding(F, n))
    for _ in range(2):          # two random starts beside the greedy one: keep the best
        other = _exchange(F, rng.choice(cand.shape[0], n, replace=False))
        if _mse(F, other) < _mse(F, best):
            best = other
    best = np.sort(best)
    value, rand = _mse(F, best), _random_mse(F, n)
    return ValidationDesign(
        plan=Plan(cand[best], tuple(model.joint_names), robot=model.name, source="optdesign validation"),
        task_rms_m=float(math.sqrt(max(float(np.sum(W * cov)), 0.0))),
        rmse_m2=math.sqrt(max(value, 0.0) * F.scale), random_rmse_m2=math.sqrt(max(rand, 0.0) * F.scale),
        n_candidates=int(cand.shape[0]), candidates_source=source,
        criterion=("least expected squared error of the validation estimate of the mean squared task "
                   "error (mean squared error of the N poses less the noise), over the calibration's "
                   "covariance and the validation noise"),
        elapsed_s=time.perf_counter() - t0)
