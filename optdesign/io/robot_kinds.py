'''The robot kinds of robot files: parsed TOML tables -> a kinematic model.

One builder per ``kind`` of ``[robot]``; each has the signature
``build(cfg, base_dir, where) -> KinematicModel``, takes the tables the file holds and
checks every key (unknown keys are typos more often than not). The models themselves
(:mod:`optdesign.models`) know nothing of files.

Planar (``kind = "planar"``)::

    [robot]
    name = "paper-6dof"
    kind = "planar"
    link_lengths_m = [1.4, 1.1, 1.0, 0.8, 0.6, 0.4]
    joint_limits_deg = [[-140, 0], [-120, 90], [-120, 120], [-180, 180], [0, 210], [0, 360]]
    [measurement]
    noise_std_m = 1e-4

DH and modified DH (``kind = "dh"`` or ``"mdh"``)::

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
    beta_deg = [0, 0, 0.01, 0, 0, 0]             # mdh only: nominal Hayati angle of those joints

    [measurement]
    kind = "position"                # or "pose"
    markers_m = [[0.05, 0.0, 0.03]]  # position: marker points in the flange frame
    tool_xyz_m = [0, 0, 0.1]         # pose: nominal tool frame in the flange frame
    tool_rpy_deg = [0, 0, 0]
    noise_std_m = 5e-5               # a number or [sx, sy, sz] (every marker)
    noise_std_rad = 1e-4             # pose only: a number or 3 numbers
    # or a laser tracker's noise (instead of noise_std_m): std = a + b * range, along and
    # across the line of sight from the tracker ([constraints.tracker] position_m, or here)
    noise_model = "tracker"
    distance_std_m = [1e-5, 3e-7]
    transverse_std_m = [1.5e-5, 6e-6]
    tracker_position_m = [2.0, 0.0, 0.5]   # or [[x, y, z], ...]: several stations (no cell)

    [parameters]
    base = true                      # the 6 base-frame parameters
    tool = true                      # 3 per marker (position) or 6 (pose)
    identifiable = true              # wrap in the identifiable base parameters (default)
    angle_scale_m = 1.2              # optional lever arm of the angles (default: reach bound)
    identifiable_poses = 200         # random poses for the rank (default 200, seed 0)
    identifiable_seed = 0
    fixed = ["dd_3"]                 # optional: parameters held at nominal (never identified)

URDF (``kind = "urdf"``): ``[robot]`` takes ``urdf = "ur5.urdf"`` (relative to the TOML
file), ``base_link`` and ``tip_link`` (defaults: the root link and the only leaf), the
optional ``base_xyz_m`` / ``base_rpy_deg`` and ``joint_limits_deg`` (overrides the URDF
limits of an all-revolute chain); ``[measurement]`` and ``[parameters]`` as for DH robots.
Joint names are the URDF's. A ``.xacro`` file is expanded when the ``xacro`` package is
installed (``pip install 'optdesign-calib[xacro]'``), else refused with the command that
expands it.
'''

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import RobotFileError
from ..limits import check_limit
from ..models import KinematicModel, Measurement, PlanarModel
from ..models.dh import build_chain
from ..models.chain_builder import ChainBuilder
from ..models.spatial import rpy_matrix
from ..models.urdf import chain_model, movable_joints, parse_urdf_chain
from ..formats.robot_toml import (angles, check_keys, flag, integer, joint_limits, joint_names, number,
                         number_list, table)

__all__ = ["build_planar", "build_dh", "build_mdh", "build_urdf", "serial_options", "SerialOptions",
           "COMMON_ROBOT_KEYS", "KIND_TABLES"]

#: Keys of [robot] that every serial kind accepts (each kind adds its own).
COMMON_ROBOT_KEYS = {"name", "kind", "description", "base_xyz_m", "base_rpy_deg", "joint_names"}
_MEAS_KEYS = {"kind", "markers_m", "tool_xyz_m", "tool_rpy_deg", "noise_std_m", "noise_std_rad",
              "noise_model", "distance_std_m", "transverse_std_m", "tracker_position_m"}
_PARAM_KEYS = {"base", "tool", "identifiable", "angle_scale_m", "identifiable_poses", "identifiable_seed",
               "fixed"}
