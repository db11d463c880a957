"""The URDF's collision shapes, with pinocchio and coal (optional extra): self-collision and planes.

``[constraints.self_collision] use_collision_geometry = true`` checks every pair of the
URDF's ``<collision>`` shapes, except pairs on the same body or on bodies at most
``skip_adjacent`` joints apart along the tree, and the pairs an SRDF disables, with coal's
collision query (the verdict is coal's; the amount is the deepest contact's penetration,
at least :data:`_CONTACT`). The robot planes are checked against every shape that moves
with the arm's joints (its lowest point along the normal, exact:
:mod:`optdesign.cell.shapes`), besides the capsules. ``package://`` mesh paths are found
without ROS: in ``package_dirs``, the URDF's folder and its parents, and example-robot-data
when installed. Install with ``pip install 'optdesign-calib[collision]'``.
"""

from __future__ import annotations

import importlib.util
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidInputError, RobotFileError

__all__ = ["UrdfCollision", "collision_from_table", "collision_available", "package_dirs"]

#: m: the amount reported for a pair coal finds in collision with no deeper contact; just above
#: the feasibility tolerance, so that coal's verdict is the cell's.
_CONTACT = 2e-6
#: Contacts coal reports per pair in collision (the deepest is the amount: for meshes, the deepest
#: of the first few triangle contacts, a lower bound of the overlap; the verdict is exact).
_MAX_CONTACTS = 8
#: m: largest misfit between the collision URDF's joint origins and the robot's arm points.
_FRAME_FIT = 1e-6


def collision_available() -> bool:
    """Whether pinocchio and coal can be imported (without importing them)."""
    return all(importlib.util.find_spec(m) is not None for m in ("pinocchio", "coal"))


def _example_robot_data_share() -> Path | None:
    """The ``share`` folder of an installed example-robot-data (its ``package://`` root), or None."""
    from importlib import metadata

    try:
        dist = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        return None
    share = Path(str(dist.locate_file("cmeel.prefix/share")))
    return share if (share / "example-robot-data").is_dir() else None


def package_dirs(urdf: Path, extra: tuple[Path, ...] = ()) -> list[str]:
    """Where ``package://name/...`` meshes of ``urdf`` are looked for, in order: ``extra``, the
    URDF's folder and each of its parents, example-robot-data's share folder (if installed)."""
    here = urdf.resolve().parent
    dirs = [*extra, here, *here.parents]
    share = _example_robot_data_share()
    if share is not None:
        dirs.append(share)
    return list(dict.fromkeys(str(d) for d in dirs))


