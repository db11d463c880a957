"""Clearance of the collision parts: how far a pose is from a collision, and how fast that can shrink.

For the checks of moves (conservative advancement, :mod:`optdesign.ordering.safe`): the
collision parts of a cell (its planes and its self-collision; the marker box, the tracker
and the joint margins concern measuring, not moving) as *gaps* ``g_t(q)`` in metres, each
``>= 0`` exactly when its part holds (negative on the poses :meth:`Cell.feasible` rejects
on those parts), with *levers* ``L[t, j]`` such that a joint motion ``dq`` changes ``g_t``
by at most ``sum_j L[t, j] |dq_j|``:

* a capsule against a robot plane, one gap per end point: its signed distance minus the
  radius and the plane's clearance (the capsule's gap is the smaller of its two ends'); it
  moves at most at the speed of that point, ``L[t, j]`` the point's speed per joint;
* the marker against a marker plane: its signed distance minus the clearance, likewise;
* a moving capsule against a keep-out box or cylinder: the smallest signed distance of its
  axis minus its radius and the clearance; it moves at most at the speed of the capsule's
  faster end point (a point's velocity is linear along the segment);
* a pair of capsules: the distance of their axes minus both radii. A joint that moves both
  (or neither) moves them rigidly together and leaves the distance; one that moves only
  the later one changes it at most by the speed of that capsule's faster end point;
* a pair of URDF shapes: coal's distance, with the levers of
  :meth:`~optdesign.cell.collision.UrdfCollision.pair_levers`;
* a moving URDF shape against a robot plane (but the shapes mounted on it): the signed
  distance of its lowest point minus the clearance, moving at most at the speed of its
  points (:meth:`~optdesign.cell.collision.UrdfCollision.shape_levers`);
* a moving URDF shape against a keep-out volume: coal's distance minus the clearance (a lower
  bound of it far from the volume), with the same levers.

The point speeds are the largest over ``n_poses`` random poses, times ``margin`` (finite
differences of the cell's arm points), as for the fixed step of the move checks.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .geometry import plane_distance, segment_segment_distance
from .keepout import segment_sdf_min
from .kinematics import arm_points

__all__ = ["move_gaps", "gap_levers"]

#: m per rad below which a joint is taken not to move a point (finite-difference noise).
_STILL = 1e-7


def _capsule_pairs(cell: Any) -> NDArray[np.int64]:
    sc = cell.self_collision
    if sc is None or sc.meshes is not None:
        return np.zeros((0, 2), dtype=int)
    return sc.pairs(cell.skeleton)


def move_gaps(cell: Any, model: Any, q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Gaps (m, T) in m of the collision parts of ``cell`` at poses ``q`` (m, n); columns as in :func:`gap_levers`."""
    cols: list[NDArray[np.float64]] = []
    m = q.shape[0]
    pairs = _capsule_pairs(cell)
    if cell.planes or cell.keepouts or pairs.size:
        P, _ = arm_points(model, q, cell.skeleton)
        r, seg = cell.link_radius, np.flatnonzero(cell.skeleton.moving)
        for pl in cell.planes:
            D = plane_distance(P, pl.point, pl.normal)
            if pl.applies_to == "marker":
                cols.append(D[:, -1:] - pl.clearance)
                continue
            cols.append(D[:, seg] - r[seg] - pl.clearance)  # the near end of each moving capsule
            cols.append(D[:, seg + 1] - r[seg] - pl.clearance)  # ... and the far end
        for vol in cell.keepouts:
            cols.append(segment_sdf_min(vol, P[:, seg], P[:, seg + 1]) - r[seg] - vol.clearance)
        if pairs.size:
            i, j = pairs[:, 0], pairs[:, 1]
            d = segment_segment_distance(P[:, i], P[:, i + 1], P[:, j], P[:, j + 1])
            cols.append(d - (r[i] + r[j])[None, :])
    sc = cell.self_collision
    if sc is not None and sc.meshes is not None:
        cols.append(sc.meshes.pair_distances(model, q))
        cols += [gap[:, np.isfinite(gap[0])] for _, gap in cell.shape_gaps(model, q)]
    return np.concatenate(cols, axis=1) if cols else np.zeros((m, 0))


def point_levers(cell: Any, model: Any, q: NDArray[np.float64], margin: float) -> NDArray[np.float64]:
    """Speed bound (K, n) of each arm point of the cell per unit speed of each joint (m per rad, or per m)."""
    P0, _ = arm_points(model, q, cell.skeleton)
    n, h = q.shape[1], 1e-6
    lev = np.empty((P0.shape[1], n))
    for j in range(n):
        dq = np.zeros(n)
        dq[j] = h
        P1, _ = arm_points(model, q + dq, cell.skeleton)
        lev[:, j] = np.linalg.norm(P1 - P0, axis=-1).max(axis=0) / h
    return margin * np.where(lev > _STILL, lev, 0.0)


def gap_levers(cell: Any, model: Any, n_poses: int = 64, seed: int = 0, margin: float = 1.25) -> NDArray[np.float64]:
    """Speed bound (T, n) of each gap of :func:`move_gaps` per unit speed of each joint."""
    q = model.random_poses(n_poses, np.random.default_rng(seed))
    rows: list[NDArray[np.float64]] = []
    pairs = _capsule_pairs(cell)
    if cell.planes or cell.keepouts or pairs.size:
        L = point_levers(cell, model, q, margin)
        seg = np.flatnonzero(cell.skeleton.moving)
        for pl in cell.planes:
            rows += [L[-1:]] if pl.applies_to == "marker" else [L[seg], L[seg + 1]]
        seg_lev = np.maximum(L[:-1], L[1:])  # a capsule's points move no faster than its faster end
        rows += [seg_lev[seg] for _ in cell.keepouts]
        if pairs.size:
            moved = seg_lev > 0
            i, j = pairs[:, 0], pairs[:, 1]
            rows.append(np.where(moved[i] & ~moved[j], seg_lev[i], 0.0)
                        + np.where(moved[j] & ~moved[i], seg_lev[j], 0.0))
    sc = cell.self_collision
    if sc is not None and sc.meshes is not None:
        rows.append(margin * sc.meshes.pair_levers(model, q))
        parts = cell.shape_gaps(model, q[:1])
        if parts:
            lev = margin * sc.meshes.shape_levers(model, q)[0][sc.meshes.moving_indices]
            rows += [lev[np.isfinite(gap[0])] for _, gap in parts]
    return np.concatenate(rows, axis=0) if rows else np.zeros((0, model.n_joints))