_SERIAL_TABLES = ("robot", "measurement", "parameters")
#: The top-level tables each kind reads (the loader adds the optional set-up tables).
KIND_TABLES: dict[str, tuple[str, ...]] = {
    "planar": ("robot", "measurement"), "dh": _SERIAL_TABLES, "mdh": _SERIAL_TABLES, "urdf": _SERIAL_TABLES}


# -- planar ---------------------------------------------------------------------------------------------
#: Keys of a planar robot file's [robot] and [measurement] (docs/robot-files.md lists them).
PLANAR_ROBOT_KEYS = {"name", "kind", "link_lengths_m", "joint_limits_deg", "joint_limits_rad", "joint_names",
                     "description"}
PLANAR_MEAS_KEYS = {"noise_std_m", "kind"}


def build_planar(cfg: dict[str, Any], base_dir: Path, where: str) -> KinematicModel:
    """Builder of ``kind = "planar"`` robot files (the seed paper's chain)."""
    robot = table(cfg, "robot", where)
    meas = table(cfg, "measurement", where, required=False)
    check_keys(robot, PLANAR_ROBOT_KEYS, where, "robot")
    check_keys(meas, PLANAR_MEAS_KEYS, where, "measurement")
    if "link_lengths_m" not in robot:
        raise RobotFileError(f"{where}: missing link_lengths_m in [robot].")
    lengths = number_list(robot["link_lengths_m"], "link_lengths_m", where)
    n = lengths.size
    if n < 1:
        raise RobotFileError(f"{where}: link_lengths_m is empty.")
    if np.any(lengths <= 0):
        raise RobotFileError(f"{where}: link_lengths_m must all be > 0; got {lengths.tolist()}.")
    lo, hi = joint_limits(robot, n, where)
    sigma = number(meas.get("noise_std_m", 1e-4), "noise_std_m", where, positive=True)
    return PlanarModel(lengths, lo, hi, sigma, name=str(robot.get("name", Path(where).stem)),
                       joint_names=joint_names(robot, n, where))


# -- the tables every serial kind shares ------------------------------------------------------------------
@dataclass(frozen=True)
class SerialOptions:
    """What the [robot] name and base frame, [measurement] and [parameters] tables say."""

    name: str
    description: str
    measurement: Measurement
    identifiable: bool
    identifiable_poses: int
    identifiable_seed: int
    fixed: tuple[str, ...] = ()


def _noise(val: Any, key: str, where: str) -> Any:
    if isinstance(val, list):
        arr = number_list(val, key, where, 3, "x, y, z")
        if np.any(arr <= 0):
            raise RobotFileError(f"{where}: '{key}' must be > 0; got {val!r}.")
        return arr
    return number(val, key, where, positive=True)


def _tracker_noise(cfg: dict[str, Any], meas: dict[str, Any], where: str) -> dict[str, Any]:
    """The Measurement keywords of ``noise_model`` (empty for the default isotropic noise)."""
    model = meas.get("noise_model", "isotropic")
    if model not in ("isotropic", "tracker"):
        raise RobotFileError(f"{where}: [measurement] noise_model must be \"isotropic\" or \"tracker\"; "
                             f"got {model!r}.")
    keys = ("distance_std_m", "transverse_std_m", "tracker_position_m")
    if model == "isotropic":
        given = [k for k in keys if k in meas]
        if given:
            raise RobotFileError(f"{where}: {given[0]} in [measurement] is for noise_model = \"tracker\".")
        return {}
    if "noise_std_m" in meas:
        raise RobotFileError(f"{where}: noise_std_m is the isotropic noise; with noise_model = \"tracker\" "
                             "give distance_std_m and transverse_std_m.")
    out: dict[str, Any] = {"noise_model": "tracker"}
    for key in ("distance_std_m", "transverse_std_m"):
        if key not in meas:
            raise RobotFileError(f"{where}: noise_model = \"tracker\" needs {key} = [a_m, b_m_per_m] "
                                 "in [measurement] (std = a + b * range).")
        val = number_list(meas[key], key, where, 2, "a_m, b_m_per_m")
        if val[0] <= 0 or val[1] < 0:
            raise RobotFileError(f"{where}: {key} = {val.tolist()} in [measurement] must have a > 0 and "
                                 "b >= 0 (std = a + b * range).")
        out[key] = (float(val[0]), float(val[1]))
    out["tracker_position_m"] = _tracker_positions(cfg, meas, where)
    return out


