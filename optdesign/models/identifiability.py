"""Identifiable base parameters of a kinematic model.

A geometric parameter set is usually redundant: a joint offset of the first
joint moves the end effector exactly as a rotation of the base does, the d's
of parallel joints translate along the same direction, and so on. Then the
information matrix is singular for every plan. This module finds the
identifiable *base parameters*: it stacks the weighted Jacobian (columns scaled
by ``param_scales``, so lengths and angles compare) over many random poses and
factors it by QR with column pivoting (:func:`scipy.linalg.qr`,
``pivoting=True``). The first ``rank`` pivot columns are kept; each other
column is a fixed linear combination of them,

    J_dropped = J_kept @ beta        (at every pose),

so ``J_full @ x = J_kept @ (x_kept + beta @ x_dropped)``: the base parameters
are ``b = K @ x`` with ``K = [I | beta]`` (in the original column order), and
the model on base parameters has the Jacobian ``J_full @ E`` with ``E`` the
selection of the kept columns.

:func:`identifiable_model` wraps a model into a :class:`BaseParameterModel`,
which implements the same :class:`~optdesign.models.base.KinematicModel`
protocol on the base parameters, so every criterion and solver works on it
unchanged. A base parameter keeps the name of its kept parameter; the report
says what it absorbs (``base_drz`` may stand for ``base_drz + dtheta_1``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import check_int, readonly
from ..errors import InvalidInputError, NotIdentifiableError
from .base import KinematicModel, MeasuringCell, poses_needed, seen_blocks

__all__ = ["IdentifiabilityReport", "BaseParameterModel", "identifiability_report",
           "identifiable_model", "require_identifiable", "numerical_rank", "MarkerOnAxisWarning",
           "warn_marker_on_last_axis"]

#: Coefficients below this (relative to the largest) are printed as 0 in the report.
_COEF_TOL = 1e-9


@dataclass(frozen=True)
class IdentifiabilityReport:
    """Which parameters of a model are identifiable, and how the others merge into them.

    Attributes
    ----------
    robot : str
    param_names : tuple of str
        The full parameter set (p).
    rank : int
        Number of identifiable base parameters.
    base_names : tuple of str
        The kept parameters, in the model's order; base parameter i is named after its kept one.
    base_index : ndarray (rank,)
        Their indices in the full set.
    unidentifiable : tuple of str
        The dropped parameters (not identifiable apart from the kept ones).
    combination : ndarray (rank, p)
        ``K``: base parameters = ``K @ full parameters`` (``K[:, base_index]`` is the identity).
    merges : dict
        Dropped name -> tuple of (kept name, coefficient) pairs: the dropped
        parameter's effect equals the sum of coefficient x kept parameter's effect
        (an empty tuple: the parameter has no effect at all).
    singular_values : ndarray (p,)
        Of the stacked scaled weighted Jacobian, largest first (diagnostics).
    n_poses, seed : int
        The random poses used.
    tol : float
        Relative rank tolerance.
    """

    robot: str
    param_names: tuple[str, ...]
    rank: int
    base_names: tuple[str, ...]
    base_index: NDArray[np.int64]
    unidentifiable: tuple[str, ...]
    combination: NDArray[np.float64]
    merges: dict[str, tuple[tuple[str, float], ...]]
    singular_values: NDArray[np.float64]
    n_poses: int
    seed: int
    tol: float
    fixed: tuple[str, ...] = ()

    @property
    def n_params(self) -> int:
        return len(self.param_names)

    @property
    def basis(self) -> NDArray[np.float64]:
        """``E`` (p, rank): full parameters of a base-parameter vector (dropped ones zero)."""
        E = np.zeros((self.n_params, self.rank))
        E[self.base_index, np.arange(self.rank)] = 1.0
        return E

    def base_expression(self, name: str) -> str:
        """The base parameter ``name`` as a combination of full parameters, e.g. ``base_drz + dtheta_1``."""
        i = self.base_names.index(name)
        terms = [name]
        for j, c in enumerate(self.combination[i]):
            if self.param_names[j] == name or c == 0.0:
                continue
            terms.append(f"{'+' if c > 0 else '-'} {_coef(abs(c))}{self.param_names[j]}")
        return " ".join(terms)

    def format(self) -> str:
        """A readable summary (rank, base parameters, how the dropped ones merge)."""
        lines = [f"Robot {self.robot!r}: {self.rank} identifiable base parameters of {self.n_params} "
                 f"(rank from {self.n_poses} random poses, seed {self.seed}, tol {self.tol:g})."]
        if self.unidentifiable:
            lines.append("Not identifiable apart from the others (dropped):")
            for name in self.unidentifiable:
                parts = self.merges[name]
                if name in self.fixed:
                    lines.append(f"  {name}: held at nominal (fixed)")
                elif not parts:
                    lines.append(f"  {name}: no effect on the measurement")
                else:
                    what = ", ".join(f"{_coef(c, sign=True)}{k}" for k, c in parts)
                    lines.append(f"  {name}: acts as {what}")
        lines.append("Base parameters: " + ", ".join(self.base_expression(n) for n in self.base_names))
        return "\n".join(lines)


def _coef(c: float, sign: bool = False) -> str:
    s = "" if abs(abs(c) - 1.0) < 1e-9 else f"{abs(c):.6g}*"
    if sign:
        return ("-" if c < 0 else "") + s
    return s


def _stacked(model: KinematicModel, n_poses: int, seed: int) -> NDArray[np.float64]:
    q = model.random_poses(n_poses, np.random.default_rng(seed))
    J = seen_blocks(model, q) / np.asarray(model.param_scales)[None, None, :]
    A = J.reshape(-1, model.n_params)
    if not np.all(np.isfinite(A)):
        raise NotIdentifiableError(f"The Jacobian of {model.name!r} has non-finite entries at random "
                                   "poses; the base parameters cannot be computed.")
    return A


def numerical_rank(A: NDArray[np.float64], tol: float = 1e-8) -> int:
    """Rank of ``A`` from its singular values (relative tolerance ``tol``)."""
    s = np.linalg.svd(np.asarray(A, dtype=float), compute_uv=False)
    return int(np.sum(s > tol * s[0])) if s.size and s[0] > 0 else 0


def identifiability_report(model: KinematicModel, n_poses: int = 200, seed: int = 0,
                           tol: float = 1e-8, fixed: Any = ()) -> IdentifiabilityReport:
    """The identifiable base parameters of ``model`` (see the module docstring).

    Parameters
    ----------
    model : KinematicModel
    n_poses : int
        Random poses (uniform inside the joint limits) stacked; need
        ``n_poses * n_meas >= n_params``.
    seed : int
        Seed of the random poses.
    tol : float
        A pivot ``|R_ii|`` below ``tol * |R_00|`` ends the rank.
    fixed : sequence of str
        Parameters held at nominal: never kept (a calibrated robot keeps the reduction of the
        nominal one, whose near-parallel axes would otherwise split merged parameters apart).

    Raises
    ------
    NotIdentifiableError
        When no parameter affects the measurement, or the Jacobian is not finite.
    """
    from scipy.linalg import qr, solve_triangular

    from ..limits import check_limit

    n_poses = check_limit(check_int(n_poses, "n_poses", "identifiable_model", minimum=1),
                          "MAX_IDENTIFIABLE_POSES", "the 'n_poses' parameter", "identifiable_model")
    seed = check_int(seed, "seed", "identifiable_model", minimum=0)
    tol = float(tol)
    if not (0.0 < tol < 1.0):
        raise InvalidInputError(f"The 'tol' parameter of identifiable_model must be in (0, 1). Got {tol!r} instead.")
    p = model.n_params
    if n_poses < poses_needed(model):
        raise InvalidInputError(
            f"The 'n_poses' parameter of identifiable_model must be at least {poses_needed(model)} "
            f"for {p} parameters and {model.n_meas} measured rows. Got {n_poses} instead.")
    A = _stacked(model, n_poses, seed)
    fixed = tuple(fixed)
    unknown = [f for f in fixed if f not in model.param_names]
    if unknown:
        raise InvalidInputError(f"Robot {model.name!r}: fixed parameter(s) {', '.join(unknown)} are not "
                                f"among its parameters ({', '.join(model.param_names[:6])}, ...).")
    A[:, [model.param_names.index(f) for f in fixed]] = 0.0
    _, R, piv = qr(A, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    if d.size == 0 or d[0] == 0.0:
        raise NotIdentifiableError(f"No parameter of {model.name!r} affects the measurement: "
                                   "nothing can be identified.")
    rank = int(np.sum(d > tol * d[0]))
    kept = np.sort(piv[:rank])
    dropped = np.sort(piv[rank:])
    # Coefficients of the dropped columns on the kept ones, in scaled units: R11 beta = R12.
    order = piv[:rank]
    beta_s = solve_triangular(R[:rank, :rank], R[:rank, rank:]) if dropped.size else np.zeros((rank, 0))
    # Back to SI units: J_d = J_k diag(1/s_k) beta_s diag(s_d).
    s = np.asarray(model.param_scales, dtype=float)
    beta = beta_s / s[order][:, None] * s[piv[rank:]][None, :]
    big = np.max(np.abs(beta)) if beta.size else 0.0
    beta[np.abs(beta) < _COEF_TOL * max(big, 1.0)] = 0.0
    # The dependencies are exact (structural); drop the round-off so that 1.0000000000000018 reads 1.
    beta = np.round(beta, 12)
    K = np.zeros((rank, p))
    pos = {int(j): i for i, j in enumerate(kept)}   # full index -> row of the base vector
    for j in order:
        K[pos[int(j)], j] = 1.0
    for c, j in enumerate(piv[rank:]):
        for i, jk in enumerate(order):
            K[pos[int(jk)], j] = beta[i, c]
    names = model.param_names
    merges = {names[j]: tuple((names[jk], float(K[pos[int(jk)], j])) for jk in kept
                              if K[pos[int(jk)], j] != 0.0)
              for j in dropped}
    sv = np.linalg.svd(R, compute_uv=False)  # A P = Q R: the same singular values, a smaller matrix
    return IdentifiabilityReport(
        robot=model.name, param_names=tuple(names), rank=rank,
        base_names=tuple(names[j] for j in kept), base_index=readonly(kept),
        unidentifiable=tuple(names[j] for j in dropped), combination=readonly(K), merges=merges,
        singular_values=readonly(sv), n_poses=n_poses, seed=seed, tol=tol, fixed=fixed)


@dataclass(frozen=True, eq=False)
class BaseParameterModel(KinematicModel):
    """A model on the identifiable base parameters of another model.

    ``jacobian = full.jacobian @ E`` (the kept columns), ``measure(q, b) =
    full.measure(q, E @ b)``; joints, limits, measurement and noise are the full
    model's. Build it with :func:`identifiable_model`.

    Attributes
    ----------
    full : KinematicModel
        The model with all parameters.
    report : IdentifiabilityReport
    """

    full: KinematicModel
    report: IdentifiabilityReport
    _idx: NDArray[np.int64] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_idx", np.asarray(self.report.base_index, dtype=int))

    # -- protocol attributes (the full model's, on the kept parameters) -------------------------
    @property
    def name(self) -> str:  # type: ignore[override]
        return self.full.name

    @property
    def joint_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return self.full.joint_names

    @property
    def joint_types(self) -> tuple[str, ...]:  # type: ignore[override]
        return self.full.joint_types

    @property
    def lower(self) -> NDArray[np.float64]:  # type: ignore[override]
        return self.full.lower

    @property
    def upper(self) -> NDArray[np.float64]:  # type: ignore[override]
        return self.full.upper

    @property
    def meas_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return self.full.meas_names

    @property
    def noise_std(self) -> NDArray[np.float64]:  # type: ignore[override]
        return self.full.noise_std

    @property
    def noise(self) -> Any:
        """The full model's pose-dependent noise model, or None."""
        return getattr(self.full, "noise", None)

    @property
    def param_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return self.report.base_names

    @property
    def param_kinds(self) -> tuple[str, ...]:  # type: ignore[override]
        return tuple(self.full.param_kinds[j] for j in self._idx)

    @property
    def param_scales(self) -> NDArray[np.float64]:  # type: ignore[override]
        return readonly(np.asarray(self.full.param_scales)[self._idx])

    @property
    def description(self) -> str:
        return str(getattr(self.full, "description", ""))

    # A set-up attached to the wrapper wins; otherwise the wrapped model's carries over, so
    # reducing a model to its base parameters keeps its cell and motion.
    @property
    def cell(self) -> MeasuringCell | None:
        return self.__dict__["_cell"] if "_cell" in self.__dict__ else self.full.cell

    @property
    def motion(self) -> Any:
        return self.__dict__["_motion"] if "_motion" in self.__dict__ else self.full.motion

    def joint_positions(self, q: Any) -> NDArray[np.float64]:
        """The full model's arm points (for drawing); see ``SerialModel.joint_positions``."""
        return self.full.joint_positions(q)  # type: ignore[attr-defined]

    @property
    def joint_velocity_limits(self) -> NDArray[np.float64] | None:
        """The full model's axis speeds from its URDF (rad/s, m/s), or None."""
        return getattr(self.full, "joint_velocity_limits", None)

    def symbolic_joint_positions(self, q: Any) -> Any:
        """The full model's arm points as CasADi columns; see ``SerialModel.symbolic_joint_positions``."""
        return self.full.symbolic_joint_positions(q)  # type: ignore[attr-defined]

    def information_diagonal_per_pose(self) -> NDArray[np.float64] | None:
        # Kept columns are the full model's columns, so a pose-independent diagonal carries over.
        d = self.full.information_diagonal_per_pose()
        return None if d is None else np.asarray(d)[self._idx]

    # -- maps between the parameter sets -------------------------------------------------------------
    def full_params(self, base_params: Any) -> NDArray[np.float64]:
        """Full parameter vector (p,) of a base-parameter vector (dropped parameters zero)."""
        b = np.asarray(base_params, dtype=float).reshape(-1)
        if b.size != self.n_params:
            raise InvalidInputError(f"Robot {self.name!r} has {self.n_params} base parameters; got {b.size} values.")
        x = np.zeros(self.full.n_params)
        x[self._idx] = b
        return x

    def base_params(self, full_params: Any) -> NDArray[np.float64]:
        """Base parameters ``K @ x`` of a full parameter vector: what a calibration identifies."""
        return self.report.combination @ np.asarray(full_params, dtype=float).reshape(-1)

    # -- kinematics ------------------------------------------------------------------------------
    def measure(self, q: NDArray[np.float64], params: NDArray[np.float64] | None = None,
                stations: Any = None) -> NDArray[np.float64]:
        full = None if params is None else self.full_params(params)
        if stations is None:
            return self.full.measure(q, full)
        return self.full.measure(q, full, stations=stations)  # type: ignore[call-arg]

    def jacobian(self, q: NDArray[np.float64], stations: Any = None) -> NDArray[np.float64]:
        if stations is None:
            return self.full.jacobian(q)[:, :, self._idx]
        return self.full.jacobian(q, stations=stations)[:, :, self._idx]  # type: ignore[call-arg]

    def symbolic_jacobian(self, q: Any) -> Any:
        return self.full.symbolic_jacobian(q)[:, [int(j) for j in self._idx]]

    def symbolic_nominal_measure(self, q: Any) -> Any:
        return self.full.symbolic_nominal_measure(q)


