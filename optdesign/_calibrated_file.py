"""The calibrated robot file: the nominal file with the identified geometry, and its origin.

The identified robot is written as a robot file of the same kind (DH and modified DH: the
``a_m``, ``alpha_deg``, ``d_m``, ``theta_offset_deg`` columns, ``markers_m`` or the tool
placement; every other table is kept), so every command reads it as it reads the nominal one.
The base placement stays nominal: the device frame absorbed the base parameters, and it is
written in the ``[calibration]`` table (:mod:`optdesign.io.calibration`) with the nominal
file's name, so that the file plus that frame reproduce the fitted measurements.
"""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InvalidInputError
from .formats.files import atomic_write, check_output_path
from .models.chain_ops import forward, perturbation_ops, NUMPY

__all__ = ["write_calibrated", "calibrated_toml", "toml_text", "check_writable_kind"]

_KINDS = ("dh", "mdh", "urdf")


# -- a small TOML writer (the values robot files hold: numbers, strings, booleans, lists, tables) --
def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        f = float(v)
        if not math.isfinite(f):
            raise InvalidInputError("a calibrated robot file cannot hold a non-finite number.")
        return repr(f)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    raise InvalidInputError(f"a calibrated robot file cannot hold a {type(v).__name__}.")


def _table(name: str, tab: dict[str, Any], out: list[str], array: bool = False) -> None:
    out.append(f"[[{name}]]" if array else f"[{name}]")
    subs = []
    for k, v in tab.items():
        if isinstance(v, dict) or (isinstance(v, list) and v and all(isinstance(x, dict) for x in v)):
            subs.append((k, v))
        else:
            out.append(f"{k} = {_value(v)}")
    out.append("")
    for k, v in subs:
        if isinstance(v, dict):
            _table(f"{name}.{k}", v, out)
        else:
            for item in v:
                _table(f"{name}.{k}", item, out, array=True)


def toml_text(cfg: dict[str, Any], header: str = "") -> str:
    """TOML text of a dict of tables (``[robot]`` first), as :mod:`tomllib` reads it back."""
    out = [f"# {line}" for line in header.splitlines()] + ([""] if header else [])
    for name in sorted(cfg, key=lambda k: k != "robot"):
        if not isinstance(cfg[name], dict):
            raise InvalidInputError(f"a robot file's top level holds tables only; got {name!r}.")
        _table(name, cfg[name], out)
    return "\n".join(out).rstrip() + "\n"


# -- the identified values in the file's keys ------------------------------------------------------------
def _frame_of_twist(T0: Any, twist: Any) -> Any:
    """``T0`` followed by the 6 perturbation ops (dx, dy, dz, drx, dry, drz) with values ``twist``."""
    return np.asarray(T0, dtype=float) @ np.asarray(forward(perturbation_ops(0), [], list(twist), NUMPY))


def _xyz_rpy(T: Any) -> tuple[list[float], list[float]]:
    from scipy.spatial.transform import Rotation

    ypr = Rotation.from_matrix(np.asarray(T)[:3, :3]).as_euler("ZYX", degrees=True)
    return [float(v) for v in np.asarray(T)[:3, 3]], [float(ypr[2]), float(ypr[1]), float(ypr[0])]


def calibrated_toml(res: Any, robot_path: str | Path, nominal_ref: str, urdf_name: str | None = None
                    ) -> tuple[dict[str, Any], str | None]:
    """The calibrated robot file's tables for an :class:`~optdesign.identify.IdentifyResult`, and for
    a URDF robot the corrected URDF's text (its file named ``urdf_name`` beside the TOML)."""
    where = str(robot_path)
    with open(robot_path, "rb") as fh:
        cfg = tomllib.load(fh)
    robot = dict(cfg["robot"])
    kind = robot.get("kind")
    if kind not in _KINDS:
        raise InvalidInputError(f"identify --out writes DH, modified-DH and URDF robot files; {where} is of "
                                f"kind {kind!r} (the identified values are in the report and --json).")
    urdf_text = None
    if kind == "urdf":
        urdf_text = _corrected_urdf(res, robot, Path(robot_path).parent, where)
        robot["urdf"] = urdf_name
    else:
        _dh_columns(robot, {g.name: g for g in res.geometry})
    meas = _markers_or_tool(dict(cfg.get("measurement", {})), res)
    robot["description"] = (str(robot.get("description", "")) + " (calibrated)").strip()
    # The nominal design's reduction, kept: the identified (no longer exactly parallel) axes would
    # otherwise split parameters it merged into ill-conditioned pairs.
    pars = dict(cfg.get("parameters", {}))
    pars["fixed"] = list(res.problem.design.unidentifiable)
    cfg = dict(cfg)
    cfg["robot"], cfg["measurement"], cfg["parameters"] = robot, meas, pars
    xyz, rpy = _xyz_rpy(res.device_frame)
    cfg["calibration"] = {"nominal": nominal_ref, "measurements": str(res.source),
                          "device_xyz_m": xyz, "device_rpy_deg": rpy,
                          "residual_rms_m": float(res.residual_rms_m), "n_poses": int(res.n_poses)}
    return cfg, urdf_text


def _angles_deg(robot: dict[str, Any], stem: str, n: int) -> Any:
    """The nominal ``<stem>_deg`` / ``_rad`` column as radians, popped from ``robot`` (zeros if absent)."""
    old_deg, old_rad = robot.pop(f"{stem}_deg", None), robot.pop(f"{stem}_rad", None)
    if old_deg is not None:
        return np.radians(old_deg)
    return np.asarray(old_rad, dtype=float) if old_rad is not None else np.zeros(n)


