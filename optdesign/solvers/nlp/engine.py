"""The numeric engine of the NLP: criterion, gradient and Hessian of plans of m poses.

CasADi evaluates the weighted Jacobian of every pose and its first derivatives with respect
to that pose's joints in one mapped call writing straight into numpy buffers (and, for the
Hessian, the second derivatives contracted with one matrix per pose, in a second call);
:func:`optdesign.criteria.derivatives.criterion_derivatives` does the rest. Columns of J are
scaled so that M has a unit diagonal at a reference plan, which keeps the Cholesky factor well
conditioned. casadi is imported when an engine is built, not with this module. The per-pose
functions run compiled when an earlier run built them (:mod:`optdesign.kernels.compiled`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...criteria import Criterion, LinearCriterion
from ...criteria.derivatives import (CriterionDerivatives, HessianContraction,
                                     criterion_derivatives)
from ...models import KinematicModel
from ...kernels import pose as _pose
from ...kernels.compiled import kernels, kernels_ready, library_path
from ...kernels.pose import KERNEL_NAMES, ShapeCache, mapped, pose_functions

__all__ = ["Engine", "get_engine", "clear_engines", "ShapeCache", "KERNEL_NAMES"]

Array = NDArray[np.float64]



class Engine:
    """Exact criterion derivatives for plans of ``m`` poses of ``model`` (one per shape).

    Parameters
    ----------
    model : KinematicModel
    m : int
        Number of poses.
    criterion : Criterion
        D or a linear criterion.
    prior : ndarray (p, p), optional
        Information already known (SI units), added to ``M(q)`` in the objective and its
        derivatives.
    compile_now : bool
        Without compiled kernels on disk, build their quick stage before going on
        (:func:`optdesign.kernels.compiled.kernels`) rather than start on the virtual machine.
    """

    def __init__(self, model: KinematicModel, m: int, criterion: Criterion,
                 prior: Array | None = None, compile_now: bool = False) -> None:
        self.model, self.m, self.criterion = model, m, criterion
        n, r, p = model.n_joints, model.n_meas, model.n_params
        self.n, self.r, self.p = n, r, p
        # Column-major (n, m) input == row-major (m, n) plan, so x is passed as is; the
        # mapped functions write straight into numpy arrays through CasADi buffers.
        self._x = np.zeros(n * m)
        self._c = np.zeros(r * p * m)
        # The per-pose functions, compiled when an earlier run built them (kernels.compiled).
        self.library = library_path(model, KERNEL_NAMES)
        pose_fns, self.kernel_stage = kernels(model, pose_functions(model), now=compile_now,
                                              path=self.library)
        self.compiled = self.kernel_stage is not None
        self._maps = [mapped(f, m, (self._x, self._c)) for f in pose_fns]
        self.scale = np.ones(p)
        ref = model.random_poses(m, np.random.default_rng(0)).reshape(-1)
        J, _ = self.jacobians(ref, derivatives=False)
        dm = np.einsum("kri,kri->i", J, J)
        self.scale = np.where(dm > 0, 1.0 / np.sqrt(np.where(dm > 0, dm, 1.0)), 1.0)
        self.weights = self._weights(criterion)
        c = self.scale
        self.prior_si = None if prior is None else np.asarray(prior, dtype=float)
        self.prior = None if prior is None else np.asarray(prior, dtype=float) * c[:, None] * c[None, :]
        self.free_joints = self._free_joints()
        self._last_x: Array | None = None
        self._last: CriterionDerivatives | None = None
        self._last_order = -1
        self._jd: tuple[Array, Array, Array] | None = None    # x, J, D of the last gradient
        self.n_evals = 0

    def _weights(self, criterion: Criterion) -> Array | None:
        """W of a linear criterion in the scaled columns (the A-criterion: its diagonal)."""
        if not isinstance(criterion, LinearCriterion):
            return None
        c = self.scale
        if criterion.W is None:
            return (np.asarray(self.model.param_scales, dtype=float) * c) ** 2
        return criterion.W * c[:, None] * c[None, :]

    def jacobians(self, x: Array, derivatives: bool = True) -> tuple[Array, Array | None]:
        """Scaled J (m, r, p) and D = dJ/dq (m, n, r, p) at the flat plan ``x``.

        With ``derivatives=False`` only J is computed (D is None).
        """
        m, n, r, p = self.m, self.n, self.r, self.p
        self._x[:] = x
        _, _, ev, outs = self._maps[1 if derivatives else 0]
        ev()
        c = self.scale
        J = outs[0].reshape(m, r, p) * c
        if not derivatives:
            return J, None
        D = outs[1].reshape(m, n, r, p) * c
        return J, D

    def hessian_contraction(self, x: Array) -> HessianContraction:
        """``C (m, r, p) -> sum_ij H[k, a, b, i, j] C[k, i, j]`` (m, n, n) at the flat plan ``x``.

        ``H[k, a, b] = d2J_k / dq_ka dq_kb`` of the scaled J; what
        :func:`~optdesign.criteria.derivatives.criterion_derivatives` needs of it.
        """
        m, n, r, p = self.m, self.n, self.r, self.p
        x = np.array(x, dtype=float)
        _, _, ev, outs = self._maps[2]

        def contract(C: Array) -> Array:
            self._x[:] = x
            # Scaled columns: <H c, C> = <H, C c>; J is row-major per pose.
            self._c[:] = (C * self.scale).reshape(-1)
            ev()
            return outs[0].reshape(m, n, n).transpose(0, 2, 1).copy()
        return contract

    def _free_joints(self) -> NDArray[np.bool_]:
        """Joints whose motion leaves M unchanged at two random plans (fixed in the NLP)."""
        free = np.ones(self.n, dtype=bool)
        rng = np.random.default_rng(1)
        for _ in range(2):
            J, D = self.jacobians(self.model.random_poses(self.m, rng).reshape(-1))
            dM = np.einsum("karp,krq->kapq", D, J)
            dM = dM + dM.transpose(0, 1, 3, 2)
            size = np.abs(dM).max(axis=(0, 2, 3))
            free &= size <= 1e-10 * max(1.0, float(np.abs(np.einsum("kri,krj->ij", J, J)).max()))
        return free

    def derivatives(self, x: Array, order: int) -> CriterionDerivatives:
        """Objective (to minimise) and its derivatives up to ``order`` at ``x``; cached for the last x."""
        if self._last_x is not None and self._last_order >= order and np.array_equal(x, self._last_x):
            assert self._last is not None
            return self._last
        if order >= 2 and self._jd is not None and np.array_equal(x, self._jd[0]):
            J, D = self._jd[1], self._jd[2]       # IPOPT asks for the Hessian where it had the gradient
        else:
            J, D = self.jacobians(x, derivatives=order > 0)
            if D is not None:
                self._jd = (x.copy(), J, D)
        H = self.hessian_contraction(x) if order >= 2 else None
        res = criterion_derivatives(J, D, H, self.criterion, self.weights, order, self.prior)
        self._last_x, self._last, self._last_order = x.copy(), res, order
        self.n_evals += 1
        return res


_ENGINES = ShapeCache()


def _prior_key(prior: Array | None) -> bytes | None:
    return None if prior is None else np.ascontiguousarray(prior, dtype=float).tobytes()


def clear_engines() -> None:
    """Forget every engine built, and the pose derivatives (a later call builds anew, e.g. on
    kernels compiled since)."""
    _ENGINES._items.clear()
    _pose.clear()


def get_engine(model: KinematicModel, m: int, criterion: Criterion,
               prior: Array | None = None, compile_now: bool = False) -> Engine:
    """The numeric engine of this shape (and prior), built once; built again (cheap) on the
    compiled kernels once a background build of them has finished (``compile_now``: the
    build's quick stage is waited for, see :class:`Engine`)."""
    key = ("engine", id(model), m, criterion, _prior_key(prior))
    eng = _ENGINES.get(key, model, lambda: Engine(model, m, criterion, prior, compile_now))
    if (compile_now and not eng.compiled) or kernels_ready(eng.library, eng.kernel_stage):
        eng = Engine(model, m, criterion, prior, compile_now)
        _ENGINES.put(key, model, eng)
    return eng
