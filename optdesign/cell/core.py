"""The measuring cell: its parts, and the exact check of poses against them (numpy).

A :class:`Cell` is a value: the constraint parts (planes, a marker box, a tracker, capsule
self-collision, optionally the URDF collision shapes), the joint margins and the capsule
radii, and the :class:`~optdesign.cell.kinematics.Skeleton` of the robot it was built for.
Every check is vectorised over the poses.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import readonly
from ..errors import InvalidInputError
from .geometry import plane_distance, segment_segment_distance
from .keepout import KeepOut, segment_sdf_min
from .kinematics import Skeleton, arm_points, end_rotation
from .violations import FEASIBILITY_TOL, Violations

__all__ = ["Plane", "MarkerBox", "Tracker", "SelfCollision", "Cell", "KeepOut"]


def _poses(model: Any, q: Any) -> NDArray[np.float64]:
    try:
        arr = np.atleast_2d(np.asarray(q, dtype=float))
    except (TypeError, ValueError):
        raise InvalidInputError("Poses checked against a cell must be an array of numbers.") from None
    if arr.ndim != 2 or arr.shape[1] != model.n_joints:
        raise InvalidInputError(f"Poses checked against the cell of robot {model.name!r} must be an "
                                f"(m, {model.n_joints}) array; got shape {arr.shape}.")
    return arr


@dataclass(frozen=True, eq=False)
class Plane:
    """A half-space the robot (or only the marker) must stay in.

    ``point`` (3,) m on the plane, unit ``normal`` (3,) towards the allowed side, the
    ``clearance`` (m) kept from the capsule surfaces (or from the marker point),
    ``applies_to`` ``"robot"`` (every moving capsule) or ``"marker"`` (the measured point).
    """

    name: str
    point: NDArray[np.float64]
    normal: NDArray[np.float64]
    clearance: float = 0.0
    applies_to: str = "robot"

    def __iter__(self) -> Any:
        """``point, normal = plane``: the (point, normal) pair the poses picture draws."""
        return iter((self.point, self.normal))


@dataclass(frozen=True, eq=False)
class MarkerBox:
    """An axis-aligned box (base frame, m) the measured point must lie in."""

    lower: NDArray[np.float64]
    upper: NDArray[np.float64]

    def __iter__(self) -> Any:
        """``lo, hi = box``: the (min, max) corners the poses picture draws."""
        return iter((self.lower, self.upper))


@dataclass(frozen=True, eq=False)
class Tracker:
    """A laser tracker or camera at ``position`` (m, base frame).

    ``range_m`` (lo, hi) of the marker distance or None; ``max_incidence`` (rad) between
    the line of sight and the reflector axis, or None; ``marker_axis`` the unit reflector
    axis in the end frame of the chain; ``line_of_sight``: no capsule (but the one ending at
    the marker) may come within its radius of the tracker-marker segment.
    """

    position: NDArray[np.float64]
    range_m: tuple[float, float] | None = None
    max_incidence: float | None = None
    marker_axis: NDArray[np.float64] = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    line_of_sight: bool = False


@dataclass(frozen=True, eq=False)
class SelfCollision:
    """Capsule pairs at least ``skip_adjacent + 1`` segments apart in the chain must not touch.

    ``meshes``, when given, is a :class:`~optdesign.cell.collision.UrdfCollision` that checks
    the URDF collision shapes instead of the capsules.
    """

    skip_adjacent: int = 1
    meshes: Any = None

    def pairs(self, skel: Skeleton) -> NDArray[np.int64]:
        """Segment pairs (P, 2) checked by the capsule test."""
        S = skel.n_segments
        moving = skel.moving
        return np.array([(i, j) for i in range(S) for j in range(i + self.skip_adjacent + 1, S)
                         if moving[i] or moving[j]], dtype=int).reshape(-1, 2)


@dataclass(frozen=True, eq=False)
class Cell:
    """A measuring cell: the constraints every measured pose must satisfy.

    Build it from a robot file's ``[constraints]`` table with
    :func:`optdesign.cell.parse_constraints`; a loaded robot carries it as ``model.cell``.

    Attributes
    ----------
    skeleton : Skeleton
        The arm points the capsules join, for the robot the cell was built for.
    link_radius : ndarray (S,)
        Capsule radius of each segment, m.
    joint_margin : ndarray (n,) or None
        Distance kept from each joint limit (rad or m), None when not asked.
    planes : tuple of Plane
    marker_box : MarkerBox or None
    tracker : Tracker or None
    stations : tuple of Tracker
        Further tracker stations (``[[constraints.tracker]]``); each pose is checked against
        the station nearest to its marker, the one that measures it.
    self_collision : SelfCollision or None
    keepouts : tuple of KeepOut
        Boxes and cylinders the moving capsules (and URDF shapes, when checked) keep clear of.
    """

    skeleton: Skeleton
    link_radius: NDArray[np.float64]
    joint_margin: NDArray[np.float64] | None = None
    planes: tuple[Plane, ...] = ()
    marker_box: MarkerBox | None = None
    tracker: Tracker | None = None
    self_collision: SelfCollision | None = None
    stations: tuple[Tracker, ...] = ()
    keepouts: tuple[KeepOut, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "link_radius", readonly(np.asarray(self.link_radius, dtype=float)))
        if self.joint_margin is not None:
            object.__setattr__(self, "joint_margin", readonly(np.asarray(self.joint_margin, dtype=float)))
        object.__setattr__(self, "planes", tuple(self.planes))
        object.__setattr__(self, "keepouts", tuple(self.keepouts))

    # -- the feasible joint box ----------------------------------------------------------------
    def joint_bounds(self, model: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The joint limits of ``model`` shrunk by the margins: ``(lower, upper)``, SI."""
        lo, hi = np.asarray(model.lower, dtype=float), np.asarray(model.upper, dtype=float)
        if self.joint_margin is None:
            return lo.copy(), hi.copy()
        return lo + self.joint_margin, hi - self.joint_margin

    @property
    def tracker_position(self) -> NDArray[np.float64] | None:
        """The tracker's position (3,) m, base frame, or None (for the poses picture)."""
        return None if self.tracker is None else self.tracker.position

    @property
    def needs_points(self) -> bool:
        """Whether any part needs the arm's points (everything but the joint margins)."""
        return bool(self.planes or self.keepouts or self.marker_box or self.tracker or
                    (self.self_collision is not None and self.self_collision.meshes is None))

    # -- the exact check -----------------------------------------------------------------------
    def violations(self, model: Any, q: Any) -> Violations:
        """How far each pose of ``q`` (m, n) is from satisfying each constraint (SI, 0 if met)."""
        q = _poses(model, q)
        cols: list[tuple[str, str, NDArray[np.float64], NDArray[np.int64], tuple[str, ...]]] = []
        none = np.full(q.shape[0], -1)
        if self.joint_margin is not None:
            lo, hi = self.joint_bounds(model)
            over = np.maximum(np.maximum(lo - q, q - hi), 0.0)
            for j, name in enumerate(model.joint_names):
                unit = "rad" if model.joint_types[j] == "revolute" else "m"
                cols.append((f"joint_margin {name}", unit, over[:, j], none, ()))
        if self.needs_points:
            P, R = arm_points(model, q, self.skeleton)
            cols += self._geometric_columns(model, q, P, R)
        if self.self_collision is not None and self.self_collision.meshes is not None:
            cols = self._with_shapes_on_planes(model, q, cols)
            amount, idx, labels = self.self_collision.meshes.penetration(model, q)
            cols.append(("self_collision", "m", amount, idx, labels))
        m = q.shape[0]
        return Violations(
            names=tuple(c[0] for c in cols), units=tuple(c[1] for c in cols),
            amounts=np.stack([c[2] for c in cols], axis=1) if cols else np.zeros((m, 0)),
            where_index=np.stack([c[3] for c in cols], axis=1) if cols else np.zeros((m, 0), int),
            labels=tuple(c[4] for c in cols))

    def staged(self) -> tuple["Cell", "Cell"] | None:
        """``(cheap, full)``: this cell without its pairwise checks, and itself; None if no such split.

        Line of sight and self-collision cost a distance per pair of segments (or a pinocchio
        call per pose); checking them only on poses that pass the rest is what makes
        :meth:`feasible` and rejection sampling fast.
        """
        t = self.tracker
        costly = self.self_collision is not None or (t is not None and t.line_of_sight)
        if not costly:
            return None
        cheap = replace(self, self_collision=None,
                        tracker=None if t is None else replace(t, line_of_sight=False),
                        stations=tuple(replace(s, line_of_sight=False) for s in self.stations))
        return cheap, self

    def feasible(self, model: Any, q: Any) -> NDArray[np.bool_]:
        """True for each pose of ``q`` (m, n) that satisfies every constraint, (m,)."""
        q = _poses(model, q)
        stages = self.staged()
        if stages is None:
            return self.violations(model, q).feasible
        ok = stages[0].violations(model, q).feasible
        idx = np.flatnonzero(ok)
        if idx.size:
            sc, t = self.self_collision, self.tracker
            if sc is not None and sc.meshes is not None and not (t is not None and t.line_of_sight):
                # the costly part is the URDF shapes alone: the other columns are those just checked
                free = np.ones(idx.size, dtype=bool)
                for _, gap in self.shape_gaps(model, q[idx]):
                    free &= -gap.min(axis=1, initial=np.inf) <= FEASIBILITY_TOL  # as Violations counts
                ok[idx[free]] = ~sc.meshes.collides(model, q[idx[free]])
                ok[idx[~free]] = False
            else:
                ok[idx] = self.violations(model, q[idx]).feasible
        return ok

    def require_feasible(self, model: Any, q: Any, what: str = "the poses") -> None:
        """Raise a one-line :class:`InvalidInputError` naming the first infeasible pose of ``q``.

        For user-given poses (a candidate file, a plan to start from): the message names the
        pose (1-based), the violated constraints and by how much, and how many poses fail.
        """
        v = self.violations(model, q)
        bad = np.flatnonzero(~v.feasible)
        if bad.size:
            raise InvalidInputError(f"{what[:1].upper() + what[1:]} violate the measuring cell of robot "
                                    f"{model.name!r} ({bad.size} of {v.n_poses} poses); first "
                                    f"{v.describe(int(bad[0]))}.")

    def _robot_planes(self) -> list[int]:
        return [k for k, pl in enumerate(self.planes) if pl.applies_to == "robot"]

    def shape_plane_gaps(self, model: Any, q: NDArray[np.float64],
                         placed: Any = None) -> list[NDArray[np.float64]]:
        """Per robot plane, the gap (m, S) of each moving URDF shape beyond the clearance (m;
        +inf for the shapes mounted on the plane); empty without URDF shapes or robot planes."""
        meshes = self.self_collision.meshes if self.self_collision is not None else None
        planes = self._robot_planes()
        if meshes is None or not planes or not len(meshes.shape_names):
            return []
        placed = meshes.placements(model, q) if placed is None else placed
        return [meshes.plane_gaps(model, q, self.planes[k].point, self.planes[k].normal, placed)
                - self.planes[k].clearance for k in planes]

    def shape_keepout_gaps(self, model: Any, q: NDArray[np.float64],
                           placed: Any = None) -> list[NDArray[np.float64]]:
        """Per keep-out volume, the gap (m, S) of each moving URDF shape beyond its clearance
        (coal's; see :mod:`optdesign.cell.shape_keepout`); empty without URDF shapes or volumes."""
        meshes = self.self_collision.meshes if self.self_collision is not None else None
        if meshes is None or not self.keepouts or not len(meshes.shape_names):
            return []
        from .shape_keepout import shape_keepout_gaps

        placed = meshes.placements(model, q) if placed is None else placed
        return [shape_keepout_gaps(meshes, model, q, vol, placed) for vol in self.keepouts]

    def shape_gaps(self, model: Any, q: NDArray[np.float64]) -> list[tuple[str, NDArray[np.float64]]]:
        """``(part name, gaps (m, S))`` of the moving URDF shapes against every robot plane and
        keep-out volume (the shapes placed once)."""
        meshes = self.self_collision.meshes if self.self_collision is not None else None
        if meshes is None or not (self._robot_planes() or self.keepouts) or not len(meshes.shape_names):
            return []
        placed = meshes.placements(model, q)
        names = [self.planes[k].name for k in self._robot_planes()] + [v.name for v in self.keepouts]
        return list(zip(names, self.shape_plane_gaps(model, q, placed) + self.shape_keepout_gaps(model, q, placed)))

    def _with_shapes_on_planes(self, model: Any, q: NDArray[np.float64],
                               cols: list[tuple[Any, ...]]) -> list[tuple[Any, ...]]:
        """The robot planes' and keep-outs' columns with the URDF shapes besides the capsules
        (the worse of the two)."""
        gaps = self.shape_gaps(model, q)
        if not gaps:
            return cols
        shapes = self.self_collision.meshes.shape_names  # type: ignore[union-attr]
        out = list(cols)
        rows = np.arange(q.shape[0])
        for part, gap in gaps:
            c = next(i for i, col in enumerate(out) if col[0] == part)
            name, unit, amount, idx, labels = out[c]
            s = np.argmin(gap, axis=1)
            worse = -gap[rows, s] > amount
            out[c] = (name, unit, np.where(worse, -gap[rows, s], amount),
                      np.where(worse, len(labels) + s, idx), tuple(labels) + shapes)
        return out

    def _geometric_columns(self, model: Any, q: NDArray[np.float64], P: NDArray[np.float64],
                           R: NDArray[np.float64] | None) -> list[tuple[Any, ...]]:
        skel, r = self.skeleton, self.link_radius
        seg_names = tuple(skel.segment_names())
        moving = skel.moving
        marker = P[:, -1]
        none = np.full(q.shape[0], -1)
        cols: list[tuple[Any, ...]] = []
        for pl in self.planes:
            D = plane_distance(P, pl.point, pl.normal)
            if pl.applies_to == "marker":
                cols.append((pl.name, "m", pl.clearance - D[:, -1], none, ()))
                continue
            gap = np.minimum(D[:, :-1], D[:, 1:]) - r[None, :] - pl.clearance
            gap = np.where(moving[None, :], gap, np.inf)
            k = np.argmin(gap, axis=1)
            cols.append((pl.name, "m", -gap[np.arange(q.shape[0]), k], k, seg_names))
        for vol in self.keepouts:
            gap = segment_sdf_min(vol, P[:, :-1], P[:, 1:], screen=r[None, :] + vol.clearance) - r[None, :] \
                - vol.clearance  # a gap > 0 (no violation) need not be exact
            gap = np.where(moving[None, :], gap, np.inf)
            k = np.argmin(gap, axis=1)
            cols.append((vol.name, "m", -gap[np.arange(q.shape[0]), k], k, seg_names))
        if self.marker_box is not None:
            b = self.marker_box
            out = np.maximum(np.maximum(b.lower - marker, marker - b.upper), 0.0)
            cols.append(("marker_box", "m", out.max(axis=1), np.argmax(out, axis=1), ("x", "y", "z")))
        if self.tracker is not None:
            cols += self._tracker_columns(model, q, P, R, seg_names)
        sc = self.self_collision
        if sc is not None and sc.meshes is None:
            pairs = sc.pairs(skel)
            if pairs.size:
                i, j = pairs[:, 0], pairs[:, 1]
                d = segment_segment_distance(P[:, i], P[:, i + 1], P[:, j], P[:, j + 1])
                over = (r[i] + r[j])[None, :] - d
                k = np.argmax(over, axis=1)
                labels = tuple(f"{seg_names[a]} and {seg_names[b]}" for a, b in pairs)
                cols.append(("self_collision", "m", over[np.arange(q.shape[0]), k], k, labels))
            else:
                cols.append(("self_collision", "m", np.zeros(q.shape[0]), none, ()))
        return cols

    def _tracker_columns(self, model: Any, q: NDArray[np.float64], P: NDArray[np.float64],
                         R: NDArray[np.float64] | None, seg_names: tuple[str, ...]) -> list[tuple[Any, ...]]:
        assert self.tracker is not None
        if not self.stations:
            return self._station_columns(self.tracker, model, q, P, R, seg_names)
        # Several stations: each pose is measured (and checked) from its nearest one.
        trackers = (self.tracker, *self.stations)
        near = np.argmin([np.linalg.norm(P[:, -1] - t.position, axis=1) for t in trackers], axis=0)
        per = [{c[0]: c for c in self._station_columns(t, model, q, P, R, seg_names)} for t in trackers]
        cols = []
        for name in dict.fromkeys(k for d in per for k in d):
            ref = next(d[name] for d in per if name in d)
            amount, index = np.zeros(q.shape[0]), np.full(q.shape[0], -1)
            for s, d in enumerate(per):
                on = near == s
                if name in d:
                    amount[on], index[on] = d[name][2][on], d[name][3][on]
            cols.append((name, ref[1], amount, index, ref[4]))
        return cols

    def _station_columns(self, t: Tracker, model: Any, q: NDArray[np.float64], P: NDArray[np.float64],
                         R: NDArray[np.float64] | None, seg_names: tuple[str, ...]) -> list[tuple[Any, ...]]:
        marker = P[:, -1]
        none = np.full(q.shape[0], -1)
        cols: list[tuple[Any, ...]] = []
        to_tracker = t.position[None, :] - marker
        dist = np.linalg.norm(to_tracker, axis=1)
        if t.range_m is not None:
            lo, hi = t.range_m
            cols.append(("tracker_range", "m", np.maximum(lo - dist, dist - hi), none, ()))
        if t.max_incidence is not None:
            axis = (end_rotation(model, q) if R is None else R) @ t.marker_axis
            cosang = np.einsum("mi,mi->m", axis, to_tracker) / np.maximum(dist, 1e-12)
            angle = np.arccos(np.clip(cosang, -1.0, 1.0))
            cols.append(("incidence", "rad", angle - t.max_incidence, none, ()))
        if t.line_of_sight:
            S = self.skeleton.n_segments - 1  # the segment ending at the marker carries it
            if S > 0:
                a, b = P[:, :S], P[:, 1:S + 1]
                tp = np.broadcast_to(t.position, a.shape)
                mk = np.broadcast_to(marker[:, None, :], a.shape)
                over = self.link_radius[None, :S] - segment_segment_distance(a, b, tp, mk)
                k = np.argmax(over, axis=1)
                cols.append(("line_of_sight", "m", over[np.arange(q.shape[0]), k], k, seg_names[:S]))
            else:
                cols.append(("line_of_sight", "m", np.zeros(q.shape[0]), none, ()))
        return cols

    # -- sampling and the smooth forms (other modules) ---------------------------------------------
    def sample_feasible(self, model: Any, n: int, rng: Any = None, max_draws: int | None = None,
                        ) -> NDArray[np.float64]:
        """``n`` feasible poses (n, joints); see :func:`optdesign.cell.sampling.sample_feasible`."""
        from .sampling import sample_feasible

        return sample_feasible(self, model, n, rng, max_draws=max_draws)

    def move_gaps(self, model: Any, q: Any) -> NDArray[np.float64]:
        """Gaps (m, T) in m of the collision parts at poses ``q``; see :func:`optdesign.cell.clearance.move_gaps`."""
        from .clearance import move_gaps

        return move_gaps(self, model, _poses(model, q))

    def gap_levers(self, model: Any, n_poses: int = 64, seed: int = 0, margin: float = 1.25) -> NDArray[np.float64]:
        """Speed bounds (T, n) of the gaps per joint; see :func:`optdesign.cell.clearance.gap_levers`."""
        from .clearance import gap_levers

        return gap_levers(self, model, n_poses=n_poses, seed=seed, margin=margin)

    def symbolic_constraints(self, model: Any, q: Any, inflation: float = 1.1) -> tuple[Any, Any, Any]:
        """Smooth CasADi constraints ``lbg <= g(q) <= ubg`` of one symbolic pose; see
        :func:`optdesign.cell.smooth.symbolic_constraints`."""
        from .smooth import symbolic_constraints

        return symbolic_constraints(self, model, q, inflation=inflation)

    def constraint_function(self, model: Any, inflation: float = 1.1) -> tuple[Any, NDArray[np.float64],
                                                                               NDArray[np.float64]]:
        """The smooth rows as one CasADi Function ``g(q)`` (built once; call it per pose), lbg, ubg."""
        import casadi as ca

        q = ca.SX.sym("q", model.n_joints)
        g, lbg, ubg = self.symbolic_constraints(model, q, inflation=inflation)
        return ca.Function("cell_g", [q], [g]), lbg, ubg

    def summary(self) -> list[str]:
        """One line per part, for reports (``"plane floor: robot 0.02 m clear"``)."""
        out = []
        if self.joint_margin is not None:
            out.append("joint margins (rad or m): " + ", ".join(f"{v:.4g}" for v in self.joint_margin))
        for pl in self.planes:
            out.append(f"plane {pl.name}: {pl.applies_to} kept {pl.clearance:g} m on the side of "
                       f"normal {np.round(pl.normal, 3).tolist()}")
        out += [vol.describe() for vol in self.keepouts]
        if self.marker_box is not None:
            out.append(f"marker box {self.marker_box.lower.tolist()} .. {self.marker_box.upper.tolist()} m")
        if self.tracker is not None:
            out.append(f"tracker at {self.tracker.position.tolist()} m")
        for t in self.stations:
            out.append(f"tracker station at {t.position.tolist()} m")
        if self.self_collision is not None:
            kind = "collision shapes" if self.self_collision.meshes is not None else "capsules"
            out.append(f"self-collision on the {kind}")
        return out
