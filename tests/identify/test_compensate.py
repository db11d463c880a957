"""compensate: the calibrated robot reaches what the nominal one would have, on a noise-free truth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import optdesign
from optdesign._calibrated_file import write_calibrated
from optdesign._synthetic_measurements import perturbed_robot
from optdesign.cli import main
from optdesign.compensate import _joint_jacobian, _joint_model, compensate
from optdesign.io.examples import example_path


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    model = optdesign.load_example("ur5")
    truth = perturbed_robot(model, seed=4)
    keep = np.zeros(model.full.n_params)
    keep[model.report.base_index] = 1.0   # a truth the reduced model represents exactly
    truth = dataclasses.replace(truth, params=truth.params * keep)
    q = model.random_poses(40, np.random.default_rng(8))
    res = optdesign.identify(model, (q, truth.measure(q)))
    out = write_calibrated(res, example_path("ur5"), tmp_path_factory.mktemp("c") / "cal.toml",
                           nominal_name="ur5")
    return model, truth, res, out


def _reached(truth, res, q):
    """Where the true robot puts the marker at ``q``, in the robot frame (the device frame undone)."""
    D = res.device_frame
    return (truth.measure(q) - D[:3, 3]) @ D[:3, :3]


def test_compensated_joints_put_the_true_robot_on_the_nominal_targets(calibrated):
    model, truth, res, out = calibrated
    qt = model.random_poses(2000, np.random.default_rng(1))
    c = compensate(out, qt)
    assert c.status == "converged" and c.converged == 2000
    assert np.max(np.linalg.norm(_reached(truth, res, c.q) - model.measure(qt), axis=1)) < 1e-6
    # uncompensated, the same joints miss by about a millimetre
    assert np.median(np.linalg.norm(_reached(truth, res, qt) - model.measure(qt), axis=1)) > 3e-4


def test_cartesian_targets_are_reached_from_their_nominal_joints(calibrated):
    model, truth, res, out = calibrated
    qt = model.random_poses(200, np.random.default_rng(2))
    goal = model.measure(qt) + np.random.default_rng(3).normal(0, 2e-3, (200, 3))
    c = compensate(out, qt, positions=goal)
    assert np.max(np.linalg.norm(_reached(truth, res, c.q) - goal, axis=1)) < 1e-6


def test_the_analytic_joint_jacobian_is_the_central_difference_one(calibrated):
    _, _, _, out = calibrated
    cal = optdesign.load_robot(out)
    q = cal.random_poses(20, np.random.default_rng(4))
    target = cal.measure(q)
    Ja = _joint_jacobian(cal, _joint_model(cal, 0), q, target, 0)
    Jf = _joint_jacobian(cal, None, q, target, 0)
    assert np.max(np.abs(Ja - Jf)) < 1e-7


def test_cli_writes_a_plan_that_loads_back(calibrated, tmp_path, capsys):
    model, truth, res, out = calibrated
    qt = model.random_poses(30, np.random.default_rng(5))
    targets = tmp_path / "targets.csv"
    optdesign.Plan(qt, model.joint_names).to_csv(targets, degrees=True)
    code = main(["compensate", str(out), "--targets", str(targets), "--out", str(tmp_path / "c.csv")])
    assert code == 0, capsys.readouterr().err
    plan = optdesign.load_plan(tmp_path / "c.csv")
    assert np.max(np.linalg.norm(_reached(truth, res, plan.q) - model.measure(qt), axis=1)) < 1e-6


@pytest.mark.parametrize("text, what", [
    ("q1,q2,q3\n0,0,0\n", "missing joint column"),
    ("shoulder_pan,shoulder_lift,elbow,wrist_1,wrist_2,wrist_3,speed\n0,0,0,0,0,0,1\n", "unknown column"),
    ("shoulder_pan,shoulder_lift,elbow,wrist_1,wrist_2,wrist_3\n0,0,nan,0,0,0\n", "non-finite"),
    ("shoulder_pan,shoulder_lift,elbow,wrist_1,wrist_2,wrist_3,x_m\n0,0,0,0,0,0,1\n", "x_m, y_m, z_m"),
])
def test_bad_targets_exit_2_in_one_line(calibrated, tmp_path, capsys, text, what):
    _, _, _, out = calibrated
    bad = tmp_path / "t.csv"
    bad.write_text(text)
    dest = tmp_path / "c.csv"
    dest.write_text("keep\n")
    code = main(["compensate", str(out), "--targets", str(bad), "--out", str(dest)])
    err = capsys.readouterr().err
    assert code == 2 and what in err and len(err.strip().splitlines()) == 1
    assert dest.read_text() == "keep\n"


def test_a_robot_file_without_calibration_needs_the_nominal(tmp_path, capsys):
    targets = tmp_path / "t.csv"
    targets.write_text("q1,q2,q3,q4,q5,q6\n0,0,0,0,0,0\n")
    code = main(["compensate", str(example_path("ur5")), "--targets", str(targets), "--out",
                 str(tmp_path / "c.csv")])
    err = capsys.readouterr().err
    assert code == 2 and "[calibration]" in err
