"""The lowest point of a coal collision shape along a direction (its support), vectorised over poses.

A plane keeps a shape on its allowed side when the shape's lowest point along the plane's
normal ``n`` is above it: for a shape placed at ``(R, t)``, that lowest value is
``n . t + h(R^T n)`` with ``h(w) = min over the shape's points x of w . x``, the (negated)
support function. It is exact and closed-form for coal's primitives, and for a triangle
mesh or a convex polytope the minimum over its vertices (a linear function over a
polyhedron is smallest at a vertex; only the convex hull's vertices are kept). This is the
depth coal's own collision query reports for a shape against a half-space.
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidInputError

__all__ = ["support_function", "fit_rigid"]

Support = Callable[[NDArray[np.float64]], NDArray[np.float64]]


def _hull_vertices(V: NDArray[np.float64]) -> NDArray[np.float64]:
    """The vertices of the convex hull of the points ``V`` (k, 3) (all of them if flat or few)."""
    if V.shape[0] <= 8:
        return V
    try:
        from scipy.spatial import ConvexHull

        return V[ConvexHull(V).vertices]
    except Exception:  # flat or degenerate point sets (qhull refuses them): the minimum over all
        return V


def support_function(geometry: Any, name: str) -> Support:
    """``h(W) -> (m,)``: the smallest ``w . x`` over the shape's points, for directions ``W`` (m, 3)
    in the shape's frame (unit vectors). One-line InvalidInputError for an unsupported shape."""
    kind = type(geometry).__name__
    swept = float(geometry.getSweptSphereRadius()) if hasattr(geometry, "getSweptSphereRadius") else 0.0
    h: Support
    if kind == "Sphere":
        r = float(geometry.radius)
        h = lambda W: np.full(W.shape[0], -r)  # noqa: E731
    elif kind == "Box":
        half = np.asarray(geometry.halfSide, dtype=float)
        h = lambda W: -np.abs(W) @ half  # noqa: E731
    elif kind in ("Cylinder", "Capsule"):
        r, hl, cap = float(geometry.radius), float(geometry.halfLength), kind == "Capsule"
        h = (lambda W: -hl * np.abs(W[:, 2]) - r) if cap else \
            (lambda W: -hl * np.abs(W[:, 2]) - r * np.hypot(W[:, 0], W[:, 1]))
    elif kind == "Cone":  # apex at +halfLength on z, base disc of the radius at -halfLength
        r, hl = float(geometry.radius), float(geometry.halfLength)
        h = lambda W: np.minimum(hl * W[:, 2], -hl * W[:, 2] - r * np.hypot(W[:, 0], W[:, 1]))  # noqa: E731
    elif kind == "Ellipsoid":
        a = np.asarray(geometry.radii, dtype=float)
        h = lambda W: -np.linalg.norm(W * a, axis=1)  # noqa: E731
    elif hasattr(geometry, "vertices") or hasattr(geometry, "points"):
        raw = geometry.vertices() if hasattr(geometry, "vertices") else geometry.points()
        V = _hull_vertices(np.asarray(raw, dtype=float).reshape(-1, 3))
        if V.size == 0:
            raise InvalidInputError(f"The collision shape {name!r} has no vertices.")
        h = lambda W: (W @ V.T).min(axis=1)  # noqa: E731
    else:
        raise InvalidInputError(f"The collision shape {name!r} is a {kind}, which cannot be checked "
                                "against a plane; give a mesh, box, sphere, cylinder, capsule, cone "
                                "or ellipsoid.")
    return (lambda W: h(W) - swept) if swept > 0 else h


def fit_rigid(A: NDArray[np.float64], B: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """The rigid transform T (4, 4) with ``T A ~ B`` for points (k, 3), and the largest residual (m).

    Kabsch's least-squares rotation from the centred points' covariance (proper: det = +1).
    """
    ca, cb = A.mean(axis=0), B.mean(axis=0)
    U, _, Vt = np.linalg.svd((A - ca).T @ (B - cb))
    d = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0, 1.0, d]) @ U.T
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, cb - R @ ca
    return T, float(np.max(np.linalg.norm(A @ R.T + T[:3, 3] - B, axis=1)))
