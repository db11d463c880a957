"""The one small protocol every kinematic model implements.

A model knows its joints (names, limits), its geometric error parameters
(names, kinds, scales), what is measured (names, noise std) and how the
measurement moves with the parameters: a batched Jacobian for many poses at
once (numpy) and the same Jacobian in symbolic form (CasADi) for the NLP.

Everything downstream (criteria, solvers, simulation) sees only this
protocol, so a new kind of robot is one new module.
"""

from __future__ import annotations

import copy
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from ..errors import PlanError

if TYPE_CHECKING:
    from typing import Self

__all__ = ["KinematicModel", "MeasuringCell", "CheckedCell", "LIMIT_TOL", "check_limits",
           "finite_difference_jacobian", "model_fingerprint"]

@runtime_checkable
class MeasuringCell(Protocol):
    """What a measuring cell is to every method: which poses of a model it allows.

    The least a user's cell implements (``model.with_setup(cell=...)``); the package's cells
    (:class:`optdesign.cell.Cell`) are :class:`CheckedCell` instances. ``repr`` names the cell in the
    caches' keys (equal cells, equal repr).
    """

    def feasible(self, model: Any, q: Any) -> NDArray[np.bool_]:
        """(m,) whether each pose of ``q`` (m, n) is allowed."""
        ...


@runtime_checkable
class CheckedCell(MeasuringCell, Protocol):
    """A cell that also says why a pose is not allowed (the exact check a plan is reported by)."""

    def violations(self, model: Any, q: Any) -> Any:
        """The constraints each pose of ``q`` violates (:class:`optdesign.cell.Violations`)."""
        ...


#: Marks an argument of :meth:`KinematicModel.with_setup` that was not given.
_KEEP: Any = object()

#: Tolerance (radians or metres) when checking that a pose is inside the joint limits.
LIMIT_TOL = 1e-9
#: Poses per chunk of :meth:`RobotModel.weighted_jacobian` on many poses (a UR5 chunk is 10 MB).
WEIGHTED_CHUNK = 16_384


