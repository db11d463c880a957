"""Evaluate a plan on a robot: covariance, std of every parameter, criteria, efficiencies."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import criteria as C
from ._validation import readonly
from .errors import InvalidInputError, NotIdentifiableError, PlanError
from .models import KinematicModel
from .models.base import poses_needed
from .plan import Plan

__all__ = ["Evaluation", "evaluate", "default_bounds", "format_evaluation", "format_std", "position_error_rms",
           "position_rows"]


@dataclass(frozen=True)
class Evaluation:
    """What a plan gives on a robot. All values in SI units.

    Attributes
    ----------
    robot : str
    params : tuple of str
        Parameter names.
    param_kinds : tuple of str
        ``"length"`` (m) or ``"angle"`` (rad) per parameter.
    std : ndarray (p,)
        Predicted std of each identified parameter (m or rad).
    covariance : ndarray (p, p)
        ``M^-1``, the covariance of the identified parameters (SI units); ``std`` is the
        square root of its diagonal.
    q : ndarray (m, n)
        The poses, radians.
    joint_names : tuple of str
    log_det : float
        D-criterion, ``log det M`` (M in SI units).
    a_value : float
        A-criterion, trace of the covariance of the scaled parameters, m^2.
    e_value : float
        E-criterion, smallest eigenvalue of the scaled information matrix, 1/m^2.
    condition_number : float
        Of the scaled information matrix.
    d_efficiency, a_efficiency : float or None
        Against ``bounds`` (None when no bound is known).
    bounds : Bounds or None
    eq4_residual : float or None
        The seed paper's eq. (4) residual (planar models only).
    prior_std : ndarray (p,) or None
        The std each parameter had before these poses (tolerances), when a prior was given;
        ``std`` is then the posterior std, of prior and poses together.
    prior_source : str or None
        What the prior holds, in words (``"tolerances"``, ``"10 measured poses"``, ...).
    task_rms_m : float or None
        RMS position error after calibration over the task poses (``sqrt`` of the
        I-criterion), m, when a task criterion was given.
    cell : CellReport or None
        The exact check of every pose against the robot's measuring cell
        (:func:`optdesign.cell.cell_report`: per pose, each violated constraint and by how
        much), filled by :func:`optdesign.evaluate` when the robot has a cell; None without one.
    box_bounds : Bounds or None
        In a measuring cell, the proven bound over the joint box (the cell ignored): the
        efficiencies against it (``box_d_efficiency``, ...) are true lower estimates of the
        plan's quality, while ``bounds`` is then the estimate over the cell's feasible poses.
    stations : tuple of int or None
        With several tracker stations: the station (0-based) each pose was evaluated from.
    station_rule : str or None
        ``"plan"`` (the plan names its stations) or ``"nearest"`` (it names none: each pose
        from its nearest station); None with one station or none.
    station_report : list of dict or None
        Per station: poses, feasible fraction, contribution to log det
        (:func:`optdesign._stations.station_report`), filled by :func:`optdesign.evaluate`.
    """

    robot: str
    params: tuple[str, ...]
    param_kinds: tuple[str, ...]
    std: NDArray[np.float64]
    covariance: NDArray[np.float64]
    q: NDArray[np.float64]
    joint_names: tuple[str, ...]
    log_det: float
    a_value: float
    e_value: float
    condition_number: float
    d_efficiency: float | None
    a_efficiency: float | None
    bounds: C.Bounds | None
    eq4_residual: float | None
    prior_std: NDArray[np.float64] | None = None
    prior_source: str | None = None
    task_rms_m: float | None = None
    cell: Any = None
    box_bounds: C.Bounds | None = None
    stations: tuple[int, ...] | None = None
    station_rule: str | None = None
    station_report: Any = None

    @property
    def box_d_efficiency(self) -> float | None:
        """D-efficiency against the proven bound over the joint box (cells only)."""
        return C.D.efficiency(self.log_det, self.box_bounds, len(self.params))

    @property
    def box_a_efficiency(self) -> float | None:
        """A-efficiency against the proven bound over the joint box (cells only)."""
        return C.A.efficiency(self.a_value, self.box_bounds, len(self.params))

    @property
    def box_i_efficiency(self) -> float | None:
        """I-efficiency against the proven bound over the joint box (cells only)."""
        return _i_efficiency(self.box_bounds, self.task_rms_m)

    @property
    def n_poses(self) -> int:
        """Number of poses m of the plan."""
        return int(self.q.shape[0])

    @property
    def i_efficiency(self) -> float | None:
        """The I-criterion's efficiency ``I_min / I`` against the bounds, when they hold an I
        bound (a plan designed for criterion I) and the RMS task error is known."""
        return _i_efficiency(self.bounds, self.task_rms_m)

    @property
    def feasible(self) -> bool | None:
        """Whether every pose satisfies every constraint of the cell (None: no cell checked)."""
        return None if self.cell is None else bool(self.cell.feasible)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (SI units; ``std`` maps parameter name -> std)."""
        return {
            "robot": self.robot,
            "params": list(self.params),
            "param_kinds": list(self.param_kinds),
            "std": {n: float(s) for n, s in zip(self.params, self.std)},
            "joint_names": list(self.joint_names),
            "q": self.q.tolist(),
            "n_poses": self.n_poses,
            "log_det": self.log_det,
            "a_value_m2": self.a_value,
            "e_value": self.e_value,
            "condition_number": self.condition_number,
            "d_efficiency": self.d_efficiency,
            "a_efficiency": self.a_efficiency,
            "bound_source": None if self.bounds is None else self.bounds.source,
            "bound_kinds": None if self.bounds is None else dict(self.bounds.kinds),
            **({} if self.box_bounds is None else {
                "box_bound_source": self.box_bounds.source,
                "box_d_efficiency": self.box_d_efficiency,
                "box_a_efficiency": self.box_a_efficiency,
                "box_i_efficiency": self.box_i_efficiency}),
            "log_det_bound": None if self.bounds is None else self.bounds.log_det_max,
            "a_value_bound_m2": None if self.bounds is None else self.bounds.a_min,
            "eq4_residual": self.eq4_residual,
            "prior_std": None if self.prior_std is None else
            {n: float(v) for n, v in zip(self.params, self.prior_std)},
            "prior_source": self.prior_source,
            "task_rms_m": self.task_rms_m,
            "i_efficiency": self.i_efficiency,
            **({} if self.cell is None else self.cell.to_dict()),
            **({} if self.stations is None else {
                "station": [int(v) + 1 for v in self.stations], "station_rule": self.station_rule}),
            **({} if self.station_report is None else {"stations": self.station_report}),
        }