@dataclass(frozen=True, eq=False)
class UrdfCollision:
    """The collision shapes of a URDF, checked pose by pose with pinocchio and coal.

    Attributes
    ----------
    urdf : Path
    srdf : Path or None
    skip_adjacent : int
    joint_names : tuple of str
        The robot's joints, in the order of the columns of a pose (mapped by name).
    extra_dirs : tuple of Path
        Folders searched first for ``package://`` meshes.
    """

    urdf: Path
    srdf: Path | None
    skip_adjacent: int
    joint_names: tuple[str, ...]
    extra_dirs: tuple[Path, ...] = ()
    _state: dict[str, Any] = field(default_factory=dict, repr=False)

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_state"] = {}  # pinocchio objects are rebuilt on use (multiprocessing)
        return state

    def _build(self) -> dict[str, Any]:
        if self._state:
            return self._state
        import pinocchio as pin

        model = pin.buildModelFromUrdf(str(self.urdf))
        geom = pin.buildGeomFromUrdf(model, str(self.urdf), pin.GeometryType.COLLISION,
                                     package_dirs=package_dirs(self.urdf, self.extra_dirs))
        geom.addAllCollisionPairs()
        if self.srdf is not None:
            try:
                pin.removeCollisionPairs(model, geom, str(self.srdf))
            except Exception as e:  # its parser's plain exception, under the SRDF's own name
                msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
                raise InvalidInputError(f"pinocchio cannot read the SRDF {self.srdf.name}: {msg}") from None
        depth = _joint_depths(model)
        # Copy the indices first: the pair objects are views into pinocchio's vector, which
        # removing a pair shifts under them (pairs would be skipped).
        kept = [(int(cp.first), int(cp.second)) for cp in geom.collisionPairs
                if _chain_gap(model, depth, geom.geometryObjects[cp.first].parentJoint,
                              geom.geometryObjects[cp.second].parentJoint) > self.skip_adjacent]
        geom.removeAllCollisionPairs()
        for a, b in kept:
            geom.addCollisionPair(pin.CollisionPair(a, b))
        cols, jids = [], []
        for name in self.joint_names:
            if not model.existJointName(name):
                raise InvalidInputError(f"The collision URDF {self.urdf.name} has no joint {name!r}.")
            jids.append(model.getJointId(name))
            jm = model.joints[jids[-1]]
            cols.append((jm.idx_q, jm.nq))
        objs = geom.geometryObjects
        labels = tuple(f"{objs[a].name} and {objs[b].name}" for a, b in kept)
        moving = [k for k, o in enumerate(objs) if any(j in list(model.supports[o.parentJoint]) for j in jids)]
        import coal

        verdict = coal.CollisionRequest()  # the verdict alone: contacts only on the pairs in collision
        verdict.enable_contact, verdict.num_max_contacts = False, 1
        self._state.update(pin=pin, coal=coal, request=verdict, pairs=kept, gdata=pin.GeometryData(geom), model=model, data=model.createData(), geom=geom,
                           cols=cols, jids=jids, neutral=pin.neutral(model), labels=labels,
                           moving=moving, shape_names=tuple(objs[k].name for k in moving))
        return self._state

    @property
    def n_pairs(self) -> int:
        """Number of shape pairs checked."""
        return len(self._build()["labels"])

    def _pin_q(self, qk: NDArray[np.float64]) -> NDArray[np.float64]:
        """The pinocchio configuration of one pose (see :meth:`_pin_qs`)."""
        return self._pin_qs(np.asarray(qk, dtype=float)[None, :])[0]

    def _pin_qs(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """:meth:`_pin_q` of every pose of ``q`` (m, n) at once, (m, nq)."""
        st = self._state
        x = np.tile(np.asarray(st["neutral"], dtype=float), (q.shape[0], 1))
        for j, (i, nq) in enumerate(st["cols"]):
            if nq == 2:  # continuous joint: (cos, sin)
                x[:, i], x[:, i + 1] = np.cos(q[:, j]), np.sin(q[:, j])
            else:
                x[:, i] = q[:, j]
        return x

    def penetration(self, model: Any, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.int64],
                                                                        tuple[str, ...]]:
        """Deepest penetration (m,) over the checked pairs, the pair's index, the pair labels.

        A pose is in collision exactly when coal's collision query finds a pair in contact;
        the amount is then the deepest of its contacts' penetrations (at least
        :data:`_CONTACT`, so that it counts), and 0 otherwise. Distances cannot say it:
        coal's distance of two intersecting meshes is 0, whatever their overlap. The
        contacts are asked only for the pairs found in collision (they cost the most).
        """
        st = self._build()
        coal = st["coal"]
        req = coal.CollisionRequest()
        req.enable_contact, req.num_max_contacts = True, _MAX_CONTACTS
        amount = np.zeros(len(q := self._columns(q)))
        which = np.full(q.shape[0], -1)
        for k, x in enumerate(self._pin_qs(q)):
            hits = self._collisions(x, stop=False)
            if not hits:
                continue
            depth = np.zeros(len(st["labels"]))
            for i, (ga, ta, gb, tb) in hits:
                res = coal.CollisionResult()
                coal.collide(ga, ta, gb, tb, req, res)
                depth[i] = max(max((-c.penetration_depth for c in res.getContacts()), default=0.0), _CONTACT)
            j = int(np.argmax(depth))
            amount[k], which[k] = depth[j], j
        return amount, which, st["labels"]

    def collides(self, model: Any, q: NDArray[np.float64]) -> NDArray[np.bool_]:
        """Whether each pose (m,) has a pair in collision (coal's verdict, as :meth:`penetration`)."""
        return np.array([bool(self._collisions(x, stop=True)) for x in self._pin_qs(self._columns(q))],
                        dtype=bool)

    def _collisions(self, x: NDArray[np.float64], stop: bool) -> list[tuple[int, tuple[Any, ...]]]:
        """The pairs (index, (shape, placement, shape, placement)) in collision at configuration ``x``.

        coal's own queries with fresh requests: pinocchio's stored requests reuse the last
        GJK guess, with which coal missed overlapping cylinders without contacts.
        """
        st = self._build()
        pin, coal, objs = st["pin"], st["coal"], st["geom"].geometryObjects
        pin.updateGeometryPlacements(st["model"], st["data"], st["geom"], st["gdata"], x)
        oMg, req = st["gdata"].oMg, st["request"]
        tf = [_tf(coal, oMg[g]) for g in range(len(objs))]
        out = []
        for i in self._screened(st, tf):
            a, b = st["pairs"][i]
            if coal.collide(objs[a].geometry, tf[a], objs[b].geometry, tf[b], req, coal.CollisionResult()):
                out.append((i, (objs[a].geometry, tf[a], objs[b].geometry, tf[b])))
                if stop:
                    break
        return out

    @staticmethod
    def _screened(st: dict[str, Any], tf: list[Any]) -> NDArray[np.int64]:
        """Indices, in order, of the pairs whose bounding spheres come within
        :data:`SCREEN_SLACK` of each other at placements ``tf``: the others cannot collide.

        Each shape's sphere encloses its local bounding box (coal's ``aabb_center`` and
        ``aabb_radius``), so two shapes whose spheres are apart are apart; the slack keeps
        every pair coal could call touching within its tolerances, so the verdict and the
        amounts are those of the exhaustive check.
        """
        pairs = st["pairs"]
        if not SCREEN or not pairs:
            return np.arange(len(pairs))
        if "spheres" not in st:
            objs = st["geom"].geometryObjects
            for o in objs:
                o.geometry.computeLocalAABB()
            st["spheres"] = (np.array([np.asarray(o.geometry.aabb_center, dtype=float) for o in objs]),
                             np.array([float(o.geometry.aabb_radius) for o in objs]),
                             np.array(pairs, dtype=np.int64).reshape(-1, 2))
        c, r, ab = st["spheres"]
        R = np.array([t.getRotation() for t in tf])
        w = np.einsum("gij,gj->gi", R, c) + np.array([t.getTranslation() for t in tf])
        gap = np.linalg.norm(w[ab[:, 0]] - w[ab[:, 1]], axis=1) - r[ab[:, 0]] - r[ab[:, 1]]
        return np.flatnonzero(gap <= SCREEN_SLACK)

    def _columns(self, q: Any) -> NDArray[np.float64]:
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if q.shape[1] != len(self.joint_names):
            raise InvalidInputError(f"Poses for the collision check need {len(self.joint_names)} columns; "
                                    f"got {q.shape[1]}.")
        return q

    @property
    def moving_indices(self) -> list[int]:
        """Indices among the URDF's geometry objects of the shapes :attr:`shape_names` names."""
        return list(self._build()["moving"])

    @property
    def shape_names(self) -> tuple[str, ...]:
        """The shapes that move with the arm's joints (those checked against the planes)."""
        return self._build()["shape_names"]

    def frame(self, model: Any) -> NDArray[np.float64]:
        """The transform (4, 4) from the collision URDF's root frame to the cell's (the robot's base).

        Fitted on the joint origins of ``model`` (its arm points after each joint) and of the
        URDF at a few poses; a one-line InvalidInputError when they do not match (a collision
        URDF of another robot, or DH frames, whose origins are not the URDF joints').
        """
        st = self._build()
        if "frame" in st:
            return st["frame"]
        from .shapes import fit_rigid

        pin, pm, data = st["pin"], st["model"], st["data"]
        q = model.random_poses(4, np.random.default_rng(0))
        n = len(self.joint_names)
        P = np.asarray(model.joint_positions(q), dtype=float)
        if P.ndim != 3 or P.shape[1] != n + 3 or P.shape[2] != 3:
            raise InvalidInputError(f"Robot {model.name!r} has no arm point per joint to place the shapes "
                                    f"of {self.urdf.name} in the cell.")
        world = []
        for x in self._pin_qs(q):
            pin.forwardKinematics(pm, data, x)
            world.append([np.array(data.oMi[j].translation, dtype=float) for j in st["jids"]])  # copies: views change
        T, misfit = fit_rigid(np.concatenate(world), P[:, 1:n + 1].reshape(-1, 3))
        if misfit > _FRAME_FIT:
            raise InvalidInputError(f"The joints of the collision URDF {self.urdf.name} do not sit at the arm "
                                    f"points of robot {model.name!r} (off by {misfit * 1e3:.3g} mm), so its "
                                    "shapes cannot be placed against the cell's planes.")
        st["frame"] = T
        return T

    def placements(self, model: Any, q: Any) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Rotations (m, S, 3, 3) and positions (m, S, 3) in the cell's frame of the moving shapes."""
        st = self._build()
        pin, pm, data, geom, gdata = st["pin"], st["model"], st["data"], st["geom"], st["gdata"]
        T = self.frame(model)
        q = self._columns(q)
        S = len(st["moving"])
        R, t = np.empty((q.shape[0], S, 3, 3)), np.empty((q.shape[0], S, 3))
        for k, x in enumerate(self._pin_qs(q)):
            pin.updateGeometryPlacements(pm, data, geom, gdata, x)
            for s, g in enumerate(st["moving"]):
                M = gdata.oMg[g]
                R[k, s], t[k, s] = M.rotation, M.translation
        return T[:3, :3] @ R, t @ T[:3, :3].T + T[:3, 3]

    def plane_gaps(self, model: Any, q: Any, point: NDArray[np.float64], normal: NDArray[np.float64],
                   placed: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
                   ) -> NDArray[np.float64]:
        """Signed distance (m, S) of each moving shape's lowest point along ``normal`` to the plane.

        ``placed`` is :meth:`placements` at ``q`` when already computed.
        """
        st = self._build()
        if "support" not in st:
            from .shapes import support_function

            objs = st["geom"].geometryObjects
            st["support"] = [support_function(objs[g].geometry, objs[g].name) for g in st["moving"]]
        R, t = self.placements(model, q) if placed is None else placed
        n = np.asarray(normal, dtype=float)
        W = np.einsum("msji,j->msi", R, n)  # the normal in each shape's frame
        out = t @ n - float(np.asarray(point, dtype=float) @ n)
        for s, h in enumerate(st["support"]):
            out[:, s] += h(W[:, s])
        return np.where(self.mounted(model, point, normal), np.inf, out)

    def mounted(self, model: Any, point: NDArray[np.float64], normal: NDArray[np.float64]) -> NDArray[np.bool_]:
        """The moving shapes (S,) whose distance to the plane no joint changes: the robot's mount.

        A shoulder turning about the normal of the table it stands on keeps its height: it
        sits on the table by construction, and is not checked against it (as the base).
        Found at poses spread over the joint ranges (the corners and 64 random poses).
        """
        st = self._build()
        key = (tuple(np.round(point, 12)), tuple(np.round(normal, 12)))
        cache = st.setdefault("mounted", {})
        if key not in cache:
            lo, hi = np.asarray(model.lower, dtype=float), np.asarray(model.upper, dtype=float)
            q = np.vstack([lo, hi, model.random_poses(64, np.random.default_rng(0))])
            cache[key] = np.zeros(len(st["moving"]), dtype=bool)  # while the gaps below are found
            g = self.plane_gaps(model, q, point, normal)
            cache[key] = np.ptp(g, axis=0) <= 1e-9
        return cache[key]

    def pair_distances(self, model: Any, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance (m, P) of each checked shape pair at each pose (coal's signed distance, m).

        At most ``-1e-6`` for a pair in contact or overlapping (as :meth:`penetration` counts
        contact as a collision), so that a negative value is exactly a collision.
        """
        st = self._build()
        pin, pm, data, geom, gdata = st["pin"], st["model"], st["data"], st["geom"], st["gdata"]
        q = self._columns(q)
        out = np.empty((q.shape[0], len(st["labels"])))
        for k, x in enumerate(self._pin_qs(q)):
            pin.computeDistances(pm, data, geom, gdata, x)
            out[k] = [r.min_distance for r in gdata.distanceResults]
        return np.where(out > 0, out, np.minimum(out, -_CONTACT))

    def pair_levers(self, model: Any, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """How fast (m per rad, or m per m) each pair's distance can change per joint, (P, n).

        A joint that moves both shapes of a pair (or neither) moves them rigidly together and
        leaves their distance; one that moves only one shape changes it at most by the speed
        of that shape's points (:meth:`shape_levers`). coal's distances move by a few
        1e-7 m even under a motion that keeps them (its GJK tolerance), within the micrometre
        by which a pose counts as free (:data:`~optdesign.cell.violations.FEASIBILITY_TOL`).
        """
        lev, moves = self.shape_levers(model, q)
        out = np.zeros((len(self._build()["pairs"]), lev.shape[1]))
        for k, (a, b) in enumerate(self._build()["pairs"]):
            out[k] = np.where(moves[a] & ~moves[b], lev[a], 0.0) + np.where(moves[b] & ~moves[a], lev[b], 0.0)
        return out

    def shape_levers(self, model: Any, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """The speed bound (G, n) of every shape's points per joint, and which joints move it (G, n).

        The speed of its bounding sphere's centre (finite differences of its placement, the
        largest over the poses ``q``) plus the sphere's radius (the frame turns at the
        joint's rate for a revolute joint); 0 for a joint that does not move it.
        """
        st = self._build()
        pin, pm, data, geom = st["pin"], st["model"], st["data"], st["geom"]
        objs = geom.geometryObjects
        centre, radius = [], []
        for o in objs:
            o.geometry.computeLocalAABB()
            centre.append(o.placement.act(np.asarray(o.geometry.aabb_center, dtype=float)))
            radius.append(float(o.geometry.aabb_radius))
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n, h = q.shape[1], 1e-6

        def centres(qk: NDArray[np.float64]) -> NDArray[np.float64]:
            pin.forwardKinematics(pm, data, self._pin_q(qk))
            return np.array([data.oMi[o.parentJoint].act(c) for o, c in zip(objs, centre)])

        speed = np.zeros((len(objs), n))
        for qk in q:
            c0 = centres(qk)
            for j in range(n):
                dq = np.zeros(n)
                dq[j] = h
                speed[:, j] = np.maximum(speed[:, j], np.linalg.norm(centres(qk + dq) - c0, axis=1) / h)
        moves = np.array([[st["jids"][j] in list(pm.supports[o.parentJoint]) for j in range(n)] for o in objs])
        turn = np.array([1.0 if t == "revolute" else 0.0 for t in model.joint_types])
        return np.where(moves, speed + np.array(radius)[:, None] * turn[None, :], 0.0), moves


#: Whether pairs are screened by bounding spheres before coal's query (off: every pair is
#: asked, the reference the screened check is compared with).
SCREEN = True
#: Pairs whose bounding spheres are less than this apart (m) go to coal's exact query.
SCREEN_SLACK = 1e-3


def _tf(coal: Any, M: Any) -> Any:
    return coal.Transform3s(np.asarray(M.rotation), np.asarray(M.translation))


def _joint_depths(model: Any) -> list[int]:
    depth = [0] * model.njoints
    for j in range(1, model.njoints):
        depth[j] = depth[model.parents[j]] + 1
    return depth


def _chain_gap(model: Any, depth: list[int], a: int, b: int) -> int:
    """Joints between bodies ``a`` and ``b`` when one is an ancestor of the other, else a large number."""
    lo, hi = (a, b) if depth[a] <= depth[b] else (b, a)
    steps, j = 0, hi
    while depth[j] > depth[lo]:
        j, steps = model.parents[j], steps + 1
    return steps if j == lo else 1 << 30


def _robot_urdf(robot_file: Path | None) -> Path | None:
    if robot_file is None:
        return None
    try:
        rel = tomllib.loads(robot_file.read_text()).get("robot", {}).get("urdf")
    except (OSError, tomllib.TOMLDecodeError, UnicodeDecodeError):
        return None
    return robot_file.parent / rel if isinstance(rel, str) and rel else None


def _package_dirs_key(val: Any, base: Path, where: str) -> tuple[Path, ...]:
    """``package_dirs = ["folder", ...]`` (relative to the robot file), each an existing folder."""
    if val is None:
        return ()
    if not isinstance(val, list) or not all(isinstance(v, str) and v for v in val):
        raise RobotFileError(f"{where}: 'package_dirs' must be a list of folder names; got {val!r}.")
    out = tuple(base / v for v in val)
    for d in out:
        if not d.is_dir():
            raise RobotFileError(f"{where}: the package_dirs folder {d} does not exist.")
    return out


def collision_from_table(tab: dict[str, Any], model: Any, where: str, robot_file: Path | None,
                         skip: int) -> UrdfCollision:
    """The :class:`UrdfCollision` a ``[constraints.self_collision]`` table asks for (checked)."""
    if not collision_available():
        raise RobotFileError(f"{where}: use_collision_geometry needs pinocchio and coal; install them with "
                             "pip install 'optdesign-calib[collision]'.")
    base = robot_file.parent if robot_file is not None else Path(".")
    paths: dict[str, Path | None] = {}
    for key in ("urdf", "srdf"):
        val = tab.get(key)
        if val is not None and (not isinstance(val, str) or not val):
            raise RobotFileError(f"{where}: '{key}' must be a file name (relative to the robot file).")
        paths[key] = base / val if isinstance(val, str) else None
    urdf = paths["urdf"] or _robot_urdf(robot_file)
    if urdf is None:
        raise RobotFileError(f"{where}: use_collision_geometry needs the URDF: give urdf = \"robot.urdf\" "
                             "in [constraints.self_collision] (the robot file's own URDF for kind = \"urdf\").")
    for key, p in (("urdf", urdf), ("srdf", paths["srdf"])):
        if p is not None and not p.is_file():
            raise RobotFileError(f"{where}: the {key} file {p} does not exist.")
    extra = _package_dirs_key(tab.get("package_dirs"), base, where)
    col = UrdfCollision(urdf=urdf, srdf=paths["srdf"], skip_adjacent=skip,
                        joint_names=tuple(model.joint_names), extra_dirs=extra)
    try:
        n = col.n_pairs
    except InvalidInputError as e:
        raise RobotFileError(f"{where}: {e}") from None
    except Exception as e:  # pinocchio's parser raises plain exceptions; one line for the user
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        missing = re.search(r"Mesh (\S+) could not be found", msg)
        if missing:
            raise RobotFileError(f"{where}: the collision mesh {missing.group(1)} of {urdf.name} is in none "
                                 "of package_dirs, the URDF's folder and its parents, example-robot-data; "
                                 "give the folder holding its package in package_dirs = [...] of "
                                 "[constraints.self_collision].") from None
        raise RobotFileError(f"{where}: pinocchio cannot read {urdf.name}: {msg}") from None
    if n == 0:
        raise RobotFileError(f"{where}: {urdf.name} has no pair of collision shapes left to check "
                             "(no <collision> elements, or all pairs skipped or disabled).")
    return col
