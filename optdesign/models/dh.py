"""Denavit-Hartenberg chains: standard (distal) and modified (Craig, proximal) conventions.

Standard DH, joint i (frame i-1 to frame i)::

    T_i = Rz(theta_i + dtheta_i) Tz(d_i + dd_i) Tx(a_i + da_i) Rx(alpha_i + dalpha_i)

Modified DH (Craig), joint i, with the row i of the table holding
``a_{i-1}, alpha_{i-1}, d_i, theta_i``::

    T_i = Rx(alpha + dalpha_i) Tx(a + da_i) [Ry(dbeta_i)] Rz(theta_i + dtheta_i) Tz(d_i + dd_i)

``theta_i = theta_offset_i + q_i`` for a revolute joint, ``d_i = d_i + q_i`` for a
prismatic one. The error parameters of joint i are ``da_i, dalpha_i, dd_i,
dtheta_i`` (metres, radians).

Hayati's dbeta (modified DH only): when axis i is (nominally) parallel to
axis i-1, the common normal is not defined, and a small tilt of axis i needs a
large change of ``d``: the DH parameters are ill-conditioned there. For the
joints listed in ``dbeta_joints`` the chain gets a rotation ``Ry(dbeta_i)``
about the y axis at the foot of the common normal on axis i, and ``dd_i`` is
*not* a parameter: with axes i-1 and i parallel it is a translation along the
same direction as ``dd_{i-1}`` and so not identifiable apart from it. The
joint's nominal ``d_i`` is kept in the kinematics.

See :mod:`optdesign.models.spatial` for the base, tool, measurement and
parameter-scale conventions shared with URDF robots.

Robot files (``kind = "dh"`` or ``"mdh"``)::

    [robot]
    name = "ur5"
    kind = "dh"                      # or "mdh" (modified DH; row i = a_{i-1}, alpha_{i-1}, d_i, theta_i)
    a_m = [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0]
    alpha_deg = [90, 0, 0, 90, -90, 0]          # or alpha_rad
    d_m = [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823]
    theta_offset_deg = [0, 0, 0, 0, 0, 0]        # optional (or theta_offset_rad)
    joint_types = ["revolute", ...]              # optional, "revolute"/"R" or "prismatic"/"P"
    joint_limits_deg = [[-180, 180], ...]        # one pair per REVOLUTE joint (default +-180)
    joint_limits_m = [[0.0, 0.3]]                # one pair per PRISMATIC joint (required)
    joint_names = ["q1", ...]                    # optional
    base_xyz_m = [0, 0, 0]                       # optional nominal base placement,
    base_rpy_deg = [0, 0, 0]                     #   URDF convention Rz(y) Ry(p) Rx(r)
    dbeta_joints = [3, 4]                        # mdh only: Hayati dbeta instead of dd

    [measurement]
    kind = "position"                # or "pose"
    markers_m = [[0.05, 0.0, 0.03]]  # position: marker points in the flange frame
    tool_xyz_m = [0, 0, 0.1]         # pose: nominal tool frame in the flange frame
    tool_rpy_deg = [0, 0, 0]
    noise_std_m = 5e-5               # a number or [sx, sy, sz] (every marker)
    noise_std_rad = 1e-4             # pose only: a number or 3 numbers

    [parameters]
    base = true                      # the 6 base-frame parameters
    tool = true                      # 3 per marker (position) or 6 (pose)
    identifiable = true              # wrap in the identifiable base parameters (default)
    angle_scale_m = 1.2              # optional lever arm of the angles (default: reach bound)
    identifiable_poses = 200         # random poses for the rank (default 200, seed 0)
    identifiable_seed = 0
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import RobotFileError
from .base import KinematicModel
from .spatial import (COMMON_ROBOT_KEYS, ChainBuilder, Op, SerialModel, finish_from_options,
                      serial_options)

__all__ = ["dh_model", "mdh_model", "build_dh", "build_mdh"]

_X, _Y, _Z = np.eye(3)


def _check_table(a: Any, alpha: Any, d: Any, theta: Any, types: Sequence[str] | None,
                 where: str) -> tuple[NDArray[np.float64], ...]:
    arrs = [np.asarray(v, dtype=float).reshape(-1) for v in (a, alpha, d, theta)]
    n = arrs[0].size
    if n < 1:
        raise RobotFileError(f"{where}: the DH table is empty.")
    for key, arr in zip(("a", "alpha", "d", "theta_offset"), arrs):
        if arr.size != n:
            raise RobotFileError(f"{where}: DH column {key} has {arr.size} entries for {n} joints.")
        if not np.all(np.isfinite(arr)):
            raise RobotFileError(f"{where}: DH column {key} holds non-finite numbers.")
    t = tuple(types) if types is not None else ("revolute",) * n
    if len(t) != n or any(x not in ("revolute", "prismatic") for x in t):
        raise RobotFileError(f"{where}: joint_types must be {n} entries, each 'revolute' or 'prismatic'.")
    return (*arrs, t)  # type: ignore[return-value]


def _build_chain(convention: str, a: Any, alpha: Any, d: Any, theta_offset: Any,
                 joint_types: Sequence[str] | None, dbeta_joints: Sequence[int], base: Any,
                 base_params: bool, where: str) -> tuple[ChainBuilder, tuple[str, ...]]:
    a, alpha, d, theta, types = _check_table(a, alpha, d, theta_offset, joint_types, where)
    n = a.size
    hayati = set()
    for j in dbeta_joints:
        if isinstance(j, bool) or not isinstance(j, (int, np.integer)) or not 1 <= j <= n:
            raise RobotFileError(f"{where}: dbeta_joints must list joint numbers 1..{n}; got {j!r}.")
        hayati.add(int(j))
    if hayati and convention != "modified":
        raise RobotFileError(f"{where}: dbeta_joints is for the modified DH convention (kind = \"mdh\").")
    cb = ChainBuilder()
    cb.frame(np.eye(4) if base is None else np.asarray(base, dtype=float), "base" if base_params else None)
    for i in range(n):
        k = i + 1
        rev = types[i] == "revolute"
        p_a = cb.param(f"da_{k}", "length")
        p_alpha = cb.param(f"dalpha_{k}", "angle")
        p_beta = cb.param(f"dbeta_{k}", "angle") if k in hayati else -1
        p_d = cb.param(f"dd_{k}", "length") if k not in hayati else -1
        p_theta = cb.param(f"dtheta_{k}", "angle")
        rz = Op("rot", _Z, offset=theta[i], joint=i if rev else -1, param=p_theta)
        tz = Op("trans", _Z, offset=d[i], joint=-1 if rev else i, param=p_d)
        tx = Op("trans", _X, offset=a[i], param=p_a)
        rx = Op("rot", _X, offset=alpha[i], param=p_alpha)
        if convention == "standard":
            ops = [rz, tz, tx, rx]
        else:
            ops = [rx, tx] + ([Op("rot", _Y, param=p_beta)] if p_beta >= 0 else []) + [rz, tz]
        for op in ops:
            cb.add(op)
    return cb, types


def _model(convention: str, a: Any, alpha: Any, d: Any, theta_offset: Any | None,
           joint_types: Sequence[str] | None, lower: Any, upper: Any, *, measurement: str,
           markers: Any, tool: Any, base: Any, base_params: bool, tool_params: bool,
           noise_std_m: Any, noise_std_rad: Any, dbeta_joints: Sequence[int], name: str,
           joint_names: Sequence[str] | None, angle_scale_m: float | None, description: str) -> SerialModel:
    where = f"robot {name!r}"
    n = np.asarray(a, dtype=float).size
    theta = np.zeros(n) if theta_offset is None else theta_offset
    lower = np.full(n, -math.pi) if lower is None else lower
    upper = np.full(n, math.pi) if upper is None else upper
    cb, types = _build_chain(convention, a, alpha, d, theta, joint_types, dbeta_joints, base,
                             base_params, where)
    names = tuple(joint_names) if joint_names else tuple(f"q{i + 1}" for i in range(n))
    return cb.finish(name=name, joint_names=names, joint_types=types, lower=lower, upper=upper,
                     measurement=measurement, markers=markers, tool=tool, tool_params=tool_params,
                     noise_std_m=noise_std_m, noise_std_rad=noise_std_rad,
                     angle_scale_m=angle_scale_m, description=description)


def dh_model(a: Sequence[float], alpha: Sequence[float], d: Sequence[float],
             theta_offset: Sequence[float] | None = None, joint_types: Sequence[str] | None = None,
             lower: Sequence[float] | None = None, upper: Sequence[float] | None = None, *,
             measurement: str = "position", markers: Any = None, tool: Any = None, base: Any = None,
             base_params: bool = True, tool_params: bool = True, noise_std_m: Any = 1e-4,
             noise_std_rad: Any = 1e-4, name: str = "dh", joint_names: Sequence[str] | None = None,
             angle_scale_m: float | None = None, description: str = "") -> SerialModel:
    """A standard-DH chain (all parameters, not reduced to the identifiable ones).

    Parameters
    ----------
    a, alpha, d, theta_offset : sequence of float
        The DH table (m, rad); ``theta_offset`` defaults to zeros.
    joint_types : sequence of {"revolute", "prismatic"}, optional
        Default: all revolute.
    lower, upper : sequence of float, optional
        Joint limits (rad / m); default -pi..pi.
    measurement : {"position", "pose"}
    markers : array (k, 3), optional
        Marker points in the flange frame (position); default the flange origin.
    tool : array (4, 4), optional
        Nominal tool transform (pose).
    base : array (4, 4), optional
        Nominal base transform.
    base_params, tool_params : bool
        Include the 6 base parameters and the tool / marker parameters.
    noise_std_m, noise_std_rad : float or 3 floats
        Noise of the position rows (m) and orientation rows (rad).
    angle_scale_m : float, optional
        Lever arm of the angle parameters; default the reach bound.

    Examples
    --------
    >>> import numpy as np
    >>> m = dh_model([0, 0.4], [np.pi / 2, 0], [0.3, 0], measurement="position")
    >>> m.n_params, m.n_meas
    (17, 3)
    """
    return _model("standard", a, alpha, d, theta_offset, joint_types, lower, upper, measurement=measurement,
                  markers=markers, tool=tool, base=base, base_params=base_params,
                  tool_params=tool_params, noise_std_m=noise_std_m, noise_std_rad=noise_std_rad,
                  dbeta_joints=(), name=name, joint_names=joint_names, angle_scale_m=angle_scale_m,
                  description=description)


def mdh_model(a: Sequence[float], alpha: Sequence[float], d: Sequence[float],
              theta_offset: Sequence[float] | None = None, joint_types: Sequence[str] | None = None,
              lower: Sequence[float] | None = None, upper: Sequence[float] | None = None, *,
              dbeta_joints: Sequence[int] = (), measurement: str = "position", markers: Any = None,
              tool: Any = None, base: Any = None, base_params: bool = True, tool_params: bool = True,
              noise_std_m: Any = 1e-4, noise_std_rad: Any = 1e-4, name: str = "mdh",
              joint_names: Sequence[str] | None = None, angle_scale_m: float | None = None,
              description: str = "") -> SerialModel:
    """A modified-DH (Craig) chain; row i holds ``a_{i-1}, alpha_{i-1}, d_i, theta_i``.

    ``dbeta_joints`` (1-based) get Hayati's ``dbeta_i`` instead of ``dd_i`` (see the
    module docstring). Other parameters as :func:`dh_model`.
    """
    return _model("modified", a, alpha, d, theta_offset, joint_types, lower, upper, measurement=measurement,
                  markers=markers, tool=tool, base=base, base_params=base_params,
                  tool_params=tool_params, noise_std_m=noise_std_m, noise_std_rad=noise_std_rad,
                  dbeta_joints=dbeta_joints, name=name, joint_names=joint_names,
                  angle_scale_m=angle_scale_m, description=description)


# -- robot files ------------------------------------------------------------------------------------
_DH_KEYS = COMMON_ROBOT_KEYS | {"a_m", "alpha_deg", "alpha_rad", "d_m", "theta_offset_deg",
                                "theta_offset_rad", "joint_types", "joint_limits_deg",
                                "joint_limits_rad", "joint_limits_m"}


def _angles(robot: dict[str, Any], stem: str, n: int, where: str, required: bool) -> NDArray[np.float64]:
    from ..robots import number_list

    deg, rad = f"{stem}_deg", f"{stem}_rad"
    if deg in robot and rad in robot:
        raise RobotFileError(f"{where}: give {deg} or {rad}, not both.")
    if deg in robot:
        return np.radians(number_list(robot[deg], deg, where, n))
    if rad in robot:
        return number_list(robot[rad], rad, where, n)
    if required:
        raise RobotFileError(f"{where}: missing {deg} in [robot].")
    return np.zeros(n)


def _limits(robot: dict[str, Any], types: Sequence[str], where: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Revolute limits from joint_limits_deg/rad (one pair per revolute joint, default +-180 deg),
    prismatic limits from joint_limits_m (one pair per prismatic joint, required)."""
    from ..robots import joint_limits, number_list

    n = len(types)
    rev = [j for j in range(n) if types[j] == "revolute"]
    pri = [j for j in range(n) if types[j] == "prismatic"]
    lo, hi = np.zeros(n), np.zeros(n)
    if rev:
        for key in ("joint_limits_deg", "joint_limits_rad"):
            val = robot.get(key)
            if isinstance(val, list) and len(val) != len(rev):
                raise RobotFileError(f"{where}: '{key}' has {len(val)} pairs for {len(rev)} revolute "
                                     "joints (give one [lower, upper] pair per revolute joint).")
        lo[rev], hi[rev] = joint_limits(robot, len(rev), where)
    elif "joint_limits_deg" in robot or "joint_limits_rad" in robot:
        raise RobotFileError(f"{where}: joint_limits_deg/_rad given but no joint is revolute.")
    if pri:
        val = robot.get("joint_limits_m")
        if val is None:
            raise RobotFileError(f"{where}: prismatic joint(s) {', '.join(str(j + 1) for j in pri)} need "
                                 "limits: add joint_limits_m = [[lower, upper], ...] in metres.")
        if not isinstance(val, list) or not all(isinstance(p, list) for p in val) or len(val) != len(pri):
            raise RobotFileError(f"{where}: 'joint_limits_m' must be {len(pri)} [lower, upper] pairs "
                                 "(one per prismatic joint).")
        pairs = np.array([number_list(p, "joint_limits_m", where, 2) for p in val])
        bad = np.flatnonzero(pairs[:, 0] > pairs[:, 1])
        if bad.size:
            j = pri[bad[0]]
            raise RobotFileError(f"{where}: lower joint limit above upper for joint {j + 1} "
                                 f"({pairs[bad[0], 0]:g} > {pairs[bad[0], 1]:g} in 'joint_limits_m').")
        lo[pri], hi[pri] = pairs[:, 0], pairs[:, 1]
    elif "joint_limits_m" in robot:
        raise RobotFileError(f"{where}: joint_limits_m given but no joint is prismatic.")
    return lo, hi