def _tracker_positions(cfg: dict[str, Any], meas: dict[str, Any], where: str) -> NDArray[np.float64]:
    """The tracker position(s) of the noise model: [measurement] tracker_position_m or the
    [constraints.tracker] table(s) (read here, before the cell is parsed, since the identifiable
    parameters are found with the noise)."""
    cons = cfg.get("constraints")
    trk = cons.get("tracker") if isinstance(cons, dict) else None
    if "tracker_position_m" in meas:
        if trk is not None:
            raise RobotFileError(f"{where}: the tracker position is given twice (tracker_position_m in "
                                 "[measurement] and [constraints.tracker]); keep one.")
        val = meas["tracker_position_m"]
        rows = val if isinstance(val, list) and val and all(isinstance(v, list) for v in val) else [val]
        return np.array([number_list(v, "tracker_position_m", where, 3, "x, y, z") for v in rows])
    tables = trk if isinstance(trk, list) else [trk] if isinstance(trk, dict) else []
    if not tables:
        raise RobotFileError(f"{where}: noise_model = \"tracker\" needs the tracker position: "
                             "tracker_position_m in [measurement] or position_m in [constraints.tracker].")
    out = []
    for t in tables:
        if not isinstance(t, dict) or "position_m" not in t:
            raise RobotFileError(f"{where}: [constraints.tracker] needs 'position_m'.")
        out.append(number_list(t["position_m"], "position_m", where, 3, "x, y, z"))
    return np.array(out)


def _placement(tab: dict[str, Any], stem: str, where: str) -> NDArray[np.float64] | None:
    xyz_key, rpy_key = f"{stem}_xyz_m", f"{stem}_rpy_deg"
    if xyz_key not in tab and rpy_key not in tab:
        return None
    xyz = number_list(tab.get(xyz_key, [0, 0, 0]), xyz_key, where, 3, "x, y, z")
    rpy = number_list(tab.get(rpy_key, [0, 0, 0]), rpy_key, where, 3, "roll, pitch, yaw")
    return rpy_matrix(xyz, np.radians(rpy))


def _markers_or_tool(meas: dict[str, Any], kind: str, where: str) -> tuple[Any, Any]:
    if kind == "position":
        if "tool_xyz_m" in meas or "tool_rpy_deg" in meas:
            raise RobotFileError(f"{where}: tool_xyz_m / tool_rpy_deg are for kind = \"pose\"; "
                                 "a position measurement takes markers_m.")
        if "noise_std_rad" in meas:
            raise RobotFileError(f"{where}: noise_std_rad is for kind = \"pose\" (a position "
                                 "measurement has no orientation rows).")
        mk = meas.get("markers_m", [[0.0, 0.0, 0.0]])
        if not isinstance(mk, list) or not mk or not all(isinstance(p, list) for p in mk):
            raise RobotFileError(f"{where}: 'markers_m' must be a non-empty list of [x, y, z] points.")
        return np.array([number_list(p, "markers_m", where, 3, "x, y, z") for p in mk]), None
    if "markers_m" in meas:
        raise RobotFileError(f"{where}: markers_m is for kind = \"position\"; a pose measurement "
                             "takes tool_xyz_m and tool_rpy_deg.")
    return None, _placement(meas, "tool", where)


