"""Self-collision on a URDF's collision shapes, with pinocchio and coal (optional extra).

``[constraints.self_collision] use_collision_geometry = true`` checks every pair of the
URDF's ``<collision>`` shapes, except pairs on the same body or on bodies at most
``skip_adjacent`` joints apart along the tree, and the pairs an SRDF disables. The amount of
a violation is the deepest penetration (coal's signed distance), at least 1 micrometre for
a pair in contact. Install with ``pip install 'optdesign-calib[collision]'``.
"""

from __future__ import annotations

import importlib.util
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidInputError, RobotFileError

__all__ = ["UrdfCollision", "collision_from_table", "collision_available"]

_CONTACT = 1e-6  # m: the amount reported for shapes in contact without a measurable depth


def collision_available() -> bool:
    """Whether pinocchio and coal can be imported (without importing them)."""
    return all(importlib.util.find_spec(m) is not None for m in ("pinocchio", "coal"))


@dataclass(frozen=True, eq=False)
class UrdfCollision:
    """The collision shapes of a URDF, checked pose by pose with pinocchio.

    Attributes
    ----------
    urdf : Path
    srdf : Path or None
    skip_adjacent : int
    joint_names : tuple of str
        The robot's joints, in the order of the columns of a pose (mapped by name).
    """

    urdf: Path
    srdf: Path | None
    skip_adjacent: int
    joint_names: tuple[str, ...]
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
                                     package_dirs=[str(self.urdf.parent)])
        geom.addAllCollisionPairs()
        if self.srdf is not None:
            try:
                pin.removeCollisionPairs(model, geom, str(self.srdf))
            except Exception as e:  # its parser's plain exception, under the SRDF's own name
                msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
                raise InvalidInputError(f"pinocchio cannot read the SRDF {self.srdf.name}: {msg}") from None
        depth = _joint_depths(model)
        for cp in list(geom.collisionPairs):
            a = geom.geometryObjects[cp.first].parentJoint
            b = geom.geometryObjects[cp.second].parentJoint
            if _chain_gap(model, depth, a, b) <= self.skip_adjacent:
                geom.removeCollisionPair(cp)
        cols = []
        for name in self.joint_names:
            if not model.existJointName(name):
                raise InvalidInputError(f"The collision URDF {self.urdf.name} has no joint {name!r}.")
            jm = model.joints[model.getJointId(name)]
            cols.append((jm.idx_q, jm.nq))
        labels = tuple(f"{geom.geometryObjects[cp.first].name} and {geom.geometryObjects[cp.second].name}"
                       for cp in geom.collisionPairs)
        self._state.update(pin=pin, model=model, data=model.createData(), geom=geom,
                           gdata=pin.GeometryData(geom), cols=cols, neutral=pin.neutral(model),
                           labels=labels)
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
        """Deepest penetration (m,) over the checked pairs, the pair's index, the pair labels."""
        st = self._build()
        pin, pm, data, geom, gdata = st["pin"], st["model"], st["data"], st["geom"], st["gdata"]
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if q.shape[1] != len(self.joint_names):
            raise InvalidInputError(f"Poses for the collision check need {len(self.joint_names)} columns; "
                                    f"got {q.shape[1]}.")
        amount = np.zeros(q.shape[0])
        which = np.full(q.shape[0], -1)
        for k, x in enumerate(self._pin_qs(q)):
            if not pin.computeCollisions(pm, data, geom, gdata, x, False):
                continue
            pin.computeDistances(pm, data, geom, gdata, x)
            depth = np.array([-r.min_distance for r in gdata.distanceResults])
            hit = np.array([r.isCollision() for r in gdata.collisionResults])
            depth = np.where(hit, np.maximum(depth, _CONTACT), depth)
            j = int(np.argmax(depth))
            amount[k], which[k] = max(depth[j], _CONTACT), j
        return amount, which, st["labels"]


    def pair_distances(self, model: Any, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Distance (m, P) of each checked shape pair at each pose (coal's signed distance, m).

        At most ``-1e-6`` for a pair in contact or overlapping (as :meth:`penetration` counts
        contact as a collision), so that a negative value is exactly a collision.
        """
        st = self._build()
        pin, pm, data, geom, gdata = st["pin"], st["model"], st["data"], st["geom"], st["gdata"]
        q = np.atleast_2d(np.asarray(q, dtype=float))
        out = np.empty((q.shape[0], len(st["labels"])))
        for k, x in enumerate(self._pin_qs(q)):
            pin.computeDistances(pm, data, geom, gdata, x)
            out[k] = [r.min_distance for r in gdata.distanceResults]
        return np.where(out > 0, out, np.minimum(out, -_CONTACT))

    # long: finite differences of every shape's placement, per joint, over the sampled poses
    def pair_levers(self, model: Any, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """How fast (m per rad, or m per m) each pair's distance can change per joint, (P, n).

        A joint that moves both shapes of a pair (or neither) moves them rigidly together and
        leaves their distance; one that moves only one shape changes it at most by the speed
        of that shape's points: the speed of its bounding sphere's centre (finite differences
        of its placement, the largest over the poses ``q``) plus the sphere's radius (the
        frame turns at the joint's rate for a revolute joint). coal's distances move by a few
        1e-7 m even under a motion that keeps them (its GJK tolerance), within the micrometre
        by which a pose counts as free (:data:`~optdesign.cell.violations.FEASIBILITY_TOL`).
        """
        st = self._build()
        pin, pm, data, geom, gdata = st["pin"], st["model"], st["data"], st["geom"], st["gdata"]
        jid = [pm.getJointId(name) for name in self.joint_names]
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
        moves = np.array([[jid[j] in list(pm.supports[o.parentJoint]) for j in range(n)] for o in objs])
        turn = np.array([1.0 if t == "revolute" else 0.0 for t in model.joint_types])
        shape_lev = np.where(moves, speed + np.array(radius)[:, None] * turn[None, :], 0.0)
        out = np.zeros((len(geom.collisionPairs), n))
        for k, cp in enumerate(geom.collisionPairs):
            a, b = cp.first, cp.second
            out[k] = np.where(moves[a] & ~moves[b], shape_lev[a], 0.0) + np.where(moves[b] & ~moves[a],
                                                                                 shape_lev[b], 0.0)
        return out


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
    col = UrdfCollision(urdf=urdf, srdf=paths["srdf"], skip_adjacent=skip,
                        joint_names=tuple(model.joint_names))
    try:
        n = col.n_pairs
    except InvalidInputError as e:
        raise RobotFileError(f"{where}: {e}") from None
    except Exception as e:  # pinocchio's parser raises plain exceptions; one line for the user
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise RobotFileError(f"{where}: pinocchio cannot read {urdf.name}: {msg}") from None
    if n == 0:
        raise RobotFileError(f"{where}: {urdf.name} has no pair of collision shapes left to check "
                             "(no <collision> elements, or all pairs skipped or disabled).")
    return col
