"""The planar serial chain of the seed paper, eq. (1).

    x = sum_i (l_i + dl_i) cos(theta_i + dth_i),   y = sum_i (l_i + dl_i) sin(theta_i + dth_i),
    theta_i = q_1 + ... + q_i.

The parameters are ``dl_1..dl_n`` (link length deviations, metres) and
``dth_1..dth_n`` (orientation offsets of the links, radians). The measurement
is the end-effector position (x, y) with noise std ``sigma`` on each coordinate.

The Jacobian is written once, in :func:`_jacobian_entries`, over an abstract
``cos``/``sin``; the numpy form (batched over poses) and the CasADi form (one
symbolic pose) are both built from it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from .. import limits
from .._validation import readonly
from ..criteria import eq4_residual
from ..errors import RobotFileError
from .base import KinematicModel, check_limits

__all__ = ["PlanarModel"]


def _jacobian_entries(q_cols: Sequence[Any], lengths: Sequence[float],
                      cos: Callable[[Any], Any], sin: Callable[[Any], Any]) -> list[list[Any]]:
    """Rows (x, y) of the planar Jacobian, each a list of 2n entries [dl_1..dl_n, dth_1..dth_n].

    ``q_cols[i]`` is joint i's angle (an array over poses or a symbol).
    """
    theta = q_cols[0]
    cs, sn = [], []
    for i in range(len(lengths)):
        if i:
            theta = theta + q_cols[i]
        cs.append(cos(theta))
        sn.append(sin(theta))
    row_x = cs + [-l * s for l, s in zip(lengths, sn)]
    row_y = sn + [l * c for l, c in zip(lengths, cs)]
    return [row_x, row_y]


@dataclass(frozen=True, eq=False)
class PlanarModel(KinematicModel):
    """An n-link planar chain with revolute joints (the paper's eq. 1).

    Parameters
    ----------
    link_lengths : sequence of float
        Nominal link lengths ``l_1..l_n``, metres.
    lower, upper : sequence of float
        Joint limits, radians.
    noise_std : float
        Standard deviation of each measured coordinate (x and y), metres.
    name : str
        Robot name.
    joint_names : sequence of str, optional
        Defaults to ``q1..qn``.
    """

    link_lengths: NDArray[np.float64]
    lower: NDArray[np.float64]
    upper: NDArray[np.float64]
    noise_std_m: float
    name: str = "planar"
    joint_names: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise RobotFileError(f"A robot's name must be a string; got {self.name!r}.")
        where = f"robot {self.name!r}"
        try:
            lengths = np.asarray(self.link_lengths, dtype=float)
        except (TypeError, ValueError):
            raise RobotFileError(f"{where}: link lengths must be a non-empty list of numbers.") from None
        n = lengths.size
        if lengths.ndim != 1 or n < 1:
            raise RobotFileError(f"{where}: link lengths must be a non-empty list of numbers.")
        limits.check_limit(n, "MAX_JOINTS", "the number of links", where)  # before any work on them
        if not np.all(np.isfinite(lengths)) or np.any(lengths <= 0):
            raise RobotFileError(f"{where}: link lengths must be finite and > 0; got {lengths.tolist()}.")
        if np.any(lengths > limits.MAX_LENGTH_M):  # read at call time: a raised limit holds
            raise RobotFileError(f"{where}: link length {lengths.max():g} m is over the limit of "
                                 f"{limits.MAX_LENGTH_M:g} m (optdesign.limits.MAX_LENGTH_M).")
        try:
            names = tuple(self.joint_names) or tuple(f"q{i + 1}" for i in range(n))
        except TypeError:
            raise RobotFileError(f"{where}: joint names must be a list of strings; got "
                                 f"{self.joint_names!r}.") from None
        if isinstance(self.joint_names, str) or not all(isinstance(x, str) for x in names):
            raise RobotFileError(f"{where}: joint names must be a list of strings; got "
                                 f"{self.joint_names!r}.")
        if len(names) != n or len(set(names)) != n:
            raise RobotFileError(f"{where}: need {n} distinct joint names; got {list(names)}.")
        lo, hi = check_limits(self.lower, self.upper, names, ("revolute",) * n, where)
        try:
            sigma = float(self.noise_std_m)
        except (TypeError, ValueError):
            raise RobotFileError(f"{where}: noise_std_m must be a finite number > 0; got "
                                 f"{self.noise_std_m!r}.") from None
        if not np.isfinite(sigma) or sigma <= 0:
            raise RobotFileError(f"{where}: noise_std_m must be a finite number > 0; got {self.noise_std_m!r}.")
        if sigma < limits.MIN_NOISE_STD_M:
            raise RobotFileError(f"{where}: noise_std_m {sigma:g} m is below the limit of "
                                 f"{limits.MIN_NOISE_STD_M:g} m (optdesign.limits.MIN_NOISE_STD_M).")
        set_ = object.__setattr__
        set_(self, "link_lengths", readonly(lengths))
        set_(self, "lower", readonly(lo))
        set_(self, "upper", readonly(hi))
        set_(self, "noise_std_m", sigma)
        set_(self, "joint_names", names)

    # -- protocol attributes ----------------------------------------------------------
    @property
    def joint_types(self) -> tuple[str, ...]:  # type: ignore[override]
        return ("revolute",) * self.n_joints

    @property
    def param_names(self) -> tuple[str, ...]:  # type: ignore[override]
        n = self.link_lengths.size
        return tuple(f"dl_{i + 1}" for i in range(n)) + tuple(f"dth_{i + 1}" for i in range(n))

    @property
    def param_kinds(self) -> tuple[str, ...]:  # type: ignore[override]
        n = self.link_lengths.size
        return ("length",) * n + ("angle",) * n

    @property
    def param_scales(self) -> NDArray[np.float64]:  # type: ignore[override]
        return readonly(np.concatenate([np.ones(self.link_lengths.size), self.link_lengths]))

    @property
    def meas_names(self) -> tuple[str, ...]:  # type: ignore[override]
        return ("x", "y")

    @property
    def noise_std(self) -> NDArray[np.float64]:  # type: ignore[override]
        return readonly(np.full(2, self.noise_std_m))

    # -- kinematics ---------------------------------------------------------------------
    def measure(self, q: NDArray[np.float64],
                params: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n = self.link_lengths.size
        dp = np.zeros(2 * n) if params is None else np.asarray(params, dtype=float)
        lengths = self.link_lengths + dp[:n]
        theta = np.cumsum(q, axis=1) + dp[n:]
        return np.stack([np.cos(theta) @ lengths, np.sin(theta) @ lengths], axis=1)

    def jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        q = np.atleast_2d(np.asarray(q, dtype=float))
        rows = _jacobian_entries(list(q.T), self.link_lengths.tolist(), np.cos, np.sin)
        return np.stack([np.stack(r, axis=-1) for r in rows], axis=1)

    def symbolic_jacobian(self, q: Any) -> Any:
        import casadi as ca

        rows = _jacobian_entries([q[i] for i in range(self.n_joints)],
                                 self.link_lengths.tolist(), ca.cos, ca.sin)
        return ca.vertcat(*[ca.horzcat(*r) for r in rows])

    def joint_positions(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Points (m, n + 1, 2) of the nominal arm at poses q: the base, each joint, the tip.

        For drawing the poses as arm silhouettes (:func:`optdesign.plot.plot_poses`); the
        last point is the measured one, ``measure(q)``.
        """
        q = np.atleast_2d(np.asarray(q, dtype=float))
        theta = np.cumsum(q, axis=1)
        seg = np.stack([self.link_lengths * np.cos(theta), self.link_lengths * np.sin(theta)], axis=-1)
        return np.concatenate([np.zeros((q.shape[0], 1, 2)), np.cumsum(seg, axis=1)], axis=1)

    def symbolic_joint_positions(self, q: Any) -> Any:
        """CasADi form of :meth:`joint_positions` for one symbolic pose ``q`` (n, 1): SX (2, n + 1)."""
        import casadi as ca

        theta, x, y, cols = 0, 0, 0, [ca.DM.zeros(2, 1)]
        for i, length in enumerate(self.link_lengths.tolist()):
            theta = theta + q[i]
            x, y = x + length * ca.cos(theta), y + length * ca.sin(theta)
            cols.append(ca.vertcat(x, y))
        return ca.horzcat(*cols)

    def eq4_residual(self, q: NDArray[np.float64]) -> float:
        """The seed paper's eq. (4) residual of poses ``q``; see :func:`optdesign.criteria.eq4_residual`."""
        return eq4_residual(q)

    def information_diagonal_per_pose(self) -> NDArray[np.float64]:
        # cos^2 + sin^2 = 1: one pose adds 1/sigma^2 to each dl_i and l_i^2/sigma^2 to each dth_i.
        return np.concatenate([np.ones(self.link_lengths.size),
                               self.link_lengths ** 2]) / self.noise_std_m ** 2