def serial_options(cfg: dict[str, Any], where: str) -> SerialOptions:
    """Parse and check the tables every serial kind shares; raises RobotFileError (one line)."""
    robot = table(cfg, "robot", where)
    meas = table(cfg, "measurement", where, required=False)
    pars = table(cfg, "parameters", where, required=False)
    check_keys(meas, _MEAS_KEYS, where, "measurement")
    check_keys(pars, _PARAM_KEYS, where, "parameters")
    name = robot.get("name", where.rsplit("/", 1)[-1].removesuffix(".toml"))
    if not isinstance(name, str) or not name:
        raise RobotFileError(f"{where}: 'name' in [robot] must be a non-empty string.")
    desc = robot.get("description", "")
    if not isinstance(desc, str):
        raise RobotFileError(f"{where}: 'description' in [robot] must be a string.")
    base = _placement(robot, "base", where)
    kind = meas.get("kind", "position")
    if kind not in ("position", "pose"):
        raise RobotFileError(f"{where}: [measurement] kind must be \"position\" or \"pose\"; got {kind!r}.")
    markers, tool = _markers_or_tool(meas, kind, where)
    scale = pars.get("angle_scale_m")
    if scale is not None:
        scale = number(scale, "angle_scale_m", where, positive=True)
    measurement = Measurement(
        kind=kind, markers=markers, tool=tool, base=np.eye(4) if base is None else base,
        base_params=flag(pars, "base", True, where, "parameters"),
        tool_params=flag(pars, "tool", True, where, "parameters"),
        noise_std_m=_noise(meas.get("noise_std_m", 1e-4), "noise_std_m", where),
        noise_std_rad=_noise(meas.get("noise_std_rad", 1e-4), "noise_std_rad", where),
        angle_scale_m=scale, **_tracker_noise(cfg, meas, where))
    return SerialOptions(
        name=name, description=desc, measurement=measurement,
        identifiable=flag(pars, "identifiable", True, where, "parameters"),
        identifiable_poses=check_limit(integer(pars, "identifiable_poses", 200, 2, where, "parameters"),
                                       "MAX_IDENTIFIABLE_POSES", "'identifiable_poses' in [parameters]",
                                       where),
        identifiable_seed=integer(pars, "identifiable_seed", 0, 0, where, "parameters"),
        fixed=_names(pars.get("fixed", []), "fixed", where))


def _names(val: Any, key: str, where: str) -> tuple[str, ...]:
    if not isinstance(val, list) or not all(isinstance(v, str) for v in val):
        raise RobotFileError(f"{where}: '{key}' in [parameters] must be a list of parameter names.")
    return tuple(val)


def _identifiable(model: KinematicModel, opts: SerialOptions) -> KinematicModel:
    """The model on its identifiable base parameters, unless the file says ``identifiable = false``."""
    if not opts.identifiable:
        if opts.fixed:
            raise RobotFileError(f"{opts.name}: 'fixed' in [parameters] holds parameters out of the "
                                 "identifiable reduction; it needs identifiable = true.")
        return model
    from ..models.identifiability import identifiable_model

    from ..errors import InvalidInputError

    try:
        return identifiable_model(model, n_poses=opts.identifiable_poses, seed=opts.identifiable_seed,
                                  fixed=opts.fixed)
    except InvalidInputError as e:
        if isinstance(e, RobotFileError) or "fixed parameter" not in str(e):
            raise
        raise RobotFileError(f"{opts.name}: {e}") from None


def _finish(cb: ChainBuilder, opts: SerialOptions, names: Sequence[str], types: Sequence[str],
            lower: NDArray[np.float64], upper: NDArray[np.float64]) -> KinematicModel:
    model = cb.finish(name=opts.name, joint_names=names, joint_types=types, lower=lower, upper=upper,
                      measurement=opts.measurement, description=opts.description)
    return _identifiable(model, opts)


# -- DH and modified DH -------------------------------------------------------------------------------------
_DH_KEYS = COMMON_ROBOT_KEYS | {"a_m", "alpha_deg", "alpha_rad", "d_m", "theta_offset_deg",
                                "theta_offset_rad", "joint_types", "joint_limits_deg",
                                "joint_limits_rad", "joint_limits_m"}


def _prismatic_limits(robot: dict[str, Any], pri: list[int], where: str) -> NDArray[np.float64]:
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
    return pairs


