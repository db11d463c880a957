"""The arm as the cell sees it: its points, the segments between them, the end frame's rotation.

The points are the model's ``joint_positions`` (the base, the origin after each joint, the
flange, the marker), lifted to 3-D for planar chains (z = 0). Points that coincide at every
pose (a DH base and the first joint's origin, a marker on the flange) are merged, so that the
segments, one capsule each, have positive length; segments whose two ends never move (the
base column) are *fixed*: planes do not apply to them, and they count in self-collision and
line of sight only against moving segments.

An arm whose shoulder is offset from the first axis (a DH ``a1 != 0``: most industrial arms)
would join the mount to the shoulder by one slanted capsule turning with the first joint,
which touches the table the arm stands on at every pose. A *column* point is put between
them instead: the foot on the first axis of the first moving point. The base-column segment
is fixed (the column, along the axis), the column-shoulder one moves (the shoulder offset).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InvalidInputError

__all__ = ["Skeleton", "skeleton_of", "arm_points", "end_rotation", "symbolic_arm_points",
           "symbolic_end_rotation"]

_SAME = 1e-9  # m: points closer than this at every sampled pose are one point


def _serial_pass(full: Any, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``joint_positions`` of a serial chain and its end rotation in one pass over the ops.

    ``SerialModel.joint_positions`` runs the chain once per point (simple, for drawing);
    the cell checks thousands of poses, so each piece between two points is run once here
    with the same batched kinematics (:func:`optdesign.models.spatial.forward_batched`).
    """
    from ..models.spatial import forward_batched

    ops = full.ops
    joint_ops = [i for i, op in enumerate(ops) if op.joint >= 0]
    cuts = [joint_ops[0]] + [i + 1 for i in joint_ops] + [len(ops)]
    m = q.shape[0]
    T = np.zeros((m, 4, 4))
    T[:, 3, 3] = 1.0
    piece = T.copy()
    start, pts = 0, []
    for k, c in enumerate(cuts):
        piece[:, :3] = forward_batched(ops[start:c], q, None)
        T = piece.copy() if k == 0 else T @ piece
        pts.append(T[:, :3, 3])
        start = c
    if full.measurement == "position":
        pts.append(T[:, :3, :3] @ np.asarray(full.markers[0]) + T[:, :3, 3])
    return np.stack(pts, axis=1), T[:, :3, :3]


def _raw_points(model: Any, q: NDArray[np.float64]) -> NDArray[np.float64]:
    return _raw_points_and_rotation(model, q)[0]


def _raw_points_and_rotation(model: Any, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], Any]:
    full = getattr(model, "full", model)
    if hasattr(full, "ops") and hasattr(full, "measurement"):
        qq = np.atleast_2d(np.asarray(q, dtype=float))
        if qq.shape[1] == full.n_joints and any(op.joint >= 0 for op in full.ops):
            return _serial_pass(full, qq)
    return _hook_points(model, q), None


def _hook_points(model: Any, q: NDArray[np.float64]) -> NDArray[np.float64]:
    hook = getattr(model, "joint_positions", None)
    if hook is None:
        raise InvalidInputError(f"Robot {model.name!r} has no arm points (joint_positions); "
                                "a measuring cell needs them.")
    P = np.asarray(hook(q), dtype=float)
    if P.shape[-1] == 2:
        P = np.concatenate([P, np.zeros(P.shape[:-1] + (1,))], axis=-1)
    return P


def _point_names(model: Any, k: int) -> list[str]:
    full = getattr(model, "full", model)
    if hasattr(full, "link_lengths"):  # planar: the base, the origin of joints 2..n, the tip
        names = ["base"] + list(model.joint_names[1:]) + ["tip"]
    else:
        names = ["base"] + list(model.joint_names) + ["flange", "marker"]
    names += [f"point {i + 1}" for i in range(len(names), k)]
    return names[:k]


