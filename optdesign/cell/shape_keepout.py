"""The URDF's collision shapes against the cell's keep-out boxes and cylinders, with coal.

Each keep-out is a coal ``Box`` or ``Cylinder`` placed in the cell's frame; each moving shape
(placed by :meth:`~optdesign.cell.collision.UrdfCollision.placements`) keeps the volume's
``clearance`` from it. The gap of a shape is coal's distance minus the clearance when coal
finds them apart; when coal's collision query finds them touching, it is minus the deepest
contact's penetration (at least :data:`~optdesign.cell.collision._CONTACT`) minus the
clearance, so that the verdict is coal's. A shape whose bounding sphere is farther from the
volume than the clearance plus :data:`SLACK` gets that lower bound of its distance instead
(for checks that only ask whether the gap is positive, and for the move checks, which need a
lower bound).

For the NLP, each shape's convex hull is enclosed in a capsule along its principal axis
(:func:`bounding_capsule`): a sphere chain on it against the volume is conservative, as for
the robot's own capsules.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .keepout import KeepOut

__all__ = ["shape_keepout_gaps", "bounding_capsule", "SLACK"]

#: m: shapes whose bounding sphere is farther than the clearance plus this go to no coal query.
SLACK = 1e-3


def _coal_volume(coal: Any, vol: KeepOut) -> tuple[Any, Any]:
    """The keep-out as a coal shape and its placement in the cell's frame."""
    if vol.kind == "box":
        assert vol.lower is not None and vol.upper is not None
        return coal.Box(*(vol.upper - vol.lower)), coal.Transform3s(np.eye(3), (vol.lower + vol.upper) / 2.0)
    assert vol.base is not None and vol.axis is not None
    z = np.asarray(vol.axis, dtype=float)
    x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    x /= np.linalg.norm(x)
    R = np.column_stack([x, np.cross(z, x), z])
    return coal.Cylinder(vol.radius, vol.length), coal.Transform3s(R, vol.base + z * vol.length / 2.0)


def shape_keepout_gaps(meshes: Any, model: Any, q: NDArray[np.float64], vol: KeepOut,
                       placed: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
                       ) -> NDArray[np.float64]:
    """Gap (m, S) in m of each moving shape beyond ``vol``'s clearance (negative: too close).

    ``placed`` is :meth:`UrdfCollision.placements` at ``q`` when already computed.
    """
    from .collision import _CONTACT

    st = meshes._build()
    coal, objs = st["coal"], st["geom"].geometryObjects
    R, t = meshes.placements(model, q) if placed is None else placed
    geoms = [objs[g].geometry for g in st["moving"]]
    for g in geoms:
        g.computeLocalAABB()
    centre = np.array([np.asarray(g.aabb_center, dtype=float) for g in geoms]).reshape(-1, 3)
    radius = np.array([float(g.aabb_radius) for g in geoms])
    bound = vol.sdf(np.einsum("msij,sj->msi", R, centre) + t) - radius[None, :] - vol.clearance
    out = bound.copy()
    shape, where = _coal_volume(coal, vol)
    dreq, creq = coal.DistanceRequest(), coal.CollisionRequest()
    creq.enable_contact, creq.num_max_contacts = True, 8
    for k, s in zip(*np.nonzero(~(bound > SLACK))):
        tf = coal.Transform3s(R[k, s], t[k, s])
        hit = coal.CollisionResult()
        if coal.collide(geoms[s], tf, shape, where, creq, hit):
            depth = max(max((-c.penetration_depth for c in hit.getContacts()), default=0.0), _CONTACT)
            out[k, s] = -depth - vol.clearance
        else:
            d = coal.distance(geoms[s], tf, shape, where, dreq, coal.DistanceResult())
            out[k, s] = max(float(d), 0.0) - vol.clearance
    return out


def bounding_capsule(V: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """A capsule ``(a, b, r)`` (shape frame) holding the points ``V`` (k, 3): on their principal
    axis, from the smallest to the largest projection, of the largest distance to that segment."""
    V = np.asarray(V, dtype=float).reshape(-1, 3)
    c = V.mean(axis=0)
    u = np.linalg.svd(V - c, full_matrices=False)[2][0]
    s = (V - c) @ u
    a, b = c + s.min() * u, c + s.max() * u
    d = b - a
    tt = np.clip((V - a) @ d / max(float(d @ d), 1e-300), 0.0, 1.0)
    r = float(np.linalg.norm(V - a - tt[:, None] * d, axis=1).max())
    return a, b, r
