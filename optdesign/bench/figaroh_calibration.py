"""FIGAROH's kinematic calibration (its Levenberg-Marquardt fit) driven on optdesign's measurements.

FIGAROH (``pip install figaroh``, the ``bench-peers`` extra) calibrates a pinocchio model
read from a URDF: every joint placement gets six error parameters (``full_params``), the
unknown base (device) frame six, the marker offset three; a selection step keeps the
identifiable ones, then ``scipy.optimize.least_squares(method="lm")`` fits them. Its API reads
a YAML configuration and a CSV of measurements, so :func:`figaroh_identify` writes both into a
temporary folder and runs ``BaseCalibration.initialize()`` / ``solve()`` as FIGAROH's own
examples do.
"""

from __future__ import annotations

import csv
import io
import tempfile
import time
import warnings
from contextlib import redirect_stderr, redirect_stdout
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["figaroh_identify", "identify_peers"]


def _import_figaroh() -> tuple[Any, Any, Any]:
    """FIGAROH's calibration class, its forward kinematics and pinocchio (noisy imports silenced)."""
    with warnings.catch_warnings(), redirect_stderr(io.StringIO()), redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")
        import pinocchio as pin
        from figaroh.calibration.base_calibration import BaseCalibration
        from figaroh.calibration.calibration_tools import calc_updated_fkm
    return BaseCalibration, calc_updated_fkm, pin


def _write_inputs(folder: Path, joints: list[str], q: NDArray[np.float64], y: NDArray[np.float64],
                  tool_frame: str, method: str) -> Path:
    """FIGAROH's unified YAML configuration and its measurement CSV (x1, y1, z1 + joint columns)."""
    import yaml

    data = folder / "measurements.csv"
    with data.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["x1", "y1", "z1", *joints])
        for qi, yi in zip(q, y):
            w.writerow([repr(float(v)) for v in (*yi, *qi)])
    task = {"enabled": True, "type": "kinematic_calibration",
            "parameters": {"calibration_level": "full_params", "include_non_geometric": False,
                           "outlier_threshold": None, "estimation": {"method": method}},
            "kinematics": {"base_frame": "universe", "tool_frame": tool_frame},
            "measurements": {"markers": [{"name": "marker", "measurable_dof": [True] * 3 + [False] * 3}],
                             "poses": {"base_pose": [0.0] * 6, "tool_pose": [0.0] * 6}},
            "data": {"source_file": str(data), "number_of_samples": int(q.shape[0])}}
    config = folder / "calibration.yaml"
    config.write_text(yaml.safe_dump({"robot": {"name": "robot"}, "tasks": {"calibration": task}}))
    return config