def _dh_columns(robot: dict[str, Any], values: dict[str, Any]) -> None:
    """The identified DH table in ``robot``'s keys (angles in degrees)."""
    n = len(robot["a_m"])
    for key, stem in (("a_m", "a_"), ("d_m", "d_")):
        robot[key] = [float(values[f"{stem}{k}"].identified) if f"{stem}{k}" in values
                      else float(robot[key][k - 1]) for k in range(1, n + 1)]
    stems = [("alpha", "alpha_"), ("theta_offset", "theta_offset_")]
    if any(g.param.startswith("dbeta_") for g in values.values()):
        stems.append(("beta", "beta_"))
    for stem, name in stems:
        old = _angles_deg(robot, stem, n)
        robot[f"{stem}_deg"] = [math.degrees(values[f"{name}{k}"].identified) if f"{name}{k}" in values
                                else math.degrees(float(old[k - 1])) for k in range(1, n + 1)]


def _corrected_urdf(res: Any, robot: dict[str, Any], base_dir: Path, where: str) -> str:
    """The nominal URDF with every joint of the chain placed at its identified origin."""
    import xml.etree.ElementTree as ET

    from .io.urdf_files import read_urdf_text
    from .models.urdf import parse_urdf_chain

    text = read_urdf_text(base_dir / robot["urdf"], where)
    _, chain = parse_urdf_chain(text, robot.get("base_link"), robot.get("tip_link"), where)
    root = ET.fromstring(text)
    elements = {el.get("name"): el for el in root.findall("joint")}
    names = list(res.problem.full.param_names)
    x = np.asarray(res.full_params)
    k = 0
    for j in chain:
        if j.type == "fixed":
            continue
        k += 1
        idx = [names.index(f"{s}_{k}") for s in ("dx", "dy", "dz", "drx", "dry", "drz")]
        if not np.any(x[idx]):
            continue
        xyz, rpy = _xyz_rpy(_frame_of_twist(j.origin, x[idx]))
        el = elements[j.name]
        org = el.find("origin")
        if org is None:
            org = ET.SubElement(el, "origin")
        org.set("xyz", " ".join(repr(v) for v in xyz))
        org.set("rpy", " ".join(repr(math.radians(v)) for v in rpy))
    return ET.tostring(root, encoding="unicode") + "\n"


def _markers_or_tool(meas: dict[str, Any], res: Any) -> dict[str, Any]:
    """``[measurement]`` with the identified markers (position) or tool placement (pose)."""
    full = res.problem.full
    if full.measurement == "position" and full.marker_params:
        k = full.markers.shape[0]
        x = np.asarray(res.full_params)[full.n_params - 3 * k:].reshape(k, 3)
        meas["markers_m"] = (np.asarray(full.markers) + x).tolist()
    elif full.measurement == "pose" and "tool_dx" in full.param_names:
        idx = [full.param_names.index(f"tool_{s}") for s in ("dx", "dy", "dz", "drx", "dry", "drz")]
        tool = _frame_of_twist(_tool0(meas), np.asarray(res.full_params)[idx])
        meas["tool_xyz_m"], meas["tool_rpy_deg"] = _xyz_rpy(tool)
    return meas


def _tool0(meas: dict[str, Any]) -> Any:
    from .models.spatial import rpy_matrix

    return rpy_matrix(meas.get("tool_xyz_m", [0, 0, 0]), np.radians(meas.get("tool_rpy_deg", [0, 0, 0])))


def check_writable_kind(model: Any) -> None:
    """Refuse a robot whose file cannot hold the identified values (a planar chain: no link angles)."""
    from .models.planar import PlanarModel

    if isinstance(getattr(model, "full", model), PlanarModel):
        raise InvalidInputError(f"identify --out: a planar robot file (kind = \"planar\") holds link lengths "
                                f"only, not the identified link angles of {model.name!r}; the values are in the "
                                "report (--json).")


def write_calibrated(res: Any, robot_path: str | Path | None, out: str | Path,
                     nominal_name: str | None = None) -> Path:
    """Write the calibrated robot file ``out`` (atomically) and check that it loads back.

    ``robot_path`` is the nominal robot file; the ``[calibration]`` table names it relative to
    ``out`` (or by ``nominal_name``, a shipped example). A URDF robot's corrected URDF is written
    beside ``out`` (same name, ``.urdf``), every joint at its identified origin.
    """
    if robot_path is None:
        raise InvalidInputError("identify: writing a calibrated robot file needs the nominal robot's file "
                                "(a path or a shipped example name), not a model object.")
    check_writable_kind(res.model)
    target = check_output_path(out)
    if nominal_name is None:
        nominal_name = os.path.relpath(Path(robot_path).resolve(), target.resolve().parent)
    urdf_name = target.with_suffix(".urdf").name
    nominal_urdf = tomllib.loads(Path(robot_path).read_text()).get("robot", {}).get("urdf")
    if nominal_urdf and (Path(robot_path).parent / nominal_urdf).resolve() == (target.parent / urdf_name).resolve():
        raise InvalidInputError(f"identify --out {out}: the corrected URDF would replace the nominal "
                                f"{nominal_urdf}; write the calibrated file elsewhere or under another name.")
    cfg, urdf_text = calibrated_toml(res, robot_path, nominal_name, urdf_name)
    text = toml_text(cfg, header=f"Calibrated from {res.source} by optdesign identify "
                     f"({res.n_poses} poses, residual RMS {res.residual_rms_m * 1e3:.4f} mm).")
    from .io.robot_files import robot_from_dict

    if urdf_text is not None:
        atomic_write(target.parent / urdf_name, urdf_text)   # the TOML loads it from there
    robot_from_dict(tomllib.loads(text), target.parent if urdf_text is not None else Path(robot_path).parent,
                    str(out))  # it must load back
    atomic_write(target, text)
    return target