@dataclass(frozen=True, eq=False)
class Skeleton:
    """Which of a model's ``joint_positions`` points the capsules join.

    Attributes
    ----------
    keep : ndarray of int (K,)
        Indices of the kept points; the last one is the measured point.
    names : tuple of str (K,)
        A name per kept point (``base``, a joint name, ``flange``, ``marker``).
    fixed_points : ndarray of bool (K,)
        Points that do not move with the joints.
    max_lengths : ndarray (K - 1,)
        Largest length of each segment over the joint ranges (constant for revolute links).
    n_raw : int
        Number of points ``joint_positions`` returns (checked on every use).
    column : ndarray (3,) or None
        The column point (base frame, fixed), inserted before kept point ``column_at``;
        ``names``, ``fixed_points`` and ``max_lengths`` count it.
    """

    keep: NDArray[np.int64]
    names: tuple[str, ...]
    fixed_points: NDArray[np.bool_]
    max_lengths: NDArray[np.float64]
    n_raw: int
    n_joints: int
    column: NDArray[np.float64] | None = None
    column_at: int = -1

    @property
    def n_segments(self) -> int:
        """Number of segments (capsules)."""
        return len(self.names) - 1

    def with_column(self, P: NDArray[np.float64]) -> NDArray[np.float64]:
        """The kept points ``P`` (m, K, 3) with the column point inserted (when there is one)."""
        if self.column is None:
            return P
        col = np.broadcast_to(self.column, (P.shape[0], 1, 3))
        return np.concatenate([P[:, :self.column_at], col, P[:, self.column_at:]], axis=1)

    @property
    def moving(self) -> NDArray[np.bool_]:
        """Segments with at least one moving end, (K - 1,)."""
        return ~(self.fixed_points[:-1] & self.fixed_points[1:])

    def segment_names(self) -> list[str]:
        """``"a-b"`` for each segment, by the names of its end points."""
        return [f"{a}-{b}" for a, b in zip(self.names[:-1], self.names[1:])]


def skeleton_of(model: Any, n_samples: int = 64, seed: int = 0) -> Skeleton:
    """The :class:`Skeleton` of ``model``, found from poses spread over its joint ranges.

    The sample holds random poses plus the all-lower and all-upper corners; a prismatic
    segment's length is linear in its joint, so its extremes are at such corners.
    """
    rng = np.random.default_rng(seed)
    lo, hi = np.asarray(model.lower, float), np.asarray(model.upper, float)
    q = np.vstack([lo, hi, rng.uniform(lo, hi, size=(n_samples, lo.size))])
    P = _raw_points(model, q)
    k = P.shape[1]
    names = _point_names(model, k)
    # Merge each run of coincident consecutive points into its last point, so the measured
    # point (the last) always stays.
    keep = [i for i in range(k - 1)
            if np.max(np.linalg.norm(P[:, i + 1] - P[:, i], axis=-1)) > _SAME] + [k - 1]
    keep_arr = np.asarray(keep, dtype=int)
    Pk = P[:, keep_arr]
    kept_names = [names[i] for i in keep]
    column, at = _column(model, q, Pk, keep_arr)
    if column is not None:
        Pk = np.concatenate([Pk[:, :at], np.broadcast_to(column, (Pk.shape[0], 1, 3)), Pk[:, at:]], axis=1)
        kept_names.insert(at, "column")
    fixed = np.max(np.linalg.norm(Pk - Pk[:1], axis=-1), axis=0) <= _SAME
    lengths = np.linalg.norm(np.diff(Pk, axis=1), axis=-1)
    return Skeleton(keep=keep_arr, names=tuple(kept_names), fixed_points=fixed,
                    max_lengths=lengths.max(axis=0), n_raw=k, n_joints=lo.size, column=column, column_at=at)