def _i_efficiency(bounds: C.Bounds | None, rms: float | None) -> float | None:
    b = None if bounds is None else (bounds.linear_min or {}).get("I")
    if b is None or rms is None:
        return None
    return float(b / rms ** 2) if rms > 0 else 0.0


def default_bounds(model: KinematicModel, m: int, prior: Any = None) -> C.Bounds | None:
    """The closed-form bounds the model admits for m poses (Hadamard for planar chains).

    With prior information (a :class:`~optdesign.prior.Prior` or its ``M0`` (p, p)) the
    bounds are those of ``M0 + M``: Hadamard's augmentation form, never the bound of the m
    poses alone.
    """
    from .errors import OptdesignError

    try:
        diag = model.information_diagonal_per_pose()
    except OptdesignError:
        return None
    M0 = getattr(prior, "information", prior)
    return C.hadamard_bounds(diag, m, model.param_scales,
                             None if M0 is None else np.asarray(M0, dtype=float))


def _eq4(model: KinematicModel, q: NDArray[np.float64]) -> float | None:
    fn = getattr(model, "eq4_residual", None)
    if callable(fn):
        return fn(q)
    return None


def finite_blocks(B: NDArray[np.float64], robot: str, where: str) -> NDArray[np.float64]:
    """``B`` (weighted Jacobian blocks), or raise when it or its information matrix is not finite.

    Numbers far outside a robot's scale (1e308 m links, a 1e-320 m noise std, blocks scaled by
    1e200) overflow here; caught, they are one line instead of a linear-algebra traceback.

    Parameters
    ----------
    B : ndarray (m, r, p)
        Jacobian blocks divided by the noise std.
    robot : str
        Name of the robot, for the message.
    where : str
        The function or command named in the message.

    Returns
    -------
    ndarray
        ``B`` unchanged.

    Raises
    ------
    InvalidInputError
        ``B`` holds inf/NaN, or ``sum B^T B`` overflows.
    """
    B = np.asarray(B)
    with np.errstate(over="ignore", invalid="ignore"):
        big = float(np.max(np.abs(B))) if B.size else 0.0
        # The information matrix sums m*r products of entries: finite if m*r*big^2 is.
        rows = B.shape[0] * (B.shape[1] if B.ndim == 3 else 1)
        ok = np.isfinite(big) and np.isfinite(big * big * max(rows, 1))
    if not ok:
        what = "is not finite" if not np.isfinite(big) else f"reaches {big:.3g}, whose squares overflow"
        raise InvalidInputError(f"{where}: the noise-weighted Jacobian of {robot!r} {what}; check the "
                                f"robot's lengths (m) and noise std (m) for values far off a robot's scale.")
    return B


