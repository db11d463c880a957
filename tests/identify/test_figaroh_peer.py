"""identify against FIGAROH's calibration fit (the peer) on the same measurements and held-out poses."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

import optdesign
from optdesign._calibrated_file import write_calibrated
from optdesign.bench.figaroh_calibration import figaroh_identify
from optdesign.io.calibration import calibration_of, device_matrix
from optdesign.io.examples import example_path

pytestmark = pytest.mark.skipif(importlib.util.find_spec("figaroh") is None,
                                reason="figaroh is not installed (pip install -e '.[bench-peers]')")

URDF = Path(optdesign.__file__).parent / "data" / "robots" / "ur5.urdf"


def _rms(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1))))


@pytest.fixture(scope="module")
def case(ur5_case):
    """The identify tests' case (tests/identify/conftest.py) without the truth."""
    model, _, q, y, qh, yh = ur5_case
    return model, q, y, qh, yh


def test_urdf_is_the_dh_arm_the_measurements_come_from(case):
    """Both fits start from the same nominal robot: ur5.urdf's tool0 in its 'base' frame is the DH flange."""
    import pinocchio as pin

    model, q, *_ = case
    robot = pin.RobotWrapper.BuildFromURDF(str(URDF))
    base, tool = robot.model.getFrameId("base"), robot.model.getFrameId("tool0")
    pts = model.full.measure(q, np.zeros(model.full.n_params)).reshape(-1, 3)
    for qi, p in zip(q, pts):
        pin.framesForwardKinematics(robot.model, robot.data, qi)
        T = robot.data.oMf[base].inverse() * robot.data.oMf[tool]
        assert np.allclose(T.rotation.T @ (p - T.translation), [0.05, 0.0, 0.03], atol=1e-12)


def test_exported_model_predicts_held_out_points_at_least_as_well_as_figaroh(case, tmp_path):
    model, q, y, qh, yh = case
    res = optdesign.identify(model, (q, y))
    out = write_calibrated(res, example_path("ur5"), tmp_path / "cal.toml", nominal_name="ur5")
    cal = optdesign.load_robot(out)
    D = device_matrix(calibration_of(out))
    ours = _rms(cal.measure(qh) @ D[:3, :3].T + D[:3, 3], yh)
    structural = figaroh_identify(URDF, q, y, qh, noise_std_m=2e-5, method="structural")
    excitation = figaroh_identify(URDF, q, y, qh, noise_std_m=2e-5, method="excitation")
    assert structural["status"] == "ok" and excitation["status"] == "ok"
    # FIGAROH's best selection (on the measured poses) fits the data to the noise, as identify does:
    # the comparison is between two converged fits, not against a broken peer
    assert excitation["fit_rms_m"] < 2 * 2e-5 and res.residual_rms_m < 2 * 2e-5
    best = _rms(excitation["predicted_m"], yh)
    assert ours <= 1.02 * best
    # its default structural selection (joint regressor at the tool frame's origin) leaves out
    # directions the offset marker sees: a worse fit and a worse prediction
    assert ours < _rms(structural["predicted_m"], yh)
