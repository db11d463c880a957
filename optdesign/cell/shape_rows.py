"""Smooth rows of the URDF's collision shapes against the robot planes, for the NLP.

The exact check places every moving shape with pinocchio and takes its lowest point along a
plane's normal (:mod:`optdesign.cell.shapes`). The NLP needs the same in CasADi, without
pinocchio's symbolic build: each moving shape is rigid on the link after the last joint of
the arm that moves it, so its placement is that joint's frame (the robot's own symbolic
chain) times a constant transform, found at a few poses and checked at others.

In its own frame, each shape's lowest value along a direction ``w`` (unit) is bounded from
below by the smallest of a few smooth terms (each row ``n . t + term(w) - clearance >= 0``):

* a sphere, a capsule: the centre (the two end centres) minus the radius;
* a box: its eight corners (exact: a linear function is smallest at a vertex);
* a cylinder, a cone: the two end discs' lowest points
  ``+-h w_z - r sqrt(w_x^2 + w_y^2 + eps)`` (the apex for a cone's tip);
* an ellipsoid: ``-sqrt(sum (a_i w_i)^2 + eps)``;
* a mesh or a convex polytope: a subset of its convex hull's vertices chosen by farthest-point
  sampling, each with the distance ``delta_i`` to the farthest hull vertex it stands for:
  every vertex lies within ``delta_i`` of some chosen point ``s_i``, so ``w . s_i - delta_i``
  over the chosen points is at most the lowest vertex's value (at most :data:`COVER` lower).

Against the keep-out boxes and cylinders, each shape is enclosed in a capsule
(:func:`hull_capsule`) carrying a sphere chain, whose balls keep their radius plus the
clearance outside the volume (as the robot's own capsules do).

So the rows are conservative (the ``eps`` of the square roots and the ``delta_i`` only move the
shape away from the plane) and the exact check, which stays exact, accepts what they accept.
The swept-sphere radius coal adds to a shape is subtracted from every term.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["COVER", "shape_plane_rows", "shape_keepout_rows", "shape_links", "cover_points", "hull_capsule"]

#: m: the largest distance from a mesh's hull vertex to the chosen point standing for it.
COVER = 0.03
#: Most points kept per mesh (the cover is then coarser than COVER).
MAX_POINTS = 48
#: m: largest misfit of a shape's placement as the joint frame times a constant transform.
_RIGID = 1e-6
_EPS = 1e-12


def cover_points(V: NDArray[np.float64], cover: float = COVER,
                 cap: int = MAX_POINTS) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Farthest-point subset ``S`` (p, 3) of the points ``V`` and each chosen point's reach (p,).

    Every point of ``V`` is within ``reach[i]`` of its nearest chosen point ``S[i]``.
    """
    V = np.asarray(V, dtype=float).reshape(-1, 3)
    first = int(np.argmax(np.linalg.norm(V - V.mean(axis=0), axis=1)))
    chosen, d = [first], np.linalg.norm(V - V[first], axis=1)
    while d.max() > cover and len(chosen) < cap:
        i = int(np.argmax(d))
        chosen.append(i)
        d = np.minimum(d, np.linalg.norm(V - V[i], axis=1))
    S = V[chosen]
    near = np.argmin(np.linalg.norm(V[:, None, :] - S[None, :, :], axis=-1), axis=1)
    reach = np.zeros(len(chosen))
    np.maximum.at(reach, near, np.linalg.norm(V - S[near], axis=1))
    return S, reach


