"""The fit behind :func:`optdesign.identify`: which parameters, the device frame, the solve.

The measurements are in the measuring device's frame, which the robot file does not know.
The prediction of a measured point is ``y = R p(q, x) + t``: ``p`` the robot's measurement at
parameter deviations ``x`` (its own frame), ``(R, t)`` the device frame, a rigid motion found
first by registering the nominal chain on the data (Kabsch), then refined with the chain.

A rigid motion of the device frame moves every measured point as a displacement of the
robot's base does, so the device frame absorbs the 6 base parameters and whatever the
design's identifiable set merged into them; the parameters fitted are the design's base
parameters without the base frame's (the same model, noise and reduction as the design),
less any that the device frame makes dependent (checked on random poses, as the design's
reduction is). ``R = R0 exp([w])``: the fit works on the small rotation ``w`` and ``t``.

A planar chain (the paper's eq. 1) is measured in its plane: the points are 2-D, the device
frame a planar motion (one angle, two translations; :data:`PLANAR_DEVICE_NAMES`), whose
rotation the link orientation offsets ``dth_i`` make dependent together, so one of them is
kept at nominal (the first, by the same pivoted QR).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import InvalidInputError, NotIdentifiableError
from .models import KinematicModel
from .models.identifiability import BaseParameterModel, IdentifiabilityReport, identifiability_report
from .models.planar import PlanarModel
from .models.spatial import SerialModel

__all__ = ["FitProblem", "FitOutcome", "fit_problem", "solve_fit", "kabsch", "rotvec_matrix",
           "DEVICE_NAMES", "PLANAR_DEVICE_NAMES"]

#: Names of the device frame's six parameters: the small rotation w (rad), the translation t (m).
DEVICE_NAMES = ("device_rx", "device_ry", "device_rz", "device_x", "device_y", "device_z")
#: A planar chain's device frame in its plane: the rotation angle (rad), the translation (m).
PLANAR_DEVICE_NAMES = ("device_rz", "device_x", "device_y")

#: Central-difference step of the Jacobians (m or rad), as in the Monte-Carlo identification.
_FD_STEP = 1e-6

#: The nominal robot registered on the data further than this (RMS, m) is not the measured robot:
#: geometric errors are millimetres; a wrong robot, millimetres in x_m or a joint order is metres.
MAX_REGISTRATION_RMS_M = 0.05

#: Relative rank tolerance (on the column-scaled, noise-weighted Jacobian).
RANK_TOL = 1e-8


def rotvec_matrix(w: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrices of rotation vectors: (3,) -> (3, 3), (m, 3) -> (m, 3, 3)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(np.asarray(w, dtype=float)).as_matrix()


def matrix_rotvec(R: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation vectors of rotation matrices (the inverse of :func:`rotvec_matrix`)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(np.asarray(R, dtype=float)).as_rotvec()


def _rodrigues(w: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rotation matrix of one rotation vector (faster than scipy for a single one)."""
    th = float(np.linalg.norm(w))
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if th < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + (math.sin(th) / th) * K + ((1.0 - math.cos(th)) / th ** 2) * (K @ K)


