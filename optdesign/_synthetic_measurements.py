"""Synthetic measurements of a perturbed robot in a displaced device frame (examples and tests).

The shipped ``ur5-measured`` / ``ur5-held-out`` files are made by :func:`write_examples` (a test
checks that they regenerate byte for byte): the UR5 of ``ur5.toml`` with every geometric
parameter off by a draw of 1 mm / 0.1 deg std, seen by a device 1.3 m and 35 deg away from the
base, with 20 um of noise on each coordinate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .models import KinematicModel

__all__ = ["SyntheticRobot", "perturbed_robot", "write_examples", "EXAMPLES"]


@dataclass(frozen=True, eq=False)
class SyntheticRobot:
    """A true robot: full-model deviations ``params`` and the device frame ``device`` (4, 4)."""

    model: KinematicModel
    params: NDArray[np.float64]
    device: NDArray[np.float64]
    noise_std_m: float
    noise_std_rad: float

    def measure(self, q: NDArray[np.float64], rng: np.random.Generator | None = None) -> NDArray[np.float64]:
        """What the device sees at poses ``q`` (with noise when ``rng`` is given), model row order."""
        full = getattr(self.model, "full", self.model)
        d = self.device.shape[0] - 1           # 2: a planar chain in its plane
        R, t = self.device[:d, :d], self.device[:d, d]
        if getattr(full, "measurement", "position") == "pose":
            from ._identify_fit import matrix_rotvec, rotvec_matrix

            T = full.flange(q, self.params)
            y = np.concatenate([T[:, :3, 3] @ R.T + t, matrix_rotvec(R[None] @ T[:, :3, :3])], axis=1)
            if rng is not None:
                y[:, :3] += rng.standard_normal((q.shape[0], 3)) * self.noise_std_m
                noise = rotvec_matrix(rng.standard_normal((q.shape[0], 3)) * self.noise_std_rad)
                y[:, 3:] = matrix_rotvec(noise @ rotvec_matrix(y[:, 3:]))
            return y
        pts = full.measure(q, self.params).reshape(q.shape[0], -1, d) @ R.T + t
        y = pts.reshape(q.shape[0], -1)
        if rng is not None:
            y = y + rng.standard_normal(y.shape) * self.noise_std_m
        return y


def perturbed_robot(model: KinematicModel, seed: int, length_std_m: float = 1e-3,
                    angle_std_rad: float = math.radians(0.1), device_xyz_m: Any = (1.0, -0.7, 0.4),
                    device_rpy_deg: Any = (10.0, -5.0, 35.0), noise_std_m: float = 2e-5,
                    noise_std_rad: float = 2e-5) -> SyntheticRobot:
    """A true robot near ``model``: every full-model parameter drawn with the given std.

    A planar chain's device frame is in its plane: ``device_xyz_m``'s x, y and the yaw of
    ``device_rpy_deg`` (a (3, 3) homogeneous matrix).
    """
    from .models.planar import PlanarModel
    from .models.spatial import rpy_matrix

    full = getattr(model, "full", model)
    rng = np.random.default_rng(seed)
    std = np.where(np.asarray(full.param_kinds) == "angle", angle_std_rad, length_std_m)
    params = rng.standard_normal(full.n_params) * std
    device = rpy_matrix(device_xyz_m, np.radians(device_rpy_deg))
    if isinstance(full, PlanarModel):
        device = np.delete(np.delete(device, 2, axis=0), 2, axis=1)
        device[:2, :2] = rpy_matrix((0, 0, 0), (0, 0, math.radians(device_rpy_deg[2])))[:2, :2]
    return SyntheticRobot(model, params, device, noise_std_m, noise_std_rad)


#: The shipped files: name -> (robot, poses, seed of the poses and noise).
EXAMPLES = {"ur5-measured": ("ur5", 30, 1), "ur5-held-out": ("ur5", 20, 2)}


def write_examples(folder: str | Path) -> list[Path]:
    """Write the shipped synthetic measurement files into ``folder``; return their paths."""
    from .formats.files import atomic_write
    from .formats.measurements import measurements_csv
    from .io import load_example

    out = []
    for name, (robot, n, seed) in EXAMPLES.items():
        model = load_example(robot)
        truth = perturbed_robot(model, seed=0)
        rng = np.random.default_rng(seed)
        q = np.round(model.random_poses(n, rng), 6)   # joint values as a controller would log them
        y = truth.measure(q, rng)
        text = measurements_csv(model.joint_names, q, y, robot=model.name,
                                source=f"synthetic: optdesign._synthetic_measurements.write_examples, {name}")
        out.append(atomic_write(Path(folder) / f"{name}.csv", text))
    return out


if __name__ == "__main__":  # regenerate the shipped files
    import sys

    for p in write_examples(sys.argv[1] if len(sys.argv) > 1 else Path(__file__).parent / "data" / "measurements"):
        print(p)
