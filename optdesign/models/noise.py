"""The noise of a laser tracker: anisotropic along the line of sight, growing with range.

A tracker measures a marker's distance (interferometer or absolute distance meter) and two
angles (encoders). Its published accuracy is a distance term and a transverse term, each
``a + b * range``; the noise of one measured point is then the ellipsoid

    R = U diag(s_r^2, s_t^2, s_t^2) U^T,   s_r = a_r + b_r rho,   s_t = a_t + b_t rho,

with U's first column the unit line of sight ``u`` from the tracker to the marker and
``rho`` their distance. The whitening of the measurement Jacobian is the symmetric
``R^{-1/2} = I / s_t + (1 / s_r - 1 / s_t) u u^T`` (no transverse basis is needed), so that
``sum_k J_k^T R_k^{-1} J_k`` is the information matrix. It depends on the pose through the
marker's position, so the models apply it in the numpy weighted Jacobian and in its CasADi
form alike (:meth:`optdesign.models.base.KinematicModel.weighted_jacobian`).

The range is ``sqrt(|x - t|^2 + eps^2)`` with ``eps`` = :data:`RANGE_EPS_M`: smooth
everywhere (the NLP differentiates it), equal to the distance to far below a micrometre for
any real marker, and at a marker on the tracker (range 0) the line of sight vanishes
(``u = 0``) and the noise is isotropic with the transverse std ``a_t``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import readonly
from ..errors import RobotFileError

__all__ = ["TrackerNoise", "RANGE_EPS_M"]

#: Regularisation of the range (m): keeps R smooth at a marker on the tracker.
RANGE_EPS_M = 1e-6


def _pair(val: Any, key: str, where: str) -> tuple[float, float]:
    try:
        arr = np.array(val, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise RobotFileError(f"{where}: '{key}' must be [a_m, b_m_per_m] (std = a + b * range).") from None
    if arr.size != 2 or not np.all(np.isfinite(arr)):
        raise RobotFileError(f"{where}: '{key}' must be 2 finite numbers [a_m, b_m_per_m] "
                             f"(std = a + b * range); got {val!r}.")
    if arr[0] <= 0 or arr[1] < 0:
        raise RobotFileError(f"{where}: '{key}' = {arr.tolist()} must have a > 0 and b >= 0 "
                             "(std = a + b * range is a length at every range).")
    return float(arr[0]), float(arr[1])


@dataclass(frozen=True, eq=False)
class TrackerNoise:
    """Range-dependent anisotropic noise of the position rows, seen from tracker stations.

    Parameters
    ----------
    stations : array (S, 3)
        Tracker positions (m, the measurement frame, as ``[constraints.tracker]``).
    distance_std_m, transverse_std_m : (a, b)
        Std along and across the line of sight: ``a + b * range`` (m, m per m); a > 0, b >= 0.
    where : str
        Named in error messages.

    Examples
    --------
    >>> n = TrackerNoise([[2.0, 0, 0]], (1e-5, 3e-7), (1.5e-5, 6e-6))
    >>> W = n.point_whitening(np.array([[[0.0, 0, 0]]]))[0, 0]   # marker 2 m along -x
    >>> round(1 / W[0, 0], 9), round(1 / W[1, 1], 9)            # s_r, s_t
    (1.06e-05, 2.7e-05)
    """

    stations: Any
    distance_std_m: tuple[float, float]
    transverse_std_m: tuple[float, float]
    where: str = "measurement"

    def __post_init__(self) -> None:
        try:
            st = np.array(self.stations, dtype=float).reshape(-1, 3)
        except (TypeError, ValueError):
            raise RobotFileError(f"{self.where}: the tracker position must be [x, y, z] in metres.") from None
        if st.shape[0] < 1 or not np.all(np.isfinite(st)):
            raise RobotFileError(f"{self.where}: the tracker position must be finite [x, y, z] in metres.")
        object.__setattr__(self, "stations", readonly(st))
        object.__setattr__(self, "distance_std_m", _pair(self.distance_std_m, "distance_std_m", self.where))
        object.__setattr__(self, "transverse_std_m", _pair(self.transverse_std_m, "transverse_std_m",
                                                           self.where))

    @property
    def n_stations(self) -> int:
        """Number of tracker stations S."""
        return int(self.stations.shape[0])

    def key(self) -> str:
        """A string naming the noise exactly (for caches of compiled kernels and relaxations)."""
        return repr(("tracker", self.stations.tolist(), self.distance_std_m, self.transverse_std_m,
                     RANGE_EPS_M))

    # -- numpy ---------------------------------------------------------------------------------------
    def assign(self, points: NDArray[np.float64], stations: Any = None) -> NDArray[np.int64]:
        """The station measuring each pose (m,): ``stations`` (0-based, one per pose) when
        given, else the one nearest to its first marker (points (m, k, 3)).

        The nearest station is the rule of a plan that names none: a function of the pose,
        so that every method, bound and simulation sees the same measurement (the nearest is
        the one with the smallest noise, both stds growing with range). A design chooses
        each pose's station (:func:`optdesign._stations.choose_stations`) and its plan
        carries them.
        """
        if stations is not None:
            return self.check_stations(stations, np.asarray(points).shape[0])
        x = np.asarray(points, dtype=float)[:, 0, :]
        d2 = np.sum((x[:, None, :] - self.stations[None, :, :]) ** 2, axis=2)
        return np.argmin(d2, axis=1)

    def check_stations(self, stations: Any, m: int, where: str = "the plan") -> NDArray[np.int64]:
        """``stations`` as m 0-based station indices, or one line naming what is wrong."""
        from ..errors import PlanError

        try:
            raw = np.asarray(stations)
            s = np.array(raw, dtype=np.int64).reshape(-1)
        except (TypeError, ValueError):
            raise PlanError(f"The stations of {where} must be whole numbers.") from None
        if raw.size and not np.array_equal(s, np.asarray(raw, dtype=float).reshape(-1)):
            raise PlanError(f"The stations of {where} must be whole numbers; got {raw.reshape(-1)[:3].tolist()}.")
        if s.size == 1 and m != 1:
            s = np.full(m, int(s[0]))
        if s.size != m:
            raise PlanError(f"{where[:1].upper() + where[1:]} has {m} poses but {s.size} stations.")
        bad = (s < 0) | (s >= self.n_stations)
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            raise PlanError(f"Pose {k + 1} of {where} names station {int(s[k]) + 1}; the robot has "
                            f"{self.n_stations} tracker station(s) (1 to {self.n_stations}).")
        return s

    def stds(self, points: NDArray[np.float64], station: Any = 0
             ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Distance std, transverse std and unit line of sight (u = 0 at the tracker) of points (..., 3)."""
        t = self._station_points(points, station)
        d = points - t
        rho = np.sqrt(np.einsum("...i,...i->...", d, d) + RANGE_EPS_M ** 2)
        (ar, br), (at, bt) = self.distance_std_m, self.transverse_std_m
        return ar + br * rho, at + bt * rho, d / rho[..., None]

    def _station_points(self, points: NDArray[np.float64], station: Any) -> NDArray[np.float64]:
        s = np.asarray(station, dtype=int)
        t = self.stations[s]  # (3,) or (m, 3) for a station per pose
        if t.ndim == 2 and points.ndim == 3:
            t = t[:, None, :]
        return t

    def point_whitening(self, points: NDArray[np.float64], station: Any = None) -> NDArray[np.float64]:
        """``R^{-1/2}`` (m, k, 3, 3) of marker points (m, k, 3); ``station`` one index or one per
        pose (default: :meth:`assign`)."""
        if station is None:
            station = self.assign(points)
        sr, stt, u = self.stds(points, station)
        uu = u[..., :, None] * u[..., None, :]
        return np.eye(3) / stt[..., None, None] + (1.0 / sr - 1.0 / stt)[..., None, None] * uu

    def point_covariance(self, points: NDArray[np.float64], station: Any = None) -> NDArray[np.float64]:
        """``R`` (m, k, 3, 3) of marker points (m, k, 3) (for drawing the noise)."""
        if station is None:
            station = self.assign(points)
        sr, stt, u = self.stds(points, station)
        uu = u[..., :, None] * u[..., None, :]
        return np.eye(3) * stt[..., None, None] ** 2 + (sr ** 2 - stt ** 2)[..., None, None] * uu

    # -- the frames of the stations after the first -----------------------------------------------------
    @property
    def n_station_params(self) -> int:
        """Frame parameters of the stations after the first: 6 each (the first is the reference,
        its frame error the base parameters')."""
        return 6 * (self.n_stations - 1)

    def station_param_names(self) -> list[tuple[str, str]]:
        """(name, kind) of each station frame parameter: ``station<k>_dx, ..., station<k>_drz``."""
        return [(f"station{k + 1}_{c}", "length" if c[1] != "r" else "angle")
                for k in range(1, self.n_stations) for c in ("dx", "dy", "dz", "drx", "dry", "drz")]

    def station_errors(self, points: NDArray[np.float64], nominal: NDArray[np.float64],
                       e: NDArray[np.float64], stations: Any = None) -> NDArray[np.float64]:
        """Points (m, k, 3) as seen from stations whose frames moved by the small twists ``e``.

        A station k moved by (dt, dw) reports ``x - dt - dw x (x - t_k)`` (the first-order
        rigid motion, which is all the Jacobian uses); the station is the one :meth:`assign`
        gives the nominal points (``stations``, or the nearest).
        """
        s = self.assign(nominal, stations)
        out = np.array(points, dtype=float)
        for k in range(1, self.n_stations):
            on = s == k
            dt, dw = e[6 * (k - 1):6 * k - 3], e[6 * k - 3:6 * k]
            out[on] = points[on] - dt - np.cross(dw, points[on] - self.stations[k])
        return out

    def station_columns(self, nominal: NDArray[np.float64], stations: Any = None) -> NDArray[np.float64]:
        """Jacobian columns (m, 3k, 6 (S - 1)) of the station frame parameters at nominal points
        (m, k, 3), each pose seen from its station (:meth:`assign`)."""
        m, nk = nominal.shape[:2]
        s = self.assign(nominal, stations)
        out = np.zeros((m, 3 * nk, self.n_station_params))
        for k in range(1, self.n_stations):
            on = np.flatnonzero(s == k)
            c = 6 * (k - 1)
            for j in range(nk):
                d = nominal[on, j] - self.stations[k]
                out[on, 3 * j:3 * j + 3, c:c + 3] = -np.eye(3)
                # d/dw of -(w x d) = d x w = [d]_x w
                out[on, 3 * j, c + 4], out[on, 3 * j, c + 5] = -d[:, 2], d[:, 1]
                out[on, 3 * j + 1, c + 3], out[on, 3 * j + 1, c + 5] = d[:, 2], -d[:, 0]
                out[on, 3 * j + 2, c + 3], out[on, 3 * j + 2, c + 4] = -d[:, 1], d[:, 0]
        return out

    def symbolic_station_errors(self, rows: list[Any], e: list[Any]) -> list[Any]:
        """CasADi form of :meth:`station_errors`: marker points ``rows`` (3, 1 each), twists ``e``."""
        import casadi as ca

        sel = self.symbolic_selection(rows[0])
        out = []
        for x in rows:
            for k in range(1, self.n_stations):
                dt = ca.vertcat(*e[6 * (k - 1):6 * k - 3])
                dw = ca.vertcat(*e[6 * k - 3:6 * k])
                x = x - sel[k] * (dt + ca.cross(dw, x - ca.DM(self.stations[k].reshape(3, 1))))
            out.append(x)
        return out

    # -- CasADi --------------------------------------------------------------------------------------
    def symbolic_selection(self, x0: Any) -> list[Any]:
        """One-hot indicators (CasADi scalars) of the station :meth:`assign` picks for the
        symbolic first marker ``x0`` (3, 1); piecewise constant in the pose."""
        import casadi as ca

        d2 = [ca.sumsqr(x0 - ca.DM(t.reshape(3, 1))) for t in self.stations]
        sel = []
        for k in range(self.n_stations):
            # nearest, the lowest index winning ties (as numpy's argmin)
            conds = [d2[k] < d2[j] for j in range(k)] + [d2[k] <= d2[j] for j in range(k + 1, self.n_stations)]
            c = ca.SX(1.0)
            for cond in conds:
                c = c * ca.if_else(cond, 1.0, 0.0)
            sel.append(c)
        return sel

    def symbolic_point_whitening(self, x: Any, x0: Any = None) -> Any:
        """``R^{-1/2}`` (3, 3) of one symbolic marker point ``x`` (3, 1), seen from the station
        assigned by the first marker ``x0`` (default ``x``): the same formula."""
        if self.n_stations == 1:
            return self._symbolic_one(x, 0)
        sel = self.symbolic_selection(x if x0 is None else x0)
        return sum(sel[k] * self._symbolic_one(x, k) for k in range(self.n_stations))

    def _symbolic_one(self, x: Any, station: int) -> Any:
        import casadi as ca

        d = x - ca.DM(self.stations[station].reshape(3, 1))
        rho = ca.sqrt(ca.dot(d, d) + RANGE_EPS_M ** 2)
        (ar, br), (at, bt) = self.distance_std_m, self.transverse_std_m
        sr, stt = ar + br * rho, at + bt * rho
        u = d / rho
        return ca.DM.eye(3) / stt + (1.0 / sr - 1.0 / stt) * (u @ u.T)