def _column(model: Any, q: NDArray[np.float64], Pk: NDArray[np.float64],
            keep: NDArray[np.int64]) -> tuple[NDArray[np.float64] | None, int]:
    """The column point and where it goes among the kept points ``Pk`` (m, K, 3), or (None, -1).

    When the first moving point is moved by the first joint alone (the shoulder), the
    first axis is found from three points of its circle; the column is that point's foot on
    the axis, when it is off the axis and away from the last fixed point (which, fixed under
    the first joint, is on it).
    """
    if model.n_joints < 1 or model.joint_types[0] != "revolute":
        return None, -1
    fixed = np.max(np.linalg.norm(Pk - Pk[:1], axis=-1), axis=0) <= _SAME
    moving = np.flatnonzero(~fixed)
    if moving.size == 0 or moving[0] == 0:
        return None, -1
    at = int(moving[0])
    lo, hi = float(model.lower[0]), float(model.upper[0])
    base = np.asarray(q[0], dtype=float)
    others = q.copy()
    others[:, 0] = base[0]
    if np.ptp(np.asarray(_raw_points(model, others))[:, int(keep[at])], axis=0).max() > _SAME:
        return None, -1  # the other joints move it too: no fixed foot on the first axis
    turns = np.repeat(base[None, :], 3, axis=0)
    turns[:, 0] = lo + (hi - lo) * np.array([0.2, 0.5, 0.8])
    A, B, C = np.asarray(_raw_points(model, turns))[:, int(keep[at])]
    axis = np.cross(B - A, C - B)
    if np.linalg.norm(axis) < 1e-9:
        return None, -1
    u = axis / np.linalg.norm(axis)
    f = Pk[0, at - 1]
    foot = f + ((A - f) @ u) * u
    if np.linalg.norm(foot - f) <= 1e-6 or np.linalg.norm(A - foot) <= 1e-6:
        return None, -1
    return foot, at


def arm_points(model: Any, q: NDArray[np.float64], skel: Skeleton) -> tuple[NDArray[np.float64], Any]:
    """The kept points (m, K, 3) of the arm at poses ``q`` (m, n), and the end rotations
    (m, 3, 3) when they came for free (serial chains), else None."""
    P, R = _raw_points_and_rotation(model, q)
    if P.shape[1] != skel.n_raw or model.n_joints != skel.n_joints:
        raise InvalidInputError(f"The measuring cell was built for another robot than {model.name!r} "
                                f"({skel.n_raw} arm points expected, got {P.shape[1]}).")
    return skel.with_column(P[:, skel.keep]), R


def end_rotation(model: Any, q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotations (m, 3, 3) of the frame at the end of the chain (flange, or tool for pose robots)."""
    full = getattr(model, "full", model)
    if hasattr(full, "flange"):
        return full.flange(q)[:, :3, :3]
    if hasattr(full, "link_lengths"):  # planar chain: a rotation about z by the sum of the joints
        th = np.sum(np.atleast_2d(q), axis=1)
        R = np.zeros((th.size, 3, 3))
        c, s = np.cos(th), np.sin(th)
        R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
        return R
    raise InvalidInputError(f"Robot {model.name!r} has no end frame; max_incidence_deg needs one.")


def has_end_rotation(model: Any) -> bool:
    """Whether :func:`end_rotation` works for ``model``."""
    full = getattr(model, "full", model)
    return hasattr(full, "flange") or hasattr(full, "link_lengths")


# -- CasADi forms ------------------------------------------------------------------------------------
def symbolic_arm_points(model: Any, q: Any, skel: Skeleton) -> list[Any]:
    """The kept points as a list of CasADi (3, 1) columns of one symbolic pose ``q``."""
    import casadi as ca

    hook = getattr(model, "symbolic_joint_positions", None)
    if hook is None:
        raise InvalidInputError(f"Robot {model.name!r} has no symbolic arm points "
                                "(symbolic_joint_positions); the NLP cannot carry its cell.")
    P = hook(q)
    if P.size1() == 2:
        P = ca.vertcat(P, ca.DM.zeros(1, P.size2()))
    if P.size2() != skel.n_raw:
        raise InvalidInputError(f"The measuring cell was built for another robot than {model.name!r}.")
    pts = [P[:, int(i)] for i in skel.keep]
    if skel.column is not None:
        pts.insert(skel.column_at, ca.DM(skel.column))
    return pts


def symbolic_end_rotation(model: Any, q: Any) -> Any:
    """CasADi (3, 3) rotation of the end frame of one symbolic pose ``q``."""
    import casadi as ca

    full = getattr(model, "full", model)
    if hasattr(full, "ops"):
        from ..models.spatial import casadi_backend, forward

        qs = [q[i] for i in range(full.n_joints)]
        return forward(full.ops, qs, None, casadi_backend())[:3, :3]
    th = ca.sum1(q)
    c, s = ca.cos(th), ca.sin(th)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))
