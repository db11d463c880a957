"""The ``[calibration]`` table of a calibrated robot file: where its values came from.

``optdesign identify ROBOT --measurements meas.csv --out calibrated.toml`` writes a robot file
of the same kind with the identified geometry and this table::

    [calibration]
    nominal = "ur5.toml"              # the nominal robot file (relative to this file) or example name
    measurements = "meas.csv"
    device_xyz_m = [1.0, 0.5, -0.3]   # the measuring device's frame: robot frame -> device frame,
    device_rpy_deg = [-20, 10, 30]    #   URDF convention Rz(y) Ry(p) Rx(r)
    residual_rms_m = 2.4e-05
    n_poses = 30

The table does not change the model; :func:`calibration_of` reads it (``optdesign compensate``
finds the nominal robot there).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import RobotFileError
from ..formats.robot_toml import check_keys, number, number_list
from ..models.spatial import rpy_matrix

__all__ = ["CALIBRATION_KEYS", "check_calibration", "calibration_of", "device_matrix"]

CALIBRATION_KEYS = {"nominal", "measurements", "device_xyz_m", "device_rpy_deg", "residual_rms_m", "n_poses"}


def check_calibration(tab: dict[str, Any], where: str) -> None:
    """Check the ``[calibration]`` table's keys and values (one-line :class:`RobotFileError`)."""
    check_keys(tab, CALIBRATION_KEYS, where, "calibration")
    for key in ("nominal", "measurements"):
        if key in tab and not isinstance(tab[key], str):
            raise RobotFileError(f"{where}: '{key}' in [calibration] must be a string.")
    for key, what in (("device_xyz_m", "x, y, z"), ("device_rpy_deg", "roll, pitch, yaw")):
        if key in tab:
            number_list(tab[key], key, where, 3, what)
    if "residual_rms_m" in tab:
        number(tab["residual_rms_m"], "residual_rms_m", where)


def device_matrix(tab: dict[str, Any]) -> NDArray[np.float64]:
    """The device frame (4, 4) of a checked ``[calibration]`` table (identity when absent)."""
    return rpy_matrix(tab.get("device_xyz_m", [0, 0, 0]), np.radians(tab.get("device_rpy_deg", [0, 0, 0])))


def calibration_of(path: str | Path) -> dict[str, Any] | None:
    """The checked ``[calibration]`` table of the robot file ``path``, or None when it has none."""
    from ..limits import read_text_capped

    text = read_text_capped(path, "MAX_ROBOT_FILE_BYTES", f"robot file {path}", "load_robot", RobotFileError)
    try:
        cfg = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise RobotFileError(f"Robot file {path} is not valid TOML: {e}.") from None
    tab = cfg.get("calibration")
    if tab is None:
        return None
    if not isinstance(tab, dict):
        raise RobotFileError(f"{path}: [calibration] must be a table.")
    check_calibration(tab, str(path))
    return tab