def identifiable_model(model: KinematicModel, n_poses: int = 200, seed: int = 0,
                       tol: float = 1e-8, fixed: Any = ()) -> BaseParameterModel:
    """Wrap ``model`` into its identifiable base parameters (see :func:`identifiability_report`).

    Examples
    --------
    >>> from optdesign.models import Measurement
    >>> from optdesign.models.dh import dh_model
    >>> import numpy as np
    >>> full = dh_model([0.3, 0.2], [0, 0], [0, 0], measurement=Measurement(base_params=False, tool_params=False))
    >>> m = identifiable_model(full)
    >>> m.report.rank, m.report.unidentifiable   # the marker is on axis 2's x; d's are parallel
    (6, ('dalpha_2', 'dd_2'))
    >>> m.report.merges["dd_2"]
    (('dd_1', 1.0),)
    """
    if isinstance(model, BaseParameterModel):
        model = model.full
    report = identifiability_report(model, n_poses, seed, tol, fixed)
    warn_marker_on_last_axis(model, report)
    return BaseParameterModel(model, report)


# -- the marker on the last axis -----------------------------------------------------------------
class MarkerOnAxisWarning(UserWarning):
    """Every position marker lies on the last joint's axis: some parameters are lost to it."""


#: A marker closer than this to the last revolute axis (m) does not see that joint move.
_ON_AXIS_M = 1e-6

