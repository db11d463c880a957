"""The chain builder: the ops of a serial chain collected one by one, then a SerialModel.

Kept apart from :mod:`optdesign.models.spatial` (the model itself) to keep each module
readable; the DH and URDF kinematics build their chains with it.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from numpy.typing import NDArray

from ..errors import RobotFileError
from .chain_ops import _TWIST_SUFFIXES, Op, frame_ops, perturbation_ops
from .measurement import Measurement
from .spatial import SerialModel

__all__ = ["ChainBuilder"]


class ChainBuilder:
    """Collects the ops and parameter names of a chain, then makes the :class:`SerialModel`.

    Order of the parameters: base (if any), the joints in chain order, then the
    tool (pose) or marker (position) parameters.
    """

    def __init__(self) -> None:
        self.ops: list[Op] = []
        self.names: list[str] = []
        self.kinds: list[str] = []

    def param(self, name: str, kind: str) -> int:
        """Register a parameter; returns its index."""
        self.names.append(name)
        self.kinds.append(kind)
        return len(self.names) - 1

    def add(self, op: Op) -> None:
        self.ops.append(op)

    def frame(self, matrix: NDArray[np.float64], prefix: str | None) -> None:
        """A fixed frame, followed by its 6 displacement parameters ``<prefix>_dx..drz`` if ``prefix``."""
        self.ops.extend(frame_ops(matrix))
        if prefix:
            first = len(self.names)
            for s in _TWIST_SUFFIXES:
                self.param(f"{prefix}_{s}", "angle" if s.startswith("dr") else "length")
            self.ops.extend(perturbation_ops(first))

    def reach(self, markers: NDArray[np.float64], upper_abs: dict[int, float]) -> float:
        """Sum of the lengths of the constant translations of the chain plus the farthest marker.

        ``upper_abs[j]`` is the largest |value| of prismatic joint j.
        """
        total = 0.0
        for op in self.ops:
            if op.kind == "fixed":
                total += float(np.linalg.norm(op.matrix[:3, 3]))
            elif op.kind == "trans":
                total += abs(op.offset) + (abs(op.joint_scale) * upper_abs.get(op.joint, 0.0)
                                           if op.joint >= 0 else 0.0)
        if markers.size:
            total += float(np.max(np.linalg.norm(markers, axis=1)))
        return total

    def finish(self, *, name: str, joint_names: Sequence[str], joint_types: Sequence[str],
               lower: NDArray[np.float64], upper: NDArray[np.float64], measurement: Measurement,
               description: str = "") -> SerialModel:
        """Close the chain with the tool (pose) or markers (position) and build the model.

        The base frame is the caller's (it opens the chain, before the joints):
        ``measurement.base`` and ``measurement.base_params`` are not read here.
        """
        where = f"robot {name!r}"

        def vec3(v: Any, key: str) -> NDArray[np.float64]:
            a = np.asarray(v, dtype=float).reshape(-1)
            if a.size == 1:
                a = np.full(3, a[0])
            if a.size != 3 or not np.all(np.isfinite(a)) or np.any(a <= 0):
                raise RobotFileError(f"{where}: {key} must be a number > 0 or 3 numbers > 0; got {v!r}.")
            return a

        meas = measurement
        tool_params = meas.tool_params
        noise_std_m, noise_std_rad, angle_scale_m = meas.noise_std_m, meas.noise_std_rad, meas.angle_scale_m
        noise = meas.noise()
        if noise is not None:  # the position rows' std at range 0 (there the tracker noise is isotropic)
            noise_std_m = noise.transverse_std_m[0]
        if meas.kind == "pose":
            self.frame(np.eye(4) if meas.tool is None else meas.tool, "tool" if tool_params else None)
            mk = np.zeros((0, 3))
            sig = np.concatenate([vec3(noise_std_m, "noise_std_m"), vec3(noise_std_rad, "noise_std_rad")])
        else:
            mk = np.zeros((1, 3)) if meas.markers is None else np.asarray(meas.markers, dtype=float).reshape(-1, 3)
            k = mk.shape[0]
            if tool_params:
                for j in range(k):
                    tag = "tool" if k == 1 else f"tool{j + 1}"
                    for c in "xyz":
                        self.param(f"{tag}_d{c}", "length")
            sig = np.tile(vec3(noise_std_m, "noise_std_m"), k)
        if noise is not None and meas.kind == "position":
            for pname, kind in noise.station_param_names():
                self.param(pname, kind)
        lo = np.asarray(lower, dtype=float)
        hi = np.asarray(upper, dtype=float)
        pris = {j: max(abs(lo[j]), abs(hi[j])) for j, t in enumerate(joint_types) if t == "prismatic"}
        scale = self.reach(mk, pris) if angle_scale_m is None else float(angle_scale_m)
        if angle_scale_m is None and not scale > 0:
            scale = 1.0  # a chain of pure rotations about one point: any positive scale will do
        return SerialModel(
            ops=tuple(self.ops), joint_names=tuple(joint_names), joint_types=tuple(joint_types),
            lower=lo, upper=hi, param_names=tuple(self.names), param_kinds=tuple(self.kinds),
            measurement=meas.kind, markers=mk if meas.kind == "position" else np.zeros((1, 3)),
            marker_params=bool(tool_params and meas.kind == "position"), noise_std=sig,
            angle_scale_m=scale, name=name, description=description, noise=noise)
