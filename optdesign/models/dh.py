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

The robot-file keys of ``kind = "dh"`` / ``"mdh"`` are read by
:mod:`optdesign.io.robot_kinds`, which documents them.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import RobotFileError
from .measurement import Measurement, as_measurement
from .chain_builder import ChainBuilder
from .spatial import Op, SerialModel

__all__ = ["dh_model", "mdh_model", "build_chain", "check_table"]

_X, _Y, _Z = np.eye(3)


def check_table(a: Any, alpha: Any, d: Any, theta: Any, types: Sequence[str] | None,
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


def build_chain(convention: str, a: Any, alpha: Any, d: Any, theta_offset: Any,
                joint_types: Sequence[str] | None, dbeta_joints: Sequence[int], base: Any,
                base_params: bool, where: str, beta: Any = None) -> tuple[ChainBuilder, tuple[str, ...]]:
    """The ops and parameters of a DH (``convention="standard"``) or modified-DH chain.

    ``beta`` (rad, one per joint, modified DH) is the nominal Hayati angle of the ``dbeta_joints``
    (a calibrated robot's identified tilt); 0 elsewhere. Returns the open :class:`ChainBuilder`
    (close it with ``finish``) and the joint types.
    """
    a, alpha, d, theta, types = check_table(a, alpha, d, theta_offset, joint_types, where)
    n = a.size
    hayati = set()
    for j in dbeta_joints:
        if isinstance(j, bool) or not isinstance(j, (int, np.integer)) or not 1 <= j <= n:
            raise RobotFileError(f"{where}: dbeta_joints must list joint numbers 1..{n}; got {j!r}.")
        hayati.add(int(j))
    if hayati and convention != "modified":
        raise RobotFileError(f"{where}: dbeta_joints is for the modified DH convention (kind = \"mdh\").")
    beta = np.zeros(n) if beta is None else np.asarray(beta, dtype=float).reshape(-1)
    if beta.size != n or not np.all(np.isfinite(beta)):
        raise RobotFileError(f"{where}: beta must be {n} finite angles (one per joint).")
    off = [k for k in range(1, n + 1) if beta[k - 1] != 0.0 and k not in hayati]
    if off:
        raise RobotFileError(f"{where}: a nonzero beta needs the joint in dbeta_joints (joint {off[0]}).")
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
            ops = [rx, tx] + ([Op("rot", _Y, offset=beta[i], param=p_beta)] if p_beta >= 0 else []) + [rz, tz]
        for op in ops:
            cb.add(op)
    return cb, types


def _model(convention: str, a: Any, alpha: Any, d: Any, theta_offset: Any | None,
           joint_types: Sequence[str] | None, lower: Any, upper: Any, measurement: Measurement | str,
           dbeta_joints: Sequence[int], name: str, joint_names: Sequence[str] | None,
           description: str) -> SerialModel:
    where = f"robot {name!r}"
    meas = as_measurement(measurement)
    n = np.asarray(a, dtype=float).size
    theta = np.zeros(n) if theta_offset is None else theta_offset
    lower = np.full(n, -math.pi) if lower is None else lower
    upper = np.full(n, math.pi) if upper is None else upper
    cb, types = build_chain(convention, a, alpha, d, theta, joint_types, dbeta_joints, meas.base,
                            meas.base_params, where)
    names = tuple(joint_names) if joint_names else tuple(f"q{i + 1}" for i in range(n))
    return cb.finish(name=name, joint_names=names, joint_types=types, lower=lower, upper=upper,
                     measurement=meas, description=description)


def dh_model(a: Sequence[float], alpha: Sequence[float], d: Sequence[float],
             theta_offset: Sequence[float] | None = None, joint_types: Sequence[str] | None = None,
             lower: Sequence[float] | None = None, upper: Sequence[float] | None = None, *,
             measurement: Measurement | str = "position", name: str = "dh",
             joint_names: Sequence[str] | None = None, description: str = "") -> SerialModel:
    """A standard-DH chain (all parameters, not reduced to the identifiable ones).

    Parameters
    ----------
    a, alpha, d, theta_offset : sequence of float
        The DH table (m, rad); ``theta_offset`` defaults to zeros.
    joint_types : sequence of {"revolute", "prismatic"}, optional
        Default: all revolute.
    lower, upper : sequence of float, optional
        Joint limits (rad / m); default -pi..pi.
    measurement : Measurement or {"position", "pose"}
        What is measured (markers, tool, noise), the nominal base and which frames get
        parameters; a string is ``Measurement(kind=...)`` with its defaults.
    name, description : str
    joint_names : sequence of str, optional
        Default ``q1..qn``.

    Examples
    --------
    >>> import numpy as np
    >>> m = dh_model([0, 0.4], [np.pi / 2, 0], [0.3, 0], measurement="position")
    >>> m.n_params, m.n_meas
    (17, 3)
    """
    return _model("standard", a, alpha, d, theta_offset, joint_types, lower, upper, measurement, (),
                  name, joint_names, description)


def mdh_model(a: Sequence[float], alpha: Sequence[float], d: Sequence[float],
              theta_offset: Sequence[float] | None = None, joint_types: Sequence[str] | None = None,
              lower: Sequence[float] | None = None, upper: Sequence[float] | None = None, *,
              dbeta_joints: Sequence[int] = (), measurement: Measurement | str = "position",
              name: str = "mdh", joint_names: Sequence[str] | None = None,
              description: str = "") -> SerialModel:
    """A modified-DH (Craig) chain; row i holds ``a_{i-1}, alpha_{i-1}, d_i, theta_i``.

    ``dbeta_joints`` (1-based) get Hayati's ``dbeta_i`` instead of ``dd_i`` (see the
    module docstring). Other parameters as :func:`dh_model`.
    """
    return _model("modified", a, alpha, d, theta_offset, joint_types, lower, upper, measurement,
                  dbeta_joints, name, joint_names, description)
