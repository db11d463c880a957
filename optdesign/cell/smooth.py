"""Smooth CasADi forms of a cell's constraints for the NLP, conservative by construction.

For one symbolic pose ``q`` the rows ``lbg <= g(q) <= ubg`` are:

* planes (robot): the signed distance of each end point of a moving capsule minus its
  radius and the clearance, >= 0. The distance of a capsule to a plane is smallest at an
  end point, so these rows are the exact constraint.
* planes (marker), the marker box, the tracker range (on squared distances) and the
  incidence (``a . v >= cos(max) |v|``): exact, smooth where the marker is off the tracker.
* keep-out boxes and cylinders: the squared distance outside the volume (C1) of the balls
  of a sphere chain on each moving capsule, >= (ball radius + clearance)^2 (a capsule of
  radius 0 gets balls of at most 1 cm);
* line of sight and self-collision by sphere chains: the balls of radius
  ``R = sqrt(r^2 + (h/2)^2)`` centred ``h`` apart along a capsule cover it, so keeping every
  ball clear of the other segment (by its radius) keeps the capsule clear. The squared
  distance of a point to a segment (clamped projection) is continuously differentiable.

* the URDF's collision shapes against the robot planes: each moving shape's lowest point,
  bounded from below by a few smooth terms; against the keep-out volumes: a sphere chain on
  a capsule enclosing each shape (:mod:`optdesign.cell.shape_rows`).

The joint margins are not rows: they are the variable bounds ``cell.joint_bounds(model)``.
The URDF shapes' self-collision has no smooth form here; plans using it are checked exactly.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidInputError
from .kinematics import symbolic_arm_points, symbolic_end_rotation
from .shape_rows import shape_keepout_rows, shape_plane_rows

__all__ = ["symbolic_constraints", "constraint_rows", "sphere_chain"]

_INF = math.inf


def sphere_chain(length: float, radius: float, inflation: float) -> tuple[int, float]:
    """Number of balls and their radius covering a capsule of ``length`` and ``radius``.

    Spacing ``h = 2 r sqrt(inflation^2 - 1)`` gives balls of radius ``inflation * r``.
    """
    if radius <= 0:
        return 0, 0.0
    h = 2.0 * radius * math.sqrt(inflation ** 2 - 1.0)
    count = max(2, int(math.ceil(length / h)) + 1)
    gap = length / (count - 1)
    return count, math.sqrt(radius ** 2 + (gap / 2.0) ** 2)


def _dist2_point_segment(c: Any, a: Any, b: Any, ca: Any) -> Any:
    d = b - a
    t = ca.dot(c - a, d) / (ca.dot(d, d) + 1e-12)
    t = ca.fmin(ca.fmax(t, 0.0), 1.0)
    e = c - a - t * d
    return ca.dot(e, e)


def constraint_rows(cell: Any, model: Any, q: Any, inflation: float = 1.1) -> list[tuple[str, Any, float, float]]:
    """The rows ``(name, expression, lower, upper)`` of :func:`symbolic_constraints`."""
    import casadi as ca

    if not inflation > 1.0:
        raise InvalidInputError(f"The sphere inflation must be > 1; got {inflation!r}.")
    sc = cell.self_collision
    if not cell.needs_points and not (sc is not None and sc.meshes is not None):
        return []
    skel, r = cell.skeleton, np.asarray(cell.link_radius)
    P = symbolic_arm_points(model, q, skel)
    marker = P[-1]
    rows: list[tuple[str, Any, float, float]] = []
    moving = skel.moving
    for pl in cell.planes:
        n, p0 = ca.DM(pl.normal), ca.DM(pl.point)
        if pl.applies_to == "marker":
            rows.append((pl.name, ca.dot(n, marker - p0) - pl.clearance, 0.0, _INF))
            continue
        for k in range(len(P)):
            touching = [s for s in (k - 1, k) if 0 <= s < len(r) and moving[s]]
            if touching:
                rad = max(float(r[s]) for s in touching)
                rows.append((pl.name, ca.dot(n, P[k] - p0) - pl.clearance - rad, 0.0, _INF))
    rows += shape_plane_rows(cell, model, q)
    rows += _keepout_rows(cell, P, inflation, ca)
    rows += shape_keepout_rows(cell, model, q, inflation, sphere_chain)
    if cell.marker_box is not None:
        for i, c in enumerate("xyz"):
            rows.append(("marker_box", marker[i], float(cell.marker_box.lower[i]),
                         float(cell.marker_box.upper[i])))
    if cell.tracker is not None and not cell.stations:
        # several stations: the station follows the pose (nearest), not a smooth row; the
        # exact check after the NLP keeps or exchanges each pose
        rows += _tracker_rows(cell, model, q, P, inflation, ca)
    if sc is not None and sc.meshes is None:
        rows += _self_collision_rows(cell, P, inflation, ca)
    return rows


#: m: the largest ball radius covering a capsule of radius 0 (a line) in the keep-out rows.
_LINE_BALL = 0.01


def _keepout_rows(cell: Any, P: list[Any], inflation: float, ca: Any) -> list[tuple[str, Any, float, float]]:
    r, lengths, moving = np.asarray(cell.link_radius), cell.skeleton.max_lengths, cell.skeleton.moving
    rows: list[tuple[str, Any, float, float]] = []
    for vol in cell.keepouts:
        for s in np.flatnonzero(moving):
            count, R = sphere_chain(float(lengths[s]), float(r[s]), inflation)
            if count == 0:  # a line: balls of at most _LINE_BALL along it
                count = max(2, int(math.ceil(float(lengths[s]) / (2 * _LINE_BALL))) + 1)
                R = float(lengths[s]) / (count - 1) / 2.0
            for i in range(count):
                c = P[s] + (i / (count - 1)) * (P[s + 1] - P[s])
                rows.append((vol.name, vol.symbolic_dist2(c, ca), (R + vol.clearance) ** 2, _INF))
    return rows


def _tracker_rows(cell: Any, model: Any, q: Any, P: list[Any], inflation: float,
                  ca: Any) -> list[tuple[str, Any, float, float]]:
    t = cell.tracker
    tp = ca.DM(t.position)
    marker = P[-1]
    v = tp - marker
    rows: list[tuple[str, Any, float, float]] = []
    if t.range_m is not None:
        rows.append(("tracker_range", ca.dot(v, v), t.range_m[0] ** 2, t.range_m[1] ** 2))
    if t.max_incidence is not None:
        axis = symbolic_end_rotation(model, q) @ ca.DM(t.marker_axis)
        rows.append(("incidence", ca.dot(axis, v) - math.cos(t.max_incidence) * ca.sqrt(ca.dot(v, v) + 1e-12),
                     0.0, _INF))
    if t.line_of_sight:
        r, lengths = np.asarray(cell.link_radius), cell.skeleton.max_lengths
        for s in range(len(r) - 1):  # the segment ending at the marker carries it
            count, R = sphere_chain(float(lengths[s]), float(r[s]), inflation)
            for i in range(count):
                c = P[s] + (i / (count - 1)) * (P[s + 1] - P[s])
                rows.append(("line_of_sight", _dist2_point_segment(c, tp, marker, ca), R ** 2, _INF))
    return rows


def _self_collision_rows(cell: Any, P: list[Any], inflation: float,
                         ca: Any) -> list[tuple[str, Any, float, float]]:
    r, lengths = np.asarray(cell.link_radius), cell.skeleton.max_lengths
    rows: list[tuple[str, Any, float, float]] = []
    for i, j in cell.self_collision.pairs(cell.skeleton):
        if r[i] <= 0 and r[j] <= 0:
            continue  # two lines: they touch on a set of poses of measure zero
        chains = [(a, b) for a, b in ((i, j), (j, i)) if r[a] > 0]
        # balls on the capsule that needs fewer of them, against the other segment
        a, b = min(chains, key=lambda ab: sphere_chain(float(lengths[ab[0]]), float(r[ab[0]]), inflation)[0])
        count, R = sphere_chain(float(lengths[a]), float(r[a]), inflation)
        for k in range(count):
            c = P[a] + (k / (count - 1)) * (P[a + 1] - P[a])
            rows.append(("self_collision", _dist2_point_segment(c, P[b], P[b + 1], ca),
                         (R + float(r[b])) ** 2, _INF))
    return rows


def symbolic_constraints(cell: Any, model: Any, q: Any,
                         inflation: float = 1.1) -> tuple[Any, NDArray[np.float64], NDArray[np.float64]]:
    """Smooth constraints ``lbg <= g <= ubg`` of one symbolic pose ``q`` (n, 1).

    Parameters
    ----------
    cell : Cell
    model : KinematicModel
        The robot (must offer ``symbolic_joint_positions``).
    q : casadi SX or MX (n, 1)
    inflation : float
        Ball radius over capsule radius in the sphere chains (> 1): closer to 1 is less
        conservative and needs more balls.

    Returns
    -------
    g : casadi column (k, 1)
    lbg, ubg : ndarray (k,)
        Where ``lbg <= g(q) <= ubg`` holds (and ``q`` is inside ``cell.joint_bounds``), the
        exact check :meth:`Cell.feasible` holds too.
    """
    import casadi as ca

    rows = constraint_rows(cell, model, q, inflation)
    if not rows:
        return ca.DM.zeros(0, 1), np.zeros(0), np.zeros(0)
    return (ca.vertcat(*[e for _, e, _, _ in rows]), np.array([lo for _, _, lo, _ in rows]),
            np.array([hi for _, _, _, hi in rows]))