def evaluate(model: KinematicModel, plan: Plan | NDArray[np.float64],
             bounds: C.Bounds | None = None, check_limits: bool = True, *,
             prior: Any = None, task: Any = None, where: str = "evaluate") -> Evaluation:
    """Evaluate a plan on a robot (the value layer; :func:`optdesign.evaluate` also reads files).

    Parameters
    ----------
    model : KinematicModel
    plan : Plan or array (m, n)
        Poses in radians (metres for prismatic joints).
    bounds : Bounds, optional
        Upper bounds to measure efficiency against; default: the model's
        closed-form bounds (Hadamard for planar chains), else none.
    check_limits : bool
        Reject poses outside the joint limits (default True).
    prior : Prior, optional
        Information known before these poses (:mod:`optdesign.prior`): the figures are then
        those of prior and poses together (posterior std, criteria of ``M0 + M``).
    task : LinearCriterion, optional
        The task-pose criterion (:mod:`optdesign.task`): reports the RMS task error.
    where : str
        The function or command named in error messages (``"simulate"``, ``"plot"``, ...).

    Raises
    ------
    PlanError
        Wrong shape, non-finite values, or a pose outside the limits.
    NotIdentifiableError
        The plan's information matrix is singular.
    """
    if not isinstance(model, KinematicModel):
        raise InvalidInputError(f"The 'model' parameter of {where} must be a KinematicModel, a robot "
                                f"file path or an example name. Got {type(model).__name__} instead.")
    tol = 1e-9 if check_limits else np.inf
    q = plan.check_for(model, where, tol) if isinstance(plan, Plan) else \
        model.check_plan(plan, where, tol=tol)
    m, p = q.shape[0], model.n_params
    if prior is None and m < poses_needed(model):
        raise NotIdentifiableError(
            f"A plan of {m} pose(s) gives {m * model.n_meas} measurements for {p} parameters of "
            f"{model.name!r}: at least {poses_needed(model)} poses are needed.")
    stations, rule = plan_stations(model, plan, q, where)
    B = model.weighted_jacobian(q) if stations is None else model.weighted_jacobian(q, stations)
    M = C.information_matrix(finite_blocks(B, model.name, where))
    if prior is not None:
        M = M + prior.information
    cov = C.covariance(M, model.param_names)
    scales = model.param_scales
    if bounds is None:
        bounds = default_bounds(model, m, prior)
    ld = C.log_det(M)
    a = C.a_value(M, scales)
    s = 1.0 / scales
    ev = np.linalg.eigvalsh(M * s[:, None] * s[None, :])
    return Evaluation(
        robot=model.name,
        params=model.param_names,
        param_kinds=model.param_kinds,
        std=readonly(np.sqrt(np.diag(cov))),
        covariance=readonly(cov),
        q=q,
        joint_names=model.joint_names,
        log_det=ld,
        a_value=a,
        e_value=float(ev[0]),
        condition_number=float(ev[-1] / ev[0]),
        d_efficiency=None if bounds is None else C.d_efficiency(ld, bounds.log_det_max, p),
        a_efficiency=None if bounds is None else C.a_efficiency(a, bounds.a_min),
        bounds=bounds,
        eq4_residual=_eq4(model, q),
        prior_std=None if prior is None else prior.std,
        prior_source=None if prior is None else prior.source,
        task_rms_m=None if task is None else float(np.sqrt(task.value(M, scales))),
        stations=None if stations is None else tuple(int(v) for v in stations),
        station_rule=rule,
    )


def plan_stations(model: KinematicModel, plan: Any, q: NDArray[np.float64],
                  where: str = "evaluate") -> tuple[NDArray[np.int64] | None, str | None]:
    """The station of each pose and where it comes from: the plan's (``"plan"``), or each pose's
    nearest (``"nearest"``, a plan that names none); (None, None) with fewer than 2 stations.

    A plan naming stations for a robot with one station or none is refused (one line).
    """
    noise = model.noise_model
    given = getattr(plan, "stations", None)
    S = 0 if noise is None else int(noise.n_stations)
    if S < 2:
        if given is not None and any(int(v) != 0 for v in given):
            raise PlanError(f"The plan given to {where} names tracker stations; robot {model.name!r} "
                            f"has {'one station' if S == 1 else 'no tracker noise model'}.")
        return None, None
    if given is not None:
        return noise.check_stations(given, q.shape[0], f"the plan given to {where}"), "plan"
    npos = model._position_count()
    pts = np.asarray(model.measure(q), dtype=float)[:, :npos].reshape(q.shape[0], -1, 3)
    return np.asarray(noise.assign(pts), dtype=np.int64), "nearest"


