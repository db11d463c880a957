"""Compensation: the joint values that make the calibrated robot reach its nominal targets.

A controller holds the nominal kinematics: sent joint values ``q``, it expects the marker (the
tool point) at ``p_nominal(q)``, the calibrated robot puts it at ``p_calibrated(q)``.
:func:`compensate` returns ``q*`` with ``p_calibrated(q*) = p_nominal(q)`` (the "filtered
targets" of commercial calibration software), or ``p_calibrated(q*) = x`` for Cartesian
targets ``x`` given with their nominal joint values as the start. For a pose measurement the
tool frame's orientation is matched too. Both models live in the robot's frame (the calibrated
file keeps the nominal base; the device frame is not involved).

The solve is Newton on all targets at once: the joint Jacobian of every target analytic and
batched (the model's own screw Jacobian, on a copy of the chain whose parameters are the joint
values), the minimum-norm step
``dq = J^T (J J^T)^-1 r`` (a redundant arm stays near its nominal joint values), a few steps.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._threads import with_single_blas_thread
from ._validation import AnyOf, Instance, Int, Real, StrPath, validate_params
from .errors import InvalidInputError
from .models import KinematicModel

__all__ = ["compensate", "CompensateResult", "read_targets", "nominal_of"]

#: Joint step of the central differences (rad or m).
_H = 1e-7

#: A Cartesian target left further than this after the Newton steps is out of reach (m).
REACH_TOL_M = 1e-6


@dataclass(frozen=True, eq=False)
class CompensateResult:
    """Compensated joint values (SI) and how well they reach the targets.

    Attributes
    ----------
    q : ndarray (N, n)
        Joint values to send, radians (m for prismatic joints).
    q_nominal : ndarray (N, n)
        The nominal joint values (the start).
    targets : ndarray (N, 3) or (N, 6)
        The target positions (and, for a pose, the nominal tool rotation vector).
    error_m : ndarray (N,)
        Distance of the calibrated robot's point at ``q`` from its target.
    error_rad : ndarray (N,) or None
        Orientation error (pose measurement).
    converged : int
        Targets reached within ``tol``.
    status : {"converged", "user_limit"}
    iterations : int
    elapsed_s : float
    """

    q: NDArray[np.float64]
    q_nominal: NDArray[np.float64]
    targets: NDArray[np.float64]
    error_m: NDArray[np.float64]
    error_rad: NDArray[np.float64] | None
    converged: int
    status: str
    iterations: int
    elapsed_s: float
    joint_names: tuple[str, ...] = field(default=())
    robot: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {"robot": self.robot, "status": self.status, "n_targets": int(self.q.shape[0]),
                "converged": self.converged, "iterations": self.iterations,
                "max_error_m": float(np.max(self.error_m)),
                "max_error_rad": None if self.error_rad is None else float(np.max(self.error_rad)),
                "max_correction": float(np.max(np.abs(self.q - self.q_nominal))),
                "elapsed_s": self.elapsed_s}


def _point(model: KinematicModel, q: NDArray[np.float64], marker: int) -> NDArray[np.float64]:
    """The target rows of ``model`` at ``q``: a marker (N, 3), or the tool's position and rotation
    matrix flattened (N, 12) for a pose measurement."""
    full = getattr(model, "full", model)
    if getattr(full, "measurement", "position") == "pose":
        T = full.flange(q)
        return np.concatenate([T[:, :3, 3], T[:, :3, :3].reshape(-1, 9)], axis=1)
    return model.measure(q)[:, 3 * marker:3 * marker + 3]


def _error(p: NDArray[np.float64], target: NDArray[np.float64]) -> NDArray[np.float64]:
    """The residual rows: position difference, and for poses the rotation vector of R R_target^T."""
    if p.shape[1] == 3:
        return p - target
    from ._identify_fit import matrix_rotvec

    R, Rt = p[:, 3:].reshape(-1, 3, 3), target[:, 3:].reshape(-1, 3, 3)
    return np.concatenate([p[:, :3] - target[:, :3], matrix_rotvec(R @ np.swapaxes(Rt, 1, 2))], axis=1)


def _joint_model(model: KinematicModel, marker: int) -> Any:
    """The chain with one parameter per joint, on the joint's own op, and only ``marker``: its
    parameter Jacobian is the joint Jacobian (a joint's value and its offset enter the same op),
    analytic and batched. None when a joint drives several ops (mimic joints): then differences."""
    import dataclasses

    full = getattr(model, "full", model)
    if not hasattr(full, "ops"):
        return None
    joints = [op.joint for op in full.ops if op.joint >= 0]
    if sorted(joints) != list(range(full.n_joints)) or any(
            op.joint >= 0 and op.joint_scale != 1.0 for op in full.ops):
        return None
    ops = tuple(dataclasses.replace(op, param=op.joint if op.joint >= 0 else -1) for op in full.ops)
    markers = np.asarray(full.markers)[marker:marker + 1] if full.measurement == "position" else full.markers
    sig = np.asarray(full.noise_std)[:6] if full.measurement == "pose" else np.asarray(full.noise_std)[:3]
    return dataclasses.replace(full, ops=ops, param_names=tuple(f"j{i}" for i in range(full.n_joints)),
                               param_kinds=tuple("angle" if t == "revolute" else "length"
                                                 for t in full.joint_types),
                               markers=markers, marker_params=False, noise_std=sig, _cache={})


def _joint_jacobian(model: KinematicModel, jm: Any, q: NDArray[np.float64], target: NDArray[np.float64],
                    marker: int) -> NDArray[np.float64]:
    if jm is not None:
        return jm.jacobian(q)
    n = q.shape[1]
    J = np.empty((q.shape[0], 3 if target.shape[1] == 3 else 6, n))
    for j in range(n):
        dq = np.zeros(n)
        dq[j] = _H
        J[:, :, j] = (_error(_point(model, q + dq, marker), target)
                      - _error(_point(model, q - dq, marker), target)) / (2 * _H)
    return J


def _newton(model: KinematicModel, q0: NDArray[np.float64], target: NDArray[np.float64], marker: int,
            tol: float, max_iter: int) -> tuple[NDArray[np.float64], NDArray[np.float64], int]:
    q = q0.copy()
    jm = _joint_model(model, marker)
    r = _error(_point(model, q, marker), target)
    it = 0
    for it in range(1, max_iter + 1):
        active = np.flatnonzero(np.max(np.abs(r), axis=1) > tol)
        if active.size == 0:
            return q, r, it - 1
        qa = q[active]
        J = _joint_jacobian(model, jm, qa, target[active], marker)
        JJt = J @ np.swapaxes(J, 1, 2) + 1e-14 * np.eye(r.shape[1])
        step = np.einsum("kji,kj->ki", J, np.linalg.solve(JJt, r[active][:, :, None])[:, :, 0])
        q[active] = qa - step
        r[active] = _error(_point(model, q[active], marker), target[active])
    return q, r, it


def _floats(val: Any, what: str) -> NDArray[np.float64]:
    try:
        return np.array(val, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"compensate: '{what}' must be an array of numbers.") from None


def nominal_of(calibrated: str | Path) -> KinematicModel:
    """The nominal robot a calibrated robot file names in its ``[calibration]`` table."""
    from .io import load_robot
    from .io.calibration import calibration_of

    tab = calibration_of(calibrated)
    if not tab or "nominal" not in tab:
        raise InvalidInputError(f"{calibrated} has no [calibration] nominal = ... (it is not a file "
                                "written by optdesign identify --out); give the nominal robot.")
    ref = Path(calibrated).parent / tab["nominal"]
    return load_robot(ref if ref.is_file() else tab["nominal"])


def read_targets(model: KinematicModel, path: str | Path,
                 robots: tuple[str, ...] = ()) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Targets from a CSV: the nominal joint columns, optionally ``x_m, y_m, z_m`` (Cartesian targets).

    A ``# robot:`` line naming none of ``robots`` (default the model's name) is refused.
    """
    from .formats.measurements import POSITION_COLUMNS, _joint_columns, _numbers
    from .formats.plan_formats import _csv_rows, read_plan_text
    from .errors import PlanError

    where = str(path)
    if not Path(path).is_file():
        raise InvalidInputError(f"Targets file {path} does not exist.")
    try:
        meta, rows = _csv_rows(read_plan_text(path), where)
    except PlanError as e:
        raise InvalidInputError(str(e).replace("Plan file", "Targets file")) from None
    other = meta.get("robot")
    if other and other not in (robots or (model.name,)):
        raise InvalidInputError(f"Targets file {where} is of robot {other!r}, not {model.name!r}.")
    header = [h.strip() for h in rows[0]]
    other = [h for h in header if h in ("marker", "rx_rad", "ry_rad", "rz_rad")]
    if other:
        raise InvalidInputError(f"Targets file {where}: unexpected column(s) {', '.join(other)}; give the "
                                "nominal joint values and optionally x_m, y_m, z_m.")
    if not rows[1:]:
        raise InvalidInputError(f"Targets file {where} has no targets.")
    jidx, deg = _joint_columns(header, model.joint_names, where)
    data = _numbers(rows[1:], len(header), where)
    q = np.radians(data[:, jidx]) if deg else data[:, jidx]
    has = [c in header for c in POSITION_COLUMNS]
    if any(has) and not all(has):
        raise InvalidInputError(f"Targets file {where}: Cartesian targets need all of x_m, y_m, z_m.")
    xyz = data[:, [header.index(c) for c in POSITION_COLUMNS]] if all(has) else None
    return q, xyz


@with_single_blas_thread
@validate_params({"calibrated": AnyOf(Instance(KinematicModel, what="a KinematicModel"), StrPath()),
                  "marker": Int(1, None), "tol": Real(0.0, None, closed="right"),
                  "max_iter": Int(1, 1000)})
def compensate(calibrated: KinematicModel | str | Path, targets: Any, *, nominal: Any = None,
               positions: Any = None, marker: int = 1, tol: float = 1e-10,
               max_iter: int = 30) -> CompensateResult:
    """Joint values under the calibrated robot that reach what the nominal robot would reach.

    Parameters
    ----------
    calibrated : KinematicModel or path
        The calibrated robot (a file written by ``optdesign identify --out``, or a model).
    targets : path or array (N, n)
        Nominal joint values (a CSV of joint columns, optionally with ``x_m, y_m, z_m``).
    nominal : KinematicModel or path, optional
        The nominal robot; default the one the calibrated file names.
    positions : array (N, 3), optional
        Cartesian targets (robot frame, m) for the joint values of ``targets`` as the start.
    marker : int
        The marker that is the tool point (1..k), position measurement.
    tol : float
        Target accuracy (m, and rad for a pose).
    max_iter : int
        Most Newton steps.

    Returns
    -------
    CompensateResult

    Raises
    ------
    InvalidInputError
        Bad targets (unknown or missing columns, non-finite values, another robot's file), or
        Cartesian targets the calibrated robot does not reach (out of reach).
    """
    from .io import load_robot

    t0 = time.perf_counter()
    cal = calibrated if isinstance(calibrated, KinematicModel) else load_robot(calibrated)
    if nominal is None:
        if isinstance(calibrated, KinematicModel):
            raise InvalidInputError("compensate: give the nominal robot (nominal=...) with a calibrated model.")
        nominal = nominal_of(calibrated)
    nom = nominal if isinstance(nominal, KinematicModel) else load_robot(nominal)
    if tuple(nom.joint_names) != tuple(cal.joint_names):
        raise InvalidInputError(f"compensate: the nominal robot's joints {list(nom.joint_names)} are not "
                                f"the calibrated robot's {list(cal.joint_names)}.")
    if isinstance(targets, (str, Path)):
        q_nom, xyz = read_targets(cal, targets, (cal.name, nom.name))
    else:
        q_nom, xyz = _floats(targets, "targets"), None
    if positions is not None:
        xyz = _floats(positions, "positions")
    if q_nom.ndim != 2 or q_nom.shape[1] != cal.n_joints or not np.all(np.isfinite(q_nom)):
        raise InvalidInputError(f"compensate: targets must be finite (N, {cal.n_joints}) joint values.")
    k = int(np.asarray(getattr(getattr(cal, "full", cal), "markers", np.zeros((1, 3)))).shape[0])
    if marker > k:
        raise InvalidInputError(f"compensate: marker {marker} of a robot with {k} marker(s).")
    target = _point(nom, q_nom, marker - 1)
    if xyz is not None:
        if xyz.shape != (q_nom.shape[0], 3) or not np.all(np.isfinite(xyz)):
            raise InvalidInputError("compensate: Cartesian targets must be finite (N, 3) positions, one per start.")
        target = target.copy()
        target[:, :3] = xyz
    q, r, it = _newton(cal, q_nom, target, marker - 1, float(tol), int(max_iter))
    err = np.linalg.norm(r[:, :3], axis=1)
    far = np.flatnonzero(~(err <= REACH_TOL_M))   # NaN too
    if xyz is not None and far.size:
        raise InvalidInputError(
            f"compensate: {far.size} of {q.shape[0]} Cartesian targets are out of reach of the calibrated "
            f"robot from their joint values (first: target {far[0] + 1}, {err[far[0]]:.3g} m away after "
            f"{it} Newton steps).")
    err_rad = np.linalg.norm(r[:, 3:], axis=1) if r.shape[1] > 3 else None
    ok = int(np.sum(np.max(np.abs(r), axis=1) <= tol))
    return CompensateResult(q=q, q_nominal=q_nom, targets=target[:, :3] if r.shape[1] == 3 else target,
                            error_m=err, error_rad=err_rad, converged=ok,
                            status="converged" if ok == q.shape[0] else "user_limit", iterations=it,
                            elapsed_s=time.perf_counter() - t0, joint_names=tuple(cal.joint_names),
                            robot=cal.name)
