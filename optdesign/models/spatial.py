"""General serial chains in 3-D: one kinematic definition for numpy and CasADi.

A chain is a list of elementary :class:`Op` s: a fixed transform, or a rotation
about / translation along a constant unit axis by ``offset + q_j + delta_k``
(``q_j`` a joint variable, ``delta_k`` a geometric error parameter, each
optional). DH, modified DH and URDF chains, the base frame and the tool are all
written as such lists (see :mod:`optdesign.models.dh`, :mod:`optdesign.models.urdf`).

The forward kinematics :func:`forward` is written once over a tiny backend
(``cos``, ``sin``, a scalar-broadcast and the constant matrices); the numpy
backend evaluates it batched over poses ((m, 4, 4) transforms, a loop over the
ops only), the CasADi backend for one symbolic pose.

Jacobian (analytic, screw form). At the nominal robot every parameterised op
is a pure rotation about, or translation along, its own axis, and a small
change ``delta`` of it is the unit twist of that axis, applied in the frame
just after the op (the op commutes with a motion along its own axis). In the
world frame that twist has direction ``a_w = R a`` through the point
``o = p`` (``R, p`` the frame after the op), so a measured point ``x`` moves by
``a_w x (x - o)`` (rotation) or ``a_w`` (translation) and the orientation by
``a_w`` (rotation) or 0. The columns are computed for all poses at once.

Measurements
------------
``"position"``: the 3-D position of k markers, points fixed in the flange frame
(the frame at the end of the chain); rows ``x1, y1, z1, x2, ...`` (``x, y, z``
for one marker), metres. Tool parameters: ``tool_dx, tool_dy, tool_dz`` (one
marker) or ``tool<j>_dx, ...`` (several), a translation of each marker along
the flange axes.

``"pose"``: the position of the tool frame (flange frame times the nominal
tool transform) and its orientation error, rows ``x, y, z, rx, ry, rz``.
The orientation error is the rotation vector ``phi`` with
``R(q, params) = exp([phi]) R(q, nominal)``: a small rotation expressed in the
world (measurement) frame, radians. Tool parameters: ``tool_dx, tool_dy,
tool_dz, tool_drx, tool_dry, tool_drz``, a small displacement of the tool frame
in the tool frame (translations first, then rotations about x, y, z: to first
order, which is all the Jacobian uses, the twist ``(dx, dy, dz, drx, dry, drz)``
of that frame, pinocchio's ``exp6`` convention).

Base parameters ``base_dx, ..., base_drz``: the same small displacement of the
robot's base frame, expressed in the base frame (after the nominal base
transform).

Parameter scales: lengths 1; every angle the same characteristic lever arm
``angle_scale_m``, by default the reach bound of the chain (the sum of the
lengths of all its constant translations, plus the farthest marker or the tool
offset), which is positive and does not depend on a pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from .. import limits
from .._validation import readonly
from ..errors import InvalidInputError, RobotFileError
from .base import KinematicModel, check_limits
from .chain_ops import (  # noqa: F401 - re-exported: the names stay importable from here
    NUMPY, Op, _EYE4, _TWIST_SUFFIXES, _nominal_matrix, _rmul, casadi_backend, forward,
    forward_batched, frame_ops, op_matrix, perturbation_ops, rot_matrix, rotvec_from_matrix,
    rpy_matrix, trans_matrix,
)
from .measurement import Measurement

__all__ = ["Op", "SerialModel", "forward", "rot_matrix", "trans_matrix", "rpy_matrix",
           "frame_ops", "perturbation_ops", "rotvec_from_matrix", "NUMPY", "casadi_backend"]

# -- the model ------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SerialModel(KinematicModel):
    """A serial chain of elementary ops with a position or pose measurement.

    Built by :func:`optdesign.models.dh.dh_model`, :func:`~optdesign.models.dh.mdh_model`
    or :func:`optdesign.models.urdf.urdf_model`; see the module docstring for the
    measurement, orientation error and parameter conventions.

    Parameters
    ----------
    ops : sequence of Op
        The chain, base to flange (tool ops included for pose measurement).
    joint_names, joint_types : tuple of str
    lower, upper : array (n,)
        Joint limits (rad for revolute, m for prismatic).
    param_names, param_kinds : tuple of str
        One per parameter index used by the ops, then the marker parameters.
    measurement : {"position", "pose"}
    markers : array (k, 3)
        Marker points in the flange frame (position measurement).
    marker_params : bool
        Whether each marker has 3 translation parameters (the last 3k parameters).
    noise_std : array (r,)
        Std of each measured row (m for positions, rad for orientations).
    angle_scale_m : float
        Lever arm of every angle parameter (m), > 0.
    name, description : str
    noise : TrackerNoise, optional
        Pose-dependent noise of the position rows (:mod:`optdesign.models.noise`); None: the
        constant ``noise_std``.
    """

    ops: tuple[Op, ...] = field(repr=False)
    joint_names: tuple[str, ...]
    joint_types: tuple[str, ...]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    param_names: tuple[str, ...]
    param_kinds: tuple[str, ...]
    measurement: str
    markers: NDArray[np.float64]
    marker_params: bool
    noise_std: NDArray[np.float64]
    angle_scale_m: float
    name: str = "serial"
    description: str = ""
    noise: Any = None
    _cache: dict[str, Any] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        where = f"robot {self.name!r}"
        n = len(self.joint_names)
        if len(self.joint_types) != n:
            raise RobotFileError(f"{where}: {n} joints but {len(self.joint_types)} joint types.")
        if len(set(self.joint_names)) != n:
            raise RobotFileError(f"{where}: joint names must be distinct; got {list(self.joint_names)}.")
        limits.check_limit(n, "MAX_JOINTS", "the number of joints", where)  # before any work on them
        lo, hi = check_limits(self.lower, self.upper, tuple(self.joint_names), tuple(self.joint_types), where)
        if self.measurement not in ("position", "pose"):
            raise RobotFileError(f"{where}: measurement kind must be 'position' or 'pose'; "
                                 f"got {self.measurement!r}.")
        mk = np.asarray(self.markers, dtype=float).reshape(-1, 3)
        if self.measurement == "position" and mk.shape[0] < 1:
            raise RobotFileError(f"{where}: a position measurement needs at least one marker.")
        if self.measurement == "pose":
            mk = np.zeros((1, 3))
        if not np.all(np.isfinite(mk)):
            raise RobotFileError(f"{where}: marker positions must be finite numbers.")
        r = 6 if self.measurement == "pose" else 3 * mk.shape[0]
        sig = np.asarray(self.noise_std, dtype=float).reshape(-1)
        if sig.size != r or not np.all(np.isfinite(sig)) or np.any(sig <= 0):
            raise RobotFileError(f"{where}: noise std must be {r} finite numbers > 0; got {sig.tolist()}.")
        _check_scale(self.ops, mk, sig, where)
        p = len(self.param_names)
        if len(self.param_kinds) != p or len(set(self.param_names)) != p:
            raise RobotFileError(f"{where}: parameter names must be distinct, one kind each.")
        scale = float(self.angle_scale_m)
        if not np.isfinite(scale) or scale <= 0:
            raise RobotFileError(f"{where}: angle_scale_m must be a finite number > 0; got {scale!r}.")
        set_(self, "ops", tuple(self.ops))
        set_(self, "lower", readonly(lo))
        set_(self, "upper", readonly(hi))
        set_(self, "markers", readonly(mk))
        set_(self, "noise_std", readonly(sig))
        set_(self, "angle_scale_m", scale)
        set_(self, "joint_names", tuple(self.joint_names))
        set_(self, "joint_types", tuple(self.joint_types))
        set_(self, "param_names", tuple(self.param_names))
        set_(self, "param_kinds", tuple(self.param_kinds))
        set_(self, "param_scales",
             readonly(np.where(np.array(self.param_kinds) == "angle", scale, 1.0)))
        ns = 0 if self.noise is None else self.noise.n_station_params
        if ns and self.measurement != "position":
            raise RobotFileError(f"{where}: several tracker stations need a position measurement.")
        set_(self, "_n_station_params", ns)
        set_(self, "_n_chain_params", p - (3 * mk.shape[0] if self.marker_params else 0) - ns)
        if self.measurement == "pose":
            meas: tuple[str, ...] = ("x", "y", "z", "rx", "ry", "rz")
        elif mk.shape[0] == 1:
            meas = ("x", "y", "z")
        else:
            meas = tuple(f"{c}{j + 1}" for j in range(mk.shape[0]) for c in "xyz")
        set_(self, "meas_names", meas)

    param_scales: NDArray[np.float64] = field(init=False, repr=False)
    meas_names: tuple[str, ...] = field(init=False, repr=False)
    _n_chain_params: int = field(init=False, repr=False)
    _n_station_params: int = field(init=False, repr=False)

    def __getstate__(self) -> dict[str, Any]:
        # The cached CasADi function is rebuilt on demand; models pickle without it (multiprocessing).
        state = dict(self.__dict__)
        state["_cache"] = {}
        return state

    # -- kinematics --------------------------------------------------------------------------------
    def _q(self, q: Any) -> NDArray[np.float64]:
        q = np.asarray(q, dtype=float)
        if q.ndim == 1:
            q = q[None, :] if self.n_joints != 1 or q.size == 1 else q[:, None]
        if q.ndim != 2 or q.shape[1] != self.n_joints:
            raise InvalidInputError(f"Poses for robot {self.name!r} must be an (m, {self.n_joints}) "
                                    f"array; got shape {q.shape}.")
        return q

    def _params(self, params: Any) -> NDArray[np.float64]:
        p = np.zeros(self.n_params) if params is None else np.asarray(params, dtype=float).reshape(-1)
        if p.size != self.n_params:
            raise InvalidInputError(f"Robot {self.name!r} has {self.n_params} parameters; "
                                    f"got {p.size} values.")
        return p

    def flange(self, q: Any, params: Any = None) -> NDArray[np.float64]:
        """Transforms (m, 4, 4) of the end of the chain (the tool frame for pose measurement)."""
        q = self._q(q)
        p = self._params(params)
        T34 = forward_batched(self.ops, q, p[:self._n_chain_params])
        T = np.zeros((q.shape[0], 4, 4))
        T[:, :3] = T34
        T[:, 3, 3] = 1.0
        return T

    def joint_positions(self, q: Any) -> NDArray[np.float64]:
        """Points (m, k, 3) of the nominal arm at poses q: the base, each joint, the flange, the marker.

        For drawing the poses as arm silhouettes (:func:`optdesign.plot.plot_poses`).
        """
        q = self._q(q)
        joint_ops = [i for i, op in enumerate(self.ops) if op.joint >= 0]
        cuts = [joint_ops[0]] + [i + 1 for i in joint_ops] + [len(self.ops)]
        pts = [forward_batched(self.ops[:c], q, None)[:, :, 3] for c in cuts]
        if self.measurement == "position":
            pts.append(self.measure(q)[:, :3])
        return np.stack(pts, axis=1)

    def symbolic_joint_positions(self, q: Any) -> Any:
        """CasADi form of :meth:`joint_positions` for one symbolic pose ``q`` (n, 1): SX (3, k).

        One column per point, in the same order (for the smooth cell constraints of the NLP).
        """
        B = casadi_backend()
        qs = [q[i] for i in range(self.n_joints)]
        joint_ops = [i for i, op in enumerate(self.ops) if op.joint >= 0]
        cuts = [joint_ops[0]] + [i + 1 for i in joint_ops] + [len(self.ops)]
        T, start, cols = B.const(_EYE4), 0, []
        for c in cuts:  # one pass: each piece of the chain multiplied once
            T = T @ forward(self.ops[start:c], qs, None, B)
            start = c
            cols.append(T[:3, 3])
        if self.measurement == "position":
            cols.append(T[:3, :3] @ B.const(self.markers[0].reshape(3, 1)) + T[:3, 3])
        return B.ca.horzcat(*cols)

    def _marker_points(self, p: NDArray[np.float64]) -> NDArray[np.float64]:
        mk = np.array(self.markers)
        if self.marker_params:
            nc = self._n_chain_params
            mk = mk + p[nc:nc + mk.size].reshape(-1, 3)
        return mk

    def measure(self, q: NDArray[np.float64], params: NDArray[np.float64] | None = None,
                stations: Any = None) -> NDArray[np.float64]:
        """Noise-free measurement (m, r); ``stations`` (0-based, one per pose) names the tracker
        station each pose is seen from when several stations have frame parameters (default the nearest)."""
        q = self._q(q)
        p = self._params(params)
        T = self.flange(q, p)
        if self.measurement == "pose":
            T0 = T if params is None else self.flange(q, None)
            dR = T[:, :3, :3] @ np.swapaxes(T0[:, :3, :3], 1, 2)
            return np.concatenate([T[:, :3, 3], rotvec_from_matrix(dR)], axis=1)
        pts = np.einsum("mij,kj->mki", T[:, :3, :3], self._marker_points(p)) + T[:, None, :3, 3]
        if self._n_station_params:
            nominal = pts if params is None else self.measure(q).reshape(pts.shape)
            pts = self.noise.station_errors(pts, nominal, p[-self._n_station_params:], stations)
        return pts.reshape(q.shape[0], -1)

    def jacobian(self, q: NDArray[np.float64], stations: Any = None) -> NDArray[np.float64]:
        """Jacobian (m, r, p) at the nominal robot; ``stations`` as for :meth:`measure`."""
        q = self._q(q)
        m = q.shape[0]
        out = np.empty((m, self.n_meas, self.n_params))
        chunk = 8192  # keeps the per-parameter frames of one chunk in cache
        for s in range(0, m, chunk):
            out[s:s + chunk] = self._jacobian_chunk(q[s:s + chunk])
        if self._n_station_params:
            out[:, :, -self._n_station_params:] = self.noise.station_columns(
                self.measure(q).reshape(m, -1, 3), stations)
        return out

    def _jacobian_schedule(self) -> tuple[list[tuple[Any, ...]], NDArray[np.float64], NDArray[np.bool_]]:
        """The pose-independent part of :meth:`_jacobian_chunk`, computed once per model.

        Steps ``("joint", C, op)`` (apply the accumulated constant C, then the joint op) and
        ``("flush", idx, A, O)`` (map the pending parameter axes A (3, k) and origins O
        (4, k), given relative to the current frame, to the world); the final constant C;
        which parameters are rotations. Building these per call (small stacks, ``np.r_``)
        was about half the cost of a Jacobian of a few poses.
        """
        cached = self.__dict__.get("_jac_schedule")
        if cached is not None:
            return cached
        nc = self._n_chain_params
        steps: list[tuple[Any, ...]] = []
        C = np.eye(4)
        is_rot = np.zeros(nc, dtype=bool)
        pending: list[tuple[int, NDArray[np.float64], NDArray[np.float64]]] = []

        def flush() -> None:
            if not pending:
                return
            idx = np.array([k for k, _, _ in pending])
            A = np.stack([a for _, a, _ in pending], axis=1)                   # (3, k)
            O = np.stack([np.r_[o, 1.0] for _, _, o in pending], axis=1)       # (4, k)
            steps.append(("flush", idx, A, O))
            pending.clear()

        for op in self.ops:
            if op.varies:
                flush()
                steps.append(("joint", C, op))
                C = np.eye(4)
                if op.param >= 0:
                    pending.append((op.param, op.axis, np.zeros(3)))
            else:
                C = C @ _nominal_matrix(op)
                if op.param >= 0:
                    pending.append((op.param, C[:3, :3] @ op.axis, C[:3, 3].copy()))
            if op.param >= 0:
                is_rot[op.param] = op.kind == "rot"
        flush()
        out = (steps, C, is_rot)
        object.__setattr__(self, "_jac_schedule", out)
        return out

    def _jacobian_chunk(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        m = q.shape[0]
        cols = list(q.T)
        nc = self._n_chain_params
        # One pass. Only the top 3 rows of the batched frame T (m, 3, 4) are kept; T changes
        # only at joint ops, constant ops accumulate into C, and the frame after each
        # parameterised op is T @ C. Right-multiplying by a constant is one (3m, 4) @ (4, 4)
        # product, much faster than a batched matmul of 4x4 blocks. All pose-independent
        # work is in the cached schedule.
        steps, C, is_rot = self._jacobian_schedule()
        T: NDArray[np.float64] | None = None
        axes = np.zeros((nc, 3, m))
        origins = np.zeros((nc, 3, m))
        for step in steps:
            if step[0] == "joint":
                _, Cj, op = step
                T = _rmul(np.broadcast_to(Cj[:3], (m, 3, 4)) if T is None else _rmul(T, Cj), op,
                          op.offset + op.joint_scale * cols[op.joint])
                continue
            _, idx, A, O = step
            if T is None:
                axes[idx] = A.T[:, :, None]
                origins[idx] = O[:3].T[:, :, None]
            else:
                T2 = T.reshape(-1, 4)
                axes[idx] = np.transpose((T2[:, :3] @ A).reshape(m, 3, -1), (2, 1, 0))
                origins[idx] = np.transpose((T2 @ O).reshape(m, 3, -1), (2, 1, 0))
        Tend = np.broadcast_to(C[:3], (m, 3, 4)) if T is None else _rmul(T, C)
        rot = np.flatnonzero(is_rot)
        a_r = axes[rot]
        if self.measurement == "pose":
            points = [Tend[:, :, 3].T]
        else:
            points = [(Tend[:, :, :3] @ mk + Tend[:, :, 3]).T for mk in np.array(self.markers)]
        Jt = np.zeros((self.n_params, self.n_meas, m))  # (p, r, m): every write is contiguous in m
        for j, x in enumerate(points):
            rows = slice(3 * j, 3 * j + 3)
            Jt[:nc, rows] = axes  # translations; rotations are overwritten below
            d = x[None] - origins[rot]
            Jt[rot, 3 * j] = a_r[:, 1] * d[:, 2] - a_r[:, 2] * d[:, 1]
            Jt[rot, 3 * j + 1] = a_r[:, 2] * d[:, 0] - a_r[:, 0] * d[:, 2]
            Jt[rot, 3 * j + 2] = a_r[:, 0] * d[:, 1] - a_r[:, 1] * d[:, 0]
            if self.marker_params:
                Jt[nc + 3 * j:nc + 3 * j + 3, rows] = np.transpose(Tend[:, :, :3], (2, 1, 0))
        if self.measurement == "pose":
            Jt[rot, 3:] = a_r
        return np.transpose(Jt, (2, 1, 0))
    # -- CasADi ------------------------------------------------------------------------------------
    def symbolic_measure(self, q: Any, params: Any) -> Any:
        """The measurement (r, 1) as a CasADi expression of a pose ``q`` (n, 1) and parameters (p, 1).

        The orientation rows are ``vee((dR - dR^T) / 2)`` with ``dR = R(q, params) R(q, 0)^T``,
        which equals the rotation vector of :meth:`measure` to first order in the parameters
        (so their Jacobians at the nominal robot agree).
        """
        ca = casadi_backend().ca
        B = casadi_backend()
        qs = [q[i] for i in range(self.n_joints)]
        ps = [params[k] for k in range(self.n_params)]
        T = forward(self.ops, qs, ps[:self._n_chain_params], B)
        if self.measurement == "pose":
            T0 = forward(self.ops, qs, None, B)
            dR = T[:3, :3] @ T0[:3, :3].T
            rv = ca.vertcat(dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]) / 2
            return ca.vertcat(T[:3, 3], rv)
        rows = []
        for j in range(self.markers.shape[0]):
            v = ca.DM(self.markers[j].reshape(3, 1))
            if self.marker_params:
                v = v + ca.vertcat(*ps[self._n_chain_params + 3 * j:self._n_chain_params + 3 * j + 3])
            rows.append(T[:3, :3] @ v + T[:3, 3])
        if self._n_station_params:
            rows = self.noise.symbolic_station_errors(rows, ps[-self._n_station_params:])
        return ca.vertcat(*rows)

    def symbolic_nominal_measure(self, q: Any) -> Any:
        """The nominal measurement (r, 1) of one symbolic pose (the points a noise model sees)."""
        ca = casadi_backend().ca
        return self.symbolic_measure(q, ca.SX.zeros(self.n_params))

    def _symbolic_jacobian_function(self) -> Any:
        fn = self._cache.get("sym_jac")
        if fn is None:
            ca = casadi_backend().ca
            qs = ca.SX.sym("q", self.n_joints)
            ps = ca.SX.sym("p", self.n_params)
            J = ca.jacobian(self.symbolic_measure(qs, ps), ps)
            J = ca.substitute(J, ps, ca.DM.zeros(self.n_params))
            fn = ca.Function(f"jac_{abs(hash(self.name)) % 10**8}", [qs], [J])
            self._cache["sym_jac"] = fn
        return fn

    def symbolic_jacobian(self, q: Any) -> Any:
        return self._symbolic_jacobian_function()(q)


# -- assembling a chain ------------------------------------------------------------------------------


def _check_scale(ops: Sequence[Op], markers: NDArray[np.float64], sig: NDArray[np.float64],
                 where: str) -> None:
    """Reject lengths and noise stds far off any robot's scale (they overflow the information
    matrix, which sums squared lengths over squared stds), naming the limit."""
    lengths = [abs(op.offset) for op in ops if op.kind == "trans"]
    lengths += [float(np.max(np.abs(op.matrix[:3, 3]))) for op in ops if op.kind == "fixed"]
    lengths += [float(np.max(np.abs(markers)))] if markers.size else []
    longest = max(lengths, default=0.0)
    if not longest <= limits.MAX_LENGTH_M:  # read at call time: a raised limit holds
        raise RobotFileError(f"{where}: a length of {longest:g} m is over the limit of "
                             f"{limits.MAX_LENGTH_M:g} m (optdesign.limits.MAX_LENGTH_M).")
    if sig.size and float(np.min(sig)) < limits.MIN_NOISE_STD_M:
        raise RobotFileError(f"{where}: a noise std of {float(np.min(sig)):g} is below the limit of "
                             f"{limits.MIN_NOISE_STD_M:g} (optdesign.limits.MIN_NOISE_STD_M).")