def _terms(geometry: Any) -> tuple[str, Any]:
    """What the rows of one shape need: ``(kind, data)``; kind ``"points"`` with (S, slack),
    ``"disc"`` with (radius, half length, cone?), ``"ellipsoid"`` with radii, or ``"none"``."""
    from .shapes import _hull_vertices

    kind = type(geometry).__name__
    swept = float(geometry.getSweptSphereRadius()) if hasattr(geometry, "getSweptSphereRadius") else 0.0
    if kind == "Sphere":
        return "points", (np.zeros((1, 3)), np.array([float(geometry.radius) + swept]))
    if kind == "Capsule":
        hl = float(geometry.halfLength)
        return "points", (np.array([[0, 0, hl], [0, 0, -hl]]), np.full(2, float(geometry.radius) + swept))
    if kind == "Box":
        half = np.asarray(geometry.halfSide, dtype=float)
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        return "points", (corners, np.full(8, swept))
    if kind in ("Cylinder", "Cone"):
        return "disc", (float(geometry.radius), float(geometry.halfLength), kind == "Cone", swept)
    if kind == "Ellipsoid":
        return "ellipsoid", (np.asarray(geometry.radii, dtype=float), swept)
    if hasattr(geometry, "vertices") or hasattr(geometry, "points"):
        raw = geometry.vertices() if hasattr(geometry, "vertices") else geometry.points()
        V = np.asarray(raw, dtype=float).reshape(-1, 3)
        if V.size == 0:
            return "none", None
        S, reach = cover_points(_hull_vertices(V))
        return "points", (S, reach + swept)
    return "none", None  # the exact check names the shape it cannot check


def _frames(model: Any, q: Any, symbolic: bool) -> list[Any]:
    """The frame after each joint of ``model``'s chain: (m, 3, 4) arrays, or CasADi (4, 4)."""
    from ..models.chain_ops import casadi_backend, forward, forward_batched

    full = getattr(model, "full", model)
    ops = full.ops
    cuts = [i + 1 for i, op in enumerate(ops) if op.joint >= 0]
    if not symbolic:
        return [forward_batched(ops[:c], q, None) for c in cuts]
    B = casadi_backend()
    qs = [q[i] for i in range(full.n_joints)]
    out, T, start = [], B.const(np.eye(4)), 0
    for c in cuts:
        T = T @ forward(ops[start:c], qs, None, B)
        start = c
        out.append(T)
    return out


def shape_links(cell: Any, model: Any) -> list[tuple[int, int, NDArray[np.float64], tuple[str, Any]]]:
    """For each moving URDF shape placed rigidly on a joint's frame: ``(shape, joint, C, terms)``.

    ``shape`` indexes :attr:`UrdfCollision.shape_names`, ``joint`` the model's joints, ``C``
    (4, 4) the shape's placement in that joint's frame. Empty for a model without a chain of
    ops (no symbolic frames); a shape whose placement is not rigid on the frame is left out.
    """
    meshes = cell.self_collision.meshes
    st = meshes._build()
    key = ("links", id(model))
    if key in st:
        return st[key]
    full = getattr(model, "full", model)
    out: list[tuple[int, int, NDArray[np.float64], tuple[str, Any]]] = []
    if hasattr(full, "ops") and sum(op.joint >= 0 for op in full.ops) == model.n_joints:
        q = model.random_poses(4, np.random.default_rng(1))
        R, t = meshes.placements(model, q)
        F = np.stack(_frames(model, q, symbolic=False), axis=1)  # (m, n, 3, 4)
        pm, objs = st["model"], st["geom"].geometryObjects
        for s, g in enumerate(st["moving"]):
            movers = [j for j, jid in enumerate(st["jids"]) if jid in list(pm.supports[objs[g].parentJoint])]
            k = max(movers)
            Fk = np.zeros((q.shape[0], 4, 4))
            Fk[:, :3], Fk[:, 3, 3] = F[:, k], 1.0
            G = np.zeros_like(Fk)
            G[:, :3, :3], G[:, :3, 3], G[:, 3, 3] = R[:, s], t[:, s], 1.0
            C = np.linalg.inv(Fk[0]) @ G[0]
            if np.abs(Fk @ C - G).max() > _RIGID:
                continue
            terms = _terms(objs[g].geometry)
            if terms[0] != "none":
                out.append((s, k, C, terms))
    st[key] = out
    return out


def _term_exprs(terms: tuple[str, Any], w: Any, ca: Any) -> list[Any]:
    """The smooth lower bounds of the shape's lowest value along ``w`` (its own frame)."""
    kind, data = terms
    if kind == "points":
        S, slack = data
        v = ca.mtimes(ca.DM(S), w)
        return [v[i] - float(slack[i]) for i in range(S.shape[0])]
    if kind == "disc":
        r, hl, cone, swept = data
        rim = r * ca.sqrt(w[0] * w[0] + w[1] * w[1] + _EPS)
        ends = [hl * w[2] - swept, -hl * w[2] - rim - swept] if cone else \
            [hl * w[2] - rim - swept, -hl * w[2] - rim - swept]
        return ends
    a, swept = data
    return [-ca.sqrt((a[0] * w[0]) ** 2 + (a[1] * w[1]) ** 2 + (a[2] * w[2]) ** 2 + _EPS) - swept]