def figaroh_identify(urdf: str | Path, q: NDArray[np.float64], y: NDArray[np.float64],
                     q_held: NDArray[np.float64], *, noise_std_m: float, tool_frame: str = "tool0",
                     method: str = "structural") -> dict[str, Any]:
    """Fit the robot of ``urdf`` to marker positions with FIGAROH; predict held-out poses.

    Parameters
    ----------
    urdf : str or Path
        The robot's URDF; its revolute joints in chain order are the columns of ``q``.
    q, y : ndarray
        Measured poses (n, joints) in rad and the marker positions (n, 3) in m, in the
        measuring device's frame (unknown to the model: FIGAROH estimates it).
    q_held : ndarray
        Poses (m, joints) at which to predict the marker with the fitted model.
    noise_std_m : float
        Measurement noise std (m): FIGAROH's position weight is its inverse.
    tool_frame : str
        The URDF frame the marker is fixed to (its offset is fitted).
    method : str
        FIGAROH's parameter selection (``estimation.method``): ``"structural"`` (its
        default, QR of the joint regressor at random poses) or ``"excitation"`` (on the
        measured poses, with the marker offset and device frame).

    Returns
    -------
    dict
        ``status`` ("ok" or "failed"), ``message``, ``time_s`` (configure + select + fit),
        ``n_params``, ``fit_rms_m`` and ``predicted_m`` (m, 3) at ``q_held`` (None if failed).
    """
    try:
        base_cls, fkm, pin = _import_figaroh()
    except Exception as e:  # noqa: BLE001 (any import failure means: not available here)
        return {"status": "failed", "message": f"figaroh not importable here: {type(e).__name__}: {e}",
                "predicted_m": None}

    class _PositionCalibration(base_cls):  # type: ignore[misc, valid-type]
        """Marker positions in an unknown device frame, weighted by the noise (as FIGAROH's UR10 example)."""

        def load_param(self, config_file: str, setting_type: str = "calibration") -> None:
            super().load_param(config_file, setting_type)
            # figaroh 1.0.2's configuration converter never sets these two keys; robot classes do
            self.calib_config["known_baseframe"] = False
            self.calib_config["known_tipframe"] = False

        def cost_function(self, var: NDArray[np.float64]) -> NDArray[np.float64]:
            est = fkm(self.model, self.data, var, self.q_measured, self.calib_config)
            return self.apply_measurement_weighting(self.PEE_measured - est, pos_weight=1.0 / noise_std_m)

    robot = pin.RobotWrapper.BuildFromURDF(str(urdf))
    with tempfile.TemporaryDirectory() as tmp, redirect_stdout(io.StringIO()), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        try:
            config = _write_inputs(Path(tmp), list(robot.model.names[1:]), q, y, tool_frame, method)
            cal = _PositionCalibration(robot, str(config))
            cal.initialize()
            res = cal.solve(enable_logging=False)
        except Exception as e:  # noqa: BLE001 (FIGAROH raises its own CalibrationError and others)
            return {"status": "failed", "message": f"FIGAROH failed: {type(e).__name__}: {e}",
                    "time_s": time.perf_counter() - t0, "predicted_m": None}
        elapsed = time.perf_counter() - t0
    cfg = cal.calib_config
    # calc_updated_fkm returns x of every sample, then y, then z
    fit = fkm(cal.model, cal.data, res.x, cal.q_measured, cfg).reshape(3, -1).T
    pred = fkm(cal.model, cal.data, res.x, np.asarray(q_held, float), dict(cfg, NbSample=len(q_held)))
    return {"status": "ok" if res.success else "failed", "message": str(res.message), "time_s": elapsed,
            "n_params": int(res.x.size), "fit_rms_m": float(np.sqrt(np.mean(np.sum((fit - y) ** 2, axis=1)))),
            "predicted_m": pred.reshape(3, -1).T}


def _rms(a: NDArray[np.float64], b: NDArray[np.float64]) -> float:
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


def identify_peers(seed: int = 0, n_fit: int = 30, n_held: int = 200) -> dict[str, Any]:
    """optdesign.identify and FIGAROH on the same synthetic UR5 measurements: held-out RMS and time.

    The truth is the shipped ``ur5`` with every geometric value off by 1 mm / 0.1 deg (std),
    seen by a device 1.0 m and 40 deg away from the base, 20 um noise per coordinate; FIGAROH
    calibrates the shipped ``ur5.urdf`` (the same nominal arm; the marker on ``tool0``).
    """
    from .. import identify, load_example
    from .._synthetic_measurements import perturbed_robot

    model = load_example("ur5")
    truth = perturbed_robot(model, seed=seed + 11, device_xyz_m=(0.8, -0.6, 0.3), device_rpy_deg=(15, -10, 40))
    rng = np.random.default_rng(seed + 3)
    q, qh = model.random_poses(n_fit, rng), model.random_poses(n_held, rng)
    y, yh = truth.measure(q, rng), truth.measure(qh, rng)
    t0 = time.perf_counter()
    ours = identify(model, (q, y), validate=(qh, yh))
    rows: dict[str, Any] = {"optdesign": {"status": ours.status, "time_s": time.perf_counter() - t0,
                                          "n_params": len(ours.param_names) + 6,   # + the device frame
                                          "fit_rms_m": ours.residual_rms_m,
                                          "held_out_rms_m": ours.validation["after_rms_m"]}}
    urdf = Path(__file__).resolve().parent.parent / "data" / "robots" / "ur5.urdf"
    for method in ("structural", "excitation"):
        r = figaroh_identify(urdf, q, y, qh, noise_std_m=truth.noise_std_m, method=method)
        pred = r.pop("predicted_m")
        r["held_out_rms_m"] = None if pred is None else _rms(pred, yh)
        rows[f"figaroh_{method}"] = r
    return {"n_fit": n_fit, "n_held": n_held, "noise_std_m": truth.noise_std_m,
            "before_rms_m": ours.validation["before_rms_m"], "rows": rows}
