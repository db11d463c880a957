"""The per-pose CasADi functions of a robot, and its Jacobian's derivatives at any poses.

Every pose of a plan enters the criterion through its weighted Jacobian ``J(q)`` alone, so
the numerics need three functions of one pose: J, J with ``dJ/dq``, and the contraction of
``d2J/dq2`` that the exact Hessian needs (:func:`pose_functions`). The NLP engine maps them
over a plan's poses (:mod:`optdesign.solvers.nlp.engine`); :class:`PoseDerivatives` maps
them over any number of poses, in fixed-size chunks, for the box searches of the relaxation
(the candidate methods, ``evaluate``'s certificate), which would otherwise take ``dJ/dq`` by
central differences (2n + 1 Jacobians per pose). Both run the compiled library when one is
on disk (:mod:`.compiled`).
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from ..models import KinematicModel
from .compiled import kernels, kernels_ready, library_path

__all__ = ["KERNEL_NAMES", "pose_functions", "mapped", "PoseDerivatives", "pose_derivatives",
           "ShapeCache", "clear"]

Array = NDArray[np.float64]

class ShapeCache:
    """Objects built once per problem shape, most recently used last.

    A key holds ``id(model)``; the entry holds the model itself, so that the id cannot be
    reused by another model while the entry lives.
    """

    def __init__(self, size: int = 16) -> None:
        self.size = size
        self._items: OrderedDict[tuple[Any, ...], tuple[KinematicModel, Any]] = OrderedDict()

    def get(self, key: tuple[Any, ...], model: KinematicModel, build: Callable[[], Any]) -> Any:
        hit = self._items.get(key)
        if hit is not None and hit[0] is model:
            self._items.move_to_end(key)
            return hit[1]
        return self.put(key, model, build())

    def put(self, key: tuple[Any, ...], model: KinematicModel, value: Any) -> Any:
        """Keep ``value`` under ``key`` (replacing what was there); returns it."""
        self._items[key] = (model, value)
        self._items.move_to_end(key)
        while len(self._items) > self.size:
            self._items.popitem(last=False)
        return value


#: The per-pose functions of an engine: J; J and dJ/dq; the Hessian contraction.
KERNEL_NAMES = ("pose_jacobian", "pose_jacobians", "pose_hessian")


def pose_functions(model: KinematicModel) -> list[Any]:
    """The CasADi functions of one pose q (n,): ``vec(J^T)``; ``vec(J^T)`` and its Jacobian
    in q; the Hessian in q of ``<vec(J^T), c>`` for a given c (r p,)."""
    import casadi as ca

    n, r, p = model.n_joints, model.n_meas, model.n_params
    q = ca.SX.sym("q", n)
    # J row-major per pose (vec of J^T): the mapped outputs are then (m, r, p) and
    # (m, n, r, p) arrays as they are, no transposed copies per call.
    vj = ca.vec(model.symbolic_weighted_jacobian(q).T)
    dj = ca.jacobian(vj, q)
    # Only the contraction of d2J/dq2 with one (r, p) matrix per pose enters the Hessian
    # (criteria.derivatives): CasADi's Hessian of <J(q), C> is ~4x cheaper than d2J itself.
    c = ca.SX.sym("c", r * p)
    hc = ca.hessian(ca.dot(vj, c), q)[0]
    f_j, f_jd, f_h = KERNEL_NAMES
    return [ca.Function(f_j, [q], [ca.densify(vj)]),
            ca.Function(f_jd, [q], [ca.densify(vj), ca.densify(ca.vec(dj))]),
            ca.Function(f_h, [q, c], [ca.densify(ca.vec(hc))])]


def mapped(f: Any, m: int, inputs: Sequence[Array]) -> tuple[Any, Any, Any, list[Array]]:
    """``f`` mapped over m poses, reading ``inputs`` and writing numpy arrays in place:
    (the map, its buffer, the buffer's evaluation, the output arrays)."""
    fm = f.map(m)
    buf, ev = fm.buffer()
    outs = [np.zeros(fm.nnz_out(i)) for i in range(fm.n_out())]
    for i, arg in enumerate(inputs[:fm.n_in()]):
        buf.set_arg(i, memoryview(arg))
    for i, o in enumerate(outs):
        buf.set_res(i, memoryview(o))
    return fm, buf, ev, outs


class PoseDerivatives:
    """``q (N, n) -> (J (N, r, p), dJ/dq (N, n, r, p))``: the model's weighted Jacobian and its
    derivatives with respect to each pose's joints, exact, for any N.

    Runs the per-pose kernels in chunks of :data:`CHUNK` poses (the last one padded), on the
    compiled library when one is on disk (it never starts a build: a background process
    computing a bound must not compete with the build the design itself started), else on
    CasADi's virtual machine, which is still ~4x cheaper than central differences. One per
    model: :func:`pose_derivatives`.
    """

    #: Poses per kernel call.
    CHUNK = 64

    def __init__(self, model: KinematicModel) -> None:
        self.n, self.r, self.p = model.n_joints, model.n_meas, model.n_params
        self.library = library_path(model, KERNEL_NAMES)
        fns, self.stage = kernels(model, pose_functions(model), build=False, path=self.library)
        self._x = np.zeros(self.n * self.CHUNK)
        self._map = mapped(fns[1], self.CHUNK, (self._x,))

    def __call__(self, q: Array) -> tuple[Array, Array]:
        q = np.atleast_2d(np.asarray(q, dtype=float))
        N, n, r, p, c = q.shape[0], self.n, self.r, self.p, self.CHUNK
        J, D = np.empty((N, r, p)), np.empty((N, n, r, p))
        _, _, ev, (oj, od) = self._map
        for s in range(0, N, c):
            e = min(N, s + c)
            self._x[:] = 0.0
            self._x[: (e - s) * n] = q[s:e].reshape(-1)
            ev()
            J[s:e] = oj.reshape(c, r, p)[: e - s]
            D[s:e] = od.reshape(c, n, r, p)[: e - s]
        return J, D


_DERIVATIVES = ShapeCache()


def pose_derivatives(model: KinematicModel) -> PoseDerivatives | None:
    """The model's :class:`PoseDerivatives`, built once (and built again once better kernels
    are on disk); None when CasADi or the model's symbolic Jacobian is not available."""
    key = ("pose_derivatives", id(model))
    try:
        pd = _DERIVATIVES.get(key, model, lambda: PoseDerivatives(model))
        if kernels_ready(pd.library, pd.stage):
            pd = _DERIVATIVES.put(key, model, PoseDerivatives(model))
    except (ImportError, AttributeError, NotImplementedError):
        return None
    return pd


def clear() -> None:
    """Forget every :class:`PoseDerivatives` built (a later call builds anew)."""
    _DERIVATIVES._items.clear()