def _dh_limits(robot: dict[str, Any], types: Sequence[str],
               where: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Revolute limits from joint_limits_deg/rad (one pair per revolute joint, default +-180 deg),
    prismatic limits from joint_limits_m (one pair per prismatic joint, required)."""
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
        pairs = _prismatic_limits(robot, pri, where)
        lo[pri], hi[pri] = pairs[:, 0], pairs[:, 1]
    elif "joint_limits_m" in robot:
        raise RobotFileError(f"{where}: joint_limits_m given but no joint is prismatic.")
    return lo, hi


def _joint_types(robot: dict[str, Any], n: int, where: str) -> tuple[str, ...]:
    types_raw = robot.get("joint_types", ["revolute"] * n)
    alias = {"r": "revolute", "revolute": "revolute", "p": "prismatic", "prismatic": "prismatic"}
    if not isinstance(types_raw, list) or len(types_raw) != n or not all(
            isinstance(t, str) and t.lower() in alias for t in types_raw):
        raise RobotFileError(f"{where}: 'joint_types' must be {n} entries, each \"revolute\" or \"prismatic\".")
    return tuple(alias[t.lower()] for t in types_raw)


def _build_dh(convention: str, cfg: dict[str, Any], where: str) -> KinematicModel:
    robot = table(cfg, "robot", where)
    keys = _DH_KEYS | ({"dbeta_joints", "beta_deg", "beta_rad"} if convention == "modified" else set())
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
    alpha = angles(robot, "alpha", n, where, required=True)
    theta = angles(robot, "theta_offset", n, where, required=False)
    types = _joint_types(robot, n, where)
    lo, hi = _dh_limits(robot, types, where)
    dbeta = robot.get("dbeta_joints", [])
    if not isinstance(dbeta, list):
        raise RobotFileError(f"{where}: 'dbeta_joints' must be a list of joint numbers (1..{n}).")
    meas = opts.measurement
    beta = angles(robot, "beta", n, where, required=False) if convention == "modified" else None
    cb, types = build_chain(convention, a, alpha, d, theta, types, dbeta, meas.base, meas.base_params, where,
                            beta=beta)
    return _finish(cb, opts, joint_names(robot, n, where), types, lo, hi)


def build_dh(cfg: dict[str, Any], base_dir: Path, where: str) -> KinematicModel:
    """Builder of ``kind = "dh"`` robot files (standard DH); see the shipped ur5.toml."""
    return _build_dh("standard", cfg, where)


def build_mdh(cfg: dict[str, Any], base_dir: Path, where: str) -> KinematicModel:
    """Builder of ``kind = "mdh"`` robot files (modified DH, optional ``dbeta_joints``)."""
    return _build_dh("modified", cfg, where)


# -- URDF -----------------------------------------------------------------------------------------------
_URDF_KEYS = COMMON_ROBOT_KEYS - {"joint_names"} | {"urdf", "base_link", "tip_link",
                                                   "joint_limits_deg", "joint_limits_rad"}


def build_urdf(cfg: dict[str, Any], base_dir: Path, where: str) -> KinematicModel:
    """Builder of ``kind = "urdf"`` robot files: ``urdf`` (a path relative to the TOML file),
    ``base_link``, ``tip_link``; optional ``joint_limits_deg`` overriding the URDF limits
    (all movable joints revolute/continuous)."""
    from .urdf_files import read_urdf_text

    robot = table(cfg, "robot", where)
    check_keys(robot, _URDF_KEYS, where, "robot")
    opts = serial_options(cfg, where)
    rel = robot.get("urdf")
    if not isinstance(rel, str) or not rel:
        raise RobotFileError(f"{where}: missing urdf = \"FILE.urdf\" in [robot] (path relative to the robot file).")
    for key in ("base_link", "tip_link"):
        if key in robot and (not isinstance(robot[key], str) or not robot[key]):
            raise RobotFileError(f"{where}: '{key}' must be a link name (a non-empty string).")
    text = read_urdf_text(Path(base_dir) / rel, where)
    _, chain = parse_urdf_chain(text, robot.get("base_link"), robot.get("tip_link"), f"{where}: {rel}")
    movable = movable_joints(chain)
    lo = hi = None
    if "joint_limits_deg" in robot or "joint_limits_rad" in robot:
        if any(j.type == "prismatic" for j in movable):
            raise RobotFileError(f"{where}: joint_limits_deg overrides only all-revolute chains; "
                                 "set the prismatic limits in the URDF.")
        lo, hi = joint_limits(robot, len(movable), where)
    model = chain_model(chain, opts.measurement, name=opts.name, lower=lo, upper=hi,
                        description=opts.description, where=f"{where}: {rel}")
    return _identifiable(model, opts)