def shape_plane_rows(cell: Any, model: Any, q: Any) -> list[tuple[str, Any, float, float]]:
    """The rows ``(plane, expression, 0, inf)`` of every moving URDF shape against every robot
    plane (but the shapes mounted on it); empty without URDF shapes or robot planes."""
    import casadi as ca

    sc = cell.self_collision
    planes = [pl for pl in cell.planes if pl.applies_to == "robot"]
    if sc is None or sc.meshes is None or not planes:
        return []
    links = shape_links(cell, model)
    if not links:
        return []
    frames = _frames(model, q, symbolic=True)
    rows: list[tuple[str, Any, float, float]] = []
    for pl in planes:
        mounted = sc.meshes.mounted(model, pl.point, pl.normal)
        n = np.asarray(pl.normal, dtype=float)
        for s, k, C, terms in links:
            if mounted[s]:
                continue
            T = frames[k] @ ca.DM(C)
            w = ca.mtimes(T[:3, :3].T, ca.DM(n))  # the normal in the shape's frame
            base = ca.dot(ca.DM(n), T[:3, 3]) - float(n @ pl.point) - pl.clearance
            rows += [(pl.name, base + e, 0.0, np.inf) for e in _term_exprs(terms, w, ca)]
    return rows


def hull_capsule(geometry: Any) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """A capsule ``(a, b, r)`` in the shape's frame that holds the shape (its swept sphere too)."""
    from .shape_keepout import bounding_capsule
    from .shapes import _hull_vertices

    kind = type(geometry).__name__
    swept = float(geometry.getSweptSphereRadius()) if hasattr(geometry, "getSweptSphereRadius") else 0.0
    if kind == "Sphere":
        a = b = np.zeros(3)
        r = float(geometry.radius)
    elif kind in ("Capsule", "Cylinder", "Cone"):
        hl = float(geometry.halfLength)
        a, b = np.array([0.0, 0.0, -hl]), np.array([0.0, 0.0, hl])
        r = float(geometry.radius)
    else:
        if kind == "Box":
            V = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * np.asarray(geometry.halfSide)
        elif kind == "Ellipsoid":
            V = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * np.asarray(geometry.radii)
        else:
            raw = geometry.vertices() if hasattr(geometry, "vertices") else geometry.points()
            V = _hull_vertices(np.asarray(raw, dtype=float).reshape(-1, 3))
        a, b, r = bounding_capsule(V)
    return a, b, r + swept


def shape_keepout_rows(cell: Any, model: Any, q: Any, inflation: float,
                       sphere_chain: Any) -> list[tuple[str, Any, float, float]]:
    """The rows ``(volume, squared distance, (R + clearance)^2, inf)`` of the balls of a sphere
    chain on each moving URDF shape's enclosing capsule, for every keep-out volume.

    ``sphere_chain(length, radius, inflation) -> (count, ball radius)``: the chain of
    :func:`optdesign.cell.smooth.sphere_chain`.
    """
    import casadi as ca

    sc = cell.self_collision
    if sc is None or sc.meshes is None or not cell.keepouts:
        return []
    links = shape_links(cell, model)
    if not links:
        return []
    st = sc.meshes._build()
    objs = st["geom"].geometryObjects
    frames = _frames(model, q, symbolic=True)
    rows: list[tuple[str, Any, float, float]] = []
    for s, k, C, _ in links:
        a, b, r = hull_capsule(objs[st["moving"][s]].geometry)
        T = frames[k] @ ca.DM(C)
        A, B = T[:3, :3] @ ca.DM(a) + T[:3, 3], T[:3, :3] @ ca.DM(b) + T[:3, 3]
        count, R = sphere_chain(float(np.linalg.norm(b - a)), r, inflation)
        for vol in cell.keepouts:
            for i in range(count):
                c = A + (i / (count - 1)) * (B - A)
                rows.append((vol.name, vol.symbolic_dist2(c, ca), (R + vol.clearance) ** 2, np.inf))
    return rows