#: The trial marker offset (flange frame, m) that shows what an off-axis marker identifies.
_TRIAL_OFFSET_M = (0.05, 0.04, 0.03)


def _on_last_axis(model: KinematicModel) -> bool:
    """Whether turning the last (revolute) joint leaves every measured point in place."""
    if model.joint_types[-1] == "prismatic":
        return False
    q = model.random_poses(8, np.random.default_rng(0))
    h = 1e-6
    dq = np.zeros_like(q)
    dq[:, -1] = h
    speed = (model.measure(q + dq) - model.measure(q - dq)) / (2 * h)  # = distance to the axis, m
    return bool(np.max(np.abs(speed)) < _ON_AXIS_M)


def warn_marker_on_last_axis(model: KinematicModel, report: IdentifiabilityReport) -> None:
    """Warn (:class:`MarkerOnAxisWarning`, one line) when the markers on the last axis lose parameters.

    The default marker of a robot file sits on the flange origin, which for most arms lies on
    the last joint's axis: that joint's rotation then moves no measured point, and the
    parameters it would reveal silently drop out of the identifiable set (a Kinova Jaco:
    25 instead of 27). The loss is measured, not guessed: the same model with the markers
    moved by :data:`_TRIAL_OFFSET_M` is reduced too, and the warning names the parameters
    that the offset would identify.
    """
    import dataclasses
    import warnings

    if (getattr(model, "measurement", None) != "position" or getattr(model, "markers", None) is None
            or not dataclasses.is_dataclass(model) or not _on_last_axis(model)):
        return
    moved_markers = np.asarray(model.markers, dtype=float) + np.asarray(_TRIAL_OFFSET_M)
    changes: dict[str, Any] = {"markers": moved_markers}
    if any(f.name == "_cache" for f in dataclasses.fields(model)):
        changes["_cache"] = {}  # compiled functions of the old markers must not be reused
    moved = dataclasses.replace(model, **changes)
    alt = identifiability_report(moved, report.n_poses, report.seed, report.tol)
    if alt.rank <= report.rank:
        return
    # Name a smallest set of the lost parameters: with the markers moved, add to the set kept now,
    # in the model's order, each dropped parameter that raises the rank, until the moved rank.
    A = _stacked(moved, report.n_poses, report.seed)
    names = list(model.param_names)
    cols = [int(i) for i in report.base_index]
    lost: list[str] = []
    for name in report.unidentifiable:
        if len(cols) >= alt.rank:
            break
        trial = cols + [names.index(name)]
        if numerical_rank(A[:, trial], report.tol) > len(cols):
            cols, lost = trial, lost + [name]
    shown = ", ".join(lost[:6]) + (", ..." if len(lost) > 6 else "")
    warnings.warn(
        f"{model.name!r}: every marker lies on the axis of the last joint {model.joint_names[-1]!r}, so "
        f"only {report.rank} of {alt.rank} parameters are identifiable ({shown} lost); put a marker off "
        f"that axis, e.g. markers_m = [[0.05, 0.0, 0.03]] in [measurement].",
        MarkerOnAxisWarning, stacklevel=3)


def require_identifiable(model: KinematicModel, n_poses: int = 200, seed: int = 0,
                         tol: float = 1e-8) -> None:
    """Raise :class:`NotIdentifiableError` when some parameters of ``model`` are not identifiable."""
    rep = identifiability_report(model, n_poses, seed, tol)
    if rep.unidentifiable:
        shown = ", ".join(rep.unidentifiable[:6]) + (", ..." if len(rep.unidentifiable) > 6 else "")
        raise NotIdentifiableError(
            f"Only {rep.rank} of {rep.n_params} parameters of {model.name!r} are identifiable from any "
            f"plan ({shown} are not); use optdesign.models.identifiable_model(model) to work on the "
            "base parameters, or identifiable = true in the robot file.")