def position_rows(model: KinematicModel) -> tuple[NDArray[np.int64], int]:
    """Indices of the measured rows that are positions (x, y, z of each marker), and the marker count.

    Orientation rows of a pose measurement (rx, ry, rz) are left out, so rho stays a length.
    """
    import re

    rows = np.array([i for i, n in enumerate(model.meas_names) if re.fullmatch(r"[xyz]\d*", n)], dtype=np.int64)
    letters = {model.meas_names[i][0] for i in rows}
    markers = max(1, len(rows) // max(1, len(letters)))
    return rows, markers


def position_error_rms(model: KinematicModel, cov: NDArray[np.float64],
                       q: NDArray[np.float64]) -> NDArray[np.float64]:
    """RMS error of the measured point after calibration, at each pose of ``q`` (m, n).

    ``rho(q) = sqrt(trace(J_p(q) C J_p(q)^T) / n_markers)`` with C the parameter
    covariance and J_p the position rows of the measurement Jacobian: the
    root-mean-square length of the predicted position error that the
    identification noise leaves at pose q (the seed paper's rho, Fig. 1),
    averaged over the markers. Metres. Vectorised over poses.
    """
    rows, markers = position_rows(model)
    J = model.jacobian(np.atleast_2d(q))[:, rows, :]
    J[:, :, model.nuisance_mask] = 0.0  # the robot's error, not the tracker station's frame
    return np.sqrt(np.einsum("kri,ij,krj->k", J, np.asarray(cov, dtype=float), J) / markers)


def format_std(value: float, kind: str) -> tuple[str, str]:
    """A std in display units: (number, unit) with mm for lengths and mdeg for angles."""
    if kind == "angle":
        return f"{np.degrees(value) * 1e3:#.3g}", "mdeg"
    return f"{value * 1e3:#.3g}", "mm"


def format_evaluation(ev: Evaluation, title: str | None = None) -> str:
    """A readable table of an evaluation (std in mm and mdeg)."""
    lines = [title or f"Plan of {ev.n_poses} poses on robot {ev.robot!r}", ""]
    if ev.prior_source is not None:
        lines[-1:] = [f"  with prior information: {ev.prior_source}", ""]
    w = max(len(n) for n in (*ev.params, "parameter"))
    if ev.prior_std is not None:
        lines.append(f"  {'parameter':<{w}}  {'prior':>9}  {'posterior':>9}  unit")
        for name, kind, s0, s in zip(ev.params, ev.param_kinds, ev.prior_std, ev.std):
            num0, _ = format_std(float(s0), kind)
            num, unit = format_std(float(s), kind)
            lines.append(f"  {name:<{w}}  {num0:>9}  {num:>9}  {unit}")
    else:
        lines.append(f"  {'parameter':<{w}}  {'std':>9}  unit")
        for name, kind, s in zip(ev.params, ev.param_kinds, ev.std):
            num, unit = format_std(float(s), kind)
            lines.append(f"  {name:<{w}}  {num:>9}  {unit}")
    lines.append("")

    def pct(x: float | None) -> str:
        return "n/a (no bound known)" if x is None else f"{x:.6f}"

    def src(b: C.Bounds | None, name: str) -> str:
        if b is None or b.value(name) is None:
            return ""
        kind = "" if b.kind_of(name) == C.PROVEN else ", an estimate"
        return f" (vs {b.sources.get(name, b.source)} bound{kind})"

    lines.append(f"  D-efficiency{src(ev.bounds, 'D')}: {pct(ev.d_efficiency)}")
    lines.append(f"  A-efficiency{src(ev.bounds, 'A')}: {pct(ev.a_efficiency)}")
    if ev.box_bounds is not None:
        for name, eff in (("D", ev.box_d_efficiency), ("A", ev.box_a_efficiency)):
            if eff is not None:
                lines.append(f"  {name}-efficiency (vs proven {ev.box_bounds.sources.get(name, ev.box_bounds.source)} "
                             f"bound over the joint box, the cell ignored: a lower estimate): {eff:.6f}")
    lines.append(f"  log det M:            {ev.log_det:.6f}")
    lines.append(f"  A-value (scaled):     {ev.a_value:.6e} m^2")
    lines.append(f"  condition number:     {ev.condition_number:.4g}")
    if ev.eq4_residual is not None:
        lines.append(f"  eq. (4) residual:     {ev.eq4_residual:.3e}")
    if ev.station_rule is not None:
        lines.append("  tracker stations:     " + ("the plan's (its station column)" if ev.station_rule == "plan"
                                                   else "each pose from its nearest (the plan names none)"))
    if ev.task_rms_m is not None:
        lines.append(f"  RMS task error:       {ev.task_rms_m * 1e3:.4g} mm (sqrt of the I-criterion)")
    if ev.i_efficiency is not None:
        src_i = ev.bounds.sources.get("I", ev.bounds.source) if ev.bounds is not None else ""
        lines.append(f"  I-efficiency (vs {src_i} bound): {ev.i_efficiency:.6f}")
    return "\n".join(lines)