def check_limits(lower: Any, upper: Any, joint_names: tuple[str, ...], joint_types: tuple[str, ...],
                 where: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Joint limits as flat float arrays, checked: one pair per joint, finite, lower <= upper."""
    from ..errors import RobotFileError

    n = len(joint_names)
    try:
        lo = np.asarray(lower, dtype=float).reshape(-1)
        hi = np.asarray(upper, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise RobotFileError(f"{where}: joint limits must be numbers; got {lower!r} and {upper!r}.") from None
    if lo.size != n or hi.size != n:
        raise RobotFileError(f"{where}: {n} joints but {lo.size} joint limits; "
                             "give one [lower, upper] pair per joint.")
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))):
        raise RobotFileError(f"{where}: joint limits must be finite numbers.")
    bad = np.flatnonzero(lo > hi)
    if bad.size:
        j = bad[0]
        rev = joint_types[j] == "revolute"
        f, unit = (np.degrees, "deg") if rev else ((lambda v: v), "m")
        raise RobotFileError(f"{where}: lower joint limit above upper for joint {joint_names[j]} "
                             f"({f(lo[j]):.6g} {unit} > {f(hi[j]):.6g} {unit}).")
    return lo, hi


def finite_difference_jacobian(model: "KinematicModel", q: Any, params: Any = None,
                               h: float = 1e-6, stations: Any = None) -> NDArray[np.float64]:
    """Jacobian (m, r, p) of ``model.measure(q, params)`` w.r.t. the parameters by central differences.

    One pair of ``measure`` calls per parameter, each vectorised over the poses. Unlike
    :meth:`KinematicModel.jacobian` it holds at any ``params`` (identification needs it away
    from the nominal robot), and it is the independent check of every analytic Jacobian.
    ``stations`` (0-based, one per pose): the tracker station of each pose, for models with
    several (default the nearest).
    """
    q = np.atleast_2d(np.asarray(q, dtype=float))
    x = np.zeros(model.n_params) if params is None else np.asarray(params, dtype=float)
    J = np.empty((q.shape[0], model.n_meas, model.n_params))
    kw = {} if stations is None else {"stations": stations}
    for k in range(model.n_params):
        e = np.zeros(model.n_params)
        e[k] = h
        J[:, :, k] = (model.measure(q, x + e, **kw) - model.measure(q, x - e, **kw)) / (2 * h)
    return J


class KinematicModel(ABC):
    """Interface of a kinematic model for calibration design.

    Attributes every model provides (as attributes or properties):

    ``name``
        Robot name.
    ``joint_names`` : tuple of str, length n
    ``joint_types`` : tuple of str, ``"revolute"`` or ``"prismatic"``
    ``lower``, ``upper`` : read-only arrays (n,)
        Joint limits in radians (revolute) or metres (prismatic).
    ``param_names`` : tuple of str, length p
    ``param_kinds`` : tuple of str, ``"length"`` (metres) or ``"angle"`` (radians)
    ``param_scales`` : read-only array (p,)
        Metres per unit of each parameter. The A- and E-criteria act on the
        scaled parameters ``param * param_scales`` (all in metres), so that
        lengths and angles are comparable; for an angle the scale is the
        lever arm it acts through (for the planar model, the link length).
    ``meas_names`` : tuple of str, length r
    ``noise_std`` : read-only array (r,)
        Standard deviation of each measured coordinate, SI units.
    """

    name: str
    joint_names: tuple[str, ...]
    joint_types: tuple[str, ...]
    param_names: tuple[str, ...]
    param_kinds: tuple[str, ...]
    meas_names: tuple[str, ...]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    param_scales: NDArray[np.float64]
    noise_std: NDArray[np.float64]

    # -- the measuring set-up a robot file may attach ----------------------------
    @property
    def cell(self) -> MeasuringCell | None:
        """The measuring cell (obstacles, workspace constraints) the robot stands in; None: none."""
        return self.__dict__.get("_cell")

    @property
    def motion(self) -> Any:
        """Motion data of the robot (axis speeds, ...); None: none."""
        return self.__dict__.get("_motion")

    @property
    def prior(self) -> Any:
        """Prior tolerances on the parameters (:class:`optdesign.prior.Prior`); None: none."""
        return self.__dict__.get("_prior")

    @property
    def controller(self) -> Any:
        """The robot controller's joint convention (:class:`optdesign.io.controller.Controller`); None: none."""
        return self.__dict__.get("_controller")

    def with_setup(self, *, cell: Any = _KEEP, motion: Any = _KEEP,
                   prior: Any = _KEEP, controller: Any = _KEEP) -> "Self":
        """A shallow copy carrying ``cell`` and / or ``motion`` (an argument not given is kept).

        The kinematics are shared with ``self`` (models are immutable); works on frozen
        dataclasses, whose ``__setattr__`` refuses plain assignment.
        """
        new = copy.copy(self)
        if cell is not _KEEP:
            if cell is not None and not isinstance(cell, MeasuringCell):
                from ..errors import InvalidInputError

                raise InvalidInputError(f"A measuring cell must offer feasible(model, q); got "
                                        f"{type(cell).__name__}.")
            object.__setattr__(new, "_cell", cell)
        if motion is not _KEEP:
            object.__setattr__(new, "_motion", motion)
        if prior is not _KEEP:
            object.__setattr__(new, "_prior", prior)
        if controller is not _KEEP:
            object.__setattr__(new, "_controller", controller)
        return new

    # -- sizes -----------------------------------------------------------------
    @property
    def n_joints(self) -> int:
        """Number of joints n (columns of a plan)."""
        return len(self.joint_names)

    @property
    def n_params(self) -> int:
        """Number of identified parameters p."""
        return len(self.param_names)

    @property
    def n_meas(self) -> int:
        """Number of measured coordinates r per pose."""
        return len(self.meas_names)

    @property
    def min_poses(self) -> int:
        """The fewest poses that can identify the p parameters: ``ceil(p / r)`` (at least 1)."""
        return poses_needed(self)

    @property
    def default_poses(self) -> int:
        """Poses when neither the user nor a pattern fixes the count: ``2 * min_poses``.

        For the seed paper's 6-link planar chain (p = 12, r = 2) that is its 12 poses.
        """
        return 2 * self.min_poses

    # -- kinematics ------------------------------------------------------------
    @abstractmethod
    def measure(self, q: NDArray[np.float64],
                params: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Noise-free measurement at poses ``q`` (m, n) with parameter deviations ``params`` (p,).

        Returns an (m, r) array; ``params=None`` means the nominal robot.
        """

    @abstractmethod
    def jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Jacobian of the measurement w.r.t. the parameters at the nominal robot.

        ``q`` is (m, n); the result is (m, r, p). Vectorised over poses.
        """

    @abstractmethod
    def symbolic_jacobian(self, q: Any) -> Any:
        """The same Jacobian as a CasADi expression (r, p) of a symbolic pose ``q`` (n, 1)."""

    # -- shared helpers ----------------------------------------------------------
    @property
    def noise_model(self) -> Any:
        """The pose-dependent noise of the position rows (:class:`~optdesign.models.noise.TrackerNoise`),
        or None: every row has its constant ``noise_std``."""
        return getattr(self, "noise", None)

    @property
    def nuisance_mask(self) -> NDArray[np.bool_]:
        """True for the parameters of the measuring set-up rather than the robot (the frames of
        tracker stations after the first, ``station<k>_d...``): a position error of the robot
        after calibration leaves them out."""
        import re

        return np.array([re.fullmatch(r"station\d+_dr?[xyz]", n) is not None for n in self.param_names],
                        dtype=bool)

    def _position_count(self) -> int:
        """Measured position rows (the first ones; orientation rows ``rx, ry, rz`` follow)."""
        return sum(1 for n in self.meas_names if n not in ("rx", "ry", "rz"))

    def whitening(self, q: NDArray[np.float64], stations: Any = None) -> NDArray[np.float64] | None:
        """``R_k^{-1/2}`` (m, r, r) of each pose's measurement noise, or None for the constant
        per-row ``noise_std`` (whose whitening is the diagonal ``1 / noise_std``); ``stations``
        (0-based, one per pose) names the tracker station of each pose (default the nearest)."""
        noise = self.noise_model
        if noise is None:
            return None
        y = np.asarray(self.measure(np.atleast_2d(np.asarray(q, dtype=float))), dtype=float)
        m, r = y.shape
        npos = self._position_count()
        pts = y[:, :npos].reshape(m, npos // 3, 3)
        Wp = noise.point_whitening(pts, noise.assign(pts, stations))
        W = np.zeros((m, r, r))
        for j in range(npos // 3):
            W[:, 3 * j:3 * j + 3, 3 * j:3 * j + 3] = Wp[:, j]
        sig = np.asarray(self.noise_std, dtype=float)
        for i in range(npos, r):
            W[:, i, i] = 1.0 / sig[i]
        return W

    def weighted_jacobian(self, q: NDArray[np.float64], stations: Any = None) -> NDArray[np.float64]:
        """Jacobian whitened by each pose's noise: (m, r, p).

        ``sum_k Jw_k^T Jw_k`` is the Fisher information matrix of the parameters. With the
        constant per-row noise each row is divided by its std; with a pose-dependent noise
        model (:attr:`noise_model`) each pose's block is ``R_k^{-1/2} J_k``, seen from the
        tracker station ``stations`` names for it (0-based, one per pose; default the nearest).
        """
        qa = np.asarray(q, dtype=float)
        if qa.ndim != 2 or qa.shape[0] <= WEIGHTED_CHUNK:
            return self._weighted_block(qa, stations)
        # Chunks of poses written into the one output: the whole Jacobian and its whitened
        # copy never coexist (at 10^6 UR5 poses that was 1.2 GB for a 0.6 GB result).
        out: NDArray[np.float64] | None = None
        m = qa.shape[0]
        for s in range(0, m, WEIGHTED_CHUNK):
            st = None if stations is None else np.asarray(stations)[s:s + WEIGHTED_CHUNK]
            blk = self._weighted_block(qa[s:s + WEIGHTED_CHUNK], st)
            if out is None:
                out = np.empty((m,) + blk.shape[1:])
            out[s:s + blk.shape[0]] = blk
        assert out is not None
        return out

    def _weighted_block(self, q: NDArray[np.float64], stations: Any = None) -> NDArray[np.float64]:
        """:meth:`weighted_jacobian` of a few poses (one chunk)."""
        W = self.whitening(q, stations)
        if W is None:
            return self.jacobian(q) / self.noise_std[None, :, None]
        if stations is not None and getattr(self.noise_model, "n_station_params", 0):
            return np.matmul(W, self.jacobian(q, stations=stations))  # type: ignore[call-arg]
        return np.matmul(W, self.jacobian(q))

    def symbolic_nominal_measure(self, q: Any) -> Any:
        """The nominal measurement (r, 1) as a CasADi expression of one symbolic pose (noise models need it)."""
        from ..errors import InvalidInputError

        raise InvalidInputError(f"Robot {self.name!r} has no symbolic measurement for a pose-dependent "
                                "noise model.")

    def symbolic_weighted_jacobian(self, q: Any) -> Any:
        """CasADi form of :meth:`weighted_jacobian` for one symbolic pose (``R^{-1/2}(q)`` included,
        so the NLP's derivatives are exact when the noise depends on the pose)."""
        import casadi as ca

        noise = self.noise_model
        if noise is None:
            w = ca.DM(1.0 / np.asarray(self.noise_std))
            return ca.diag(w) @ self.symbolic_jacobian(q)
        y = self.symbolic_nominal_measure(q)
        npos = self._position_count()
        blocks = [noise.symbolic_point_whitening(y[3 * j:3 * j + 3], y[0:3]) for j in range(npos // 3)]
        sig = np.asarray(self.noise_std, dtype=float)
        blocks += [ca.DM(1.0 / sig[i]) for i in range(npos, self.n_meas)]
        return ca.diagcat(*blocks) @ self.symbolic_jacobian(q)

    def information_diagonal_per_pose(self) -> NDArray[np.float64] | None:
        """Diagonal of one pose's information matrix when it does not depend on the pose.

        For such models (the planar chain) ``diag(M) = m * d`` for every plan of m
        poses, which gives Hadamard's closed-form bounds. ``None`` otherwise.
        """
        return None

    def check_plan(self, q: Any, where: str = "evaluate", tol: float = LIMIT_TOL) -> NDArray[np.float64]:
        """Return ``q`` as a finite (m, n) float array inside the joint limits, or raise PlanError."""
        try:
            raw = np.asarray(q)
            if np.iscomplexobj(raw):  # a float cast would keep the real part with only a warning
                raise PlanError(f"The plan given to {where} must hold real numbers; got complex values.")
            arr = np.array(raw, dtype=float)
        except (TypeError, ValueError) as e:
            if isinstance(e, PlanError):
                raise
            raise PlanError(f"The plan given to {where} must be an array of numbers.") from None
        if arr.ndim == 1 and self.n_joints == 1:
            arr = arr[:, None]
        if arr.ndim != 2 or arr.shape[1] != self.n_joints:
            raise PlanError(f"The plan given to {where} must have {self.n_joints} columns "
                            f"(one per joint of {self.name!r}); got shape {arr.shape}.")
        if arr.shape[0] == 0:
            raise PlanError(f"The plan given to {where} has no poses.")
        bad = ~np.isfinite(arr)
        if bad.any():
            k, j = np.argwhere(bad)[0]
            raise PlanError(f"The plan given to {where} has a non-finite value at pose {k + 1}, "
                            f"joint {self.joint_names[j]}.")
        low = arr < self.lower[None, :] - tol
        high = arr > self.upper[None, :] + tol
        out = low | high
        if out.any():
            k, j = np.argwhere(out)[0]
            rev = self.joint_types[j] == "revolute"
            f = np.degrees if rev else (lambda v: v)
            unit = "deg" if rev else "m"
            raise PlanError(
                f"Pose {k + 1} of the plan given to {where} is outside the joint limits: "
                f"joint {self.joint_names[j]} = {f(arr[k, j]):.6g} {unit}, limits "
                f"[{f(self.lower[j]):.6g}, {f(self.upper[j]):.6g}] {unit} "
                f"({int(out.any(axis=1).sum())} pose(s) outside in all).")
        return arr

    def random_poses(self, m: int, rng: np.random.Generator | int | None = None) -> NDArray[np.float64]:
        """``m`` poses drawn uniformly inside the joint limits, (m, n)."""
        gen = np.random.default_rng(rng)
        return gen.uniform(self.lower, self.upper, size=(m, self.n_joints))


def seen_blocks(model: KinematicModel, q: NDArray[np.float64]) -> NDArray[np.float64]:
    """The weighted Jacobian of poses ``q`` from every tracker station (stacked, (S m, r, p)),
    or from the one rule of a model with one station or none: what plans of these poses can
    see, each pose measured from any station (identifiability, the probe of a problem)."""
    noise = model.noise_model
    if noise is None or noise.n_stations < 2:
        return model.weighted_jacobian(q)
    q = np.atleast_2d(np.asarray(q, dtype=float))
    return np.concatenate([model.weighted_jacobian(q, np.full(q.shape[0], s)) for s in range(noise.n_stations)])


def poses_needed(model: KinematicModel, known_rank: int = 0) -> int:
    """The pose-count rule: the fewest poses whose r measured coordinates each, with prior
    information of rank ``known_rank``, can identify the p parameters:
    ``ceil((p - known_rank) / r)``, at least 1."""
    return max(1, -(-(model.n_params - int(known_rank)) // model.n_meas))


def model_fingerprint(model: KinematicModel, *extra: Any) -> str:
    """A hex digest naming ``model``'s kinematics and noise, limits, parameters and measuring
    cell (and ``extra``, e.g. a pose count): equal models get equal digests.

    The kinematics and the noise enter through the weighted Jacobian at 7 fixed probe poses
    (fractions of the joint box), so two files describing the same robot share the digest.
    """
    import hashlib

    h = hashlib.sha256()
    lo, hi = np.asarray(model.lower, dtype=float), np.asarray(model.upper, dtype=float)
    frac = np.random.default_rng(12345).random((7, lo.size))
    B = np.asarray(model.weighted_jacobian(lo + frac * (hi - lo)), dtype=float)
    for arr in (lo, hi, np.round(B, 12), np.asarray(model.param_scales, dtype=float)):
        h.update(np.ascontiguousarray(arr).tobytes())
    h.update(repr((type(model).__name__, tuple(model.param_names), tuple(model.joint_names),
                   repr(model.cell)) + extra).encode())
    noise = getattr(model, "noise_model", None)
    if noise is not None:  # only then: the digests of the constant-noise models stay as they were
        h.update(noise.key().encode())
    return h.hexdigest()[:32]