def kabsch(P: NDArray[np.float64], Y: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The rigid motion ``(R, t)`` minimising ``sum |R p + t - y|^2`` over paired points (k, d)."""
    cp, cy = P.mean(axis=0), Y.mean(axis=0)
    H = (P - cp).T @ (Y - cy)
    U, _, Vt = np.linalg.svd(H)
    s = np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0
    R = Vt.T @ np.diag([1.0] * (P.shape[1] - 1) + [s]) @ U.T
    return R, cy - R @ cp


def _rot2(a: float) -> NDArray[np.float64]:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s], [s, c]])


#: d/da of a planar rotation by a, at a = 0, applied after R: ``R @ _SKEW2 @ p``.
_SKEW2 = np.array([[0.0, -1.0], [1.0, 0.0]])


def _measurement(full: Any) -> str:
    """``position`` or ``pose`` (a planar chain measures a position)."""
    return getattr(full, "measurement", "position")


def _dim(full: Any) -> int:
    """2 for a planar chain (points in its plane), 3 otherwise."""
    return 2 if isinstance(full, PlanarModel) else 3


def _angle_scale(full: Any) -> float:
    """Metres per radian of a frame rotation (the chain's reach), for the rank tests."""
    if isinstance(full, PlanarModel):
        return float(np.sum(full.link_lengths))
    return float(full.angle_scale_m)


def _planar_jacobian(full: PlanarModel, q: NDArray[np.float64], x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Jacobian (m, 2, 2n) of the planar chain's end at parameter deviations ``x`` (eq. 1)."""
    n = full.link_lengths.size
    theta = np.cumsum(np.atleast_2d(q), axis=1) + x[n:]
    c, s = np.cos(theta), np.sin(theta)
    lengths = full.link_lengths + x[:n]
    # dth_i turns link i alone (eq. 1: theta_i + dth_i)
    J = np.empty((theta.shape[0], 2, 2 * n))
    J[:, 0, :n], J[:, 1, :n] = c, s
    J[:, 0, n:], J[:, 1, n:] = -s * lengths, c * lengths
    return J


@dataclass(frozen=True, eq=False)
class FitProblem:
    """What is fitted: the chain, the parameters, the data and the starting device frame.

    ``chain_index`` are the full model's parameters fitted (besides the device frame);
    ``z = [w (3), t (3), x[chain_index]]`` (a planar chain: ``[angle, t (2), x[chain_index]]``).
    """

    full: Any
    design: IdentifiabilityReport
    chain_index: NDArray[np.int64]
    device_dependent: tuple[str, ...]
    absorbed: tuple[str, ...]
    q: NDArray[np.float64]
    y: NDArray[np.float64]
    mask: NDArray[np.bool_]
    sigma: NDArray[np.float64]
    R0: NDArray[np.float64]
    t0: NDArray[np.float64]

    @property
    def dim(self) -> int:
        """Coordinates of a measured point: 2 (planar chain) or 3."""
        return _dim(self.full)

    @property
    def n_dev(self) -> int:
        """Parameters of the device frame: 3 in a plane, 6 in space."""
        return 3 if self.dim == 2 else 6

    @property
    def n_z(self) -> int:
        return self.n_dev + self.chain_index.size

    def full_params(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        x = np.zeros(self.full.n_params)
        x[self.chain_index] = z[self.n_dev:]
        return x

    def device(self, z: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The device frame ``(R, t)`` of ``z``: robot frame -> device frame."""
        if self.dim == 2:
            return self.R0 @ _rot2(float(z[0])), self.t0 + z[1:3]
        return self.R0 @ _rodrigues(z[:3]), self.t0 + z[3:6]

    def recentred(self, z: NDArray[np.float64]) -> tuple["FitProblem", NDArray[np.float64]]:
        """The same problem with ``R0 <- R(z)``, ``t0 <- t(z)``, and the same point there (``w = t = 0``)."""
        import dataclasses

        R, t = self.device(z)
        z2 = z.copy()
        z2[:self.n_dev] = 0.0
        return dataclasses.replace(self, R0=R, t0=t), z2

    def chain(self, x: NDArray[np.float64], q: NDArray[np.float64] | None = None) -> Any:
        """The robot's measured points (position: (m, k, 3)) or tool frames ((m, 4, 4)) at ``x``."""
        q = self.q if q is None else q
        if _measurement(self.full) == "pose":
            return self.full.flange(q, x)
        return self.full.measure(q, x).reshape(q.shape[0], -1, self.dim)

    def predict_from(self, chain: Any, R: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        """Predicted measurement rows (m, r) in the device frame; pose rows hold the tool's rotation
        matrix flattened after the position (compared by :meth:`residual_of`)."""
        if _measurement(self.full) == "pose":
            pos = chain[:, :3, 3] @ R.T + t
            rot = R[None] @ chain[:, :3, :3]
            return np.concatenate([pos, rot.reshape(-1, 9)], axis=1)
        return (chain @ R.T + t).reshape(chain.shape[0], -1)

    def residual_of(self, pred: NDArray[np.float64], y: NDArray[np.float64] | None = None,
                    mask: NDArray[np.bool_] | None = None) -> NDArray[np.float64]:
        """Weighted residuals (prediction - measurement) / noise std of the observed rows, flat."""
        y = self.y if y is None else y
        mask = self.mask if mask is None else mask
        if _measurement(self.full) == "pose":
            Rp = pred[:, 3:].reshape(-1, 3, 3)
            Rm = rotvec_matrix(y[:, 3:6])
            rot = matrix_rotvec(Rp @ np.swapaxes(Rm, 1, 2))
            e = np.concatenate([pred[:, :3] - y[:, :3], rot], axis=1)
        else:
            e = pred - y
        return (e / self.sigma)[mask]

    def residual(self, z: NDArray[np.float64]) -> NDArray[np.float64]:
        R, t = self.device(z)
        return self.residual_of(self.predict_from(self.chain(self.full_params(z)), R, t))

    def shifted(self, x: NDArray[np.float64]) -> SerialModel:
        """The chain with the deviations ``x`` moved into its nominal values: its (nominal-point)
        analytic Jacobian is the Jacobian at ``x`` (each op still moves along its own axis)."""
        import dataclasses

        full = self.full
        ops = tuple(dataclasses.replace(op, offset=op.offset + x[op.param]) if op.param >= 0 and x[op.param]
                    else op for op in full.ops)
        markers = full.markers
        if full.marker_params:
            k = full.markers.shape[0]
            markers = np.asarray(full.markers) + x[full.n_params - 3 * k:].reshape(k, 3)
        return dataclasses.replace(full, ops=ops, markers=markers, _cache={})

    def jacobian(self, z: NDArray[np.float64], exact: bool = True) -> NDArray[np.float64]:
        """Jacobian of :meth:`residual`, analytic.

        The chain's columns are the shifted chain's (:meth:`shifted`; with ``exact=False`` the
        nominal chain's, whose columns differ by the relative size of the deviations, ~1e-3:
        enough for the solver's steps, not for the covariance), turned into the device frame.
        The device frame's columns are those of a small rotation after ``R`` (``R [e_i]x p``) and
        of the translation; at ``w = 0`` (:func:`solve_fit` re-centres there) they are exact. The
        rotation residual's derivative is the small rotation itself, to first order in the residual.
        """
        if self.dim == 2:
            return self._planar_jacobian(z, exact)
        R, t = self.device(z)
        x = self.full_params(z)
        chain = self.chain(x)
        m = self.q.shape[0]
        p = chain[:, None, :3, 3] if _measurement(self.full) == "pose" else chain   # (m, k, 3)
        k = p.shape[1]
        Jdev = np.zeros((m, k, 3, 6))
        for i in range(3):
            e = np.zeros(3)
            e[i] = 1.0
            Jdev[:, :, :, i] = np.cross(e, p) @ R.T
        Jdev[:, :, :, 3:] = np.eye(3)
        Jdev = Jdev.reshape(m, 3 * k, 6)
        if _measurement(self.full) == "pose":
            rot = np.zeros((m, 3, 6))
            rot[:, :, :3] = R
            Jdev = np.concatenate([Jdev, rot], axis=1)
        model = self.shifted(x) if exact else self.full
        Jc = model.jacobian(self.q)[:, :, self.chain_index]          # (m, r, c), robot frame
        r, c = Jc.shape[1], Jc.shape[2]
        # Every block of 3 rows (a marker, the tool position, the tool rotation) turns with R.
        Jd = np.einsum("ij,mbjc->mbic", R, Jc.reshape(m, r // 3, 3, c)).reshape(m, r, c)
        J = np.concatenate([Jdev, Jd], axis=2) / self.sigma[None, :, None]
        return J[self.mask]

    def _planar_jacobian(self, z: NDArray[np.float64], exact: bool) -> NDArray[np.float64]:
        """:meth:`jacobian` of a planar chain: the device frame's angle turns every point about
        the frame's origin (``R [[0, -1], [1, 0]] p``)."""
        R, _ = self.device(z)
        x = self.full_params(z)
        p = self.chain(x)                                            # (m, 1, 2)
        m = p.shape[0]
        Jdev = np.zeros((m, 2, 3))
        Jdev[:, :, 0] = p[:, 0] @ (R @ _SKEW2).T
        Jdev[:, :, 1:] = np.eye(2)
        Jc = _planar_jacobian(self.full, self.q, x if exact else np.zeros_like(x))[:, :, self.chain_index]
        J = np.concatenate([Jdev, np.einsum("ij,mjc->mic", R, Jc)], axis=2) / self.sigma[None, :, None]
        return J[self.mask]

    def scales(self) -> NDArray[np.float64]:
        """Metres per unit of each ``z`` entry (angles by the chain's lever arm), for ranks."""
        s = np.asarray(self.full.param_scales, dtype=float)
        rot = 1 if self.dim == 2 else 3
        return np.concatenate([np.full(rot, _angle_scale(self.full)), np.ones(self.n_dev - rot),
                               s[self.chain_index]])

    @property
    def device_names(self) -> tuple[str, ...]:
        return PLANAR_DEVICE_NAMES if self.dim == 2 else DEVICE_NAMES

    @property
    def names(self) -> tuple[str, ...]:
        return self.device_names + tuple(self.full.param_names[j] for j in self.chain_index)


def _device_columns(full: SerialModel, q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Jacobian (m, r, 6) of the measurement w.r.t. a small motion of the frame it is expressed in
    ((m, 2, 3) for a planar chain: its angle, then the translation)."""
    m = q.shape[0]
    if _dim(full) == 2:
        J2 = np.zeros((m, 2, 3))
        J2[:, :, 0] = full.measure(q) @ _SKEW2.T
        J2[:, :, 1:] = np.eye(2)
        return J2
    if _measurement(full) == "pose":
        p = full.flange(q)[:, None, :3, 3]
    else:
        p = full.measure(q).reshape(m, -1, 3)
    k = p.shape[1]
    J = np.zeros((m, k, 3, 6))
    for i in range(3):
        e = np.zeros(3)
        e[i] = 1.0
        J[:, :, :, i] = np.cross(e, p)
        J[:, :, i, 3 + i] = 1.0
    J = J.reshape(m, 3 * k, 6)
    if _measurement(full) == "pose":
        rot = np.zeros((m, 3, 6))
        rot[:, :, :3] = np.eye(3)
        J = np.concatenate([J, rot], axis=1)
    return J


def _split_chain_set(full: SerialModel, design: IdentifiabilityReport) -> tuple[list[int], list[str], list[str]]:
    """The design's base parameters the device frame leaves identifiable, those it makes dependent,
    and the base-frame parameters it absorbs (from a pivoted QR on the design's random poses)."""
    from scipy.linalg import qr

    names = full.param_names
    absorbed = [n for n in names if n.startswith("base_")]
    cand = [int(j) for j in design.base_index if not names[j].startswith("base_")]
    if isinstance(full, PlanarModel) and "dth_1" in names:
        # Turning the plane adds one angle to every link's orientation (exactly): the device
        # frame's angle and the first link's are one; the others are relative to it.
        return [j for j in cand if names[j] != "dth_1"], ["dth_1"], []
    q = full.random_poses(design.n_poses, np.random.default_rng(design.seed))
    w = 1.0 / np.asarray(full.noise_std, dtype=float)
    D = _device_columns(full, q) * w[None, :, None]
    D = D.reshape(-1, D.shape[2])
    D[:, :D.shape[1] // 2] /= _angle_scale(full)           # the rotation's columns
    Jc = (full.jacobian(q)[:, :, cand] * w[None, :, None]).reshape(-1, len(cand))
    Jc = Jc / np.asarray(full.param_scales, dtype=float)[cand]
    # Project out the device frame, then rank the rest (a dependent parameter leaves ~0 behind).
    Qd, _ = np.linalg.qr(D)
    resid = Jc - Qd @ (Qd.T @ Jc)
    _, Rr, piv = qr(resid, mode="economic", pivoting=True)
    d = np.abs(np.diag(Rr))
    ref = max(float(np.linalg.norm(Jc, axis=0).max()), 1e-300)
    rank = int(np.sum(d > design.tol * ref))
    kept = sorted(cand[i] for i in piv[:rank])
    dependent = [names[cand[i]] for i in sorted(piv[rank:])]
    return kept, dependent, absorbed


def fit_problem(model: KinematicModel, q: NDArray[np.float64], y: NDArray[np.float64]) -> FitProblem:
    """Set up the fit of ``model`` on poses ``q`` (m, n) and measurements ``y`` (m, r; NaN unseen).

    Raises
    ------
    InvalidInputError
        A model that is not a serial chain, too few measured coordinates for the parameters.
    NotIdentifiableError
        The measured poses do not identify the parameters (the rank is too low).
    """
    full = model.full if isinstance(model, BaseParameterModel) else model
    if not isinstance(full, (SerialModel, PlanarModel)):
        raise InvalidInputError(f"identify works on serial and planar chains (DH, MDH, URDF, planar "
                                f"robots); {model.name!r} is a {type(full).__name__}.")
    design = model.report if isinstance(model, BaseParameterModel) else identifiability_report(full)
    kept, dependent, absorbed = _split_chain_set(full, design)
    mask = np.isfinite(y)
    d, n_dev = _dim(full), 3 if _dim(full) == 2 else 6
    n_res, n_z = int(mask.sum()), n_dev + len(kept)
    if n_res <= n_z:
        per = 6 if _measurement(full) == "pose" else y.shape[1]
        need = -(-(n_z + 1) // per)
        raise InvalidInputError(
            f"identify: {q.shape[0]} measured pose(s) give {n_res} coordinates for {n_z} parameters "
            f"({n_dev} of them the device frame); measure at least {need} poses.")
    chain0 = (full.flange(q)[:, :3, 3][:, None] if _measurement(full) == "pose"
              else full.measure(q).reshape(q.shape[0], -1, d))
    yp = y[:, :3].reshape(q.shape[0], 1, 3) if _measurement(full) == "pose" else y.reshape(q.shape[0], -1, d)
    seen = np.all(np.isfinite(yp), axis=2)
    P, Y = chain0[seen], yp[seen]
    if P.shape[0] < 3 or np.linalg.matrix_rank(P - P.mean(axis=0), tol=1e-9) < d - 1:
        raise NotIdentifiableError("identify: the measured points coincide or lie on a line; the device "
                                   "frame cannot be registered (measure poses spread in space).")
    R0, t0 = kabsch(P, Y)
    rms = float(np.sqrt(np.mean(np.sum((P @ R0.T + t0 - Y) ** 2, axis=1))))
    if rms > MAX_REGISTRATION_RMS_M:
        raise InvalidInputError(
            f"identify: the nominal {model.name!r} registered on the measurements is {rms:.3g} m RMS away "
            f"(more than {MAX_REGISTRATION_RMS_M:g} m): the measurements are of another robot, in other "
            "units than metres, or with the joints in another order.")
    sigma = np.asarray(full.noise_std, dtype=float)
    prob = FitProblem(full=full, design=design, chain_index=np.asarray(kept, dtype=np.int64),
                      device_dependent=tuple(dependent), absorbed=tuple(absorbed), q=q, y=y, mask=mask,
                      sigma=sigma, R0=R0, t0=t0)
    _check_rank(prob)
    return prob


def _check_rank(prob: FitProblem) -> None:
    from scipy.linalg import qr

    J = prob.jacobian(np.zeros(prob.n_z), exact=False) / prob.scales()
    _, Rr, piv = qr(J, mode="economic", pivoting=True)
    d = np.abs(np.diag(Rr))
    rank = int(np.sum(d > RANK_TOL * d[0])) if d.size and d[0] > 0 else 0
    if rank < prob.n_z:
        lost = ", ".join(prob.names[j] for j in sorted(piv[rank:])[:6])
        raise NotIdentifiableError(
            f"identify: the {prob.q.shape[0]} measured poses identify only {rank} of the {prob.n_z} "
            f"parameters ({lost} not); measure more poses, e.g. designed with "
            "optdesign solve ROBOT --measured MEASUREMENTS.csv.")


@dataclass(frozen=True)
class FitOutcome:
    """The solution of :func:`solve_fit` (SI; ``z`` as in :class:`FitProblem`)."""

    z: NDArray[np.float64]
    residual: NDArray[np.float64]
    jacobian: NDArray[np.float64]
    covariance: NDArray[np.float64]
    nfev: int
    status: str
    message: str
    problem: FitProblem


def solve_fit(prob: FitProblem, loss: str = "linear", f_scale: float = 3.0,
              max_nfev: int = 200) -> FitOutcome:
    """Levenberg-Marquardt (``scipy.optimize.least_squares``) from the registered nominal robot.

    A robust ``loss`` needs the trust-region solver (``method="trf"``): MINPACK's LM takes the
    linear loss only. ``f_scale`` is in noise std (residuals are weighted).
    """
    from scipy.optimize import least_squares

    z0 = np.zeros(prob.n_z)
    method = "lm" if loss == "linear" else "trf"
    kw: dict[str, Any] = {} if loss == "linear" else {"loss": loss, "f_scale": f_scale}
    sol = least_squares(prob.residual, z0, jac=lambda z: prob.jacobian(z, exact=False), method=method,
                        x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=max_nfev, **kw)
    prob, z = prob.recentred(sol.x)
    J = prob.jacobian(z)
    s = prob.scales()
    Js = J / s
    U, sv, Vt = np.linalg.svd(Js, full_matrices=False)
    if sv[-1] <= RANK_TOL * sv[0]:
        raise NotIdentifiableError("identify: the information matrix is singular at the identified "
                                   "parameters; measure more poses.")
    cov = (Vt.T / sv ** 2) @ Vt / np.outer(s, s)
    ok = sol.status > 0
    status = "converged" if ok else "user_limit"
    msg = (f"{'Levenberg-Marquardt' if method == 'lm' else 'trust-region (robust loss ' + loss + ')'}: "
           f"{sol.message}")
    return FitOutcome(z=z, residual=prob.residual(z), jacobian=J, covariance=cov,
                      nfev=int(sol.nfev), status=status, message=msg, problem=prob)
