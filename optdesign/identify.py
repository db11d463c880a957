"""Identify a robot's geometry from measurements: the calibration the design was made for.

:func:`identify` fits the same model, noise and identifiable base parameters the design
used (:mod:`optdesign._identify_fit` says how the unknown device frame enters), and returns an
:class:`IdentifyResult`: every geometric value nominal / identified / deviation with its std
from the covariance (the design's noise model) beside the a-posteriori std, the residuals, the
outliers by a stated test, and what stays fixed at nominal. ``--out`` writes the calibrated
robot file (:mod:`optdesign._calibrated_file`); ``validate=`` reports the error on held-out
measurements before and after.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._identify_fit import FitOutcome, FitProblem, _measurement, fit_problem, kabsch, solve_fit
from ._identify_report import format_identify
from ._threads import with_single_blas_thread
from ._validation import AnyOf, Instance, Options, Real, StrPath, validate_params
from .errors import InvalidInputError
from .formats.measurements import MeasurementTable, as_table, parse_measurements
from .models import KinematicModel
from .models.planar import PlanarModel

__all__ = ["identify", "IdentifyResult", "GeometricValue", "format_identify", "read_measurements",
           "OUTLIER_THRESHOLD", "LOSSES"]

#: A measured coordinate whose studentised residual exceeds this (in noise std) is an outlier.
OUTLIER_THRESHOLD = 5.0
#: Loss functions of the fit (``scipy.optimize.least_squares``).
LOSSES = ("linear", "soft_l1", "huber", "cauchy", "arctan")


@dataclass(frozen=True)
class GeometricValue:
    """One geometric value of the robot: nominal, identified, deviation (SI: m or rad)."""

    name: str
    param: str
    kind: str
    nominal: float
    identified: float
    deviation: float
    std: float | None
    std_aposteriori: float | None
    status: str

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "param": self.param, "kind": self.kind, "nominal": self.nominal,
                "identified": self.identified, "deviation": self.deviation, "std": self.std,
                "std_aposteriori": self.std_aposteriori, "status": self.status}


@dataclass(frozen=True, eq=False)
class IdentifyResult:
    """Outcome of :func:`identify`; SI units (m, rad) everywhere.

    Attributes
    ----------
    robot, source : str
    status : {"converged", "user_limit"}
    message : str
    loss : str
    n_poses, n_coordinates : int
    param_names : tuple of str
        The parameters fitted besides the device frame (the design's base parameters).
    params, std, std_aposteriori : ndarray
        Their identified deviations and std (design noise model / scaled by the a-posteriori noise).
    full_params : ndarray (p,)
        Deviations of every parameter of the full model (fixed ones 0).
    device_frame : ndarray (4, 4)
        Robot frame -> device frame (the measurements' frame); (3, 3) for a planar chain.
    device_std : ndarray (6,)
        Std of the device frame's small rotation (rad) and translation (m); (3,) in a plane.
    noise_factor : float
        A-posteriori noise / design noise: ``sqrt(RSS / (N - p))`` of the weighted residuals.
    geometry : tuple of GeometricValue
    residual_rms_m, residual_max_m : float
        RMS and max over the measured points of the position residual's length.
    residual_rms_rad : float or None
        Pose measurement: RMS of the orientation residual's angle.
    pose_residual_m : ndarray (m,)
        Each pose's largest position residual.
    outliers : tuple of dict
        ``{"pose", "row", "coordinate", "studentised"}``: |studentised residual| > threshold.
    outlier_test : str
    fixed : tuple of str
        What stays at nominal, and why.
    validation : dict or None
        Held-out RMS / max position error before (nominal, registered) and after, and
        ``accuracy_rms_m``: the after RMS with the noise's share removed
        (``sqrt(mean |e|^2 - trace(noise covariance))``), the estimate a validation design
        (:func:`optdesign.design_validation`) is made for.
    elapsed_s : float
    """

    robot: str
    source: str
    status: str
    message: str
    loss: str
    n_poses: int
    n_coordinates: int
    param_names: tuple[str, ...]
    params: NDArray[np.float64]
    std: NDArray[np.float64]
    std_aposteriori: NDArray[np.float64]
    full_params: NDArray[np.float64]
    device_frame: NDArray[np.float64]
    device_std: NDArray[np.float64]
    noise_factor: float
    geometry: tuple[GeometricValue, ...]
    residual_rms_m: float
    residual_max_m: float
    residual_rms_rad: float | None
    pose_residual_m: NDArray[np.float64]
    outliers: tuple[dict[str, Any], ...]
    outlier_test: str
    fixed: tuple[str, ...]
    validation: dict[str, Any] | None
    nfev: int
    elapsed_s: float
    model: KinematicModel = field(repr=False)
    problem: FitProblem = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict, SI units (keys naming another unit say so)."""
        per = {n: float(v) for n, v in zip(self.param_names, self.params)}
        return {
            "robot": self.robot, "source": self.source, "status": self.status, "message": self.message,
            "loss": self.loss, "n_poses": self.n_poses, "n_coordinates": self.n_coordinates,
            "params": per,
            "std": {n: float(v) for n, v in zip(self.param_names, self.std)},
            "std_aposteriori": {n: float(v) for n, v in zip(self.param_names, self.std_aposteriori)},
            "noise_factor": self.noise_factor,
            "device_frame": np.asarray(self.device_frame).tolist(),
            "device_std": {n: float(v) for n, v in zip(self.problem.device_names, self.device_std)},
            "geometry": [g.to_dict() for g in self.geometry],
            "residual_rms_m": self.residual_rms_m, "residual_max_m": self.residual_max_m,
            "residual_rms_rad": self.residual_rms_rad,
            "pose_residual_m": np.asarray(self.pose_residual_m).tolist(),
            "outliers": list(self.outliers), "outlier_test": self.outlier_test,
            "fixed": list(self.fixed), "validation": self.validation,
            "nfev": self.nfev, "elapsed_s": self.elapsed_s,
        }

    def predict(self, q: Any) -> NDArray[np.float64]:
        """Measurements the identified robot predicts at poses ``q`` (m, n), device frame.

        Position: (m, 3k) marker rows; pose: (m, 6) position and the tool's rotation vector.
        """
        from ._identify_fit import matrix_rotvec

        qa = np.atleast_2d(np.asarray(q, dtype=float))
        d = self.problem.dim
        R, t = self.device_frame[:d, :d], self.device_frame[:d, d]
        pred = self.problem.predict_from(self.problem.chain(self.full_params, qa), R, t)
        if _measurement(self.problem.full) == "pose":
            return np.concatenate([pred[:, :3], matrix_rotvec(pred[:, 3:].reshape(-1, 3, 3))], axis=1)
        return pred


# -- reading measurements --------------------------------------------------------------------------
def read_measurements(model: KinematicModel, path: str | Path) -> MeasurementTable:
    """The measurement file ``path`` for ``model`` (see :mod:`optdesign.formats.measurements`)."""
    from .formats.plan_formats import _csv_rows, read_plan_text
    from .errors import PlanError

    from .io.examples import example_plan_path

    if not Path(path).is_file():
        shipped = example_plan_path(str(path))
        if shipped is None or shipped.parent.name != "measurements":
            raise InvalidInputError(f"Measurement file {path} does not exist (and no shipped measurement "
                                    "file has that name; see `optdesign examples`).")
        path = shipped
    where = str(path)
    try:
        meta, rows = _csv_rows(read_plan_text(path), where)
    except PlanError as e:
        raise InvalidInputError(str(e).replace("Plan file", "Measurement file")) from None
    other = meta.get("robot")
    if other and other != model.name:
        raise InvalidInputError(f"Measurement file {path} is of robot {other!r}, not {model.name!r}.")
    kind, k = _kind(model)
    return parse_measurements(rows[0], rows[1:], model.joint_names, kind, k, where)


def _kind(model: KinematicModel) -> tuple[str, int]:
    full = getattr(model, "full", model)
    if isinstance(full, PlanarModel):
        return "planar", 1
    kind = getattr(full, "measurement", "position")
    k = 1 if kind == "pose" else int(np.asarray(getattr(full, "markers", np.zeros((1, 3)))).shape[0])
    return kind, k


def _table(model: KinematicModel, measurements: Any, what: str) -> MeasurementTable:
    if isinstance(measurements, MeasurementTable):
        return measurements
    if isinstance(measurements, (str, Path)):
        return read_measurements(model, measurements)
    if isinstance(measurements, tuple) and len(measurements) == 2:
        kind, k = _kind(model)
        width = 6 if kind == "pose" else (2 if kind == "planar" else 3 * k)
        return as_table(measurements[0], measurements[1], model.n_joints, width)
    raise InvalidInputError(f"identify: '{what}' must be a measurement file or a pair (q, y) of arrays.")


def _load(robot: Any) -> tuple[KinematicModel, str | None]:
    if isinstance(robot, KinematicModel):
        return robot, None
    from .io import load_robot
    from .io.examples import example_path

    p = Path(robot)
    path = p if p.exists() else example_path(str(robot))
    return load_robot(robot), (str(path) if path is not None else None)


# -- the report's numbers ----------------------------------------------------------------------------
def _nominal_values(full: Any) -> NDArray[np.float64]:
    """The nominal value of each parameter's geometric quantity (0 for a frame's displacement)."""
    vals = np.zeros(full.n_params)
    if isinstance(full, PlanarModel):
        vals[:full.link_lengths.size] = full.link_lengths   # and 0 for the link orientations
        return vals
    for op in full.ops:
        if op.param >= 0 and op.kind in ("rot", "trans"):
            vals[op.param] = op.offset
    if full.marker_params:
        nc = full.n_params - 3 * full.markers.shape[0]
        vals[nc:] = np.asarray(full.markers, dtype=float).reshape(-1)
    return vals


def _value_name(param: str, k_markers: int) -> str:
    for prefix, name in (("dtheta_", "theta_offset_"), ("dalpha_", "alpha_"), ("dbeta_", "beta_"),
                         ("da_", "a_"), ("dd_", "d_"), ("dl_", "l_"), ("dth_", "link_angle_")):
        if param.startswith(prefix):
            return name + param[len(prefix):]
    if param.startswith("tool") and param[-3:] in ("_dx", "_dy", "_dz") and k_markers:
        return "marker" + param[4:-3] + "_" + param[-1]
    return param


def _fixed(prob: FitProblem) -> list[str]:
    out = [f"{', '.join(prob.absorbed)}: the base frame, absorbed by the device frame"] if prob.absorbed else []
    for name in prob.design.unidentifiable:
        if name in prob.absorbed:
            continue
        parts = prob.design.merges.get(name, ())
        how = ("no effect on the measurement" if not parts else
               "acts as " + " + ".join(f"{c:g}*{k}" if abs(c - 1) > 1e-9 else k for k, c in parts))
        out.append(f"{name}: {how}")
    out += [f"{name}: dependent on the device frame" for name in prob.device_dependent]
    return out


def _geometry(prob: FitProblem, x: NDArray[np.float64], std: NDArray[np.float64],
              std_post: NDArray[np.float64]) -> tuple[GeometricValue, ...]:
    full = prob.full
    nominal = _nominal_values(full)
    where = {int(j): i for i, j in enumerate(prob.chain_index)}
    k = full.markers.shape[0] if _measurement(full) == "position" and hasattr(full, "markers") else 0
    out = []
    for j, (name, kind) in enumerate(zip(full.param_names, full.param_kinds)):
        i = where.get(j)
        status = "identified" if i is not None else (
            "device frame" if name in prob.absorbed else "fixed at nominal")
        out.append(GeometricValue(
            name=_value_name(name, k), param=name, kind=kind, nominal=float(nominal[j]),
            identified=float(nominal[j] + x[j]), deviation=float(x[j]),
            std=None if i is None else float(std[i]),
            std_aposteriori=None if i is None else float(std_post[i]), status=status))
    return tuple(out)


def _position_errors(prob: FitProblem, pred: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """Length of the position residual of every pose and marker (m, k); NaN where not measured."""
    m = y.shape[0]
    d = (pred[:, :3] - y[:, :3]) if _measurement(prob.full) == "pose" else pred - y
    return np.linalg.norm(d.reshape(m, -1, prob.dim), axis=2)


def _snooping(J: NDArray[np.float64], e: NDArray[np.float64], threshold: float) -> dict[int, float]:
    """Iterative data snooping on a least-squares fit (residuals ``e`` in noise std, Jacobian ``J``).

    The coordinate of largest |studentised residual| ``e_i / sqrt(1 - h_ii)`` above ``threshold``
    is set aside, the fit is updated without it (one Gauss-Newton step: the model is linear at
    this scale), and the rest is tested again: one blunder no longer drags good coordinates over
    the threshold. Returns coordinate -> its studentised residual (predicted, for those set aside).
    """
    keep = np.ones(e.size, dtype=bool)
    flagged: dict[int, float] = {}
    while True:
        Jk = J[keep]
        C = np.linalg.pinv(Jk.T @ Jk)
        r = e - J @ (C @ (Jk.T @ e[keep]))                  # residuals of the fit on the kept rows
        h = np.einsum("ij,jk,ik->i", J, C, J)
        t = np.where(keep, r / np.sqrt(np.clip(1.0 - h, 1e-12, None)), r / np.sqrt(1.0 + h))
        for i in flagged:
            flagged[i] = float(t[i])
        cand = np.where(keep, np.abs(t), -1.0)
        i = int(np.argmax(cand))
        if cand[i] <= threshold or keep.sum() - 1 <= J.shape[1]:
            return flagged
        keep[i] = False
        flagged[i] = float(t[i])


def _rotation_rms(prob: FitProblem, fit: FitOutcome) -> float | None:
    if _measurement(prob.full) != "pose":
        return None
    rot = (fit.residual.reshape(-1, 6)[:, 3:] * prob.sigma[3:]) if prob.mask.all() else None
    return None if rot is None else float(np.sqrt(np.mean(np.sum(rot ** 2, axis=1))))


def _outliers(prob: FitProblem, fit: FitOutcome, table: MeasurementTable,
              threshold: float) -> tuple[dict[str, Any], ...]:
    flagged = _snooping(fit.jacobian, fit.residual, threshold)
    names = np.broadcast_to(np.asarray(prob.full.meas_names), prob.mask.shape)[prob.mask]
    poses = np.broadcast_to(np.arange(prob.mask.shape[0])[:, None], prob.mask.shape)[prob.mask]
    out = []
    for i in sorted(flagged):
        p = int(poses[i])
        out.append({"pose": p + 1, "row": int(np.flatnonzero(table.row_pose == p)[0]) + 1,
                    "coordinate": str(names[i]), "studentised": flagged[i]})
    return tuple(out)


def _validation(prob: FitProblem, fit: FitOutcome, held: MeasurementTable) -> dict[str, Any]:
    R, t = prob.device(fit.z)
    after = _position_errors(prob, prob.predict_from(prob.chain(prob.full_params(fit.z), held.q), R, t), held.y)
    before = _position_errors(prob, prob.predict_from(prob.chain(np.zeros(prob.full.n_params), held.q),
                                                      *_nominal_registration(prob)), held.y)

    def stats(a: NDArray[np.float64]) -> tuple[float, float]:
        v = a[np.isfinite(a)]
        return float(np.sqrt(np.mean(v ** 2))), float(np.max(v))

    (b_rms, b_max), (a_rms, a_max) = stats(before), stats(after)
    # The accuracy estimate of the validation design (optdesign.design_validation): the mean
    # squared error less the noise's share, each point's sum of its coordinates' variances.
    pose = _measurement(prob.full) == "pose"
    var = np.sum((prob.sigma[:3] if pose else prob.sigma).reshape(-1, prob.dim) ** 2, axis=1)
    seen = np.isfinite(after)
    excess = float(np.mean(after[seen] ** 2 - np.broadcast_to(var, after.shape)[seen]))
    return {"n_poses": int(held.q.shape[0]), "source": held.source, "before_rms_m": b_rms,
            "before_max_m": b_max, "after_rms_m": a_rms, "after_max_m": a_max,
            "accuracy_rms_m": math.sqrt(max(excess, 0.0))}


def _nominal_registration(prob: FitProblem) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The nominal robot's best device frame on the fitted data (least squares on the points)."""
    chain = prob.chain(np.zeros(prob.full.n_params))
    pose = _measurement(prob.full) == "pose"
    P = chain[:, :3, 3][:, None] if pose else chain
    Y = prob.y[:, :3].reshape(-1, 1, 3) if pose else prob.y.reshape(P.shape)
    seen = np.all(np.isfinite(Y), axis=2)
    return kabsch(P[seen], Y[seen])


# -- the public function --------------------------------------------------------------------------------
@with_single_blas_thread
@validate_params({"robot": AnyOf(Instance(KinematicModel, what="a KinematicModel"), StrPath()),
                  "loss": Options(*LOSSES), "f_scale": Real(0.0, None, closed="right"),
                  "outlier_threshold": Real(0.0, None, closed="right")})
def identify(robot: KinematicModel | str | Path, measurements: Any, *, loss: str = "linear",
             f_scale: float = 3.0, validate: Any = None,
             outlier_threshold: float = OUTLIER_THRESHOLD) -> IdentifyResult:
    """Identify the geometric parameters of ``robot`` from measurements.

    Parameters
    ----------
    robot : KinematicModel, or a robot file / shipped example name
        The nominal robot; its identifiable base parameters and noise model are the design's.
    measurements : path, or (q, y) arrays
        A measurement file (:mod:`optdesign.formats.measurements`), or poses ``q`` (m, n) and
        measurements ``y`` (m, r) in the model's row order (NaN: not measured).
    loss : {"linear", "soft_l1", "huber", "cauchy", "arctan"}
        ``linear`` is Levenberg-Marquardt; a robust loss uses the trust-region solver.
    f_scale : float
        The robust loss's inlier scale, in noise std.
    validate : path or (q, y), optional
        Held-out measurements: their error before (nominal robot) and after calibration.
    outlier_threshold : float
        Outlier test: |studentised residual| (design noise, leverage-corrected) above this.

    Returns
    -------
    IdentifyResult

    Raises
    ------
    InvalidInputError
        A bad measurement file (unknown or missing columns, non-numbers, NaN, another robot's file),
        too few poses for the parameters.
    NotIdentifiableError
        The measured poses do not identify the parameters.

    Examples
    --------
    >>> import optdesign, numpy as np
    >>> m = optdesign.load_example("ur5")
    >>> q = m.random_poses(30, 0)
    >>> res = optdesign.identify(m, (q, m.measure(q)))
    >>> res.residual_rms_m < 1e-9
    True
    """
    t0 = time.perf_counter()
    model, _ = _load(robot)
    table = _table(model, measurements, "measurements")
    prob = fit_problem(model, table.q, table.y)
    fit = solve_fit(prob, loss=loss, f_scale=float(f_scale))
    prob = fit.problem   # re-centred on the identified device frame
    n_res = fit.residual.size
    factor = float(math.sqrt(float(fit.residual @ fit.residual) / (n_res - prob.n_z)))
    std_all = np.sqrt(np.diag(fit.covariance))
    x = prob.full_params(fit.z)
    R, t = prob.device(fit.z)
    nd, d = prob.n_dev, prob.dim
    D = np.eye(d + 1)
    D[:d, :d], D[:d, d] = R, t
    pred = prob.predict_from(prob.chain(x), R, t)
    err = _position_errors(prob, pred, table.y)
    v = err[np.isfinite(err)]
    held = None if validate is None else _validation(prob, fit, _table(model, validate, "validate"))
    std = std_all[nd:]
    return IdentifyResult(
        robot=model.name, source=table.source, status=fit.status, message=fit.message, loss=loss,
        n_poses=int(table.q.shape[0]), n_coordinates=int(n_res),
        param_names=prob.names[nd:], params=fit.z[nd:].copy(), std=std, std_aposteriori=std * factor,
        full_params=x, device_frame=D, device_std=std_all[:nd], noise_factor=factor,
        geometry=_geometry(prob, x, std, std * factor),
        residual_rms_m=float(np.sqrt(np.mean(v ** 2))), residual_max_m=float(np.max(v)),
        residual_rms_rad=_rotation_rms(prob, fit),
        pose_residual_m=np.nanmax(np.where(np.isfinite(err), err, -np.inf), axis=1),
        outliers=_outliers(prob, fit, table, float(outlier_threshold)),
        outlier_test=(f"|studentised residual| > {float(outlier_threshold):g} (residual / (noise std * "
                      "sqrt(1 - leverage)), the design's noise model; iterative data snooping)"),
        fixed=tuple(_fixed(prob)), validation=held, nfev=fit.nfev,
        elapsed_s=time.perf_counter() - t0, model=model, problem=prob)