def _build(convention: str, cfg: dict[str, Any], where: str) -> KinematicModel:
    from ..robots import check_keys, joint_names, number_list, table

    robot = table(cfg, "robot", where)
    keys = _DH_KEYS | ({"dbeta_joints"} if convention == "modified" else set())
    check_keys(robot, keys, where, "robot")
    opts = serial_options(cfg, where)
    for key in ("a_m", "d_m"):
        if key not in robot:
            raise RobotFileError(f"{where}: missing {key} in [robot] (a DH table needs a_m, alpha_deg, d_m).")
    a = number_list(robot["a_m"], "a_m", where)
    n = a.size
    if n < 1:
        raise RobotFileError(f"{where}: a_m is empty.")
    d = number_list(robot["d_m"], "d_m", where, n)
    alpha = _angles(robot, "alpha", n, where, required=True)
    theta = _angles(robot, "theta_offset", n, where, required=False)
    types_raw = robot.get("joint_types", ["revolute"] * n)
    alias = {"r": "revolute", "revolute": "revolute", "p": "prismatic", "prismatic": "prismatic"}
    if not isinstance(types_raw, list) or len(types_raw) != n or not all(
            isinstance(t, str) and t.lower() in alias for t in types_raw):
        raise RobotFileError(f"{where}: 'joint_types' must be {n} entries, each \"revolute\" or \"prismatic\".")
    types = tuple(alias[t.lower()] for t in types_raw)
    lo, hi = _limits(robot, types, where)
    dbeta = robot.get("dbeta_joints", [])
    if not isinstance(dbeta, list):
        raise RobotFileError(f"{where}: 'dbeta_joints' must be a list of joint numbers (1..{n}).")
    cb, types = _build_chain(convention, a, alpha, d, theta, types, dbeta, opts.base,
                             opts.base_params, where)
    return finish_from_options(cb, opts, joint_names(robot, n, where), types, lo, hi)


def build_dh(cfg: dict[str, Any], base_dir: Path, where: str) -> KinematicModel:
    """Builder of ``kind = "dh"`` robot files (standard DH); see the shipped ur5.toml."""
    return _build("standard", cfg, where)


def build_mdh(cfg: dict[str, Any], base_dir: Path, where: str) -> KinematicModel:
    """Builder of ``kind = "mdh"`` robot files (modified DH, optional ``dbeta_joints``)."""
    return _build("modified", cfg, where)
