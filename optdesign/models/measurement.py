"""What is measured on a serial chain, and which frames carry error parameters: one value.

:func:`~optdesign.models.dh.dh_model`, :func:`~optdesign.models.dh.mdh_model` and
:func:`~optdesign.models.urdf.urdf_model` take one :class:`Measurement` instead of the
nine keyword arguments it groups; the robot-file loader (:mod:`optdesign.io.robot_kinds`)
builds it from the ``[measurement]`` and ``[parameters]`` tables and the base placement.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._validation import readonly
from ..errors import RobotFileError
from .noise import TrackerNoise

__all__ = ["Measurement", "as_measurement"]

_KINDS = ("position", "pose")
_NOISE_MODELS = ("isotropic", "tracker")


def _matrix4(val: Any, key: str) -> NDArray[np.float64] | None:
    if val is None:
        return None
    try:
        M = np.array(val, dtype=float)
    except (TypeError, ValueError):
        raise RobotFileError(f"Measurement '{key}' must be a 4x4 transform of numbers.") from None
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        raise RobotFileError(f"Measurement '{key}' must be a finite 4x4 transform; got shape {M.shape}.")
    return readonly(M)


@dataclass(frozen=True, eq=False)
class Measurement:
    """The measurement of a serial chain and the frames that get error parameters.

    Parameters
    ----------
    kind : {"position", "pose"}
        Marker positions, or the tool frame's position and orientation.
    markers : array (k, 3), optional
        Marker points in the flange frame (position); default the flange origin.
    tool : array (4, 4), optional
        Nominal tool transform in the flange frame (pose); default the identity.
    base : array (4, 4), optional
        Nominal base transform; default the identity.
    base_params, tool_params : bool
        Include the 6 base parameters, and the tool (6) or marker (3 each) parameters.
    noise_std_m, noise_std_rad : float or 3 floats
        Noise std of the position rows (m) and of the orientation rows (rad, pose only).
    angle_scale_m : float, optional
        Lever arm of the angle parameters (m); default the chain's reach bound.
    noise_model : {"isotropic", "tracker"}
        ``"isotropic"``: the constant ``noise_std_m`` per position row. ``"tracker"``: a laser
        tracker's noise (:class:`~optdesign.models.noise.TrackerNoise`), std ``a + b * range``
        along (``distance_std_m``) and across (``transverse_std_m``) the line of sight from
        ``tracker_position_m``; orientation rows (pose) keep ``noise_std_rad``.
    distance_std_m, transverse_std_m : (a, b), tracker only
    tracker_position_m : 3 floats, tracker only
        The tracker's position (m) in the measurement frame.

    Examples
    --------
    >>> Measurement("pose", noise_std_rad=2e-4).kind
    'pose'
    """

    kind: str = "position"
    markers: Any = None
    tool: Any = None
    base: Any = None
    base_params: bool = True
    tool_params: bool = True
    noise_std_m: Any = 1e-4
    noise_std_rad: Any = 1e-4
    angle_scale_m: float | None = None
    noise_model: str = "isotropic"
    distance_std_m: Any = None
    transverse_std_m: Any = None
    tracker_position_m: Any = None

    def __post_init__(self) -> None:
        if self.kind not in _KINDS:
            raise RobotFileError(f"measurement kind must be 'position' or 'pose'; got {self.kind!r}.")
        if self.markers is not None:
            try:
                mk = np.array(self.markers, dtype=float).reshape(-1, 3)
            except (TypeError, ValueError):
                raise RobotFileError("Measurement 'markers' must be [x, y, z] points (metres).") from None
            object.__setattr__(self, "markers", readonly(mk))
        object.__setattr__(self, "tool", _matrix4(self.tool, "tool"))
        object.__setattr__(self, "base", _matrix4(self.base, "base"))
        for key in ("base_params", "tool_params"):
            if not isinstance(getattr(self, key), (bool, np.bool_)):
                raise RobotFileError(f"Measurement '{key}' must be True or False; got {getattr(self, key)!r}.")
        if self.noise_model not in _NOISE_MODELS:
            raise RobotFileError(f"measurement noise_model must be 'isotropic' or 'tracker'; "
                                 f"got {self.noise_model!r}.")
        tracker_keys = ("distance_std_m", "transverse_std_m", "tracker_position_m")
        if self.noise_model == "isotropic":
            given = [k for k in tracker_keys if getattr(self, k) is not None]
            if given:
                raise RobotFileError(f"measurement {given[0]} is for noise_model = 'tracker'.")
        else:
            missing = [k for k in tracker_keys if getattr(self, k) is None]
            if missing:
                raise RobotFileError(f"measurement noise_model = 'tracker' needs {missing[0]}"
                                     + (" (or a [constraints.tracker] position_m in a robot file)."
                                        if missing[0] == "tracker_position_m" else "."))
            object.__setattr__(self, "_noise", TrackerNoise(self.tracker_position_m, self.distance_std_m,
                                                            self.transverse_std_m, "measurement"))

    def noise(self) -> TrackerNoise | None:
        """The pose-dependent noise model, or None for the constant (isotropic) noise std."""
        return self.__dict__.get("_noise")


def as_measurement(measurement: "Measurement | str") -> Measurement:
    """``measurement`` itself, or ``Measurement(kind=measurement)`` for the shorthand ``"pose"``/``"position"``."""
    if isinstance(measurement, Measurement):
        return measurement
    if isinstance(measurement, str):
        return Measurement(kind=measurement)
    raise RobotFileError(f"measurement must be a Measurement or 'position'/'pose'; got "
                         f"{type(measurement).__name__}.")
